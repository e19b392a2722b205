"""The measures of "what works means"."""

import numpy as np

from imitlang.metrics import adjusted_rand_index, reproduction_quality
from imitlang.shapes import outline, winding_angle


def test_adjusted_rand_index():
    assert adjusted_rand_index([0, 0, 1, 1], [5, 5, 7, 7]) == 1.0
    assert adjusted_rand_index(list("aabbcc"), [2, 2, 0, 0, 1, 1]) == 1.0
    # A worked example: truth {0,1,2},{3,4,5}; found {0,1},{2,3},{4,5}.
    # pairs together in both: 2; in truth: 6; in found: 3; of 15 pairs.
    expected = (2 - 6 * 3 / 15) / ((6 + 3) / 2 - 6 * 3 / 15)
    assert abs(adjusted_rand_index([0, 0, 0, 1, 1, 1], [0, 0, 1, 1, 2, 2]) - expected) < 1e-12


def test_winding_and_outline_direction():
    ccw = outline("circle", 1.0, (0, 0), "ccw")
    assert abs(winding_angle(np.vstack([ccw, ccw[:1]]), (0, 0)) - 2 * np.pi) < 1e-9
    cw = outline("square", 2.0, (1, 1), "cw")
    assert abs(winding_angle(np.vstack([cw, cw[:1]]), (1, 1)) + 2 * np.pi) < 1e-9


def test_reproduction_quality_success_and_failures():
    ideal = outline("triangle", 1.0, (0, 0), "cw")
    two_laps = np.vstack([ideal, ideal, ideal[:1]])
    good = reproduction_quality(two_laps, ideal, (0, 0), "triangle", 1.0, "cw")
    assert good.success and good.error < 1e-9 and good.laps < -1.9
    wrong_way = reproduction_quality(two_laps[::-1], ideal, (0, 0), "triangle", 1.0, "cw")
    assert not wrong_way.success and not wrong_way.direction_correct
    far = reproduction_quality(two_laps + 5.0, ideal, (0, 0), "triangle", 1.0, "cw")
    assert not far.reached and not far.success
    inside = reproduction_quality(np.vstack([ideal[:1], 0.3 * two_laps]), ideal, (0, 0), "triangle", 1.0, "cw")
    assert not inside.success  # circling inside the triangle, as the paper's fig. 3
