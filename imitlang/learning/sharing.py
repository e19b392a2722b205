"""Task regions shared between tasks, channel by channel (the default's II-D).

Section II-D gives every task its own Gaussian in every context dimension,
estimated from its members alone. With a few demonstrations per task those
estimates are noisy, and in a dimension that matters for neither of two tasks
(where the hand starts, when both start it in the same region) the chance
difference between their two Gaussians alone can decide which one is
selected. Yet the demonstrations say, for each part of the context, which
tasks are alike there: tasks that no word triggers hear the same kind of
random sounds, tasks triggered by a word may all see the object in the same
region, tasks may start the hand in the same place.

So the default variant asks, for each *channel* of the context (the hand's
start, the object's position, the speech vector: see
:data:`imitlang.learning.demonstration.CONTEXT_CHANNELS`), which tasks share one
distribution there, and gives the tasks that share it one Gaussian estimated
from all their members. A channel that two tasks share then adds the same
term to both relevance scores and cancels when they are compared; the
selection is decided by the channels where they differ, as it should be.

The model of one channel, per dimension ``j`` and independently, is the
conjugate Normal-inverse-gamma: ``sigma^2 ~ InvGamma(alpha_0, beta_0)``,
``mu | sigma^2 ~ N(mu_0, sigma^2 / kappa_0)``, ``x | mu, sigma^2 ~ N(mu,
sigma^2)``, with ``mu_0`` the mean of all demonstrations in that dimension
and ``beta_0 = alpha_0 * variance_scale * s_j^2`` scaled by their variance
``s_j^2`` (so the prior is unit-free), ``variance_scale`` set per channel
(:class:`RegionPrior`). Which tasks share is found by agglomeration:
starting from one group per task, the two groups whose union raises the log
evidence most are merged (the log Bayes factor of "one distribution" over
"two", plus ``merge_bias``), until no merge raises it.

Speech then follows the learner's own verdict on it: the tasks it does not
trigger share one background speech region, each task it triggers has its
own (:func:`with_background_channel`). With the switch fraction's verdict
(:func:`~imitlang.learning.selection.speech_switch_fraction`, both variants'
default) the verdicts are taken again with the regions they give until they
agree (:func:`speech_background_regions`). The candidate verdicts come from
the same evidence (:func:`speech_trigger_evidence`): speech triggers a task
when what is heard tells it apart from another task done in the same scene,
the scene being the channels two tasks share.

Every function here is pure; :func:`fit_shared_regions` returns the
:class:`~imitlang.learning.selection.TaskRegions` that :func:`~imitlang.learning.selection.log_relevance`
scores, Gaussian as in II-D. ``docs/algorithm.md`` ("Shared task regions")
gives the evidence for each choice.

References
----------
.. [1] Murphy, K. P. (2007). Conjugate Bayesian analysis of the Gaussian
   distribution. Technical note, University of British Columbia.
.. [2] Heller, K. A., Ghahramani, Z. (2005). Bayesian hierarchical clustering.
   ICML.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.special import gammaln

from .selection import TaskRegions, speech_switch_fraction

__all__ = [
    "RegionPrior",
    "nig_posterior",
    "nig_log_evidence",
    "share_channel",
    "channel_sharing",
    "fit_shared_regions",
    "with_background_channel",
    "speech_background_regions",
    "speech_trigger_evidence",
]


@dataclass(frozen=True)
class RegionPrior:
    """Normal-inverse-gamma prior of one task region, relative to the data.

    Attributes
    ----------
    mean_strength : float
        ``kappa_0``, pseudo-observations behind the prior mean (the mean of
        all demonstrations). Small: a task's mean is its members' mean.
    variance_strength : float
        ``alpha_0``, half the pseudo-observations behind the prior variance.
    variance_scale : float
        ``beta_0 = alpha_0 * variance_scale * s^2``, ``s^2`` being the
        variance of the dimension over all demonstrations (which includes
        the spread between tasks, hence a fraction of it).
    channel_variance_scales : tuple of (str, float) pairs
        ``variance_scale`` of the named channels, in place of the one above.
        Default: the hand's start 1, the object's position 0.1. How much of
        a channel's variance is spread *between* tasks differs by channel:
        where the object lies is often much of what tells tasks apart, so
        that most of its variance is between tasks and a region needs a small
        fraction of it; where the hand starts is often common to all tasks,
        so that its variance is all within tasks, and a small fraction would
        let a few starts that happen to lie close together split off a
        narrow region of their own. The evidence (type-II maximum likelihood
        over scales and partitions) agrees (docs/algorithm.md, "Region prior
        per channel").
    merge_bias : float
        Log prior odds, in nats, added in favour of each merge (0: the
        evidence alone decides).
    evidence_channels : tuple of str
        Channels whose variance scale is not set but chosen from
        ``scale_grid`` by the evidence: the scale, and the sharing it gives,
        that make the tasks' values most probable (type-II maximum
        likelihood). How much of a channel's spread lies within tasks
        differs from one task set to another: where every task starts the
        hand in one region, all of it; where some tasks are triggered by
        where the hand starts, little. Default: the hand's start and the
        object's position. The speech vector keeps its set scale: its
        values are bounded similarities, which a Gaussian models poorly.
    scale_grid : tuple of float
        The variance scales the evidence chooses from.
    """

    mean_strength: float = 0.01
    variance_strength: float = 2.0
    variance_scale: float = 0.3
    channel_variance_scales: tuple[tuple[str, float], ...] = (("hand", 1.0), ("object", 0.1))
    merge_bias: float = 0.0
    evidence_channels: tuple[str, ...] = ("hand", "object")
    scale_grid: tuple[float, ...] = (0.001, 0.003, 0.01, 0.03, 0.1, 0.3, 1.0, 3.0)

    def scale_of(self, channel: str | None) -> float:
        """``variance_scale`` of a channel (the common one for None or an unnamed channel)."""
        return dict(self.channel_variance_scales).get(channel, self.variance_scale)

    def hyperparameters(
        self, contexts: np.ndarray, channel: str | None = None, scale: float | None = None
    ) -> tuple[np.ndarray, float, float, np.ndarray]:
        """``(mu_0, kappa_0, alpha_0, beta_0)`` for data like ``contexts``, shape (n, n_dims).

        ``mu_0`` and ``beta_0`` have shape (n_dims,); ``channel`` names the
        context channel the columns are, for its variance scale (``scale``, when given, instead).
        """
        contexts = np.asarray(contexts, dtype=float)
        pooled = np.maximum(contexts.var(axis=0), 1e-12)
        beta0 = self.variance_strength * (self.scale_of(channel) if scale is None else scale) * pooled
        return contexts.mean(axis=0), self.mean_strength, self.variance_strength, beta0


def nig_posterior(x, mu0, kappa0, alpha0, beta0):
    """Normal-inverse-gamma posterior of each dimension given the samples ``x``.

    Parameters
    ----------
    x : array, shape (n, n_dims)
    mu0, beta0 : array, shape (n_dims,)
    kappa0, alpha0 : float

    Returns
    -------
    mu_n, kappa_n, alpha_n, beta_n
        ``mu_n`` and ``beta_n`` of shape (n_dims,); ``kappa_n = kappa_0 + n``,
        ``alpha_n = alpha_0 + n / 2``,
        ``beta_n = beta_0 + SS / 2 + kappa_0 n (xbar - mu_0)^2 / (2 kappa_n)``.
    """
    x = np.atleast_2d(np.asarray(x, dtype=float))
    n = len(x)
    mean = x.mean(axis=0)
    ss = ((x - mean) ** 2).sum(axis=0)
    kappa_n = kappa0 + n
    mu_n = (kappa0 * mu0 + n * mean) / kappa_n
    alpha_n = alpha0 + n / 2
    beta_n = beta0 + 0.5 * ss + kappa0 * n * (mean - mu0) ** 2 / (2 * kappa_n)
    return mu_n, kappa_n, alpha_n, beta_n


def nig_log_evidence(x, mu0, kappa0, alpha0, beta0) -> float:
    """Log marginal likelihood of the samples ``x``, summed over dimensions.

    ``log p(x) = sum_j [lnG(alpha_n) - lnG(alpha_0) + alpha_0 ln beta_0j
    - alpha_n ln beta_nj + (ln kappa_0 - ln kappa_n) / 2 - (n / 2) ln 2 pi]``.

    Parameters
    ----------
    x : array, shape (n, n_dims)
    mu0, beta0 : array, shape (n_dims,)
    kappa0, alpha0 : float

    Returns
    -------
    log_evidence : float
    """
    x = np.atleast_2d(np.asarray(x, dtype=float))
    n = len(x)
    _, kappa_n, alpha_n, beta_n = nig_posterior(x, mu0, kappa0, alpha0, beta0)
    per_dim = (gammaln(alpha_n) - gammaln(alpha0) + alpha0 * np.log(beta0) - alpha_n * np.log(beta_n)
               + 0.5 * (np.log(kappa0) - np.log(kappa_n)) - 0.5 * n * np.log(2 * np.pi))
    return float(np.sum(per_dim))


def _statistics(x: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """Count, sum and sum of squares of samples (n, n_dims): what the evidence of their union needs."""
    return float(len(x)), x.sum(axis=0), (x ** 2).sum(axis=0)


def _log_evidence_of(n, s1, s2, mu0, kappa0, alpha0, beta0) -> np.ndarray:
    """:func:`nig_log_evidence` from sufficient statistics, over any leading shape.

    Parameters
    ----------
    n : array, shape (...)
    s1, s2 : array, shape (..., n_dims)
        Sums and sums of squares.
    """
    n = np.asarray(n, dtype=float)
    mean = s1 / n[..., None]
    ss = np.maximum(s2 - n[..., None] * mean ** 2, 0.0)
    kappa_n = kappa0 + n[..., None]
    alpha_n = alpha0 + n[..., None] / 2
    beta_n = beta0 + 0.5 * ss + kappa0 * n[..., None] * (mean - mu0) ** 2 / (2 * kappa_n)
    per_dim = (gammaln(alpha_n) - gammaln(alpha0) + alpha0 * np.log(beta0) - alpha_n * np.log(beta_n)
               + 0.5 * (np.log(kappa0) - np.log(kappa_n)) - 0.5 * n[..., None] * np.log(2 * np.pi))
    return per_dim.sum(axis=-1)


def share_channel(samples, mu0, kappa0, alpha0, beta0, merge_bias: float = 0.0) -> list[list[int]]:
    """Which tasks share one distribution in a channel, by agglomeration.

    Parameters
    ----------
    samples : list of arrays, each shape (n_t, n_dims)
        The channel's values of each task's members.
    mu0, beta0 : array, shape (n_dims,)
    kappa0, alpha0 : float
        The prior (:meth:`RegionPrior.hyperparameters`).
    merge_bias : float
        Log prior odds added to each merge.

    Returns
    -------
    groups : list of lists of int
        A partition of ``range(len(samples))``, each group ascending, groups
        ordered by their first task.
    """
    stats = [_statistics(np.atleast_2d(np.asarray(s, dtype=float))) for s in samples]
    groups = [[t] for t in range(len(samples))]
    n, s1, s2 = (np.array([s[i] for s in stats]) for i in range(3))  # per group: count, sum, sum of squares
    own = _log_evidence_of(n, s1, s2, mu0, kappa0, alpha0, beta0)
    while len(groups) > 1:
        # the evidence of every pair's union at once, from the groups' sufficient statistics
        union = _log_evidence_of(n[:, None] + n[None, :], s1[:, None] + s1[None, :], s2[:, None] + s2[None, :],
                                 mu0, kappa0, alpha0, beta0)
        gain = union - own[:, None] - own[None, :] + merge_bias
        gain[np.tril_indices(len(groups))] = -np.inf
        i, j = np.unravel_index(int(np.argmax(gain)), gain.shape)
        if not gain[i, j] > 0.0:
            break
        groups[i] = sorted(groups[i] + groups[j])
        del groups[j]
        n[i], s1[i], s2[i], own[i] = n[i] + n[j], s1[i] + s1[j], s2[i] + s2[j], union[i, j]
        n, s1, s2, own = (np.delete(a, j, axis=0) for a in (n, s1, s2, own))
    return sorted(groups)


def fit_shared_regions(
    contexts: np.ndarray,
    labels: np.ndarray,
    n_tasks: int,
    channels: dict[str, slice],
    prior: RegionPrior = RegionPrior(),
) -> TaskRegions:
    """Task regions in which tasks alike in a channel share its Gaussian.

    Parameters
    ----------
    contexts : array, shape (n_demos, n_context)
    labels : array of int, shape (n_demos,)
        Task of each demonstration, in ``0 .. n_tasks - 1``.
    n_tasks : int
    channels : dict of str to slice
        The parts of the context that are shared or not as a whole; they
        must cover every context dimension once.
    prior : RegionPrior

    Returns
    -------
    regions : TaskRegions
        ``means`` and ``variances`` of shape (n_tasks, n_context): in each
        channel, the posterior mean and the predictive variance
        ``beta_n (kappa_n + 1) / (alpha_n kappa_n)`` of the group the task is
        in (Gaussian, ``dof`` None); ``shared`` gives the groups of each
        channel.
    """
    contexts = np.asarray(contexts, dtype=float)
    labels = np.asarray(labels)
    n_context = contexts.shape[1]
    covered = np.zeros(n_context, dtype=int)
    for part in channels.values():
        covered[part] += 1
    if not np.all(covered == 1):
        raise ValueError(f"channels must cover each of the {n_context} context dimensions once, got {channels}")
    counts = np.bincount(labels, minlength=n_tasks)[:n_tasks]
    if np.any(counts == 0):
        raise ValueError(f"tasks {np.flatnonzero(counts == 0).tolist()} have no member demonstrations")
    means = np.zeros((n_tasks, n_context))
    variances = np.zeros_like(means)
    shared = {}
    for name, part in channels.items():
        shared[name], hyper = channel_sharing(contexts, labels, n_tasks, name, part, prior)
        _fit_groups(contexts, labels, shared[name], part, hyper, means, variances)
    return TaskRegions(means, variances, np.var(contexts, axis=0), None, shared)


def channel_sharing(
    contexts: np.ndarray,
    labels: np.ndarray,
    n_tasks: int,
    channel: str,
    part: slice,
    prior: RegionPrior = RegionPrior(),
) -> tuple[list[list[int]], tuple]:
    """Which tasks share one channel, and the prior they were found with.

    For a channel of ``prior.evidence_channels`` the variance scale is chosen
    from ``prior.scale_grid`` by the evidence: the scale whose agglomerative
    partition (:func:`share_channel`) has the highest summed log evidence
    (type-II maximum likelihood); any other channel keeps its set scale.

    Returns
    -------
    groups : list of lists of int
        As :func:`share_channel`.
    hyper : tuple
        ``(mu_0, kappa_0, alpha_0, beta_0)`` of the chosen scale (:meth:`RegionPrior.hyperparameters`).
    """
    samples = [contexts[labels == t, part] for t in range(n_tasks)]
    scales = prior.scale_grid if channel in prior.evidence_channels else (None,)
    best = None
    for scale in scales:
        hyper = prior.hyperparameters(contexts[:, part], channel, scale)
        groups = share_channel(samples, *hyper, prior.merge_bias)
        evidence = float(sum(_log_evidence_of(*_statistics(np.concatenate([samples[t] for t in g])), *hyper)
                             for g in groups))
        if best is None or evidence > best[0]:
            best = (evidence, groups, hyper)
    return best[1], best[2]


def _fit_groups(contexts, labels, groups, part, hyper, means, variances):
    """Write each group's region in channel ``part`` (posterior mean, predictive variance) for its tasks.

    ``hyper`` is the channel's ``(mu_0, kappa_0, alpha_0, beta_0)`` (:meth:`RegionPrior.hyperparameters`).
    """
    for group in groups:
        mu_n, kappa_n, alpha_n, beta_n = nig_posterior(contexts[np.isin(labels, group), part], *hyper)
        for t in group:
            means[t, part] = mu_n
            variances[t, part] = beta_n * (kappa_n + 1) / (alpha_n * kappa_n)


def with_background_channel(
    regions: TaskRegions,
    contexts: np.ndarray,
    labels: np.ndarray,
    channel: str,
    part: slice,
    background: np.ndarray,
    prior: RegionPrior = RegionPrior(),
) -> TaskRegions:
    """The regions with one channel re-fitted from what the learner found it triggers.

    The tasks the channel does not trigger, by the learner's own verdict
    (:func:`~imitlang.learning.selection.speech_switch_fraction`), get one region
    fitted on all their members' values, so the channel adds the same term to
    each of them and cancels between them; each task it does trigger gets its
    own region from its own members, since two triggered tasks that shared it
    could no longer be told apart by what triggers them. Without this, a few
    random sounds per task could share one untriggered task's speech region
    with one triggered task and another's with another, and a random sound
    would then decide between the untriggered tasks; or a trigger word heard
    ambiguously in one demonstration could merge two triggered tasks.

    Parameters
    ----------
    regions : TaskRegions
        From :func:`fit_shared_regions`; other channels are kept.
    contexts : array, shape (n_demos, n_context)
    labels : array of int, shape (n_demos,)
    channel : str
        Its name in ``regions.shared``.
    part : slice
        Its dimensions.
    background : array of int
        The tasks the channel does not trigger.
    prior : RegionPrior

    Returns
    -------
    regions : TaskRegions
        ``shared[channel]`` is one group per triggered task and one group of
        the background tasks.
    """
    contexts = np.asarray(contexts, dtype=float)
    labels = np.asarray(labels)
    background = sorted(int(t) for t in background)
    groups = sorted([[t] for t in range(regions.n_tasks) if t not in background] + ([background] if background else []))
    means, variances = regions.means.copy(), regions.variances.copy()
    _fit_groups(contexts, labels, groups, part, prior.hyperparameters(contexts[:, part], channel), means, variances)
    shared = {**(regions.shared or {}), channel: groups}
    return TaskRegions(means, variances, regions.pooled_variance, regions.dof, shared)


def speech_background_regions(
    regions: TaskRegions,
    contexts: np.ndarray,
    labels: np.ndarray,
    part: slice,
    threshold: float,
    prior: RegionPrior = RegionPrior(),
    max_rounds: int = 5,
) -> tuple[TaskRegions, np.ndarray, np.ndarray]:
    """Speech regions and the verdicts "speech triggers this task" that agree with each other.

    The verdicts of ``regions`` (:func:`~imitlang.learning.selection.speech_switch_fraction`
    above ``threshold``) give the background tasks of
    :func:`with_background_channel`; the verdicts are then taken again with
    the regions they produced, until they no longer change (at most
    ``max_rounds`` rounds). A verdict taken with regions in which one
    untriggered task's random sounds happen to sit apart from another's says
    that sounds switch it away; with the background region that split is
    gone, and so is the wrong verdict.

    Parameters
    ----------
    regions : TaskRegions
        From :func:`fit_shared_regions`.
    contexts : array, shape (n_demos, n_context)
    labels : array of int, shape (n_demos,)
    part : slice
        The speech dimensions (channel "speech").
    threshold : float
    prior : RegionPrior
    max_rounds : int
        At least 1.

    Returns
    -------
    regions : TaskRegions
    fraction : array, shape (n_tasks,)
        The switch fraction of each task with the returned regions (with
        the regions before, when they find every task triggered: then the
        first regions are returned).
    triggers : array of bool, shape (n_tasks,)
        ``fraction > threshold``; if the verdicts still changed after
        ``max_rounds``, the verdicts the returned regions were built from.
    """
    first = regions
    fraction = speech_switch_fraction(first, contexts, labels, part)
    triggers = fraction > threshold
    for round_ in range(max_rounds):
        if triggers.all():  # nothing in the background: the first regions
            return first, fraction, triggers
        regions = with_background_channel(first, contexts, labels, "speech", part, np.flatnonzero(~triggers), prior)
        fraction = speech_switch_fraction(regions, contexts, labels, part)
        again = fraction > threshold
        if np.array_equal(again, triggers) or round_ == max_rounds - 1:
            break
        triggers = again
    return regions, fraction, triggers


def _mixture_evidence(n, s1, s2, hypers) -> np.ndarray:
    """Log evidence from sufficient statistics with the prior's variance scale uniform over ``hypers``.

    ``log (1/S) sum_s p(x | hyper_s)``: a scale-mixture prior, so that a tight group of sounds (one
    word) and a spread one (random sounds) are each scored at the scales that suit them.
    """
    each = np.stack([_log_evidence_of(n, s1, s2, *hyper) for hyper in hypers])
    return np.logaddexp.reduce(each, axis=0) - np.log(len(hypers))


def _pair_sharing(n, s1, s2, evidence) -> np.ndarray:
    """Log Bayes factor of one distribution for tasks ``t`` and ``u`` against one each, shape (T, T).

    ``n``, ``s1``, ``s2``: each task's count, sums and sums of squares; ``evidence(n, s1, s2)`` the log
    evidence over any leading shape.
    """
    own = evidence(n, s1, s2)
    union = evidence(n[:, None] + n[None, :], s1[:, None] + s1[None, :], s2[:, None] + s2[None, :])
    return union - own[:, None] - own[None, :]


def speech_trigger_evidence(
    contexts: np.ndarray,
    labels: np.ndarray,
    n_tasks: int,
    channels: dict[str, slice],
    prior: RegionPrior = RegionPrior(),
    speech: str = "speech",
    sounds_apart: bool = False,
    max_rounds: int = 5,
) -> tuple[np.ndarray, np.ndarray]:
    """Whether what is said triggers each task: a Bayes factor from a model of the context (II-D).

    What is said triggers a task when it is what tells the task apart from
    another task done in the same scene ("consistently making certain
    movements in response to certain words and making other movements in
    response to certain object positions", paper fig. 1). Two hypotheses about
    task ``t`` are compared with the Normal-inverse-gamma evidence of
    :func:`share_channel`:

    * *triggered*: some other task ``u`` shares ``t``'s scene (one
      distribution explains both tasks' values in every channel but speech:
      where the hand starts, where the object is) and is told from ``t`` by
      what is heard (two distributions explain their sounds better than one);
      with ``sounds_apart``, ``t``'s sounds also come from a region of their own;
    * *not triggered*: otherwise (with ``sounds_apart``, ``t``'s sounds being
      drawn from the background that the untriggered tasks share).

    With even prior odds for each of the ``K`` channel events, the
    probability of the conjunction for the most probable ``u`` is
    ``p_t = max_u prod_c sigmoid(b_tuc)`` (``b_tuc`` the log Bayes factor of
    sharing channel ``c``, negated for speech); its log Bayes factor against
    the other ``2^K - 1`` cases is ``logit(p_t) + log(2^K - 1)``: the *scene
    term*, the whole verdict without ``sounds_apart``. With it, to it is
    added the log Bayes factor of ``t``'s sounds under a region of their own
    against their pooling with the sounds of the other untriggered tasks (0
    when there is none). At first the background is every other task's
    sounds; the verdicts are then taken again with the background of the
    tasks they find untriggered, until they no longer change (at most
    ``max_rounds`` rounds). When they come back to an earlier round's
    instead (a cycle: with two tasks alone in their scenes, each hearing its
    own kind of sound, the background is either task or none), the round of
    the cycle is kept whose verdicts make the context most probable: the sum
    of the triggered tasks' scene terms and of the log evidence of the
    sounds, each triggered task's on its own and the untriggered tasks'
    pooled.

    A task alone in its scene is never judged triggered by the words heard
    in other scenes, which the switch fraction
    (:func:`~imitlang.learning.selection.speech_switch_fraction`) does when
    another task's word, placed in its scene, outweighs the object. The
    scene channels use the prior the shared regions use
    (:func:`channel_sharing`); the speech channel's variance scale is
    marginalised over ``prior.scale_grid`` (:func:`_mixture_evidence`), since a
    word's sounds are tight and random sounds are not.

    The scene term alone misses word tasks with few demonstrations whose
    scenes differ by chance (a person teaching two words, three
    demonstrations each, at random placements), and takes an object task
    whose region touches the word tasks' scene for a word task; the sounds
    term mends both where a word's sounds are alike. But it models the untriggered
    tasks' sounds as one Gaussian: where the hearing places other words
    near a trigger word's prototype (a soft assignment over the trigger
    words, heard from a real voice), that background explains a word
    task's sounds as well as a region of their own, and the term turns
    right verdicts wrong (``docs/algorithm.md``, "The default's speech
    verdict").

    Parameters
    ----------
    contexts : array, shape (n_demos, n_context)
    labels : array of int, shape (n_demos,)
        Task of each demonstration, in ``0 .. n_tasks - 1``.
    n_tasks : int
    channels : dict of str to slice
        The context's channels (:data:`imitlang.learning.demonstration.CONTEXT_CHANNELS`).
    prior : RegionPrior
    speech : str
        The name of the speech channel in ``channels``.
    sounds_apart : bool
        Whether a triggered task's sounds must also stand apart from those of
        the untriggered tasks (False: the scene term alone).
    max_rounds : int
        At least 1: the rounds of verdicts with ``sounds_apart``.

    Returns
    -------
    log_bayes_factor : array, shape (n_tasks,)
        Nats in favour of "speech triggers the task" (``-inf`` for a task
        with no other task to be told from); ``expit`` of it is the
        probability at even prior odds.
    triggers : array of bool, shape (n_tasks,)
        ``log_bayes_factor > 0``.
    """
    contexts = np.asarray(contexts, dtype=float)
    labels = np.asarray(labels)
    if speech not in channels:
        raise ValueError(f"channels must hold the speech channel {speech!r}, got {sorted(channels)}")
    if max_rounds < 1:
        raise ValueError(f"max_rounds must be at least 1, got {max_rounds}")

    def statistics(part):
        rows = [contexts[labels == t, part] for t in range(n_tasks)]
        return (np.array([len(r) for r in rows], dtype=float), np.array([r.sum(axis=0) for r in rows]),
                np.array([(r ** 2).sum(axis=0) for r in rows]))

    log_p = np.zeros((n_tasks, n_tasks))
    for name, part in channels.items():
        if name == speech:
            continue
        _, hyper = channel_sharing(contexts, labels, n_tasks, name, part, prior)
        log_p += _log_sigmoid(_pair_sharing(*statistics(part), lambda n, s1, s2: _log_evidence_of(n, s1, s2, *hyper)))
    sounds = statistics(channels[speech])
    hypers = [prior.hyperparameters(contexts[:, channels[speech]], speech, scale) for scale in prior.scale_grid]

    def evidence(n, s1, s2):
        return _mixture_evidence(n, s1, s2, hypers)

    log_p += _log_sigmoid(-_pair_sharing(*sounds, evidence))
    np.fill_diagonal(log_p, -np.inf)
    best = log_p.max(axis=1)
    scene = best - np.log(np.maximum(-np.expm1(best), np.finfo(float).tiny)) + np.log(2.0 ** len(channels) - 1)
    if not sounds_apart:
        return scene, scene > 0
    n, s1, s2 = sounds
    own = evidence(n, s1, s2)
    triggers = np.zeros(n_tasks, dtype=bool)  # at first every other task's sounds are the background
    seen, rounds = [triggers], []
    for _ in range(max_rounds):
        rounds.append(scene + _apart_from_background(n, s1, s2, own, ~triggers, evidence))
        triggers = rounds[-1] > 0
        if any(np.array_equal(triggers, earlier) for earlier in seen):
            break
        seen.append(triggers)
    # rounds[i] was taken with the verdicts seen[i]; the last verdicts equal those of seen[start]: the last
    # round's own (converged), or an earlier round's (a cycle: rounds[start:])
    start = next((i for i, earlier in enumerate(seen) if np.array_equal(triggers, earlier)), len(rounds) - 1)
    cycle = rounds[min(start, len(rounds) - 1):]

    def log_evidence(verdicts):  # of every task's scene term and of the sounds, for these verdicts
        background = ~verdicts
        pooled = evidence(n[background].sum(), s1[background].sum(axis=0), s2[background].sum(axis=0)) \
            if background.any() else 0.0
        return float(scene[verdicts].sum() + own[verdicts].sum() + pooled)

    log_bf = max(cycle, key=lambda r: log_evidence(r > 0))
    return log_bf, log_bf > 0


def _apart_from_background(n, s1, s2, own, background, evidence):
    """Log Bayes factor of each task's sounds under a region of their own against their pooling with the
    sounds of the other ``background`` tasks (0 where there is none)."""
    rest_n = n[background].sum() - n * background
    rest_s1 = s1[background].sum(axis=0) - s1 * background[:, None]
    rest_s2 = s2[background].sum(axis=0) - s2 * background[:, None]
    pooled = rest_n > 0
    apart = np.zeros(len(n))
    if pooled.any():
        rest = evidence(rest_n[pooled], rest_s1[pooled], rest_s2[pooled])
        union = evidence(n[pooled] + rest_n[pooled], s1[pooled] + rest_s1[pooled], s2[pooled] + rest_s2[pooled])
        apart[pooled] = own[pooled] + rest - union
    return apart


def _log_sigmoid(x: np.ndarray) -> np.ndarray:
    """``log(1 / (1 + exp(-x)))``, without overflow."""
    return -np.logaddexp(0.0, -x)
