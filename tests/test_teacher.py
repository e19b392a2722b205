"""The teacher's session as every page shows it, and the robot's stop, without processes (issue 25, items 3 and 4).

:class:`imitlang.services.teacher.Teacher` is driven with a stand-in bus
that answers as the learner and the robot would (scripted groupings and
selections); the robot's stop is the robot service's own handler on the
in-process bus.
"""

from __future__ import annotations

import numpy as np
import pytest

from imitlang.io.protocol import (
    Ack,
    EpisodeOutcome,
    EpisodeSetup,
    Keys,
    LearnedTaskMessage,
    LearnResult,
    RobotCommand,
    RobotState,
    SelectionMessage,
)
from imitlang.io.recording import Recorder
from imitlang.io.teaching import TeachingError
from imitlang.services.local_bus import LocalBus
from imitlang.services.robot import RobotService
from imitlang.services.teacher import DemonstrationRequest, ReproductionRequest, Teacher
from imitlang.world.scenario import load_scenario


def circle(centre, radius=0.5, n=120):
    s = np.linspace(0, 2 * np.pi * 1.5, n)
    return np.c_[centre[0] + radius * np.cos(s), centre[1] + radius * np.sin(s), np.linspace(0, 2, n)].tolist()


def grouping(labels: list[int]) -> LearnResult:
    tasks = [LearnedTaskMessage(index=t, column=t, members=[i for i, label in enumerate(labels) if label == t],
                                framing="object", speech_relevance=0.9, speech_concentration=0.9, speech_triggers=True)
             for t in sorted(set(labels))]
    return LearnResult(n_tasks=len(tasks), labels=labels, certain_fraction=1.0, tasks=tasks, steps=1)


class _ScriptedBus:
    """A stand-in bus: holds every demonstration, groups as scripted, selects as scripted; records what is asked."""

    def __init__(self, groupings: list[list[int]], selections: list[int] = ()) -> None:
        self.keys, self.state, self.asked = Keys("t"), "", []
        self.groupings, self.selections = list(groupings), list(selections)

    def request(self, key, message, model, **_):
        self.asked.append((key, message))
        if model is LearnResult:
            return grouping(self.groupings.pop(0))
        if model is SelectionMessage:
            return SelectionMessage(episode=message.episode, task=self.selections.pop(0), framing="object",
                                    log_scores=[0.0])
        return Ack(ok=True, id=str(getattr(message, "id", getattr(message, "episode", ""))))


def teacher_with(groupings, selections=()) -> Teacher:
    teacher = Teacher(_ScriptedBus(groupings, selections), load_scenario("paper2010"), "default", 0)
    teacher.ready = True
    teacher.pushed = []
    teacher.notify = teacher.pushed.append
    return teacher


def drawn(centre=(0.0, 1.5)) -> DemonstrationRequest:
    return DemonstrationRequest(said="nothing", points=circle(centre), object=list(centre))


def test_the_numbers_shown_stay_with_the_demonstrations_while_the_learner_renumbers_its_tasks():
    # the learner's labels after each regrouping: its task numbers swap, a third task comes and merges back
    teacher = teacher_with([[0, 0], [1, 1, 0], [0, 0, 1, 1], [2, 2, 0, 0, 1], [1, 1, 0, 0, 0, 0]])
    shown = []
    for _ in range(6):
        state = teacher.demonstrate(drawn())
        if state["learned"] is not None:
            shown.append(state["learned"]["labels"])
            assert [t["index"] for t in state["learned"]["tasks"]] == sorted(set(shown[-1]))
            for t in state["learned"]["tasks"]:  # a task's members are those shown under its number
                assert t["members"] == [i for i, label in enumerate(shown[-1]) if label == t["index"]]
    assert shown == [[0, 0], [0, 0, 1], [0, 0, 1, 1], [0, 0, 1, 1, 2], [0, 0, 1, 1, 1, 1]]
    assert state["learned"]["learner_labels"] == [1, 1, 0, 0, 0, 0]


def test_an_episode_keeps_the_number_of_the_task_it_reproduced_across_a_regrouping():
    teacher = teacher_with([[0, 0], [1, 1, 0], [0, 0, 1, 1]], selections=[0])
    for _ in range(3):
        teacher.demonstrate(drawn())
    selection = teacher.reproduce(ReproductionRequest(said="nothing", hand=[0.0, -1.4], object=[0.0, 1.5]))
    assert (selection["task"], selection["learner_task"]) == (1, 0)  # the learner's 0 is the task shown as 1
    teacher.robot_done(EpisodeOutcome(episode=0, ticks=2, path=[[0.0, -1.4]] * 3, ended_by="ticks"))
    state = teacher.demonstrate(drawn())  # the learner now calls that task 1: it is still shown as 1
    assert state["learned"]["labels"] == [0, 0, 1, 1] and state["learned"]["learner_labels"] == [0, 0, 1, 1]
    assert [(e["episode"], e["task"], e["learner_task"], e["ended_by"]) for e in state["episodes"]] == [
        (0, 1, 0, "ticks")]


def test_a_drawing_or_a_scene_off_the_table_is_refused_and_nothing_is_sent_or_kept():
    teacher = teacher_with([])
    with pytest.raises(TeachingError, match=r"^points: the drawing leaves the table at \(-?\d\.\d\d, -2\.\d\d\) "
                                            r"\(point \d+ of 120\); the table is x -2\.60 to 2\.30, y -2\.00 to 2\.80"):
        teacher.demonstrate(drawn((0.0, -1.8)))
    with pytest.raises(TeachingError, match=r"^object: the object is off the table, at \(3\.00, 1\.50\)"):
        teacher.demonstrate(DemonstrationRequest(said="nothing", points=circle((0.0, 1.5)), object=[3.0, 1.5]))
    teacher.learned = grouping([0, 0])
    with pytest.raises(TeachingError, match=r"^hand: the hand's start is off the table, at \(0\.00, -2\.74\)"):
        teacher.reproduce(ReproductionRequest(said="nothing", hand=[0.0, -2.74], object=[0.0, 1.5]))
    assert teacher.bus.asked == [] and teacher.session.demonstrations == [] and teacher.episodes == []


def test_a_path_that_leaves_the_table_is_stopped_on_the_robot_and_said_once():
    teacher = teacher_with([], selections=[0])
    teacher.learned = grouping([0, 0])
    teacher.reproduce(ReproductionRequest(said="nothing", hand=[0.0, -1.4], object=[0.0, 2.7]))
    setup = teacher.bus.asked[-1][1]
    hands = [[0.0, -1.4], [0.0, 2.5], [0.0, 2.9], [0.0, 3.1]]
    events = [teacher.robot_moved(RobotState(episode=0, tick=t, step=t, hand=h, velocity=[0.0, 0.0],
                                             object_position=[0.0, 2.7])) for t, h in enumerate(hands)]
    assert [[e["type"] for e in tick] for tick in events] == [["state"], ["state"], ["state", "left"], ["state"]]
    assert events[2][1] == {"type": "left", "episode": 0, "at": [0.0, 2.9], "tick": 2}
    key, stop = teacher.bus.asked[-1]
    assert key == teacher.bus.keys.robot_setup(0) and stop == setup.model_copy(update={"n_ticks": 2})
    outcome = teacher.robot_done(EpisodeOutcome(episode=0, ticks=3, path=hands, ended_by="aborted",
                                                detail="aborted: stopped after 3 ticks"))
    assert outcome["left"] == {"at": [0.0, 2.9], "tick": 2}
    teacher.changed()
    state = teacher.pushed[-1]["state"]
    assert teacher.pushed[-1]["type"] == "session" and state["moving"] is None
    assert state["episodes"][0]["left"] == {"at": [0.0, 2.9], "tick": 2} and state["episodes"][0]["path"] == hands


def test_every_change_is_pushed_as_a_newer_version_and_the_end_says_where_the_files_are():
    teacher = teacher_with([])
    teacher.files = {"session": "/out/taught.session.zip", "recording": "/out/taught.rrd"}
    teacher.changed()
    teacher.changed()
    assert [p["state"]["version"] for p in teacher.pushed] == [1, 2]
    assert teacher.finish() == {"type": "finished", "session": "/out/taught.session.zip",
                                "recording": "/out/taught.rrd"}
    assert teacher.state()["finished"] == {"session": "/out/taught.session.zip", "recording": "/out/taught.rrd"}


def _robot_running(n_ticks: int = 50) -> tuple[LocalBus, RobotService, EpisodeSetup]:
    bus = LocalBus("robot")
    service = RobotService(bus, Recorder("t", None), resend=0.5, give_up=5.0, grace=30.0)
    setup = EpisodeSetup(episode=0, hand_start=(0.0, -1.0), object_position=(0.5, 1.5), n_ticks=n_ticks)
    bus.ask(bus.keys.robot_setup(0), setup)
    bus.serve(service.handle)
    return bus, service, setup


def _command(tick: int) -> RobotCommand:
    return RobotCommand(episode=0, tick=tick, displacement=(0.0, 0.1), direction=(0.0, 1.0), amplitude=0.1)


def test_the_running_episodes_setup_sent_again_with_fewer_ticks_ends_it_there_and_nothing_is_redone():
    bus, service, setup = _robot_running()
    for t in range(3):
        bus.send(bus.keys.robot_command, _command(t))
    stop = bus.ask(bus.keys.robot_setup(0), setup.model_copy(update={"n_ticks": 3}))
    bus.ask(bus.keys.robot_setup(0), setup)  # a plain resend after it: the stop holds
    outcome = service.run_next()
    assert stop.answer == Ack(ok=True, id="0")
    assert (outcome.ticks, outcome.ended_by) == (3, "aborted") and "stopped after 3 ticks" in outcome.detail
    np.testing.assert_allclose(outcome.path[-1], [0.0, -0.7], atol=1e-12)
    assert not service.pending and bus.published_on(bus.keys.episode(0)) == [outcome]


def test_a_stop_of_more_ticks_than_the_episode_has_changes_nothing():
    bus, service, setup = _robot_running(n_ticks=4)
    for t in range(4):
        bus.send(bus.keys.robot_command, _command(t))
    bus.ask(bus.keys.robot_setup(0), setup.model_copy(update={"n_ticks": 10}))
    outcome = service.run_next()
    assert (outcome.ticks, outcome.ended_by, outcome.detail) == (4, "ticks", "")
