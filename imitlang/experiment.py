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
from .metrics import adjusted_rand_index, majority_labels, reproduction_quality
from .robot import SimulatedRobot
from .scenario import Scenario, TaskSpec
from .shapes import winding_angle

__all__ = [
    "Hearing",
    "Scene",
    "SeedStreams",
    "demonstration_plan",
    "make_demonstrations",
    "make_scenes",
    "reproduce",
    "laps_traced",
    "run_seed",
]


class Hearing(Protocol):
    """Where speech vectors come from: audio (the default) or the oracle ablation."""

    def hear(self, word: str | None, rng: np.random.Generator) -> np.ndarray: ...

    def hear_demonstrations(self, words: list[str | None], rng: np.random.Generator) -> np.ndarray: ...

    def description(self) -> dict: ...


@dataclass(frozen=True)
class SeedStreams:
    """Independent random streams of one seed, so that changing one part of
    the experiment (say, the learner variant) leaves the others unchanged."""

    demonstrations: np.random.Generator
    speech: np.random.Generator
    learner: np.random.Generator
    scenes: np.random.Generator

    @classmethod
    def from_seed(cls, seed: int) -> "SeedStreams":
        return cls(*(np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(4)))


@dataclass(frozen=True)
class Scene:
    """A reproduction scene: where the hand and the object are, what is said.

    ``task`` is the task the scene is set for; the learner never sees it.
    """

    episode: int
    task: TaskSpec
    hand_start: np.ndarray
    object_position: np.ndarray
    speech: np.ndarray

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
    speech = hearing.hear_demonstrations([t.trigger_word for t in plan], streams.speech)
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
            speech = hearing.hear(task.trigger_word, streams.speech)
            scenes.append(Scene(len(scenes), task, start, obj, speech))
    return scenes


def laps_traced(path: np.ndarray, center: np.ndarray, outline_points: np.ndarray, scale: float) -> float:
    """Laps (unsigned) around ``center`` since the path first came near the outline."""
    from .shapes import distance_to_outline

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


def _episode_stop(task: TaskSpec, object_position: np.ndarray, laps: float = 2.0):
    from .shapes import shape_scale

    outline_points = shape_in_table(task, object_position)
    center = np.mean(outline_points, axis=0)
    scale = shape_scale(task.shape, task.size)
    return lambda path: laps_traced(path, center, outline_points, scale) >= laps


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
    by_name = {t.name: t for t in scenario.tasks}

    # Framing and speech relevance of each true task, judged on the found
    # task holding most of its demonstrations.
    framings_correct = speech_correct = 0
    task_records = []
    for task in scenario.tasks:
        members = [i for i, name in enumerate(truth) if name == task.name]
        labels = [int(result.labels[i]) for i in members]
        found = max(set(labels), key=labels.count)
        learned = learner.tasks[found]
        framing_ok = learned.framing.name == task.frame
        speech_ok = learned.speech_triggers == (task.trigger_word is not None)
        framings_correct += framing_ok
        speech_correct += speech_ok
        task_records.append({
            "task": task.name,
            "found_task": found,
            "framing": learned.framing.name,
            "framing_correct": framing_ok,
            "speech_relevance": round(learned.speech_relevance, 4),
            "speech_triggers": learned.speech_triggers,
            "speech_relevance_correct": speech_ok,
        })

    episodes = []
    for scene in make_scenes(scenario, hearing, streams):
        selection = learner.select(scene.context)
        selected_name = found_as[selection.task]
        robot = SimulatedRobot(scene.hand_start, scene.object_position)
        path = reproduce(
            learner.policy(selection.task), robot, scenario.reproduction_ticks,
            stop=_episode_stop(scene.task, scene.object_position),
        )
        outline_points = shape_in_table(scene.task, scene.object_position)
        quality = reproduction_quality(
            path, outline_points, np.mean(outline_points, axis=0), scene.task.shape, scene.task.size,
            scene.task.direction,
        )
        episodes.append({
            "episode": scene.episode,
            "task": scene.task.name,
            "selected_task": selected_name,
            "selection_correct": selected_name == scene.task.name,
            "framing": selection.framing.name,
            "ticks": len(path) - 1,
            "reproduction_error": quality.error,
            "laps": round(quality.laps, 3),
            "success": quality.success,
        })

    errors = [e["reproduction_error"] for e in episodes]
    return {
        "seed": seed,
        "tasks_found": result.n_tasks,
        "ari": adjusted_rand_index(truth, result.labels),
        "certain_fraction": result.certain_fraction(),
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
