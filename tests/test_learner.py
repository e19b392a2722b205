"""The learner and what feeds it: seeds, the simulated data, the oracle hearing, the robot, ILO-GMR."""

import dataclasses

import numpy as np
import pytest

from imitlang.evaluation.dataset import Scene, demonstration_plan, make_demonstrations, make_scenes
from imitlang.evaluation.oracle import OracleHearing
from imitlang.evaluation.sweep import Run
from imitlang.learning.demonstration import Demonstration, context_vector
from imitlang.learning.framing import FRAMINGS
from imitlang.learning.grouping import GroupingResult
from imitlang.learning.ilogmr import ILOGMR, LocalPrediction
from imitlang.learning.multitask_learner import Learner, learner_config
from imitlang.learning.policy import VELOCITY_WINDOW
from imitlang.numerics.seeds import SeedStreams
from imitlang.world.hand_paths import demonstrate, object_for_task, sample_region
from imitlang.world.scenario import load_scenario
from imitlang.world.simulated_robot import SimulatedRobot

PAPER = load_scenario("paper2010")
TASKS = {t.name: t for t in PAPER.tasks}
# Two clearly different tasks: a word-triggered circle around the object (object region high up)
# and a circle fixed on the table with no word (object region low right).
SMALL = PAPER.model_copy(update={
    "tasks": [TASKS["a"].model_copy(update={"demonstrations": 3}),
              TASKS["e"].model_copy(update={"demonstrations": 2})],
    "reproduction_scenes_per_task": 2,
})
STREAM_NAMES = ["demonstrations", "speech", "learner", "scenes", "prototypes"]


def _inside(point, region) -> bool:
    return region.x[0] <= point[0] <= region.x[1] and region.y[0] <= point[1] <= region.y[1]


def _demos_of(task, n, rng, hearing=None):
    """``n`` demonstrations of ``task``, as the dataset makes them, with oracle speech vectors."""
    hearing = hearing or OracleHearing(["flower"])
    demos = []
    for i in range(n):
        obj = object_for_task(task, rng)
        start = sample_region(PAPER.hand_start, rng)
        positions = demonstrate(task, start, obj, PAPER.noise, rng)
        demos.append(Demonstration(positions, obj, hearing.hear(task.trigger_word, rng)[1], id=f"{task.name}{i}"))
    return demos


# --- SeedStreams -----------------------------------------------------------


def test_seed_streams_same_seed_same_draws():
    one, two = SeedStreams.from_seed(5), SeedStreams.from_seed(5)
    for name in STREAM_NAMES:
        np.testing.assert_array_equal(getattr(one, name).random(8), getattr(two, name).random(8))


def test_seed_streams_differ_between_streams_and_seeds():
    streams = SeedStreams.from_seed(5)
    draws = [getattr(streams, name).random(8) for name in STREAM_NAMES]
    for i in range(len(draws)):
        for j in range(i + 1, len(draws)):
            assert not np.allclose(draws[i], draws[j])
    other = SeedStreams.from_seed(6)
    assert not np.allclose(other.demonstrations.random(8), SeedStreams.from_seed(5).demonstrations.random(8))


def test_seed_streams_drawing_from_one_leaves_the_others_unchanged():
    fresh = SeedStreams.from_seed(2)
    used = SeedStreams.from_seed(2)
    used.learner.random(1000)
    used.speech.normal(size=50)
    np.testing.assert_array_equal(used.demonstrations.random(8), fresh.demonstrations.random(8))
    np.testing.assert_array_equal(used.scenes.random(8), fresh.scenes.random(8))


# --- OracleHearing ---------------------------------------------------------


def test_oracle_vector_of_a_trigger_word():
    hearing = OracleHearing(["flower", "triangle", "point"])
    assert hearing.n_speech == 3
    rng = np.random.default_rng(0)
    for _ in range(5):
        sound, v = hearing.hear("triangle", rng)
        assert sound is None
        assert v.shape == (3,)
        assert np.argmax(v) == 1
        assert v[1] > 0.6 and np.all(v[[0, 2]] < 0.45)


def test_oracle_noiseless_vectors_are_exact():
    hearing = OracleHearing(["flower", "point"], noise=0.0)
    np.testing.assert_allclose(hearing.hear("point", np.random.default_rng(0))[1], [0.2, 0.9])


def test_oracle_other_word_is_uniform_and_unknown_word_raises():
    hearing = OracleHearing(["flower", "point"])
    rng = np.random.default_rng(1)
    others = hearing.hear_demonstrations([None] * 50, rng)
    assert others.shape == (50, 2)
    assert np.all((others >= 0.1) & (others <= 0.6))
    with pytest.raises(ValueError):
        hearing.hear("tulip", rng)
    with pytest.raises(ValueError):
        hearing.hear_demonstrations(["flower", "tulip"], rng)


def test_oracle_hear_demonstrations_one_row_per_word():
    hearing = OracleHearing(["flower", "point"])
    v = hearing.hear_demonstrations(["point", None, "flower", "point"], np.random.default_rng(2))
    assert v.shape == (4, 2)
    assert np.argmax(v[0]) == 1 and np.argmax(v[2]) == 0 and np.argmax(v[3]) == 1


def test_oracle_without_trigger_words_has_one_dimension():
    hearing = OracleHearing([])
    assert hearing.n_speech == 1
    assert hearing.hear(None, np.random.default_rng(0))[1].shape == (1,)


def test_oracle_sends_nothing_but_vectors_and_says_it_is_an_ablation():
    hearing = OracleHearing(["flower"], noise=0.07)
    assert hearing.environment_sounds == []
    assert hearing.demonstration_sounds is None
    assert hearing.encoder_settings is None
    d = hearing.description()
    assert d["kind"] == "oracle" and d["ablation"] is True and d["noise"] == 0.07


# --- dataset ---------------------------------------------------------------


def test_demonstration_plan_is_a_permutation_of_the_task_counts():
    plan = demonstration_plan(PAPER, np.random.default_rng(0))
    assert len(plan) == 20
    assert sorted(t.name for t in plan) == sorted("abcde" * 4)
    other = demonstration_plan(PAPER, np.random.default_rng(1))
    assert [t.name for t in plan] != [t.name for t in other]


def test_make_demonstrations_on_a_small_scenario():
    hearing = OracleHearing(SMALL.trigger_words)
    demos, plan = make_demonstrations(SMALL, hearing, SeedStreams.from_seed(0))
    assert len(demos) == len(plan) == 5
    assert [d.id for d in demos] == [f"demo-{i:03d}" for i in range(5)]
    assert sorted(t.name for t in plan) == ["a", "a", "a", "e", "e"]
    for d, task in zip(demos, plan):
        assert d.speech.shape == (hearing.n_speech,)
        assert _inside(d.object_position, task.object_region)
        # The demonstration starts where the hand rests (up to the mouse's pixel grid).
        assert _inside(d.positions[0], SMALL.hand_start.model_copy(
            update={"x": (-0.26, 0.26), "y": (-1.51, -1.24)}))
        # The word is heard with every demonstration of the triggered task.
        assert (d.speech[0] > 0.7) == (task.trigger_word == "flower")


def test_make_demonstrations_is_repeatable_per_seed():
    hearing = OracleHearing(SMALL.trigger_words)
    one, plan_one = make_demonstrations(SMALL, hearing, SeedStreams.from_seed(3))
    two, plan_two = make_demonstrations(SMALL, hearing, SeedStreams.from_seed(3))
    assert [t.name for t in plan_one] == [t.name for t in plan_two]
    for a, b in zip(one, two):
        np.testing.assert_array_equal(a.positions, b.positions)
        np.testing.assert_array_equal(a.speech, b.speech)
    other, _ = make_demonstrations(SMALL, hearing, SeedStreams.from_seed(4))
    assert not np.array_equal(other[0].positions[:10], one[0].positions[:10])


def test_make_scenes_per_task_in_task_order():
    hearing = OracleHearing(SMALL.trigger_words)
    streams = SeedStreams.from_seed(0)
    make_demonstrations(SMALL, hearing, streams)
    scenes = make_scenes(SMALL, hearing, streams)
    assert len(scenes) == 4
    assert all(isinstance(s, Scene) for s in scenes)
    assert [s.task.name for s in scenes] == ["a", "a", "e", "e"]
    assert [s.episode for s in scenes] == [0, 1, 2, 3]
    for s in scenes:
        assert s.sound is None
        assert _inside(s.hand_start, SMALL.hand_start)
        assert _inside(s.object_position, s.task.object_region)
        np.testing.assert_array_equal(s.context, context_vector(s.hand_start, s.object_position, s.speech))
        assert s.context.shape == (4 + hearing.n_speech,)
        assert (s.speech[0] > 0.7) == (s.task.name == "a")


def test_make_scenes_does_not_depend_on_the_demonstrations_drawn():
    hearing = OracleHearing(SMALL.trigger_words)
    with_demos = SeedStreams.from_seed(1)
    make_demonstrations(SMALL, hearing, with_demos)
    a = make_scenes(SMALL, hearing, with_demos)
    b = make_scenes(SMALL, hearing, SeedStreams.from_seed(1))
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x.hand_start, y.hand_start)
        np.testing.assert_array_equal(x.object_position, y.object_position)


def test_make_scenes_none_per_task():
    scenario = SMALL.model_copy(update={"reproduction_scenes_per_task": 0})
    assert make_scenes(scenario, OracleHearing(scenario.trigger_words), SeedStreams.from_seed(0)) == []


# --- SimulatedRobot --------------------------------------------------------


def test_robot_applies_short_commands_as_they_are():
    robot = SimulatedRobot([0.0, 0.0], [1.0, 1.0])
    np.testing.assert_allclose(robot.apply([0.05, -0.02]), [0.05, -0.02])
    np.testing.assert_allclose(robot.hand, [0.05, -0.02])
    np.testing.assert_allclose(robot.path, [[0.0, 0.0], [0.05, -0.02]])
    np.testing.assert_allclose(robot.object_position, [1.0, 1.0])


def test_robot_clips_long_commands_to_max_step_keeping_the_direction():
    robot = SimulatedRobot([1.0, 1.0], [0.0, 0.0], max_step=0.1)
    robot.apply([3.0, 4.0])
    np.testing.assert_allclose(robot.hand, [1.06, 1.08])
    assert np.hypot(*(robot.hand - [1.0, 1.0])) == pytest.approx(0.1)


@pytest.mark.parametrize("command", [[np.nan, 0.0], [0.0, np.inf], [0.1, 0.1, 0.1], [0.1], [[0.1, 0.1]]])
def test_robot_refuses_bad_commands(command):
    robot = SimulatedRobot([0.0, 0.0], [1.0, 1.0])
    with pytest.raises(ValueError):
        robot.apply(command)
    assert len(robot.path) == 1


def test_robot_velocity_is_the_mean_of_the_last_displacements():
    robot = SimulatedRobot([0.0, 0.0], [1.0, 1.0])
    np.testing.assert_allclose(robot.velocity, [0.0, 0.0])
    steps = [[0.1, 0.0], [0.0, 0.1], [0.04, 0.04], [-0.1, 0.02], [0.03, -0.06]]
    for i, step in enumerate(steps, start=1):
        robot.apply(step)
        recent = np.array(steps[max(0, i - VELOCITY_WINDOW):i])
        np.testing.assert_allclose(robot.velocity, recent.mean(axis=0), atol=1e-12)


def test_robot_does_not_share_its_start_arrays():
    start, obj = np.array([0.0, 0.0]), np.array([1.0, 1.0])
    robot = SimulatedRobot(start, obj)
    start[:] = 5.0
    obj[:] = 5.0
    np.testing.assert_allclose(robot.path[0], [0.0, 0.0])
    np.testing.assert_allclose(robot.object_position, [1.0, 1.0])


# --- ILOGMR ----------------------------------------------------------------


def test_ilogmr_step_on_a_circle_task():
    demos = _demos_of(TASKS["e"], 3, np.random.default_rng(0))
    policy = ILOGMR(demos, FRAMINGS[0], 5.0, np.random.default_rng(1), n_neighbours=30)
    assert policy.inputs.shape == (sum(d.n_samples for d in demos), 4)
    assert policy.outputs.shape == (len(policy.inputs), 3)
    d = demos[1]
    for i in (len(d.hand) // 2, 3 * len(d.hand) // 4):
        prediction = policy.step(d.hand[i], d.velocity[i], d.object_position)
        assert isinstance(prediction, LocalPrediction)
        assert np.hypot(*prediction.direction) == pytest.approx(1.0)
        assert len(prediction.neighbours) == 30 == len(set(prediction.neighbours.tolist()))
        local = policy.outputs[prediction.neighbours, 2]
        assert local.min() <= prediction.amplitude <= local.max()
        np.testing.assert_allclose(prediction.displacement, prediction.amplitude * prediction.direction)
        # On the circle (centre 0, ccw) the policy goes on round it counter-clockwise.
        tangent = np.array([-d.hand[i][1], d.hand[i][0]]) / np.hypot(*d.hand[i])
        assert prediction.direction @ tangent > 0.8


def test_ilogmr_neighbours_are_the_nearest_samples_in_the_task_space():
    demos = _demos_of(TASKS["e"], 2, np.random.default_rng(2))
    policy = ILOGMR(demos, FRAMINGS[0], 5.0, np.random.default_rng(0), n_neighbours=10)
    hand, velocity = np.array([0.5, 0.1]), np.array([0.0, 0.03])
    prediction = policy.step(hand, velocity, demos[0].object_position)
    distance = np.linalg.norm(policy.inputs - policy.query(hand, velocity, demos[0].object_position), axis=1)
    others = np.setdiff1d(np.arange(len(distance)), prediction.neighbours)
    assert distance[prediction.neighbours].max() <= distance[others].min()


def test_ilogmr_at_rest_far_from_the_data_keeps_amplitude_in_range():
    demos = _demos_of(TASKS["e"], 2, np.random.default_rng(3))
    policy = ILOGMR(demos, FRAMINGS[0], 5.0, np.random.default_rng(0))
    prediction = policy.step(np.array([3.0, -3.0]), np.zeros(2), demos[0].object_position)
    local = policy.outputs[prediction.neighbours, 2]
    assert local.min() <= prediction.amplitude <= local.max()
    assert np.hypot(*prediction.direction) == pytest.approx(1.0)


def test_ilogmr_object_framing_places_samples_at_the_scenes_object():
    demos = _demos_of(TASKS["a"], 2, np.random.default_rng(4))
    policy = ILOGMR(demos, FRAMINGS[1], 5.0, np.random.default_rng(0))
    indices = np.array([0, demos[0].n_samples + 5])
    obj = np.array([0.3, 1.7])
    expected = np.array([demos[0].hand[0] - demos[0].object_position + obj,
                         demos[1].hand[5] - demos[1].object_position + obj])
    np.testing.assert_allclose(policy.in_scene(indices, obj), expected)


def test_ilogmr_refuses_no_data_and_a_non_finite_state():
    with pytest.raises(ValueError):
        ILOGMR([], FRAMINGS[0], 5.0, np.random.default_rng(0))
    demos = _demos_of(TASKS["e"], 1, np.random.default_rng(5))
    policy = ILOGMR(demos, FRAMINGS[0], 5.0, np.random.default_rng(0), n_neighbours=10_000)
    assert policy.n_neighbours == demos[0].n_samples
    with pytest.raises(ValueError):
        policy.step(np.array([np.nan, 0.0]), np.zeros(2), demos[0].object_position)


# --- Learner ---------------------------------------------------------------


def _two_task_learner(seed: int) -> tuple[Learner, list[str]]:
    rng = np.random.default_rng(seed)
    demos = _demos_of(TASKS["a"], 3, rng) + _demos_of(TASKS["e"], 3, rng)
    order = rng.permutation(len(demos))
    learner = Learner(learner_config("default"), np.random.default_rng(seed + 100))
    for i in order:
        learner.add_demonstration(demos[i])
    return learner, [demos[i].id[0] for i in order]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_learner_finds_two_tasks_selects_and_reproduces(seed):
    learner, truth = _two_task_learner(seed)
    assert learner.n_speech == 1
    result = learner.learn()
    assert result.n_tasks == 2 == len(learner.tasks)
    # The found grouping is the true one: one found task per true task.
    found = {name: {int(f) for f, t in zip(result.labels, truth) if t == name} for name in ("a", "e")}
    assert len(found["a"]) == len(found["e"]) == 1 and found["a"] != found["e"]
    task_of = {truth[int(t.members[0])]: t for t in learner.tasks}
    assert set(task_of) == {"a", "e"}
    assert task_of["a"].framing.name == "object"
    assert task_of["e"].framing.name == "absolute"
    for t in learner.tasks:
        assert [truth[i] for i in t.members] == [truth[int(t.members[0])]] * 3

    rng = np.random.default_rng(seed + 50)
    hearing = OracleHearing(["flower"])
    for name in ("a", "e"):
        task = TASKS[name]
        context = context_vector(sample_region(PAPER.hand_start, rng), object_for_task(task, rng),
                                 hearing.hear(task.trigger_word, rng)[1])
        selection = learner.select(context)
        assert selection.task == task_of[name].index
        assert selection.framing == task_of[name].framing
        assert selection.log_scores.shape == (2,)
        assert int(np.argmax(selection.log_scores)) == selection.task

    policy = learner.policy(task_of["e"].index)
    assert isinstance(policy, ILOGMR)
    assert policy.framing.name == "absolute"
    assert len(policy.inputs) == sum(learner.demonstrations[i].n_samples for i in task_of["e"].members)


def test_learner_refuses_a_speech_vector_of_another_length():
    learner = Learner(learner_config("default"), np.random.default_rng(0))
    assert learner.n_speech == 0
    first = _demos_of(TASKS["e"], 1, np.random.default_rng(0))[0]
    learner.add_demonstration(first)
    longer = Demonstration(first.positions, first.object_position, np.array([0.3, 0.4]), id="longer")
    with pytest.raises(ValueError):
        learner.add_demonstration(longer)
    assert len(learner.demonstrations) == 1
    assert learner.n_speech == 1


def test_learner_before_learning():
    learner = Learner(learner_config("default"), np.random.default_rng(0))
    with pytest.raises(RuntimeError):
        learner.select(np.zeros(5))
    with pytest.raises(ValueError):
        learner.learn()  # no demonstrations to group
    learner.add_demonstration(_demos_of(TASKS["e"], 1, np.random.default_rng(0))[0])
    with pytest.raises(ValueError):
        learner.learn()  # a single demonstration is no grouping
    with pytest.raises(RuntimeError, match="not grouped"):
        learner.policy(0)


def _true_grouper(labels):
    """The learner's ``grouper`` for a grouping given: one-hot memberships (the framings and differences unused)."""
    def grouper(demonstrations, config, rng):
        k = int(labels.max()) + 1
        return GroupingResult(np.eye(k)[labels], np.arange(k), labels, np.zeros(k, dtype=int),
                              np.zeros((len(labels), len(labels), len(config.framings))), [])
    return grouper


def _speech_verdicts_wrong(config, sets):
    """Wrong verdicts "speech triggers this task" of a learner given the true grouping of each random task set."""
    wrong = {"word": 0, "scene": 0}
    for n_tasks, seed in sets:
        scenario = Run(n_tasks, 4, 1.0, "default", "oracle", seed).scenario()
        demos, plan = make_demonstrations(scenario, OracleHearing(scenario.trigger_words), SeedStreams.from_seed(seed))
        labels = np.array([scenario.tasks.index(t) for t in plan])
        learner = Learner(config, np.random.default_rng(seed))
        for demo in demos:
            learner.add_demonstration(demo)
        learner.learn(grouper=_true_grouper(labels))
        for found in learner.tasks:
            task = scenario.tasks[int(labels[found.members[0]])]
            assert 0.0 <= found.speech_relevance <= 1.0
            if found.speech_triggers != (task.trigger_word is not None):
                wrong["word" if task.trigger_word else "scene"] += 1
    return wrong


def test_the_evidence_verdicts_do_not_take_a_task_beside_word_tasks_for_a_word_task():
    """Random task sets (3 and 5 tasks, 4 demonstrations, seeds 0-9), the true grouping given: where the object
    or the hand triggers a task, another task's word heard in its scene switches its selection, and the switch
    fraction judges speech to trigger it; the verdicts from the evidence that the task shares its scene with a
    task it is told from by what is heard do not."""
    sets = [(n_tasks, seed) for n_tasks in (3, 5) for seed in range(10)]
    def wrong(verdict):
        return _speech_verdicts_wrong(dataclasses.replace(learner_config("default"), speech_verdict=verdict), sets)

    switch, scene, sounds = wrong("switch"), wrong("scene"), wrong("scene-sounds")
    assert switch["scene"] >= 2, switch  # measured 3 (3 tasks seed 0, 5 tasks seed 1 twice)
    assert scene["scene"] == 0 and sounds["scene"] == 0, (scene, sounds)
    # the scene term alone misses word tasks whose four scenes differ by chance (measured 4: two 3-task sets,
    # each with two word tasks); the sounds term finds them with the oracle's sounds (docs/algorithm.md)
    assert scene["word"] <= 6 and sounds["word"] == 0, (scene, sounds)


def test_learner_config_refuses_an_unknown_speech_verdict():
    with pytest.raises(ValueError, match="speech_verdict must be one of switch, scene, scene-sounds"):
        dataclasses.replace(learner_config("default"), speech_verdict="switched")
    assert learner_config("paper").speech_verdict == "switch"
    assert learner_config("default").speech_verdict == "switch"


def test_learner_config_names():
    assert learner_config("paper").name == "paper"
    assert learner_config("default").regions == "shared"
    with pytest.raises(ValueError):
        learner_config("best")
