"""The simulated data of one seed: the demonstrations, what was heard, the reproduction scenes.

The demonstrator teaches every task of a scenario its number of times, in
random order (III-A: "two successive demonstrations are not necessarily
from the same task"), each from a hand start and an object position drawn
from the scenario's regions, while the interactant says the task's trigger
word or another word. The reproduction scenes then place the hand and the
object for each task and say its word again. The learner gets the
demonstrations and, for each scene, what it perceives (:attr:`Scene.context`);
the true task of each stays with the caller, for scoring.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from imitlang.learning.demonstration import Demonstration, context_vector
from imitlang.numerics.seeds import SeedStreams
from imitlang.speech.hearing import Hearing
from imitlang.world.hand_paths import demonstrate, object_for_task, sample_region
from imitlang.world.scenario import Scenario, TaskSpec

__all__ = ["Scene", "demonstration_plan", "make_demonstrations", "make_scenes"]


@dataclass(frozen=True)
class Scene:
    """A reproduction scene: where the hand and the object are, what is said.

    Attributes
    ----------
    episode : int
    task : TaskSpec
        The task the scene is set for; the learner never sees it.
    hand_start, object_position : array, shape (2,)
    speech : array, shape (n_speech,)
        The utterance's speech vector.
    sound : Sound or None
        The utterance (None for the oracle).
    """

    episode: int
    task: TaskSpec
    hand_start: np.ndarray
    object_position: np.ndarray
    speech: np.ndarray
    sound: object | None = None

    @property
    def context(self) -> np.ndarray:
        """What the learner perceives when the scene starts, shape (4 + n_speech,)."""
        return context_vector(self.hand_start, self.object_position, self.speech)


def demonstration_plan(scenario: Scenario, rng: np.random.Generator) -> list[TaskSpec]:
    """The task of each demonstration, in random order (III-A)."""
    plan = [task for task in scenario.tasks for _ in range(task.demonstrations)]
    return [plan[i] for i in rng.permutation(len(plan))]


def make_demonstrations(
    scenario: Scenario, hearing: Hearing, streams: SeedStreams
) -> tuple[list[Demonstration], list[TaskSpec]]:
    """The demonstrations of one seed and, apart, their true tasks.

    Returns
    -------
    demonstrations : list of Demonstration
        Ids ``demo-000``, ``demo-001``, ... in teaching order.
    plan : list of TaskSpec
        The true task of each.
    """
    plan = demonstration_plan(scenario, streams.demonstrations)
    speech = hearing.hear_demonstrations([t.trigger_word for t in plan], streams.speech, streams.prototypes)
    demos = []
    for i, task in enumerate(plan):
        obj = object_for_task(task, streams.demonstrations)
        start = sample_region(scenario.hand_start_of(task), streams.demonstrations)
        positions = demonstrate(task, start, obj, scenario.noise, streams.demonstrations)
        demos.append(Demonstration(positions, obj, speech[i], id=f"demo-{i:03d}"))
    return demos, plan


def make_scenes(scenario: Scenario, hearing: Hearing, streams: SeedStreams) -> list[Scene]:
    """``reproduction_scenes_per_task`` scenes for each task, in task order."""
    scenes = []
    for task in scenario.tasks:
        for _ in range(scenario.reproduction_scenes_per_task):
            start = sample_region(scenario.hand_start_of(task), streams.scenes)
            obj = object_for_task(task, streams.scenes)
            sound, speech = hearing.hear(task.trigger_word, streams.speech)
            scenes.append(Scene(len(scenes), task, start, obj, speech, sound))
    return scenes
