"""Grouping alone, over random task sets and paper2010 with more demonstrations: perfect-grouping rates of
GroupingConfig variants.

The first argument is a JSON object of GroupingConfig fields that replace the variant's (``{}`` for the variant
itself; ``framings`` as a list of names, e.g. ``["absolute", "object", "both"]``), the second a comma-separated
list of data sets: ``grid`` (tasks 3, 5, 8 x demonstrations 4, 8 x noise 0.5, 1, 2, seeds 0-4 of ``imitlang
sweep``'s random sets), ``grid10`` (seeds 0-9), ``paper`` (paper2010, seeds 0-19), ``paper200`` (paper2010, seeds
0-199), ``paper40`` (8 demonstrations per task, seeds 0-9), ``big`` (40 per task, seeds 0-2). ``--variant`` names
the variant whose grouping is changed (``default``). Prints the perfect groupings (as many tasks as the set has,
ARI 1), the mean ARI and the mean certain fraction (memberships above 0.95 or below 0.005). Speech is not used
(the oracle's vectors). Two worker processes.

Run::

    python tools/grouping_lab.py '{}' big
    python tools/grouping_lab.py '{"steps": 150}' grid,paper
    python tools/grouping_lab.py '{"compare_points": 10}' paper --variant default
"""

from __future__ import annotations

import argparse
import collections
import dataclasses
import json
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from imitlang.evaluation.dataset import make_demonstrations
from imitlang.evaluation.metrics import adjusted_rand_index
from imitlang.evaluation.oracle import OracleHearing
from imitlang.evaluation.sweep import Run
from imitlang.learning.framing import framings_by_name
from imitlang.learning.grouping import group
from imitlang.learning.multitask_learner import learner_config
from imitlang.numerics.seeds import SeedStreams
from imitlang.world.scenario import load_scenario

DATA_SETS = ("grid", "grid10", "paper", "paper200", "paper40", "big")


def scenario_of(spec):
    """The scenario and seed of one data set entry: ``("random", T, D, noise, seed)`` or
    ``("paper", per_task, seed)``."""
    if spec[0] == "random":
        _, n_tasks, per_task, noise, seed = spec
        return Run(n_tasks, per_task, noise, "default", "oracle", seed).scenario(), seed
    _, per_task, seed = spec
    scenario = load_scenario("paper2010")
    tasks = [t.model_copy(update={"demonstrations": per_task}) for t in scenario.tasks]
    return scenario.model_copy(update={"tasks": tasks}), seed


def grouping_config(variant, overrides):
    """The variant's GroupingConfig with the overrides (framings given by name)."""
    overrides = dict(overrides)
    if "framings" in overrides:
        overrides["framings"] = framings_by_name(overrides["framings"])
    return dataclasses.replace(learner_config(variant).grouping, **overrides)


def one(job):
    """Group one data set entry with the variant's grouping and the overrides."""
    spec, variant, overrides = job
    scenario, seed = scenario_of(spec)
    streams = SeedStreams.from_seed(seed)
    demos, plan = make_demonstrations(scenario, OracleHearing(scenario.trigger_words), streams)
    truth = [t.name for t in plan]
    config = grouping_config(variant, overrides)
    start = time.time()
    result = group(demos, config, streams.learner)
    ari = adjusted_rand_index(truth, result.labels)
    n_found = len(set(result.labels))
    return {"spec": spec, "ari": ari, "n": n_found, "T": len(scenario.tasks),
            "perfect": bool(ari == 1.0 and n_found == len(scenario.tasks)), "certain": result.certain_fraction(),
            "s": time.time() - start}


def specs(name):
    """The entries of a named data set."""
    if name in ("grid", "grid10"):
        seeds = range(5 if name == "grid" else 10)
        return [("random", t, d, n, s) for t in (3, 5, 8) for d in (4, 8) for n in (0.5, 1.0, 2.0) for s in seeds]
    if name in ("paper", "paper200"):
        return [("paper", 4, s) for s in range(20 if name == "paper" else 200)]
    if name == "paper40":
        return [("paper", 8, s) for s in range(10)]
    if name == "big":
        return [("paper", 40, s) for s in range(3)]
    raise ValueError(f"unknown data set {name!r}; known: {', '.join(DATA_SETS)}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("overrides", type=json.loads, help="JSON object of GroupingConfig fields, e.g. '{}'")
    parser.add_argument("data_sets", help=f"comma-separated, of {', '.join(DATA_SETS)}")
    parser.add_argument("--variant", default="default", help="the variant whose grouping is changed")
    args = parser.parse_args()
    try:  # a bad field or framing fails here, in one line, not in a worker
        grouping_config(args.variant, args.overrides)
    except (TypeError, ValueError) as exc:
        parser.error(f"overrides: {exc}")
    for name in args.data_sets.split(","):
        jobs = [(s, args.variant, args.overrides) for s in specs(name)]
        start = time.time()
        with ProcessPoolExecutor(2) as pool:
            results = list(pool.map(one, jobs))
        cells = collections.defaultdict(list)
        for r in results:
            spec = r["spec"]
            cells[(spec[1], spec[2]) if spec[0] == "random" else ("paper", spec[1])].append(r)
        print(f"{name} {args.variant} {json.dumps(args.overrides)}: "
              f"perfect {sum(r['perfect'] for r in results)}/{len(results)}, "
              f"mean ARI {np.mean([r['ari'] for r in results]):.3f}, "
              f"certain {np.mean([r['certain'] for r in results]):.3f} ({time.time() - start:.0f} s)")
        if len(cells) > 1:
            print("   ", "; ".join(f"{k}: {sum(r['perfect'] for r in v)}/{len(v)}"
                                  for k, v in sorted(cells.items(), key=str)))
        bad = [(r["spec"], r["n"], round(r["ari"], 2)) for r in results if not r["perfect"]]
        if name in ("paper", "paper200", "paper40", "big"):
            print("    not perfect (spec, tasks found, ARI):", bad[:10])


if __name__ == "__main__":
    main()
