"""Ideal shapes of the tasks, as closed polylines in the task's frame.

A shape is a closed outline traced in a direction (``"ccw"`` or ``"cw"``).
Both the demonstrator (which draws the shape with human noise) and the
reproduction metric (which measures how far a path is from it) use these.
"""

from __future__ import annotations

import numpy as np

__all__ = ["outline", "distance_to_outline", "winding_angle", "shape_scale", "laps_traced", "LapCounter"]


def _vertices(shape: str, size: float) -> np.ndarray:
    """Corners of a polygonal shape centred at the origin, counter-clockwise."""
    if shape == "square":
        h = size / 2
        return np.array([[h, -h], [h, h], [-h, h], [-h, -h]])
    if shape == "triangle":
        # Equilateral, side ``size``, centroid at the origin, apex up.
        r = size / np.sqrt(3)
        angles = np.pi / 2 + np.array([0, 2, 4]) * np.pi / 3
        return r * np.column_stack([np.cos(angles), np.sin(angles)])
    raise ValueError(f"unknown polygonal shape {shape!r}")


def outline(shape: str, size: float, center, direction: str = "ccw", n_points: int = 400) -> np.ndarray:
    """Evenly spaced points along a closed shape outline.

    Parameters
    ----------
    shape : {"circle", "square", "triangle"}
    size : float
        Circle radius, square side, or triangle side.
    center : array-like, shape (2,)
        Centre of the shape in its frame.
    direction : {"ccw", "cw"}
        Order in which the outline is traced.
    n_points : int
        Number of points returned.

    Returns
    -------
    points : array, shape (n_points, 2)
        The outline, starting at the point of angle 0 (circle) or at the first
        corner (polygons), in tracing order; the last point is not repeated.
    """
    if direction not in ("ccw", "cw"):
        raise ValueError(f"direction must be 'ccw' or 'cw', not {direction!r}")
    s = np.linspace(0.0, 1.0, n_points, endpoint=False)
    if shape == "circle":
        angle = 2 * np.pi * s
        points = size * np.column_stack([np.cos(angle), np.sin(angle)])
    else:
        corners = _vertices(shape, size)
        closed = np.vstack([corners, corners[:1]])
        seg = np.linalg.norm(np.diff(closed, axis=0), axis=1)
        cum = np.concatenate([[0.0], np.cumsum(seg)]) / seg.sum()
        points = np.column_stack([np.interp(s, cum, closed[:, 0]), np.interp(s, cum, closed[:, 1])])
    if direction == "cw":
        points = points[::-1]
        points = np.roll(points, 1, axis=0)
    return points + np.asarray(center, dtype=float)


def shape_scale(shape: str, size: float) -> float:
    """Typical radius of a shape: the unit in which reproduction error is measured."""
    if shape == "circle":
        return float(size)
    if shape == "square":
        return float(size) / 2
    return float(size) / np.sqrt(3)


def distance_to_outline(points: np.ndarray, outline_points: np.ndarray) -> np.ndarray:
    """Distance of each point to a closed polyline.

    Parameters
    ----------
    points : array, shape (n_points, 2)
    outline_points : array, shape (n_vertices, 2)
        Closed polyline; the last vertex connects back to the first.

    Returns
    -------
    distance : array, shape (n_points,)
    """
    a = outline_points
    b = np.roll(outline_points, -1, axis=0)
    ab = b - a  # (n_vertices, 2)
    ap = points[:, None, :] - a[None, :, :]  # (n_points, n_vertices, 2)
    denom = np.maximum(np.einsum("vd,vd->v", ab, ab), 1e-300)
    t = np.clip(np.einsum("pvd,vd->pv", ap, ab) / denom, 0.0, 1.0)
    closest = a[None] + t[..., None] * ab[None]
    return np.min(np.linalg.norm(points[:, None, :] - closest, axis=2), axis=1)


def winding_angle(points: np.ndarray, center) -> float:
    """Total signed angle swept around ``center`` by a path, in radians.

    Positive for counter-clockwise motion; ``2 pi`` per full lap.

    Parameters
    ----------
    points : array, shape (n_points, 2)
    center : array-like, shape (2,)
    """
    rel = np.asarray(points, dtype=float) - np.asarray(center, dtype=float)
    if len(rel) < 2:
        return 0.0
    angle = np.arctan2(rel[:, 1], rel[:, 0])
    return float(np.sum(np.angle(np.exp(1j * np.diff(angle)))))


def laps_traced(path: np.ndarray, center, outline_points: np.ndarray, scale: float, reach: float = 0.25) -> float:
    """Laps (unsigned) a path has gone round ``center`` since it first came near the outline.

    Parameters
    ----------
    path : array, shape (n_points, 2)
    center : array-like, shape (2,)
    outline_points : array, shape (n_vertices, 2)
    scale : float
        The shape's radius (:func:`shape_scale`).
    reach : float
        "Near": within this many radii of the outline.
    """
    path = np.asarray(path, dtype=float)
    near = np.flatnonzero(distance_to_outline(path, outline_points) < reach * scale)
    return 0.0 if len(near) == 0 else abs(winding_angle(path[near[0]:], center)) / (2 * np.pi)


class LapCounter:
    """:func:`laps_traced` of a path that grows, looking only at what was added since the last call.

    A reproduction checks its laps every few ticks; recomputing them over the
    whole path each time would cost a distance to the outline for every
    point of the path at every check.

    Parameters
    ----------
    center : array-like, shape (2,)
    outline_points : array, shape (n_vertices, 2)
    scale : float
    reach : float
        As :func:`laps_traced`.
    """

    def __init__(self, center, outline_points: np.ndarray, scale: float, reach: float = 0.25) -> None:
        self.center = np.asarray(center, dtype=float)
        self.outline_points = np.asarray(outline_points, dtype=float)
        self.radius = reach * scale
        self._seen = 0
        self._first: int | None = None
        self._angle = 0.0

    def update(self, path: np.ndarray) -> float:
        """Laps (unsigned) of ``path`` (shape (n, 2), the earlier path with points added) since it came near."""
        path = np.asarray(path, dtype=float)
        if self._first is None:
            near = np.flatnonzero(distance_to_outline(path[self._seen:], self.outline_points) < self.radius)
            if len(near) == 0:
                self._seen = len(path)
                return 0.0
            self._first = start = self._seen + int(near[0])
        else:
            start = self._seen - 1  # the step from the last point seen
        self._angle += winding_angle(path[start:], self.center)
        self._seen = len(path)
        return abs(self._angle) / (2 * np.pi)
