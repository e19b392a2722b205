"""The grouping baselines of ``--method`` (``imitlang.evaluation.baselines``) on sets they should group right.

The set is paper2010's 20 simulated demonstrations (five tasks, three in the
absolute framing and two in the object's) with oracle speech, over three
seeds: k-medoids and spectral clustering given the true number of tasks
find the five tasks and each one's framing, in both variants; the
membership dynamics and self-tuning spectral clustering find them without
the count; ``single`` is one task of every demonstration.
"""

import numpy as np
import pytest

from imitlang.evaluation.baselines import METHODS, baseline_grouping, grouper
from imitlang.evaluation.dataset import make_demonstrations
from imitlang.evaluation.metrics import adjusted_rand_index
from imitlang.evaluation.oracle import OracleHearing
from imitlang.learning.multitask_learner import Learner, learner_config
from imitlang.numerics.seeds import SeedStreams
from imitlang.world.scenario import load_scenario

SEEDS = range(3)
PAPER2010 = load_scenario("paper2010")


def _demonstrations(seed: int):
    """paper2010's demonstrations of ``seed`` with oracle speech, and each one's true task."""
    demos, plan = make_demonstrations(PAPER2010, OracleHearing(PAPER2010.trigger_words), SeedStreams.from_seed(seed))
    return demos, plan


@pytest.mark.parametrize("variant", ["default", "paper"])
@pytest.mark.parametrize("method", ["kmedoids", "spectral"])
def test_given_the_true_count_the_baseline_finds_every_task_and_its_framing(method, variant):
    config = learner_config(variant).grouping
    for seed in SEEDS:
        demos, plan = _demonstrations(seed)
        result = baseline_grouping(demos, config, method, len(PAPER2010.tasks), np.random.default_rng(seed))
        truth = np.unique([t.name for t in plan], return_inverse=True)[1]
        assert adjusted_rand_index(truth, result.labels) == 1.0, (method, variant, seed)
        if seed == SEEDS[0]:  # the same generator, the same grouping
            again = baseline_grouping(demos, config, method, len(PAPER2010.tasks), np.random.default_rng(seed))
            assert np.array_equal(again.labels, result.labels)
        assert result.n_tasks == 5 and result.memberships.shape == (20, 5)
        assert np.array_equal(result.memberships, np.eye(5)[result.labels])  # one-hot, one column per task
        for t, f in enumerate(result.framings):
            frames = {plan[i].frame for i in np.flatnonzero(result.labels == t)}
            assert frames == {config.framings[f].name}, (method, variant, seed, t)


@pytest.mark.parametrize("method", ["dynamics", "self-tuning"])
def test_the_baselines_that_find_the_count_find_paper2010s_five_tasks(method):
    """Neither is told the count; both find paper2010's five tasks (the dynamics as the default did before)."""
    config = learner_config("default").grouping
    for seed in SEEDS:
        demos, plan = _demonstrations(seed)
        result = baseline_grouping(demos, config, method, 99, np.random.default_rng(seed))  # the count is not used
        truth = np.unique([t.name for t in plan], return_inverse=True)[1]
        assert result.n_tasks == 5 and adjusted_rand_index(truth, result.labels) == 1.0, (method, seed)
    if method == "dynamics":
        assert len(result.history) > 1  # the membership dynamics' steps


def test_single_is_one_task_of_every_demonstration():
    config = learner_config("default").grouping
    for seed in SEEDS:
        demos, _ = _demonstrations(seed)
        result = baseline_grouping(demos, config, "single", len(PAPER2010.tasks), np.random.default_rng(seed))
        assert result.n_tasks == 1 and result.labels.tolist() == [0] * 20 and result.memberships.shape == (20, 1)
        assert len(result.framings) == 1 and result.history == []


def test_asked_for_more_tasks_than_demonstrations_kmedoids_makes_one_task_of_each():
    demos, _ = _demonstrations(0)
    few = baseline_grouping(demos[:3], learner_config("default").grouping, "kmedoids", 5, np.random.default_rng(0))
    assert few.n_tasks == 3 and sorted(few.labels.tolist()) == [0, 1, 2]


def test_the_learner_groups_with_a_baseline_given_as_its_grouper():
    demos, plan = _demonstrations(0)
    learner = Learner(learner_config("default"), SeedStreams.from_seed(0).learner, 0)
    for d in demos:
        learner.add_demonstration(d)
    result = learner.learn(grouper=grouper("kmedoids", 5))
    assert result.n_tasks == 5 and len(learner.tasks) == 5
    truth = np.unique([t.name for t in plan], return_inverse=True)[1]
    assert adjusted_rand_index(truth, result.labels) == 1.0
    assert sorted(t.framing.name for t in learner.tasks) == sorted(t.frame for t in PAPER2010.tasks)


def test_grouper_is_none_for_the_papers_grouping_and_an_unknown_method_is_refused_naming_it():
    assert grouper("grouping", 5) is None
    assert set(METHODS) == {"grouping", "dynamics", "self-tuning", "kmedoids", "spectral", "single"}
    demos, _ = _demonstrations(0)
    with pytest.raises(ValueError, match="unknown grouping method 'best'"):
        grouper("best", 5)
    with pytest.raises(ValueError, match="unknown grouping method 'best'"):
        baseline_grouping(demos, learner_config("default").grouping, "best", 5, np.random.default_rng(0))
