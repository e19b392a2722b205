"""What several test modules share: the FSDD recordings beside the repository."""

from pathlib import Path

import pytest

FSDD = (Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "fsdd" / "recordings").resolve()


@pytest.fixture
def fsdd():
    """Path of the FSDD recordings (``../shared/data/fsdd/recordings``); skips the test when absent."""
    if not FSDD.is_dir():
        pytest.skip(f"FSDD recordings not found at {FSDD}")
    return FSDD
