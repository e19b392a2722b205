"""Scenario files: the built-in paper2010 and the errors a user sees."""

import json

import pytest

from imitlang.cli import main
from imitlang.world.scenario import ScenarioError, load_scenario


def test_paper2010_is_section_3a():
    s = load_scenario("paper2010")
    tasks = {t.name: t for t in s.tasks}
    assert list(tasks) == ["a", "b", "c", "d", "e"]
    assert [tasks[n].trigger_word for n in "abcde"] == ["flower", "triangle", "point", None, None]
    assert [tasks[n].frame for n in "abcde"] == ["object", "absolute", "absolute", "object", "absolute"]
    assert [tasks[n].direction for n in "abcde"] == ["ccw", "cw", "cw", "ccw", "ccw"]
    assert [tasks[n].shape for n in "abcde"] == ["circle", "triangle", "square", "square", "circle"]
    for n in "abc":
        assert tasks[n].object_region.x == (-1.0, 1.0) and tasks[n].object_region.y == (1.0, 2.0)
    assert tasks["d"].object_region.x == (-1.0, -0.25) and tasks["e"].object_region.x == (0.25, 2.0)
    assert tasks["d"].object_region.y == tasks["e"].object_region.y == (-1.25, -0.5)
    assert s.hand_start.x == (-0.25, 0.25) and s.hand_start.y == (-1.5, -1.25)
    assert all(t.demonstrations == 4 for t in s.tasks)
    assert s.speech.prototypes == 3 and s.speech.environment_sounds == 50


def test_show_prints_a_file_that_loads_back(tmp_path, capsys):
    assert main(["scenario", "show", "paper2010"]) == 0
    path = tmp_path / "mine.json"
    path.write_text(capsys.readouterr().out)
    assert load_scenario(path) == load_scenario("paper2010")


def _edited(tmp_path, edit):
    data = json.loads(load_scenario("paper2010").to_json())
    edit(data)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(data))
    return path


def test_a_mistake_names_the_field_and_the_problem(tmp_path):
    path = _edited(tmp_path, lambda d: d["tasks"][1].update(size=-1))
    with pytest.raises(ScenarioError, match=r"tasks\.1\.size: .*greater than 0"):
        load_scenario(path)


def test_unknown_keys_are_refused(tmp_path):
    path = _edited(tmp_path, lambda d: d["tasks"][0].update(colour="red"))
    with pytest.raises(ScenarioError, match=r"tasks\.0\.colour"):
        load_scenario(path)


def test_bad_region_and_duplicate_names(tmp_path):
    path = _edited(tmp_path, lambda d: d["hand_start"].update(x=[1, 0]))
    with pytest.raises(ScenarioError, match=r"hand_start\.x"):
        load_scenario(path)
    path = _edited(tmp_path, lambda d: d["tasks"][1].update(name="a"))
    with pytest.raises(ScenarioError, match="repeated"):
        load_scenario(path)


def test_missing_file_and_bad_json(tmp_path, capsys):
    with pytest.raises(ScenarioError, match="built-in scenarios are"):
        load_scenario(tmp_path / "nope.json")
    bad = tmp_path / "broken.json"
    bad.write_text("{ not json")
    with pytest.raises(ScenarioError, match="not JSON: line 1"):
        load_scenario(bad)
    assert main(["evaluate", "--scenario", str(bad), "--seeds", "0", "--speech", "oracle"]) == 2
    assert "not JSON" in capsys.readouterr().err


def test_trigger_words_are_replaced_in_order():
    s = load_scenario("paper2010").with_trigger_words(["1", "5", "9"])
    assert s.trigger_words == ["1", "5", "9"]
    with pytest.raises(ScenarioError, match="the scenario has 3"):
        load_scenario("paper2010").with_trigger_words(["1"])
