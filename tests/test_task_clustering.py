"""The default's grouping: tasks as clusters of policy and context (``imitlang.learning.task_clustering``).

Distance matrices with a known block structure check the pieces (count,
partition, memberships, the size rule, propagation from a sample); the
project's own demonstrations check what a user relies on: the same tasks
whatever the order the demonstrations came in, the median difference, the
candidate pairs above 100 demonstrations and the sampled grouping there.
"""

import dataclasses

import numpy as np
import pytest

from imitlang.evaluation.dataset import make_demonstrations
from imitlang.evaluation.metrics import adjusted_rand_index
from imitlang.evaluation.oracle import OracleHearing
from imitlang.learning import grouping
from imitlang.learning.candidates import candidate_pairs
from imitlang.learning.grouping import candidate_differences, group, pair_differences, policy_differences
from imitlang.learning.multitask_learner import learner_config
from imitlang.learning.task_clustering import (
    context_distances,
    numbered_by_first,
    policy_distances,
    propagate_tasks,
    spectral_tasks,
)
from imitlang.numerics.seeds import SeedStreams
from imitlang.world.scenario import load_scenario

CONFIG = learner_config("default").grouping
PAPER2010 = load_scenario("paper2010")


def _blocks(sizes, rng, within=1.0, between=8.0):
    """A symmetric distance matrix of blocks of the given sizes: small inside a block, large across."""
    truth = np.repeat(np.arange(len(sizes)), sizes)
    n = len(truth)
    d = np.where(truth[:, None] == truth[None, :], within, between) * rng.uniform(0.5, 1.5, (n, n))
    d = 0.5 * (d + d.T)
    np.fill_diagonal(d, 0.0)
    return d, truth


@pytest.mark.parametrize("seed", range(5))
def test_blocks_of_unequal_sizes_are_found_with_their_count(seed):
    rng = np.random.default_rng(seed)
    sizes = rng.integers(3, 13, size=int(rng.integers(2, 9)))
    d, truth = _blocks(sizes, rng)
    clusters = spectral_tasks(d, None)
    assert clusters.n_tasks == len(sizes) and adjusted_rand_index(truth, clusters.labels) == 1.0
    np.testing.assert_allclose(clusters.memberships.sum(axis=1), 1.0)
    assert np.all(clusters.memberships[np.arange(len(truth)), clusters.labels] > 0.9)  # clear blocks, sure members
    assert clusters.labels[0] == 0 and set(clusters.labels.tolist()) == set(range(len(sizes)))


def test_two_demonstrations_a_task_are_grouped_with_the_smallest_neighbourhood():
    """With K 3-7 every demonstration's scale reaches into other tasks; the size rule keeps K = 1 here."""
    d, truth = _blocks([2, 2, 2], np.random.default_rng(0))
    assert adjusted_rand_index(truth, spectral_tasks(d, None).labels) == 1.0
    clusters = spectral_tasks(d, None)
    assert clusters.neighbourhood < 3  # n / count = 2 demonstrations a task: no K of 2 or more is consistent
    assert spectral_tasks(d, None, neighbourhoods=(3, 4, 5)).n_tasks != 3


@pytest.mark.parametrize("seed", range(5))
def test_the_context_separates_tasks_whose_policies_are_alike(seed):
    """Two tasks whose policies differ little (distances across only twice those within), started from two
    places: with the context they are two."""
    rng = np.random.default_rng(seed)
    d, truth = _blocks([4, 4], rng, between=2.0)
    starts = np.concatenate([rng.normal(-1, 0.05, (4, 2)), rng.normal(1, 0.05, (4, 2))])
    contexts = np.hstack([starts, np.zeros((8, 2)), np.ones((8, 1))])  # hand start, object, speech
    context = context_distances(contexts, {"hand": slice(0, 2), "object": slice(2, 4), "speech": slice(4, 5)})
    assert spectral_tasks(d, context).labels.tolist() == [0] * 4 + [1] * 4
    assert context_distances(np.zeros((8, 5)), {"hand": slice(0, 2)}) is None  # nothing varies: no context


def test_the_true_count_can_be_given():
    d, truth = _blocks([5, 5, 5, 5], np.random.default_rng(2))
    assert spectral_tasks(d, None, n_tasks=2).n_tasks == 2
    assert adjusted_rand_index(truth, spectral_tasks(d, None, n_tasks=4).labels) == 1.0


def test_numbered_by_first_member():
    assert numbered_by_first(np.array([3, 3, 1, 7, 1, 3])).tolist() == [0, 0, 1, 2, 1, 0]


def test_propagation_follows_the_nearest_compared_pairs_and_names_the_unreached():
    # a chain 0-1-2-3 of near pairs, 4-5 near each other, 6 compared with no one
    p = np.full((7, 7), np.inf)
    np.fill_diagonal(p, 0.0)
    for i, j, v in [(0, 1, 1.0), (1, 2, 1.0), (2, 3, 1.0), (3, 4, 9.0), (4, 5, 1.0)]:
        p[i, j] = p[j, i] = v
    labels = propagate_tasks(p, np.array([0, 5]), np.array([0, 1]))
    assert labels.tolist() == [0, 0, 0, 0, 1, 1, 2]  # 4 joins 5 (1.0) rather than 3 (9.0); 6 is a task of its own


def _paper_demos(seed, extra=0):
    scenario = PAPER2010 if not extra else PAPER2010.model_copy(update={"tasks": [
        t.model_copy(update={"demonstrations": t.demonstrations + extra}) for t in PAPER2010.tasks]})
    demos, plan = make_demonstrations(scenario, OracleHearing(scenario.trigger_words), SeedStreams.from_seed(seed))
    return demos, [t.name for t in plan]


def test_the_partition_does_not_depend_on_the_order_of_the_demonstrations():
    demos, truth = _paper_demos(0)
    first = group(demos, CONFIG, np.random.default_rng(0))
    assert first.n_tasks == 5 and adjusted_rand_index(truth, first.labels) == 1.0
    for seed in range(3):
        order = np.random.default_rng(seed).permutation(len(demos))
        again = group([demos[i] for i in order], CONFIG, np.random.default_rng(seed))
        assert adjusted_rand_index(first.labels[order], again.labels) == 1.0
        assert again.labels[0] == 0  # tasks numbered by their first member in the order given
        np.testing.assert_allclose(again.memberships.sum(axis=1), 1.0)


def test_the_median_difference_is_the_median_of_the_compared_errors():
    demos, _ = _paper_demos(1)
    few = demos[:4]
    args = (CONFIG.framings, CONFIG.velocity_weight, CONFIG.compare_points)
    median = policy_differences(few, *args, "median")
    from imitlang.learning.grouping import _compare_indices
    from imitlang.numerics.neighbours import nearest_neighbours

    for f, framing in enumerate(CONFIG.framings):
        for m in range(4):
            for n in range(4):
                if m == n:
                    continue
                idx = _compare_indices(len(few[m].hand), CONFIG.compare_points)
                queries = few[m].task_space(framing, CONFIG.velocity_weight)[idx]
                near = nearest_neighbours(few[n].task_space_tree(framing, CONFIG.velocity_weight), queries)[:, 0]
                errors = np.sum((few[m].outputs[idx] - few[n].outputs[near]) ** 2, axis=1)
                assert median[m, n, f] == pytest.approx(np.median(errors), rel=1e-12)


def test_above_all_pairs_only_the_candidate_pairs_are_compared(monkeypatch):
    demos, _ = _paper_demos(2, extra=4)  # 40 demonstrations
    args = (CONFIG.framings, CONFIG.velocity_weight, CONFIG.compare_points, "median")
    sparse = candidate_differences(demos, *args, all_pairs_up_to=10)
    pairs = candidate_pairs(demos, CONFIG.framings, CONFIG.velocity_weight, all_pairs_up_to=10)
    finite = np.isfinite(sparse[..., 0])
    assert finite.sum() == len(demos) + 2 * len(pairs) < len(demos) ** 2
    both = pair_differences(demos, pairs, *args)
    np.testing.assert_array_equal(sparse[pairs[:, 0], pairs[:, 1]], both[:, 0])
    np.testing.assert_array_equal(candidate_differences(demos, *args), policy_differences(demos, *args))


def test_above_all_pairs_a_sample_is_grouped_and_the_others_join_it(monkeypatch):
    monkeypatch.setattr(grouping, "ALL_PAIRS_UP_TO", 30)  # 60 demonstrations: a sample of 30, 6 a task
    for seed in range(2):
        demos, truth = _paper_demos(seed, extra=8)
        result = group(demos, CONFIG, np.random.default_rng(seed))
        assert result.n_tasks == 5 and adjusted_rand_index(truth, result.labels) == 1.0, seed
        assert result.memberships.shape == (60, 5) and result.labels[0] == 0
        frames = {t.name: t.frame for t in PAPER2010.tasks}
        for t, f in enumerate(result.framings):
            assert {frames[truth[i]] for i in np.flatnonzero(result.labels == t)} == {CONFIG.framings[f].name}


def test_the_dynamics_is_still_there_for_the_paper_variant_and_as_a_method():
    demos, truth = _paper_demos(3)
    paper = learner_config("paper").grouping
    assert paper.method == "dynamics" and CONFIG.method == "spectral"
    result = group(demos, dataclasses.replace(CONFIG, method="dynamics", difference="mean"), np.random.default_rng(3))
    assert len(result.history) > 1


def test_policy_distances_are_the_least_over_framings_and_symmetric():
    diff = np.random.default_rng(4).uniform(size=(5, 5, 2))
    p = policy_distances(diff)
    np.testing.assert_allclose(p, p.T)
    assert np.all(np.diag(p) == 0)
    assert p[0, 1] == pytest.approx(0.5 * (diff[0, 1].min() + diff[1, 0].min()))
