"""What "works" means, measured (SPEC): grouping, framing, context, selection, reproduction.

Reproduction success: the reproduced path must reach the task's ideal shape
(come within ``reach`` shape radii of its outline), then stay close to it
(median distance to the outline under ``tolerance`` shape radii) while going
round it in the demonstrated direction for at least ``min_laps`` laps.
"""

from __future__ import annotations

from dataclasses import dataclass
from math import comb

import numpy as np

from .shapes import distance_to_outline, shape_scale, winding_angle

__all__ = ["adjusted_rand_index", "ReproductionQuality", "reproduction_quality", "majority_labels"]


def adjusted_rand_index(truth, predicted) -> float:
    """Adjusted Rand index of two labelings of the same items (Hubert and Arabie)."""
    truth = np.asarray(truth)
    predicted = np.asarray(predicted)
    if truth.shape != predicted.shape:
        raise ValueError("both labelings must label the same items")
    _, a = np.unique(truth, return_inverse=True)
    _, b = np.unique(predicted, return_inverse=True)
    table = np.zeros((a.max() + 1, b.max() + 1), dtype=int)
    np.add.at(table, (a, b), 1)
    pairs = sum(comb(int(v), 2) for v in table.ravel())
    rows = sum(comb(int(v), 2) for v in table.sum(axis=1))
    cols = sum(comb(int(v), 2) for v in table.sum(axis=0))
    total = comb(len(truth), 2)
    if total == 0:
        return 1.0
    expected = rows * cols / total
    maximum = (rows + cols) / 2
    if maximum == expected:
        return 1.0
    return float((pairs - expected) / (maximum - expected))


def majority_labels(found: np.ndarray, truth: list[str], n_found: int) -> list[str | None]:
    """The true task most members of each found task belong to (None if empty)."""
    out: list[str | None] = []
    for t in range(n_found):
        names = [truth[i] for i in np.flatnonzero(np.asarray(found) == t)]
        out.append(max(set(names), key=names.count) if names else None)
    return out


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
