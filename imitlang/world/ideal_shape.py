"""The shape a scene's task should trace, placed in the scene, and the world's rule for ending its episode.

The demonstrator knows the task a reproduction scene was set for; from it
and the object's position the world knows the outline the hand should trace
(:func:`imitlang.world.hand_paths.shape_in_table`), and so when an episode
is over (:class:`imitlang.world.control.StopRule`). The evaluation scores a
reproduction against the same outline
(:func:`imitlang.evaluation.scoring.shape_quality`). The learner never sees it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .control import StopRule
from .hand_paths import shape_in_table
from .scenario import TaskSpec
from .shapes import shape_scale, trace_measure

__all__ = ["IdealShape"]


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
        How far a path has gone along it (:func:`imitlang.world.shapes.trace_measure`).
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
