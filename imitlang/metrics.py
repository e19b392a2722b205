"""What "works" means, measured (SPEC): grouping, framing, context, selection, reproduction.

Reproduction success: the reproduced path must reach the task's ideal shape
(come within ``reach`` shape radii of its outline), then stay close to it
(median distance to the outline under ``tolerance`` shape radii) while going
round it in the demonstrated direction for at least ``min_laps`` laps.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .shapes import distance_to_outline, shape_scale, winding_angle

__all__ = ["adjusted_rand_index", "ReproductionQuality", "reproduction_quality"]


def adjusted_rand_index(truth, predicted) -> float:
    """Adjusted Rand index of two labelings of the same items (Hubert and Arabie 1985).

    1 for the same partition, about 0 for a random one
    (``sklearn.metrics.adjusted_rand_score``).
    """
    from sklearn.metrics import adjusted_rand_score  # scikit-learn takes seconds to import: only when asked

    truth, predicted = np.asarray(truth), np.asarray(predicted)
    if truth.shape != predicted.shape:
        raise ValueError("both labelings must label the same items")
    return float(adjusted_rand_score(truth, predicted))


@dataclass(frozen=True)
class ReproductionQuality:
    """How well a reproduced path traces the ideal shape.

    Attributes
    ----------
    reached : bool
        The path came within ``reach`` shape radii of the outline.
    error : float
        Median distance to the outline after reaching it, in shape radii
        (``inf`` when never reached).
    laps : float
        Signed laps around the shape centre after reaching it (positive
        counter-clockwise).
    direction_correct : bool
    success : bool
    """

    reached: bool
    error: float
    laps: float
    direction_correct: bool
    success: bool


def reproduction_quality(
    path: np.ndarray,
    outline_points: np.ndarray,
    center: np.ndarray,
    shape: str,
    size: float,
    direction: str,
    reach: float = 0.25,
    tolerance: float = 0.2,
    min_laps: float = 1.0,
) -> ReproductionQuality:
    """Score a reproduction against the ideal shape (SPEC, "What works means").

    Parameters
    ----------
    path : array, shape (n_ticks, 2)
        Absolute hand positions of the reproduction.
    outline_points : array, shape (n_vertices, 2)
        The ideal outline in absolute coordinates for this scene.
    center : array, shape (2,)
        The shape's centre in absolute coordinates.
    shape, size, direction
        As in the task spec.
    """
    scale = shape_scale(shape, size)
    distance = distance_to_outline(np.asarray(path, dtype=float), outline_points) / scale
    close = np.flatnonzero(distance < reach)
    if len(close) == 0:
        return ReproductionQuality(False, float("inf"), 0.0, False, False)
    after = path[close[0]:]
    error = float(np.median(distance[close[0]:]))
    laps = winding_angle(after, center) / (2 * np.pi)
    sign = 1.0 if direction == "ccw" else -1.0
    direction_correct = bool(sign * laps > 0)
    success = bool(error < tolerance and sign * laps >= min_laps)
    return ReproductionQuality(True, error, float(laps), direction_correct, success)
