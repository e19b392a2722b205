"""Baselines for the grouping (II-C), on the same policy differences, for ``--method``.

* ``dynamics``: the membership dynamics of II-C with the variant's other
  settings (the default variant's grouping before its tasks were found
  as clusters, :mod:`imitlang.learning.task_clustering`), mean differences;
* ``self-tuning``: self-tuning spectral clustering of the policy distances
  alone (mean differences, no context), K in 3..7 and the count by the
  largest eigengap (Zelnik-Manor and Perona 2004), the first experiment
  that led to the default's grouping; neither is given the number of tasks;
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

import dataclasses
from typing import Sequence

import numpy as np

from imitlang.learning.demonstration import Demonstration
from imitlang.learning.grouping import GroupingResult, group, policy_differences, task_framings
from imitlang.learning.task_clustering import policy_distances, spectral_tasks
from imitlang.numerics.clustering import kmedoids

from .options import GROUPING_METHODS

__all__ = ["METHODS", "baseline_grouping", "grouper"]

#: The grouping methods ``imitlang evaluate --method`` knows.
METHODS = GROUPING_METHODS


def baseline_grouping(
    demonstrations: Sequence[Demonstration],
    config,
    method: str,
    n_tasks: int,
    rng: np.random.Generator,
):
    """Group by a baseline ``method`` (module docstring); ``n_tasks`` tasks for those given the count.

    Returns
    -------
    result : GroupingResult
        The dynamics' own; for the others, one-hot memberships (one column per task) and no history.
    """
    if method == "dynamics":
        return group(demonstrations, dataclasses.replace(config, method="dynamics", difference="mean"), rng)
    statistic = "mean" if method == "self-tuning" else config.difference
    diff = policy_differences(demonstrations, config.framings, config.velocity_weight, config.compare_points,
                              statistic)
    n = len(demonstrations)
    if method == "self-tuning":
        labels = spectral_tasks(policy_distances(diff), None, (3, 4, 5, 6, 7)).labels
    elif method == "single":
        labels = np.zeros(n, dtype=int)
    elif method == "kmedoids":
        _, labels, _ = kmedoids(policy_distances(diff), min(n_tasks, n), rng=rng)
    elif method == "spectral":
        from sklearn.cluster import SpectralClustering

        d = policy_distances(diff)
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

    None for ``"grouping"``, the variant's own; otherwise a baseline, given the
    true number of tasks ``n_tasks`` where it needs one.
    """
    if method == "grouping":
        return None
    if method not in METHODS:
        raise ValueError(f"unknown grouping method {method!r}; known: {list(METHODS)}")
    return lambda demonstrations, config, rng: baseline_grouping(demonstrations, config, method, n_tasks, rng)
