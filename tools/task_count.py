"""Grouping candidates on many task sets: how often each finds the tasks (the table of docs/algorithm.md).

Usage::

    python tools/task_count.py [--families grid,uneq,paper,tiny] [--cache DIR]

Each family is a list of task sets, each with its demonstrations (oracle
speech vectors: the grouping never hears):

* ``grid``: the sweep's random sets, tasks 3, 5, 8, 12 x demonstrations 4, 8
  x noise 0.5, 1, 2, seeds 0-4 (120 sets; ``grid2``: seeds 5-9; ``held``: seeds
  100-109, 240 sets, those of the issue's sweep, looked at once);
* ``uneq``: 40 random sets (seeds 300-339) of 3 to 8 tasks with 3 to 12
  demonstrations each;
* ``paper``: paper2010, seeds 0-19;
* ``tiny``: the grid's 3- and 5-task sets, noise 1, seeds 0-4, cut to their
  first 2 demonstrations of each task.

For every set the policy differences (mean and median, the default's
framings, velocity weight and compared points) and the contexts are
computed once and kept in ``--cache``; then every candidate groups them and
a set counts as perfect when it finds the true tasks exactly (ARI 1).
Printed: one markdown row per candidate, perfect sets per family, and the
sets found with too many (splits) and too few (merges) tasks.
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import sys
import time
from pathlib import Path

import numpy as np

from imitlang.evaluation.baselines import baseline_grouping
from imitlang.evaluation.dataset import make_demonstrations
from imitlang.evaluation.metrics import adjusted_rand_index
from imitlang.evaluation.oracle import OracleHearing
from imitlang.evaluation.sweep import Run
from imitlang.learning.demonstration import CONTEXT_CHANNELS
from imitlang.learning.grouping import group, policy_differences
from imitlang.learning.multitask_learner import learner_config
from imitlang.learning.task_clustering import context_distances, policy_distances, spectral_tasks
from imitlang.numerics.seeds import SeedStreams
from imitlang.world.random_scenario import random_scenario
from imitlang.world.scenario import load_scenario

CONFIG = learner_config("default").grouping


def _grid(seeds, demos_per_task=(4, 8), tasks=(3, 5, 8, 12), noises=(0.5, 1.0, 2.0)):
    for n_tasks, demos, noise, seed in itertools.product(tasks, demos_per_task, noises, seeds):
        run = Run(n_tasks, demos, noise, "default", "oracle", seed)
        yield f"T{n_tasks}_D{demos}_n{noise}_s{seed}", run.scenario(), seed


def _unequal():
    for seed in range(300, 340):
        rng = np.random.default_rng(np.random.SeedSequence([seed, 4242]))
        scenario = random_scenario(int(rng.integers(3, 9)), rng, 4, 1.0, name=f"uneq-{seed}")
        tasks = [t.model_copy(update={"demonstrations": int(rng.integers(3, 13))}) for t in scenario.tasks]
        yield f"U{seed}", scenario.model_copy(update={"tasks": tasks}), seed


FAMILIES = {
    "grid": lambda: _grid(range(5)),
    "grid2": lambda: _grid(range(5, 10)),
    "held": lambda: _grid(range(100, 110)),
    "uneq": _unequal,
    "paper": lambda: ((f"P{s}", load_scenario("paper2010"), s) for s in range(20)),
    "tiny": lambda: _grid(range(5), demos_per_task=(4,), tasks=(3, 5), noises=(1.0,)),  # cut to TINY_PER_TASK
}
TINY_PER_TASK = 2


def task_set(family: str, key: str, scenario, seed: int, cache: Path):
    """(demonstrations, truth, mean differences, median differences, contexts) of one set, cached."""
    demos, plan = make_demonstrations(scenario, OracleHearing(scenario.trigger_words), SeedStreams.from_seed(seed))
    names = [t.name for t in scenario.tasks]
    truth = np.array([names.index(t.name) for t in plan])
    if family == "tiny":
        keep = np.concatenate([np.flatnonzero(truth == t)[:TINY_PER_TASK] for t in np.unique(truth)])
        demos, truth = [demos[i] for i in keep], truth[keep]
    path = cache / family / f"{key}.npz"
    if path.exists():
        z = np.load(path)
        return demos, truth, z["mean"], z["median"], z["contexts"]
    args = (CONFIG.framings, CONFIG.velocity_weight, CONFIG.compare_points)
    mean, median = (policy_differences(demos, *args, statistic) for statistic in ("mean", "median"))
    contexts = np.array([d.context for d in demos])
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez(path, mean=mean, median=median, contexts=contexts)
    return demos, truth, mean, median, contexts


def _spectral(statistic="median", context=True, neighbourhoods=CONFIG.neighbourhoods, given_count=False):
    """A spectral candidate: the default's grouping (:func:`imitlang.learning.grouping.group`) with these
    settings; given the count, :func:`imitlang.learning.task_clustering.spectral_tasks` told it."""
    config = dataclasses.replace(CONFIG, neighbourhoods=neighbourhoods, context_floor=CONFIG.context_floor
                                 if context else 1.0)

    def run(demos, truth, mean, median, contexts):
        diff = median if statistic == "median" else mean
        if given_count:
            return spectral_tasks(policy_distances(diff), context_distances(contexts, CONTEXT_CHANNELS),
                                  neighbourhoods, config.context_floor, len(set(truth.tolist()))).labels
        return group(demos, config, np.random.default_rng(0), differences=diff).labels
    return run


def _dynamics(demos, truth, mean, median, contexts):
    return baseline_grouping(demos, CONFIG, "dynamics", 0, np.random.default_rng(0)).labels


CANDIDATES = {
    "membership dynamics (II-C, the default's grouping before)": _dynamics,
    "self-tuning spectral, mean differences, no context, K 3-7 (`--method self-tuning`)":
        _spectral("mean", False, (3, 4, 5, 6, 7)),
    "the same, median differences": _spectral("median", False, (3, 4, 5, 6, 7)),
    "median differences and context, K 3-7": _spectral(neighbourhoods=(3, 4, 5, 6, 7)),
    "mean differences and context, K 1-7": _spectral("mean"),
    "**the default**: median differences and context, K 1-7": _spectral(),
    "the default given the true number of tasks": _spectral(given_count=True),
}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--families", default="grid,uneq,paper,tiny")
    parser.add_argument("--cache", default="task-count-cache", help="folder of the sets' differences")
    parser.add_argument("--only", default="", help="the candidates whose name holds this text")
    parser.add_argument("--cells", action="store_true",
                        help="also print each candidate's perfect groupings per cell (tasks, demonstrations, noise)")
    args = parser.parse_args(argv)
    families = args.families.split(",")
    unknown = set(families) - set(FAMILIES)
    if unknown:
        parser.error(f"--families: unknown {sorted(unknown)}; known: {sorted(FAMILIES)}")
    cache = Path(args.cache)
    candidates = {name: c for name, c in CANDIDATES.items() if args.only in name}
    results = {name: {} for name in candidates}
    for family in families:
        t = time.perf_counter()
        sets = [task_set(family, key, scenario, seed, cache) for key, scenario, seed in FAMILIES[family]()]
        print(f"{family}: {len(sets)} sets ({time.perf_counter() - t:.0f} s)", file=sys.stderr, flush=True)
        for name, candidate in candidates.items():
            perfect = split = merged = 0
            cells: dict[str, list[bool]] = {}
            for (key, _, _), (demos, truth, mean, median, contexts) in zip(FAMILIES[family](), sets):
                labels = candidate(demos, truth, mean, median, contexts)
                found, true = len(set(labels.tolist())), len(set(truth.tolist()))
                right = found == true and adjusted_rand_index(truth, labels) == 1.0
                cells.setdefault(key.rsplit("_", 1)[0], []).append(right)
                perfect += right
                split += found > true
                merged += found < true
            results[name][family] = f"{perfect}/{len(sets)} ({split} / {merged})"
            if args.cells and family.startswith(("grid", "held")):
                print(f"{family}, {name}: " + ", ".join(f"{k} {sum(v)}/{len(v)}" for k, v in cells.items())
                      + f"; worst cell {min(sum(v) / len(v) for v in cells.values()):.0%}")
    print("| candidate | " + " | ".join(families) + " |")
    print("|---" * (len(families) + 1) + "|")
    for name, row in results.items():
        print(f"| {name} | " + " | ".join(row[f] for f in families) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
