"""What triggers each task found: what is said, where the hand starts, or where the object is (II-D).

A report for a person reading a grouping (``imitlang group``), from the
quantities the learner selects with: the shared task regions
(:func:`imitlang.learning.sharing.fit_shared_regions`) and the speech
verdict from the evidence, its scene and sounds terms
(:func:`imitlang.learning.sharing.speech_trigger_evidence`).
A task is speech-triggered when that verdict says so; otherwise its trigger
is the scene channel in which the fewest other tasks share its region (the
channel that tells it apart), of two such the one in which its region is
the more concentrated relative to all demonstrations
(:func:`imitlang.learning.selection.channel_concentration`); none (``"-"``)
when every task shares its region in every channel given.

References
----------
Cederborg, T. and Oudeyer, P.-Y. (2010). Imitating operations on internal
cognitive structures for language acquisition. (II-D: selecting a task from
the context.)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.special import expit

from .selection import channel_concentration
from .sharing import RegionPrior, fit_shared_regions, speech_trigger_evidence

__all__ = ["TaskTrigger", "task_triggers"]


@dataclass(frozen=True)
class TaskTrigger:
    """What triggers one task found.

    Attributes
    ----------
    trigger : str
        A channel's name (``"speech"``, ``"hand"``, ``"object"``), or ``"-"``
        when no channel given tells it from the others (every task shares its
        region in each, or there is no other task).
    speech_probability : float or None
        The probability that speech triggers it (None without a speech channel).
    concentration : dict of str to float
        Nats of each scene channel (:func:`~imitlang.learning.selection.channel_concentration`).
    """

    trigger: str
    speech_probability: float | None
    concentration: dict[str, float]


def task_triggers(
    contexts: np.ndarray,
    labels: np.ndarray,
    n_tasks: int,
    channels: dict[str, slice],
    prior: RegionPrior = RegionPrior(),
    speech: str = "speech",
) -> list[TaskTrigger]:
    """What triggers each task of a grouping.

    Parameters
    ----------
    contexts : array, shape (n_demos, n_context)
    labels : array of int, shape (n_demos,)
        Task of each demonstration, in ``0 .. n_tasks - 1``.
    n_tasks : int
    channels : dict of str to slice
        The channels the demonstrations carry (a subset of
        :data:`imitlang.learning.demonstration.CONTEXT_CHANNELS`: leave out
        those that were not recorded).
    prior : RegionPrior
    speech : str
        The speech channel's name; without it in ``channels`` no task is
        speech-triggered.

    Returns
    -------
    triggers : list of TaskTrigger, one per task
    """
    contexts = np.asarray(contexts, dtype=float)
    labels = np.asarray(labels)
    columns = [np.arange(contexts.shape[1])[part] for part in channels.values()]  # the channels given, alone
    contexts = contexts[:, np.concatenate(columns)]
    ends = np.cumsum([len(c) for c in columns])
    channels = {name: slice(end - len(c), end) for name, c, end in zip(channels, columns, ends)}
    regions = fit_shared_regions(contexts, labels, n_tasks, channels, prior)
    scene = {name: channel_concentration(regions, part) for name, part in channels.items() if name != speech}
    sharing = {name: {t: len(group) for group in regions.shared[name] for t in group} for name in scene}
    probability = triggered = None
    if speech in channels:
        log_bf, triggered = speech_trigger_evidence(contexts, labels, n_tasks, channels, prior, speech,
                                                    sounds_apart=True)
        probability = expit(log_bf)
    out = []
    for t in range(n_tasks):
        if n_tasks == 1:
            trigger = "-"
        elif triggered is not None and triggered[t]:
            trigger = speech
        else:
            best = min(scene, key=lambda name: (sharing[name][t], -scene[name][t])) if scene else None
            trigger = "-" if best is None or sharing[best][t] == n_tasks else best
        out.append(TaskTrigger(trigger, None if probability is None else float(probability[t]),
                               {name: float(c[t]) for name, c in scene.items()}))
    return out
