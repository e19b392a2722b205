"""The ``imitlang`` command as a user meets it: what it loads, what it installs, how it refuses."""

import importlib.metadata
import json
import subprocess
import sys

import pytest

from imitlang.cli import build_parser, main
from imitlang.world.scenario import load_scenario


def test_building_the_parser_loads_neither_zenoh_nor_rerun(tmp_path):
    code = ("import sys, imitlang.cli as c; c.build_parser(); "
            "assert 'zenoh' not in sys.modules and 'rerun' not in sys.modules, "
            "[m for m in ('zenoh', 'rerun') if m in sys.modules]")
    done = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr


def test_the_only_top_level_name_installed_is_imitlang(tmp_path):
    top = importlib.metadata.distribution("imitlang").read_text("top_level.txt").split()
    assert top == ["imitlang"]
    # the services come as imitlang.services, and no package named "services" is importable
    code = "import importlib.util as u; assert u.find_spec('services') is None; import imitlang.services.bus"
    done = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr


def test_every_command_is_there():
    commands = build_parser()._subparsers._group_actions[0].choices
    assert {"evaluate", "bench", "scenario", "run", "router", "learner", "robot", "demonstrator",
            "status"} <= set(commands)


@pytest.mark.parametrize("argv, option", [
    (["evaluate", "--seeds", "3-1"], "--seeds"),
    (["evaluate", "--seeds", "-2"], "--seeds"),
    (["run", "--seed", "-1"], "--seed"),
    (["evaluate", "--variant", "best"], "--variant"),
])
def test_a_bad_option_is_one_line_naming_it(argv, option, capsys):
    with pytest.raises(SystemExit) as exit_:
        main(argv)
    assert exit_.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert option in err


def test_evaluate_a_small_scenario_end_to_end(tmp_path, capsys):
    """Two tasks, three demonstrations each, one short scene each, through the command and its JSON."""
    data = json.loads(load_scenario("paper2010").to_json())
    data["tasks"] = [dict(t, demonstrations=3) for t in data["tasks"] if t["name"] in ("b", "e")]
    data.update(name="small", reproduction_scenes_per_task=1, reproduction_ticks=60)
    scenario = tmp_path / "small.json"
    scenario.write_text(json.dumps(data))
    out = tmp_path / "out.json"
    assert main(["evaluate", "--scenario", str(scenario), "--seeds", "0-1", "--speech", "oracle", "--jobs", "1",
                 "--json", str(out)]) == 0
    results = json.loads(out.read_text())
    assert results["scenario"] == "small" and results["speech"]["ablation"] is True
    assert [s["seed"] for s in results["seeds"]] == [0, 1]
    for s in results["seeds"]:
        assert s["selection_total"] == 2 and len(s["episodes"]) == 2 and s["framings_total"] == 2
        assert s["tasks_found"] >= 1 and len(s["tasks"]) == 2
    assert results["summary"]["seeds"] == 2
    printed = capsys.readouterr().out
    assert "ORACLE ablation" in printed and "perfect grouping" in printed
