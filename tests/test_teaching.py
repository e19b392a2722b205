"""The teaching page's pieces that are neither web nor bus (imitlang.io.teaching)."""

from __future__ import annotations

import io
import itertools
import zipfile

import numpy as np
import pytest
import soundfile

from imitlang.evaluation.dataset import make_demonstrations
from imitlang.evaluation.oracle import OracleHearing
from imitlang.io.demonstration_files import read_demonstrations
from imitlang.io.teaching import (
    TaughtDemonstration,
    TeachingError,
    TeachingSession,
    check_on_table,
    check_word,
    drawn_hand,
    environment_of,
    random_hand_start,
    random_object,
    read_wav,
    stable_task_numbers,
    table_of,
)
from imitlang.numerics.seeds import SeedStreams
from imitlang.speech.prototypes import encoder_from_settings
from imitlang.speech.sound import Sound
from imitlang.speech.sources import WavDirectorySource
from imitlang.world.random_scenario import random_scenario
from imitlang.world.scenario import load_scenario


def wav_bytes(wave, rate, channels=1) -> bytes:
    buffer = io.BytesIO()
    data = np.repeat(np.asarray(wave, np.float32)[:, None], channels, axis=1) if channels > 1 else wave
    soundfile.write(buffer, data, rate, format="WAV", subtype="PCM_16")
    return buffer.getvalue()


@pytest.mark.parametrize("seed", range(8))
def test_the_table_holds_every_demonstration_of_random_task_sets(seed):
    scenario = random_scenario(int(np.random.default_rng(seed).integers(2, 7)), np.random.default_rng(seed))
    extent = table_of(scenario)["extent"]
    demos, _ = make_demonstrations(scenario, OracleHearing(scenario.trigger_words), SeedStreams.from_seed(seed))
    hand = np.vstack([d.positions for d in demos])
    inside = ((hand[:, 0] > extent["x"][0]) & (hand[:, 0] < extent["x"][1])
              & (hand[:, 1] > extent["y"][0]) & (hand[:, 1] < extent["y"][1]))
    assert inside.mean() > 0.99
    rng = np.random.default_rng(seed)
    for _ in range(20):
        obj, start = random_object(scenario, rng), random_hand_start(scenario, rng)
        assert any(r["x"][0] <= obj[0] <= r["x"][1] and r["y"][0] <= obj[1] <= r["y"][1]
                   for r in table_of(scenario)["object_regions"])
        assert scenario.hand_start.x[0] <= start[0] <= scenario.hand_start.x[1]


def test_a_drawing_becomes_equal_steps_of_the_demonstrators_step_whatever_its_speed():
    step = load_scenario("paper2010").noise.step
    s = np.linspace(0, 4 * np.pi, 300) ** 1.7 / (4 * np.pi) ** 0.7  # speeding up, as a hand does
    t = np.sort(np.random.default_rng(0).uniform(0, 3, 300))
    points = np.c_[0.5 * np.cos(s), 0.5 * np.sin(s) + 1.0, t]
    hand = drawn_hand(points, step)
    steps = np.linalg.norm(np.diff(hand, axis=0), axis=1)
    assert np.allclose(steps[:-1], step, rtol=0.05)  # the chord of a step of arc
    assert np.allclose(hand[0], points[0, :2]) and np.linalg.norm(hand[-1] - points[-1, :2]) < step
    assert len(hand) == pytest.approx(2 * 2 * np.pi * 0.5 / step, rel=0.02)


@pytest.mark.parametrize("points, problem", [
    ([], "empty"), ([[0, 0, 0]], "empty"), ([[0, 0], [1, 1]], "empty"),
    ([[0, 0, 0], [np.nan, 1, 1], [1, 1, 2]], "not numbers"),
    ([[0, 0, 1], [1, 0, 0.5], [2, 0, 2]], "backwards"),
    ([[0, 0, 0], [0.05, 0, 0.1], [0.1, 0, 0.2]], "too short"),
])
def test_a_drawing_that_is_no_demonstration_is_refused_with_the_reason(points, problem):
    with pytest.raises(TeachingError, match=problem):
        drawn_hand(points, 0.03)


def test_too_short_says_in_table_units_how_long_the_drawing_was_and_the_least():
    with pytest.raises(TeachingError) as refused:
        drawn_hand([[0, 0, 0], [0.05, 0, 0.1], [0.1, 0, 0.2]], 0.03)
    assert str(refused.value) == ("the drawing is 0.10 table units long, too short for a demonstration "
                                  "(at least 0.30 table units: 10 steps of 0.03)")


def test_a_drawing_or_a_point_off_the_table_is_refused_naming_the_field_and_the_tables_bounds():
    extent = table_of(load_scenario("paper2010"))["extent"]
    (x0, x1), (y0, y1) = extent["x"], extent["y"]
    edges = [[x0, y0, 0.0], [x1, y0, 0.1], [x1, y1, 0.2], [x0, y1, 0.3]]
    check_on_table(edges, extent, "points", "the drawing")  # the edges are the table's
    check_on_table([], extent, "points", "the drawing")  # an empty drawing is refused for that, not here
    with pytest.raises(TeachingError) as refused:
        check_on_table([[0.0, 0.0, 0.0], [0.0, -3.0, 0.5], [0.0, -4.7, 1.0]], extent, "points", "the drawing")
    assert str(refused.value) == ("points: the drawing leaves the table at (0.00, -3.00) (point 2 of 3); "
                                  f"the table is x {x0:.2f} to {x1:.2f}, y {y0:.2f} to {y1:.2f} (table units)")
    with pytest.raises(TeachingError, match=r"^hand: the hand's start is off the table, at \(0\.00, -2\.74\); "
                                            r"the table is x -2\.60"):
        check_on_table([[0.0, -2.74]], extent, "hand", "the hand's start")


def _shown(old, new, taken=()):
    numbers = stable_task_numbers(old, new, taken)
    return [numbers[label] for label in new]


def test_a_regrouping_that_only_renumbers_the_tasks_changes_no_number_shown():
    assert _shown([], [3, 3, 1]) == [0, 0, 1]  # the first grouping: in the order of the first demonstrations
    assert _shown([0, 0, 1, 1], [1, 1, 0, 0, 0]) == [0, 0, 1, 1, 1]
    assert _shown([0, 0, 1, 1, 1], [2, 2, 0, 0, 0, 1]) == [0, 0, 1, 1, 1, 2]  # a new task, a new number
    assert _shown([4, 4, 2, 2], [0, 0, 1, 1]) == [4, 4, 2, 2]  # numbers are kept, not made 0, 1, ...


def test_a_split_keeps_the_number_for_the_larger_part_and_a_merge_for_the_larger_member():
    assert _shown([0, 0, 0, 0], [5, 5, 5, 2, 2]) == [0, 0, 0, 1, 1]
    # demonstrations 1 and 2 (task 1) and 0 (task 0) merge: the merged task is 1; 0 and 2 are not given again
    assert _shown([0, 1, 1, 2], [0, 0, 0, 0, 1]) == [1, 1, 1, 1, 3]
    assert _shown([0, 1], [0, 0, 1], taken=[2, 3]) == [0, 0, 4]  # a number a robot's path still names is kept


def test_the_pairs_share_the_most_demonstrations_in_all_not_each_its_best():
    # new task 0 shares 3 with old 0 and 2 with old 1; new task 1 shares 2 with old 0: the best pairing is 0-1, 1-0
    assert stable_task_numbers([0, 0, 0, 0, 0, 1, 1], [0, 0, 0, 1, 1, 0, 0]) == {0: 1, 1: 0}


@pytest.mark.parametrize("seed", range(30))
def test_the_numbers_are_distinct_and_the_pairs_share_as_many_as_any_pairing(seed):
    rng = np.random.default_rng(seed)
    n_old = int(rng.integers(0, 12))
    old = rng.integers(0, 4, n_old).tolist()
    new = rng.integers(0, 4, n_old + int(rng.integers(1, 4))).tolist()
    numbers = stable_task_numbers(old, new)
    assert set(numbers) == set(new) and len(set(numbers.values())) == len(numbers)

    def shared(mapping):
        return sum(sum(1 for o, n in zip(old, new) if n == a and o == b) for a, b in mapping.items())

    olds, news = sorted(set(old)), sorted(set(new))
    best = max((shared(dict(zip(news, perm))) for perm in itertools.permutations(olds + [-1] * len(news), len(news))),
               default=0)
    assert shared({a: b for a, b in numbers.items() if b in olds}) == best
    for task, number in numbers.items():  # an old number only for a task that shares a demonstration with it
        assert number not in olds or shared({task: number}) > 0, (old, new, numbers)
    fresh = sorted(n for n in numbers.values() if n not in olds)
    assert fresh == [n for n in range(len(olds) + len(news)) if n not in olds][:len(fresh)]


def test_more_labels_before_than_after_a_regrouping_is_an_error():
    with pytest.raises(ValueError, match="3 old labels for 2"):
        stable_task_numbers([0, 0, 1], [0, 0])


def test_a_recorded_word_is_read_in_any_rate_and_channels_and_bad_ones_are_refused():
    t = np.arange(44100) / 44100
    sound = read_wav(wav_bytes(0.3 * np.sin(2 * np.pi * 440 * t), 44100, channels=2))
    assert sound.sample_rate == 44100 and sound.wave.shape == (44100,)
    assert np.max(np.abs(sound.wave)) == pytest.approx(0.3, abs=0.01)
    with pytest.raises(TeachingError, match="the recording is not a sound file"):
        read_wav(b"RIFF....not a wav at all")
    with pytest.raises(TeachingError, match="at most 10 s"):
        read_wav(wav_bytes(np.zeros(8000 * 11), 8000))
    with pytest.raises(TeachingError, match="empty"):
        read_wav(wav_bytes(np.zeros(0), 8000))


@pytest.mark.parametrize("word", ["", "  ", "<script>", "a" * 41, "fl/ower"])
def test_a_typed_word_that_cannot_name_a_folder_is_refused(word):
    with pytest.raises(TeachingError):
        check_word(word)


def test_the_session_is_a_data_set_that_group_and_speech_dir_read(tmp_path):
    rng = np.random.default_rng(1)
    session = TeachingSession(0.03, environment=[Sound(rng.normal(0, 0.1, 8000).astype(np.float32), 16000)] * 3)
    for i, word in enumerate(["flower", "flower", "point"]):
        drawn = np.c_[rng.normal(size=(40, 2)).cumsum(axis=0), np.linspace(0, 2, 40)]
        hand = drawn_hand(drawn, 0.03)
        sound = Sound(rng.normal(0, 0.1, 4000).astype(np.float32), 16000)
        session.demonstrations.append(TaughtDemonstration(f"demo-{i:03d}", hand, drawn, rng.normal(size=2), sound,
                                                          "microphone", word))
    with zipfile.ZipFile(io.BytesIO(session.archive())) as zf:
        zf.extractall(tmp_path)
    read = read_demonstrations(tmp_path / "session.npz")
    assert read.labels == ["flower", "flower", "point"]
    for got, taught in zip(read.positions, session.demonstrations):
        assert np.array_equal(got, taught.hand)
    assert np.allclose(read.objects, [d.object_position for d in session.demonstrations])
    assert all(np.all(np.diff(t) >= 0) and t[-1] == pytest.approx(2.0, abs=0.01) for t in read.times)
    source = WavDirectorySource(tmp_path / "speech")
    assert source.words() == ["flower", "point"] and source.speakers() == ["teacher"]
    assert len(list((tmp_path / "environment").glob("*.wav"))) == 3


def test_the_persons_own_words_are_the_environment_with_the_recorded_speech_settings():
    scenario = load_scenario("paper2010")
    rng = np.random.default_rng(0)
    words = [Sound(rng.normal(0, 0.1, 8000).astype(np.float32), 16000) for _ in range(4)]
    sounds, settings = environment_of(scenario, words, rng)
    assert sounds == words
    assert settings == {"encoder": "SpeechEncoder", **{k: getattr(encoder_from_settings(settings), k)
                                                       for k in settings if k != "encoder"}}
    assert {k: settings[k] for k in WavDirectorySource.encoder_options} == WavDirectorySource.encoder_options
    assert encoder_from_settings(settings).k == scenario.speech.prototypes
    with pytest.raises(TeachingError, match="at least 3 words"):
        environment_of(scenario, words[:2], rng)
