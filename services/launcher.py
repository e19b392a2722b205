"""``imitlang run``: a local router and the three roles as separate processes.

Starts ``imitlang router`` on 127.0.0.1 and a free port, then the learner,
the robot and the demonstrator (``imitlang <role> --connect
tcp/127.0.0.1:PORT --run ID ...``, each ``python -m imitlang`` with this
Python), all in one process group.
When the demonstrator ends, the others get ``control`` stop; anything still
running after the timeouts is killed with its group. The per-process
recordings are merged with a default blueprint into ``DIR/<run-id>.rrd``
(``rerun rrd merge``) and the demonstrator leaves ``DIR/<run-id>.json``.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from datetime import datetime
from pathlib import Path

from imitlang.recording import save_blueprint
from imitlang.results import ORACLE_NOTE, print_episodes, print_results

ROLES = ("learner", "robot", "demonstrator")


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_for_port(port: int, timeout: float) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.05)
    raise TimeoutError(f"router not listening on port {port} after {timeout} s")


def rerun_cli() -> str:
    """Path of the ``rerun`` command (next to this Python first)."""
    local = Path(sys.executable).parent / "rerun"
    return str(local) if local.exists() else (shutil.which("rerun") or "rerun")


def default_run_id(seed: int) -> str:
    return f"seed{seed}-{datetime.now().strftime('%Y%m%d-%H%M%S')}"


def _experiment_argv(args) -> list[str]:
    argv = ["--scenario", str(args.scenario), "--variant", args.variant, "--speech", args.speech,
            "--seed", str(args.seed)]
    for option in ("speech_dir", "trigger_words", "speakers", "prototype_speakers"):
        value = getattr(args, option, None)
        if value:
            argv += ["--" + option.replace("_", "-"), str(value)]
    return argv


def merge(parts: list[Path], out: Path) -> None:
    """``rerun rrd merge`` the parts into ``out``."""
    present = [str(p) for p in parts if p.exists()]
    cmd = [rerun_cli(), "rrd", "merge", *present, "-o", str(out)]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=120,
                          env={**os.environ, "RERUN_ANALYTICS": "off"})
    if done.returncode != 0:
        raise RuntimeError(f"rerun rrd merge failed ({done.returncode}): {done.stderr.strip()[-2000:]}")


def print_run(record: dict, out=sys.stdout) -> None:
    """The results of a run: one line per episode, the seed's line and summary, the processes."""
    print(file=out)
    print_episodes(record, out)
    print(file=out)
    speech = record.get("speech_source", {})
    note = ORACLE_NOTE if speech.get("kind") == "oracle" else json.dumps(speech.get("source", speech))
    print_results([record], note, out)
    print("processes: " + ", ".join(f"{p['role']} (pid {p['pid']}, {p['host']})" for p in record["processes"]),
          file=out)


def _stop(procs: dict[str, subprocess.Popen], pgid: int | None, grace: float) -> None:
    """Wait up to ``grace`` s for the processes, then kill the group."""
    deadline = time.monotonic() + grace
    for p in procs.values():
        try:
            p.wait(max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            pass
    if pgid is not None and any(p.poll() is None for p in procs.values()):
        try:
            os.killpg(pgid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        for p in procs.values():
            try:
                p.wait(5)
            except subprocess.TimeoutExpired:
                pass


def serve(args) -> int:
    """Run the distributed experiment; returns the exit code.

    ``args`` has ``scenario, variant, speech, seed, out, run_id, timeout``
    (and optionally ``speech_dir, trigger_words, prototype_speakers``,
    ``keep_parts``, ``quiet``).
    """
    os.environ["RERUN_ANALYTICS"] = "off"
    run_id = args.run_id or default_run_id(args.seed)
    out_dir = Path(args.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    parts_dir = out_dir / f"{run_id}.parts"
    parts_dir.mkdir(exist_ok=True)
    rrd, results = out_dir / f"{run_id}.rrd", out_dir / f"{run_id}.json"
    results.unlink(missing_ok=True)
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    env = {**os.environ, "RERUN_ANALYTICS": "off", "PYTHONUNBUFFERED": "1"}
    stdout = subprocess.DEVNULL if getattr(args, "quiet", False) else None
    procs: dict[str, subprocess.Popen] = {}
    pgid = None
    started = time.monotonic()
    timeout = float(getattr(args, "timeout", 600.0))

    def on_term(*_):  # so that the finally below kills the group
        raise KeyboardInterrupt("terminated")

    previous = signal.signal(signal.SIGTERM, on_term)
    try:
        def spawn(name: str, argv: list[str]) -> None:
            nonlocal pgid
            procs[name] = subprocess.Popen([sys.executable, "-m", "imitlang", name, *argv], env=env,
                                           stdout=stdout, process_group=0 if pgid is None else pgid)
            if pgid is None:
                pgid = procs[name].pid

        spawn("router", ["--listen", endpoint, "--lifetime", str(timeout + 60)])
        wait_for_port(port, 15.0)
        print(f"[launcher] run {run_id}: router on {endpoint}", flush=True)
        common = ["--connect", endpoint, "--run", run_id, "--lifetime", str(timeout + 30)]
        spawn("learner", [*common, "--record", str(parts_dir / "learner.rrd")])
        spawn("robot", [*common, "--record", str(parts_dir / "robot.rrd")])
        spawn("demonstrator", [*common, "--record", str(parts_dir / "demonstrator.rrd"), "--json", str(results),
                               *_experiment_argv(args)])
        try:
            code = procs["demonstrator"].wait(timeout)
        except subprocess.TimeoutExpired:
            print(f"[launcher] the run took more than {timeout} s; stopping it", file=sys.stderr, flush=True)
            code = 124
        workers = {k: v for k, v in procs.items() if k != "router"}
        _stop(workers, None, 20.0)
        procs["router"].send_signal(signal.SIGTERM)
        _stop(procs, pgid, 10.0)
        codes = {k: p.returncode for k, p in procs.items()}
        if code != 0 or any(c not in (0, None) for c in codes.values()):
            print(f"[launcher] failed: exit codes {codes}", file=sys.stderr, flush=True)
            return code or 1
        save_blueprint(parts_dir / "blueprint.rrd", run_id, framings_for(args))
        merge([parts_dir / f"{r}.rrd" for r in ROLES] + [parts_dir / "blueprint.rrd"], rrd)
        if not getattr(args, "keep_parts", False):
            shutil.rmtree(parts_dir, ignore_errors=True)
        record = json.loads(results.read_text())
        print_run(record)
        print(f"\nwrote {rrd} and {results} in {time.monotonic() - started:.1f} s; "
              f"view it with: rerun {rrd}", flush=True)
        return 0
    except KeyboardInterrupt:
        print("[launcher] interrupted; stopping every process", file=sys.stderr, flush=True)
        return 130
    finally:
        signal.signal(signal.SIGTERM, previous)
        if pgid is not None and any(p.poll() is None for p in procs.values()):
            try:
                os.killpg(pgid, signal.SIGKILL)
            except ProcessLookupError:
                pass


def framings_for(args) -> tuple[str, ...]:
    """Names of the framings of the learner variant (the blueprint has a view per framing)."""
    from imitlang.learner import learner_config

    return tuple(f.name for f in learner_config(args.variant).grouping.framings)
