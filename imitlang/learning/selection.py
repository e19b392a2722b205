"""Task regions and task selection (paper, section II-D).

Each task found by the grouping gets, in every context dimension ``d``, a
Gaussian with the mean ``mu_dt`` and variance ``sigma_dt^2`` of its members'
data. In a new scene the relevance score of a task is the product of these
densities at the current context, ``R_t = p_1t * ... * p_dt``; the task with
the highest score is reproduced. Products of densities under- and overflow,
so the score is computed as a sum of log densities.

The context of a demonstration is the situation in which it started: the
hand's start position, the object's position and the speech vector (see
:func:`imitlang.learning.demonstration.context_vector`). A dimension in which a task's
members agree closely (a narrow Gaussian) is one that triggers the task; that
is how the learner finds, unaided, that speech matters for some tasks and not
for others: here by whether other sounds switch the selection away from a
task (:func:`speech_switch_fraction`, the task's *speech relevance*, both
variants' verdict); candidates judge by the Bayes factor of
:func:`imitlang.learning.sharing.speech_trigger_evidence`.

The mean and variance of a task's data are the maximum-likelihood ones
(divisor ``n``); a relative floor of ``1e-12`` of the pooled variance keeps a
dimension in which every member agrees exactly from giving an infinite density.

References
----------
.. [1] Cederborg, T., Oudeyer, P.-Y. (2010). Imitation learning of motor
   primitives and language bootstrapping in robots. IEEE/RSJ IROS.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.special import gammaln

__all__ = [
    "TaskRegions",
    "channel_concentration",
    "fit_task_regions",
    "log_relevance",
    "select_task",
    "speech_concentration",
    "speech_switch_fraction",
]


@dataclass(frozen=True)
class TaskRegions:
    """Per-task Gaussians over the context dimensions.

    Attributes
    ----------
    means : array, shape (n_tasks, n_context)
    variances : array, shape (n_tasks, n_context)
    pooled_variance : array, shape (n_context,)
        Variance of each context dimension over all demonstrations.
    dof : array, shape (n_tasks,), optional
        Degrees of freedom of a Student-t density per task in place of the
        Gaussian (None, as printed).
    shared : dict of str to list of lists of int, optional
        For regions shared between tasks (:mod:`imitlang.learning.sharing`), the groups
        of tasks that share each context channel; None when every task has
        its own region (II-D as printed).
    """

    means: np.ndarray
    variances: np.ndarray
    pooled_variance: np.ndarray
    dof: np.ndarray | None = None
    shared: dict | None = None

    @property
    def n_tasks(self) -> int:
        return len(self.means)


def fit_task_regions(
    contexts: np.ndarray,
    labels: np.ndarray,
    n_tasks: int,
    variance_floor: float = 0.0,
    variance_prior: float = 0.0,
    predictive: bool = False,
) -> TaskRegions:
    """Mean and variance of each context dimension for each task (II-D).

    Parameters
    ----------
    contexts : array, shape (n_demos, n_context)
    labels : array of int, shape (n_demos,)
        Task of each demonstration, in ``0 .. n_tasks - 1``.
    n_tasks : int
    variance_floor : float
        Each variance is at least this fraction of the dimension's pooled
        variance (0 reproduces the printed text, which has no floor; a tiny
        absolute floor always keeps densities finite).
    variance_prior : float
        Pseudo-count ``nu`` of a prior at the pooled variance of the
        dimension over all demonstrations, ``s_p^2``: a task of ``n`` members
        gets ``(n s^2 + nu s_p^2) / (n + nu)``. A few demonstrations give
        variances off by a factor of several by chance; in a dimension that
        matters for none of the tasks (where the hand starts, when every task
        starts it in the same region) that chance alone would decide the
        selection. 0 as printed.
    predictive : bool
        Score with the posterior predictive of a Normal of unknown mean and
        variance, the variance prior above being its inverse-gamma part: a
        Student-t with ``n + nu - 1`` degrees of freedom and squared scale
        ``sigma^2 (1 + 1/n)``. Its tails are polynomial, so a scene a few
        chance standard deviations out in a dimension estimated from four
        demonstrations costs a few nats, not tens. False: the Gaussian of II-D.

    Returns
    -------
    regions : TaskRegions
    """
    contexts = np.asarray(contexts, dtype=float)
    pooled = np.var(contexts, axis=0)
    means = np.zeros((n_tasks, contexts.shape[1]))
    variances = np.zeros_like(means)
    counts = np.bincount(labels, minlength=n_tasks)
    if np.any(counts[:n_tasks] == 0):
        raise ValueError(f"tasks {np.flatnonzero(counts[:n_tasks] == 0).tolist()} have no member demonstrations")
    for t in range(n_tasks):
        rows = contexts[labels == t]
        means[t] = rows.mean(axis=0)
        variances[t] = rows.var(axis=0)
    n = counts[:n_tasks, None]
    variances = (n * variances + variance_prior * pooled) / (n + variance_prior)
    dof = None
    if predictive:
        variances = variances * (1 + 1 / n)
        dof = np.maximum(counts[:n_tasks] + variance_prior - 1, 1.0).astype(float)
    variances = np.maximum(variances, variance_floor * pooled)
    variances = np.maximum(variances, 1e-12 * (pooled + 1e-12))
    return TaskRegions(means, variances, pooled, dof)


def log_relevance(regions: TaskRegions, context: np.ndarray) -> np.ndarray:
    """``log R_t = sum_d log N(s_d; mu_dt, sigma_dt^2)`` for each task (II-D).

    With ``regions.dof`` set, each factor is a Student-t density instead.

    Parameters
    ----------
    regions : TaskRegions
    context : array, shape (n_context,)

    Returns
    -------
    log_score : array, shape (n_tasks,)
    """
    context = np.asarray(context, dtype=float)
    if context.shape != regions.means.shape[1:]:
        raise ValueError(f"context must have shape {regions.means.shape[1:]}, got {context.shape}")
    z2 = (context[None, :] - regions.means) ** 2 / regions.variances
    if regions.dof is None:
        return -0.5 * np.sum(z2 + np.log(2 * np.pi * regions.variances), axis=1)
    nu = regions.dof[:, None]
    log_norm = gammaln((nu + 1) / 2) - gammaln(nu / 2) - 0.5 * np.log(nu * np.pi * regions.variances)
    return np.sum(log_norm - (nu + 1) / 2 * np.log1p(z2 / nu), axis=1)


def select_task(regions: TaskRegions, context: np.ndarray) -> int:
    """Index of the task with the highest relevance score in ``context``."""
    return int(np.argmax(log_relevance(regions, context)))


def channel_concentration(regions: TaskRegions, dims: slice | np.ndarray) -> np.ndarray:
    """How concentrated each task's regions are in some context dimensions, in nats.

    Half the mean log ratio of the pooled variance to the task's variance over
    ``dims``: 0 when the task's members' values there are as varied as all
    demonstrations', large when they all lie close together (the channel
    tells the task from the others).

    Returns
    -------
    concentration : array, shape (n_tasks,)
    """
    ratio = regions.pooled_variance[dims][None, :] / regions.variances[:, dims]
    return 0.5 * np.mean(np.log(ratio), axis=1)


def speech_concentration(regions: TaskRegions, speech_dims: slice | np.ndarray) -> np.ndarray:
    """How concentrated each task's speech regions are, in nats (a diagnostic).

    :func:`channel_concentration` over the speech dimensions: 0 when the
    task's members heard sounds as varied as all sounds heard, large when
    they all heard the same word. The learner's verdict on speech is
    :func:`speech_switch_fraction` or
    :func:`imitlang.learning.sharing.speech_trigger_evidence`, not this.

    Returns
    -------
    concentration : array, shape (n_tasks,)
    """
    return channel_concentration(regions, speech_dims)


def speech_switch_fraction(
    regions: TaskRegions, contexts: np.ndarray, labels: np.ndarray, speech_dims: slice
) -> np.ndarray:
    """Speech relevance: whether what is said decides each task, by the learner's own selection.

    For task ``t``, place the learner in ``t``'s typical scene (the mean of
    its members' context) and let it hear, one at a time, each sound heard
    during the demonstrations of the *other* tasks. The fraction of those
    sounds for which it would no longer select ``t`` says how much speech
    triggers ``t``: near 0 when the scene alone decides (speech ignored),
    large when another word makes it do something else.

    Parameters
    ----------
    regions : TaskRegions
    contexts : array, shape (n_demos, n_context)
    labels : array of int, shape (n_demos,)
    speech_dims : slice
        The speech dimensions of the context.

    Returns
    -------
    fraction : array, shape (n_tasks,)
    """
    contexts = np.asarray(contexts, dtype=float)
    labels = np.asarray(labels)
    out = np.zeros(regions.n_tasks)
    for t in range(regions.n_tasks):
        others = contexts[labels != t]
        if len(others) == 0:
            continue
        typical = contexts[labels == t].mean(axis=0)
        switched = 0
        for sound in others[:, speech_dims]:
            scene = typical.copy()
            scene[speech_dims] = sound
            switched += select_task(regions, scene) != t
        out[t] = switched / len(others)
    return out
