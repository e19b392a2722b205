"""The closed loop's fast paths give what the plain ones give (issue 26).

The learner works out each control step ahead, for the state the robot
should reach (:meth:`imitlang.services.learner.LearnerService._prepare_next`);
the robot records each tick once the next state is sent; the recorder sends
the per-tick entities in batches; the compiled EM and GMR are loops over
scalars; the learner and the robot compile (or load) their compiled code on
a thread while they wait. Each is checked here against the result it must
not change.
"""

from __future__ import annotations

import collections
import os

import numpy as np
import pytest
from deployment import tiny_scenario

os.environ.setdefault("RERUN_ANALYTICS", "off")

from imitlang.evaluation.dataset import make_demonstrations, make_scenes  # noqa: E402
from imitlang.evaluation.oracle import OracleHearing  # noqa: E402
from imitlang.evaluation.roles import Lesson  # noqa: E402
from imitlang.io import recording  # noqa: E402
from imitlang.io.protocol import LearnRequest, RobotCommand, RobotState  # noqa: E402
from imitlang.io.recording import Recorder  # noqa: E402
from imitlang.learning import gmm, gmr, ilogmr  # noqa: E402
from imitlang.learning.gmm import fit_gmm  # noqa: E402
from imitlang.learning.gmr import regress  # noqa: E402
from imitlang.learning.multitask_learner import learner_config  # noqa: E402
from imitlang.learning.policy import causal_velocity  # noqa: E402
from imitlang.numerics.jit import Compiled  # noqa: E402
from imitlang.numerics.seeds import SeedStreams  # noqa: E402
from imitlang.services.learner import LearnerService  # noqa: E402
from imitlang.services.local_bus import LocalBus  # noqa: E402
from imitlang.services.remote_roles import lesson_messages, scene_message  # noqa: E402
from imitlang.services.robot import RobotService  # noqa: E402
from imitlang.services.store import TeachingStore  # noqa: E402
from imitlang.world import control, shapes  # noqa: E402
from imitlang.world.simulated_robot import SimulatedRobot  # noqa: E402

SCENARIO = tiny_scenario()
HEARING = OracleHearing(SCENARIO.trigger_words)


@pytest.fixture(scope="module")
def taught():
    """A learner service taught the tiny scenario's seed 0 over the in-process bus, and its scenes."""
    streams = SeedStreams.from_seed(0)
    demos, _ = make_demonstrations(SCENARIO, HEARING, streams)
    scenes = make_scenes(SCENARIO, HEARING, streams)
    setup, _, messages = lesson_messages(Lesson(0, learner_config("default"), demos, None, len(scenes)), HEARING)
    return setup, messages, scenes


def _taught_learner(setup, messages) -> tuple[LocalBus, LearnerService]:
    bus = LocalBus("learner")
    service = LearnerService(bus, Recorder("t", None), TeachingStore(None), grace=30.0)
    for key, message in [(bus.keys.learner_setup, setup), *((bus.keys.demo(m.id), m) for m in messages),
                         (bus.keys.learner_learn, LearnRequest(demonstration_ids=[m.id for m in messages]))]:
        bus.ask(key, message)
        bus.serve(service.handle)
    return bus, service


def _state(episode: int, tick: int, hand, velocity, object_position) -> RobotState:
    return RobotState(episode=episode, tick=tick, step=tick, hand=list(hand), velocity=list(velocity),
                      object_position=list(object_position))


# --- the learner's step worked out ahead -------------------------------------------------------------


def test_a_step_worked_out_ahead_is_sent_only_for_the_state_it_was_worked_out_for(taught):
    """The robot follows the commands, except at two ticks, where its hand is pushed aside: every command,
    whether worked out ahead or when its state came, is the one the episode's own policy gives for that state,
    and the policy's draws are where they would be."""
    setup, messages, scenes = taught
    bus, service = _taught_learner(setup, messages)
    scene = scenes[0]
    bus.ask(bus.keys.scene(scene.episode), scene_message(scene))
    bus.serve(service.handle)
    reference = service.learner.policy(service.selection.task, scene.episode)  # the same draws, from the start
    used = collections.Counter()
    taken = service._prepared_step

    def counted(state, key):
        prediction = taken(state, key)
        used["ahead" if prediction is not None else "when it came"] += 1
        return prediction

    service._prepared_step = counted
    robot = SimulatedRobot(scene.hand_start, scene.object_position)
    for tick in range(30):
        hand, velocity = robot.hand.copy(), robot.velocity
        bus.send(bus.keys.robot_state, _state(scene.episode, tick, hand, velocity, scene.object_position))
        bus.serve(service.handle)
        command = bus.published_on(bus.keys.robot_command)[-1]
        expected = reference.step(hand, velocity, np.asarray(scene.object_position))
        assert command.tick == tick and np.array_equal(command.displacement, expected.displacement)
        assert list(command.direction) == expected.direction.tolist() and command.amplitude == expected.amplitude
        pushed = np.array([0.01, -0.02]) if tick in (7, 8) else np.zeros(2)
        robot.apply(np.array(command.displacement) + pushed)
    assert service.policy.rng.bit_generator.state == reference.rng.bit_generator.state
    assert used == {"ahead": 27, "when it came": 3}  # tick 0, and the two ticks after a push
    assert bus.errors == 0


def test_a_step_worked_out_ahead_for_another_episode_or_tick_is_not_sent(taught):
    setup, messages, scenes = taught
    bus, service = _taught_learner(setup, messages)
    scene = scenes[0]
    bus.ask(bus.keys.scene(scene.episode), scene_message(scene))
    bus.serve(service.handle)
    bus.send(bus.keys.robot_state, _state(scene.episode, 0, scene.hand_start, [0.0, 0.0], scene.object_position))
    bus.serve(service.handle)
    prepared = service.prepared
    assert prepared is not None and prepared.tick == 1
    first = bus.published_on(bus.keys.robot_command)[0]
    hand = np.asarray(scene.hand_start) + np.array(first.displacement)
    velocity = causal_velocity(np.array([scene.hand_start, hand]))
    assert service._prepared_step(_state(scene.episode, 2, hand, velocity, scene.object_position),
                                  prepared.state) is None  # another tick
    service.prepared = prepared
    assert service._prepared_step(_state(scene.episode + 1, 1, hand, velocity, scene.object_position),
                                  prepared.state) is None  # another episode
    service.prepared = prepared
    state = _state(scene.episode, 1, hand, velocity, scene.object_position)
    assert service._prepared_step(state, prepared.state) is prepared.prediction
    assert service.prepared is None  # used once


# --- the robot records each tick after sending the next state -------------------------------------------


class _Ticks:
    """A recorder that keeps the robot's ticks as they are recorded."""

    enabled = True

    def __init__(self) -> None:
        self.ticks: list[tuple] = []
        self.ends: list[tuple] = []

    def robot_tick(self, episode, tick, step, path, object_position) -> None:
        self.ticks.append((episode, tick, step, np.array(path), list(object_position)))

    def episode_end(self, episode, tick, step, path) -> None:
        self.ends.append((episode, tick, step, np.array(path)))


@pytest.mark.parametrize("commands", [12, 5])
def test_the_robot_records_every_tick_it_made_with_its_path_and_step(commands):
    """An episode of 12 ticks given every command, and one whose commands stop after 5 (an error): each tick
    made is recorded once, with the path after it and its step on the reproduction timeline."""
    from imitlang.io.protocol import EpisodeSetup

    bus = LocalBus("robot")
    ticks = _Ticks()
    service = RobotService(bus, ticks, resend=0.01, give_up=0.05, grace=30.0)
    service.step = 40  # episodes before this one
    setup = EpisodeSetup(episode=3, hand_start=[0.1, 0.2], object_position=[0.5, 0.5], n_ticks=12)
    rng = np.random.default_rng(0)
    displacements = rng.normal(size=(12, 2)) * 0.01
    for tick in range(commands):
        bus.send(bus.keys.robot_command, RobotCommand(episode=3, tick=tick, displacement=displacements[tick].tolist(),
                                                      direction=[1.0, 0.0], amplitude=0.01))
    outcome = service.run_episode(setup)
    path = np.array(outcome.path)
    assert outcome.ticks == commands and len(ticks.ticks) == commands
    for tick, (episode, recorded_tick, step, recorded_path, object_position) in enumerate(ticks.ticks):
        assert (episode, recorded_tick, step, object_position) == (3, tick, 40 + tick, [0.5, 0.5])
        assert np.array_equal(recorded_path, path[:tick + 2])
    assert [end[:3] for end in ticks.ends] == [(3, commands, 40 + commands)]
    assert service.step == 40 + commands + 1


def test_the_simulated_robot_keeps_its_path_past_its_first_rows():
    """More ticks than the robot's first rows hold: the same path and velocities as positions in a list."""
    robot = SimulatedRobot([0.0, 0.0], [1.0, 1.0])
    rng = np.random.default_rng(2)
    positions = [np.zeros(2)]
    for d in rng.normal(size=(1300, 2)) * 0.05:
        robot.apply(d)
        norm = np.hypot(*d)
        positions.append(positions[-1] + (d * (robot.max_step / norm) if norm > robot.max_step else d))
        assert np.array_equal(robot.velocity, causal_velocity(np.array(positions[-4:])))
    assert np.array_equal(robot.path, np.array(positions)) and np.array_equal(robot.hand, positions[-1])


# --- the recorder's batches --------------------------------------------------------------------------


def _rows(path) -> dict:
    """Every row of every entity of a recording, less row ids and log times: what it holds, however chunked."""
    from rerun.chunk import RrdReader

    rows = collections.defaultdict(list)
    for chunk in RrdReader(str(path)).stream():
        if chunk.entity_path.startswith("/__properties"):
            continue
        batch = chunk.to_record_batch()
        kept = [j for j, name in enumerate(batch.schema.names) if "RowId" not in name and name != "log_time"]
        names = [batch.schema.names[j] for j in kept]
        columns = [batch.column(j).to_pylist() for j in kept]
        for i in range(batch.num_rows):
            rows[chunk.entity_path].append(repr(sorted((n, c[i]) for n, c in zip(names, columns)
                                                       if c[i] is not None)))
    return {entity: sorted(values) for entity, values in rows.items()}


def _record_episodes(path) -> None:
    rng = np.random.default_rng(4)
    recorder, step = Recorder("batches", path), 0
    for episode, ticks in enumerate((230, 17)):
        hand = np.cumsum(rng.normal(size=(ticks + 1, 2)) * 0.01, axis=0)
        for tick in range(ticks):
            recorder.prediction(episode, tick, step + tick, hand[tick], np.array([0.6, 0.8]), 0.01,
                                rng.normal(size=(30, 2)))
            recorder.robot_tick(episode, tick, step + tick, hand[:tick + 2], [0.5, 0.5])
        recorder.episode_end(episode, ticks, step + ticks, hand)
        step += ticks + 1
    recorder.close()


def test_ticks_sent_in_batches_are_the_rows_of_ticks_sent_one_by_one(tmp_path, monkeypatch):
    _record_episodes(tmp_path / "batched.rrd")
    monkeypatch.setattr(recording, "TICKS_PER_BATCH", 1)
    _record_episodes(tmp_path / "one_by_one.rrd")
    batched, one_by_one = _rows(tmp_path / "batched.rrd"), _rows(tmp_path / "one_by_one.rrd")
    assert batched == one_by_one
    assert len(batched["/reproduction/neighbours"]) == 247 and len(batched["/reproduction/path"]) == 58 + 5 + 2


# --- compiled code, and its warm-up -------------------------------------------------------------------


def _signatures(*modules) -> dict:
    """The signatures each compiled function of ``modules`` is compiled (or loaded) for in this process; one
    called only from compiled code may have none (it is in its caller's machine code)."""
    def dispatcher(f):  # a Compiled not called yet, or the numba dispatcher that took its place once it was
        return f.dispatcher if isinstance(f, Compiled) else f if hasattr(f, "signatures") else None

    return {(m.__name__, name): list(dispatcher(f).signatures) for m in modules for name, f in vars(m).items()
            if dispatcher(f) is not None}


def test_the_learning_warm_up_compiles_what_a_control_step_runs(taught):
    """After ilogmr.warm_up, a control step compiles nothing more (each compiled function of EM and GMR keeps
    the one signature the warm-up gave it), and steps as it did before the warm-up."""
    setup, messages, scenes = taught
    _, service = _taught_learner(setup, messages)
    policy = service.learner.policy(0, 0)
    state = policy.hand[3], np.zeros(2), np.asarray(scenes[0].object_position)
    before = policy.step(*state)
    ilogmr.warm_up()
    warmed = _signatures(gmm, gmr)
    assert all(len(s) <= 1 for s in warmed.values())
    assert all(len(warmed[m.__name__, f]) == 1 for m, f in [(gmm, "_ridge"), (gmm, "_kmeans_plusplus"),
                                                            (gmm, "_em_compiled"), (gmr, "_regress_one")])
    after = service.learner.policy(0, 0).step(*state)
    assert _signatures(gmm, gmr) == warmed
    assert np.array_equal(before.direction, after.direction) and before.amplitude == after.amplitude
    assert np.array_equal(before.neighbours, after.neighbours)


def test_the_stop_rules_warm_up_compiles_what_an_episode_runs():
    control.warm_up()
    warmed = _signatures(shapes)
    assert [len(s) for s in warmed.values()] == [1]
    rule = control.StopRule(shapes.outline("square", 0.3, [0.0, 0.0]), np.zeros(2), 0.3, check_every=5)
    episode = control.Episode(SimulatedRobot([0.3, 0.0], [0.0, 0.0]), 40, rule)
    while not episode.over:
        episode.advance([0.0, 0.02])
    assert _signatures(shapes) == warmed


@pytest.mark.parametrize("kind", ["random", "duplicated", "all the same", "pixel grid"])
def test_the_compiled_fit_and_regression_are_those_of_numpy(kind):
    """The compiled EM (from the same k-means++ start) and GMR against the numpy code, on local data sets of
    30 samples in 7 and 9 dimensions: the same mixture and estimate, to rounding."""
    rng = np.random.default_rng(["random", "duplicated", "all the same", "pixel grid"].index(kind))
    for d in (7, 9):
        x = rng.normal(size=(30, d)) * rng.uniform(0.01, 3.0, size=d)
        if kind == "duplicated":
            x = x[rng.integers(8, size=30)]
        elif kind == "all the same":
            x = np.repeat(x[:1], 30, axis=0)
        elif kind == "pixel grid":
            x = np.round(x * 20) / 20
        compiled = fit_gmm(x, 2, np.random.default_rng(5))
        plain = fit_gmm(x, 2, np.random.default_rng(5), compiled=False)
        # the two draw the same start only where rng.choice and the compiled search agree, which they do
        assert np.allclose(compiled.priors, plain.priors, atol=1e-9)
        assert np.allclose(compiled.means, plain.means, atol=1e-9)
        assert np.allclose(compiled.covariances, plain.covariances, atol=1e-9)
        xq = x[3, : d - 3] + 0.01
        assert np.allclose(regress(compiled, xq, d - 3), regress(compiled, xq, d - 3, compiled=False), atol=1e-9)


def test_the_recording_warm_up_logs_nothing(tmp_path):
    recorder = Recorder("warm", tmp_path / "warm.rrd")
    recording.warm_up()
    recorder.close()
    assert _rows(tmp_path / "warm.rrd") == {}
