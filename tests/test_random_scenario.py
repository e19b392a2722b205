"""Random task sets: valid by construction, their rules checked, and every task demonstrable."""

import json

import numpy as np
import pytest

from imitlang.cli import main
from imitlang.evaluation.scoring import shape_quality
from imitlang.world.hand_paths import demonstrate, object_for_task, sample_region
from imitlang.world.ideal_shape import IdealShape
from imitlang.world.random_scenario import problems, random_scenario
from imitlang.world.scenario import Scenario, load_scenario


@pytest.mark.parametrize("n_tasks", [1, 3, 5, 8, 10])
def test_many_random_sets_are_valid_and_keep_their_rules(n_tasks):
    kinds = set()
    for seed in range(25):
        scenario = random_scenario(n_tasks, np.random.default_rng(seed), demos_per_task=3, noise=1.5)
        again = Scenario.model_validate(json.loads(scenario.to_json()))  # a valid file, read back the same
        assert again == scenario
        assert len(scenario.tasks) == n_tasks and problems(scenario) == []
        assert all(t.demonstrations == 3 for t in scenario.tasks)
        assert scenario.speech.prototypes == max(len(scenario.trigger_words), 2)
        for t in scenario.tasks:
            kinds.add("word" if t.trigger_word else "hand" if t.hand_start else "object")
    if n_tasks >= 5:
        assert kinds == {"word", "hand", "object"}


def test_the_same_seed_draws_the_same_set():
    a = random_scenario(6, np.random.default_rng(11))
    assert a == random_scenario(6, np.random.default_rng(11))
    assert a != random_scenario(6, np.random.default_rng(12))


def test_every_task_of_random_sets_is_demonstrated_as_its_own_shape():
    """Each demonstration traces its task's ideal shape the demonstrated way (the measure the scenes use)."""
    rng = np.random.default_rng(0)
    measures = set()
    for seed in range(6):
        scenario = random_scenario(5, np.random.default_rng(seed))
        for task in scenario.tasks:
            obj = object_for_task(task, rng)
            positions = demonstrate(task, sample_region(scenario.hand_start_of(task), rng), obj, scenario.noise, rng)
            shape = IdealShape.in_scene(task, obj)
            measures.add(shape.measure)
            assert shape_quality(shape, positions).success, (seed, task)
    assert measures == {"winding", "progress", "stroke"}


def test_problems_name_what_breaks_the_rules():
    scenario = random_scenario(4, np.random.default_rng(3))
    t0, t1 = scenario.tasks[:2]
    twin = t0.model_copy(update={"name": "twin", "trigger_word": t1.trigger_word or "flower"})
    same_word = scenario.model_copy(update={"tasks": [t0, twin.model_copy(update={"trigger_word": "x"}),
                                                     twin.model_copy(update={"name": "twin2", "trigger_word": "x",
                                                                             "center": (9.0, 9.0)})]})
    found = problems(same_word)
    assert any("repeat" in p for p in found) and any("same motor primitive" in p for p in found)


def test_scenario_random_command_writes_a_scenario_file(tmp_path, capsys):
    assert main(["scenario", "random", "--tasks", "4", "--demos-per-task", "2", "--seed", "5"]) == 0
    path = tmp_path / "set.json"
    path.write_text(capsys.readouterr().out)
    scenario = load_scenario(str(path))
    assert len(scenario.tasks) == 4 and scenario.name == "random-4x2-seed5"
    with pytest.raises(SystemExit):
        main(["scenario", "random", "--tasks", "0"])
