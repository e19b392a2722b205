"""Nearest neighbours with the stated tie rule (imitlang.numerics.neighbours), as the grouping and ILO-GMR use it."""

import numpy as np
import pytest
from scipy.spatial import cKDTree

from imitlang.numerics.neighbours import nearest_neighbours


def _brute_force(data, queries, k):
    squared = ((queries[:, None, :] - data[None, :, :]) ** 2).sum(axis=2)
    index = np.broadcast_to(np.arange(len(data)), squared.shape)
    return np.lexsort((index, squared), axis=-1)[:, :k]


@pytest.mark.parametrize("k", [1, 2, 7, 30])
def test_ties_go_to_the_lower_index_on_a_grid_full_of_them(k):
    for seed in range(20):
        rng = np.random.default_rng(seed)
        data = rng.integers(-3, 4, (200, 2)).astype(float)  # a pixel grid: many equal distances, duplicates
        queries = rng.integers(-4, 5, (50, 2)).astype(float)
        found = nearest_neighbours(cKDTree(data), queries, k)
        np.testing.assert_array_equal(found, _brute_force(data, queries, k))


def test_without_ties_it_is_the_kd_tree_answer():
    rng = np.random.default_rng(0)
    data, queries = rng.normal(size=(500, 5)), rng.normal(size=(40, 5))
    _, expected = cKDTree(data).query(queries, k=4)
    np.testing.assert_array_equal(nearest_neighbours(cKDTree(data), queries, 4), expected)


def test_shapes_and_limits():
    data = np.array([[0.0, 0.0], [1.0, 0.0], [-1.0, 0.0]])
    tree = cKDTree(data)
    np.testing.assert_array_equal(nearest_neighbours(tree, np.array([0.0, 0.0]), 3), [0, 1, 2])
    assert nearest_neighbours(tree, np.zeros((2, 2)), 5).shape == (2, 3)  # at most every point
    assert nearest_neighbours(tree, np.array([0.0, 0.5])).tolist() == [0]
    with pytest.raises(ValueError, match="k must be at least 1"):
        nearest_neighbours(tree, np.zeros(2), 0)


def test_policy_differences_follow_the_tie_rule_on_pixel_grid_demonstrations():
    from imitlang.learning.demonstration import Demonstration
    from imitlang.learning.framing import FRAMINGS
    from imitlang.learning.grouping import _compare_indices, policy_differences

    rng = np.random.default_rng(3)
    # hand paths on a coarse pixel grid: walks that revisit places, so nearest samples tie often
    demos = [Demonstration(np.cumsum(rng.integers(-1, 2, (80, 2)), axis=0).astype(float), np.zeros(2),
                           np.zeros(1)) for _ in range(4)]
    framing = FRAMINGS[0]
    diff = policy_differences(demos, [framing], velocity_weight=0.0, compare_points=30)
    for a, m in enumerate(demos):
        compared = _compare_indices(m.n_samples, 30)
        for b, n in enumerate(demos):
            if a == b:
                continue
            nearest = _brute_force(n.task_space(framing, 0.0), m.task_space(framing, 0.0)[compared], 1)[:, 0]
            expected = np.mean(np.sum((m.outputs[compared] - n.outputs[nearest]) ** 2, axis=1))
            assert diff[a, b, 0] == pytest.approx(expected, rel=1e-12)


def test_ilogmr_takes_its_local_data_by_the_tie_rule():
    from imitlang.learning.demonstration import Demonstration
    from imitlang.learning.framing import FRAMINGS
    from imitlang.learning.ilogmr import ILOGMR

    rng = np.random.default_rng(4)
    demos = [Demonstration(np.cumsum(rng.integers(-1, 2, (60, 2)), axis=0).astype(float), np.zeros(2),
                           np.zeros(1)) for _ in range(3)]
    policy = ILOGMR(demos, FRAMINGS[0], 0.0, np.random.default_rng(0))
    for hand in rng.integers(-3, 4, (10, 2)).astype(float):
        prediction = policy.step(hand, np.zeros(2), np.zeros(2))
        expected = _brute_force(policy.inputs, policy.query(hand, np.zeros(2), np.zeros(2))[None], 30)[0]
        np.testing.assert_array_equal(prediction.neighbours, expected)
