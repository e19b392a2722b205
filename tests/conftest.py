"""What several test modules share: the FSDD recordings beside the repository, the short scenario of the
distributed tests and its undisturbed result; and the tiers.

The tiers (``pyproject.toml`` registers the markers):

- ``integration``: the tests that start a program or a server, marked by the rule of :mod:`tiers` (read from
  each test's source at collection) and checked as they run (:class:`tiers.Watch`);
- ``slow``: the experiments over many seeds, marked by hand (how many seeds make an experiment is a judgement);
- ``quick``: every other test (``pytest -m quick``).
"""

from pathlib import Path

import pytest
import tiers

FSDD = (Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "fsdd" / "recordings").resolve()

WATCH = tiers.Watch()
_WHY = pytest.StashKey[list]()  # why the rule marked the test integration
_STARTED = pytest.StashKey[list]()  # what the test started
_PASSED = pytest.StashKey[bool]()
_FIXTURES_STARTED: dict[tuple[str, str], list[str]] = {}  # what each fixture started when it was set up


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


# -- the tiers ------------------------------------------------------------------------------------------------------
@pytest.hookimpl(tryfirst=True)  # before ``-m`` selects
def pytest_collection_modifyitems(config, items):
    for item in items:
        item.stash[_WHY] = why = tiers.starts(item)
        if why:
            item.add_marker(pytest.mark.integration)
        if item.get_closest_marker("integration") is None and item.get_closest_marker("slow") is None:
            item.add_marker(pytest.mark.quick)


@pytest.hookimpl(wrapper=True)
def pytest_runtest_protocol(item, nextitem):
    item.stash[_STARTED] = started = []
    with WATCH.recording(started):
        return (yield)


@pytest.hookimpl(wrapper=True)
def pytest_fixture_setup(fixturedef, request):
    started = _FIXTURES_STARTED.setdefault((fixturedef.baseid, fixturedef.argname), [])
    with WATCH.recording(started):
        return (yield)


def _started(item) -> list[str]:
    """What the test started, with what the fixtures it uses started when they were set up (once per scope)."""
    started = list(item.stash.get(_STARTED, []))
    for name in item.fixturenames:
        defs = item._fixtureinfo.name2fixturedefs.get(name)
        if defs:
            started += _FIXTURES_STARTED.get((defs[-1].baseid, defs[-1].argname), [])
    return sorted(set(started))


@pytest.hookimpl(wrapper=True)
def pytest_runtest_makereport(item, call):
    report = yield
    if report.when == "call":
        item.stash[_PASSED] = report.passed
    elif report.when == "teardown" and report.passed and item.stash.get(_PASSED, False):
        started, marked = _started(item), item.get_closest_marker("integration") is not None
        if started and not marked:
            report.outcome, report.longrepr = "failed", (
                f"{item.nodeid} {', '.join(started)} but is not marked integration: "
                "teach the rule of tests/tiers.py what it does")
        elif marked and not started:
            why = "; ".join(item.stash.get(_WHY, [])) or "by hand"
            report.outcome, report.longrepr = "failed", (
                f"{item.nodeid} is marked integration ({why}) but started no program or server")
    return report
