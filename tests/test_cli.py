"""The ``imitlang`` command as a user meets it: every command's parser, a bad option of each refused in one line,
its ``--help``, and where each command really runs (here, or the test named in :data:`RUNS`); what it loads and
what it installs.

:func:`test_every_command_of_the_parser_is_tested` fails when the parser has a command that these tables lack.
"""

import argparse
import importlib.metadata
import json
import re
import socket
import stat
import subprocess
import sys
from pathlib import Path

import pytest

from imitlang.cli import build_parser, main
from imitlang.world.scenario import builtin_scenarios, load_scenario

TESTS = Path(__file__).resolve().parent


def _commands(parser: argparse.ArgumentParser, prefix: str = "") -> list[str]:
    """The parser's commands, a sub-command as ``"scenario show"``."""
    out = []
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                out += _commands(sub, f"{prefix}{name} ") or [f"{prefix}{name}"]
    return out


COMMANDS = _commands(build_parser())

#: A command line of each command, and some of what the parser makes of it.
PARSED = {
    "evaluate": (["evaluate", "--seeds", "0-2,5", "--speech", "oracle", "--method", "kmedoids"],
                 {"seeds": [0, 1, 2, 5], "speech": "oracle", "method": "kmedoids", "jobs": 0, "variant": "default"}),
    "sweep": (["sweep", "--out", "o", "--tasks", "3-4", "--variant", "default,paper"],
              {"tasks": [3, 4], "variant": ["default", "paper"], "demos_per_task": [2, 4, 8], "speech": "oracle"}),
    "bench": (["bench", "--quick"], {"quick": True, "repeat": 20, "json": None}),
    "speech-eval": (["speech-eval", "--seeds", "0-1", "--utterances", "3"], {"seeds": [0, 1], "utterances": 3}),
    "group": (["group", "demos.csv", "--incremental", "--record", "g.rrd"],
              {"file": "demos.csv", "incremental": True, "record": "g.rrd", "seed": 0}),
    "inspect": (["inspect", "a.rrd", "b.rrd"], {"recordings": ["a.rrd", "b.rrd"], "json": None}),
    "report": (["report", "a.rrd"], {"recordings": ["a.rrd"], "out": "report"}),
    "scenario show": (["scenario", "show", "paper2010"], {"name": "paper2010"}),
    "scenario list": (["scenario", "list"], {"scenario_command": "list"}),
    "scenario random": (["scenario", "random", "--tasks", "4"], {"tasks": 4, "demos_per_task": 4, "noise": 1.0}),
    "run": (["run", "--seed", "3", "--run-id", "x"], {"seed": 3, "run_id": "x", "out": "recordings"}),
    "teach": (["teach", "--port", "0"], {"port": 0, "scenario": "paper2010", "out": None, "resume": None}),
    "router": (["router", "--listen", "tcp/127.0.0.1:7000"], {"listen": "tcp/127.0.0.1:7000", "lifetime": None}),
    "learner": (["learner", "--run", "r", "--data-dir", "d"], {"run_id": "r", "data_dir": "d"}),
    "robot": (["robot", "--run", "r"], {"run_id": "r", "resend": 1.0, "connect": "tcp/127.0.0.1:7447"}),
    "demonstrator": (["demonstrator", "--run", "r", "--seed", "2", "--speech", "oracle"],
                     {"seed": 2, "speech": "oracle", "attempts": 5}),
    "teacher": (["teacher", "--run", "r", "--session", "s.zip", "--data-dir", "d"],
                {"session": "s.zip", "port": 8080, "data_dir": "d"}),
    "status": (["status", "--run", "r", "--role", "*"], {"role": "*", "timeout": 5.0, "json": False}),
    "credentials": (["credentials", "--out", "auth"], {"out": "auth", "listen": "tcp/0.0.0.0:7447"}),
}

#: A command line of each command that is refused, and what its one line of error must name.
REFUSED = [
    (["evaluate", "--seeds", "3-1"], "--seeds"),
    (["evaluate", "--seeds", "-2"], "--seeds"),
    (["evaluate", "--variant", "best"], "--variant"),
    (["evaluate", "--scenario", "nowhere.json", "--speech", "oracle"], "nowhere.json"),
    (["sweep", "--out", "o", "--scenes-per-task", "0"], "--scenes-per-task"),
    (["sweep", "--out", "o", "--variant", "best"], "best"),
    (["bench", "--repeat", "0"], "--repeat"),
    (["speech-eval", "--speech", "oracle"], "--speech"),
    (["group", "nowhere.csv"], "nowhere.csv"),
    (["group", "demos.csv", "--variant", "best"], "--variant"),
    (["inspect"], "RUN.rrd"),
    (["inspect", "nowhere.rrd"], "nowhere.rrd"),
    (["report", "nowhere.rrd"], "nowhere.rrd"),
    (["scenario", "show", "nowhere"], "nowhere"),
    (["scenario", "list", "--all"], "--all"),
    (["scenario", "random", "--tasks", "0"], "--tasks"),
    (["run", "--seed", "-1"], "--seed"),
    (["teach", "--port", "x"], "--port"),
    (["router", "--lifetime", "soon"], "--lifetime"),
    (["learner"], "--run"),
    (["robot", "--run", "r", "--resend", "often"], "--resend"),
    (["demonstrator", "--run", "r", "--speech", "loud"], "--speech"),
    (["teacher", "--run", "r", "--variant", "best"], "--variant"),
    (["status", "--run", "r", "--timeout", "x"], "--timeout"),
    (["credentials", "--out", "auth", "--tls-ca", "ca.pem"], "--tls-ca"),
    # a run id is one name: nothing outside --out is touched (issue 24)
    (["run", "--run-id", "../victim"], "--run-id"),
    (["run", "--run-id", "/abs"], "--run-id"),
    (["run", "--run-id", "a/b"], "--run-id"),
    (["run", "--run-id", ""], "--run-id"),
    (["run", "--run-id", ".."], "--run-id"),
    (["teach", "--run-id", "../x"], "--run-id"),
    (["learner", "--run", "."], "--run"),
    (["run", "--grace", "nan"], "--grace"),
    (["run", "--timeout", "inf"], "--timeout"),
    (["run", "--timeout", "nan"], "--timeout"),
    (["teach", "--grace", "-1"], "--grace"),
    (["status", "--run", "r", "--timeout", "inf"], "--timeout"),
    (["router", "--listen", "garbage"], "--listen"),
    (["router", "--listen", "tcp/127.0.0.1:99999"], "--listen"),
    (["status", "--run", "r", "--connect", "tcp/nowhere"], "--connect"),
    (["run", "--out", "/etc/passwd"], "--out"),
    (["run", "--out", "/etc/passwd/inside"], "--out"),
    (["bench", "--json", "/etc/passwd/numbers.json"], "--json"),
    (["credentials", "--out", "/etc/passwd/auth"], "--out"),
    (["teach", "--url-file", "nowhere/url"], "--url-file"),
    (["teach", "--resume", "nowhere"], "--resume"),
    (["teach", "--resume", "."], "--resume"),  # a folder that holds no session
    (["teacher", "--run", "r", "--data-dir", "/etc/passwd"], "--data-dir"),
    (["evaluate", "--json", "."], "--json"),
    (["learner", "--run", "r", "--data-dir", "/etc/passwd"], "--data-dir"),
    (["evaluate", "--seeds", "0-99999999999999999999"], "--seeds"),
    (["scenario", "random", "--tasks", "1000000"], "--tasks"),
    (["sweep", "--out", "o", "--tasks", "3,500"], "--tasks"),
]

#: Where each command really runs: a test here, or the one elsewhere that runs it (not repeated here).
RUNS = {
    "evaluate": "test_cli.py::test_evaluate_a_small_scenario_end_to_end",
    "sweep": "test_sweep.py::test_a_sweep_writes_rows_plots_and_resumes",
    "bench": "test_bench.py::test_tiny_bench_writes_every_number_and_the_plot",
    "speech-eval": "test_speech_sources.py::test_speech_eval_reports_identification",
    "group": "test_recorded.py::test_group_writes_its_json_and_its_recording",
    "inspect": "test_report.py::test_inspect_prints_and_writes_the_summary_and_names_a_missing_file",
    "report": "test_report.py::test_report_writes_four_figures_and_report_md_two_runs_side_by_side",
    "scenario show": "test_scenario.py::test_show_prints_a_file_that_loads_back",
    "scenario list": "test_cli.py::test_scenario_list_names_every_built_in_scenario",
    "scenario random": "test_random_scenario.py::test_scenario_random_command_writes_a_scenario_file",
    "run": "test_services_integration.py::test_run_finds_the_tasks_and_leaves_both_files",
    "teach": "test_teach.py::test_the_page_is_served_only_with_its_token_and_only_as_127_0_0_1",
    "router": "test_faults.py::test_router_stopped_5_s_during_teaching_and_during_reproduction",
    "learner": "test_faults.py::test_learner_killed_mid_teaching_and_restarted",
    "robot": "test_faults.py::test_robot_killed_mid_episode_and_restarted",
    "demonstrator": "test_faults.py::test_learner_killed_mid_teaching_and_restarted",
    "teacher": "test_teach.py::test_the_persons_own_words_become_the_learners_environment",
    "status": "test_faults.py::test_learner_killed_mid_teaching_and_restarted",
    "credentials": "test_cli.py::test_credentials_writes_private_files_for_the_router_and_each_role",
}


def _command(argv: list[str]) -> str:
    """The command an argument list runs (``"scenario show"`` for ``["scenario", "show", ...]``)."""
    return next(c for c in sorted(COMMANDS, key=len, reverse=True) if argv[:len(c.split())] == c.split())


def test_every_command_of_the_parser_is_tested():
    commands = set(COMMANDS)
    assert len(commands) == 19
    for name, tested in (("PARSED", set(PARSED)), ("REFUSED", {_command(a) for a, _ in REFUSED}), ("RUNS", set(RUNS))):
        assert tested == commands, f"{name} lacks {sorted(commands - tested)}, has unknown {sorted(tested - commands)}"


@pytest.mark.parametrize("reference", sorted(set(RUNS.values())))
def test_the_tests_that_run_the_commands_exist(reference):
    file, name = reference.split("::")
    assert re.search(rf"^def {name}\(", (TESTS / file).read_text(), re.MULTILINE), reference


@pytest.mark.parametrize("command", COMMANDS)
def test_a_command_line_of_each_command_parses(command):
    argv, expected = PARSED[command]
    args = build_parser().parse_args(argv)
    assert callable(args.func)
    assert {k: getattr(args, k) for k in expected} == expected


@pytest.mark.parametrize("argv", [[*c.split(), "--help"] for c in COMMANDS], ids=COMMANDS)
def test_help_of_each_command(argv, capsys):
    with pytest.raises(SystemExit) as exit_:
        main(argv)
    assert exit_.value.code == 0
    printed = capsys.readouterr().out
    assert printed.startswith(f"usage: imitlang {' '.join(argv[:-1])} ") and "--help" in printed


def _refusal(argv, capsys, marker):
    """Run ``imitlang ARGV``, require exit status 2; the stderr lines holding ``marker``, and all of stderr."""
    try:
        code = main(argv)
    except SystemExit as exit_:
        code = exit_.code
    assert code == 2
    err = capsys.readouterr().err
    return [line for line in err.splitlines() if marker in line], err


@pytest.mark.parametrize("argv, named", REFUSED, ids=[" ".join(a) for a, _ in REFUSED])
def test_a_bad_option_is_refused_in_one_line_naming_it(argv, named, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # the files named are relative: none of them exists, and nothing is written
    (tmp_path / "demos.csv").write_text("demo,t,x,y\n")
    errors, err = _refusal(argv, capsys, "error:")
    assert len(errors) == 1 and errors[0] == err.strip().splitlines()[-1] and named in errors[0], err
    assert "Traceback" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["demos.csv"]


def test_scenario_list_names_every_built_in_scenario(capsys):
    assert main(["scenario", "list"]) == 0
    names = capsys.readouterr().out.split()
    assert names == list(builtin_scenarios()) and "paper2010" in names
    for name in names:
        load_scenario(name)


def test_credentials_writes_private_files_for_the_router_and_each_role(tmp_path, capsys):
    """The real command in this process (what the files hold: tests/test_security.py)."""
    from imitlang.services.security import ROLES

    out = tmp_path / "auth"
    assert main(["credentials", "--out", str(out), "--listen", "tcp/0.0.0.0:7000"]) == 0
    assert capsys.readouterr().out.startswith(f"wrote {out / 'router.json5'} (the router's: imitlang router --auth ")
    for role in ROLES:
        assert stat.S_IMODE((out / f"{role}.json").stat().st_mode) == 0o600
    assert "tcp/0.0.0.0:7000" in (out / "router.json5").read_text()


def test_evaluate_a_small_scenario_end_to_end(tmp_path, capsys):
    """Two tasks, three demonstrations each, one short scene each, through the command and its JSON; the
    progress bar on stderr."""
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
    printed = capsys.readouterr()
    assert "ORACLE ablation" in printed.out and "perfect grouping" in printed.out
    assert "2/2" in printed.err.split("\r")[-1] and "seed 1 done" in printed.err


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


def test_a_run_id_that_escapes_deletes_nothing_beside_the_output_folder(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for name in ("victim.data", "victim.parts"):  # what out/../victim.* names
        (tmp_path / name).mkdir()
        (tmp_path / name / "kept.txt").write_text("mine")
    with pytest.raises(SystemExit) as exit_:
        main(["run", "--out", "out", "--run-id", "../victim"])
    assert exit_.value.code == 2
    assert "--run-id" in capsys.readouterr().err
    assert all((tmp_path / name / "kept.txt").read_text() == "mine" for name in ("victim.data", "victim.parts"))
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("name, content, argv", [
    ("bad.npz", b"PK\x03\x04 not a zip after all", ["group", "bad.npz"]),
    ("deep.jsonl", b"[" * 100_000 + b"]" * 100_000 + b"\n", ["group", "deep.jsonl"]),
    ("deep.json", b"[" * 100_000 + b"]" * 100_000, ["evaluate", "--scenario", "deep.json", "--speech", "oracle"]),
], ids=["corrupt npz", "jsonl nested 100,000 deep", "scenario nested 100,000 deep"])
def test_a_damaged_input_file_is_one_line_naming_it(name, content, argv, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / name).write_bytes(content)
    errors, err = _refusal(argv, capsys, "error")
    assert len(errors) == 1 and name in errors[0] and "Traceback" not in err, err


def test_status_with_no_router_is_one_line_naming_the_endpoint():
    with socket.socket() as s:  # a port nothing listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    done = subprocess.run([sys.executable, "-m", "imitlang", "status", "--run", "r", "--connect",
                           f"tcp/127.0.0.1:{port}", "--timeout", "1"], capture_output=True, text=True, timeout=60)
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 1 and len(lines) == 1, done.stderr
    assert f"tcp/127.0.0.1:{port}" in lines[0] and "--connect" in lines[0]
