"""Does the incremental grouping give the batch grouping after every arrival? (issue 22, item 3)

Usage::

    python tools/incremental_equality.py [--orders 20] [--variant default]

For paper2010 (seeds 0-19) and the grid's 5-task sets of 4 demonstrations
(noise 0.5, 1, 2; seeds 0-9), oracle speech vectors: the demonstrations
arrive one at a time in ``--orders`` random orders; after every arrival the
incremental grouping (:func:`imitlang.learning.grouping.regroup`, which
computes only the newcomer's differences) is compared with the batch
grouping of the demonstrations held, in the set's own order
(:func:`imitlang.learning.grouping.group`, given their differences, which
are those the batch computes: ``tests/test_incremental.py`` checks it).
An order counts as equal when every arrival's partition is the batch's.
Printed: per family the orders equal at every arrival, and the sets with
fewer than 19 of 20.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from imitlang.evaluation.dataset import make_demonstrations
from imitlang.evaluation.metrics import adjusted_rand_index
from imitlang.evaluation.oracle import OracleHearing
from imitlang.evaluation.sweep import Run
from imitlang.learning.grouping import group, policy_differences, regroup
from imitlang.learning.multitask_learner import learner_config
from imitlang.numerics.seeds import SeedStreams
from imitlang.world.scenario import load_scenario


def sets():
    for seed in range(20):
        yield "paper2010", seed, load_scenario("paper2010")
    for noise in (0.5, 1.0, 2.0):
        for seed in range(10):
            yield f"5 tasks x 4, noise {noise}", seed, Run(5, 4, noise, "default", "oracle", seed).scenario()


def equal_orders(demos, config, orders: int, rng: np.random.Generator) -> int:
    """How many of ``orders`` random arrival orders give the batch partition after every arrival."""
    diff = policy_differences(demos, config.framings, config.velocity_weight, config.compare_points,
                              config.difference)
    equal = 0
    for _ in range(orders):
        order = rng.permutation(len(demos))
        result = group([demos[i] for i in order[:2]], config, rng)
        same = True
        for k in range(3, len(demos) + 1):
            result = regroup([demos[i] for i in order[:k]], result, config, rng)
            held = np.sort(order[:k])
            batch = group([demos[i] for i in held], config, rng, differences=diff[np.ix_(held, held)])
            position = {d: i for i, d in enumerate(held)}
            incremental = np.empty(k, dtype=int)
            incremental[[position[d] for d in order[:k]]] = result.labels
            same &= adjusted_rand_index(batch.labels, incremental) == 1.0
        equal += same
    return equal


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--orders", type=int, default=20)
    parser.add_argument("--variant", default="default")
    args = parser.parse_args(argv)
    config = learner_config(args.variant).grouping
    totals: dict[str, list[int]] = {}
    t = time.perf_counter()
    for family, seed, scenario in sets():
        demos, _ = make_demonstrations(scenario, OracleHearing(scenario.trigger_words), SeedStreams.from_seed(seed))
        equal = equal_orders(demos, config, args.orders, np.random.default_rng(seed))
        totals.setdefault(family, []).append(equal)
        if equal < args.orders - 1:
            print(f"  {family}, seed {seed}: {equal}/{args.orders} orders equal at every arrival", flush=True)
    for family, counts in totals.items():
        held = sum(c >= args.orders - 1 for c in counts)
        print(f"{family}: {sum(counts)}/{args.orders * len(counts)} orders equal at every arrival; "
              f"{held}/{len(counts)} sets with at least {args.orders - 1} of {args.orders}")
    print(f"({time.perf_counter() - t:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
