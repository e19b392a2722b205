"""The default's grouping of many demonstrations, over several seeds (the bench measures seed 0).

Usage::

    python tools/large_sets.py [--seeds 0-2] [--sizes 400,2000]

The bench's scaling sets (:func:`imitlang.evaluation.bench.scaling_sets`:
paper2010's tasks and a random 12-task set, equal numbers of demonstrations
per task), oracle speech vectors: for each seed and size, the learner's
whole grouping (``Learner.learn``), its time and its ARI against the true
tasks.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from imitlang.evaluation.bench import _demonstrations, scaling_sets
from imitlang.evaluation.metrics import adjusted_rand_index
from imitlang.evaluation.options import parse_seeds
from imitlang.learning.multitask_learner import Learner, learner_config


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seeds", default="0-2", type=parse_seeds)
    parser.add_argument("--sizes", default="400,2000", type=lambda s: [int(v) for v in s.split(",")])
    args = parser.parse_args(argv)
    config = learner_config("default")
    for seed in args.seeds:
        for name, scenario_of in scaling_sets(seed).items():
            for size in args.sizes:
                demos, plan = _demonstrations(scenario_of(size), seed)
                learner = Learner(config, np.random.default_rng(0), seed)
                for d in demos:
                    learner.add_demonstration(d)
                t = time.perf_counter()
                learner.learn()
                elapsed = time.perf_counter() - t
                ari = adjusted_rand_index([task.name for task in plan], learner.grouping.labels)
                print(f"seed {seed}, {name}, {len(demos)} demonstrations: {learner.grouping.n_tasks} tasks found "
                      f"(true {len({t.name for t in plan})}), ARI {ari:.3f}, {elapsed:.1f} s", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
