"""Scoring a run against the truth the learner never sees (SPEC, "What works means").

The demonstrator knows the true task of every demonstration and scene; here
its knowledge meets what the learner found: which true task each found task
stands for (:func:`majority_labels`), whether each true task got its framing
and its speech verdict (:func:`score_tasks`), how each reproduction went
(:func:`score_episode`, against :class:`IdealShape`), and the per-seed record
of the results JSON (:func:`seed_record`; keys in ``docs/results.md``), the
same for ``imitlang evaluate`` and ``imitlang run``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .control import StopRule
from .demonstrator import shape_in_table
from .metrics import ReproductionQuality, adjusted_rand_index, reproduction_quality
from .scenario import Scenario, TaskSpec
from .shapes import shape_scale, trace_measure

__all__ = ["IdealShape", "majority_labels", "score_tasks", "score_episode", "seed_record"]


@dataclass(frozen=True)
class IdealShape:
    """The shape a scene's task should trace, placed in the scene.

    Attributes
    ----------
    task : TaskSpec
    outline : array, shape (n_vertices, 2)
        Absolute coordinates.
    center : array, shape (2,)
    scale : float
        The shape's radius, the unit of the reproduction error.
    measure : {"winding", "progress", "stroke"}
        How far a path has gone along it (:func:`imitlang.shapes.trace_measure`).
    """

    task: TaskSpec
    outline: np.ndarray
    center: np.ndarray
    scale: float
    measure: str = "winding"

    @classmethod
    def in_scene(cls, task: TaskSpec, object_position: np.ndarray) -> "IdealShape":
        outline = shape_in_table(task, object_position)
        whole = shape_in_table(task.model_copy(update={"open": False}), object_position)
        return cls(task, outline, whole.mean(axis=0), shape_scale(task.shape, task.size),
                   trace_measure(task.shape, task.open))

    def stop_rule(self) -> StopRule:
        """The world's rule for ending an episode of this scene."""
        return StopRule(self.outline, self.center, self.scale, measure=self.measure)

    def quality(self, path: np.ndarray) -> ReproductionQuality:
        """How well ``path`` reproduces the shape (:func:`imitlang.metrics.reproduction_quality`)."""
        return reproduction_quality(path, self.outline, self.center, self.scale, self.task.direction, self.measure)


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
) -> tuple[list[dict], int, int]:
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
    records : list of dict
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
        records.append({
            "task": task.name,
            "found_task": found,
            "framing": framings[found],
            "framing_correct": framing_ok,
            "speech_relevance": round(float(speech_relevance[found]), 4),
            "speech_triggers": bool(speech_triggers[found]),
            "speech_relevance_correct": speech_ok,
        })
    return records, framings_correct, speech_correct


def score_episode(episode: int, task: TaskSpec, object_position: np.ndarray, selected_task: str | None,
                  framing: str, path: np.ndarray) -> dict:
    """The results record of one reproduction scene (keys in ``docs/results.md``).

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
    quality = IdealShape.in_scene(task, object_position).quality(path)
    return {
        "episode": episode,
        "task": task.name,
        "selected_task": selected_task,
        "selection_correct": selected_task == task.name,
        "framing": framing,
        "ticks": len(path) - 1,
        "reproduction_error": quality.error,
        "laps": round(quality.laps, 3),
        "success": quality.success,
    }


def seed_record(
    seed: int,
    scenario: Scenario,
    truth: list[str],
    labels: np.ndarray,
    n_tasks: int,
    certain_fraction: float,
    learned: tuple[list[str], list[bool], list[float]],
    episodes: list[dict],
) -> dict:
    """The per-seed results record shared by ``evaluate`` and ``run``.

    ``learned`` is, per found task, its framing name, its speech-trigger
    verdict and its speech relevance.
    """
    task_records, framings_correct, speech_correct = score_tasks(scenario, truth, labels, *learned)
    errors = [e["reproduction_error"] for e in episodes]
    return {
        "seed": seed,
        "tasks_found": n_tasks,
        "ari": adjusted_rand_index(truth, labels),
        "certain_fraction": certain_fraction,
        "framings_correct": framings_correct,
        "framings_total": len(scenario.tasks),
        "speech_relevance_correct": speech_correct,
        "speech_relevance_total": len(scenario.tasks),
        "selection_correct": sum(e["selection_correct"] for e in episodes),
        "selection_total": len(episodes),
        "reproduction_success": sum(e["success"] for e in episodes),
        "reproduction_total": len(episodes),
        "reproduction_error_median": float(np.median(errors)) if errors else None,
        "tasks": task_records,
        "episodes": episodes,
    }
