"""Candidate pairs: the demonstrations worth comparing, found without comparing every pair.

The policy differences ``diff_mnf`` of section II-C compare every ordered
pair of demonstrations, ``D^2`` look-ups in each framing. What a grouping
needs of them is local: which demonstrations a demonstration is nearest
to. The candidate pairs are each demonstration's ``n_neighbours`` nearest
others by a cheap descriptor in each framing, the union over framings and
both directions, so that ``O(D n_neighbours)`` pairs get their policy
differences (:func:`imitlang.learning.grouping.pair_differences`) and
finding them costs one KD-tree over the descriptors, ``O(D log D)``. Up to
:data:`ALL_PAIRS_UP_TO` demonstrations every pair is a candidate, so that a
small data set is grouped exactly as with the full matrix.

The descriptor (:func:`descriptor`) asks of a demonstration what the policy
difference asks of it: the policy's output (``cos``, ``sin``, amplitude) at
the demonstration's sample nearest to a state in the framing's task space,
looked up as :func:`imitlang.learning.grouping.policy_differences` looks it
up. The states are a square grid of hand positions, centred on the
demonstration's mean hand position, at rest (zero velocity), seen in the
framing; the centred grid's centre itself, seen in the framing and
weighted, says where the demonstration is. Two demonstrations whose
policies agree near where they are get near descriptors. A descriptor
depends on its demonstration alone, so that the pairs found as the
demonstrations arrive one at a time (:class:`CandidateGraph`) are those
found for all of them at once.

The figures that chose :data:`N_NEIGHBOURS` and the grid (recall of the
nearest others by policy difference) are in ``docs/benchmarks.md``.

References
----------
.. [1] Cederborg, T., Oudeyer, P.-Y. (2010). Imitation learning of motor
   primitives and language bootstrapping in robots. IEEE/RSJ IROS.
.. [2] Bentley, J. L. (1975). Multidimensional binary search trees used for
   associative searching. Communications of the ACM 18(9).
"""

from __future__ import annotations

from functools import lru_cache
from typing import Sequence

import numpy as np
from scipy.spatial import cKDTree

from imitlang.numerics.neighbours import nearest_neighbours

from .demonstration import Demonstration
from .framing import Framing, task_space

__all__ = ["ALL_PAIRS_UP_TO", "N_NEIGHBOURS", "GRID_POINTS", "GRID_HALF_WIDTH", "CENTRE_WEIGHT", "descriptor",
           "descriptors", "all_pairs", "nearest_by_descriptor", "pairs_of", "candidate_pairs", "CandidateGraph"]

#: Up to this many demonstrations every pair is a candidate (4,950 pairs).
ALL_PAIRS_UP_TO = 100
#: Nearest others by descriptor kept for each demonstration in each framing.
N_NEIGHBOURS = 15
#: Hand positions per side of the descriptor's grid.
GRID_POINTS = 6
#: Half the side of the descriptor's grid, in the hand's units (table units; recorded data are brought to
#: a length of 1 first, :func:`imitlang.io.demonstration_files.normalise`).
GRID_HALF_WIDTH = 2.0
#: Weight of the grid's centre, seen in the framing, against the policy outputs on the grid.
CENTRE_WEIGHT = 10.0


@lru_cache(maxsize=8)
def _grid_offsets(points: int, half_width: float) -> np.ndarray:
    """Offsets of the grid's hand positions from its centre, shape (points ** 2, 2), read-only."""
    side = np.linspace(-half_width, half_width, points)
    offsets = np.stack(np.meshgrid(side, side), axis=-1).reshape(-1, 2)
    offsets.flags.writeable = False
    return offsets


def descriptor(demonstration: Demonstration, framing: Framing, velocity_weight: float,
               grid_points: int = GRID_POINTS, half_width: float = GRID_HALF_WIDTH,
               centre_weight: float = CENTRE_WEIGHT) -> np.ndarray:
    """A demonstration's policy on a grid of states around it, and where it is, in one framing.

    Parameters
    ----------
    demonstration : Demonstration
    framing : Framing
    velocity_weight : float
        As in the task space of the policy difference.
    grid_points, half_width : int, float
        The grid: ``grid_points`` hand positions a side, spanning ``2 half_width``.
    centre_weight : float
        Scale of the grid's centre, seen in the framing, in the descriptor.

    Returns
    -------
    descriptor : array, shape (2 * len(framing.origins) + 3 * grid_points ** 2,)
        The centre (mean hand position) in the framing times ``centre_weight``, then the
        outputs of the demonstration's samples nearest to the grid's states, at rest,
        in the framing's task space (nearest first, ties to the earlier sample,
        :func:`imitlang.numerics.neighbours.nearest_neighbours`).
    """
    centre = demonstration.hand.mean(axis=0)
    hands = centre + _grid_offsets(grid_points, half_width)
    states = task_space(framing, hands, np.zeros_like(hands), demonstration.object_position, velocity_weight)
    nearest = nearest_neighbours(demonstration.task_space_tree(framing, velocity_weight), states)[:, 0]
    seen = framing.hand_positions(centre[None, :], demonstration.object_position)[0]
    return np.concatenate([centre_weight * seen, demonstration.outputs[nearest].ravel()])


def descriptors(demonstrations: Sequence[Demonstration], framing: Framing, velocity_weight: float) -> np.ndarray:
    """:func:`descriptor` of every demonstration, shape (n_demos, n_dims)."""
    return np.array([descriptor(d, framing, velocity_weight) for d in demonstrations])


def all_pairs(n_demos: int) -> np.ndarray:
    """Every pair ``(i, j)``, ``i < j``, in row order, shape (n_demos (n_demos - 1) / 2, 2)."""
    i, j = np.triu_indices(n_demos, k=1)
    return np.column_stack([i, j]).astype(np.int64)


def nearest_by_descriptor(points: np.ndarray, k: int) -> np.ndarray:
    """Each point's ``k`` nearest others, nearest first, ties to the lower index.

    Parameters
    ----------
    points : array, shape (n_points, n_dims)
    k : int
        At most ``n_points - 1``.

    Returns
    -------
    neighbours : array of int, shape (n_points, k)
    """
    n = len(points)
    if not 1 <= k < n:
        raise ValueError(f"k must be between 1 and the number of others ({n - 1}), got {k}")
    near = nearest_neighbours(cKDTree(points), points, k + 1)
    others = near != np.arange(n)[:, None]
    keep = others & (np.cumsum(others, axis=1) <= k)  # drop the point itself (the last column if it was not met)
    return near[keep].reshape(n, k)


def pairs_of(neighbours: Sequence[np.ndarray]) -> np.ndarray:
    """The pairs ``(i, j)``, ``i < j``, of every point and each of its neighbours, in row order.

    Parameters
    ----------
    neighbours : sequence of arrays of int, each shape (n_points, k)
        One per framing (any ``k``).

    Returns
    -------
    pairs : array of int, shape (n_pairs, 2)
    """
    found = []
    for near in neighbours:
        i = np.repeat(np.arange(len(near)), near.shape[1])
        j = near.ravel()
        found.append(np.column_stack([np.minimum(i, j), np.maximum(i, j)]))
    return np.unique(np.vstack(found).astype(np.int64), axis=0) if found else np.zeros((0, 2), np.int64)


def candidate_pairs(demonstrations: Sequence[Demonstration], framings: Sequence[Framing], velocity_weight: float,
                    n_neighbours: int = N_NEIGHBOURS, all_pairs_up_to: int = ALL_PAIRS_UP_TO) -> np.ndarray:
    """The pairs of demonstrations whose policy differences a grouping needs.

    Parameters
    ----------
    demonstrations : sequence of Demonstration
    framings : sequence of Framing
    velocity_weight : float
    n_neighbours : int
        Nearest others by :func:`descriptor` kept for each demonstration in each framing.
    all_pairs_up_to : int
        Up to this many demonstrations, every pair.

    Returns
    -------
    pairs : array of int, shape (n_pairs, 2)
        ``i < j``, in row order; with more than ``all_pairs_up_to`` demonstrations, at
        most ``n_demos * n_neighbours * len(framings)`` of them.
    """
    n = len(demonstrations)
    if n_neighbours < 1:
        raise ValueError(f"n_neighbours must be at least 1, got {n_neighbours}")
    if n <= max(all_pairs_up_to, n_neighbours + 1):
        return all_pairs(n)
    return pairs_of([nearest_by_descriptor(descriptors(demonstrations, f, velocity_weight), n_neighbours)
                     for f in framings])


class CandidateGraph:
    """The candidate pairs of demonstrations that arrive one at a time.

    After every :meth:`add` the pairs are those :func:`candidate_pairs` gives for
    the demonstrations held: a newcomer costs its descriptors and one distance per
    demonstration held and framing, ``O(D)``, and changes only its own neighbours
    and the neighbours of those it is now among.

    Parameters
    ----------
    framings : sequence of Framing
    velocity_weight : float
    n_neighbours, all_pairs_up_to : int
        As in :func:`candidate_pairs`.
    """

    def __init__(self, framings: Sequence[Framing], velocity_weight: float, n_neighbours: int = N_NEIGHBOURS,
                 all_pairs_up_to: int = ALL_PAIRS_UP_TO) -> None:
        if n_neighbours < 1:
            raise ValueError(f"n_neighbours must be at least 1, got {n_neighbours}")
        self.framings = tuple(framings)
        self.velocity_weight = float(velocity_weight)
        self.n_neighbours = int(n_neighbours)
        self.all_pairs_up_to = int(all_pairs_up_to)
        self._descriptors: list[list[np.ndarray]] = [[] for _ in self.framings]
        # per framing, per demonstration: its nearest others and their distances, nearest first
        self._near: list[list[list[int]]] = [[] for _ in self.framings]
        self._distance: list[list[list[float]]] = [[] for _ in self.framings]

    @property
    def n_demos(self) -> int:
        return len(self._descriptors[0]) if self.framings else 0

    @property
    def pairs(self) -> np.ndarray:
        """The candidate pairs of the demonstrations held, as :func:`candidate_pairs` gives them."""
        n = self.n_demos
        if n <= max(self.all_pairs_up_to, self.n_neighbours + 1):
            return all_pairs(n)
        return pairs_of([np.array(near, dtype=np.int64) for near in self._near])

    def add(self, demonstration: Demonstration) -> np.ndarray:
        """Take one more demonstration; returns :attr:`pairs`."""
        n, k = self.n_demos, self.n_neighbours
        for f, framing in enumerate(self.framings):
            x = descriptor(demonstration, framing, self.velocity_weight)
            near, dist = self._near[f], self._distance[f]
            if n:
                # the distances as the batch's KD-tree computes them, so that ties and order agree
                d, _ = cKDTree(x[None, :]).query(np.array(self._descriptors[f]), k=1)
                order = np.lexsort((np.arange(n), d))[:k]
                for i in range(n):  # the newcomer has the highest index: it loses every tie
                    if len(near[i]) < k or d[i] < dist[i][-1]:
                        at = int(np.searchsorted(dist[i], d[i], side="right"))
                        near[i].insert(at, n)
                        dist[i].insert(at, float(d[i]))
                        del near[i][k:], dist[i][k:]
                near.append([int(j) for j in order])
                dist.append([float(d[j]) for j in order])
            else:
                near.append([])
                dist.append([])
            self._descriptors[f].append(x)
        return self.pairs
