"""What several test modules share: the FSDD recordings beside the repository, the short scenario of the
distributed tests and its undisturbed result."""

from pathlib import Path

import pytest

FSDD = (Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "fsdd" / "recordings").resolve()


@pytest.fixture
def fsdd():
    """Path of the FSDD recordings (``../shared/data/fsdd/recordings``); skips the test when absent."""
    if not FSDD.is_dir():
        pytest.skip(f"FSDD recordings not found at {FSDD}")
    return FSDD


@pytest.fixture(scope="session")
def scenario_file(tmp_path_factory):
    """paper2010 with one reproduction scene per task (five episodes), as a scenario file."""
    from deployment import short_scenario

    return short_scenario(tmp_path_factory.mktemp("scenario"))


@pytest.fixture(scope="session")
def undisturbed(scenario_file):
    """``run_seed`` of seed 0 on :func:`scenario_file` with oracle speech: what every distributed run must equal."""
    from deployment import reference

    return reference(scenario_file, 0)
