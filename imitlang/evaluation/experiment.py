"""The whole experiment of one seed: the demonstrator's side, whichever learner and robot it talks to.

New demonstrations in random order, new initial memberships, grouping, then
``reproduction_scenes_per_task`` scenes per task: the learner hears the
scene's utterance and sees the object, selects a task, and the robot
reproduces it closed-loop with the learner's ILO-GMR policy. The learner and
the robot are roles (:mod:`imitlang.evaluation.roles`): in this process by
default (``imitlang evaluate``), or over the bus (``imitlang run``: the
demonstrator service calls :func:`run_seed` with the services' roles), and
the record is the same.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from imitlang.learning.multitask_learner import LearnerConfig
from imitlang.numerics.seeds import SeedStreams, episode_rng
from imitlang.speech.hearing import Hearing
from imitlang.world.ideal_shape import IdealShape
from imitlang.world.scenario import Scenario

from .baselines import grouper
from .dataset import Scene, make_demonstrations, make_scenes
from .records import SeedRecord
from .roles import ExperimentObserver, LearnerRole, Lesson, LocalLearner, LocalRobot, RobotRole
from .scoring import majority_labels, score_episode, seed_record

__all__ = ["run_seed", "seed_material", "SeedMaterial", "arrival_order"]


@dataclass(frozen=True)
class SeedMaterial:
    """What the demonstrator prepares for one seed before it teaches: the demonstrations in teaching order, the
    sound heard with each (None for the oracle), the true task of each, and the scenes."""

    lesson_demos: list
    lesson_sounds: list | None
    truth: list[str]
    scenes: list[Scene]


def seed_material(scenario: Scenario, seed: int, hearing: Hearing, incremental: bool = False) -> SeedMaterial:
    """The demonstrations, their sounds and the scenes of one seed, drawn from its streams.

    :func:`run_seed` draws them first; a demonstrator over the bus draws them
    while the learner and the robot start (and passes them to
    :func:`run_seed`), which gives the same seed.
    """
    streams = SeedStreams.from_seed(seed)
    demos, plan = make_demonstrations(scenario, hearing, streams)
    scenes = make_scenes(scenario, hearing, streams)
    order = arrival_order(seed, len(demos), incremental)
    heard = hearing.demonstration_sounds
    return SeedMaterial([demos[i] for i in order], None if heard is None else [heard[i] for i in order],
                        [plan[i].name for i in order], scenes)


def arrival_order(seed: int, n_demonstrations: int, incremental: bool) -> np.ndarray:
    """The order the learner takes the demonstrations in: as drawn, or for an incremental run the seed's own.

    Returns
    -------
    order : array of int, shape (n_demonstrations,)
        A permutation drawn from ``episode_rng(seed, "arrival", 0)`` when
        ``incremental``, the identity otherwise.
    """
    if incremental:
        return episode_rng(seed, "arrival", 0).permutation(n_demonstrations)
    return np.arange(n_demonstrations)


def run_seed(
    scenario: Scenario,
    seed: int,
    config: LearnerConfig,
    hearing: Hearing,
    observer: ExperimentObserver | None = None,
    method: str = "grouping",
    incremental: bool = False,
    roles: tuple[LearnerRole, RobotRole] | None = None,
    material: SeedMaterial | None = None,
) -> SeedRecord:
    """The whole experiment for one seed; returns its results record.

    Parameters
    ----------
    scenario : Scenario
    seed : int
    config : LearnerConfig
        The learner to teach (:attr:`imitlang.evaluation.roles.Lesson.config`).
    hearing : Hearing
        What is heard during the demonstrations and the scenes.
    observer : ExperimentObserver, optional
        Told of every step (grouping states of the in-process learner, the
        lesson, the grouping, each scene and its scored episode).
    method : str
        How the in-process learner groups: the paper's grouping, or a
        baseline of :mod:`imitlang.evaluation.baselines` (given the
        scenario's number of tasks).
    incremental : bool
        The demonstrations arrive one at a time, in an order drawn for the
        seed (:func:`arrival_order`), and the learner regroups after each
        (II-C, incremental grouping); batch by default.
    roles : (LearnerRole, RobotRole), optional
        The learner and the robot to talk to; by default
        :class:`~imitlang.evaluation.roles.LocalLearner` and
        :class:`~imitlang.evaluation.roles.LocalRobot` in this process.
    material : SeedMaterial, optional
        The seed's :func:`seed_material`, when already drawn.
    """
    observer = ExperimentObserver() if observer is None else observer
    if roles is None:
        local = LocalLearner(grouper(method, len(scenario.tasks)), observer.grouping_state, hearing)
        roles = local, LocalRobot(local)
    elif method != "grouping":
        raise ValueError(f"method {method!r}: only the in-process learner groups with a baseline")
    learner, robot = roles

    material = seed_material(scenario, seed, hearing, incremental) if material is None else material
    scenes, truth = material.scenes, material.truth
    lesson = Lesson(seed, config, material.lesson_demos, material.lesson_sounds, len(scenes), incremental)
    observer.lesson(lesson, truth)
    found = learner.learn(lesson)
    observer.grouped(found, truth)
    found_as = majority_labels(found.labels, truth, found.n_tasks)

    episodes = []
    for scene in scenes:
        shape = IdealShape.in_scene(scene.task, scene.object_position)
        observer.scene(scene, shape)
        choice = learner.select(scene)
        reproduction = robot.reproduce(scene, shape.stop_rule(), scenario.reproduction_ticks)
        record = score_episode(scene.episode, scene.task, scene.object_position, found_as[choice.task],
                               choice.framing, reproduction.path)
        observer.episode(scene, choice, reproduction, record)
        episodes.append(record)

    learned = found.framings, found.speech_triggers, found.speech_relevance
    return seed_record(seed, scenario, truth, found.labels, found.n_tasks, found.certain_fraction, learned, episodes)
