"""The whole experiment of one seed, in one process (``imitlang evaluate``).

New demonstrations in random order, new initial memberships, grouping, then
``reproduction_scenes_per_task`` scenes per task: the learner hears the
scene's utterance and sees the object, selects a task, and reproduces it
closed-loop with ILO-GMR on the simulated robot. The distributed run
(``imitlang run``) makes the same calls across three processes and gives the
same record.
"""

from __future__ import annotations

from typing import Callable

from imitlang.learning.grouping import GroupingState
from imitlang.learning.multitask_learner import Learner, LearnerConfig
from imitlang.numerics.seeds import SeedStreams, episode_rng
from imitlang.speech.hearing import Hearing
from imitlang.world.control import Episode, reproduce
from imitlang.world.ideal_shape import IdealShape
from imitlang.world.scenario import Scenario
from imitlang.world.simulated_robot import SimulatedRobot

from .baselines import grouper
from .dataset import make_demonstrations, make_scenes
from .scoring import majority_labels, score_episode, seed_record

__all__ = ["run_seed"]


def run_seed(
    scenario: Scenario,
    seed: int,
    config: LearnerConfig,
    hearing: Hearing,
    observer: Callable[[GroupingState], None] | None = None,
    method: str = "grouping",
    incremental: bool = False,
) -> dict:
    """The whole experiment for one seed; returns its results record (``docs/results.md``).

    Parameters
    ----------
    scenario : Scenario
    seed : int
    config : LearnerConfig
    hearing : Hearing
    observer : callable, optional
        Receives every grouping state.
    method : str
        How the learner groups: the paper's grouping, or a baseline of
        :mod:`imitlang.evaluation.baselines` (given the scenario's number of tasks).
    incremental : bool
        The demonstrations arrive one at a time, in an order drawn for the
        seed (``episode_rng(seed, "arrival", 0)``), and the learner regroups
        after each (II-C, incremental grouping); batch by default.
    """
    streams = SeedStreams.from_seed(seed)
    demos, plan = make_demonstrations(scenario, hearing, streams)
    if incremental:
        order = episode_rng(seed, "arrival", 0).permutation(len(demos))
        demos, plan = [demos[i] for i in order], [plan[i] for i in order]
    truth = [t.name for t in plan]
    learner = Learner(config, streams.learner, seed)
    for d in demos:
        learner.add_demonstration(d)
    result = learner.learn(observer, incremental=incremental, grouper=grouper(method, len(scenario.tasks)))
    found_as = majority_labels(result.labels, truth, result.n_tasks)

    episodes = []
    for scene in make_scenes(scenario, hearing, streams):
        selection = learner.select(scene.context)
        stop = IdealShape.in_scene(scene.task, scene.object_position).stop_rule()
        episode = Episode(SimulatedRobot(scene.hand_start, scene.object_position), scenario.reproduction_ticks, stop)
        path = reproduce(learner.policy(selection.task, scene.episode), episode)
        episodes.append(score_episode(scene.episode, scene.task, scene.object_position, found_as[selection.task],
                                      selection.framing.name, path))

    learned = (
        [t.framing.name for t in learner.tasks],
        [t.speech_triggers for t in learner.tasks],
        [t.speech_relevance for t in learner.tasks],
    )
    return seed_record(seed, scenario, truth, result.labels, result.n_tasks, result.certain_fraction(), learned,
                       episodes)
