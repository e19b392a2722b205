"""Baselines for the grouping (II-C), on the same policy differences, for ``--method``.

* ``kmedoids``: k-medoids of the demonstrations' policy-difference matrix
  (the project's :func:`imitlang.numerics.clustering.kmedoids`), given the true
  number of tasks;
* ``spectral``: scikit-learn's spectral clustering of the same matrix (an
  affinity ``exp(-d / median d)``), given the true number of tasks;
* ``single``: one task holding every demonstration, reproduced with one
  ILO-GMR over all of them, the paper's reference [1] before any grouping.

The distance of two demonstrations is their policy difference in the
framing where it is least, symmetrised, as the grouping's policy update
uses it. Each task's framing is then found as the grouping finds it
(:func:`imitlang.learning.grouping.task_framings`), so that the methods differ only
in how they group.

References
----------
.. [1] Cederborg, T., Oudeyer, P.-Y., Ly, O. (2010). Incremental local online
   Gaussian mixture regression for imitation learning of multiple tasks.
   IEEE/RSJ IROS.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from imitlang.learning.demonstration import Demonstration
from imitlang.learning.grouping import GroupingResult, policy_differences, task_framings
from imitlang.numerics.clustering import kmedoids

from .options import GROUPING_METHODS

__all__ = ["METHODS", "baseline_grouping", "grouper"]

#: The grouping methods ``imitlang evaluate --method`` knows.
METHODS = GROUPING_METHODS


def _distances(diff: np.ndarray) -> np.ndarray:
    d = diff.min(axis=2)
    return 0.5 * (d + d.T)


def baseline_grouping(
    demonstrations: Sequence[Demonstration],
    config,
    method: str,
    n_tasks: int,
    rng: np.random.Generator,
):
    """Group by a baseline ``method`` (module docstring) into ``n_tasks`` tasks.

    Returns
    -------
    result : GroupingResult
        One-hot memberships (one column per task), no history.
    """
    diff = policy_differences(demonstrations, config.framings, config.velocity_weight, config.compare_points)
    n = len(demonstrations)
    if method == "single":
        labels = np.zeros(n, dtype=int)
    elif method == "kmedoids":
        _, labels, _ = kmedoids(_distances(diff), min(n_tasks, n), rng=rng)
    elif method == "spectral":
        from sklearn.cluster import SpectralClustering

        d = _distances(diff)
        affinity = np.exp(-d / max(float(np.median(d[np.triu_indices(n, 1)])), 1e-12))
        labels = SpectralClustering(min(n_tasks, n), affinity="precomputed",
                                    random_state=int(rng.integers(2**31 - 1))).fit_predict(affinity)
        labels = np.unique(labels, return_inverse=True)[1].reshape(-1)
    else:
        raise ValueError(f"unknown grouping method {method!r}; known: {list(METHODS)}")
    k = int(labels.max()) + 1
    memberships = np.eye(k)[labels]
    columns = np.arange(k)
    return GroupingResult(memberships, columns, labels, task_framings(memberships, diff, columns), diff, [])


def grouper(method: str, n_tasks: int):
    """The learner's ``grouper`` for ``method`` (:meth:`imitlang.learning.multitask_learner.Learner.learn`).

    None for ``"grouping"``, the paper's own; otherwise a baseline given the
    true number of tasks ``n_tasks``.
    """
    if method == "grouping":
        return None
    if method not in METHODS:
        raise ValueError(f"unknown grouping method {method!r}; known: {list(METHODS)}")
    return lambda demonstrations, config, rng: baseline_grouping(demonstrations, config, method, n_tasks, rng)
