"""What "works" means, measured (SPEC): grouping, framing, context, selection, reproduction.

Reproduction success: the reproduced path must reach the task's ideal shape
(come within ``reach`` shape radii of its outline), then stay close to it
(median distance to the outline under ``tolerance`` shape radii) while going
the demonstrated way along it (:func:`imitlang.world.shapes.trace_measure`):

* a convex cyclic shape: round its centre in the demonstrated direction for
  at least ``min_laps`` laps (winding);
* the figure-eight, whose winding round its centre is zero: along its
  outline, in the traced direction, for at least ``min_laps`` laps (progress);
* an open stroke: from near its start (within its first ``stroke_start``) to
  at least ``stroke_end`` of the way to its end.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from imitlang.world.shapes import OutlineTracker, distance_to_outline, winding_angle

__all__ = ["adjusted_rand_index", "ReproductionQuality", "reproduction_quality"]


def adjusted_rand_index(truth, predicted) -> float:
    """Adjusted Rand index of two labelings of the same items (Hubert and Arabie 1985).

    1 for the same partition, about 0 for a random one. Computed from the
    pairs of items, in integers, as ``sklearn.metrics.adjusted_rand_score``
    does (the same value), without importing scikit-learn for one formula.

    Parameters
    ----------
    truth, predicted : array-like, shape (n_items,)
        Labels of any kind.

    References
    ----------
    .. [1] Hubert, L., Arabie, P. (1985). Comparing partitions. Journal of
       Classification 2(1).
    """
    truth, predicted = np.asarray(truth), np.asarray(predicted)
    if truth.shape != predicted.shape or truth.ndim != 1:
        raise ValueError("both labelings must label the same items")
    n = len(truth)
    if n == 0:
        return 1.0
    rows = np.unique(truth, return_inverse=True)[1].ravel()
    columns = np.unique(predicted, return_inverse=True)[1].ravel()
    contingency = np.zeros((rows.max() + 1, columns.max() + 1), dtype=np.int64)
    np.add.at(contingency, (rows, columns), 1)
    same_in_both = int((contingency ** 2).sum())
    same_in_truth_only = int((contingency.T @ contingency.sum(axis=1)).sum()) - same_in_both
    same_in_predicted_only = int((contingency @ contingency.sum(axis=0)).sum()) - same_in_both
    together, apart = same_in_both - n, n * n - same_in_predicted_only - same_in_truth_only - same_in_both
    if same_in_truth_only == 0 and same_in_predicted_only == 0:
        return 1.0
    return 2.0 * (together * apart - same_in_truth_only * same_in_predicted_only) / (
        (together + same_in_truth_only) * (same_in_truth_only + apart)
        + (together + same_in_predicted_only) * (same_in_predicted_only + apart))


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
        How far along it went after reaching it: signed laps round the
        centre (winding, positive counter-clockwise) or along the outline
        (progress, positive in the tracing direction); for an open stroke,
        the farthest fraction of it reached after joining it near its start
        (:meth:`imitlang.world.shapes.OutlineTracker.reach_along`).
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
    scale: float,
    direction: str = "ccw",
    measure: str = "winding",
    reach: float = 0.25,
    tolerance: float = 0.2,
    min_laps: float = 1.0,
    stroke_start: float = 0.25,
    stroke_end: float = 0.9,
) -> ReproductionQuality:
    """Score a reproduction against the ideal shape (SPEC, "What works means").

    Parameters
    ----------
    path : array, shape (n_ticks, 2)
        Absolute hand positions of the reproduction.
    outline_points : array, shape (n_vertices, 2)
        The ideal outline (or open stroke) in absolute coordinates for this
        scene, in tracing order.
    center : array, shape (2,)
        The shape's centre in absolute coordinates.
    scale : float
        The shape's radius (:func:`imitlang.world.shapes.shape_scale`).
    direction : {"ccw", "cw"}
    measure : {"winding", "progress", "stroke"}
    """
    path = np.asarray(path, dtype=float)
    closed = measure != "stroke"
    distance = distance_to_outline(path, outline_points, closed) / scale
    close = np.flatnonzero(distance < reach)
    if len(close) == 0:
        return ReproductionQuality(False, float("inf"), 0.0, False, False)
    error = float(np.median(distance[close[0]:]))
    if measure == "winding":
        laps = winding_angle(path[close[0]:], center) / (2 * np.pi)
        sign = 1.0 if direction == "ccw" else -1.0
        direction_correct = bool(sign * laps > 0)
        return ReproductionQuality(True, error, float(laps), direction_correct,
                                   bool(error < tolerance and sign * laps >= min_laps))
    tracker = OutlineTracker(outline_points, scale, closed, reach).update(path)
    if measure == "progress":
        laps = tracker.laps
        return ReproductionQuality(True, error, float(laps), bool(laps > 0),
                                   bool(error < tolerance and laps >= min_laps))
    if measure != "stroke":
        raise ValueError(f"measure must be 'winding', 'progress' or 'stroke', not {measure!r}")
    covered = tracker.reach_along(stroke_start)
    return ReproductionQuality(True, error, float(covered), bool(covered > stroke_start),
                               bool(error < tolerance and covered >= stroke_end))
