"""The sounds heard with each task: a second speech channel for selection (a candidate, ``LearnerConfig.task_sounds``).

The speech vector of II-A places a sound among k prototypes learned from the
environment alone. Those prototypes are clusters of the environment's
sounds, and with few speakers the environment's clusters are voices as much
as words: a word's utterances by two speakers can fall in two clusters, and
one cluster can hold two words of one speaker. What the learner knows after
grouping is sharper: which sounds it heard with which task. A word, for the
learner, is what was said when a task was shown.

So, once the demonstrations are grouped, each sound gets a second vector:
its similarity to each found task's own demonstration sounds,

    v_t = softmax_t(-min_{m in t} D(x, m)),

``D`` a dissimilarity (the DTW distance) in units of the speech encoder's
softmax temperature, the minimum taken over the task's members: a task's
members are the renditions of its word, and the one spoken by the nearest
voice is the one to compare with. The vector of a demonstration's own sound
leaves that sound out (it is at distance 0 from itself). Selection adds this
channel to the context; the verdict on whether speech triggers a task stays
that of the environment's speech vector.

References
----------
.. [1] Cederborg, T., Oudeyer, P.-Y. (2010). Imitation learning of motor
   primitives and language bootstrapping in robots. IEEE/RSJ IROS, II-A
   and II-D.
.. [2] Roy, D., Pentland, A. (2002). Learning words from sights and sounds:
   a computational model. Cognitive Science 26(1): the words found as the
   sounds that recur with the same things seen.
"""

from __future__ import annotations

import numpy as np

__all__ = ["task_sound_vectors", "TASK_SOUND_FLOOR"]

TASK_SOUND_FLOOR = 1e-6
"""Smallest component of a task-sound vector (as :data:`imitlang.speech.prototypes.SOFTMAX_FLOOR`)."""


def task_sound_vectors(dissimilarities: np.ndarray, labels: np.ndarray, n_tasks: int,
                       leave_own: bool = False) -> np.ndarray:
    """Similarity of sounds to each task's demonstration sounds.

    Parameters
    ----------
    dissimilarities : array, shape (n_sounds, n_demos)
        ``D(x_i, m_j)`` between each sound and each demonstration's sound,
        in units of the softmax temperature; finite, >= 0.
    labels : array of int, shape (n_demos,)
        The found task of each demonstration.
    n_tasks : int
    leave_own : bool
        The sounds are the demonstrations' own (``n_sounds == n_demos``):
        sound i is not compared with itself.

    Returns
    -------
    vectors : array, shape (n_sounds, n_tasks)
        ``softmax_t(-min_{m in t} D(x, m))``, floored at :data:`TASK_SOUND_FLOOR`;
        a task with no other member to compare with (a one-member task under
        ``leave_own``) gets the floor.
    """
    d = np.array(dissimilarities, dtype=float)
    labels = np.asarray(labels)
    if d.ndim != 2 or d.shape[1] != labels.shape[0]:
        raise ValueError(f"dissimilarities must have shape (n_sounds, {labels.shape[0]}), got {d.shape}")
    if not np.all(np.isfinite(d)) or np.any(d < 0):
        raise ValueError("dissimilarities must be finite and non-negative")
    if leave_own:
        if d.shape[0] != d.shape[1]:
            raise ValueError(f"leave_own needs one sound per demonstration, got shape {d.shape}")
        np.fill_diagonal(d, np.inf)
    nearest = np.full((d.shape[0], n_tasks), np.inf)
    for t in range(n_tasks):
        members = labels == t
        if members.any():
            nearest[:, t] = d[:, members].min(axis=1)
    z = -nearest
    top = z.max(axis=1, keepdims=True)
    e = np.exp(z - np.where(np.isfinite(top), top, 0.0))
    total = e.sum(axis=1, keepdims=True)
    v = np.divide(e, total, out=np.zeros_like(e), where=total > 0)
    return np.maximum(v, TASK_SOUND_FLOOR)
