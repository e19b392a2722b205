"""How often the nearest-neighbour look-ups of the grouping meet a tie, for a scenario's seeds.

Each policy difference ``diff_mnf`` (II-C) looks up, for each compared
sample of ``m``, the nearest sample of ``n`` in framing ``f``'s task space;
a tie is a look-up whose nearest and second-nearest samples are exactly as
far. ``docs/algorithm.md`` ("Ties") quotes what this prints.

Run::

    python tools/neighbour_ties.py --scenario paper2010 --seeds 0-4
"""

from __future__ import annotations

import argparse

import numpy as np

from imitlang.evaluation.dataset import make_demonstrations
from imitlang.evaluation.options import parse_seeds
from imitlang.evaluation.oracle import OracleHearing
from imitlang.learning.grouping import _compare_indices
from imitlang.learning.multitask_learner import learner_config
from imitlang.numerics.seeds import SeedStreams
from imitlang.world.scenario import load_scenario


def ties(seed: int, scenario, variant: str) -> tuple[int, int]:
    """(look-ups with a tie, look-ups) of one seed's policy differences."""
    config = learner_config(variant).grouping
    demos, _ = make_demonstrations(scenario, OracleHearing(scenario.trigger_words), SeedStreams.from_seed(seed))
    tied = total = 0
    for framing in config.framings:
        for m in demos:
            queries = m.task_space(framing, config.velocity_weight)[_compare_indices(m.n_samples,
                                                                                      config.compare_points)]
            for n in demos:
                if n is m:
                    continue
                distance, _ = n.task_space_tree(framing, config.velocity_weight).query(queries, k=2)
                tied += int(np.sum(distance[:, 0] == distance[:, 1]))
                total += len(queries)
    return tied, total


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="paper2010")
    parser.add_argument("--seeds", type=parse_seeds, default=parse_seeds("0-4"))
    parser.add_argument("--variant", default="default", choices=["default", "paper"])
    args = parser.parse_args()
    scenario = load_scenario(args.scenario)
    for seed in args.seeds:
        tied, total = ties(seed, scenario, args.variant)
        print(f"seed {seed}: {tied} of {total} look-ups tied")


if __name__ == "__main__":
    main()
