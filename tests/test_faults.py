"""Faults survived: real processes and a real router, killed, stopped and started again.

Each test runs the experiment of one seed (paper2010 with one scene per
task, oracle speech: these faults are not about hearing) on a secured
deployment (:mod:`deployment`), injects its fault while the run goes on,
starts the killed role again as a supervisor would, and checks that the
results equal the undisturbed single-process run of the same seed in
grouping, selections and reproduction outcomes, with the interrupted
episodes counted as redone. No process may be left behind.
"""

import json
import signal
import subprocess
import sys
import time

import pytest
from deployment import ENV, ROOT, Deployment, pids_matching, same_results

SEED = 0


def complete_and_equal(deployment: Deployment, undisturbed: dict) -> dict:
    code, record = deployment.finish()
    assert code == 0, deployment.output()[-4000:]
    assert record["status"] == "complete"
    assert same_results(record, undisturbed) == [], deployment.output()[-4000:]
    return record


def test_learner_killed_mid_teaching_and_restarted(tmp_path, scenario_file, undisturbed):
    with Deployment(tmp_path, scenario_file, SEED) as d:
        d.start_all()
        d.wait_for("learner", "(3 of 20)", 90)
        d.kill("learner")
        time.sleep(1.0)
        d.start("learner")
        d.wait_for("learner", "restored from", 60)
        status = d.status("learner")  # imitlang status --auth, with the status credentials
        assert status is not None and status["role"] == "learner" and status["demonstrations"] >= 3, d.status_error
        record = complete_and_equal(d, undisturbed)
        assert record["episodes_redone"] == 0
        assert d.status("learner") is None  # the learner has stopped with the run


def test_learner_killed_after_grouping_and_restarted(tmp_path, scenario_file, undisturbed):
    with Deployment(tmp_path, scenario_file, SEED) as d:
        d.start_all()
        d.wait_for("demonstrator", "episode 0:", 120)
        d.kill("learner")
        time.sleep(1.0)
        d.start("learner")
        record = complete_and_equal(d, undisturbed)
        assert "found 5 tasks" in d.output().split("restored from")[-1]  # grouped again from its data folder
        assert record["episodes_redone"] >= 1


def test_robot_killed_mid_episode_and_restarted(tmp_path, scenario_file, undisturbed):
    with Deployment(tmp_path, scenario_file, SEED) as d:
        d.start_all()
        d.wait_for_episode("robot", 2, 120)
        time.sleep(0.1)  # in episode 2 (580 ticks)
        d.kill("robot")
        time.sleep(1.0)
        d.start("robot")
        record = complete_and_equal(d, undisturbed)
        assert record["episodes"][2]["attempts"] >= 2


def test_router_stopped_5_s_during_teaching_and_during_reproduction(tmp_path, scenario_file, undisturbed):
    with Deployment(tmp_path, scenario_file, SEED) as d:
        d.start_all()
        d.wait_for("learner", "(3 of 20)", 90)
        d.kill("router")
        time.sleep(5.0)
        d.start("router")
        d.wait_for_episode("robot", 2, 120)
        time.sleep(0.1)  # in episode 2 (580 ticks)
        d.kill("router")
        time.sleep(5.0)
        d.start("router")
        record = complete_and_equal(d, undisturbed)
        assert record["episodes"][2]["attempts"] >= 2


def _paused(deployment: Deployment, role: str, seconds: float) -> None:
    deployment.signal(role, signal.SIGSTOP)
    time.sleep(seconds)
    deployment.signal(role, signal.SIGCONT)


@pytest.mark.parametrize("taught, reproducing", [(("learner", 12.0), ("robot", 25.0)),
                                                  (("learner", 25.0), ("learner", 12.0))],
                         ids=["learner 12 s taught, robot 25 s reproducing", "learner 25 s taught, 12 s reproducing"])
def test_a_role_paused_shorter_than_the_grace_changes_nothing(tmp_path, scenario_file, undisturbed, taught,
                                                              reproducing):
    with Deployment(tmp_path, scenario_file, SEED, grace=30.0) as d:
        d.start_all()
        d.wait_for("learner", "(3 of 20)", 90)
        _paused(d, *taught)
        d.wait_for_episode("robot", 1, 120)
        _paused(d, *reproducing)
        record = complete_and_equal(d, undisturbed)
        assert record["requests_asked_again"] >= 1  # what was sent during the pauses was asked again


def test_a_fault_longer_than_the_grace_ends_the_run_and_keeps_the_finished_episodes(tmp_path, scenario_file,
                                                                                      undisturbed):
    with Deployment(tmp_path, scenario_file, SEED, grace=4.0) as d:
        d.start_all()
        d.wait_for("demonstrator", "episode 1:", 120)
        d.kill("robot")  # and never started again
        started = time.monotonic()
        code, record = d.finish(120)
        assert code == 1
        assert time.monotonic() - started < 60
        assert record["status"] == "failed" and "robot" in record["reason"]
        finished = record["episodes"]
        assert len(finished) >= 2
        assert [e["ticks"] for e in finished] == [e["ticks"] for e in undisturbed["episodes"][:len(finished)]]


def _pids_of_run(run_id: str) -> list[str]:
    return pids_matching(f"--run {run_id}") + pids_matching(f"imitlang router .*{run_id}")


class Launched:
    """``imitlang run`` as a process whose progress lines the test reads."""

    def __init__(self, out, scenario_file, run_id: str) -> None:
        self.run_id = run_id
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "imitlang", "run", "--scenario", str(scenario_file), "--seed", str(SEED), "--speech",
             "oracle", "--out", str(out), "--run-id", run_id, "--timeout", "240"],
            cwd=ROOT, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        self.lines: list[str] = []

    def read_until(self, text: str, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        for line in self.proc.stdout:
            self.lines.append(line)
            if text in line:
                return
            assert time.monotonic() < deadline, f"no '{text}' within {timeout} s"
        raise AssertionError(f"the run ended before '{text}':\n{''.join(self.lines)[-3000:]}")

    def rest(self, timeout: float = 240) -> str:
        out, _ = self.proc.communicate(timeout=timeout)
        return "".join(self.lines) + out


def test_imitlang_run_restarts_a_killed_learner(tmp_path, scenario_file, undisturbed):
    run = Launched(tmp_path, scenario_file, "restart-learner")
    run.read_until("(5 of 20)", 120)
    learner = pids_matching("imitlang learner .*--run restart-learner")
    assert len(learner) == 1
    subprocess.run(["kill", "-KILL", learner[0].split()[0]], check=True)
    output = run.rest()
    assert run.proc.returncode == 0, output[-4000:]
    assert "restarted: learner 1 times" in output
    record = json.loads((tmp_path / "restart-learner.json").read_text())
    assert same_results(record, undisturbed) == []
    assert _pids_of_run("restart-learner") == []


def test_no_process_outlives_a_launcher_killed_with_sigkill(tmp_path, scenario_file):
    run = Launched(tmp_path, scenario_file, "orphans")
    run.read_until("(3 of 20)", 120)
    assert len(_pids_of_run("orphans")) == 4  # the router and the three roles
    run.proc.kill()
    run.proc.wait(10)
    deadline = time.monotonic() + 10
    while _pids_of_run("orphans") and time.monotonic() < deadline:
        time.sleep(0.2)
    assert _pids_of_run("orphans") == []


def _interrupted(folder, scenario_file, run_id: str, after: str, signum: signal.Signals) -> dict:
    """``imitlang run`` sent ``signum`` once it printed ``after``: its results, checked for what every interrupted
    run leaves (exit 130, ``status: interrupted`` naming the signal, no parts folder, no process)."""
    run = Launched(folder, scenario_file, run_id)
    run.read_until(after, 120)
    run.proc.send_signal(signum)
    output = run.rest(60)
    assert run.proc.returncode == 130, output[-4000:]
    record = json.loads((folder / f"{run_id}.json").read_text())
    assert record["status"] == "interrupted" and record["reason"] == f"interrupted by {signum.name}"
    assert not (folder / f"{run_id}.parts").exists() and not (folder / f"{run_id}.data" / "auth").exists()
    assert _pids_of_run(run_id) == []
    return record


def test_sigint_of_imitlang_run_writes_the_finished_episodes_and_removes_the_parts(tmp_path, scenario_file,
                                                                                     undisturbed):
    finished = _interrupted(tmp_path, scenario_file, "interrupted", "episode 0:", signal.SIGINT)["episodes"]
    assert len(finished) >= 1
    assert [(e["selected_task"], e["ticks"]) for e in finished] == [
        (e["selected_task"], e["ticks"]) for e in undisturbed["episodes"][:len(finished)]]


def test_sigterm_of_imitlang_run_while_teaching_says_interrupted(tmp_path, scenario_file):
    assert _interrupted(tmp_path, scenario_file, "terminated", "(3 of 20)", signal.SIGTERM)["episodes"] == []
