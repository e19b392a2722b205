"""The speech protocol's tool (``tools/speech_grid.py``): its confusion table, and a real cell run through it."""

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FSDD = ROOT.parent / "shared" / "data" / "fsdd" / "recordings"


def _tool():
    spec = importlib.util.spec_from_file_location("speech_grid", ROOT / "tools" / "speech_grid.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _episode(task, selected):
    return {"task": task, "selected_task": selected}


def test_the_confusion_counts_each_word_s_scenes_by_the_word_of_the_task_chosen():
    grid = _tool()
    results = {"seeds": [
        {"episodes": [_episode("a", "a"), _episode("a", "b"), _episode("b", "b"), _episode("c", "d"),
                      _episode("d", "a"), _episode("e", "e"), _episode("c", None)]},
        {"episodes": [_episode("a", "a")]},
    ]}
    counts = grid.confusion(results, ["one", "five", "nine"])  # paper2010: tasks a, b, c get the words in order
    assert counts == {("one", "one"): 2, ("one", "five"): 1, ("five", "five"): 1, ("nine", grid.OTHER): 2}
    table = grid.confusion_table(counts).splitlines()
    assert table[0] == "| said \\ chosen | five | nine | one | other | scenes |"
    assert table[2] == "| five | 100.0% | - | - | - | 1 |"
    assert table[4] == "| one | 33.3% | - | 66.7% | - | 3 |"


@pytest.mark.skipif(not FSDD.is_dir(), reason=f"the FSDD recordings are not at {FSDD}")
def test_a_cell_runs_once_and_is_resumed(tmp_path):
    """Two speakers of FSDD, one triple, one seed: the cell's file is written whole, a second run only reads
    it, and the confusion table covers the three words' scenes."""
    speakers = sorted({p.stem.split("_")[1] for p in FSDD.glob("*.wav")})[:2]
    folder = tmp_path / "two"
    folder.mkdir()
    for p in FSDD.glob("*.wav"):
        if p.stem.split("_")[1] in speakers:
            (folder / p.name).symlink_to(p)
    command = [sys.executable, str(ROOT / "tools" / "speech_grid.py"), "--speech-dir", str(folder), "--seeds", "0",
               "--triples", "1,5,9", "--out", str(tmp_path / "cells"), "--json", str(tmp_path / "grid.json")]
    first = subprocess.run(command, capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert first.returncode == 0, first.stderr[-2000:]
    assert "running 1 in 2 workers" in first.stderr
    grid = json.loads((tmp_path / "grid.json").read_text())
    assert len(grid["cells"]) == 1 and 0.0 <= grid["pooled"]["selection"] <= 1.0
    assert {c["said"] for c in grid["confusion"]} == {"1", "5", "9"}
    assert sum(c["scenes"] for c in grid["confusion"]) == 12  # paper2010: 4 scenes of each task, 3 word tasks
    assert not list((tmp_path / "cells").glob("*.part*"))
    again = subprocess.run(command, capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert again.returncode == 0 and "1 already in" in again.stderr and "running 0" in again.stderr
