"""The distributed experiment over a real local router with real processes.

``imitlang run`` for one seed (on a copy of paper2010 with one reproduction
scene per task, to keep the suite short), read back from its ``.rrd`` with
``rerun.chunk.RrdReader``, and compared with the single-process
``run_seed``; plus a role that rejects malformed input and keeps serving.
"""

import collections
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from deployment import GROUPING_STATES, CpuHogs

from imitlang.evaluation.records import RunRecord, read_json

os.environ.setdefault("RERUN_ANALYTICS", "off")

ROOT = Path(__file__).resolve().parents[1]
RERUN = str(Path(sys.executable).parent / "rerun")
SEED = 0
ENV = {**os.environ, "RERUN_ANALYTICS": "off"}


@pytest.fixture(scope="module")
def run(tmp_path_factory, scenario_file):
    """One whole ``imitlang run`` from another folder, with relative paths: (out dir, run id, exit code,
    seconds, output)."""
    caller = tmp_path_factory.mktemp("caller")
    (caller / "short.json").write_text(scenario_file.read_text())
    started = time.monotonic()
    done = subprocess.run(
        [sys.executable, "-m", "imitlang", "run", "--scenario", "short.json", "--seed", str(SEED),
         "--speech", "oracle", "--out", "recordings", "--run-id", "itest", "--timeout", "240"],
        cwd=caller, env=ENV, capture_output=True, text=True, timeout=300)
    return caller / "recordings", "itest", done.returncode, time.monotonic() - started, done.stdout + done.stderr


def _record(path: Path) -> RunRecord:
    """The demonstrator's results file, read as the record it must be."""
    return read_json(RunRecord, path)


def test_run_finds_the_tasks_and_leaves_both_files(run):
    out, run_id, code, seconds, output = run
    assert code == 0, output[-3000:]
    record = _record(out / f"{run_id}.json")
    assert record.tasks_found == 5 and record.ari == 1.0
    assert {p.role for p in record.processes} == {"demonstrator", "learner", "robot"}
    assert len({p.pid for p in record.processes}) == 3
    assert len(record.episodes) == 5 and record.episodes_redone == 0
    verify = subprocess.run([RERUN, "rrd", "verify", str(out / f"{run_id}.rrd")], env=ENV, capture_output=True,
                            timeout=60)
    assert verify.returncode == 0, verify.stderr
    assert not (out / f"{run_id}.parts").exists()
    assert (out / f"{run_id}.data" / "learner" / "learned.json").exists()  # the run's data folder, in the caller's
    assert "ARI 1.000" in output
    written = (out / f"{run_id}.json").stat().st_mtime
    moments = [record.moments[name] for name in ("teaching", "grouping", "reproduction", "write_out")]
    assert moments == sorted(moments) and written - seconds < moments[0] and moments[-1] <= written, record.moments


def test_no_process_is_left_behind(run):
    out, run_id, code, _, output = run
    from deployment import pids_matching

    assert pids_matching(f"--run {run_id}") == []
    assert pids_matching(f"imitlang router .*{run_id}") == []


def test_recording_holds_every_grouping_step_and_episode(run):
    from rerun.chunk import RrdReader

    out, run_id, code, _, output = run
    assert code == 0, output[-3000:]
    record = _record(out / f"{run_id}.json")
    rows = collections.Counter()
    steps, ticks = set(), collections.defaultdict(set)
    for chunk in RrdReader(str(out / f"{run_id}.rrd")).stream():
        rows[chunk.entity_path] += chunk.num_rows
        batch = chunk.to_record_batch()
        names = batch.schema.names
        if chunk.entity_path == "/grouping/memberships":
            steps.update(batch.column(names.index("grouping_step")).to_pylist())
            data = batch.column(names.index("Tensor:data")).to_pylist()
            assert all(d is not None for d in data)
        if chunk.entity_path == "/reproduction/hand":
            eps = batch.column(names.index("episode")).to_pylist()
            tks = batch.column(names.index("tick")).to_pylist()
            for e, t in zip(eps, tks):
                ticks[e].add(t)
            for e in set(eps):  # each episode also has a timeline of its own
                own = batch.column(names.index(f"episode_{e:02d}")).to_pylist()
                assert [t for t, ep in zip(own, eps) if ep == e] == [t for t, ep in zip(tks, eps) if ep == e]
    assert steps == set(range(GROUPING_STATES))  # every state of the grouping
    for path in ("/grouping/tension", "/grouping/mass", "/grouping/framing_absolute/demos",
                 "/grouping/framing_object/demos"):
        assert rows[path] >= GROUPING_STATES, path
    for e in record.episodes:
        n = e.episode
        assert ticks[n] == set(range(e.ticks)), n
        assert rows[f"/episodes/ep_{n:03d}/path"] == 1
        assert rows[f"/episodes/ep_{n:03d}/score"] == 1
    assert rows["/reproduction/neighbours"] == sum(e.ticks for e in record.episodes)
    assert rows["/reproduction/selection"] == len(record.episodes)


def _same_as(record: RunRecord, reference) -> None:
    """The distributed run's record is the single-process one, field by field, with each episode run once."""
    assert record.model_dump(include=set(type(reference).model_fields) - {"episodes"}) == reference.model_dump(
        exclude={"episodes"})
    assert [e.model_dump(exclude={"attempts"}) for e in record.episodes] == [e.model_dump() for e in reference.episodes]
    assert all(e.attempts == 1 for e in record.episodes)


def test_distributed_run_matches_run_seed(run, scenario_file):
    from imitlang.evaluation.experiment import run_seed
    from imitlang.evaluation.oracle import OracleHearing
    from imitlang.learning.multitask_learner import learner_config
    from imitlang.world.scenario import load_scenario

    out, run_id, code, _, output = run
    assert code == 0, output[-3000:]
    record = _record(out / f"{run_id}.json")
    scenario = load_scenario(str(scenario_file))
    reference = run_seed(scenario, SEED, learner_config("default"), OracleHearing(scenario.trigger_words))
    _same_as(record, reference)


def test_with_audio_the_learner_hears_for_itself_and_matches_run_seed_on_a_loaded_machine(tmp_path, scenario_file):
    """The learner learns the speech prototypes from the environment waveforms and encodes every
    utterance itself, with the same result as the single-process experiment, while two busy processes
    per core run beside it (the long work of the first heard demonstration times out no request)."""
    from imitlang.evaluation.experiment import run_seed
    from imitlang.evaluation.setup import make_hearing
    from imitlang.learning.multitask_learner import learner_config
    from imitlang.world.scenario import load_scenario

    with CpuHogs(per_core=2, seconds=400):
        done = subprocess.run(
            [sys.executable, "-m", "imitlang", "run", "--scenario", str(scenario_file), "--seed", "1",
             "--out", str(tmp_path), "--run-id", "itest-audio", "--timeout", "400"],
            cwd=ROOT, env=ENV, capture_output=True, text=True, timeout=450)
    output = done.stdout + done.stderr
    assert done.returncode == 0, output[-3000:]
    assert "learned 3 speech prototypes from 50 environment sounds" in output
    record = _record(tmp_path / "itest-audio.json")
    scenario = load_scenario(str(scenario_file))
    reference = run_seed(scenario, 1, learner_config("default"), make_hearing(scenario, "audio"))
    _same_as(record, reference)


def test_malformed_input_is_reported_and_the_learner_keeps_serving(tmp_path):
    """A learner alone on a router: garbage on demo/<id> gives error/learner, then status still answers."""
    import socket

    import zenoh

    from imitlang.io.protocol import ErrorMessage, Keys, StatusMessage, decode
    from imitlang.services.bus import client_config

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    endpoint = f"tcp/127.0.0.1:{port}"
    procs = [subprocess.Popen([sys.executable, "-m", "imitlang", "router", "--listen", endpoint, "--lifetime", "60"],
                              cwd=ROOT, env=ENV, start_new_session=True)]
    try:
        procs.append(subprocess.Popen([sys.executable, "-m", "imitlang", "learner", "--connect", endpoint,
                                       "--run", "bad", "--lifetime", "60"], cwd=ROOT, env=ENV, start_new_session=True))
        keys = Keys("bad")
        with zenoh.open(client_config(endpoint, 10000)) as session:
            errors = []
            sub = session.declare_subscriber(keys.error("learner"),
                                             lambda s: errors.append(decode(ErrorMessage, s.payload.to_bytes())))
            deadline = time.monotonic() + 30
            while not any(r.ok for r in session.liveliness().get(keys.alive("learner"), timeout=1.0)):
                assert time.monotonic() < deadline, "learner did not come up"
                time.sleep(0.1)
            replies = list(session.get(keys.demo("demo-x"), payload=b'{"id": "demo-x", "hand": 3}', timeout=5.0))
            assert replies and replies[0].err is not None
            assert "hand" in replies[0].err.payload.to_bytes().decode()
            session.put(keys.robot_state, b"{not json")
            deadline = time.monotonic() + 10
            while len(errors) < 2 and time.monotonic() < deadline:
                time.sleep(0.1)
            time.sleep(0.3)  # and no more than these two come
            assert len(errors) == 2 and "DemonstrationMessage" in errors[0].problem
            assert errors[1].key == keys.robot_state
            status = [decode(StatusMessage, r.ok.payload.to_bytes())
                      for r in session.get(keys.status("learner"), timeout=5.0) if r.ok]
            assert status and status[0].errors == 2 and status[0].role == "learner"
            sub.undeclare()
    finally:
        for p in reversed(procs):
            p.terminate()
            try:
                p.wait(10)
            except subprocess.TimeoutExpired:
                p.kill()


def test_the_recording_read_back_holds_what_the_results_say(run):
    """imitlang.io.recording.load on the merged recording alone gives the run's labels, framings and episodes."""
    from imitlang.io.recording import load

    out, run_id, code, _, output = run
    assert code == 0, output[-3000:]
    record = _record(out / f"{run_id}.json")
    loaded = load(out / f"{run_id}.rrd")
    assert loaded.labels.tolist() == record.labels
    assert len(loaded.framings) == record.tasks_found
    for task in record.tasks:
        assert loaded.framings[task.found_task] == task.framing
    assert loaded.memberships.shape[0] == GROUPING_STATES
    assert abs(loaded.certainty()[-1] - record.certain_fraction) < 1e-3
    assert [e.episode for e in loaded.episodes] == [e.episode for e in record.episodes]
    for got, want in zip(loaded.episodes, record.episodes):
        assert len(got.path) - 1 == want.ticks
        assert got.score["success"] == want.success and got.score["selected_task"] == want.selected_task
        assert got.framing == want.framing
        assert sorted(got.neighbours) == list(range(want.ticks))
        assert got.object_position is not None and got.ideal_shape is not None
    assert loaded.speech.shape == (20, 3) and len(loaded.demonstrations) == 20


def test_inspect_and_report_from_the_recording(run, tmp_path):
    out, run_id, code, _, output = run
    assert code == 0, output[-3000:]
    rrd = out / f"{run_id}.rrd"
    summary_json = tmp_path / "summary.json"
    done = subprocess.run([sys.executable, "-m", "imitlang", "inspect", str(rrd), "--json", str(summary_json)],
                          env=ENV, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    record = _record(out / f"{run_id}.json")
    summary = json.loads(summary_json.read_text())
    assert summary["tasks_found"] == record.tasks_found and summary["labels"] == record.labels
    assert summary["reproduction_success"] == record.reproduction_success / record.reproduction_total
    assert f"{record.tasks_found} tasks found" in done.stdout
    report = tmp_path / "report"
    done = subprocess.run([sys.executable, "-m", "imitlang", "report", str(rrd), str(rrd), "--out", str(report)],
                          env=ENV, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    for name in ("memberships.png", "tasks.png", "reproductions.png", "local_data.png"):
        data = (report / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000, name
        assert f"]({name})" in (report / "report.md").read_text()


def test_an_incremental_run_matches_run_seed_incremental_and_records_each_arrival(tmp_path, scenario_file):
    """imitlang run --incremental: the learner groups the demonstrations as they arrive, in the seed's arrival
    order, with the same result as the single-process incremental experiment; the recording has every arrival."""
    from imitlang.evaluation.experiment import arrival_order, run_seed
    from imitlang.evaluation.oracle import OracleHearing
    from imitlang.io.recording import load
    from imitlang.learning.multitask_learner import learner_config
    from imitlang.world.scenario import load_scenario

    done = subprocess.run(
        [sys.executable, "-m", "imitlang", "run", "--scenario", str(scenario_file), "--seed", "2", "--speech", "oracle",
         "--incremental", "--out", str(tmp_path), "--run-id", "itest-incremental", "--timeout", "240"],
        cwd=ROOT, env=ENV, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, (done.stdout + done.stderr)[-3000:]
    record = _record(tmp_path / "itest-incremental.json")
    scenario = load_scenario(str(scenario_file))
    reference = run_seed(scenario, 2, learner_config("default"), OracleHearing(scenario.trigger_words),
                         incremental=True)
    _same_as(record, reference)
    loaded = load(tmp_path / "itest-incremental.rrd")
    assert sorted(loaded.arrivals) == list(range(2, 21))
    # the recorded demonstrations are in the order they were taught, as the labels are
    assert loaded.demonstration_ids == [f"demo-{i:03d}" for i in arrival_order(2, 20, incremental=True)]
    assert loaded.labels.tolist() == record.labels
