"""Scoring a run against the truth the learner never sees (SPEC, "What works means").

The demonstrator knows the true task of every demonstration and scene; here
its knowledge meets what the learner found: which true task each found task
stands for (:func:`majority_labels`), whether each true task got its framing
and its speech verdict (:func:`score_tasks`), how each reproduction went
(:func:`score_episode`, against the scene's
:class:`~imitlang.world.ideal_shape.IdealShape`), and the per-seed record
of the results JSON (:func:`seed_record`, a
:class:`~imitlang.evaluation.records.SeedRecord`), the same for ``imitlang
evaluate`` and ``imitlang run``.
"""

from __future__ import annotations

import numpy as np

from imitlang.world.ideal_shape import IdealShape
from imitlang.world.scenario import Scenario, TaskSpec

from .metrics import ReproductionQuality, adjusted_rand_index, reproduction_quality
from .records import EpisodeRecord, SeedRecord, TaskRecord

__all__ = ["shape_quality", "majority_labels", "score_tasks", "score_episode", "seed_record"]


def shape_quality(shape: IdealShape, path: np.ndarray) -> ReproductionQuality:
    """How well ``path`` reproduces a scene's ideal shape (:func:`imitlang.evaluation.metrics.reproduction_quality`)."""
    return reproduction_quality(path, shape.outline, shape.center, shape.scale, shape.task.direction, shape.measure)


def majority_labels(found: np.ndarray, truth: list[str], n_found: int) -> list[str | None]:
    """The true task most members of each found task belong to (None if it has none)."""
    out: list[str | None] = []
    for t in range(n_found):
        names = [truth[i] for i in np.flatnonzero(np.asarray(found) == t)]
        out.append(max(set(names), key=names.count) if names else None)
    return out


def score_tasks(
    scenario: Scenario,
    truth: list[str],
    labels: np.ndarray,
    framings: list[str],
    speech_triggers: list[bool],
    speech_relevance: list[float],
) -> tuple[list[TaskRecord], int, int]:
    """Framing and speech verdict of each true task.

    Each true task is judged on the found task holding most of its
    demonstrations.

    Parameters
    ----------
    scenario : Scenario
    truth : list of str, length n_demos
        True task of each demonstration.
    labels : array of int, shape (n_demos,)
        Found task of each demonstration.
    framings, speech_triggers, speech_relevance : lists, length n_found
        What the learner found for each of its tasks.

    Returns
    -------
    records : list of TaskRecord
        One per true task.
    framings_correct, speech_relevance_correct : int
    """
    framings_correct = speech_correct = 0
    records = []
    for task in scenario.tasks:
        found_of_members = [int(labels[i]) for i, name in enumerate(truth) if name == task.name]
        found = max(set(found_of_members), key=found_of_members.count)
        framing_ok = framings[found] == task.frame
        speech_ok = speech_triggers[found] == (task.trigger_word is not None)
        framings_correct += framing_ok
        speech_correct += speech_ok
        records.append(TaskRecord(
            task=task.name,
            found_task=found,
            framing=framings[found],
            framing_correct=framing_ok,
            speech_relevance=round(float(speech_relevance[found]), 4),
            speech_triggers=bool(speech_triggers[found]),
            speech_relevance_correct=speech_ok,
        ))
    return records, framings_correct, speech_correct


def score_episode(episode: int, task: TaskSpec, object_position: np.ndarray, selected_task: str | None,
                  framing: str, path: np.ndarray) -> EpisodeRecord:
    """The results record of one reproduction scene.

    Parameters
    ----------
    episode : int
    task : TaskSpec
        The task the scene was set for.
    object_position : array, shape (2,)
    selected_task : str or None
        The true task the learner's choice stands for (:func:`majority_labels`).
    framing : str
        The framing of the learner's choice.
    path : array, shape (ticks + 1, 2)
    """
    quality = shape_quality(IdealShape.in_scene(task, object_position), path)
    return EpisodeRecord(
        episode=episode,
        task=task.name,
        selected_task=selected_task,
        selection_correct=selected_task == task.name,
        framing=framing,
        ticks=len(path) - 1,
        reproduction_error=quality.error,
        laps=round(quality.laps, 3),
        success=quality.success,
    )


def seed_record(
    seed: int,
    scenario: Scenario,
    truth: list[str],
    labels: np.ndarray,
    n_tasks: int,
    certain_fraction: float,
    learned: tuple[list[str], list[bool], list[float]],
    episodes: list[EpisodeRecord],
) -> SeedRecord:
    """The per-seed results record shared by ``evaluate`` and ``run``.

    ``learned`` is, per found task, its framing name, its speech-trigger
    verdict and its speech relevance.
    """
    task_records, framings_correct, speech_correct = score_tasks(scenario, truth, labels, *learned)
    errors = [e.reproduction_error for e in episodes]
    return SeedRecord(
        seed=seed,
        tasks_found=n_tasks,
        ari=adjusted_rand_index(truth, labels),
        certain_fraction=certain_fraction,
        framings_correct=framings_correct,
        framings_total=len(scenario.tasks),
        speech_relevance_correct=speech_correct,
        speech_relevance_total=len(scenario.tasks),
        selection_correct=sum(e.selection_correct for e in episodes),
        selection_total=len(episodes),
        reproduction_success=sum(e.success for e in episodes),
        reproduction_total=len(episodes),
        reproduction_error_median=float(np.median(errors)) if errors else None,
        tasks=task_records,
        episodes=episodes,
    )
