"""The measures of "what works means"."""

import numpy as np
import pytest

from imitlang.evaluation.metrics import adjusted_rand_index, reproduction_quality
from imitlang.world.shapes import distance_to_outline, outline, shape_scale, stroke, winding_angle


def test_adjusted_rand_index():
    assert adjusted_rand_index([0, 0, 1, 1], [5, 5, 7, 7]) == 1.0
    assert adjusted_rand_index(list("aabbcc"), [2, 2, 0, 0, 1, 1]) == 1.0
    # A worked example: truth {0,1,2},{3,4,5}; found {0,1},{2,3},{4,5}.
    # pairs together in both: 2; in truth: 6; in found: 3; of 15 pairs.
    expected = (2 - 6 * 3 / 15) / ((6 + 3) / 2 - 6 * 3 / 15)
    assert abs(adjusted_rand_index([0, 0, 0, 1, 1, 1], [0, 0, 1, 1, 2, 2]) - expected) < 1e-12


def test_adjusted_rand_index_is_scikit_learn_s():
    """The same value as sklearn.metrics.adjusted_rand_score on random labelings, string and integer labels,
    one item up; two labelings of different lengths are refused."""
    from sklearn.metrics import adjusted_rand_score

    rng = np.random.default_rng(8)
    for trial in range(300):
        n = int(rng.integers(1, 60))
        truth, found = rng.integers(0, int(rng.integers(1, 8)), n), rng.integers(0, int(rng.integers(1, 8)), n)
        if trial % 3 == 0:
            truth = np.array(list("abcdefg"))[truth]
        assert adjusted_rand_index(truth, found) == adjusted_rand_score(truth, found)
    with pytest.raises(ValueError, match="same items"):
        adjusted_rand_index([0, 1], [0, 1, 2])


def test_winding_and_outline_direction():
    ccw = outline("circle", 1.0, (0, 0), "ccw")
    assert abs(winding_angle(np.vstack([ccw, ccw[:1]]), (0, 0)) - 2 * np.pi) < 1e-9
    cw = outline("square", 2.0, (1, 1), "cw")
    assert abs(winding_angle(np.vstack([cw, cw[:1]]), (1, 1)) + 2 * np.pi) < 1e-9


def _broadcast_distance(points, outline_points, closed):
    """The distance to a polyline by broadcasting every point against every segment (the plain formula)."""
    a = outline_points if closed else outline_points[:-1]
    b = np.roll(outline_points, -1, axis=0) if closed else outline_points[1:]
    ab = b - a
    ap = points[:, None, :] - a[None, :, :]
    t = np.clip(np.einsum("pvd,vd->pv", ap, ab) / np.maximum(np.einsum("vd,vd->v", ab, ab), 1e-300), 0.0, 1.0)
    return np.min(np.linalg.norm(points[:, None, :] - (a[None] + t[..., None] * ab[None]), axis=2), axis=1)


def test_distance_to_outline_is_the_plain_formula_bit_for_bit():
    """The compiled distance gives the broadcast formula's values exactly, for closed outlines and open strokes
    of every shape; by hand: a vertex, a point on an edge, a point beyond an open stroke's end."""
    rng = np.random.default_rng(7)
    for trial in range(100):
        shape = ["circle", "square", "triangle", "pentagon", "figure_eight"][trial % 5]
        ideal = outline(shape, rng.uniform(0.1, 2.0), rng.normal(size=2), "ccw", int(rng.integers(3, 500)))
        points = 2.0 * rng.normal(size=(int(rng.integers(1, 300)), 2))
        for closed in (True, False):
            np.testing.assert_array_equal(distance_to_outline(points, ideal, closed),
                                          _broadcast_distance(points, ideal, closed))
    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    np.testing.assert_allclose(distance_to_outline(np.array([[0.0, 0.0], [0.5, 0.2], [-0.3, 0.5]]), square),
                               [0.0, 0.2, 0.3], atol=1e-15)
    assert distance_to_outline(np.array([[0.0, 2.0]]), square, closed=False)[0] == pytest.approx(1.0)


TRIANGLE_SCALE = 1.0 / np.sqrt(3)  # shape_scale("triangle", 1.0)


def test_reproduction_quality_success_and_failures():
    ideal = outline("triangle", 1.0, (0, 0), "cw")
    two_laps = np.vstack([ideal, ideal, ideal[:1]])
    good = reproduction_quality(two_laps, ideal, (0, 0), TRIANGLE_SCALE, "cw")
    assert good.success and good.error < 1e-9 and good.laps < -1.9
    wrong_way = reproduction_quality(two_laps[::-1], ideal, (0, 0), TRIANGLE_SCALE, "cw")
    assert not wrong_way.success and not wrong_way.direction_correct
    far = reproduction_quality(two_laps + 5.0, ideal, (0, 0), TRIANGLE_SCALE, "cw")
    assert not far.reached and not far.success
    inside = reproduction_quality(np.vstack([ideal[:1], 0.3 * two_laps]), ideal, (0, 0), TRIANGLE_SCALE, "cw")
    assert not inside.success  # circling inside the triangle, as the paper's fig. 3


def _noisy(path, rng, sd=0.01):
    return path + sd * rng.standard_normal(path.shape)


def test_a_figure_eight_is_judged_by_progress_along_its_outline():
    """Winding round its centre is zero for a figure-eight; going along it twice is two laps."""
    rng = np.random.default_rng(0)
    ideal = outline("figure_eight", 1.0, (0, 0), "ccw")
    scale = shape_scale("figure_eight", 1.0)
    approach = np.linspace([0.0, -2.0], ideal[0], 30)
    good = _noisy(np.vstack([approach, ideal, ideal]), rng)
    assert abs(winding_angle(good[30:], (0, 0))) < np.pi  # no winding to speak of
    q = reproduction_quality(good, ideal, (0, 0), scale, "ccw", "progress")
    assert q.success and 1.9 < q.laps < 2.2
    backwards = reproduction_quality(good[::-1], ideal, (0, 0), scale, "ccw", "progress")
    assert not backwards.success and not backwards.direction_correct
    right_lobe = np.vstack([ideal[300:], ideal[:100]])
    one_lobe = np.vstack([approach, np.tile(right_lobe, (4, 1))])  # round the right lobe only, four times
    assert not reproduction_quality(one_lobe, ideal, (0, 0), scale, "ccw", "progress").success


def test_an_open_stroke_succeeds_from_its_start_to_its_end():
    rng = np.random.default_rng(1)
    ideal = stroke("pentagon", 1.0, (0, 0), "cw", extent=0.7)
    scale = shape_scale("pentagon", 1.0)
    approach = np.linspace([0.0, -2.0], ideal[0], 30)
    whole = reproduction_quality(_noisy(np.vstack([approach, ideal]), rng), ideal, (0, 0), scale, "cw", "stroke")
    assert whole.success and whole.laps > 0.95
    half = reproduction_quality(_noisy(np.vstack([approach, ideal[: len(ideal) // 2]]), rng), ideal, (0, 0),
                                scale, "cw", "stroke")
    assert not half.success  # stopped half way
    late = reproduction_quality(_noisy(ideal[len(ideal) // 2:], rng), ideal, (0, 0), scale, "cw", "stroke")
    assert not late.success  # joined it half way
    backwards = reproduction_quality(_noisy(ideal[::-1], rng), ideal, (0, 0), scale, "cw", "stroke")
    assert not backwards.success


def test_new_shapes_have_their_size_and_an_even_outline():
    pentagon = outline("pentagon", 1.0, (0, 0))
    side = np.linalg.norm(np.diff(np.vstack([pentagon, pentagon[:1]]), axis=0), axis=1).sum() / 5
    assert side == pytest.approx(1.0, rel=1e-3)
    assert np.linalg.norm(pentagon, axis=1).max() == pytest.approx(shape_scale("pentagon", 1.0), rel=1e-6)
    eight = outline("figure_eight", 2.0, (1, 1))
    steps = np.linalg.norm(np.diff(eight, axis=0), axis=1)
    assert steps.std() < 1e-3 * steps.mean()
    assert eight[:, 0].max() == pytest.approx(3.0) and eight[:, 0].min() == pytest.approx(-1.0, abs=1e-3)
    cw = outline("figure_eight", 2.0, (0, 0), "cw")
    assert cw[1, 1] < 0 < eight[1, 1] - 1  # the right lobe taken the other way round
