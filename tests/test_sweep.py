"""Sweeps over random task sets: rows, resuming, plots, and the same sweep on a Dask cluster."""

import csv
import os
import socket
import subprocess
import sys
import time

import pytest
from deployment import stop_groups

from imitlang.cli import main
from imitlang.evaluation.sweep import Run, grid, rates, read_rows

SMALL = ["--tasks", "2", "--demos-per-task", "2", "--noise", "1", "--scenes-per-task", "1"]


def test_the_grid_is_every_combination_and_a_run_draws_the_same_set_for_every_noise():
    runs = grid([2, 3], [2, 4], [0.5, 1.0], range(3), ["default", "paper"])
    assert len(runs) == 2 * 2 * 2 * 3 * 2 and len({r.key for r in runs}) == len(runs)
    quiet, shaky = Run(3, 2, 0.5, "default", "oracle", 7).scenario(), Run(3, 2, 2.0, "paper", "oracle", 7).scenario()
    assert quiet.tasks == shaky.tasks and quiet.noise.tremor * 4 == pytest.approx(shaky.noise.tremor)


def test_rates_pool_the_rows_of_each_value():
    rows = [{"variant": "default", "method": "grouping", "tasks": 3, "perfect": p, "framings_correct": 3,
             "framings_total": 3, "speech_relevance_correct": 2, "speech_relevance_total": 3,
             "selection_correct": s, "selection_total": 4, "reproduction_success": s, "reproduction_total": 4}
            for p, s in [(1, 4), (0, 2)]]
    cell = rates(rows, "tasks")["default"][3]
    assert cell == {"runs": 2, "perfect": 0.5, "framing": 1.0, "speech_relevance": 4 / 6, "selection": 0.75,
                    "reproduction": 0.75}


@pytest.mark.slow
def test_a_sweep_writes_rows_plots_and_resumes(tmp_path, capsys):
    out = tmp_path / "sweep"
    assert main(["sweep", *SMALL, "--seeds", "0-1", "--out", str(out), "--jobs", "2"]) == 0
    rows = read_rows(out / "runs.csv")
    assert sorted(r["seed"] for r in rows) == [0, 1]
    assert all(r["selection_total"] == 2 and r["framings_total"] == 2 for r in rows)
    for name in ("vs_tasks.png", "vs_demos_per_task.png", "vs_noise.png", "summary.json"):
        assert (out / name).stat().st_size > 0
    # a rerun with one more seed runs only that seed
    assert main(["sweep", *SMALL, "--seeds", "0-2", "--out", str(out), "--jobs", "1"]) == 0
    assert sorted(r["seed"] for r in read_rows(out / "runs.csv")) == [0, 1, 2]
    assert "3 runs" in capsys.readouterr().err


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_the_same_sweep_runs_on_a_dask_scheduler_with_two_workers(tmp_path):
    pytest.importorskip("distributed")
    port = _free_port()
    dask = [sys.executable, "-m", "distributed.cli.dask_scheduler"]
    env = {**os.environ, "RERUN_ANALYTICS": "off", "DASK_DISTRIBUTED__WORKER__DAEMON": "False"}
    procs = [subprocess.Popen([*dask, "--host", "127.0.0.1", "--port", str(port), "--dashboard-address", ":0",
                               "--no-show"], env=env, start_new_session=True,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        address = f"tcp://127.0.0.1:{port}"
        for _ in range(2):
            procs.append(subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", address,
                                           "--nthreads", "1", "--nworkers", "1", "--host", "127.0.0.1",
                                           "--dashboard-address", ":0", "--no-nanny"], env=env,
                                          start_new_session=True, stdout=subprocess.DEVNULL,
                                          stderr=subprocess.DEVNULL))
        out = tmp_path / "cluster"
        done = subprocess.run([sys.executable, "-m", "imitlang", "sweep", *SMALL, "--seeds", "0-1", "--out", str(out),
                               "--scheduler", address], env=env, capture_output=True, text=True, timeout=300)
        assert done.returncode == 0, done.stderr[-2000:]
        with open(out / "runs.csv") as f:
            rows = list(csv.DictReader(f))
        assert sorted(int(r["seed"]) for r in rows) == [0, 1]
        local = tmp_path / "local"
        assert main(["sweep", *SMALL, "--seeds", "0-1", "--out", str(local), "--jobs", "1"]) == 0
        same = ("tasks_found", "ari", "selection_correct", "reproduction_success")
        by_seed = {r["seed"]: r for r in read_rows(local / "runs.csv")}
        for r in read_rows(out / "runs.csv"):
            assert all(r[k] == by_seed[r["seed"]][k] for k in same)
    finally:
        stop_groups(list(reversed(procs)), 20.0)
    time.sleep(0.1)


@pytest.mark.slow
def test_a_corner_of_the_grid_selects_and_reproduces(tmp_path):
    """A corner of the issue's grid (3 tasks x 4 demonstrations, noise 1, three seeds), through the command."""
    out = tmp_path / "corner"
    assert main(["sweep", "--tasks", "3", "--demos-per-task", "4", "--noise", "1", "--seeds", "0-2",
                 "--out", str(out), "--jobs", "2"]) == 0
    rows = read_rows(out / "runs.csv")
    total = lambda k: sum(r[k] for r in rows)  # noqa: E731
    assert total("framings_correct") == total("framings_total")
    assert total("selection_correct") >= 0.9 * total("selection_total")
    assert total("reproduction_success") >= 0.9 * total("reproduction_total")
