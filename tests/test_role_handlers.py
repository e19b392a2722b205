"""The learner and robot services' handlers, fed messages over the in-process bus (no router, no process).

Each test makes a role's service on an :class:`imitlang.services.local_bus.LocalBus`,
queues what a peer would send (the demonstrator's queries, the robot's
states, raw bytes), lets the service handle it as its loop does, and reads
the replies, the refusals (``error/<role>`` and the status counts) and what
it published. The messages are the demonstrator's own
(:mod:`imitlang.services.remote_roles`) for a small scenario: two tasks of
paper2010, three demonstrations each, one short scene each.
"""

from __future__ import annotations

import time

import numpy as np
import pytest
from deployment import tiny_scenario

from imitlang.evaluation.dataset import make_demonstrations, make_scenes
from imitlang.evaluation.oracle import OracleHearing
from imitlang.evaluation.roles import Lesson, LocalLearner, LocalRobot
from imitlang.io.protocol import (
    Ack,
    Control,
    EpisodeOutcome,
    EpisodeSetup,
    ErrorMessage,
    LearnerHoldings,
    LearnRequest,
    LearnResult,
    RobotCommand,
    RobotState,
    SelectionMessage,
    SoundMessage,
    Utterance,
)
from imitlang.io.recording import Recorder
from imitlang.learning.multitask_learner import learner_config
from imitlang.numerics.seeds import SeedStreams
from imitlang.services.learner import LearnerService
from imitlang.services.local_bus import LocalBus, LocalHub
from imitlang.services.remote_roles import episode_setup, lesson_messages, scene_message
from imitlang.services.robot import RobotService
from imitlang.services.store import TeachingStore
from imitlang.world.ideal_shape import IdealShape

SEED = 0


SCENARIO = tiny_scenario()
HEARING = OracleHearing(SCENARIO.trigger_words)


@pytest.fixture(scope="module")
def taught():
    """(lesson, scenes, setup, demonstration messages) of the tiny scenario's seed."""
    streams = SeedStreams.from_seed(SEED)
    demos, _ = make_demonstrations(SCENARIO, HEARING, streams)
    scenes = make_scenes(SCENARIO, HEARING, streams)
    lesson = Lesson(SEED, learner_config("default"), demos, None, len(scenes))
    setup, sounds, messages = lesson_messages(lesson, HEARING)
    assert sounds == []  # the oracle sends vectors
    return lesson, scenes, setup, messages


def _learner(folder=None) -> tuple[LocalBus, LearnerService]:
    bus = LocalBus("learner")
    return bus, LearnerService(bus, Recorder("t", None), TeachingStore(folder), grace=30.0)


def _ask(bus: LocalBus, service, key: str, message=None):
    """Ask ``key`` and let the service handle it; the answer."""
    query = bus.ask(key, message)
    bus.serve(service.handle)
    assert query.answered, key
    return query.answer


def _teach(bus, service, setup, messages) -> LearnResult:
    keys = bus.keys
    assert _ask(bus, service, keys.learner_setup, setup) == Ack(ok=True, id="setup")
    for m in messages:
        assert _ask(bus, service, keys.demo(m.id), m) == Ack(ok=True, id=m.id)
    return _ask(bus, service, keys.learner_learn, LearnRequest(demonstration_ids=[m.id for m in messages]))


def _refused(bus: LocalBus, reason: str, text: str) -> None:
    """The last thing the role did was to refuse, for ``reason``, with ``text`` in the problem."""
    last = bus.refusals_published()[-1]
    assert text in last.problem, last.problem
    assert bus.refusals.get(reason, 0) >= 1, bus.refusals


# --- the learner ---------------------------------------------------------------


def test_a_lesson_over_the_local_bus_gives_what_the_in_process_learner_finds(taught):
    lesson, scenes, setup, messages = taught
    bus, service = _learner()
    result = _teach(bus, service, setup, messages)
    local = LocalLearner()
    found = local.learn(lesson)
    assert result.labels == found.labels.tolist() and result.n_tasks == found.n_tasks == 2
    assert result.certain_fraction == found.certain_fraction
    assert [t.framing for t in result.tasks] == found.framings
    for scene in scenes:
        selection = _ask(bus, service, bus.keys.scene(scene.episode), scene_message(scene))
        assert isinstance(selection, SelectionMessage)
        choice = local.select(scene)
        assert (selection.task, selection.framing) == (choice.task, choice.framing)
    holds = _ask(bus, service, bus.keys.learner_holds)
    assert holds == LearnerHoldings(setup=True, sound_ids=[], demonstration_ids=sorted(m.id for m in messages),
                                    learned=True)
    status = bus.status()
    assert (status.role, status.demonstrations, status.tasks_found, status.errors) == ("learner", 6, 2, 0)


def test_resends_are_acknowledged_and_a_different_message_under_a_held_id_is_refused(taught):
    _, _, setup, messages = taught
    bus, service = _learner()
    keys = bus.keys
    result = _teach(bus, service, setup, messages)
    assert _ask(bus, service, keys.learner_setup, setup) == Ack(ok=True, id="setup", detail="held already")
    other = setup.model_copy(update={"seed": SEED + 1})
    assert isinstance(_ask(bus, service, keys.learner_setup, other), ErrorMessage)
    _refused(bus, "conflict", "a different setup")
    first = messages[0]
    assert _ask(bus, service, keys.demo(first.id), first) == Ack(ok=True, id=first.id, detail="held already")
    moved = first.model_copy(update={"object_position": (first.object_position[0] + 0.1, first.object_position[1])})
    assert isinstance(_ask(bus, service, keys.demo(first.id), moved), ErrorMessage)
    _refused(bus, "conflict", f"a different demonstration under the id {first.id!r}")
    again = _ask(bus, service, keys.learner_learn, LearnRequest(demonstration_ids=[m.id for m in messages]))
    assert again == result  # asked again: the same answer, not a new grouping
    assert bus.refusals == {"conflict": 2} and bus.status().errors == 2


class _SlowPrototypes:
    """A stand-in speech encoder whose fitting checks that the demonstration was acknowledged before it."""

    k = 2
    prototype_sounds_ = []

    def __init__(self, queries: list) -> None:
        self.queries = queries

    def fit(self, sounds, rng):
        assert all(q.answered for q in self.queries), "the learner learned its prototypes before acknowledging"
        return self

    def encode(self, sound):
        return np.ones(self.k)


def test_the_first_heard_demonstration_is_acknowledged_as_held_before_the_long_work(taught, monkeypatch):
    _, _, setup, messages = taught
    bus, service = _learner()
    rng = np.random.default_rng(0)
    sounds = [SoundMessage(id=f"env-{i}", index=i, sample_rate=16000, samples=rng.normal(0, 0.1, 4000).tolist())
              for i in range(3)]
    heard = setup.model_copy(update={"encoder": {"k": 2}, "sound_ids": [m.id for m in sounds]})
    first = messages[0].model_copy(update={"speech": None, "utterance": Utterance(
        sample_rate=16000, samples=rng.normal(0, 0.1, 4000).tolist())})
    queries: list = []
    monkeypatch.setattr("imitlang.services.learner.encoder_from_settings",
                        lambda settings: _SlowPrototypes(queries))
    assert _ask(bus, service, bus.keys.learner_setup, heard).ok
    for m in sounds:
        assert _ask(bus, service, bus.keys.sound(m.id), m).ok
    queries.append(bus.ask(bus.keys.demo(first.id), first))
    bus.serve(service.handle)
    assert queries[0].answer.ok and queries[0].answer.detail.startswith("held")
    assert first.id in service.demos and service.encoder is not None
    assert _ask(bus, service, bus.keys.demo(first.id), first).detail == "held already"


def test_what_the_setup_did_not_announce_is_refused(taught):
    _, scenes, setup, messages = taught
    bus, service = _learner()
    keys = bus.keys
    assert _ask(bus, service, keys.learner_setup, setup).ok
    stranger = messages[0].model_copy(update={"id": "demo-999"})
    assert isinstance(_ask(bus, service, keys.demo("demo-999"), stranger), ErrorMessage)
    _refused(bus, "not announced", "'demo-999' was not announced")
    for m in messages:
        _ask(bus, service, keys.demo(m.id), m)
    fewer = LearnRequest(demonstration_ids=[m.id for m in messages[:-1]])
    assert isinstance(_ask(bus, service, keys.learner_learn, fewer), ErrorMessage)
    _refused(bus, "not announced", "does not name the announced demonstrations")
    _ask(bus, service, keys.learner_learn, LearnRequest(demonstration_ids=[m.id for m in messages]))
    beyond = scene_message(scenes[0]).model_copy(update={"episode": setup.n_episodes})
    assert isinstance(_ask(bus, service, keys.scene(setup.n_episodes), beyond), ErrorMessage)
    _refused(bus, "not announced", f"the setup announced {setup.n_episodes}")


def test_what_comes_out_of_order_is_refused(taught):
    _, scenes, setup, messages = taught
    bus, service = _learner()
    keys = bus.keys
    assert isinstance(_ask(bus, service, keys.demo(messages[0].id), messages[0]), ErrorMessage)
    _refused(bus, "order", "before learner/setup")
    assert isinstance(_ask(bus, service, keys.learner_learn, LearnRequest(demonstration_ids=["demo-000"])),
                      ErrorMessage)
    _refused(bus, "order", "learn before learner/setup")
    _ask(bus, service, keys.learner_setup, setup)
    _ask(bus, service, keys.demo(messages[0].id), messages[0])
    assert isinstance(_ask(bus, service, keys.scene(0), scene_message(scenes[0])), ErrorMessage)
    _refused(bus, "order", "scene before the learner has grouped")
    assert isinstance(_ask(bus, service, keys.learner_learn, LearnRequest(demonstration_ids=[m.id for m in messages])),
                      ErrorMessage)
    _refused(bus, "order", "demonstrations not received")
    for m in messages[1:]:
        _ask(bus, service, keys.demo(m.id), m)
    _ask(bus, service, keys.learner_learn, LearnRequest(demonstration_ids=[m.id for m in messages]))
    late = messages[0].model_copy(update={"id": "demo-late"})
    late_setup_bus, late_service = _learner()
    _teach(late_setup_bus, late_service, setup.model_copy(update={"demonstration_ids": []}), messages)
    assert isinstance(_ask(late_setup_bus, late_service, keys.demo("demo-late"), late), ErrorMessage)
    _refused(late_setup_bus, "order", "after the learner has grouped")
    assert bus.refusals == {"order": 4}


def _state(scene, tick: int, hand, attempt: int = 0, episode: int | None = None) -> RobotState:
    return RobotState(episode=scene.episode if episode is None else episode, attempt=attempt, tick=tick, step=tick,
                      hand=tuple(hand), velocity=(0.0, 0.0), object_position=tuple(scene.object_position))


def test_robot_states_get_one_command_per_tick_and_in_order(taught):
    _, scenes, setup, messages = taught
    bus, service = _learner()
    keys = bus.keys
    _teach(bus, service, setup, messages)
    scene = scenes[0]
    _ask(bus, service, keys.scene(scene.episode), scene_message(scene))
    bus.send(keys.robot_state, _state(scene, 0, scene.hand_start))
    bus.serve(service.handle)
    first = bus.published_on(keys.robot_command)
    assert len(first) == 1 and (first[0].episode, first[0].tick) == (scene.episode, 0)
    bus.send(keys.robot_state, _state(scene, 0, scene.hand_start))  # the robot asks again: the same command
    bus.serve(service.handle)
    assert bus.published_on(keys.robot_command) == [first[0], first[0]]
    bus.send(keys.robot_state, _state(scene, 2, scene.hand_start))
    bus.serve(service.handle)
    _refused(bus, "order", "tick 2 out of order, expected 1")
    bus.send(keys.robot_state, _state(scene, 0, scene.hand_start, episode=scene.episode + 1))
    bus.serve(service.handle)
    _refused(bus, "order", f"but the learner is on episode {scene.episode}")
    bus.send(keys.robot_state, _state(scene, 0, scene.hand_start, attempt=1))
    bus.serve(service.handle)
    _refused(bus, "order", "(attempt 1)")
    assert len(bus.published_on(keys.robot_command)) == 2 and bus.refusals == {"order": 3}


def test_malformed_and_unknown_input_is_refused_and_the_learner_keeps_serving(taught):
    _, _, setup, messages = taught
    bus, service = _learner()
    keys = bus.keys
    answer = _ask(bus, service, keys.demo("demo-x"), b'{"id": "demo-x", "hand": 3}')
    assert isinstance(answer, ErrorMessage) and "DemonstrationMessage" in answer.problem and "hand" in answer.problem
    bus.send(keys.robot_state, b"{not json")
    bus.serve(service.handle)
    assert bus.refusals_published()[-1].key == keys.robot_state
    assert isinstance(_ask(bus, service, keys.prefix + "/learner/nothing"), ErrorMessage)
    _refused(bus, "unknown key", "no handler for")
    bus.send(keys.prefix + "/learner/nothing", b"{}")  # a sample nobody handles is dropped
    assert bus.serve(service.handle) == 1
    huge = _ask(bus, service, keys.demo("demo-y"), b" " * (16 * 1024 * 1024 + 1))
    assert isinstance(huge, ErrorMessage) and "above the limit" in huge.problem
    assert bus.refusals == {"invalid": 2, "unknown key": 1, "size": 1}
    assert [e.role for e in bus.refusals_published()] == ["learner"] * 4
    result = _teach(bus, service, setup, messages)  # and it still learns
    assert result.n_tasks == 2 and bus.status().errors == 4


def test_a_restarted_learner_takes_up_from_its_data_folder(taught, tmp_path):
    _, _, setup, messages = taught
    bus, service = _learner(tmp_path)
    result = _teach(bus, service, setup, messages)
    again_bus, again = _learner(tmp_path)
    again.restore()
    assert again.holdings() == service.holdings()
    assert again.learned == result
    assert _ask(again_bus, again, again_bus.keys.learner_setup, setup).detail == "held already"


def test_control_stops_the_learner_and_liveliness_goes_to_its_peers():
    bus, service = _learner()
    bus.alive("demonstrator")
    bus.gone("demonstrator")
    bus.send(bus.keys.control, b'{"command": "restart"}')  # not a valid stop
    bus.serve(service.handle)
    assert not service.stopped and "demonstrator" in service.peers.missing_since
    bus.send(bus.keys.control, Control(command="stop", reason="done"))
    bus.serve(service.handle)
    assert service.stopped


# --- the robot -----------------------------------------------------------------


def _robot(give_up: float = 5.0, grace: float = 30.0, resend: float = 0.5) -> tuple[LocalBus, RobotService]:
    bus = LocalBus("robot")
    return bus, RobotService(bus, Recorder("t", None), resend=resend, give_up=give_up, grace=grace)


def _setup(episode: int = 3, attempt: int = 0, n_ticks: int = 5) -> EpisodeSetup:
    return EpisodeSetup(episode=episode, attempt=attempt, hand_start=(0.0, -1.0), object_position=(0.5, 1.5),
                        n_ticks=n_ticks)


def _command(tick: int, displacement, episode: int = 3, attempt: int = 0) -> RobotCommand:
    return RobotCommand(episode=episode, attempt=attempt, tick=tick, displacement=tuple(displacement),
                        direction=(1.0, 0.0), amplitude=float(np.hypot(*displacement)))


def test_an_episode_setup_is_acknowledged_once_and_run_with_the_commands_that_come():
    bus, service = _robot()
    keys = bus.keys
    assert _ask(bus, service, keys.robot_setup(3), _setup()) == Ack(ok=True, id="3")
    assert _ask(bus, service, keys.robot_setup(3), _setup()) == Ack(ok=True, id="3")  # a resend
    assert len(service.pending) == 1
    steps = np.array([[0.01 * t, 0.02] for t in range(5)])
    for t, d in enumerate(steps):
        bus.send(keys.robot_command, _command(t, d))
    outcome = service.run_next()
    expected = np.vstack([[0.0, -1.0], np.array([0.0, -1.0]) + np.cumsum(steps, axis=0)])
    np.testing.assert_allclose(outcome.path, expected, atol=1e-12)
    assert (outcome.episode, outcome.ticks, outcome.ended_by) == (3, 5, "ticks")
    assert bus.published_on(keys.episode(3)) == [outcome]
    states = bus.published_on(keys.robot_state)
    assert [s.tick for s in states] == [0, 1, 2, 3, 4]
    np.testing.assert_allclose([s.hand for s in states], expected[:5], atol=1e-12)
    assert service.outcome_of(keys.episode(3)) == outcome and service.outcome_of(keys.episode(4)) is None
    assert not service.pending and bus.state == "idle"


def test_the_robot_asks_again_and_ends_the_episode_as_an_error_when_no_command_comes():
    bus, service = _robot(give_up=0.3, resend=0.1)
    _ask(bus, service, bus.keys.robot_setup(3), _setup())
    outcome = service.run_next()
    assert outcome.ended_by == "error" and "no command for tick 0 within 0.3 s" in outcome.detail
    assert outcome.ticks == 0
    assert len(bus.published_on(bus.keys.robot_state)) >= 2  # the state put again while it waited


def test_a_learner_gone_past_its_grace_ends_the_episode():
    bus, service = _robot(grace=0.1)
    _ask(bus, service, bus.keys.robot_setup(3), _setup())
    bus.alive("learner")
    bus.gone("learner")
    bus.serve(service.handle)
    time.sleep(0.15)
    outcome = service.run_next()
    assert outcome.ended_by == "error" and "the learner has been gone for 0.1 s" in outcome.detail


def test_a_later_attempt_of_the_episode_aborts_the_running_one():
    bus, service = _robot()
    keys = bus.keys
    _ask(bus, service, keys.robot_setup(3), _setup(attempt=0))
    bus.send(keys.robot_command, _command(0, (0.01, 0.0)))
    redo = bus.ask(keys.robot_setup(3), _setup(attempt=1))  # arrives while attempt 0 waits for tick 1
    aborted = service.run_next()
    assert redo.answer == Ack(ok=True, id="3")
    assert (aborted.attempt, aborted.ended_by, aborted.ticks) == (0, "aborted", 1)
    for t in range(5):
        bus.send(keys.robot_command, _command(t, (0.0, 0.01), attempt=1))
    outcome = service.run_next()
    assert (outcome.attempt, outcome.ended_by, outcome.ticks) == (1, "ticks", 5)
    np.testing.assert_allclose(outcome.path[-1], [0.0, -0.95], atol=1e-12)  # from the start again
    assert bus.published_on(keys.episode(3)) == [aborted, outcome]


def test_a_setup_superseded_before_it_runs_is_skipped():
    bus, service = _robot()
    _ask(bus, service, bus.keys.robot_setup(3), _setup(attempt=0))
    _ask(bus, service, bus.keys.robot_setup(3), _setup(attempt=1))
    assert service.run_next() is None and [s.attempt for s in service.pending] == [1]


def test_the_robot_refuses_what_is_not_its_own():
    bus, service = _robot()
    assert isinstance(_ask(bus, service, bus.keys.learner_setup, b"{}"), ErrorMessage)
    assert isinstance(_ask(bus, service, bus.keys.robot_setup(1), b'{"episode": -1}'), ErrorMessage)
    assert bus.refusals == {"unknown key": 1, "invalid": 1} and not service.pending


# --- the learner and the robot together ------------------------------------------


def test_the_learner_and_robot_services_reproduce_a_scene_as_the_in_process_roles_do(taught):
    """Both services' handlers in one process, passing states and commands over a hub: the same path."""
    lesson, scenes, setup, messages = taught
    hub = LocalHub()
    learner_bus, learner = _learner()
    robot_bus, robot = _robot()
    keys = learner_bus.keys
    hub.join(learner_bus, learner.handle, [keys.robot_state])
    hub.join(robot_bus, robot.handle, [keys.robot_command])
    _teach(learner_bus, learner, setup, messages)
    local = LocalLearner()
    local.learn(lesson)
    for scene in scenes:
        rule = IdealShape.in_scene(scene.task, scene.object_position).stop_rule()
        _ask(learner_bus, learner, keys.scene(scene.episode), scene_message(scene))
        _ask(robot_bus, robot, keys.robot_setup(scene.episode),
             episode_setup(scene, 0, rule, SCENARIO.reproduction_ticks))
        outcome = robot.run_next()
        local.select(scene)
        reproduction = LocalRobot(local).reproduce(scene, rule, SCENARIO.reproduction_ticks)
        assert isinstance(outcome, EpisodeOutcome) and outcome.ended_by == reproduction.ended_by
        assert np.array_equal(np.array(outcome.path), reproduction.path)
    assert learner_bus.errors == robot_bus.errors == 0
