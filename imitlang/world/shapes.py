"""Ideal shapes of the tasks, as polylines in the task's frame, and how far a path has gone along one.

A shape is an outline traced in a direction (``"ccw"`` or ``"cw"``): round
and round (cyclic), or once from a start point to an end point, like a
letter (an open stroke, the first ``extent`` of the outline). Both the
demonstrator (which draws the shape with human noise) and the reproduction
metric and stop rule (which measure how far a path is from it and how far it
has gone along it) use these.

How far a path has gone is measured in one of three ways (:func:`trace_measure`):

* ``"winding"``: laps round the shape's centre (convex cyclic shapes:
  circle, square, triangle, pentagon), :func:`winding_angle`;
* ``"progress"``: laps along the outline itself (the figure-eight, whose
  winding round its centre is zero), :class:`OutlineTracker`;
* ``"stroke"``: the fraction of an open stroke covered, from its start
  towards its end, :class:`OutlineTracker`.
"""

from __future__ import annotations

import numpy as np

from imitlang.numerics.jit import njit

__all__ = ["SHAPES", "outline", "stroke", "distance_to_outline", "winding_angle", "shape_scale", "laps_traced",
           "LapCounter", "trace_measure", "OutlineTracker"]

#: The shapes a task may trace.
SHAPES = ("circle", "square", "triangle", "pentagon", "figure_eight")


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
    if shape == "pentagon":
        # Regular, side ``size``, centre at the origin, apex up.
        r = size / (2 * np.sin(np.pi / 5))
        angles = np.pi / 2 + np.arange(5) * 2 * np.pi / 5
        return r * np.column_stack([np.cos(angles), np.sin(angles)])
    raise ValueError(f"unknown polygonal shape {shape!r}")


def _figure_eight(size: float, n_points: int) -> np.ndarray:
    """The lemniscate of Gerono ``(a cos t, a sin t cos t)``, half-width ``a = size``, evenly spaced by arc
    length from ``(a, 0)``: the right lobe counter-clockwise, then the left lobe clockwise."""
    t = np.linspace(0.0, 2 * np.pi, 20 * n_points + 1)
    dense = size * np.column_stack([np.cos(t), np.sin(t) * np.cos(t)])
    cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(dense, axis=0), axis=1))])
    s = np.linspace(0.0, cum[-1], n_points, endpoint=False)
    return np.column_stack([np.interp(s, cum, dense[:, 0]), np.interp(s, cum, dense[:, 1])])


def outline(shape: str, size: float, center, direction: str = "ccw", n_points: int = 400) -> np.ndarray:
    """Evenly spaced points along a closed shape outline.

    Parameters
    ----------
    shape : {"circle", "square", "triangle", "pentagon", "figure_eight"}
    size : float
        Circle radius; square, triangle or pentagon side; the figure-eight's half-width.
    center : array-like, shape (2,)
        Centre of the shape in its frame.
    direction : {"ccw", "cw"}
        Order in which the outline is traced (for the figure-eight, the
        direction of its right lobe).
    n_points : int
        Number of points returned.

    Returns
    -------
    points : array, shape (n_points, 2)
        The outline, starting at the point of angle 0 (circle, figure-eight) or
        at the first corner (polygons), in tracing order; the last point is not
        repeated.
    """
    if direction not in ("ccw", "cw"):
        raise ValueError(f"direction must be 'ccw' or 'cw', not {direction!r}")
    s = np.linspace(0.0, 1.0, n_points, endpoint=False)
    if shape == "circle":
        angle = 2 * np.pi * s
        points = size * np.column_stack([np.cos(angle), np.sin(angle)])
    elif shape == "figure_eight":
        points = _figure_eight(size, n_points)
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


def stroke(shape: str, size: float, center, direction: str = "ccw", extent: float = 1.0,
           n_points: int = 400) -> np.ndarray:
    """The path a task traces: the whole outline (``extent`` 1), or its first ``extent`` as an open stroke.

    Returns
    -------
    points : array, shape (n, 2)
        ``n_points`` for the whole outline (closed: the last point joins the
        first); for an open stroke, its points from start to end.
    """
    points = outline(shape, size, center, direction, n_points)
    if extent >= 1.0:
        return points
    if not 0.0 < extent:
        raise ValueError(f"extent must be in (0, 1], got {extent}")
    return points[: max(2, int(round(extent * n_points)) + 1)]


def shape_scale(shape: str, size: float) -> float:
    """Typical radius of a shape: the unit in which reproduction error is measured."""
    if shape == "circle":
        return float(size)
    if shape == "square":
        return float(size) / 2
    if shape == "triangle":
        return float(size) / np.sqrt(3)
    if shape == "pentagon":
        return float(size) / (2 * np.sin(np.pi / 5))
    if shape == "figure_eight":
        return float(size) / 2  # a lobe's radius
    raise ValueError(f"unknown shape {shape!r}")


def distance_to_outline(points: np.ndarray, outline_points: np.ndarray, closed: bool = True) -> np.ndarray:
    """Distance of each point to a polyline.

    Parameters
    ----------
    points : array, shape (n_points, 2)
    outline_points : array, shape (n_vertices, 2)
    closed : bool
        The last vertex connects back to the first (an outline), or not (an open stroke).

    Returns
    -------
    distance : array, shape (n_points,)
    """
    a = outline_points if closed else outline_points[:-1]
    b = np.roll(outline_points, -1, axis=0) if closed else outline_points[1:]
    ab = b - a  # (n_vertices, 2)
    denom = np.maximum(np.einsum("vd,vd->v", ab, ab), 1e-300)
    return _distance_to_segments(np.ascontiguousarray(points, dtype=float), np.ascontiguousarray(a, dtype=float),
                                 np.ascontiguousarray(ab, dtype=float), denom)


@njit
def _distance_to_segments(points, a, ab, denom):
    """Distance of each point (n, 2) to the nearest segment ``a + t ab``, t in [0, 1] ((v, 2) each;
    ``denom`` (v,) the squared lengths): the projection clipped to the segment, compiled, point by point."""
    n, v = points.shape[0], a.shape[0]
    out = np.empty(n)
    for p in range(n):
        best = np.inf
        px, py = points[p, 0], points[p, 1]
        for s in range(v):
            t = ((px - a[s, 0]) * ab[s, 0] + (py - a[s, 1]) * ab[s, 1]) / denom[s]
            t = min(max(t, 0.0), 1.0)
            dx = px - (a[s, 0] + t * ab[s, 0])
            dy = py - (a[s, 1] + t * ab[s, 1])
            best = min(best, np.sqrt(dx * dx + dy * dy))
        out[p] = best
    return out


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


def trace_measure(shape: str, open_stroke: bool = False) -> str:
    """How a path's way along a shape is measured: ``"winding"``, ``"progress"`` or ``"stroke"``."""
    if open_stroke:
        return "stroke"
    return "progress" if shape == "figure_eight" else "winding"


class OutlineTracker:
    """Where a growing path is along an outline, and how far it has gone along it.

    From the first point within ``reach`` shape radii of the outline, each
    new point of the path is placed at the nearest outline point within a
    window of the previous place (a tenth of the outline either way), so that
    a crossing (the figure-eight's centre) does not make it jump to the other
    branch. When no point of the window is within ``reach`` but some other
    part of the outline is, the path has joined the outline elsewhere (an
    approach that crossed it before going to its start): the place jumps
    there and a new run begins, the jump counting as no progress.

    Progress is counted in outline lengths, positive in the tracing
    direction, within a run: going round one lobe of a figure-eight, the path
    meets the outline at the crossing from the other branch, so that each
    loop is a run of half a lap. On a closed outline progress wraps round
    (:attr:`laps`, the longest run's). On an open stroke, a run covers it
    from the lowest place it went back to (an approach that met the stroke
    before its start and followed it back there) to the farthest place it
    reached after that (:meth:`reach_along`), so that going the wrong way
    along the stroke covers nothing.

    Parameters
    ----------
    outline_points : array, shape (n_vertices, 2)
        In tracing order (:func:`stroke`).
    scale : float
        The shape's radius (:func:`shape_scale`).
    closed : bool
    reach : float
    window : float
        Fraction of the outline searched either side of the previous place.
    """

    def __init__(self, outline_points: np.ndarray, scale: float, closed: bool = True, reach: float = 0.25,
                 window: float = 0.1) -> None:
        self.outline_points = np.asarray(outline_points, dtype=float)
        self.closed = closed
        self.radius2 = (reach * scale) ** 2
        n = len(self.outline_points)
        half = max(1, int(window * n))
        self._offsets = np.arange(-half, half + 1)
        self._seen = 0
        self.place: int | None = None
        #: ``[lowest, farthest after lowest, steps]`` of each run: outline indices, and signed steps along it.
        self.runs: list[list[int]] = []

    @property
    def laps(self) -> float:
        """Signed outline lengths gone in the longest run (0 before the outline is reached)."""
        steps = max((r[2] for r in self.runs), key=abs, default=0)
        return steps / len(self.outline_points)

    def fraction(self, index: int) -> float:
        """An outline index as the fraction of an open stroke before it (0 at its start, 1 at its end)."""
        return index / (len(self.outline_points) - 1)

    def reach_along(self, start_limit: float) -> float:
        """The farthest fraction of an open stroke reached, going forward, by a run that had been within
        its first ``start_limit`` (0 when none had)."""
        return max((self.fraction(f) for s, f, _ in self.runs if self.fraction(s) <= start_limit), default=0.0)

    def _join(self, index: int) -> None:
        self.place = index
        self.runs.append([index, index, 0])

    def update(self, path: np.ndarray) -> "OutlineTracker":
        """Take in the points of ``path`` (the earlier path with points added) not seen yet."""
        path = np.asarray(path, dtype=float)
        new = path[self._seen:]
        self._seen = len(path)
        n = len(self.outline_points)
        for point in new:  # a loop over points, but a short one: the points added since the last update
            if self.place is not None:
                candidates = self.place + self._offsets
                candidates = candidates % n if self.closed else candidates[(candidates >= 0) & (candidates < n)]
                local = np.sum((self.outline_points[candidates] - point) ** 2, axis=1)
                best = int(np.argmin(local))
                if local[best] <= self.radius2:
                    self._advance(int(candidates[best]))
                    continue
            d2 = np.sum((self.outline_points - point) ** 2, axis=1)
            nearest = int(np.argmin(d2))
            if d2[nearest] <= self.radius2:  # joined the outline (first, or away from the window)
                self._join(nearest)
            elif self.place is not None:  # off the outline: follow its nearest place in the window
                self._advance(int(candidates[best]))
        return self

    def _advance(self, index: int) -> None:
        n = len(self.outline_points)
        step = index - self.place
        if self.closed:
            step = (step + n // 2) % n - n // 2
        self.place = index
        run = self.runs[-1]
        if index < run[0]:
            run[0] = run[1] = index
        else:
            run[1] = max(run[1], index)
        run[2] += step
