"""Watch it live: ``imitlang run --viewer URL`` streams every process to a Rerun server while the run goes on.

A real Rerun gRPC server (``rerun --port P --save FILE``: no window, it
saves whatever arrives) on 127.0.0.1 and a free port; the test reads the
file it grows while ``imitlang run`` is still running, and checks that the
grouping steps and a finished episode are there before the run ends, and
that the run's own ``.rrd`` is written as well.
"""

import os
import signal
import subprocess
import sys
import time
import warnings

from deployment import ENV, GROUPING_STATES, ROOT, free_port

RERUN = os.path.join(os.path.dirname(sys.executable), "rerun")


def _arrived(path) -> tuple[set, set]:
    """(grouping steps, episodes with a whole path) in a growing recording; empty while unreadable."""
    from rerun.chunk import RrdReader

    steps, episodes = set(), set()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # a growing file has no footer yet
            for chunk in RrdReader(str(path)).stream():
                if chunk.entity_path == "/grouping/memberships":
                    batch = chunk.to_record_batch()
                    steps.update(batch.column(batch.schema.names.index("grouping_step")).to_pylist())
                elif chunk.entity_path.startswith("/episodes/") and chunk.entity_path.endswith("/path"):
                    episodes.add(chunk.entity_path)
    except Exception:  # noqa: BLE001 - half-written: try again later
        pass
    return steps, episodes


def test_a_run_streams_live_to_a_rerun_server(tmp_path, scenario_file):
    port = free_port()
    live = tmp_path / "live.rrd"
    server = subprocess.Popen([RERUN, "--port", str(port), "--bind", "127.0.0.1", "--save", str(live)], env=ENV,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    run = None
    try:
        deadline = time.monotonic() + 30
        while not live.exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        run = subprocess.Popen([sys.executable, "-m", "imitlang", "run", "--scenario", str(scenario_file), "--speech",
                                "oracle", "--out", str(tmp_path / "out"), "--run-id", "live", "--viewer",
                                f"rerun+http://127.0.0.1:{port}/proxy", "--quiet"],
                               cwd=ROOT, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        seen_while_running = None
        deadline = time.monotonic() + 240
        while run.poll() is None and time.monotonic() < deadline:
            steps, episodes = _arrived(live)
            if steps >= set(range(GROUPING_STATES)) and "/episodes/ep_000/path" in episodes:
                seen_while_running = (steps, episodes)
                break
            time.sleep(0.5)
        output = run.communicate(timeout=240)[0]
        assert run.returncode == 0, output[-3000:]
        assert seen_while_running is not None, "the grouping and episode 0 did not arrive while the run was going"
        assert (tmp_path / "out" / "live.rrd").exists()  # and the files are written as well
        steps, episodes = _arrived(live)
        assert len(episodes) == 5
    finally:
        if run is not None and run.poll() is None:
            run.kill()
        os.killpg(server.pid, signal.SIGTERM)
        server.wait(10)
