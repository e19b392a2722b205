"""The grouping updates of section II-C, checked on cases small enough to work by hand."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from imitlang.learning.grouping import (
    GroupingConfig,
    few_tasks_update,
    floor_and_normalize,
    framing_factors,
    framing_preference,
    framing_update,
    grouping_step,
    join_fragments,
    policy_update,
    policy_weights,
    task_framings,
    tasks_of,
    weighted_mean_error,
)


def test_policy_update_two_demonstrations_by_hand():
    # With two demonstrations w_mn = 1, so only the tension acts.
    # WME = [[0.5*0.6, 0.5*0.4], [0.5*0.8, 0.5*0.2]] = [[0.3, 0.2], [0.4, 0.1]]
    # T = [0.3*0.8 + 0.4*0.6, 0.2*0.2 + 0.1*0.4] = [0.48, 0.08]
    m_old = np.array([[0.8, 0.2], [0.6, 0.4]])
    diff = np.array([[0.0, 0.5], [0.5, 0.0]])
    m, tension = policy_update(m_old, diff, floor=0.0)
    np.testing.assert_allclose(tension, [0.48, 0.08])
    row0 = np.array([0.8 / 0.48, 0.2 / 0.08])
    row1 = np.array([0.6 / 0.48, 0.4 / 0.08])
    np.testing.assert_allclose(m, [row0 / row0.sum(), row1 / row1.sum()])


def test_policy_weights_average_one_and_favour_similar():
    diff = np.array([[0.0, 0.1, 2.0], [0.1, 0.0, 2.0], [2.0, 2.0, 0.0]])
    m_old = np.full((3, 2), 0.5)
    wme = weighted_mean_error(diff, m_old)
    np.testing.assert_allclose(wme[0], [(0.1 + 2.0) * 0.5] * 2)
    w = policy_weights(diff, wme)
    np.testing.assert_allclose(w[0, 1] + w[0, 2], 2.0)  # (N - 1) times a softmax
    assert w[0, 1, 0] > 1 > w[0, 2, 0]
    e1, e2 = np.exp(-0.1 / 1.05), np.exp(-2.0 / 1.05)
    np.testing.assert_allclose(w[0, 1, 0], 2 * e1 / (e1 + e2))


def _sequential_update(m, m_old, factor):
    """The printed loop: m_mt <- (1 - m_nt,old) m_mt + m_nt,old m_mt factor, for n != m."""
    m = m.copy()
    for i in range(len(m)):
        for n in range(len(m)):
            if n == i:
                continue
            for t in range(m.shape[1]):
                m[i, t] = (1 - m_old[n, t]) * m[i, t] + m_old[n, t] * m[i, t] * factor[i, n, t]
    return m / m.sum(axis=1, keepdims=True)


def test_policy_update_matches_printed_sequential_loop():
    rng = np.random.default_rng(3)
    d = rng.uniform(0.1, 2.0, (5, 5))
    diff = (d + d.T) / 2
    np.fill_diagonal(diff, 0)
    m_old = floor_and_normalize(rng.uniform(size=(5, 4)), 0)
    wme = weighted_mean_error(diff, m_old)
    expected = _sequential_update(m_old, m_old, policy_weights(diff, wme))
    expected = expected / np.sum(wme * m_old, axis=0)
    expected /= expected.sum(axis=1, keepdims=True)
    m, _ = policy_update(m_old, diff, floor=0.0)
    np.testing.assert_allclose(m, expected, rtol=1e-10)


def test_framing_preference_printed_averages_one_over_f_squared():
    rng = np.random.default_rng(0)
    diff = rng.uniform(0.1, 1.0, (4, 4, 3))
    printed = framing_preference(diff, "printed")
    np.testing.assert_allclose(printed.mean(axis=1), 1 / 9)
    assert np.all(printed < 1)  # so the printed framing update never fires
    np.testing.assert_allclose(framing_preference(diff, "mean_one").mean(axis=1), 1.0)


def test_framing_preference_by_hand():
    # Demonstration 0 sees 1 and 2 at differences 0.5 and 1 in framing 0, 1 and 2 in framing 1.
    diff = np.zeros((3, 3, 2))
    diff[0, 1] = [0.5, 1.0]
    diff[0, 2] = [1.0, 2.0]
    diff[1:, :] = 1.0
    s = np.array([1 / 0.5 + 1 / 1.0, 1 / 1.0 + 1 / 2.0])  # [3, 1.5]
    np.testing.assert_allclose(framing_preference(diff, "mean_one")[0], 2 * s / s.sum())
    np.testing.assert_allclose(framing_preference(diff, "printed")[0], s / (2 * s.sum()))


def test_framing_factors_cases():
    w = np.array([[1.5, 0.5], [1.2, 0.8], [0.6, 1.4]])
    printed = framing_factors(w, "printed")
    inverted = framing_factors(w, "inverted")
    assert printed[0, 1, 0] == pytest.approx(1.5 * 1.2)  # both prefer framing 0: pull
    assert printed[0, 1, 1] == 1.0  # neither prefers framing 1: no update
    assert printed[0, 2, 0] == pytest.approx(1.5 / 0.6)  # printed: W_mf / W_nf > 1 pulls
    assert inverted[0, 2, 0] == pytest.approx(0.6 / 1.5)  # inverted: pushes out
    assert printed[2, 0, 0] == pytest.approx(1.5 / 0.6)
    assert inverted[2, 0, 0] == pytest.approx(0.6 / 1.5)


def test_framing_update_matches_printed_sequential_loop():
    rng = np.random.default_rng(5)
    m_old = floor_and_normalize(rng.uniform(size=(4, 3)), 0)
    m = floor_and_normalize(rng.uniform(size=(4, 3)), 0)
    w = np.array([[1.4, 0.6], [1.3, 0.7], [0.5, 1.5], [0.9, 1.1]])
    factor = framing_factors(w, "inverted")
    expected = m
    for f in range(2):
        expected = _sequential_update(expected, m_old, np.repeat(factor[:, :, f, None], 3, axis=2))
    np.testing.assert_allclose(framing_update(m, m_old, w, "inverted", floor=0.0), expected, rtol=1e-10)


def test_few_tasks_update_by_hand():
    m = np.array([[0.5, 0.5], [0.9, 0.1]])
    # column sums 1.4 and 0.6, squared 1.96 and 0.36
    out = few_tasks_update(m, floor=0.0)
    np.testing.assert_allclose(out[0], np.array([0.98, 0.18]) / 1.16)
    np.testing.assert_allclose(out[1], np.array([1.764, 0.036]) / 1.8)


def test_task_framing_is_where_members_agree():
    diff = np.ones((4, 4, 2))
    diff[:2, :2, 1] = 0.1  # demonstrations 0 and 1 agree in framing 1
    diff[2:, 2:, 0] = 0.1  # 2 and 3 agree in framing 0
    m = np.array([[1, 0], [1, 0], [0, 1], [0, 1]], dtype=float)
    np.testing.assert_array_equal(task_framings(m, diff, np.array([0, 1])), [1, 0])


memberships = arrays(np.float64, (6, 6), elements=st.floats(1e-6, 1.0))


@settings(max_examples=60, deadline=None)
@given(memberships, st.sampled_from([0.0, 1e-4, 0.01]))
def test_floor_and_normalize_invariants(m, floor):
    out = floor_and_normalize(m, floor)
    np.testing.assert_allclose(out.sum(axis=1), 1.0)
    assert out.min() >= floor * (1 - 1e-9)


@st.composite
def grouping_problems(draw, n=6, n_framings=2):
    """Memberships (n, n) and symmetric policy differences (n, n, n_framings) with a zero diagonal."""
    d = draw(arrays(np.float64, (n, n, n_framings), elements=st.floats(0.05, 2.0)))
    diff = (d + d.transpose(1, 0, 2)) / 2
    diff[np.arange(n), np.arange(n)] = 0
    m = floor_and_normalize(draw(arrays(np.float64, (n, n), elements=st.floats(1e-3, 1.0))), 1e-4)
    return m, diff


@settings(max_examples=30, deadline=None)
@given(grouping_problems(), st.sampled_from(["paper", "default"]))
def test_grouping_step_keeps_rows_normalized_above_floor(problem, variant):
    m, diff = problem
    config = GroupingConfig() if variant == "paper" else GroupingConfig(
        preference="mean_one", push="inverted", framing_strength=0.2)
    w = framing_preference(diff, config.preference)
    for _ in range(5):
        m, tension = grouping_step(m, diff, w, config)
        np.testing.assert_allclose(m.sum(axis=1), 1.0)
        assert m.min() >= config.floor * (1 - 1e-9)
        assert np.all(np.isfinite(tension))


@settings(max_examples=20, deadline=None)
@given(grouping_problems(), st.permutations(range(6)))
def test_permuting_demonstrations_permutes_the_step(problem, perm):
    m, diff = problem
    perm = np.array(perm)
    config = GroupingConfig(preference="mean_one", push="inverted", framing_strength=0.2)
    w = framing_preference(diff, config.preference)
    out, _ = grouping_step(m, diff, w, config)
    out_p, _ = grouping_step(m[perm], diff[perm][:, perm], w[perm], config)
    np.testing.assert_allclose(out_p, out[perm], rtol=1e-9, atol=1e-12)


def test_tasks_of_settled_memberships_are_the_columns_above_one_half():
    m = np.array([[0.9, 0.05, 0.05, 0.0], [0.8, 0.1, 0.1, 0.0], [0.0, 0.02, 0.97, 0.01], [0.01, 0.0, 0.98, 0.01]])
    columns, labels = tasks_of(m)
    assert columns.tolist() == [0, 2] and labels.tolist() == [0, 0, 1, 1]


def test_a_demonstration_that_joined_no_task_is_not_put_into_another_task():
    # Row 2 has no membership above 0.5; its most probable candidate (3) holds no one else.
    m = np.array([[0.9, 0.05, 0.05, 0.0], [0.85, 0.1, 0.05, 0.0], [0.3, 0.0, 0.3, 0.4], [0.0, 0.02, 0.97, 0.01]])
    columns, labels = tasks_of(m)
    assert columns.tolist() == [0, 2, 3]
    assert labels.tolist() == [0, 0, 2, 1]


def _two_framing_differences(blocks):
    """diff_mnf of shape (n, n, 2) from a block matrix of group distances; framing 1 is worse everywhere."""
    d = np.asarray(blocks, dtype=float)
    np.fill_diagonal(d, 0.0)
    return np.stack([d, d + 1.0], axis=2)


def test_fragments_nearer_each_other_than_any_settled_task_become_one_task():
    # Demonstrations 0-2: a settled task (column 0). 3 and 4 half-settled in column 1, 5 in no task.
    m = np.array([[0.98, 0.01, 0.01], [0.97, 0.02, 0.01], [0.99, 0.0, 0.01],
                  [0.1, 0.5, 0.4], [0.12, 0.48, 0.4], [0.3, 0.3, 0.4]])
    near, far = 0.2, 1.0
    d = np.full((6, 6), far)
    d[:3, :3] = 0.05
    d[3:, 3:] = near
    columns, labels = tasks_of(m)
    assert labels.tolist() == [0, 0, 0, 1, 1, 2]
    joined, labels = join_fragments(m, _two_framing_differences(d), columns, labels)
    assert labels.tolist() == [0, 0, 0, 1, 1, 1]
    assert joined.tolist() == [0, 1]  # the heavier part's column


def test_a_fragment_nearer_a_settled_task_than_the_other_fragment_is_not_joined():
    m = np.array([[0.98, 0.01, 0.01], [0.97, 0.02, 0.01], [0.99, 0.0, 0.01],
                  [0.1, 0.45, 0.45], [0.12, 0.46, 0.42], [0.3, 0.3, 0.4]])
    d = np.full((6, 6), 1.0)
    d[:3, :3] = 0.05
    d[3:5, 3:5] = 0.2
    d[5, :3] = d[:3, 5] = 0.5  # demonstration 5 is nearer the settled task than the fragment 3-4
    columns, labels = tasks_of(m)
    joined, labels = join_fragments(m, _two_framing_differences(d), columns, labels)
    assert labels.tolist() == [0, 0, 0, 1, 1, 2]
    assert joined.tolist() == columns.tolist()


def test_nothing_is_joined_when_no_task_has_settled():
    m = np.full((4, 4), 0.25)
    m[np.arange(4), np.arange(4)] = 0.4
    m = m / m.sum(axis=1, keepdims=True)
    columns, labels = tasks_of(m)
    joined, joined_labels = join_fragments(m, _two_framing_differences(np.full((4, 4), 0.01)), columns, labels)
    assert joined.tolist() == columns.tolist() and joined_labels.tolist() == labels.tolist()


def test_settled_memberships_are_left_as_they_are():
    m = np.array([[0.9, 0.05, 0.05, 0.0], [0.8, 0.1, 0.1, 0.0], [0.0, 0.02, 0.97, 0.01], [0.01, 0.0, 0.98, 0.01]])
    d = _two_framing_differences(np.full((4, 4), 0.01))  # even when all are alike
    columns, labels = tasks_of(m)
    joined, joined_labels = join_fragments(m, d, columns, labels)
    assert joined.tolist() == columns.tolist() and joined_labels.tolist() == labels.tolist()


def _demonstration(kind, rng, n=80):
    """A constructed demonstration: a circle round the origin, or a straight stroke to the right."""
    from imitlang.learning.demonstration import Demonstration

    s = np.linspace(0, 1, n)[:, None]
    if kind == "circle":
        a = 2 * np.pi * 1.5 * s[:, 0] + rng.uniform(0, 2 * np.pi)
        positions = np.c_[np.cos(a), np.sin(a)]
    else:
        positions = np.c_[3 * s[:, 0], np.zeros(n)] + rng.uniform(-1, 1, 2)
    return Demonstration(positions + 0.01 * rng.standard_normal((n, 2)), rng.uniform(-1, 1, 2), np.ones(1))


def test_group_joins_the_fragments_of_its_final_memberships():
    """``group`` with ``join_fragments`` is ``join_fragments`` of what the steps end in (constructed data)."""
    import dataclasses

    from imitlang.learning.grouping import group

    rng = np.random.default_rng(0)
    demos = [_demonstration(kind, rng) for kind in ["circle"] * 4 + ["stroke"] * 4]
    config = GroupingConfig(compare_points=20, steps=3, join_fragments=False)  # too few steps to settle
    plain = group(demos, config, np.random.default_rng(1))
    joined = group(demos, dataclasses.replace(config, join_fragments=True), np.random.default_rng(1))
    columns, labels = join_fragments(plain.memberships, plain.differences, plain.columns, plain.labels)
    np.testing.assert_array_equal(joined.columns, columns)
    np.testing.assert_array_equal(joined.labels, labels)
    np.testing.assert_array_equal(joined.memberships, plain.memberships)


def test_policy_differences_are_the_printed_pairwise_comparison():
    """diff_mnf against the plain loop over pairs (II-C): 10 points of m, their nearest samples of n."""
    from scipy.spatial import cKDTree

    from imitlang.learning.framing import FRAMINGS
    from imitlang.learning.grouping import _compare_indices, policy_differences

    rng = np.random.default_rng(2)
    demos = [_demonstration(kind, rng, n=int(rng.integers(12, 60))) for kind in ["circle", "stroke"] * 3]
    diff = policy_differences(demos, FRAMINGS, velocity_weight=5.0, compare_points=10)
    for f, framing in enumerate(FRAMINGS):
        for m, dm in enumerate(demos):
            idx = _compare_indices(dm.n_samples, 10)
            for n, dn in enumerate(demos):
                if n == m:
                    assert diff[m, n, f] == 0.0
                    continue
                _, nearest = cKDTree(dn.task_space(framing, 5.0)).query(dm.task_space(framing, 5.0)[idx])
                expected = np.mean(np.sum((dm.outputs[idx] - dn.outputs[nearest]) ** 2, axis=1))
                assert diff[m, n, f] == pytest.approx(expected, rel=1e-12)
