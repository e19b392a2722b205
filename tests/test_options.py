"""The experiment's command-line options: seeds, lists and the setup they give (imitlang.evaluation.options)."""

import argparse
import json

import pytest

from imitlang.evaluation.options import add_experiment_options, non_negative_int, parse_seeds, split_list
from imitlang.evaluation.oracle import OracleHearing
from imitlang.evaluation.setup import experiment_setup
from imitlang.learning.multitask_learner import learner_config
from imitlang.world.scenario import ScenarioError, load_scenario


def _args(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    add_experiment_options(parser)
    return parser.parse_args(list(argv))


# --- parse_seeds -----------------------------------------------------------


@pytest.mark.parametrize("text, seeds", [
    ("0-19", list(range(20))),
    ("3", [3]),
    ("0,4,7-9", [0, 4, 7, 8, 9]),
    (" 2 , 5-6 ", [2, 5, 6]),
    ("4-4", [4]),
])
def test_parse_seeds_forms(text, seeds):
    assert parse_seeds(text) == seeds


@pytest.mark.parametrize("text", ["", "a", "1,,2", "5-3", "1-2-3", "1.5", "-3", "0,-1", "-2-4"])
def test_parse_seeds_errors(text):
    with pytest.raises(argparse.ArgumentTypeError):
        parse_seeds(text)


def test_parse_seeds_as_an_argparse_type():
    parser = argparse.ArgumentParser()
    parser.add_argument("--seeds", type=parse_seeds)
    assert parser.parse_args(["--seeds", "1-3"]).seeds == [1, 2, 3]
    with pytest.raises(SystemExit):
        parser.parse_args(["--seeds", "3-1"])


# --- non_negative_int ------------------------------------------------------


def test_non_negative_int():
    assert non_negative_int("0") == 0
    assert non_negative_int("17") == 17
    for bad in ["-1", "x", "1.0", ""]:
        with pytest.raises(argparse.ArgumentTypeError):
            non_negative_int(bad)


# --- split_list ------------------------------------------------------------


def test_split_list():
    assert split_list("a, b,c") == ["a", "b", "c"]
    assert split_list("rose") == ["rose"]
    assert split_list(" a ,, b , ") == ["a", "b"]
    assert split_list(None) is None
    assert split_list("") is None


# --- add_experiment_options and experiment_setup ---------------------------


def test_experiment_option_defaults():
    args = _args()
    assert args.scenario == "paper2010"
    assert args.variant == "default"
    assert args.speech == "audio"
    assert args.speech_dir is None and args.trigger_words is None and args.prototype_speakers is None
    with pytest.raises(SystemExit):
        _args("--variant", "best")
    with pytest.raises(SystemExit):
        _args("--speech", "telepathy")


def test_experiment_setup_oracle_paper2010():
    scenario, config, hearing = experiment_setup(_args("--speech", "oracle"))
    assert scenario == load_scenario("paper2010")
    assert config is learner_config("default")
    assert isinstance(hearing, OracleHearing)
    assert hearing.trigger_words == scenario.trigger_words == ["flower", "triangle", "point"]


def test_experiment_setup_paper_variant():
    _, config, _ = experiment_setup(_args("--speech", "oracle", "--variant", "paper"))
    assert config is learner_config("paper")
    assert config.name == "paper"


def test_experiment_setup_trigger_words_replace_the_scenarios_in_order():
    scenario, _, hearing = experiment_setup(_args("--speech", "oracle", "--trigger-words", "rose, cube,dot"))
    assert scenario.trigger_words == ["rose", "cube", "dot"]
    assert hearing.trigger_words == ["rose", "cube", "dot"]
    words = {t.name: t.trigger_word for t in scenario.tasks}
    assert words == {"a": "rose", "b": "cube", "c": "dot", "d": None, "e": None}
    # Everything else of the scenario is unchanged.
    original = load_scenario("paper2010")
    assert [t.model_copy(update={"trigger_word": o.trigger_word}) for t, o in zip(scenario.tasks, original.tasks)] \
        == list(original.tasks)


def test_experiment_setup_wrong_number_of_trigger_words():
    with pytest.raises(ScenarioError):
        experiment_setup(_args("--speech", "oracle", "--trigger-words", "rose,cube"))


def test_experiment_setup_unknown_scenario_raises():
    with pytest.raises(ScenarioError):
        experiment_setup(_args("--speech", "oracle", "--scenario", "no-such-scenario"))


def test_experiment_setup_invalid_scenario_file_raises(tmp_path):
    data = json.loads(load_scenario("paper2010").to_json())
    data["tasks"][0]["shape"] = "hexagon"
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(data))
    with pytest.raises(ScenarioError, match="shape"):
        experiment_setup(_args("--speech", "oracle", "--scenario", str(path)))


def test_experiment_setup_reads_a_scenario_file(tmp_path):
    data = json.loads(load_scenario("paper2010").to_json())
    data["name"] = "mine"
    data["tasks"] = data["tasks"][:2]
    path = tmp_path / "mine.json"
    path.write_text(json.dumps(data))
    scenario, _, hearing = experiment_setup(_args("--speech", "oracle", "--scenario", str(path)))
    assert scenario.name == "mine"
    assert [t.name for t in scenario.tasks] == ["a", "b"]
    assert hearing.trigger_words == ["flower", "triangle"]
