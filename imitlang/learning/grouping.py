"""Grouping unlabeled demonstrations into tasks (paper, section II-C).

The memberships ``m[i, t]`` (shape ``(n_demos, n_candidates)``, each row
summing to 1) are the state of a dynamical system. Each of the 50 steps
applies three updates to the old memberships ``M_s`` to get ``M_mod``:

1. policy difference, with tension (:func:`policy_update`);
2. framing similarity (:func:`framing_update`);
3. preferring few tasks (:func:`few_tasks_update`);

then mixes ``M_{s+1} = 0.5 M_s + 0.5 M_mod`` (:func:`grouping_step`).
After the last step each task gets the framing in which its members look
most alike (:func:`task_framings`).

Everything here is a pure function of arrays except :func:`group`, which
runs the steps and calls an observer with the full state after each one.
Multiplicative updates are carried out in log space; they are the same
products as the printed sequential updates, without underflow. The
candidate tasks are the columns of the membership matrix; the tasks found
are the columns that hold some demonstration (:func:`tasks_of`).
Readings of the text and departures of the ``default`` variant are listed,
with their evidence, in ``docs/algorithm.md``.

References
----------
.. [1] Cederborg, T., Oudeyer, P.-Y. (2010). Imitation learning of motor
   primitives and language bootstrapping in robots. IEEE/RSJ IROS.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from typing import Callable, Literal, Sequence

import numpy as np

from imitlang.numerics.neighbours import nearest_neighbours

from .candidates import ALL_PAIRS_UP_TO, all_pairs, candidate_pairs
from .demonstration import CONTEXT_CHANNELS, Demonstration
from .framing import FRAMINGS, Framing
from .task_clustering import (
    affinity_memberships,
    context_distances,
    numbered_by_first,
    policy_distances,
    propagate_tasks,
    spectral_tasks,
    task_affinity,
)

__all__ = [
    "GroupingConfig",
    "GroupingState",
    "GroupingResult",
    "policy_differences",
    "pair_differences",
    "candidate_differences",
    "extend_pair_differences",
    "initial_memberships",
    "warm_start",
    "extend_differences",
    "regroup",
    "group_incrementally",
    "floor_and_normalize",
    "weighted_mean_error",
    "policy_weights",
    "policy_update",
    "framing_preference",
    "framing_update",
    "few_tasks_update",
    "tasks_of",
    "join_fragments",
    "grouping_step",
    "task_framings",
    "group",
]


@dataclass(frozen=True)
class GroupingConfig:
    """Parameters of the grouping dynamical system.

    Attributes
    ----------
    framings : tuple of Framing
        The framings a task may be defined in.
    velocity_weight : float
        Weight of hand velocity in the task-space distance.
    compare_points : int
        Points of demonstration ``m`` compared with their nearest neighbours
        in ``n`` for ``diff_mn`` (the paper uses 10).
    preference : {"printed", "mean_one"}
        ``W_mf`` as printed (divided by ``F`` times the sum, so it averages
        ``1/F^2``) or as the text says it should (averaging 1).
    push : {"printed", "inverted"}
        Factors when two demonstrations prefer different framings: as printed
        (``W_mf/W_nf`` and ``W_nf/W_mf``, both above 1, which pulls) or
        inverted so that they push each other out, as the text says.
    framing_strength : float
        Exponent on every framing factor (1 as printed). With ``W_mf``
        averaging 1, full-strength factors multiply over all ``n`` and swamp
        the policy update; ``1 / (n_demos - 1)`` makes them a geometric mean.
    framing_weight : float, optional
        When set, the exponent is ``framing_weight / (n_demos - 1)`` instead of
        ``framing_strength``: the framing factors' product over the other
        demonstrations is then a weighted geometric mean, whose pull does not
        grow with their number (a fixed exponent multiplies it by ``n_demos``
        and, with enough demonstrations, groups every demonstration preferring
        a framing into one task).
    join_fragments : bool
        After the last step, unsettled tasks that are closer to each other
        than to any settled task become one task (:func:`join_fragments`;
        False as printed).
    arrival_steps : int
        Steps of an incremental regrouping after one arrival
        (:func:`regroup`), more while a demonstration is undecided: it starts
        from the memberships already found, and each step's mixing halves
        what is left of the start's difference from the new fixed point.
    steps, floor, mix : int, float, float
        50 steps, the floor 0.0001 and the 0.5 mixing of II-C. The floor is
        applied at every renormalisation ("as soon as all the values m_it are
        changed the probabilities ... are re-normalized"): five per step.
    method : {"dynamics", "spectral"}
        How the memberships are found: the membership dynamics of II-C (as
        printed), or the tasks as the blocks of the demonstrations' policy
        and context affinities (:mod:`imitlang.learning.task_clustering`),
        which uses ``neighbourhoods`` and ``context_floor`` and none of the
        dynamics' parameters.
    difference : {"mean", "median"}
        The statistic of ``diff_mnf`` over the compared samples
        (:func:`policy_differences`; the mean as printed).
    neighbourhoods, context_floor : tuple of int, float
        Of the spectral grouping (:func:`imitlang.learning.task_clustering.spectral_tasks`).
    """

    framings: tuple[Framing, ...] = FRAMINGS
    velocity_weight: float = 1.0
    compare_points: int = 10
    preference: Literal["printed", "mean_one"] = "printed"
    push: Literal["printed", "inverted"] = "printed"
    framing_strength: float = 1.0
    join_fragments: bool = False
    framing_weight: float | None = None
    steps: int = 50
    floor: float = 1e-4
    mix: float = 0.5
    arrival_steps: int = 5
    method: Literal["dynamics", "spectral"] = "dynamics"
    difference: Literal["mean", "median"] = "mean"
    neighbourhoods: tuple[int, ...] = (1, 2, 3, 4, 5, 6, 7)
    context_floor: float = 0.25


@dataclass(frozen=True)
class GroupingState:
    """The state after one grouping step, as handed to an observer.

    Attributes
    ----------
    step : int
        0 for the random initial memberships, then 1 .. ``steps``.
    memberships : array, shape (n_demos, n_candidates)
    tension : array, shape (n_candidates,)
        ``T_t`` of the policy update of this step (zeros at step 0).
    mass : array, shape (n_candidates,)
        Sum of memberships of each candidate task.
    framing_preference : array, shape (n_demos, n_framings)
        ``W_mf``.
    """

    step: int
    memberships: np.ndarray
    tension: np.ndarray
    mass: np.ndarray
    framing_preference: np.ndarray


@dataclass(frozen=True)
class GroupingResult:
    """Outcome of the grouping.

    Attributes
    ----------
    memberships : array, shape (n_demos, n_candidates)
    columns : array of int, shape (n_tasks,)
        The candidate column of each task found (:func:`tasks_of`, and
        :func:`join_fragments` when the config asks for it).
    labels : array of int, shape (n_demos,)
        Index into ``columns`` of each demonstration's task.
    framings : array of int, shape (n_tasks,)
        Index into the config's framings of each task's framing.
    differences : array, shape (n_demos, n_demos, n_framings)
        ``diff_mnf``.
    history : list of GroupingState
    """

    memberships: np.ndarray
    columns: np.ndarray
    labels: np.ndarray
    framings: np.ndarray
    differences: np.ndarray
    history: list[GroupingState] = field(repr=False)

    @property
    def n_tasks(self) -> int:
        return len(self.columns)

    def certain_fraction(self, high: float = 0.95, low: float = 0.005) -> float:
        """Fraction of memberships above ``high`` or below ``low`` (paper, fig. 2)."""
        m = self.memberships
        return float(np.mean((m > high) | (m < low)))


# --------------------------------------------------------------------- policy difference


def _compare_indices(n_samples: int, n_points: int) -> np.ndarray:
    """``n_points`` sample indices spread evenly over a demonstration."""
    return np.unique(np.linspace(0, n_samples - 1, n_points).round().astype(int))


def policy_differences(
    demonstrations: Sequence[Demonstration],
    framings: Sequence[Framing],
    velocity_weight: float,
    compare_points: int = 10,
    statistic: str = "mean",
) -> np.ndarray:
    """Policy differences ``diff_mnf`` between demonstrations, per framing (II-C).

    For each framing, ``compare_points`` samples of ``m`` are matched to their
    nearest samples of ``n`` in that framing's task space, and ``diff_mnf`` is
    the mean squared difference of their policy outputs (as printed), or with
    ``statistic="median"`` its median: the difference of the part the two
    demonstrations share, which a stretch of ``m`` with no counterpart in
    ``n`` (an approach from another side, the part of an open stroke ``n``
    did not draw) does not raise as long as it is less than half of ``m``.
    The compared points of every ``m`` are looked up in ``n`` in one query of
    ``n``'s KD-tree.

    Returns
    -------
    diff : array, shape (n_demos, n_demos, n_framings)
        Zero on the diagonal.
    """
    n = len(demonstrations)
    return _differences(demonstrations, framings, velocity_weight, compare_points, np.arange(n), np.arange(n),
                        statistic)


def _compared_samples(demonstrations, rows, compare_points):
    """The compared samples of each of ``rows``, stacked: their indices per row, the row (position in
    ``rows``) of each, and the number of each row's."""
    compared = [_compare_indices(demonstrations[m].n_samples, compare_points) for m in rows]
    owner = np.repeat(np.arange(len(rows)), [len(i) for i in compared])  # the row of each compared point
    return compared, owner, np.bincount(owner, minlength=len(rows))


def _nearest_errors(demo: Demonstration, framing: Framing, velocity_weight: float, queries: np.ndarray,
                    outputs: np.ndarray, owner: np.ndarray, counts: np.ndarray, statistic: str = "mean") -> np.ndarray:
    """``diff_mnf`` of the demonstrations ``m`` that own the queries against ``n = demo`` (II-C): the mean
    (or the median, ``statistic``), over each owner's compared samples, of the squared difference between
    its outputs and those of ``demo``'s nearest samples in the framing's task space, shape (len(counts),)."""
    nearest = nearest_neighbours(demo.task_space_tree(framing, velocity_weight), queries)[:, 0]
    squared = np.sum((outputs - demo.outputs[nearest]) ** 2, axis=1)
    if statistic == "mean":
        return np.bincount(owner, weights=squared, minlength=len(counts)) / counts
    if statistic != "median":
        raise ValueError(f"unknown difference statistic {statistic!r}; known: 'mean', 'median'")
    ranked = squared[np.lexsort((squared, owner))]  # each owner's errors together, ascending
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(int)
    return 0.5 * (ranked[starts + (counts - 1) // 2] + ranked[starts + counts // 2])


def _differences(demonstrations, framings, velocity_weight, compare_points, rows, cols,
                 statistic: str = "mean") -> np.ndarray:
    """``diff[rows][:, cols]`` of :func:`policy_differences`, each entry computed as there, shape
    (len(rows), len(cols), n_framings)."""
    compared, owner, counts = _compared_samples(demonstrations, rows, compare_points)
    outputs = np.vstack([demonstrations[m].outputs[i] for m, i in zip(rows, compared)])
    diff = np.zeros((len(rows), len(cols), len(framings)))
    for f, framing in enumerate(framings):
        queries = np.vstack([demonstrations[m].task_space(framing, velocity_weight)[i] for m, i in zip(rows, compared)])
        for k, j in enumerate(cols):
            diff[:, k, f] = _nearest_errors(demonstrations[j], framing, velocity_weight, queries, outputs, owner,
                                            counts, statistic)
        diff[np.asarray(rows)[:, None] == np.asarray(cols)[None, :], f] = 0.0
    return diff


def pair_differences(
    demonstrations: Sequence[Demonstration],
    pairs: np.ndarray,
    framings: Sequence[Framing],
    velocity_weight: float,
    compare_points: int = 10,
    statistic: str = "mean",
) -> np.ndarray:
    """The policy differences ``diff_mnf`` of the given pairs only, both ways (II-C).

    Each entry is computed as :func:`policy_differences` computes it (the same
    look-up, :func:`_nearest_errors`): the compared samples of every
    demonstration paired with ``n`` are looked up in ``n``'s KD-tree in one
    query. Memory: the result, ``16 n_pairs n_framings`` bytes, and one
    column's queries at a time; no (n_demos, n_demos) array.

    Parameters
    ----------
    demonstrations : sequence of Demonstration
    pairs : array of int, shape (n_pairs, 2)
        ``(i, j)`` with ``i != j`` (:func:`imitlang.learning.candidates.candidate_pairs`).
    framings : sequence of Framing
    velocity_weight : float
    compare_points : int

    Returns
    -------
    diff : array, shape (n_pairs, 2, n_framings)
        ``diff[p, 0, f] = diff_ijf`` and ``diff[p, 1, f] = diff_jif`` for ``pairs[p] = (i, j)``.
    """
    pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    n = len(demonstrations)
    if len(pairs) and (pairs.min() < 0 or pairs.max() >= n):
        raise ValueError(f"pairs name demonstrations outside 0 .. {n - 1}")
    if np.any(pairs[:, 0] == pairs[:, 1]):
        raise ValueError("a pair must be of two different demonstrations")
    rows = np.concatenate([pairs[:, 0], pairs[:, 1]])  # entry e: diff[rows[e], cols[e]]
    cols = np.concatenate([pairs[:, 1], pairs[:, 0]])
    held = np.unique(rows)
    compared, _, n_compared = _compared_samples(demonstrations, held, compare_points)
    counts_of = np.zeros(n, dtype=n_compared.dtype)
    counts_of[held] = n_compared
    outputs = {m: demonstrations[m].outputs[i] for m, i in zip(held, compared)}
    spaces = [{m: demonstrations[m].task_space(framing, velocity_weight)[i] for m, i in zip(held, compared)}
              for framing in framings]
    diff = np.zeros((len(rows), len(framings)))
    order = np.argsort(cols, kind="stable")
    starts = np.flatnonzero(np.r_[True, np.diff(cols[order]) != 0])
    for entries in np.split(order, starts[1:]) if len(order) else []:
        j, members = int(cols[entries[0]]), rows[entries]
        counts = counts_of[members]
        owner = np.repeat(np.arange(len(members)), counts)
        column_outputs = np.vstack([outputs[m] for m in members])
        for f, framing in enumerate(framings):
            queries = np.vstack([spaces[f][m] for m in members])
            diff[entries, f] = _nearest_errors(demonstrations[j], framing, velocity_weight, queries,
                                               column_outputs, owner, counts, statistic)
    return diff.reshape(2, len(pairs), len(framings)).transpose(1, 0, 2).copy()


def extend_pair_differences(
    demonstrations: Sequence[Demonstration],
    pairs: np.ndarray,
    known_pairs: np.ndarray,
    known: np.ndarray,
    framings: Sequence[Framing],
    velocity_weight: float,
    compare_points: int = 10,
    statistic: str = "mean",
) -> np.ndarray:
    """:func:`pair_differences` of ``pairs``, computing only those not among ``known_pairs``.

    After one arrival (:class:`imitlang.learning.candidates.CandidateGraph`) the
    pairs are mostly those held before, and the new ones are the newcomer's:
    its cost is that of the new pairs alone.

    Parameters
    ----------
    pairs : array of int, shape (n_pairs, 2)
    known_pairs : array of int, shape (n_known, 2)
    known : array, shape (n_known, 2, n_framings)
        :func:`pair_differences` of ``known_pairs``.

    Returns
    -------
    diff : array, shape (n_pairs, 2, n_framings)
    """
    pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    known_pairs = np.asarray(known_pairs, dtype=np.int64).reshape(-1, 2)
    if len(known) != len(known_pairs):
        raise ValueError(f"{len(known)} known differences for {len(known_pairs)} known pairs")
    width = max(len(demonstrations), 1)
    key, known_key = pairs[:, 0] * width + pairs[:, 1], known_pairs[:, 0] * width + known_pairs[:, 1]
    sort = np.argsort(known_key)
    at = np.clip(np.searchsorted(known_key[sort], key), 0, max(len(known_key) - 1, 0))
    found = (known_key[sort][at] == key) if len(known_key) else np.zeros(len(key), bool)
    diff = np.zeros((len(pairs), 2, len(framings)))
    diff[found] = known[sort[at[found]]]
    diff[~found] = pair_differences(demonstrations, pairs[~found], framings, velocity_weight, compare_points,
                                    statistic)
    return diff


def candidate_differences(
    demonstrations: Sequence[Demonstration],
    framings: Sequence[Framing],
    velocity_weight: float,
    compare_points: int = 10,
    statistic: str = "mean",
    all_pairs_up_to: int = ALL_PAIRS_UP_TO,
) -> np.ndarray:
    """:func:`policy_differences` of the candidate pairs only, infinite for the pairs not compared.

    Up to ``all_pairs_up_to`` demonstrations every pair is compared and the
    result is :func:`policy_differences`'; above, only the candidate pairs
    (:func:`imitlang.learning.candidates.candidate_pairs`), each entry as
    there (:func:`pair_differences`), so that the cost grows with the
    number of pairs, about ``D n_neighbours n_framings``, and not with
    ``D^2``. The others are ``inf``: never a task's neighbour. Memory:
    the result, ``8 D^2 n_framings`` bytes.

    Returns
    -------
    diff : array, shape (n_demos, n_demos, n_framings)
        Zero on the diagonal.
    """
    n = len(demonstrations)
    if n <= all_pairs_up_to:
        return policy_differences(demonstrations, framings, velocity_weight, compare_points, statistic)
    pairs = candidate_pairs(demonstrations, framings, velocity_weight, all_pairs_up_to=all_pairs_up_to)
    both = pair_differences(demonstrations, pairs, framings, velocity_weight, compare_points, statistic)
    diff = np.full((n, n, len(framings)), np.inf)
    diff[pairs[:, 0], pairs[:, 1]] = both[:, 0]
    diff[pairs[:, 1], pairs[:, 0]] = both[:, 1]
    diff[np.arange(n), np.arange(n)] = 0.0
    return diff


def extend_differences(demonstrations: Sequence[Demonstration], diff: np.ndarray, framings: Sequence[Framing],
                       velocity_weight: float, compare_points: int = 10, statistic: str = "mean") -> np.ndarray:
    """:func:`policy_differences` of all ``demonstrations`` from those of all but the last (``diff``).

    Only the newcomer's row and column are computed, each entry as
    :func:`policy_differences` computes it.

    Parameters
    ----------
    diff : array, shape (n_demos - 1, n_demos - 1, n_framings)

    Returns
    -------
    diff : array, shape (n_demos, n_demos, n_framings)
    """
    n = len(demonstrations)
    out = np.zeros((n, n, len(framings)))
    out[:n - 1, :n - 1] = diff
    everyone, newcomer = np.arange(n), np.array([n - 1])
    out[n - 1:, :] = _differences(demonstrations, framings, velocity_weight, compare_points, newcomer, everyone,
                                  statistic)
    out[:, n - 1:] = _differences(demonstrations, framings, velocity_weight, compare_points, everyone, newcomer,
                                  statistic)
    return out


# --------------------------------------------------------------------- memberships


def floor_and_normalize(memberships: np.ndarray, floor: float) -> np.ndarray:
    """Rows summing to 1 with no value below ``floor`` (II-C).

    Values below the floor are raised to it and the others scaled down so
    that each row still sums to 1.

    Parameters
    ----------
    memberships : array, shape (n_demos, n_candidates)
        Non-negative, any row sums.
    floor : float
        Must be below ``1 / n_candidates``.
    """
    m = np.asarray(memberships, dtype=float)
    m = m / m.sum(axis=1, keepdims=True)
    if floor <= 0:
        return m
    if floor * m.shape[1] >= 1:
        raise ValueError(f"floor {floor} is too high for {m.shape[1]} candidate tasks")
    for _ in range(m.shape[1]):
        low = m < floor
        if not np.any(m[low] < floor * (1 - 1e-12)):
            break
        free = np.where(low, 0.0, m)
        budget = 1.0 - floor * low.sum(axis=1, keepdims=True)
        m = np.where(low, floor, free * budget / free.sum(axis=1, keepdims=True))
    return m


def initial_memberships(n_demos: int, n_candidates: int, floor: float, rng: np.random.Generator) -> np.ndarray:
    """Random memberships, each row summing to 1 (II-C), shape (n_demos, n_candidates)."""
    return floor_and_normalize(rng.uniform(size=(n_demos, n_candidates)), floor)


def warm_start(previous: np.ndarray, floor: float, rng: np.random.Generator) -> np.ndarray:
    """The start of the grouping after one more demonstration arrived (II-C, incremental grouping).

    The demonstrations held keep their memberships, at the floor in a
    candidate task added for the newcomer; the newcomer's row is drawn as
    in :func:`initial_memberships`, over every candidate, the new one
    included.

    Parameters
    ----------
    previous : array, shape (n_demos, n_candidates)
        The memberships after the last grouping.

    Returns
    -------
    memberships : array, shape (n_demos + 1, n_candidates + 1)
    """
    n, c = previous.shape
    m = np.full((n + 1, c + 1), floor)
    m[:n, :c] = previous
    m[n] = rng.uniform(size=c + 1)
    return floor_and_normalize(m, floor)


def _log_pairwise_update(log_m: np.ndarray, m_old: np.ndarray, factor: np.ndarray) -> np.ndarray:
    """Apply ``m_mt <- (1 - m_nt,old) m_mt + m_nt,old m_mt factor_mnt`` for all ``n != m``.

    The sequential updates multiply ``m_mt`` by ``1 + m_nt,old (factor_mnt - 1)``;
    their product is taken in logs.

    Parameters
    ----------
    log_m : array, shape (n_demos, n_candidates)
    m_old : array, shape (n_demos, n_candidates)
    factor : array, shape (n_demos, n_demos, n_candidates)
        ``factor[m, n, t]``; the diagonal ``n == m`` is ignored.
    """
    n = len(m_old)
    terms = np.log1p(m_old[None, :, :] * (factor - 1.0))
    terms[np.arange(n), np.arange(n), :] = 0.0
    return log_m + terms.sum(axis=1)


def weighted_mean_error(diff: np.ndarray, m_old: np.ndarray) -> np.ndarray:
    """``WME_mt = sum_{i != m} diff_mi m_it,old`` (II-C, policy difference).

    Parameters
    ----------
    diff : array, shape (n_demos, n_demos)
        Policy difference over the best framing, zero diagonal.
    m_old : array, shape (n_demos, n_candidates)

    Returns
    -------
    wme : array, shape (n_demos, n_candidates)
    """
    off = diff.copy()
    np.fill_diagonal(off, 0.0)
    return off @ m_old


def policy_weights(diff: np.ndarray, wme: np.ndarray) -> np.ndarray:
    """``w_mn = (N-1) exp(-diff_mn / WME_mt) / sum_{i != m} exp(-diff_mi / WME_mt)`` (II-C).

    Returns
    -------
    w : array, shape (n_demos, n_demos, n_candidates)
        ``w[m, n, t]``, averaging 1 over ``n != m``; zero on the diagonal.
    """
    n = len(diff)
    logits = -diff[:, :, None] / np.maximum(wme[:, None, :], 1e-300)
    logits[np.arange(n), np.arange(n), :] = -np.inf
    return (n - 1) * np.exp(logits - np.logaddexp.reduce(logits, axis=1, keepdims=True))


def policy_update(m_old: np.ndarray, diff: np.ndarray, floor: float) -> tuple[np.ndarray, np.ndarray]:
    """The policy-difference update with tension (II-C).

    Parameters
    ----------
    m_old : array, shape (n_demos, n_candidates)
    diff : array, shape (n_demos, n_demos)
        Lowest policy difference over framings.
    floor : float

    Returns
    -------
    memberships : array, shape (n_demos, n_candidates)
    tension : array, shape (n_candidates,)
        ``T_t = sum_i WME_it m_it,old``.
    """
    wme = weighted_mean_error(diff, m_old)
    w = policy_weights(diff, wme)
    log_m = _log_pairwise_update(np.log(m_old), m_old, w)
    m = floor_and_normalize(np.exp(log_m - log_m.max(axis=1, keepdims=True)), floor)
    tension = np.sum(wme * m_old, axis=0)
    m = floor_and_normalize(m / np.maximum(tension, 1e-300)[None, :], floor)
    return m, tension


# --------------------------------------------------------------------- framing similarity


def framing_preference(diff: np.ndarray, preference: str = "printed") -> np.ndarray:
    """Preference ``W_mf`` of each demonstration for each framing (II-C).

    ``S_mf = sum_{i != m} 1 / diff_mif``. As printed,
    ``W_mf = S_mf / (F sum_f S_mf)``, which averages ``1/F^2``; with
    ``preference="mean_one"``, ``W_mf = F S_mf / sum_f S_mf``, which averages
    1 as the text says.

    Parameters
    ----------
    diff : array, shape (n_demos, n_demos, n_framings)

    Returns
    -------
    w : array, shape (n_demos, n_framings)
    """
    n, _, n_framings = diff.shape
    inv = 1.0 / np.maximum(diff, 1e-12)
    inv[np.arange(n), np.arange(n), :] = 0.0
    s = inv.sum(axis=1)
    total = s.sum(axis=1, keepdims=True)
    if preference == "printed":
        return s / (n_framings * total)
    if preference == "mean_one":
        return n_framings * s / total
    raise ValueError(f"unknown framing preference {preference!r}")


def framing_factors(preference: np.ndarray, push: str = "printed") -> np.ndarray:
    """Pull and push factors between demonstrations ``m`` and ``n``, per framing (II-C).

    Parameters
    ----------
    preference : array, shape (n_demos, n_framings)
        ``W_mf``.
    push : {"printed", "inverted"}

    Returns
    -------
    factor : array, shape (n_demos, n_demos, n_framings)
        1 where neither demonstration prefers the framing (no update).
    """
    wm = preference[:, None, :]
    wn = preference[None, :, :]
    both = (wm > 1) & (wn > 1)
    m_only = (wm > 1) & (wn < 1)
    n_only = (wm < 1) & (wn > 1)
    if push == "printed":
        m_only_factor, n_only_factor = wm / wn, wn / wm
    elif push == "inverted":
        m_only_factor, n_only_factor = wn / wm, wm / wn
    else:
        raise ValueError(f"unknown push rule {push!r}")
    factor = np.ones(np.broadcast_shapes(wm.shape, wn.shape))
    factor = np.where(both, wm * wn, factor)
    factor = np.where(m_only, m_only_factor, factor)
    return np.where(n_only, n_only_factor, factor)


def framing_update(
    m: np.ndarray, m_old: np.ndarray, preference: np.ndarray, push: str, floor: float, strength: float = 1.0
) -> np.ndarray:
    """The framing-similarity update (II-C), for every ``m``, ``t``, ``n != m`` and framing.

    Parameters
    ----------
    m : array, shape (n_demos, n_candidates)
        Memberships after the policy update.
    m_old : array, shape (n_demos, n_candidates)
        ``M_s``.
    preference : array, shape (n_demos, n_framings)
    push : {"printed", "inverted"}
    floor : float
    strength : float
        Exponent applied to every factor (1 as printed).
    """
    factor = framing_factors(preference, push) ** strength  # (m, n, f)
    log_m = np.log(m)
    for f in range(factor.shape[2]):
        log_m = _log_pairwise_update(log_m, m_old, factor[:, :, f, None])
    return floor_and_normalize(np.exp(log_m - log_m.max(axis=1, keepdims=True)), floor)


# --------------------------------------------------------------------- few tasks and the step


def few_tasks_update(m: np.ndarray, floor: float) -> np.ndarray:
    """Preferring few tasks: ``m_it <- m_it (sum_k m_kt)^2`` (II-C)."""
    return floor_and_normalize(m * m.sum(axis=0, keepdims=True) ** 2, floor)


def grouping_step(
    m_old: np.ndarray, diff: np.ndarray, preference: np.ndarray, config: GroupingConfig
) -> tuple[np.ndarray, np.ndarray]:
    """One step ``M_s -> M_{s+1}`` of the grouping (II-C).

    Parameters
    ----------
    m_old : array, shape (n_demos, n_candidates)
    diff : array, shape (n_demos, n_demos, n_framings)
    preference : array, shape (n_demos, n_framings)
    config : GroupingConfig

    Returns
    -------
    memberships : array, shape (n_demos, n_candidates)
    tension : array, shape (n_candidates,)
    """
    m, tension = policy_update(m_old, diff.min(axis=2), config.floor)
    strength = (config.framing_strength if config.framing_weight is None
                else config.framing_weight / max(len(m_old) - 1, 1))
    m = framing_update(m, m_old, preference, config.push, config.floor, strength)
    m = few_tasks_update(m, config.floor)
    mixed = config.mix * m_old + (1 - config.mix) * m
    return floor_and_normalize(mixed, config.floor), tension


def task_framings(memberships: np.ndarray, diff: np.ndarray, columns: np.ndarray) -> np.ndarray:
    """Framing of each task: ``argmin_f sum_m sum_{n != m} diff_mnf m_mt m_nt`` (II-C).

    Parameters
    ----------
    memberships : array, shape (n_demos, n_candidates)
    diff : array, shape (n_demos, n_demos, n_framings)
    columns : array of int, shape (n_tasks,)
        The tasks' columns of ``memberships``.

    Returns
    -------
    framings : array of int, shape (n_tasks,)
    """
    m = memberships[:, columns]  # (n_demos, n_tasks)
    off = np.where(np.isfinite(diff), diff, 0.0)  # pairs not compared (candidate_differences) count in no framing
    n = len(diff)
    off[np.arange(n), np.arange(n), :] = 0.0
    cost = np.einsum("mt,mnf,nt->tf", m, off, m)
    return np.argmin(cost, axis=1)


def tasks_of(memberships: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The tasks and each demonstration's task, from the memberships.

    Each demonstration belongs to its most probable candidate column; the
    columns that hold one are the tasks. Once the grouping has settled they
    are the columns with a member above 0.5 (paper, fig. 2). A demonstration
    with no membership above 0.5 still goes to its most probable column:
    into an established task when that column is one, otherwise it is a task
    of its own (or shares one with others whose most probable column it is).

    Parameters
    ----------
    memberships : array, shape (n_demos, n_candidates)

    Returns
    -------
    columns : array of int, shape (n_tasks,)
        The tasks' candidate columns, ascending.
    labels : array of int, shape (n_demos,)
        Index into ``columns`` of each demonstration's task.
    """
    columns, labels = np.unique(np.argmax(memberships, axis=1), return_inverse=True)
    return columns, labels.reshape(-1)


def join_fragments(
    memberships: np.ndarray, differences: np.ndarray, columns: np.ndarray, labels: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Unsettled tasks that are closer to each other than to any settled task become one task.

    A task is settled when one of its members has a membership above 0.5 in
    its column (paper, fig. 2); the others are fragments of a task whose
    demonstrations never agreed within the 50 steps (for instance when the
    objects of an object-framed task lie far apart, so that the approaches
    from the hand's start differ). The
    distance of two groups of demonstrations is the mean policy difference
    ``diff_mnf`` over their pairs, in the framing where it is least. The two
    fragments nearest to each other are joined while they are nearer to each
    other than either is to any settled task; a fragment with no such
    partner stays as it is (a demonstration that joined nothing stays a task
    of its own, :func:`tasks_of`). With no settled task at all nothing is
    joined.

    Parameters
    ----------
    memberships : array, shape (n_demos, n_candidates)
    differences : array, shape (n_demos, n_demos, n_framings)
        ``diff_mnf``.
    columns : array of int, shape (n_tasks,)
    labels : array of int, shape (n_demos,)
        As returned by :func:`tasks_of`.

    Returns
    -------
    columns : array of int, shape (n_joined,)
        For each task, the candidate column of its heaviest part, in the
        order of the parts' first columns.
    labels : array of int, shape (n_demos,)
        Index into the returned ``columns``.
    """
    diff = 0.5 * (differences + differences.transpose(1, 0, 2))
    groups = [list(np.flatnonzero(labels == t)) for t in range(len(columns))]
    parts = [[int(c)] for c in columns]
    settled = [bool(memberships[:, c].max() > 0.5) for c in columns]
    if not any(settled):  # nothing to measure "nearer" against: the grouping has not settled at all
        return np.asarray(columns, dtype=int), np.asarray(labels, dtype=int)

    def distance(a, b):
        return float(diff[np.ix_(a, b)].mean(axis=(0, 1)).min())

    while True:
        fragments = [i for i, ok in enumerate(settled) if not ok]
        nearest_settled = {
            i: min((distance(groups[i], groups[j]) for j, ok in enumerate(settled) if ok), default=np.inf)
            for i in fragments}
        best = None
        for x, i in enumerate(fragments):
            for j in fragments[x + 1:]:
                d = distance(groups[i], groups[j])
                if d < min(nearest_settled[i], nearest_settled[j]) and (best is None or d < best[0]):
                    best = (d, i, j)
        if best is None:
            break
        _, i, j = best
        groups[i] += groups.pop(j)
        parts[i] += parts.pop(j)
        settled.pop(j)
    mass = memberships.sum(axis=0)
    joined = np.array([max(cols, key=lambda c: mass[c]) for cols in parts], dtype=int)
    new_labels = np.empty(len(labels), dtype=int)
    for t, members in enumerate(groups):
        new_labels[members] = t
    return joined, new_labels


def group(
    demonstrations: Sequence[Demonstration],
    config: GroupingConfig,
    rng: np.random.Generator,
    observer: Callable[[GroupingState], None] | None = None,
    n_candidates: int | None = None,
    start: np.ndarray | None = None,
    differences: np.ndarray | None = None,
    settle: int | None = None,
) -> GroupingResult:
    """Group demonstrations into tasks and find each task's framing (II-C).

    Parameters
    ----------
    demonstrations : sequence of Demonstration
    config : GroupingConfig
    rng : numpy.random.Generator
        Draws the initial memberships.
    observer : callable, optional
        Called with a :class:`GroupingState` at step 0 and after every step.
    n_candidates : int, optional
        Candidate tasks; as many as demonstrations by default (II-C).
    start : array, shape (n_demos, n_candidates), optional
        The initial memberships (:func:`warm_start` for an incremental
        grouping); drawn from ``rng`` when not given.
    differences : array, shape (n_demos, n_demos, n_framings), optional
        The policy differences, when the caller has them
        (:func:`extend_differences`).
    settle : int, optional
        Stop before ``config.steps`` once at least this many steps are done
        and every demonstration is decided, its highest membership above
        0.5 (an incremental grouping starts near its end); all the steps when
        not given, as printed.
    """
    n = len(demonstrations)
    if n < 2:
        raise ValueError(f"grouping needs at least 2 demonstrations, got {n}")
    n_candidates = (n if n_candidates is None else n_candidates) if start is None else start.shape[1]
    if differences is not None:
        diff = differences
    elif config.method == "spectral":  # the candidate pairs only: it needs each demonstration's near others
        diff = candidate_differences(demonstrations, config.framings, config.velocity_weight, config.compare_points,
                                     config.difference)
    else:  # the dynamics compares every pair (II-C)
        diff = policy_differences(demonstrations, config.framings, config.velocity_weight, config.compare_points,
                                  config.difference)
    preference = framing_preference(diff, config.preference)
    if config.method == "spectral":
        return _spectral_grouping(demonstrations, diff, preference, config, observer)
    m = initial_memberships(n, n_candidates, config.floor, rng) if start is None else start
    history = [GroupingState(0, m, np.zeros(n_candidates), m.sum(axis=0), preference)]
    if observer is not None:
        observer(history[-1])
    for step in range(1, config.steps + 1):
        m, tension = grouping_step(m, diff, preference, config)
        history.append(GroupingState(step, m, tension, m.sum(axis=0), preference))
        if observer is not None:
            observer(history[-1])
        if settle is not None and step >= settle and np.all(m.max(axis=1) > 0.5):
            break
    columns, labels = tasks_of(m)
    if config.join_fragments:
        columns, labels = join_fragments(m, diff, columns, labels)
    # each demonstration's weight in a task: its membership in the task's column or, for a member
    # of a joined task, in its own part's column (its most probable one)
    weights = np.stack([np.where(labels == t, m.max(axis=1), m[:, c]) for t, c in enumerate(columns)], axis=1)
    return GroupingResult(m, columns, labels, task_framings(weights, diff, np.arange(len(columns))), diff, history)




def _content_order(demonstrations: Sequence[Demonstration]) -> np.ndarray:
    """An order of the demonstrations that depends on what they are, not on the order they came in:
    by a digest of each one's samples, hand path and context."""
    keys = [hashlib.blake2b(np.ascontiguousarray(d.hand).tobytes() + np.asarray(d.context, float).tobytes(),
                            digest_size=16).digest() for d in demonstrations]
    return np.array(sorted(range(len(keys)), key=keys.__getitem__), dtype=int)


def _spectral_grouping(demonstrations, diff, preference, config, observer) -> GroupingResult:
    """:func:`group` with ``method="spectral"``: one state, the tasks found
    (:func:`imitlang.learning.task_clustering.spectral_tasks`).

    The demonstrations are clustered in an order of their own
    (:func:`_content_order`), so that the partition is a function of the set
    of demonstrations held, whatever order they arrived in; the tasks are
    then numbered by their first member in the given order. Above
    :data:`imitlang.learning.candidates.ALL_PAIRS_UP_TO` demonstrations the
    tasks are found on a sample of that many (every pair of it compared,
    drawn from a fixed seed), and every other demonstration joins the task
    of the grouped one it is nearest to through the compared pairs
    (:func:`imitlang.learning.task_clustering.propagate_tasks`).
    """
    n = len(demonstrations)
    order = _content_order(demonstrations)
    ordered = [demonstrations[i] for i in order]
    diff = diff[np.ix_(order, order)]
    context = context_distances(np.array([d.context for d in ordered]), CONTEXT_CHANNELS)
    if n <= ALL_PAIRS_UP_TO:
        clusters = spectral_tasks(policy_distances(diff), context, config.neighbourhoods, config.context_floor)
        raw, m = clusters.labels, clusters.memberships
    else:
        sample = np.sort(np.random.default_rng(0).choice(n, ALL_PAIRS_UP_TO, replace=False))
        pairs = sample[all_pairs(len(sample))]
        missing = pairs[~np.isfinite(diff[pairs[:, 0], pairs[:, 1], 0])]
        if len(missing):
            both = pair_differences(ordered, missing, config.framings, config.velocity_weight,
                                    config.compare_points, config.difference)
            diff[missing[:, 0], missing[:, 1]], diff[missing[:, 1], missing[:, 0]] = both[:, 0], both[:, 1]
        policy = policy_distances(diff)
        within = np.ix_(sample, sample)
        clusters = spectral_tasks(policy[within], None if context is None else context[within],
                                  config.neighbourhoods, config.context_floor)
        raw = propagate_tasks(policy, sample, clusters.labels)
        m = affinity_memberships(task_affinity(policy, context, clusters.neighbourhood, config.context_floor), raw)
    back = np.argsort(order)
    raw, m, diff = raw[back], m[back], diff[np.ix_(back, back)]
    labels = numbered_by_first(raw)
    m = m[:, [raw[np.flatnonzero(labels == t)[0]] for t in range(m.shape[1])]]  # columns in the tasks' numbering
    n_tasks = m.shape[1]
    history = [GroupingState(0, m, np.zeros(n_tasks), m.sum(axis=0), preference)]
    if observer is not None:
        observer(history[-1])
    return GroupingResult(m, np.arange(n_tasks), labels, task_framings(np.eye(n_tasks)[labels], diff,
                                                                       np.arange(n_tasks)), diff, history)


def regroup(
    demonstrations: Sequence[Demonstration],
    previous: GroupingResult,
    config: GroupingConfig,
    rng: np.random.Generator,
    observer: Callable[[GroupingState], None] | None = None,
) -> GroupingResult:
    """The grouping after the last of ``demonstrations`` arrived, from the one before (II-C, incremental).

    The memberships of the demonstrations held start the grouping
    (:func:`warm_start`: not frozen, every step moves them), one candidate
    task is added for the newcomer, and only the newcomer's policy
    differences are computed (:func:`extend_differences`). It takes
    ``config.arrival_steps`` steps, and more, up to ``config.steps``, while
    a demonstration is undecided (no membership above 0.5: the newcomer,
    usually, until it joins a task or founds one).

    Parameters
    ----------
    demonstrations : sequence of Demonstration
        Those ``previous`` grouped, then the newcomer.
    previous : GroupingResult
        The grouping of all but the newcomer.
    """
    n = len(demonstrations)
    if previous.memberships.shape[0] != n - 1:
        raise ValueError(f"the previous grouping holds {previous.memberships.shape[0]} demonstrations, "
                         f"not the {n - 1} before the newcomer")
    diff = extend_differences(demonstrations, previous.differences, config.framings, config.velocity_weight,
                              config.compare_points, config.difference)
    if config.method == "spectral":  # a function of the demonstrations alone: no start to carry over
        return group(demonstrations, config, rng, observer, differences=diff)
    return group(demonstrations, config, rng, observer, start=warm_start(previous.memberships, config.floor, rng),
                 differences=diff, settle=min(config.arrival_steps, config.steps))


def group_incrementally(
    demonstrations: Sequence[Demonstration],
    config: GroupingConfig,
    rng: np.random.Generator,
    observer: Callable[[int, GroupingState], None] | None = None,
) -> list[GroupingResult]:
    """Group the demonstrations as they arrive, one at a time, in the given order.

    The first two are grouped from random memberships (:func:`group`);
    each later one by :func:`regroup`. ``observer`` gets (arrival, state),
    the arrival counting the demonstrations held.

    Returns
    -------
    results : list of GroupingResult
        One per arrival from the second on; the last is the final grouping.
    """
    if len(demonstrations) < 2:
        raise ValueError(f"grouping needs at least 2 demonstrations, got {len(demonstrations)}")

    def watch(arrival):
        return None if observer is None else (lambda state: observer(arrival, state))

    results = [group(demonstrations[:2], config, rng, watch(2))]
    for k in range(3, len(demonstrations) + 1):
        results.append(regroup(demonstrations[:k], results[-1], config, rng, watch(k)))
    return results
