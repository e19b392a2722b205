"""The Rerun recorder, read back with rerun.chunk.RrdReader (no viewer)."""

import collections
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

os.environ.setdefault("RERUN_ANALYTICS", "off")

from imitlang.io.recording import Recorder, palette, save_blueprint  # noqa: E402
from imitlang.learning.demonstration import Demonstration  # noqa: E402
from imitlang.learning.framing import FRAMINGS  # noqa: E402
from imitlang.learning.grouping import GroupingState  # noqa: E402

RERUN = str(Path(sys.executable).parent / "rerun")


def read(path):
    """Rows per entity and the values of each integer timeline per entity."""
    from rerun.chunk import RrdReader

    rows, times = collections.Counter(), collections.defaultdict(set)
    for chunk in RrdReader(str(path)).stream():
        rows[chunk.entity_path] += chunk.num_rows
        batch = chunk.to_record_batch()
        for i, field in enumerate(batch.schema):
            if field.metadata and field.metadata.get(b"rerun:kind") == b"index" and str(field.type) == "int64":
                times[(chunk.entity_path, field.name)].update(batch.column(i).to_pylist())
    return rows, times


def _demos(n=4):
    rng = np.random.default_rng(1)
    return [Demonstration(np.cumsum(rng.normal(size=(30, 2)) * 0.05, axis=0), rng.normal(size=2),
                          rng.uniform(size=3), id=f"demo-{i}") for i in range(n)]


def test_palette_is_stable():
    assert palette([0, 1, 0]).shape == (3, 3)
    assert (palette([0]) == palette([20])).all()


def test_disabled_recorder_writes_nothing(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # anything it wrote by a relative path would land here
    rec = Recorder("x", None)
    rec.demonstrations(_demos(2), FRAMINGS[:2])
    rec.grouping_state(GroupingState(0, np.ones((2, 2)), np.zeros(2), np.ones(2), np.ones((2, 2))))
    rec.episode_end(0, 1, 1, np.zeros((2, 2)))
    rec.close()
    assert not rec.enabled and not hasattr(rec, "rec")
    assert list(tmp_path.iterdir()) == []


def test_grouping_and_episode_read_back(tmp_path):
    demos = _demos()
    path = tmp_path / "learner.rrd"
    rec = Recorder("run-x", path)
    rec.demonstrations(demos, FRAMINGS[:2])
    rng = np.random.default_rng(0)
    for step in range(6):
        m = rng.dirichlet(np.ones(4), size=4)
        rec.grouping_state(GroupingState(step, m, rng.uniform(size=4), m.sum(axis=0), np.ones((4, 2))))
    rec.grouping_result("**4 tasks**", 5)
    p = np.cumsum(np.full((11, 2), 0.01), axis=0)
    for tick in range(10):
        rec.prediction(0, tick, tick, p[tick], np.array([1.0, 0.0]), 0.01, rng.normal(size=(30, 2)))
        rec.robot_tick(0, tick, tick, p[: tick + 2], [0.5, 0.5])
    rec.episode_end(0, 10, 10, p)
    rec.result(0, 10, 10, "ok", {"success": True, "laps": 2.0, "reproduction_error": None})
    rec.close()

    rows, times = read(path)
    assert rows["/grouping/memberships"] == 6
    assert times[("/grouping/memberships", "grouping_step")] == set(range(6))
    assert rows["/grouping/framing_object/demos"] == 7  # static strips + one colour row per step
    assert rows["/reproduction/neighbours"] == 10
    assert times[("/reproduction/hand", "tick")] == set(range(10))
    assert rows["/episodes/ep_000/path"] == 1


def test_merged_parts_keep_one_recording_and_the_blueprint(tmp_path):
    a, b = Recorder("run-y", tmp_path / "a.rrd"), Recorder("run-y", tmp_path / "b.rrd")
    a.grouping_result("from a", 0)
    b.robot_tick(0, 0, 0, np.zeros((2, 2)), [0, 0])
    a.close(), b.close()
    save_blueprint(tmp_path / "bp.rrd", "run-y")
    out = tmp_path / "run.rrd"
    env = {**os.environ, "RERUN_ANALYTICS": "off"}
    subprocess.run([RERUN, "rrd", "merge", *(str(tmp_path / f) for f in ("a.rrd", "b.rrd", "bp.rrd")), "-o", str(out)],
                   check=True, env=env, capture_output=True, timeout=60)
    assert subprocess.run([RERUN, "rrd", "verify", str(out)], env=env, capture_output=True, timeout=60).returncode == 0
    rows, _ = read(out)
    assert rows["/grouping/result"] == 1 and rows["/reproduction/hand"] == 1
    printed = subprocess.run([RERUN, "rrd", "print", str(out)], env=env, capture_output=True, text=True, timeout=60)
    assert "Blueprint" in printed.stdout + printed.stderr


def test_group_colours_change_with_the_grouping_step(tmp_path):
    # Static components hide temporal ones in the viewer: the colours of the
    # demonstrations must be temporal only, one set per grouping step.
    from rerun.chunk import RrdReader

    demos = _demos()
    path = tmp_path / "learner.rrd"
    rec = Recorder("run-y", path)
    rec.demonstrations(demos, FRAMINGS[:2])
    for step, labels in enumerate([[0, 0, 1, 1], [0, 1, 2, 3]]):
        m = np.eye(4)[labels]
        rec.grouping_state(GroupingState(step, m, np.zeros(4), m.sum(0), np.ones((4, 2))))
    rec.close()
    static_colours, temporal = False, []
    for chunk in RrdReader(str(path)).stream():
        if chunk.entity_path != "/grouping/framing_absolute/demos":
            continue
        batch = chunk.to_record_batch()
        colours = [n for n in batch.schema.names if n.endswith(":colors")]
        if "grouping_step" in batch.schema.names:
            temporal += batch.column(batch.schema.names.index(colours[0])).to_pylist()
        elif colours:
            static_colours = True
    assert not static_colours
    assert len(temporal) == 2 and temporal[0] != temporal[1]


def test_load_refuses_what_is_not_a_recording_in_one_line(tmp_path):
    from imitlang.cli import main
    from imitlang.io.recording import load

    bad = tmp_path / "notes.rrd"
    bad.write_text("not a recording")
    with pytest.raises(ValueError, match="notes.rrd is not a Rerun recording"):
        load(bad)
    with pytest.raises(ValueError, match="no such file"):
        load(tmp_path / "missing.rrd")
    assert main(["inspect", str(bad)]) == 2
