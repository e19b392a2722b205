"""Clustering of a precomputed distance matrix: k-medoids and self-tuning spectral clustering.

Generic: the items can be sounds under DTW (the speech prototypes,
:mod:`imitlang.speech.prototypes`) or demonstrations under their policy
difference (the grouping baselines, :mod:`imitlang.evaluation.baselines`).

* :func:`kmedoids`: k-medoids (PAM-style alternation with k-medoids++
  seeding and restarts), the exact form of "k-means with DTW as the
  similarity measure" on a distance matrix, where no mean exists.
* :func:`spectral_clusters`: spectral clustering (Ng, Jordan and Weiss
  2002) of a k-nearest-neighbour graph with self-tuning local scales
  (Zelnik-Manor and Perona 2004), each cluster then represented by its
  medoid.

References
----------
.. [1] Kaufman, L., Rousseeuw, P. J. (1990). Finding Groups in Data: An
   Introduction to Cluster Analysis. Wiley (PAM).
.. [2] Ng, A., Jordan, M., Weiss, Y. (2002). On spectral clustering: analysis
   and an algorithm. NIPS 14.
.. [3] Zelnik-Manor, L., Perona, P. (2004). Self-tuning spectral clustering.
   NIPS 17.
.. [4] Arthur, D., Vassilvitskii, S. (2007). k-means++: the advantages of
   careful seeding. SODA.
"""

from __future__ import annotations

import numpy as np

__all__ = ["kmedoids", "kmeans_rows", "neighbour_affinity", "normalised_neighbour_affinity", "spectral_clusters"]


def _check_distances(distances, k):
    """The distance matrix as float64, shape (n, n), refused if it cannot be clustered into k."""
    d = np.asarray(distances, dtype=np.float64)
    if d.ndim != 2 or d.shape[0] != d.shape[1]:
        raise ValueError(f"distances must be a square (n, n) matrix, got shape {d.shape}")
    if not np.all(np.isfinite(d)):
        raise ValueError("distances contain NaN or infinite values")
    n = d.shape[0]
    if not 1 <= k <= n:
        raise ValueError(f"k must be between 1 and the number of items ({n}), got {k}")
    return d


def _init_plusplus(distances, k, rng):
    """k-medoids++ seeding: first medoid uniform, next ones with probability ~ d^2."""
    n = distances.shape[0]
    medoids = [int(rng.integers(n))]
    for _ in range(1, k):
        d2 = distances[:, medoids].min(axis=1) ** 2
        total = d2.sum()
        if total <= 0:
            rest = np.setdiff1d(np.arange(n), medoids)
            medoids.append(int(rng.choice(rest)))
        else:
            medoids.append(int(rng.choice(n, p=d2 / total)))
    return np.array(medoids)


def _kmedoids_once(distances, medoids, max_iter):
    """Alternate assignment and medoid update until stable."""
    for _ in range(max_iter):
        labels = np.argmin(distances[:, medoids], axis=1)
        labels[medoids] = np.arange(len(medoids))
        new = medoids.copy()
        for c in range(len(medoids)):
            members = np.flatnonzero(labels == c)
            within = distances[np.ix_(members, members)].sum(axis=1)
            new[c] = members[np.argmin(within)]
        if np.array_equal(np.sort(new), np.sort(medoids)):
            medoids = new
            break
        medoids = new
    labels = np.argmin(distances[:, medoids], axis=1)
    labels[medoids] = np.arange(len(medoids))
    cost = distances[np.arange(len(labels)), medoids[labels]].sum()
    return medoids, labels, float(cost)


def kmedoids(distances, k=3, *, rng, n_restarts=10, max_iter=100):
    """k-medoids clustering over a precomputed distance matrix.

    Parameters
    ----------
    distances : array, shape (n, n)
        Symmetric, non-negative, zero diagonal.
    k : int, default 3
        Number of clusters, 1 <= k <= n.
    rng : numpy.random.Generator
        Source of the random initialisations.
    n_restarts : int, default 10
        Number of k-medoids++ initialisations; the lowest total cost wins.
    max_iter : int, default 100
        Iterations per restart.

    Returns
    -------
    medoids : array, shape (k,), int
        Indices of the medoids, sorted ascending (a canonical order, so that
        equal clusterings from different seeds are equal arrays).
    labels : array, shape (n,), int
        Cluster of each item, index into ``medoids``.
    cost : float
        Sum of each item's distance to its medoid.
    """
    d = _check_distances(distances, k)
    best = None
    for _ in range(max(1, n_restarts)):
        result = _kmedoids_once(d, _init_plusplus(d, k, rng), max_iter)
        if best is None or result[2] < best[2] - 1e-12:
            best = result
    medoids, labels, cost = best
    order = np.argsort(medoids)
    relabel = np.empty(k, dtype=int)
    relabel[order] = np.arange(k)
    return medoids[order], relabel[labels], cost


def _plusplus_rows(u, k, rng):
    """k-means++ seeding (Arthur and Vassilvitskii 2007): each next centre a row drawn with probability
    proportional to its squared distance from the nearest centre so far."""
    centres = [int(rng.integers(len(u)))]
    nearest = ((u - u[centres[0]]) ** 2).sum(-1)
    for _ in range(1, k):
        total = nearest.sum()
        pick = int(rng.choice(len(u), p=nearest / total)) if total > 0 else int(rng.integers(len(u)))
        centres.append(pick)
        nearest = np.minimum(nearest, ((u - u[pick]) ** 2).sum(-1))
    return u[centres]


def kmeans_rows(u, k, rng, n_restarts, max_iter=100, init="rows"):
    """Plain k-means (Lloyd) on the rows of ``u``, a spectral embedding; the lowest inertia of the restarts wins.

    Each restart starts from ``k`` distinct rows drawn from ``rng``
    (``init="rows"``) or from k-means++ seeding (``init="plusplus"``); an
    emptied cluster takes the row farthest from its centre. NumPy alone: no thread
    pool, so that it runs the same in a forked worker (scikit-learn's OpenMP
    k-means can hang in a child forked after the parent used it).

    Parameters
    ----------
    u : array, shape (n, n_dims)
    k : int
        At most ``n``.
    rng : numpy.random.Generator
    n_restarts : int
    max_iter : int
    init : {"rows", "plusplus"}

    Returns
    -------
    labels : array of int, shape (n,)
    """
    best = None
    n = u.shape[0]
    for _ in range(max(1, n_restarts)):
        centres = u[rng.choice(n, k, replace=False)] if init == "rows" else _plusplus_rows(u, k, rng)
        labels = np.full(n, -1)
        for _ in range(max_iter):
            new = np.argmin(((u[:, None, :] - centres[None]) ** 2).sum(-1), axis=1)
            counts = np.bincount(new, minlength=k)
            for c in np.flatnonzero(counts == 0):
                # An emptied cluster takes the row farthest from its centre,
                # among rows whose cluster keeps another member.
                far_off = ((u - centres[new]) ** 2).sum(-1)
                far_off[counts[new] <= 1] = -1.0
                far = int(np.argmax(far_off))
                counts[new[far]] -= 1
                new[far] = c
                counts[c] = 1
            if np.array_equal(new, labels):
                break
            labels = new
            centres = np.array([u[labels == c].mean(axis=0) for c in range(k)])
        inertia = float(((u - centres[labels]) ** 2).sum())
        if best is None or inertia < best[0] - 1e-12:
            best = (inertia, labels)
    return best[1]


def neighbour_affinity(distances: np.ndarray, n_neighbors: int = 10) -> np.ndarray:
    """The locally scaled affinity on the k-nearest-neighbour graph of :func:`spectral_clusters`, shape (n, n).

    ``A_ij = exp(-d_ij^2 / (sigma_i sigma_j))``, ``sigma_i`` the distance of
    item i to its ``n_neighbors``-th nearest (clipped to n - 1; ties by
    index), kept only between items among each other's ``n_neighbors``
    nearest (symmetrised), zero diagonal (Zelnik-Manor and Perona 2004).
    """
    d = np.asarray(distances, dtype=float)
    n = d.shape[0]
    nn = int(min(max(1, n_neighbors), n - 1))
    order = np.argsort(d, axis=1, kind="stable")
    sigma = np.maximum(d[np.arange(n), order[:, nn]], 1e-12)
    near = np.zeros((n, n), dtype=bool)
    near[np.repeat(np.arange(n), nn), order[:, 1:nn + 1].ravel()] = True
    affinity = np.exp(-d ** 2 / np.outer(sigma, sigma)) * (near | near.T)
    np.fill_diagonal(affinity, 0.0)
    return affinity


def normalised_neighbour_affinity(distances: np.ndarray, n_neighbors: int = 10) -> np.ndarray:
    """``D^-1/2 A D^-1/2`` of :func:`neighbour_affinity`, ``D`` its degrees, shape (n, n): the matrix whose
    leading eigenvectors :func:`spectral_clusters` clusters."""
    affinity = neighbour_affinity(distances, n_neighbors)
    degree = np.maximum(affinity.sum(axis=1), 1e-300)
    return affinity / np.sqrt(np.outer(degree, degree))


def spectral_clusters(distances, k=3, *, rng, n_neighbors=10, n_restarts=10):
    """Spectral clustering of a distance matrix on its k-nearest-neighbour graph.

    Affinity ``exp(-d_ij^2 / (sigma_i sigma_j))`` with ``sigma_i`` the distance
    of item i to its ``n_neighbors``-th nearest neighbour (local scaling,
    Zelnik-Manor and Perona 2004), kept only between items that are among
    each other's ``n_neighbors`` nearest (symmetrised); the rows of the top k
    eigenvectors of the normalised affinity, scaled to unit length, are
    clustered by k-means (Ng, Jordan and Weiss 2002); each cluster's medoid
    is its item with the least total distance to the cluster.

    Why, rather than k-medoids' lowest total cost: a partition by "who
    speaks" can cost less than one by word (one speaker's words are close to
    each other, far from the other speaker's), whereas the same word of two
    speakers is linked through chains of near neighbours.

    Why not ``sklearn.cluster.spectral_clustering`` on the same affinity: its
    k-means runs on the degree-scaled eigenvectors without the unit-length
    rows of Ng, Jordan and Weiss, and none of its label assignments
    ("kmeans", "discretize", "cluster_qr") clusters the environments of the
    synthesizer and of recorded speech as purely as this one
    (``tools/cluster_purity.py``, docs/speech.md).

    Parameters
    ----------
    distances : array, shape (n, n)
        Symmetric, non-negative, zero diagonal.
    k : int, default 3
    rng : numpy.random.Generator
        For the k-means initialisations.
    n_neighbors : int, default 10
        Neighbourhood size (clipped to n - 1).
    n_restarts : int, default 10
        k-means restarts on the embedding (lowest inertia wins).

    Returns
    -------
    medoids : array, shape (k,), int
        Indices of the medoids, sorted ascending.
    labels : array, shape (n,), int
        Cluster of each item, index into ``medoids``.
    """
    d = _check_distances(distances, k)
    n = d.shape[0]
    if k == 1 or n <= k:
        labels = np.zeros(n, dtype=int) if k == 1 else np.arange(n)
    else:
        _, vectors = np.linalg.eigh(normalised_neighbour_affinity(d, n_neighbors))
        u = vectors[:, -k:]
        u = u / np.maximum(np.linalg.norm(u, axis=1, keepdims=True), 1e-12)
        labels = kmeans_rows(u, k, rng, n_restarts)
    medoids = np.empty(k, dtype=int)
    for c in range(k):
        members = np.flatnonzero(labels == c)
        medoids[c] = members[np.argmin(d[np.ix_(members, members)].sum(axis=1))]
    order = np.argsort(medoids)
    relabel = np.empty(k, dtype=int)
    relabel[order] = np.arange(k)
    return medoids[order], relabel[labels]
