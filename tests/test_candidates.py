"""Candidate pairs and their policy differences: the grouping's sparse graph of demonstrations (II-C, issue 22)."""

import numpy as np
import pytest

from imitlang.evaluation.dataset import make_demonstrations
from imitlang.evaluation.oracle import OracleHearing
from imitlang.evaluation.sweep import Run
from imitlang.learning.candidates import (
    ALL_PAIRS_UP_TO,
    N_NEIGHBOURS,
    CandidateGraph,
    all_pairs,
    candidate_pairs,
    descriptor,
    nearest_by_descriptor,
)
from imitlang.learning.grouping import extend_pair_differences, pair_differences, policy_differences
from imitlang.learning.multitask_learner import learner_config
from imitlang.numerics.seeds import SeedStreams
from imitlang.world.scenario import load_scenario

DEFAULT = learner_config("default").grouping
PAPER = learner_config("paper").grouping


def _paper2010(per_task=None):
    scenario = load_scenario("paper2010")
    if per_task is None:
        return scenario
    return scenario.model_copy(update={"tasks": [t.model_copy(update={"demonstrations": per_task})
                                                 for t in scenario.tasks]})


def _demos(scenario, seed):
    demos, plan = make_demonstrations(scenario, OracleHearing(scenario.trigger_words), SeedStreams.from_seed(seed))
    return demos, np.unique([t.name for t in plan], return_inverse=True)[1]


def _pairs(demos, config, **options):
    return candidate_pairs(demos, config.framings, config.velocity_weight, **options)


def _dense_entries(diff, pairs):
    return np.stack([diff[pairs[:, 0], pairs[:, 1]], diff[pairs[:, 1], pairs[:, 0]]], axis=1)


SETS = [(_paper2010(), 0), (_paper2010(), 5), (Run(5, 4, 1.0, "default", "oracle", 0).scenario(), 0),
        (Run(8, 4, 2.0, "default", "oracle", 3).scenario(), 3), (Run(3, 8, 0.5, "default", "oracle", 1).scenario(), 1)]


@pytest.mark.parametrize("config", [DEFAULT, PAPER], ids=["default", "paper"])
@pytest.mark.parametrize("scenario,seed", SETS[:3], ids=["paper2010-0", "paper2010-5", "random5x4"])
def test_pair_differences_are_the_dense_entries_exactly(scenario, seed, config):
    demos, _ = _demos(scenario, seed)
    dense = policy_differences(demos, config.framings, config.velocity_weight, config.compare_points)
    for pairs in (_pairs(demos, config), _pairs(demos, config, n_neighbours=3, all_pairs_up_to=0),
                  np.array([[7, 2], [0, 19], [3, 4]])):
        got = pair_differences(demos, pairs, config.framings, config.velocity_weight, config.compare_points)
        assert got.shape == (len(pairs), 2, len(config.framings))
        np.testing.assert_array_equal(got, _dense_entries(dense, pairs))


def test_every_pair_up_to_the_stated_size_and_a_sparse_graph_above():
    demos, _ = _demos(_paper2010(21), 0)  # 105 demonstrations
    assert ALL_PAIRS_UP_TO == 100
    np.testing.assert_array_equal(_pairs(demos[:ALL_PAIRS_UP_TO], DEFAULT), all_pairs(ALL_PAIRS_UP_TO))
    pairs = _pairs(demos, DEFAULT)
    n = len(demos)
    assert len(pairs) <= n * N_NEIGHBOURS * len(DEFAULT.framings) < n * (n - 1) // 2
    assert np.all(pairs[:, 0] < pairs[:, 1])
    assert len(np.unique(pairs, axis=0)) == len(pairs)
    degree = np.bincount(pairs.ravel(), minlength=n)
    assert degree.min() >= N_NEIGHBOURS


def test_all_pairs_in_row_order():
    np.testing.assert_array_equal(all_pairs(4), [[0, 1], [0, 2], [0, 3], [1, 2], [1, 3], [2, 3]])
    assert all_pairs(1).shape == (0, 2)


def test_nearest_by_descriptor_leaves_the_point_out_and_breaks_ties_to_the_lower_index():
    points = np.array([[0.0], [1.0], [1.0], [3.0], [-1.0]])
    near = nearest_by_descriptor(points, 2)
    np.testing.assert_array_equal(near[0], [1, 2])  # 1, 2 and 4 all at distance 1: the lower indices
    np.testing.assert_array_equal(near[1], [2, 0])  # its twin at 0 first
    np.testing.assert_array_equal(near[2], [1, 0])
    with pytest.raises(ValueError, match="k must be between 1 and"):
        nearest_by_descriptor(points, 5)


def test_candidates_hold_each_demonstrations_nearest_others_on_random_task_sets():
    # the descriptor alone (every pair's shortcut off): most of each demonstration's three nearest others by
    # policy difference, and most of its own task, are among its candidates
    held = total = mates_held = mates = 0
    for scenario, seed in SETS[2:]:
        demos, labels = _demos(scenario, seed)
        diff = policy_differences(demos, DEFAULT.framings, DEFAULT.velocity_weight, DEFAULT.compare_points)
        nearest = diff.min(axis=2)
        np.fill_diagonal(nearest, np.inf)
        pairs = _pairs(demos, DEFAULT, all_pairs_up_to=0)
        partner = np.zeros((len(demos), len(demos)), bool)
        partner[pairs[:, 0], pairs[:, 1]] = partner[pairs[:, 1], pairs[:, 0]] = True
        top = np.argsort(nearest, axis=1)[:, :3]
        held += partner[np.arange(len(demos))[:, None], top].sum()
        total += top.size
        same = (labels[:, None] == labels[None, :]) & ~np.eye(len(demos), dtype=bool)
        mates_held += (partner & same).sum()
        mates += same.sum()
    assert held / total >= 0.98
    assert mates_held / mates >= 0.95


def test_descriptor_depends_on_the_demonstration_alone_and_sees_where_it_is():
    demos, _ = _demos(_paper2010(), 0)
    framing = DEFAULT.framings[0]
    a = descriptor(demos[3], framing, DEFAULT.velocity_weight)
    assert a.shape == (2 + 3 * 36,)
    np.testing.assert_array_equal(a, descriptor(demos[3], framing, DEFAULT.velocity_weight))
    moved = type(demos[3])(demos[3].positions + [0.5, 0.0], demos[3].object_position, demos[3].speech)
    b = descriptor(moved, framing, DEFAULT.velocity_weight)
    np.testing.assert_allclose(b[2:], a[2:])  # the same policy around it ...
    assert not np.allclose(b[:2], a[:2])  # ... somewhere else


@pytest.mark.parametrize("threshold,neighbours,per_task", [(10, 3, 8), (ALL_PAIRS_UP_TO, N_NEIGHBOURS, 22)])
def test_pairs_found_one_arrival_at_a_time_are_the_batch_pairs_after_every_arrival(threshold, neighbours, per_task):
    demos, _ = _demos(_paper2010(per_task), 1)  # 40, or 110: the default threshold is crossed
    for order_seed in (0, 1):
        order = np.random.default_rng(order_seed).permutation(len(demos))
        arrived = [demos[i] for i in order]
        graph = CandidateGraph(DEFAULT.framings, DEFAULT.velocity_weight, neighbours, threshold)
        for k, demo in enumerate(arrived, start=1):
            pairs = graph.add(demo)
            if k >= threshold - 2:  # where it matters: about the threshold and beyond
                np.testing.assert_array_equal(
                    pairs, _pairs(arrived[:k], DEFAULT, n_neighbours=neighbours, all_pairs_up_to=threshold))
        assert graph.n_demos == len(demos)


def test_one_newcomers_differences_from_those_held():
    demos, _ = _demos(_paper2010(22), 2)
    graph = CandidateGraph(DEFAULT.framings, DEFAULT.velocity_weight, all_pairs_up_to=20)
    known_pairs = np.zeros((0, 2), np.int64)
    known = np.zeros((0, 2, len(DEFAULT.framings)))
    args = (DEFAULT.framings, DEFAULT.velocity_weight, DEFAULT.compare_points)
    for k, demo in enumerate(demos[:40], start=1):
        pairs = graph.add(demo)
        diff = extend_pair_differences(demos[:k], pairs, known_pairs, known, *args)
        known_pairs, known = pairs, diff
    np.testing.assert_array_equal(known, pair_differences(demos[:40], known_pairs, *args))
    # what is known is taken, not computed again
    pairs = graph.add(demos[40])
    marked = np.full_like(known, -1.0)
    diff = extend_pair_differences(demos[:41], pairs, known_pairs, marked, *args)
    old = (pairs[:, None, :] == known_pairs[None, :, :]).all(axis=2).any(axis=1)
    assert np.all(diff[old] == -1.0) and np.all(diff[~old] >= 0.0) and (~old).sum() >= N_NEIGHBOURS


def test_bad_pairs_and_neighbours_are_refused():
    demos, _ = _demos(_paper2010(), 0)
    args = (DEFAULT.framings, DEFAULT.velocity_weight)
    with pytest.raises(ValueError, match="two different demonstrations"):
        pair_differences(demos, np.array([[1, 1]]), *args)
    with pytest.raises(ValueError, match="outside 0 .. 19"):
        pair_differences(demos, np.array([[0, 20]]), *args)
    with pytest.raises(ValueError, match="n_neighbours must be at least 1"):
        candidate_pairs(demos, *args, n_neighbours=0)
    with pytest.raises(ValueError, match="n_neighbours must be at least 1"):
        CandidateGraph(*args, n_neighbours=0)
    with pytest.raises(ValueError, match="known differences"):
        extend_pair_differences(demos, np.array([[0, 1]]), np.array([[0, 1]]), np.zeros((0, 2, 2)), *args)
