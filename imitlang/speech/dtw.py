"""Dynamic Time Warping distance between MFCC trajectories.

The local cost is the Euclidean distance between two frames. Alignments use
the symmetric step pattern of Sakoe and Chiba (steps (1,1) weighted 2,
(1,0) and (0,1) weighted 1), so every alignment of an n-frame and an m-frame
trajectory has total weight n + m, and the DTW distance is the accumulated
cost **divided by n + m (the sum of the sequence lengths)**: a mean
frame-to-frame distance, 0 for a trajectory with itself, symmetric, and
comparable between short and long sounds.

Why not the unweighted pattern normalised by path length: it lets the path
linger in cheap regions, so that two different words that share a long
stretch of similar frames look alike (docs/speech.md measures both).

The distance runs compiled (:mod:`imitlang.numerics.jit`: frame costs and the
accumulation in one pass, two rows of memory); the alignment, which the
barycentre needs, keeps the whole accumulated cost matrix and the step taken
into each cell and backtracks from the last cell. Both take the steps in
``librosa.sequence.dtw``'s order, the first of equal costs kept, so that the
alignment is librosa's, step for step (``tests/test_speech_core.py`` checks
both against it).

References
----------
.. [1] Sakoe, H., Chiba, S. (1978). Dynamic programming algorithm
   optimization for spoken word recognition. IEEE Transactions on ASSP 26(1).
.. [2] Petitjean, F., Ketterlin, A., Gancarski, P. (2011). A global averaging
   method for dynamic time warping, with applications to clustering. Pattern
   Recognition 44(3).
"""

import numpy as np
from scipy.spatial.distance import cdist

from imitlang.numerics.jit import njit

_STEPS = np.array([[1, 1], [0, 1], [1, 0]])
"""The steps (from the previous frame of x, of y) into a cell, in the order ties are broken."""

_STEP_WEIGHTS = np.array([2.0, 1.0, 1.0])
"""The weight of each step's local cost: the symmetric pattern."""


def _check_trajectory(x, name):
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 2 or x.shape[0] == 0:
        raise ValueError(f"{name} must be a non-empty (n_frames, n_features) array, got shape {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ValueError(f"{name} contains NaN or infinite values")
    return x


def _check_pair(x, y):
    """Both trajectories validated, with as many features each."""
    x = _check_trajectory(x, "x")
    y = _check_trajectory(y, "y")
    if x.shape[1] != y.shape[1]:
        raise ValueError(f"trajectories have different feature counts: {x.shape[1]} and {y.shape[1]}")
    return x, y


def dtw_distance(x, y):
    """Normalised DTW distance between two trajectories.

    Parameters
    ----------
    x : array, shape (n_frames_x, n_features)
    y : array, shape (n_frames_y, n_features)

    Returns
    -------
    distance : float
        Accumulated weighted Euclidean cost of the optimal alignment divided
        by ``n_frames_x + n_frames_y``; >= 0.
    """
    x, y = _check_pair(x, y)
    return float(_accumulated(np.ascontiguousarray(x), np.ascontiguousarray(y)) / (x.shape[0] + y.shape[0]))


@njit
def _accumulated(x, y):
    """Accumulated cost of the best alignment: steps (1,1) weight 2, (1,0) and (0,1) weight 1, as librosa's."""
    n, m = x.shape[0], y.shape[0]
    d = x.shape[1]
    prev = np.empty(m)
    row = np.empty(m)
    for i in range(n):
        for j in range(m):
            s = 0.0
            for k in range(d):
                diff = x[i, k] - y[j, k]
                s += diff * diff
            cost = np.sqrt(s)
            if i == 0 and j == 0:
                best = cost
            elif i == 0:
                best = row[j - 1] + cost
            elif j == 0:
                best = prev[j] + cost
            else:
                best = min(prev[j - 1] + 2.0 * cost, prev[j] + cost, row[j - 1] + cost)
            row[j] = best
        prev, row = row, prev
    return prev[m - 1]


def dtw_path(x, y):
    """Optimal alignment of two trajectories.

    Parameters
    ----------
    x : array, shape (n_frames_x, n_features)
    y : array, shape (n_frames_y, n_features)

    Returns
    -------
    path : array, shape (n_steps, 2), int
        Pairs (i, j) of aligned frames, from (0, 0) to the last frames.
    distance : float
        As :func:`dtw_distance`.
    """
    x, y = _check_pair(x, y)
    accumulated, steps = _accumulated_matrix(cdist(x, y, metric="euclidean"), _STEPS, _STEP_WEIGHTS)
    i, j = len(x) - 1, len(y) - 1
    path = [(i, j)]
    while (i, j) != (0, 0):
        di, dj = _STEPS[steps[i, j]]
        i, j = i - di, j - dj
        path.append((i, j))
    return np.array(path[::-1], dtype=int), float(accumulated[-1, -1] / (x.shape[0] + y.shape[0]))


@njit
def _accumulated_matrix(cost, steps_taken, weights):
    """Accumulated cost of the best alignment into every cell, and the index of the step taken into it.

    ``cost`` (n, m) is the local cost; a cell's candidates are tried in the order of ``steps_taken``
    (k, 2) with their ``weights`` (k,), the first of equal costs kept; the first row can only come from
    the left, the first column from above.
    """
    n, m = cost.shape
    accumulated = np.full((n, m), np.inf)
    steps = np.zeros((n, m), dtype=np.int64)
    accumulated[0, 0] = cost[0, 0]
    for i in range(n):
        for j in range(m):
            if i == 0 and j == 0:
                continue
            best = np.inf
            for s in range(steps_taken.shape[0]):
                pi, pj = i - steps_taken[s, 0], j - steps_taken[s, 1]
                if pi < 0 or pj < 0:
                    continue
                candidate = accumulated[pi, pj] + weights[s] * cost[i, j]
                if candidate < best:
                    best = candidate
                    steps[i, j] = s
            accumulated[i, j] = best
    return accumulated, steps


def pairwise_dtw(trajectories):
    """Symmetric matrix of DTW distances.

    Parameters
    ----------
    trajectories : sequence of n arrays, each shape (n_frames_i, n_features)

    Returns
    -------
    distances : array, shape (n, n)
        ``distances[i, j] = dtw_distance(trajectories[i], trajectories[j])``,
        zero diagonal.
    """
    n = len(trajectories)
    d = np.zeros((n, n))
    for i in range(n):
        for j in range(i + 1, n):
            d[i, j] = d[j, i] = dtw_distance(trajectories[i], trajectories[j])
    return d


def dtw_to_many(x, trajectories):
    """DTW distances from one trajectory to several.

    Parameters
    ----------
    x : array, shape (n_frames, n_features)
    trajectories : sequence of k arrays, each shape (n_frames_j, n_features)

    Returns
    -------
    distances : array, shape (k,)
    """
    return np.array([dtw_distance(x, t) for t in trajectories])


def dtw_barycenter(trajectories, init, n_iter=3):
    """DTW Barycenter Averaging (Petitjean et al. 2011).

    Each iteration aligns every trajectory to the current average and
    replaces each average frame by the mean of the frames aligned to it.

    Parameters
    ----------
    trajectories : sequence of arrays, each shape (n_frames_i, n_features)
    init : array, shape (n_frames, n_features)
        Starting average (e.g. the medoid); its length is kept.
    n_iter : int, default 3

    Returns
    -------
    average : array, shape (n_frames, n_features)
    """
    avg = _check_trajectory(init, "init").copy()
    for _ in range(n_iter):
        total = np.zeros_like(avg)
        count = np.zeros(avg.shape[0])
        for t in trajectories:
            t = _check_trajectory(t, "trajectory")
            path, _ = dtw_path(avg, t)
            np.add.at(total, path[:, 0], t[path[:, 1]])
            np.add.at(count, path[:, 0], 1.0)
        new = total / count[:, None]
        if np.allclose(new, avg):
            return new
        avg = new
    return avg
