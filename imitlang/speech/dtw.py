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
accumulation in one pass, two rows of memory); the alignment itself, which
the barycentre needs, comes from ``librosa.sequence.dtw`` (numba, imported
lazily), which ``dtw_distance(..., compiled=False)`` also uses, the plain
implementation the tests compare the compiled one with.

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

_STEP_WEIGHTS = np.array([2.0, 1.0, 1.0])  # for librosa's steps (1,1), (0,1), (1,0)


def _check_trajectory(x, name):
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 2 or x.shape[0] == 0:
        raise ValueError(f"{name} must be a non-empty (n_frames, n_features) array, got shape {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ValueError(f"{name} contains NaN or infinite values")
    return x


def _dtw(x, y, backtrack):
    """Validated DTW of two trajectories: (normalised distance, path or None)."""
    import librosa

    x = _check_trajectory(x, "x")
    y = _check_trajectory(y, "y")
    if x.shape[1] != y.shape[1]:
        raise ValueError(f"trajectories have different feature counts: {x.shape[1]} and {y.shape[1]}")
    cost = cdist(x, y, metric="euclidean")
    result = librosa.sequence.dtw(C=cost, weights_mul=_STEP_WEIGHTS, backtrack=backtrack)
    acc, path = result if backtrack else (result, None)
    return float(acc[-1, -1] / (x.shape[0] + y.shape[0])), path


def dtw_distance(x, y, compiled=True):
    """Normalised DTW distance between two trajectories.

    Parameters
    ----------
    x : array, shape (n_frames_x, n_features)
    y : array, shape (n_frames_y, n_features)
    compiled : bool
        The compiled accumulation (default), or librosa's.

    Returns
    -------
    distance : float
        Accumulated weighted Euclidean cost of the optimal alignment divided
        by ``n_frames_x + n_frames_y``; >= 0.
    """
    if not compiled:
        return _dtw(x, y, backtrack=False)[0]
    x = _check_trajectory(x, "x")
    y = _check_trajectory(y, "y")
    if x.shape[1] != y.shape[1]:
        raise ValueError(f"trajectories have different feature counts: {x.shape[1]} and {y.shape[1]}")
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
    distance, path = _dtw(x, y, backtrack=True)
    return np.ascontiguousarray(path[::-1]), distance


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
