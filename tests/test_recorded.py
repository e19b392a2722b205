"""Demonstrations from files: the three formats, their errors, units and sampling rate, real handwriting."""

import json
from pathlib import Path

import numpy as np
import pytest

from imitlang.cli import main
from imitlang.io.demonstration_files import RecordingError, group_recorded, read_demonstrations
from imitlang.learning.multitask_learner import learner_config

LETTERS = (Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "letters").resolve()


def _strokes(rng, n_per_task=3):
    """Three kinds of hand path: a circle one way, a zig-zag, a square the other way; uneven speed, pixel grid."""
    paths, labels = [], []
    for kind in ("circle", "zigzag", "square"):
        for _ in range(n_per_task):
            s = np.cumsum(rng.uniform(0.5, 1.5, size=int(rng.integers(120, 200))))
            s = s / s[-1]
            if kind == "circle":
                xy = np.c_[np.cos(4 * np.pi * s), np.sin(4 * np.pi * s)]
            elif kind == "zigzag":
                xy = np.c_[3 * s - 1.5, 0.8 * np.abs((6 * s) % 2 - 1)]
            else:  # clockwise round a square of side 2, twice
                u = (8 * s) % 4
                corners = np.array([[1, 1], [1, -1], [-1, -1], [-1, 1], [1, 1]], dtype=float)
                k = np.minimum(u.astype(int), 3)
                xy = corners[k] + (u - k)[:, None] * (corners[k + 1] - corners[k])
            xy = xy + rng.uniform(-0.2, 0.2, 2) + 0.01 * rng.standard_normal(xy.shape)
            paths.append(np.round(xy / 0.01) * 0.01)
            labels.append(kind)
    order = rng.permutation(len(paths))
    return [paths[i] for i in order], [labels[i] for i in order]


def _npz(path, paths, labels=None, **extra):
    arrays = {f"demo_{i:03d}": p for i, p in enumerate(paths)}
    if labels is not None:
        arrays.update({f"label_{i:03d}": np.array(lab) for i, lab in enumerate(labels)})
    arrays.update(extra)
    np.savez(path, **arrays)
    return path


def _labels(path):
    demos = read_demonstrations(path)
    result, _, _ = group_recorded(demos, learner_config("default").grouping, np.random.default_rng(0))
    return result.labels


def _same_partition(a, b):
    from imitlang.evaluation.metrics import adjusted_rand_index

    return adjusted_rand_index(a, b) == 1.0


def test_the_grouping_does_not_depend_on_units_or_sampling_rate(tmp_path):
    rng = np.random.default_rng(0)
    paths, labels = _strokes(rng)
    metres = _labels(_npz(tmp_path / "m.npz", paths, labels))
    millimetres = _labels(_npz(tmp_path / "mm.npz", [1000 * p for p in paths], labels))

    def denser(p, factor=10):  # ten times as many points along the same path
        t = np.linspace(0, len(p) - 1, factor * len(p))
        return np.c_[np.interp(t, np.arange(len(p)), p[:, 0]), np.interp(t, np.arange(len(p)), p[:, 1])]

    dense = _labels(_npz(tmp_path / "dense.npz", [denser(p) for p in paths], labels))
    assert _same_partition(metres, millimetres) and _same_partition(metres, dense)
    assert _same_partition(metres, labels)  # and it is the right one


def test_csv_and_jsonl_read_the_same_demonstrations(tmp_path):
    rng = np.random.default_rng(1)
    paths, labels = _strokes(rng, 2)
    objects = rng.uniform(-1, 1, (len(paths), 2))
    csv_path = tmp_path / "d.csv"
    lines = ["demo,t,x,y,object_x,object_y,label"]
    for i, (p, o, lab) in enumerate(zip(paths, objects, labels)):
        lines += [f"d{i},{t / 50},{x},{y},{o[0]},{o[1]},{lab}" for t, (x, y) in enumerate(p)]
    csv_path.write_text("\n".join(lines) + "\n")
    jsonl = tmp_path / "d.jsonl"
    jsonl.write_text("\n".join(json.dumps({"id": f"d{i}", "index": i, "hand": p.tolist(), "object_position": o.tolist(),
                                           "speech": [1.0], "label": lab})
                               for i, (p, o, lab) in enumerate(zip(paths, objects, labels))) + "\n")
    a, b = read_demonstrations(csv_path), read_demonstrations(jsonl)
    assert len(a) == len(b) == len(paths) and a.labels == b.labels == labels
    for p, q in zip(a.positions, b.positions):
        np.testing.assert_allclose(p, q)
    np.testing.assert_allclose(a.objects, objects)
    assert _same_partition(_labels(csv_path), labels)


@pytest.mark.parametrize("content, message", [
    ("demo,x,y\n1,0,0\n", r"missing columns \['t'\]"),
    ("demo,t,x,y\n1,0,0,zero\n", "line 2"),
])
def test_a_bad_csv_gets_one_line_naming_the_file(tmp_path, content, message):
    path = tmp_path / "bad.csv"
    path.write_text(content)
    with pytest.raises(RecordingError, match=message) as error:
        read_demonstrations(path)
    assert str(path) in str(error.value) and "\n" not in str(error.value)


def test_bad_files_are_refused_with_their_name(tmp_path, capsys):
    _npz(tmp_path / "short.npz", [np.zeros((2, 2)), np.zeros((5, 2))])
    _npz(tmp_path / "nan.npz", [np.zeros((5, 2)), np.full((5, 2), np.nan)])
    _npz(tmp_path / "some.npz", [np.random.rand(5, 2), np.random.rand(5, 2)], object_000=np.zeros(2))
    (tmp_path / "x.txt").write_text("hello")
    (tmp_path / "bad.jsonl").write_text('{"id": "a", "index": 0, "hand": 3}\n')
    for name, message in [("short.npz", "shape"), ("nan.npz", "NaN"), ("some.npz", "object_"),
                          ("x.txt", "unknown format"), ("bad.jsonl", "line 1"), ("none.npz", "no such file")]:
        assert main(["group", str(tmp_path / name)]) == 2
        err = capsys.readouterr().err.strip()
        assert name in err and message in err and len(err.splitlines()) == 1, err


@pytest.mark.parametrize("variant, states", [("default", 1), ("paper", 51)])
def test_group_writes_its_json_and_its_recording(tmp_path, capsys, variant, states):
    """Every grouping state is recorded: the default's one (its tasks found at once), the paper's 50 steps."""
    from rerun.chunk import RrdReader

    rng = np.random.default_rng(2)
    paths, labels = _strokes(rng, 2)
    path = _npz(tmp_path / "d.npz", paths, labels)
    out, rrd = tmp_path / "out.json", tmp_path / "g.rrd"
    assert main(["group", str(path), "--variant", variant, "--json", str(out), "--record", str(rrd)]) == 0
    result = json.loads(out.read_text())
    found = result["tasks_found"]
    assert len(result["labels"]) == len(paths) and set(result["labels"]) == set(range(found))
    if variant == "default":  # the paper's dynamics splits some of these pairs of takes (its own tests hold it)
        assert found == 3 and result["ari"] == 1.0
    assert result["framings"] == ["absolute"] * found  # no objects: the hand alone
    certainty = np.array(result["certainty"])  # each demonstration's membership in its own task
    assert certainty.shape == (len(paths),) and np.all((certainty > 0) & (certainty <= 1))
    if variant == "default":  # three shapes, two clean takes each: no demonstration in doubt
        assert certainty.min() > 0.9
    steps = set()
    for chunk in RrdReader(str(rrd)).stream():
        if chunk.entity_path == "/grouping/memberships":
            batch = chunk.to_record_batch()
            steps.update(batch.column(batch.schema.names.index("grouping_step")).to_pylist())
    assert steps == set(range(states))
    printed = capsys.readouterr().out
    assert f"{found} tasks found" in printed and f"lowest {certainty.min():.2f}" in printed
    from imitlang.io.recording import load

    loaded = load(rrd)  # the same, read back as data
    columns = found if variant == "default" else len(paths)  # the tasks found, or the paper's candidate tasks
    assert loaded.memberships.shape == (states, len(paths), columns)
    assert loaded.labels.tolist() == result["labels"] and loaded.framings == result["framings"]
    assert loaded.episodes == [] and loaded.arrivals == {}


def test_an_incremental_grouping_is_recorded_arrival_by_arrival(tmp_path):
    from imitlang.io.recording import load

    rng = np.random.default_rng(2)
    paths, labels = _strokes(rng, 2)
    path = _npz(tmp_path / "d.npz", paths, labels)
    out, rrd = tmp_path / "out.json", tmp_path / "g.rrd"
    assert main(["group", str(path), "--incremental", "--json", str(out), "--record", str(rrd)]) == 0
    result = json.loads(out.read_text())
    assert result["ari"] == 1.0
    loaded = load(rrd)
    assert sorted(loaded.arrivals) == list(range(2, len(paths) + 1))  # one grouping per arrival
    for arrival, memberships in loaded.arrivals.items():  # each arrival's grouping states, its tasks found
        assert memberships.shape[1] == arrival and len(memberships) >= 1
        np.testing.assert_allclose(memberships[-1].sum(axis=1), 1.0)
    assert loaded.labels.tolist() == result["labels"]


@pytest.mark.parametrize("takes", [4, pytest.param(10, marks=pytest.mark.slow)])
def test_real_handwriting_is_grouped_by_letter(tmp_path, takes):
    if not LETTERS.is_dir():
        pytest.skip(f"handwritten letters not found at {LETTERS}")
    import importlib.util

    tools = Path(__file__).resolve().parents[1] / "tools"
    spec = importlib.util.spec_from_file_location("letters", tools / "letters.py")
    letters = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(letters)
    rng = np.random.default_rng(123)  # not one of the choices the docs report
    alphabet = sorted(p.stem for p in LETTERS.glob("*.mat"))
    for c in range(2):
        chosen = sorted(rng.choice(alphabet, size=5, replace=False).tolist())
        path = letters.write_choice(LETTERS, chosen, takes, rng, tmp_path / f"c{c}.npz")
        demos = read_demonstrations(path)
        result, _, _ = group_recorded(demos, learner_config("default").grouping, np.random.default_rng(0))
        assert result.n_tasks == 5 and _same_partition(result.labels, demos.labels), chosen


def test_group_reports_what_triggers_each_task_found_over_many_random_task_sets(tmp_path, capsys):
    """Random task sets saved as files with each demonstration's object and what was heard (3 and 5 tasks,
    8 demonstrations, seeds 0-4): each task found is reported triggered by its true trigger, and a file with
    no context but where the hand starts, every path starting at one place, reports none."""
    from imitlang.evaluation.dataset import make_demonstrations
    from imitlang.evaluation.oracle import OracleHearing
    from imitlang.evaluation.sweep import Run
    from imitlang.numerics.seeds import SeedStreams

    right = total = 0
    for n_tasks in (3, 5):
        for seed in range(5):
            scenario = Run(n_tasks, 8, 1.0, "default", "oracle", seed).scenario()
            demos, plan = make_demonstrations(scenario, OracleHearing(scenario.trigger_words),
                                              SeedStreams.from_seed(seed))
            extra = {f"object_{i:03d}": d.object_position for i, d in enumerate(demos)}
            extra.update({f"speech_{i:03d}": d.speech for i, d in enumerate(demos)})
            path = _npz(tmp_path / f"{n_tasks}-{seed}.npz", [d.positions for d in demos], [t.name for t in plan],
                        **extra)
            out = tmp_path / "out.json"
            assert main(["group", str(path), "--json", str(out)]) == 0
            result = json.loads(out.read_text())
            kinds = {t.name: "speech" if t.trigger_word else "hand" if t.hand_start else "object"
                     for t in scenario.tasks}
            labels = np.array(result["labels"])
            for k, trigger in enumerate(result["triggers"]):
                names = [plan[i].name for i in np.flatnonzero(labels == k)]
                right += trigger == kinds[max(set(names), key=names.count)]
                total += 1
    assert right >= 0.95 * total, (right, total)  # measured 40 of 40 (and 80 of 80 with 8 tasks added)
    assert "trigger" in capsys.readouterr().out
    rng = np.random.default_rng(2)
    paths, labels = _strokes(rng, 4)  # hand paths alone, each starting within 0.05 of the origin
    paths = [p - p[0] + rng.normal(0, 0.05, 2) for p in paths]
    out = tmp_path / "strokes.json"
    assert main(["group", str(_npz(tmp_path / "d.npz", paths, labels)), "--json", str(out)]) == 0
    assert json.loads(out.read_text())["triggers"] == ["-"] * 3
