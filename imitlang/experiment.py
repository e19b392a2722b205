"""The paper's experiment for one seed, in one process (``imitlang evaluate``).

New demonstrations in random order, new initial memberships, grouping, then
``reproduction_scenes_per_task`` scenes per task: the learner hears the
scene's utterance and sees the object, selects a task, and reproduces it
closed-loop with ILO-GMR on the simulated robot. The result is the per-seed
record of the results JSON (keys documented in ``docs/results.md``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Protocol

import numpy as np

from .demonstration import Demonstration, context_vector
from .demonstrator import demonstrate, object_for_task, sample_region, shape_in_table
from .grouping import GroupingState
from .ilogmr import ILOGMR, LocalPrediction
from .learner import Learner, LearnerConfig
from .metrics import ReproductionQuality, adjusted_rand_index, majority_labels, reproduction_quality
from .robot import SimulatedRobot
from .scenario import Scenario, TaskSpec
from .shapes import distance_to_outline, shape_scale, winding_angle

__all__ = [
    "Hearing",
    "Scene",
    "SeedStreams",
    "demonstration_plan",
    "make_demonstrations",
    "make_scenes",
    "reproduce",
    "laps_traced",
    "IdealShape",
    "EPISODE_LAPS",
    "score_tasks",
    "score_episode",
    "seed_record",
    "run_seed",
]

#: An episode ends once the hand has gone this many times round the scene's shape.
EPISODE_LAPS = 2.0


class Hearing(Protocol):
    """Where speech vectors come from: audio (the default) or the oracle ablation.

    ``hear_demonstrations`` comes first: with audio it samples the
    environment and learns the speech prototypes (``encoder_rng`` draws the
    clustering's starts). ``hear`` gives a new utterance and its vector.
    ``environment_sounds``, ``demonstration_sounds`` and ``encoder_settings``
    let a learner in another process hear the waveforms itself; the oracle has
    none (empty, None, None).
    """

    def hear(self, word: str | None, rng: np.random.Generator) -> tuple[object | None, np.ndarray]: ...

    def hear_demonstrations(
        self, words: list[str | None], rng: np.random.Generator, encoder_rng: np.random.Generator | None = None
    ) -> np.ndarray: ...

    def description(self) -> dict: ...

    @property
    def environment_sounds(self) -> list: ...

    @property
    def demonstration_sounds(self) -> list | None: ...

    @property
    def encoder_settings(self) -> dict | None: ...


@dataclass(frozen=True)
class SeedStreams:
    """Independent random streams of one seed, so that changing one part of
    the experiment (say, the learner variant) leaves the others unchanged."""

    demonstrations: np.random.Generator
    speech: np.random.Generator
    learner: np.random.Generator
    scenes: np.random.Generator
    prototypes: np.random.Generator

    @classmethod
    def from_seed(cls, seed: int) -> "SeedStreams":
        return cls(*(np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(5)))


@dataclass(frozen=True)
class Scene:
    """A reproduction scene: where the hand and the object are, what is said.

    ``task`` is the task the scene is set for; the learner never sees it.
    ``sound`` is the utterance (None for the oracle), ``speech`` its vector.
    """

    episode: int
    task: TaskSpec
    hand_start: np.ndarray
    object_position: np.ndarray
    speech: np.ndarray
    sound: object | None = None

    @property
    def context(self) -> np.ndarray:
        return context_vector(self.hand_start, self.object_position, self.speech)


def demonstration_plan(scenario: Scenario, rng: np.random.Generator) -> list[TaskSpec]:
    """The task of each demonstration, in random order (III-A)."""
    plan = [task for task in scenario.tasks for _ in range(task.demonstrations)]
    return [plan[i] for i in rng.permutation(len(plan))]


def make_demonstrations(
    scenario: Scenario, hearing: Hearing, streams: SeedStreams
) -> tuple[list[Demonstration], list[TaskSpec]]:
    """The demonstrations of one seed and, apart, their true tasks."""
    plan = demonstration_plan(scenario, streams.demonstrations)
    speech = hearing.hear_demonstrations([t.trigger_word for t in plan], streams.speech, streams.prototypes)
    demos = []
    for i, task in enumerate(plan):
        obj = object_for_task(task, streams.demonstrations)
        start = sample_region(scenario.hand_start, streams.demonstrations)
        hand = demonstrate(task, start, obj, scenario.noise, streams.demonstrations)
        demos.append(Demonstration(hand, obj, speech[i], id=f"demo-{i:03d}"))
    return demos, plan


def make_scenes(scenario: Scenario, hearing: Hearing, streams: SeedStreams) -> list[Scene]:
    """``reproduction_scenes_per_task`` scenes for each task, in task order."""
    scenes = []
    for task in scenario.tasks:
        for _ in range(scenario.reproduction_scenes_per_task):
            start = sample_region(scenario.hand_start, streams.scenes)
            obj = object_for_task(task, streams.scenes)
            sound, speech = hearing.hear(task.trigger_word, streams.speech)
            scenes.append(Scene(len(scenes), task, start, obj, speech, sound))
    return scenes


def laps_traced(path: np.ndarray, center: np.ndarray, outline_points: np.ndarray, scale: float) -> float:
    """Laps (unsigned) around ``center`` since the path first came near the outline."""
    near = np.flatnonzero(distance_to_outline(path, outline_points) < 0.25 * scale)
    return 0.0 if len(near) == 0 else abs(winding_angle(path[near[0]:], center)) / (2 * np.pi)


def reproduce(
    policy: ILOGMR,
    robot: SimulatedRobot,
    n_ticks: int,
    stop: Callable[[np.ndarray], bool] | None = None,
    on_tick: Callable[[int, np.ndarray, LocalPrediction], None] | None = None,
    check_every: int = 20,
) -> np.ndarray:
    """Closed-loop reproduction: at each tick, ILO-GMR's command moves the robot.

    Parameters
    ----------
    policy : ILOGMR
    robot : SimulatedRobot
    n_ticks : int
        Most control ticks.
    stop : callable, optional
        Called with the path every ``check_every`` ticks; True ends the episode.
    on_tick : callable, optional
        ``on_tick(tick, hand_before, prediction)`` after each command.

    Returns
    -------
    path : array, shape (n_done + 1, 2)
    """
    for tick in range(n_ticks):
        hand = robot.hand.copy()
        prediction = policy.predict(hand, robot.velocity, robot.object_position)
        robot.apply(prediction.displacement)
        if on_tick is not None:
            on_tick(tick, hand, prediction)
        if stop is not None and (tick + 1) % check_every == 0 and stop(robot.path):
            break
    return robot.path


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
    """

    task: TaskSpec
    outline: np.ndarray
    center: np.ndarray
    scale: float

    @classmethod
    def in_scene(cls, task: TaskSpec, object_position: np.ndarray) -> "IdealShape":
        outline = shape_in_table(task, object_position)
        return cls(task, outline, outline.mean(axis=0), shape_scale(task.shape, task.size))

    def traced(self, path: np.ndarray, laps: float = EPISODE_LAPS) -> bool:
        """Whether ``path`` has gone ``laps`` times round the shape (the episode's stop rule)."""
        return laps_traced(path, self.center, self.outline, self.scale) >= laps

    def quality(self, path: np.ndarray) -> ReproductionQuality:
        """How well ``path`` reproduces the shape (:func:`imitlang.metrics.reproduction_quality`)."""
        t = self.task
        return reproduction_quality(path, self.outline, self.center, t.shape, t.size, t.direction)


def score_tasks(
    scenario: Scenario,
    truth: list[str],
    labels: np.ndarray,
    framings: list[str],
    speech_triggers: list[bool],
    speech_relevance: list[float],
) -> tuple[list[dict], int, int]:
    """Framing and speech relevance of each true task.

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


def score_episode(scene: Scene, selected_task: str | None, framing: str, path: np.ndarray) -> dict:
    """The results record of one reproduction scene (keys in ``docs/results.md``)."""
    quality = IdealShape.in_scene(scene.task, scene.object_position).quality(path)
    return {
        "episode": scene.episode,
        "task": scene.task.name,
        "selected_task": selected_task,
        "selection_correct": selected_task == scene.task.name,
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


def run_seed(
    scenario: Scenario,
    seed: int,
    config: LearnerConfig,
    hearing: Hearing,
    observer: Callable[[GroupingState], None] | None = None,
) -> dict:
    """The whole experiment for one seed; returns its results record.

    Parameters
    ----------
    scenario : Scenario
    seed : int
    config : LearnerConfig
    hearing : Hearing
    observer : callable, optional
        Receives every grouping state.
    """
    streams = SeedStreams.from_seed(seed)
    demos, plan = make_demonstrations(scenario, hearing, streams)
    truth = [t.name for t in plan]
    learner = Learner(config, streams.learner)
    for d in demos:
        learner.add_demonstration(d)
    result = learner.learn(observer)
    found_as = majority_labels(result.labels, truth, result.n_tasks)

    episodes = []
    for scene in make_scenes(scenario, hearing, streams):
        selection = learner.select(scene.context)
        robot = SimulatedRobot(scene.hand_start, scene.object_position)
        shape = IdealShape.in_scene(scene.task, scene.object_position)
        path = reproduce(learner.policy(selection.task), robot, scenario.reproduction_ticks, stop=shape.traced)
        episodes.append(score_episode(scene, found_as[selection.task], selection.framing.name, path))

    learned = (
        [t.framing.name for t in learner.tasks],
        [t.speech_triggers for t in learner.tasks],
        [t.speech_relevance for t in learner.tasks],
    )
    return seed_record(seed, scenario, truth, result.labels, result.n_tasks, result.certain_fraction(), learned,
                       episodes)
