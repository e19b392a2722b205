"""Grouping alone, over random task sets and paper2010 with more demonstrations: perfect-grouping rates of
GroupingConfig variants.

The first argument is a JSON object of GroupingConfig fields that replace the default variant's (``{}`` for the
default itself), the second a comma-separated list of data sets: ``grid`` (tasks 3, 5, 8 x demonstrations 4, 8 x
noise 0.5, 1, 2, seeds 0-4 of ``imitlang sweep``'s random sets), ``grid10`` (seeds 0-9), ``paper`` (paper2010, seeds
0-19), ``paper40`` (8 demonstrations per task, seeds 0-9), ``big`` (40 per task, seeds 0-2). Speech is not used.

Run::

    python tools/grouping_lab.py '{"steps": 150}' grid,paper
"""
import collections
import dataclasses
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from imitlang.evaluation.dataset import make_demonstrations
from imitlang.evaluation.metrics import adjusted_rand_index
from imitlang.evaluation.oracle import OracleHearing
from imitlang.evaluation.sweep import Run
from imitlang.learning.grouping import group
from imitlang.learning.multitask_learner import learner_config
from imitlang.numerics.seeds import SeedStreams
from imitlang.world.scenario import load_scenario


def scenario_of(spec):
    kind = spec[0]
    if kind == "random":
        _, T, D, noise, seed = spec
        return Run(T, D, noise, "default", "oracle", seed).scenario(), seed
    _, per_task, seed = spec
    sc = load_scenario("paper2010")
    return sc.model_copy(update={"tasks": [t.model_copy(update={"demonstrations": per_task}) for t in sc.tasks]}), seed

def one(args):
    spec, overrides = args
    overrides = dict(overrides)
    sc, seed = scenario_of(spec)
    st = SeedStreams.from_seed(seed)
    demos, plan = make_demonstrations(sc, OracleHearing(sc.trigger_words), st)
    truth = [t.name for t in plan]
    cfg = dataclasses.replace(learner_config("default").grouping, **overrides)
    t = time.time()
    res = group(demos, cfg, st.learner)
    labels = res.labels
    ari = adjusted_rand_index(truth, labels)
    n_found = len(set(labels))
    return {"spec": spec, "ari": ari, "n": n_found, "T": len(sc.tasks), "perfect": bool(ari == 1.0 and n_found == len(sc.tasks)), "s": time.time() - t}

def specs(name):
    if name == "grid":
        return [("random", T, D, n, s) for T in (3, 5, 8) for D in (4, 8) for n in (0.5, 1.0, 2.0) for s in range(5)]
    if name == "grid10":
        return [("random", T, D, n, s) for T in (3, 5, 8) for D in (4, 8) for n in (0.5, 1.0, 2.0) for s in range(10)]
    if name == "paper":
        return [("paper", 4, s) for s in range(20)]
    if name == "paper40":
        return [("paper", 8, s) for s in range(10)]
    if name == "big":
        return [("paper", 40, s) for s in range(3)]
    raise ValueError(name)

if __name__ == "__main__":
    overrides = json.loads(sys.argv[1])
    for name in sys.argv[2].split(","):
        jobs = [(s, overrides) for s in specs(name)]
        t0 = time.time()
        with ProcessPoolExecutor(2) as pool:
            rs = list(pool.map(one, jobs))
        cells = collections.defaultdict(list)
        for r in rs:
            sp = r["spec"]
            cells[(sp[1], sp[2]) if sp[0] == "random" else ("paper", sp[1])].append(r)
        print(f"{name} {overrides}: perfect {sum(r['perfect'] for r in rs)}/{len(rs)}, mean ARI {np.mean([r['ari'] for r in rs]):.3f} ({time.time()-t0:.0f}s)")
        if len(cells) > 1:
            print("   ", "; ".join(f"{k}: {sum(r['perfect'] for r in v)}/{len(v)}" for k, v in sorted(cells.items(), key=str)))
        bad = [(r["spec"], r["n"], round(r["ari"], 2)) for r in rs if not r["perfect"]]
        if name in ("paper", "paper40", "big"): print("   bad:", bad[:10])
