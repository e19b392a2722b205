"""Tasks as clusters of demonstrations: self-tuning spectral clustering of policy and context.

A task is one policy in one framing, triggered by one context (II-B, II-D).
Two demonstrations of one task are alike in both: the policy of one
predicts the other's outputs in the task's framing (the policy difference
``diff_mnf`` of II-C is small), and they were started in the same context
(where the hand starts, where the object lies, what is said). The number of
tasks is what the data supports: the number of blocks in which the
demonstrations' affinities fall.

* **Policy distance** ``p_mn``: the policy difference in the framing where it
  is least, made symmetric (the grouping's own, :func:`policy_distances`).
* **Context distance** ``c_mn``: the Euclidean distance of the contexts,
  each channel (hand start, object, speech vector) in units of its spread
  over all demonstrations, so that no channel's units count; a channel that
  does not vary (no object, no speech in a file of trajectories) is left
  out (:func:`context_distances`).
* **Affinity** (Zelnik-Manor and Perona 2004, local scaling): each
  demonstration's own scale in each distance is its distance to its K-th
  nearest other, and ``A_mn = exp(-p_mn^2 / (s_m s_n)) (b + (1 - b)
  exp(-c_mn^2 / (r_m r_n)))``. Local scales let tasks of different spread
  (a small circle, a big figure-eight; tight and loose triggers) be found
  alike. A different context weakens a link but never removes it (the
  floor ``b``): a channel that does not trigger a task is spread over
  its demonstrations, and what a learner hears is not always what was said.
* **Count and partition** (Ng, Jordan and Weiss 2002; von Luxburg 2007): the
  eigenvalues ``0 = l_1 <= l_2 <= ...`` of the normalised Laplacian; ``c``
  blocks make ``c`` eigenvalues near 0 and a gap after them, so the count is
  the ``c`` of the largest gap ``l_{c+1} - l_c``, and K (a few values, the
  paper's 7 and below) the one whose largest gap is largest. Local scaling
  assumes that a demonstration's K-th nearest other is of its own task, so a
  K is used only where the tasks it finds hold more than K demonstrations
  on average (``n / c > K``; K = 1 always): two or three demonstrations of
  each task are grouped with K = 1 or 2, dozens with up to 7. The
  demonstrations are then clustered by k-means in the ``c`` leading
  eigenvectors, rows normalised.
* **Memberships**: the share of each demonstration's affinity that goes to
  each task, a certainty of where it belongs (near 1 or 0 when its task
  is clear).

The partition depends on the demonstrations alone (k-means from a fixed
seed): grouping them again after one more arrived, or in another order,
gives what grouping them all at once gives.

References
----------
.. [1] Zelnik-Manor, L., Perona, P. (2004). Self-tuning spectral clustering.
   NIPS 17.
.. [2] Ng, A., Jordan, M., Weiss, Y. (2002). On spectral clustering: analysis
   and an algorithm. NIPS 14.
.. [3] von Luxburg, U. (2007). A tutorial on spectral clustering. Statistics
   and Computing 17(4).
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass

import numpy as np
import scipy.linalg
from threadpoolctl import threadpool_limits

from imitlang.numerics.clustering import kmeans_rows

#: Restarts of the k-means in the spectral embedding (each from rows drawn from a fixed seed).
KMEANS_RESTARTS = 10

__all__ = ["KMEANS_RESTARTS", "TaskClusters", "policy_distances", "context_distances", "local_affinity",
           "task_affinity", "spectral_tasks", "affinity_memberships", "propagate_tasks", "numbered_by_first"]


@dataclass(frozen=True)
class TaskClusters:
    """The tasks found by :func:`spectral_tasks`.

    Attributes
    ----------
    labels : array of int, shape (n_demos,)
        Task of each demonstration, tasks numbered by their first member.
    memberships : array, shape (n_demos, n_tasks)
        Share of each demonstration's affinity in each task; rows sum to 1.
    neighbourhood : int
        The K of the local scales chosen.
    eigenvalues : array, shape (n_demos,)
        Of the normalised Laplacian with that K, ascending.
    """

    labels: np.ndarray
    memberships: np.ndarray
    neighbourhood: int
    eigenvalues: np.ndarray

    @property
    def n_tasks(self) -> int:
        return self.memberships.shape[1]


def policy_distances(differences: np.ndarray) -> np.ndarray:
    """``p_mn``: the policy difference in the framing where it is least, symmetric.

    Parameters
    ----------
    differences : array, shape (n_demos, n_demos, n_framings)
        ``diff_mnf`` (:func:`imitlang.learning.grouping.policy_differences`).

    Returns
    -------
    distances : array, shape (n_demos, n_demos)
        Zero diagonal.
    """
    d = np.asarray(differences, dtype=float).min(axis=2)
    d = 0.5 * (d + d.T)
    np.fill_diagonal(d, 0.0)
    return d


def context_distances(contexts: np.ndarray, channels: dict[str, slice]) -> np.ndarray | None:
    """``c_mn``: distances of the contexts, each channel in units of its spread over all demonstrations.

    Parameters
    ----------
    contexts : array, shape (n_demos, n_context)
    channels : dict of str to slice
        The context's channels (:data:`imitlang.learning.demonstration.CONTEXT_CHANNELS`).

    Returns
    -------
    distances : array, shape (n_demos, n_demos), or None
        None when no channel varies.
    """
    x = np.asarray(contexts, dtype=float)
    squared = np.zeros((len(x), len(x)))
    varies = False
    for part in channels.values():
        values = x[:, part]
        spread = float(values.std(axis=0).mean()) if values.size else 0.0
        if spread <= 1e-12:
            continue
        varies = True
        squared += ((values[:, None, :] - values[None, :, :]) ** 2).sum(axis=2) / spread ** 2
    return np.sqrt(squared) if varies else None


def local_affinity(distances: np.ndarray, neighbourhood: int) -> np.ndarray:
    """``exp(-d_mn^2 / (s_m s_n))``, ``s_m`` the distance of ``m`` to its K-th nearest other; zero diagonal.

    Parameters
    ----------
    distances : array, shape (n, n)
        Symmetric, zero diagonal.
    neighbourhood : int
        K, at most ``n - 1``.

    Returns
    -------
    affinity : array, shape (n, n)
    """
    scale = np.sort(distances, axis=1)[:, neighbourhood]  # column 0 is the demonstration itself
    product = np.maximum(np.outer(scale, scale), 1e-300)
    affinity = np.exp(-distances ** 2 / product)
    np.fill_diagonal(affinity, 0.0)
    return affinity


def _normalised_affinity(affinity: np.ndarray) -> np.ndarray:
    """``D^-1/2 A D^-1/2``, whose eigenvalues ``mu`` give the normalised Laplacian's ``1 - mu``."""
    inverse_root = 1.0 / np.sqrt(np.maximum(affinity.sum(axis=1), 1e-300))
    return inverse_root[:, None] * affinity * inverse_root[None, :]


def _laplacian_eigenvalues(affinity: np.ndarray) -> np.ndarray:
    """Eigenvalues of ``I - D^-1/2 A D^-1/2``, ascending."""
    return np.clip(1.0 - np.linalg.eigvalsh(_normalised_affinity(affinity))[::-1], 0.0, 2.0)


def _leading_eigenvectors(affinity: np.ndarray, count: int) -> np.ndarray:
    """The ``count`` eigenvectors of the normalised Laplacian's smallest eigenvalues, smallest first,
    shape (n, count)."""
    n = len(affinity)
    _, vectors = scipy.linalg.eigh(_normalised_affinity(affinity), subset_by_index=[n - count, n - 1])
    return vectors[:, ::-1]


def spectral_tasks(policy: np.ndarray, context: np.ndarray | None,
                   neighbourhoods: tuple[int, ...] = (1, 2, 3, 4, 5, 6, 7), context_floor: float = 0.25,
                   n_tasks: int | None = None) -> TaskClusters:
    """Tasks as the blocks of the demonstrations' affinities (module docstring).

    Parameters
    ----------
    policy : array, shape (n_demos, n_demos)
        Policy distances (:func:`policy_distances`).
    context : array, shape (n_demos, n_demos), or None
        Context distances (:func:`context_distances`); None: policy alone.
    neighbourhoods : tuple of int
        The K of the local scales to try (those of at least ``n_demos`` are
        left out); a K is used where the tasks it finds hold more than K
        demonstrations on average, and K = 1 always.
    context_floor : float
        ``b`` in [0, 1]: what is left of a link between two demonstrations of
        wholly different contexts (1: the context is not used).
    n_tasks : int, optional
        The number of tasks, when it is known (a baseline, and the measure
        of how much of the grouping's error is the count's): the K is then
        the one with the largest gap after that count.

    Returns
    -------
    clusters : TaskClusters
    """
    n = len(policy)
    if n < 2:
        raise ValueError(f"grouping needs at least 2 demonstrations, got {n}")
    with threadpool_limits(1, user_api="blas"):  # eigenproblems of at most a few hundred: threads only cost
        return _spectral_tasks(policy, context, neighbourhoods, context_floor, n_tasks)


def _spectral_tasks(policy, context, neighbourhoods, context_floor, n_tasks) -> TaskClusters:
    """:func:`spectral_tasks`, its arguments checked."""
    n = len(policy)
    best = None
    for k in (k for k in neighbourhoods if k < n):
        affinity = task_affinity(policy, context, k, context_floor)
        values = _laplacian_eigenvalues(affinity)
        gaps = np.diff(values[:n])
        count = int(np.argmax(gaps)) + 1 if n_tasks is None else min(n_tasks, n - 1)  # of equal gaps the first
        if k > 1 and n / count <= k:  # the K-th neighbour would lie outside the own task, on average
            continue
        if best is None or gaps[count - 1] > best[0]:
            best = (gaps[count - 1], count, k, values, affinity)
    _, count, k, values, affinity = best
    embedding = _leading_eigenvectors(affinity, count)
    embedding = embedding / np.maximum(np.linalg.norm(embedding, axis=1, keepdims=True), 1e-12)
    raw = kmeans_rows(embedding, count, np.random.default_rng(0), KMEANS_RESTARTS, init="plusplus") \
        if count > 1 else np.zeros(n, dtype=int)
    labels = numbered_by_first(raw)  # so that the numbering does not depend on k-means
    return TaskClusters(labels, affinity_memberships(affinity, labels), k, values)


def numbered_by_first(labels: np.ndarray) -> np.ndarray:
    """The same partition, its parts numbered 0, 1, ... in the order of their first member, shape (n,)."""
    _, first, inverse = np.unique(labels, return_index=True, return_inverse=True)
    rank = np.empty(len(first), dtype=int)
    rank[np.argsort(first)] = np.arange(len(first))
    return rank[inverse.reshape(-1)]


def task_affinity(policy: np.ndarray, context: np.ndarray | None, neighbourhood: int,
                  context_floor: float) -> np.ndarray:
    """``A_mn`` of the module docstring: the policy's local affinity, weakened by the context's.

    Parameters
    ----------
    policy, context : arrays, shape (n, n)
        :func:`policy_distances`, :func:`context_distances` (None: policy alone).
    neighbourhood : int
        K of the local scales.
    context_floor : float
        ``b``.

    Returns
    -------
    affinity : array, shape (n, n)
    """
    affinity = local_affinity(policy, neighbourhood)
    if context is not None:
        affinity = affinity * (context_floor + (1.0 - context_floor) * local_affinity(context, neighbourhood))
    return affinity


def affinity_memberships(affinity: np.ndarray, labels: np.ndarray) -> np.ndarray:
    """Share of each demonstration's affinity in each task, shape (n, n_tasks); rows sum to 1.

    A demonstration linked to nothing keeps its own task.
    """
    one_hot = np.eye(int(labels.max()) + 1)[labels]
    mass = affinity @ one_hot + 1e-300 * one_hot
    return mass / mass.sum(axis=1, keepdims=True)


def propagate_tasks(policy: np.ndarray, sample: np.ndarray, sample_labels: np.ndarray) -> np.ndarray:
    """The tasks of all demonstrations from those of a sample: each joins its nearest grouped one.

    Grown from the sample as a minimum spanning forest is (Prim): the
    demonstration nearest, by policy distance, to any demonstration
    already grouped is grouped next, in that one's task. A demonstration's
    nearest other by policy difference is of its own task nearly always,
    so that a chain of nearest links stays in the task it starts in.

    Parameters
    ----------
    policy : array, shape (n, n)
        :func:`policy_distances`; ``inf`` for the pairs not compared.
    sample : array of int, shape (n_sample,)
    sample_labels : array of int, shape (n_sample,)

    Returns
    -------
    labels : array of int, shape (n,)
        A demonstration that no chain of compared pairs reaches from the
        sample is a task of its own (numbered after the sample's).
    """
    n = len(policy)
    labels = np.full(n, -1)
    labels[sample] = sample_labels
    heap: list[tuple[float, int, int]] = []

    def reach_from(i):
        for j in np.flatnonzero(np.isfinite(policy[i]) & (labels < 0)):
            heapq.heappush(heap, (float(policy[i, j]), int(j), int(labels[i])))

    for i in sample:
        reach_from(i)
    while heap:
        _, j, task = heapq.heappop(heap)
        if labels[j] < 0:
            labels[j] = task
            reach_from(j)
    unreached = np.flatnonzero(labels < 0)
    labels[unreached] = int(sample_labels.max()) + 1 + np.arange(len(unreached))
    return labels
