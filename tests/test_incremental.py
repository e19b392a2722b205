"""Incremental grouping (II-C): the learner regroups as each demonstration arrives, from what it found before."""

import json

import numpy as np
import pytest

from imitlang.evaluation.dataset import make_demonstrations
from imitlang.evaluation.metrics import adjusted_rand_index
from imitlang.evaluation.oracle import OracleHearing
from imitlang.learning.grouping import extend_differences, group, group_incrementally, policy_differences, regroup
from imitlang.learning.multitask_learner import learner_config
from imitlang.numerics.seeds import SeedStreams
from imitlang.world.scenario import Scenario, load_scenario

CONFIG = learner_config("default").grouping


def _demos(scenario, seed):
    demos, plan = make_demonstrations(scenario, OracleHearing(scenario.trigger_words), SeedStreams.from_seed(seed))
    return demos, [t.name for t in plan]


def test_extending_the_differences_gives_the_batch_differences_exactly():
    demos, _ = _demos(load_scenario("paper2010"), 3)
    full = policy_differences(demos, CONFIG.framings, CONFIG.velocity_weight, CONFIG.compare_points)
    part = policy_differences(demos[:-1], CONFIG.framings, CONFIG.velocity_weight, CONFIG.compare_points)
    np.testing.assert_array_equal(extend_differences(demos, part, CONFIG.framings, CONFIG.velocity_weight,
                                                     CONFIG.compare_points), full)


def test_regroup_refuses_a_previous_grouping_of_other_demonstrations():
    demos, _ = _demos(load_scenario("paper2010"), 0)
    previous = group(demos[:5], CONFIG, np.random.default_rng(0))
    with pytest.raises(ValueError, match="holds 5 demonstrations"):
        regroup(demos[:7], previous, CONFIG, np.random.default_rng(0))


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_one_at_a_time_in_random_order_gives_the_batch_partition(seed):
    demos, truth = _demos(load_scenario("paper2010"), seed)
    batch = group(demos, CONFIG, SeedStreams.from_seed(seed).learner)
    order = np.random.default_rng([seed, 2]).permutation(len(demos))
    results = group_incrementally([demos[i] for i in order], CONFIG, SeedStreams.from_seed(seed).learner)
    labels = np.empty(len(demos), int)
    labels[order] = results[-1].labels
    assert adjusted_rand_index(batch.labels, labels) == 1.0
    assert adjusted_rand_index(truth, labels) == 1.0
    assert len(results) == len(demos) - 1  # one grouping per arrival from the second on


def _with_a_sixth_task() -> Scenario:
    data = json.loads(load_scenario("paper2010").to_json())
    sixth = dict(data["tasks"][1])  # a new shape, a new word, a place of its own
    sixth.update(name="f", shape="pentagon", trigger_word="star", center=[1.3, -0.3], size=0.8, direction="cw")
    data["tasks"].append(sixth)
    data["name"] = "paper2010-and-a-sixth"
    return Scenario.model_validate(data)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 4, 7])
def test_teaching_a_sixth_task_leaves_the_first_five_unchanged(seed):
    demos, names = _demos(_with_a_sixth_task(), seed)
    first = [d for d, n in zip(demos, names) if n != "f"]
    rng = SeedStreams.from_seed(seed).learner
    grouping = group_incrementally(first, CONFIG, rng)[-1]
    before = grouping.labels.copy()
    assert adjusted_rand_index([n for n in names if n != "f"], before) == 1.0
    held = list(first)
    for d in (d for d, n in zip(demos, names) if n == "f"):
        held.append(d)
        grouping = regroup(held, grouping, CONFIG, rng)
    after = grouping.labels
    assert adjusted_rand_index(before, after[:len(first)]) == 1.0  # the five tasks keep their members
    assert len(set(after[len(first):])) == 1 and not set(after[len(first):]) & set(after[:len(first)])
    assert grouping.n_tasks == 6
