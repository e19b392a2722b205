"""The Rerun recorder, read back with rerun.chunk.RrdReader and with imitlang.io.recording.load (no viewer)."""

import collections
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

os.environ.setdefault("RERUN_ANALYTICS", "off")

import rerun as rr  # noqa: E402

from imitlang.io.recording import Recorder, load, palette, save_blueprint  # noqa: E402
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
        for timeline in chunk.timeline_names:
            if str(batch.schema.field(timeline).type) == "int64":
                times[(chunk.entity_path, timeline)].update(batch.column(timeline).to_pylist())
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
        colours = rr.LineStrips2D.descriptor_colors().component
        if colours not in batch.schema.names:
            continue
        if "grouping_step" in chunk.timeline_names:
            temporal += batch.column(colours).to_pylist()
        else:
            static_colours = True
    assert not static_colours
    assert len(temporal) == 2 and temporal[0] != temporal[1]


def test_load_gives_back_what_the_processes_recorded(tmp_path):
    """A learner's and a robot's and a demonstrator's parts, as they log them, read back as arrays."""
    demos = _demos()
    rng = np.random.default_rng(3)
    learner, robot, demonstrator = (Recorder("run-z", tmp_path / f"{role}.rrd")
                                    for role in ("learner", "robot", "demonstrator"))
    learner.demonstrations(demos, FRAMINGS[:2])
    logged = [GroupingState(step, rng.dirichlet(np.ones(4), size=4), rng.uniform(size=4), rng.uniform(size=4),
                            np.ones((4, 2))) for step in range(6)]
    for state in logged:
        learner.grouping_state(state)
    learner.grouping_result("**2 tasks**", 5, labels=[0, 1, 1, 0], framings=["object", "absolute"])
    speech = rng.uniform(size=(4, 3))
    demonstrator.raw_demonstrations([d.id for d in demos], [d.hand for d in demos],
                                    np.array([d.object_position for d in demos]), speech, "oracle")
    paths, neighbours, step = [], {}, 0
    for episode, ticks in enumerate((7, 5)):
        path = np.cumsum(rng.normal(size=(ticks + 1, 2)) * 0.01, axis=0)
        paths.append(path)
        outline = rng.normal(size=(8, 2))
        demonstrator.ideal_shape(episode, step, outline)
        learner.selection(episode, step, "task", task=1 - episode, framing=["absolute", "object"][episode])
        for tick in range(ticks):
            neighbours[episode, tick] = rng.normal(size=(30, 2))
            learner.prediction(episode, tick, step + tick, path[tick], np.array([1.0, 0.0]), 0.01,
                               neighbours[episode, tick])
            robot.robot_tick(episode, tick, step + tick, path[: tick + 2], [0.5, -0.5 * episode])
        robot.episode_end(episode, ticks, step + ticks, path)
        demonstrator.result(episode, ticks, step + ticks, "done", {"success": episode == 0, "laps": 2.0 - episode,
                                                                  "reproduction_error": None, "shape": "a"})
        step += ticks + 1
    for part in (learner, robot, demonstrator):
        part.close()
    out = tmp_path / "run.rrd"
    subprocess.run([RERUN, "rrd", "merge", *(str(tmp_path / f"{role}.rrd") for role in ("learner", "robot",
                    "demonstrator")), "-o", str(out)], check=True, capture_output=True, timeout=60,
                   env={**os.environ, "RERUN_ANALYTICS": "off"})

    run = load(out)
    assert np.allclose(run.memberships, [s.memberships for s in logged], atol=1e-7)  # float32 in the recording
    assert np.allclose(run.tension, [s.tension for s in logged]) and np.allclose(run.mass, [s.mass for s in logged])
    assert run.labels.tolist() == [0, 1, 1, 0] and run.framings == ["object", "absolute"]
    assert run.demonstration_ids == [d.id for d in demos]
    assert all(np.allclose(a, d.hand) for a, d in zip(run.demonstrations, demos))
    assert np.allclose(run.objects, [d.object_position for d in demos])
    assert np.allclose(run.speech, speech, atol=1e-7) and sorted(run.framed) == ["absolute", "object"]
    assert [e.episode for e in run.episodes] == [0, 1]
    for e, path, ticks in zip(run.episodes, paths, (7, 5)):
        assert np.allclose(e.path, path) and e.selected_task == 1 - e.episode
        assert e.framing == ["absolute", "object"][e.episode]
        assert np.allclose(e.object_position, [0.5, -0.5 * e.episode]) and e.ideal_shape.shape == (9, 2)
        assert sorted(e.neighbours) == list(range(ticks))
        assert all(np.allclose(e.neighbours[t], neighbours[e.episode, t]) for t in range(ticks))
    assert run.episodes[0].score["success"] is True and run.episodes[1].score["laps"] == 1.0
    assert np.isnan(run.episodes[0].score["reproduction_error"]) and run.episodes[1].score["shape"] == "a"
    assert run.arrivals == {}


def test_load_keeps_a_teaching_sessions_last_grouping_and_every_arrival(tmp_path):
    """Regroupings one after the other on grouping_step (a teaching session) and by arrival (incremental)."""
    path = tmp_path / "learner.rrd"
    rec = Recorder("run-t", path)
    rng = np.random.default_rng(4)
    step = 0
    for arrival in (2, 3):
        rec.demonstrations(_demos(arrival), FRAMINGS[:2])
        for k in range(4):
            m = rng.dirichlet(np.ones(arrival), size=arrival)
            state = GroupingState(k, m, np.zeros(arrival), m.sum(axis=0), np.ones((arrival, 2)))
            rec.grouping_state(GroupingState(step, m, state.tension, state.mass, state.framing_preference))
            rec.arrival_state(arrival, state)
            step += 1
    last = m
    rec.close()
    run = load(path)
    assert run.memberships.shape == (4, 3, 3) and np.allclose(run.memberships[-1], last, atol=1e-7)
    assert sorted(run.arrivals) == [2, 3] and run.arrivals[2].shape == (4, 2, 2) and run.arrivals[3].shape == (4, 3, 3)
    assert np.allclose(run.arrivals[3][-1], last, atol=1e-7)
    assert run.episodes == [] and run.labels is None


def test_load_refuses_what_is_not_a_recording_in_one_line(tmp_path):
    from imitlang.cli import main

    bad = tmp_path / "notes.rrd"
    bad.write_text("not a recording")
    with pytest.raises(ValueError, match="notes.rrd is not a Rerun recording"):
        load(bad)
    with pytest.raises(ValueError, match="no such file"):
        load(tmp_path / "missing.rrd")
    assert main(["inspect", str(bad)]) == 2
