"""The task-sound channel: each sound's similarity to every found task's own demonstration sounds."""

import dataclasses

import numpy as np
import pytest

from imitlang.evaluation.dataset import make_demonstrations, make_scenes
from imitlang.evaluation.experiment import run_seed
from imitlang.evaluation.oracle import OracleHearing
from imitlang.evaluation.setup import make_hearing
from imitlang.learning.multitask_learner import Learner, LearnerConfig, learner_config
from imitlang.learning.task_sounds import TASK_SOUND_FLOOR, task_sound_vectors
from imitlang.numerics.seeds import SeedStreams
from imitlang.world.scenario import load_scenario

#: The default with the candidate on.
WITH_TASK_SOUNDS = dataclasses.replace(learner_config("default"), task_sounds=True)


def test_a_sound_is_most_like_the_task_whose_nearest_member_is_nearest():
    labels = np.array([0, 0, 1, 1, 2])
    d = np.array([[5.0, 0.5, 3.0, 9.0, 4.0],   # nearest member of task 0 (0.5)
                  [9.0, 9.0, 8.0, 1.0, 7.0]])  # of task 1
    v = task_sound_vectors(d, labels, 3)
    assert v.shape == (2, 3)
    assert np.argmax(v, axis=1).tolist() == [0, 1]
    np.testing.assert_allclose(v.sum(axis=1), 1.0, atol=1e-5)
    # the minimum over a task's members decides, not their mean: task 0's far member does not count
    np.testing.assert_allclose(v[0], np.exp([-0.5, -3.0, -4.0]) / np.exp([-0.5, -3.0, -4.0]).sum(), rtol=1e-9)


def test_a_demonstrations_own_sound_is_left_out():
    labels = np.array([0, 0, 1])
    d = np.array([[0.0, 4.0, 1.0], [4.0, 0.0, 6.0], [1.0, 6.0, 0.0]])
    v = task_sound_vectors(d, labels, 2, leave_own=True)
    # sound 0 is nearer task 1's member (1.0) than its own task's other member (4.0)
    assert np.argmax(v[0]) == 1
    # the one-member task 1 has nobody else for sound 2: the floor, and task 0 takes the rest
    assert v[2, 1] == TASK_SOUND_FLOOR and v[2, 0] == pytest.approx(1.0)


@pytest.mark.parametrize("bad, match", [
    (np.ones((2, 4)), r"shape \(n_sounds, 3\)"),
    (np.array([[1.0, np.nan, 1.0]]), "finite"),
    (np.array([[1.0, -1.0, 1.0]]), "non-negative"),
])
def test_bad_dissimilarities_are_refused(bad, match):
    with pytest.raises(ValueError, match=match):
        task_sound_vectors(bad, np.array([0, 0, 1]), 2)


def test_task_sounds_need_shared_regions_and_are_a_candidate_of_neither_variant():
    with pytest.raises(ValueError, match="task_sounds needs regions='shared'"):
        LearnerConfig(name="x", grouping=learner_config("paper").grouping, task_sounds=True)
    assert not learner_config("default").task_sounds and not learner_config("paper").task_sounds
    assert WITH_TASK_SOUNDS.task_sounds


def _taught(dissimilar_words: bool):
    """A default learner taught paper2010 seed 0 with oracle vectors, and the scenes; with
    ``dissimilar_words`` the demonstrations' sounds are told apart by their words."""
    scenario = load_scenario("paper2010")
    hearing = OracleHearing(scenario.trigger_words)
    streams = SeedStreams.from_seed(0)
    demos, plan = make_demonstrations(scenario, hearing, streams)
    scenes = make_scenes(scenario, hearing, streams)
    learner = Learner(WITH_TASK_SOUNDS, SeedStreams.from_seed(0).learner, 0)
    for d in demos:
        learner.add_demonstration(d)
    words = [p.trigger_word for p in plan]
    same = np.array([[a is not None and a == b for b in words] for a in words])
    learner.learn(sound_dissimilarities=np.where(same, 0.2, 6.0) if dissimilar_words else None)
    return learner, scenes, words


def test_without_the_sounds_the_learner_selects_as_before():
    plain, scenes, _ = _taught(False)
    assert plain.task_sound_regions is None
    heard, _, words = _taught(True)
    assert heard.task_sound_regions is not None
    assert heard.task_sound_regions.means.shape[1] == plain.regions.means.shape[1] + plain.grouping.n_tasks
    for scene in scenes:  # no dissimilarities at select time: the first-stage regions select
        assert heard.select(scene.context).task == plain.select(scene.context).task


def test_a_scene_said_with_a_tasks_word_selects_that_task():
    learner, scenes, words = _taught(True)
    tasks = {learner.grouping.labels[i]: w for i, w in enumerate(words)}
    for scene in scenes:
        word = scene.task.trigger_word
        if word is None:
            continue
        d = np.array([0.2 if w == word else 6.0 for w in words])
        assert tasks[learner.select(scene.context, d).task] == word


@pytest.mark.slow
def test_two_speakers_words_are_told_apart_by_the_tasks_own_sounds(fsdd):
    # Two FSDD speakers alone (environment, demonstrations and scenes theirs), the words 2, 6, 8: the
    # environment's prototypes mix voices and words; the tasks' own sounds tell the words apart
    # (seeds 0-3 measured: 73/80 scenes with them, 69/80 without; docs/speech.md).
    scenario = load_scenario("paper2010").with_trigger_words(["2", "6", "8"])

    def selected(config):
        hearing = lambda: make_hearing(scenario, "audio", fsdd, speakers=["jackson", "nicolas"])  # noqa: E731
        records = [run_seed(scenario, seed, config, hearing()) for seed in range(4)]
        assert all(r.ari == 1.0 for r in records)
        return sum(r.selection_correct for r in records) / sum(r.selection_total for r in records)

    with_sounds, without = selected(WITH_TASK_SOUNDS), selected(learner_config("default"))
    assert with_sounds >= 0.9 and with_sounds > without
