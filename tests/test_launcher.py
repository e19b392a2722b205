"""``imitlang run`` like any command: the caller's relative paths, and setup errors before any process starts.

Every error the demonstrator would meet in its setup is one line naming
the option or file, with exit status 2, and nothing is started: no role
of the run is running and no data folder was made.
"""

import subprocess
import sys

import numpy as np
import pytest
from deployment import ENV, pids_matching


def _run(cwd, *argv):
    return subprocess.run([sys.executable, "-m", "imitlang", "run", "--out", "out", "--run-id", "bad", *argv],
                          cwd=cwd, env=ENV, capture_output=True, text=True, timeout=120)


@pytest.fixture
def corrupt_speech(tmp_path):
    """Spoken-digit style WAV files (``<word>_<speaker>_<take>.wav``), one of them not audio at all."""
    from scipy.io import wavfile

    folder = tmp_path / "speech"
    folder.mkdir()
    rng = np.random.default_rng(0)
    for word in "012":
        for speaker in ("ann", "bob"):
            for take in range(3):
                wavfile.write(folder / f"{word}_{speaker}_{take}.wav", 8000,
                              (rng.normal(size=4000) * 3000).astype(np.int16))
    (folder / "1_bob_9.wav").write_bytes(b"RIFF, but nothing after it")
    return folder


@pytest.mark.parametrize("argv, named", [
    (["--scenario", "nowhere.json"], ("--scenario", "nowhere.json")),
    (["--speech-dir", "no-such-folder"], ("--speech-dir", "no-such-folder")),
    (["--seed", "-1"], ("--seed",)),
    (["--grace", "0"], ("--grace",)),
    (["--speech-dir", "speech", "--trigger-words", "0,1,2"], ("1_bob_9.wav",)),
])
def test_a_setup_error_is_one_line_naming_it_and_nothing_starts(tmp_path, corrupt_speech, argv, named):
    done = _run(tmp_path, *argv)
    assert done.returncode == 2, done.stdout + done.stderr
    error = [line for line in done.stderr.splitlines() if "error" in line]
    assert len(error) == 1 and all(n in error[0] for n in named), done.stderr
    assert "Traceback" not in done.stderr
    assert pids_matching("--run bad") == []
    assert not (tmp_path / "out" / "bad.data").exists()
