"""The learner and the robot as the experiment talks to them, and what a run watches.

The experiment (:func:`imitlang.evaluation.experiment.run_seed`) plays the
demonstrator: it teaches the learner (:class:`LearnerRole`), sets each
reproduction scene, has the learner choose a task and the robot
(:class:`RobotRole`) reproduce it, and scores the outcome with the truth it
alone knows. The roles are interfaces: :class:`LocalLearner` and
:class:`LocalRobot` are the learner object and the simulated robot in this
process (``imitlang evaluate``); the services implement the same two over
the bus (:mod:`imitlang.services.remote_roles`, ``imitlang run``). What a
run does beside the experiment (recording, publishing the scores, keeping
the finished episodes) goes through an :class:`ExperimentObserver`.

A role is handed a :class:`~imitlang.evaluation.dataset.Scene`, which holds
the task it was set for: an implementation reads only what the learner or
the robot perceives of it (hand start, object position, what is said).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Protocol

import numpy as np

from imitlang.learning.demonstration import Demonstration
from imitlang.learning.grouping import GroupingState
from imitlang.learning.ilogmr import ILOGMR
from imitlang.learning.multitask_learner import Learner, LearnerConfig
from imitlang.numerics.seeds import SeedStreams
from imitlang.speech.hearing import DemonstrationSounds
from imitlang.world.control import Episode, StopRule, reproduce
from imitlang.world.ideal_shape import IdealShape
from imitlang.world.simulated_robot import SimulatedRobot

from .dataset import Scene
from .records import EpisodeRecord

__all__ = ["Lesson", "FoundTasks", "Choice", "Reproduction", "LearnerRole", "RobotRole", "ExperimentObserver",
           "LocalLearner", "LocalRobot"]


@dataclass(frozen=True)
class Lesson:
    """What the demonstrator teaches the learner of one seed.

    Attributes
    ----------
    seed : int
        The learner's random streams come from it
        (:meth:`imitlang.numerics.seeds.SeedStreams.from_seed`).
    config : LearnerConfig
        Which learner to be.
    demonstrations : list of Demonstration
        In the order the learner takes them (their index order).
    utterances : list of Sound, or None
        The utterance heard during each demonstration, in the same order;
        None when the speech vectors are given (the oracle ablation).
    n_scenes : int
        Reproduction scenes to come.
    incremental : bool
        Group as the demonstrations arrive (II-C, incremental grouping).
    """

    seed: int
    config: LearnerConfig
    demonstrations: list[Demonstration]
    utterances: list | None
    n_scenes: int
    incremental: bool = False


@dataclass(frozen=True)
class FoundTasks:
    """What the learner found in its demonstrations, as the experiment scores it.

    Attributes
    ----------
    labels : array of int, shape (n_demos,)
        Found task of each demonstration, in the lesson's order.
    n_tasks : int
    certain_fraction : float
        Memberships above 0.95 or below 0.005.
    framings : list of str, length n_tasks
        Each found task's framing.
    speech_triggers : list of bool, length n_tasks
        Whether speech triggers it, the learner's verdict.
    speech_relevance : list of float, length n_tasks
    """

    labels: np.ndarray
    n_tasks: int
    certain_fraction: float
    framings: list[str]
    speech_triggers: list[bool]
    speech_relevance: list[float]


@dataclass(frozen=True)
class Choice:
    """The learner's choice in a scene: a found task and its framing (II-D)."""

    task: int
    framing: str


@dataclass(frozen=True)
class Reproduction:
    """How the robot's episode went.

    Attributes
    ----------
    path : array, shape (ticks + 1, 2)
        The hand's positions.
    ended_by : {"laps", "ticks"}
        The stop rule, or the tick budget.
    attempts : int
        Times the episode was run: more than 1 when a fault interrupted it.
    """

    path: np.ndarray
    ended_by: str
    attempts: int = 1

    @property
    def ticks(self) -> int:
        return len(self.path) - 1


class LearnerRole(Protocol):
    """The learner: taught once, then asked to choose a task in each scene."""

    def learn(self, lesson: Lesson) -> FoundTasks:
        """Take the lesson's demonstrations and group them into tasks (II-C)."""

    def select(self, scene: Scene) -> Choice:
        """The task to reproduce in ``scene`` (from its hand start, object and speech only), and be ready to."""


class RobotRole(Protocol):
    """The robot: runs one episode of the scene, driven by the learner's chosen policy."""

    def reproduce(self, scene: Scene, stop: StopRule, n_ticks: int) -> Reproduction:
        """Place the hand and the object as in ``scene`` and run the episode until ``stop`` or ``n_ticks``."""


class ExperimentObserver:
    """What a run does beside the experiment, told at each step; this base does nothing."""

    def grouping_state(self, state: GroupingState) -> None:
        """A grouping state of an in-process learner (II-C)."""

    def lesson(self, lesson: Lesson, truth: list[str]) -> None:
        """The lesson is about to be taught; ``truth`` is the true task of each demonstration."""

    def grouped(self, found: FoundTasks, truth: list[str]) -> None:
        """The learner has grouped its demonstrations."""

    def scene(self, scene: Scene, shape: IdealShape) -> None:
        """A reproduction scene is set; ``shape`` is what its task should trace."""

    def episode(self, scene: Scene, choice: Choice, reproduction: Reproduction, record: EpisodeRecord) -> None:
        """A scene's episode is over and scored."""


class LocalLearner:
    """:class:`LearnerRole` in this process: a :class:`~imitlang.learning.multitask_learner.Learner`.

    Parameters
    ----------
    grouper : callable, optional
        Instead of the paper's grouping (:meth:`Learner.learn`).
    observer : callable, optional
        Receives every grouping state.
    hearing : Hearing, optional
        The experiment's hearing: its encoder, once fitted, is this learner's
        own (the learner service fits the same one from the same sounds); with
        it and the lesson's utterances, selection also compares a scene's
        sound with each task's sounds (``LearnerConfig.task_sounds``).

    Attributes
    ----------
    learner : Learner
        After :meth:`learn`.
    policy : ILOGMR
        The policy of the last scene's choice (:meth:`select`), for the robot.
    heard : DemonstrationSounds or None
        The lesson's utterances as the selection compares sounds with them.
    """

    def __init__(self, grouper=None, observer: Callable[[GroupingState], None] | None = None,
                 hearing=None) -> None:
        self.grouper = grouper
        self.observer = observer
        self.hearing = hearing
        self.learner: Learner | None = None
        self.policy: ILOGMR | None = None
        self.heard: DemonstrationSounds | None = None

    def learn(self, lesson: Lesson) -> FoundTasks:
        self.learner = Learner(lesson.config, SeedStreams.from_seed(lesson.seed).learner, lesson.seed)
        for d in lesson.demonstrations:
            self.learner.add_demonstration(d)
        self.heard = (DemonstrationSounds.of(getattr(self.hearing, "encoder", None), lesson.utterances)
                      if lesson.config.task_sounds else None)
        result = self.learner.learn(self.observer, incremental=lesson.incremental, grouper=self.grouper,
                                    sound_dissimilarities=None if self.heard is None else self.heard.among_themselves())
        tasks = self.learner.tasks
        return FoundTasks(result.labels, result.n_tasks, result.certain_fraction(), [t.framing.name for t in tasks],
                          [t.speech_triggers for t in tasks], [t.speech_relevance for t in tasks])

    def select(self, scene: Scene) -> Choice:
        sounds = None if self.heard is None or scene.sound is None else self.heard.to(scene.sound)
        selection = self.learner.select(scene.context, sounds)
        # the episode's own EM starts (numerics.seeds.episode_rng), as the learner service draws them
        self.policy = self.learner.policy(selection.task, scene.episode)
        return Choice(selection.task, selection.framing.name)


class LocalRobot:
    """:class:`RobotRole` in this process: the simulated robot, stepped by the local learner's policy.

    Parameters
    ----------
    learner : LocalLearner
        Whose policy of the scene's choice drives the robot.
    """

    def __init__(self, learner: LocalLearner) -> None:
        self.learner = learner

    def reproduce(self, scene: Scene, stop: StopRule, n_ticks: int) -> Reproduction:
        episode = Episode(SimulatedRobot(scene.hand_start, scene.object_position), n_ticks, stop)
        return Reproduction(reproduce(self.learner.policy, episode), episode.ended_by)
