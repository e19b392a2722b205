"""Measure two readings of II-C that the printed text leaves open, on paper2010.

1. **Where the floor of 0.0001 applies.** The text: "the values of m_it is
   also not allowed to go below 0.0001" and "as soon as all the values m_it
   are changed the probabilities ... are re-normalized". The library applies
   the floor at every renormalisation (after the policy update, after the
   tension, after the framing update, after preferring few tasks, after the
   mix: five per step). The other reading applies it once per step, after
   the mix. This script runs both on the same demonstrations and initial
   memberships.
2. **Demonstrations that joined no task.** Each demonstration goes to its
   most probable column (``grouping.tasks_of``). This counts the seeds in
   which some demonstration has no membership above 0.5 and its most
   probable column is an established task (one with a member above 0.5), so
   that it joins that task's data.

Grouping does not use speech, so the oracle's vectors are used.

Run::

    .venv/bin/python tools/grouping_readings.py --variant paper --seeds 0-39
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np

from imitlang.evaluation.dataset import make_demonstrations
from imitlang.evaluation.metrics import adjusted_rand_index
from imitlang.evaluation.options import parse_seeds
from imitlang.evaluation.oracle import OracleHearing
from imitlang.learning.grouping import (
    floor_and_normalize,
    framing_preference,
    group,
    grouping_step,
    initial_memberships,
    join_fragments,
    policy_differences,
    tasks_of,
)
from imitlang.learning.multitask_learner import learner_config
from imitlang.numerics.seeds import SeedStreams
from imitlang.world.scenario import load_scenario


def group_floor_after_mix(demos, config, rng):
    """The grouping with the floor applied once per step, after the mix (rows still renormalised;
    fragments joined when the config asks for it).

    Each step is the library's :func:`grouping_step` with no floor (so every update, and the framing
    exponent, is the library's), then the floor once."""
    diff = policy_differences(demos, config.framings, config.velocity_weight, config.compare_points)
    preference = framing_preference(diff, config.preference)
    no_floor = dataclasses.replace(config, floor=0.0)
    m = initial_memberships(len(demos), len(demos), config.floor, rng)
    for _ in range(config.steps):
        m, _ = grouping_step(m, diff, preference, no_floor)
        m = floor_and_normalize(m, config.floor)
    columns, labels = tasks_of(m)
    if config.join_fragments:
        columns, labels = join_fragments(m, diff, columns, labels)
    return columns, labels


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--variant", default="paper")
    parser.add_argument("--seeds", type=parse_seeds, default=parse_seeds("0-39"))
    parser.add_argument("--scenario", default="paper2010")
    args = parser.parse_args()
    scenario = load_scenario(args.scenario)
    config = learner_config(args.variant).grouping
    n_true = len(scenario.tasks)
    perfect = {"every renormalisation (library)": 0, "once, after the mix": 0}
    joined_established = []
    for seed in args.seeds:
        streams = SeedStreams.from_seed(seed)
        demos, plan = make_demonstrations(scenario, OracleHearing(scenario.trigger_words), streams)
        truth = [t.name for t in plan]
        state = streams.learner.bit_generator.state
        result = group(demos, config, streams.learner)
        streams.learner.bit_generator.state = state
        columns, labels = group_floor_after_mix(demos, config, streams.learner)
        for name, (n, lab) in {"every renormalisation (library)": (result.n_tasks, result.labels),
                               "once, after the mix": (len(columns), labels)}.items():
            perfect[name] += n == n_true and adjusted_rand_index(truth, lab) == 1.0
        m = result.memberships
        established = m.max(axis=0) > 0.5
        orphans = [i for i in range(len(m)) if m[i].max() <= 0.5 and established[np.argmax(m[i])]]
        if orphans:
            joined_established.append((seed, orphans))
    print(f"{args.scenario}, variant {args.variant}, seeds {args.seeds[0]}-{args.seeds[-1]} ({len(args.seeds)}):")
    for name, count in perfect.items():
        print(f"  floor applied {name}: perfect grouping in {count}/{len(args.seeds)} seeds")
    print(f"  seeds where a demonstration with no membership above 0.5 joins an established task: "
          f"{len(joined_established)} {[s for s, _ in joined_established]}")


if __name__ == "__main__":
    main()
