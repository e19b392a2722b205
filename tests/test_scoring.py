"""Scoring a run against the truth (imitlang.evaluation.scoring) and the summary and tables
(imitlang.evaluation.results)."""

import io
import math

import numpy as np
import pytest

from imitlang.evaluation.records import EpisodeRecord, SeedRecord, Summary
from imitlang.evaluation.results import ORACLE_NOTE, is_perfect, print_episodes, print_results, summarize
from imitlang.evaluation.scoring import majority_labels, score_episode, score_tasks, seed_record
from imitlang.world.control import EPISODE_LAPS, StopRule
from imitlang.world.hand_paths import shape_in_table
from imitlang.world.ideal_shape import IdealShape
from imitlang.world.scenario import Scenario
from imitlang.world.shapes import shape_scale

SCENARIO = Scenario.model_validate({
    "name": "two",
    "hand_start": {"x": [-0.25, 0.25], "y": [-1.5, -1.25]},
    "tasks": [
        {"name": "a", "shape": "circle", "size": 0.5, "center": [0.0, 0.0], "frame": "object",
         "direction": "ccw", "trigger_word": "flower", "object_region": {"x": [-1.0, 1.0], "y": [1.0, 2.0]},
         "demonstrations": 3},
        {"name": "c", "shape": "square", "size": 2.0, "center": [0.0, 0.3], "frame": "absolute",
         "direction": "cw", "trigger_word": None, "object_region": {"x": [0.25, 2.0], "y": [-1.25, -0.5]},
         "demonstrations": 2},
    ],
})
TASK_A, TASK_C = SCENARIO.tasks
OBJECT = np.array([0.4, 1.5])

def _traced(task, object_position, laps: float) -> np.ndarray:
    """A path going ``laps`` times exactly along the task's ideal outline in the scene."""
    ideal = shape_in_table(task, object_position)
    return ideal[np.arange(int(laps * len(ideal))) % len(ideal)]


# --- majority_labels -------------------------------------------------------


def test_majority_labels_names_each_found_task_by_most_of_its_members():
    found = np.array([0, 0, 1, 1, 1, 0])
    truth = ["a", "a", "c", "c", "a", "c"]
    assert majority_labels(found, truth, 2) == ["a", "c"]


def test_majority_labels_none_for_an_empty_found_task():
    assert majority_labels(np.array([2, 2, 0]), ["x", "x", "y"], 3) == ["y", None, "x"]


# --- score_tasks -----------------------------------------------------------


def test_score_tasks_all_right():
    truth = ["a", "c", "a", "c", "a"]
    labels = np.array([1, 0, 1, 0, 0])  # a: found 1 twice, 0 once; c: found 0
    records, framings_ok, speech_ok = score_tasks(
        SCENARIO, truth, labels, ["absolute", "object"], [False, True], [0.1, 0.87654])
    assert (framings_ok, speech_ok) == (2, 2)
    assert [r.task for r in records] == ["a", "c"]
    a, c = records
    assert a.found_task == 1 and c.found_task == 0
    assert a.framing == "object" and a.framing_correct
    assert c.framing == "absolute" and c.framing_correct
    assert a.speech_triggers is True and a.speech_relevance_correct
    assert c.speech_triggers is False and c.speech_relevance_correct
    assert a.speech_relevance == 0.8765


def test_score_tasks_wrong_framing_and_speech_verdicts_are_counted():
    truth = ["a", "c", "a", "c"]
    labels = np.array([0, 1, 0, 1])
    # a (object framed, triggered by a word) gets "absolute" and no trigger; c gets a trigger.
    records, framings_ok, speech_ok = score_tasks(
        SCENARIO, truth, labels, ["absolute", "absolute"], [False, True], [0.0, 0.9])
    assert framings_ok == 1
    assert speech_ok == 0
    assert [r.framing_correct for r in records] == [False, True]
    assert [r.speech_relevance_correct for r in records] == [False, False]


def test_score_tasks_merged_tasks_are_judged_on_the_same_found_task():
    truth = ["a", "c", "a", "c"]
    labels = np.zeros(4, dtype=int)
    records, framings_ok, speech_ok = score_tasks(SCENARIO, truth, labels, ["object"], [True], [0.7])
    assert [r.found_task for r in records] == [0, 0]
    assert framings_ok == 1 and speech_ok == 1


# --- IdealShape and score_episode -----------------------------------------


def test_ideal_shape_in_scene_is_placed_by_the_tasks_frame():
    a = IdealShape.in_scene(TASK_A, OBJECT)
    np.testing.assert_allclose(a.center, OBJECT, atol=1e-9)
    assert a.scale == shape_scale("circle", 0.5) == 0.5
    c = IdealShape.in_scene(TASK_C, OBJECT)
    np.testing.assert_allclose(c.center, [0.0, 0.3], atol=1e-9)
    assert c.scale == 1.0  # half the square's side
    np.testing.assert_allclose(c.outline, IdealShape.in_scene(TASK_C, OBJECT + 5).outline)


def test_ideal_shape_stop_rule_is_two_laps_of_the_same_outline():
    ideal = IdealShape.in_scene(TASK_A, OBJECT)
    rule = ideal.stop_rule()
    assert isinstance(rule, StopRule)
    np.testing.assert_allclose(rule.outline, ideal.outline)
    np.testing.assert_allclose(rule.center, ideal.center)
    assert rule.scale == ideal.scale
    assert rule.laps == EPISODE_LAPS
    assert rule.ends(_traced(TASK_A, OBJECT, 2.2), 20)
    assert not rule.ends(_traced(TASK_A, OBJECT, 1.5), 20)


@pytest.mark.parametrize("task", [TASK_A, TASK_C])
def test_score_episode_perfect_path_succeeds(task):
    path = _traced(task, OBJECT, 1.5)
    record = score_episode(3, task, OBJECT, task.name, "object", path)
    assert isinstance(record, EpisodeRecord)
    assert record.episode == 3
    assert record.task == task.name
    assert record.selection_correct is True
    assert record.ticks == len(path) - 1
    assert record.success is True
    assert record.reproduction_error < 0.01
    sign = 1 if task.direction == "ccw" else -1
    assert sign * record.laps == pytest.approx(1.5, abs=0.01)


def test_score_episode_straight_path_fails():
    start = OBJECT + [0.5, 0.0]  # on the circle of task a
    path = start + np.outer(np.arange(200), [0.0, 0.03])
    record = score_episode(0, TASK_A, OBJECT, "c", "absolute", path)
    assert record.success is False
    assert record.selection_correct is False
    assert record.selected_task == "c"
    assert record.framing == "absolute"
    assert record.reproduction_error > 0.2
    assert abs(record.laps) < 0.5


def test_score_episode_wrong_direction_fails():
    path = _traced(TASK_A, OBJECT, 1.5)[::-1]
    record = score_episode(0, TASK_A, OBJECT, "a", "object", path)
    assert record.reproduction_error < 0.01
    assert record.laps < 0
    assert record.success is False


def test_score_episode_path_that_never_reaches_the_shape():
    path = np.column_stack([np.linspace(5, 6, 50), np.full(50, 5.0)])
    record = score_episode(0, TASK_A, OBJECT, None, "object", path)
    assert math.isinf(record.reproduction_error)
    assert record.success is False
    assert record.selection_correct is False


# --- seed_record -----------------------------------------------------------


def _episodes():
    good = score_episode(0, TASK_A, OBJECT, "a", "object", _traced(TASK_A, OBJECT, 1.5))
    bad = score_episode(1, TASK_C, OBJECT, "a", "object", OBJECT + np.outer(np.arange(30), [0.0, 0.02]))
    return [good, bad]


def test_seed_record_totals():
    truth = ["a", "c", "a", "c", "a"]
    labels = np.array([1, 0, 1, 0, 1])
    episodes = _episodes()
    record = seed_record(7, SCENARIO, truth, labels, 2, 0.8, (["absolute", "object"], [False, True], [0.1, 0.9]),
                         episodes)
    assert isinstance(record, SeedRecord)
    assert record.seed == 7
    assert record.tasks_found == 2
    assert record.ari == pytest.approx(1.0)
    assert record.certain_fraction == 0.8
    assert (record.framings_correct, record.framings_total) == (2, 2)
    assert (record.speech_relevance_correct, record.speech_relevance_total) == (2, 2)
    assert (record.selection_correct, record.selection_total) == (1, 2)
    assert (record.reproduction_success, record.reproduction_total) == (1, 2)
    errors = [e.reproduction_error for e in episodes]
    assert record.reproduction_error_median == pytest.approx(np.median(errors))
    assert [t.task for t in record.tasks] == ["a", "c"]
    assert record.episodes == episodes


def test_seed_record_without_episodes_has_no_median():
    record = seed_record(0, SCENARIO, ["a", "c"], np.array([0, 1]), 2, 1.0,
                         (["object", "absolute"], [True, False], [0.9, 0.0]), [])
    assert record.reproduction_error_median is None
    assert record.selection_total == record.reproduction_total == 0


def test_seed_record_ari_drops_when_tasks_merge():
    record = seed_record(0, SCENARIO, ["a", "c", "a", "c"], np.zeros(4, dtype=int), 1, 1.0,
                         (["object"], [True], [0.9]), [])
    assert record.ari == pytest.approx(0.0)
    assert record.tasks_found == 1


# --- summarize, print_results, print_episodes ------------------------------


def _record(seed, ari, tasks_found, framings, speech, selection, success, episodes, error=0.05, certain=1.0):
    return SeedRecord(
        seed=seed, tasks_found=tasks_found, ari=ari, certain_fraction=certain,
        framings_correct=framings[0], framings_total=framings[1],
        speech_relevance_correct=speech[0], speech_relevance_total=speech[1],
        selection_correct=selection[0], selection_total=selection[1],
        reproduction_success=success[0], reproduction_total=success[1],
        reproduction_error_median=error, tasks=[], episodes=episodes,
    )


def _episode(i, task, success, selected=None, error=0.05, laps=1.5):
    return EpisodeRecord(episode=i, task=task, selected_task=selected or task, selection_correct=True,
                         framing="object", ticks=120, reproduction_error=error, laps=laps, success=success)


def _two_records():
    perfect = _record(0, 1.0, 2, (2, 2), (2, 2), (4, 4), (3, 4),
                      [_episode(0, "a", True), _episode(1, "a", True), _episode(2, "c", True),
                       _episode(3, "c", False)])
    merged = _record(1, 0.5, 1, (1, 2), (1, 2), (2, 4), (1, 4),
                     [_episode(0, "a", True), _episode(1, "a", False), _episode(2, "c", False, "a", float("inf")),
                      _episode(3, "c", False)], error=float("inf"), certain=0.5)
    return [perfect, merged]


def test_is_perfect():
    perfect, merged = _two_records()
    assert is_perfect(perfect)
    assert not is_perfect(merged)
    assert not is_perfect(perfect.model_copy(update={"tasks_found": 3}))


def test_summarize_totals_and_rates_over_two_seeds():
    s = summarize(_two_records())
    assert isinstance(s, Summary)
    assert s.seeds == 2
    assert s.perfect_grouping_seeds == 1
    assert s.mean_ari == pytest.approx(0.75)
    assert s.mean_certain_fraction == pytest.approx(0.75)
    assert s.framing_rate == pytest.approx(3 / 4)
    assert s.speech_relevance_rate == pytest.approx(3 / 4)
    assert s.selection_rate == pytest.approx(6 / 8)
    assert s.reproduction_rate == pytest.approx(4 / 8)
    assert s.framings_correct_in_perfect_seeds == pytest.approx(1.0)
    assert s.speech_relevance_rate_in_perfect_seeds == pytest.approx(1.0)
    assert s.selection_rate_in_perfect_seeds == pytest.approx(1.0)
    # a: 3 of 4 episodes succeed, c: 1 of 4.
    assert s.reproduction_rate_per_task == pytest.approx({"a": 0.75, "c": 0.25})
    assert list(s.reproduction_rate_per_task) == ["a", "c"]


def test_summarize_without_perfect_seeds_leaves_those_rates_none():
    s = summarize(_two_records()[1:])
    assert s.perfect_grouping_seeds == 0
    assert s.framings_correct_in_perfect_seeds is None
    assert s.speech_relevance_rate_in_perfect_seeds is None
    assert s.selection_rate_in_perfect_seeds is None
    assert s.selection_rate == pytest.approx(0.5)


def test_summarize_rate_without_episodes_is_nan():
    record = _record(0, 1.0, 2, (2, 2), (2, 2), (0, 0), (0, 0), [], error=None)
    s = summarize([record])
    assert math.isnan(s.selection_rate) and math.isnan(s.reproduction_rate)
    assert s.reproduction_rate_per_task == {}


def test_summarize_of_nothing_raises():
    with pytest.raises(ValueError):
        summarize([])


def test_print_results_writes_the_table_and_the_summary():
    records = _two_records()
    out = io.StringIO()
    summary = print_results(records, ORACLE_NOTE, out)
    assert summary == summarize(records)
    lines = out.getvalue().splitlines()
    assert len(lines) == 1 + 2 + 3  # header, one row per seed, summary, perfect seeds, speech
    assert lines[0].split() == ["seed", "tasks", "ARI", "certain", "framing", "speech", "select", "reproduce",
                                "error"]
    assert lines[1].split() == ["0", "2", "1.00", "1.000", "2/2", "2/2", "4/4", "3/4", "0.050"]
    assert lines[2].split() == ["1", "1", "0.50", "0.500", "1/2", "1/2", "2/4", "1/4", "inf"]
    assert lines[3].startswith("perfect grouping (all tasks, ARI = 1): 1/2 seeds; ")
    assert "framing 75.0%" in lines[3]
    assert "speech relevance 75.0%" in lines[3]
    assert "selection 75.0%" in lines[3]
    assert "reproduction 50.0% (a 75%, c 25%)" in lines[3]
    assert lines[4] == "in the 1 seeds grouped perfectly: speech relevance 100.0%; selection 100.0%"
    assert lines[5] == f"speech: {ORACLE_NOTE}"


def test_print_results_without_perfect_seeds_has_no_perfect_line():
    out = io.StringIO()
    print_results(_two_records()[1:], "synthesizer", out)
    lines = out.getvalue().splitlines()
    assert len(lines) == 4
    assert not any(line.startswith("in the ") for line in lines)
    assert lines[-1] == "speech: synthesizer"


def test_print_results_of_nothing_raises():
    with pytest.raises(ValueError):
        print_results([], ORACLE_NOTE, io.StringIO())


def test_print_episodes_one_line_per_episode():
    out = io.StringIO()
    print_episodes(_two_records()[1], out)
    lines = out.getvalue().splitlines()
    assert lines[0].split() == ["episode", "task", "selected", "framing", "ticks", "laps", "error", "result"]
    assert len(lines) == 5
    assert lines[1].split() == ["0", "a", "a", "object", "120", "1.50", "0.050", "success"]
    assert lines[2].split()[-1] == "failure"
    assert lines[3].split() == ["2", "c", "a", "object", "120", "1.50", "inf", "failure"]


def test_print_episodes_shows_none_for_a_choice_standing_for_no_task():
    record = _record(0, 1.0, 2, (2, 2), (2, 2), (0, 1), (0, 1), [_episode(0, "a", False)])
    record.episodes[0].selected_task = None
    out = io.StringIO()
    print_episodes(record, out)
    assert out.getvalue().splitlines()[1].split()[2] == "None"
