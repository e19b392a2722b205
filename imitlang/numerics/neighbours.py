"""Nearest neighbours with a stated tie rule.

Two data points at exactly the same distance from a query are not rare in
demonstrations: a mouse moves on a pixel grid, so positions, and so the
distances between them, repeat. A KD-tree returns such ties in an order of
its own, which depends on how the tree was built; which of them is "the
closest point" (paper II-C, the policy difference) or among "the N points
closest to x_q" (II-E, ILO-GMR) would then depend on the library. Here the
rule is stated and the same everywhere: nearest first, and of points at
equal distance the one that comes first in the data (the lower index).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

__all__ = ["nearest_neighbours"]


def nearest_neighbours(tree: cKDTree, queries: np.ndarray, k: int = 1) -> np.ndarray:
    """Indices of the ``k`` data points nearest each query, nearest first, ties to the lower index.

    Parameters
    ----------
    tree : scipy.spatial.cKDTree
        Built on the data, shape (n_points, n_dims).
    queries : array, shape (n_queries, n_dims) or (n_dims,)
    k : int
        Neighbours per query (at most ``n_points``).

    Returns
    -------
    indices : array of int, shape (n_queries, k), or (k,) for a single query
        Sorted by distance, then by index. A point tied with the k-th
        nearest is left out only if its index is higher than every chosen
        point at that distance.
    """
    q = np.asarray(queries, dtype=float)
    single = q.ndim == 1
    q = np.atleast_2d(q)
    k = min(int(k), tree.n)
    if k < 1:
        raise ValueError(f"k must be at least 1, got {k}")
    wide = min(k + 1, tree.n)  # one more than asked: is the k-th tied with the next?
    if single:
        return _nearest_of_one(tree, q[0], k, wide)
    distance, index = tree.query(q, k=wide)
    distance, index = distance.reshape(len(q), wide), index.reshape(len(q), wide)
    if k == 1 and wide == 2:  # the common case, without sorting: the tree's nearest unless it ties the next
        chosen = index[:, :1].copy()
        for row in np.flatnonzero(distance[:, 0] == distance[:, 1]):
            chosen[row] = _with_every_tie(tree, q[row], distance[row, 0], 1)
        return chosen[0] if single else chosen
    order = np.lexsort((index, distance), axis=-1)
    distance = np.take_along_axis(distance, order, axis=-1)
    index = np.take_along_axis(index, order, axis=-1)
    if wide > k:
        for row in np.flatnonzero(distance[:, k - 1] == distance[:, k]):
            index[row, :k] = _with_every_tie(tree, q[row], distance[row, k - 1], k)
    chosen = index[:, :k]
    return chosen[0] if single else chosen


def _nearest_of_one(tree: cKDTree, query: np.ndarray, k: int, wide: int) -> np.ndarray:
    """:func:`nearest_neighbours` of a single query, shape (k,): the same rule on 1-D arrays (a control step's
    query, where the 2-D bookkeeping costs more than the tree)."""
    distance, index = tree.query(query, k=wide)
    distance, index = np.atleast_1d(distance), np.atleast_1d(index)
    order = np.lexsort((index, distance))
    distance, index = distance[order], index[order]
    if wide > k and distance[k - 1] == distance[k]:
        index[:k] = _with_every_tie(tree, query, distance[k - 1], k)
    return index[:k]


def _with_every_tie(tree: cKDTree, query: np.ndarray, radius: float, k: int) -> np.ndarray:
    """The k nearest of one query when more points than fit lie at the k-th distance, shape (k,)."""
    candidates = np.asarray(tree.query_ball_point(query, radius * (1 + 1e-9) + 1e-300), dtype=int)
    squared = np.sum((tree.data[candidates] - query) ** 2, axis=1)
    return candidates[np.lexsort((candidates, squared))][:k]
