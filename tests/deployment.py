"""A secured deployment run by hand, as a supervisor would: the harness of the fault and stranger tests.

:class:`Deployment` writes fresh credentials (``imitlang credentials``),
starts a real router and the real role processes (``python -m imitlang
<role> --auth ...``), reads their progress lines, and lets a test kill,
stop, continue and start again any of them. Every process is in a session
of its own; :meth:`Deployment.close` kills whatever is left and checks
that nothing of the run outlives the test.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

from imitlang.learning.multitask_learner import learner_config
from imitlang.services.launcher import free_port  # noqa: F401 - the tests' free port is the launcher's

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "RERUN_ANALYTICS": "off", "PYTHONUNBUFFERED": "1"}
_GROUPING = learner_config("default").grouping
#: The grouping states a run of the default variant records: its tasks found at once, or the dynamics' steps.
GROUPING_STATES = 1 if _GROUPING.method == "spectral" else _GROUPING.steps + 1


def pids_matching(pattern: str) -> list[str]:
    """``pgrep -a -f -- PATTERN``: the processes whose command line matches (one line each)."""
    done = subprocess.run(["pgrep", "-a", "-f", "--", pattern], capture_output=True, text=True)
    assert done.returncode in (0, 1), done.stderr  # 1: none; anything else: pgrep could not look
    own = str(os.getpid())
    return [line for line in done.stdout.splitlines() if line.strip() and line.split()[0] != own]


class CpuHogs:
    """``per_core`` busy processes per core (plain Python loops) for at most ``seconds``: a loaded machine.

    Each ends by itself when its time is up, so a test that fails cannot
    leave them behind; leaving the ``with`` block ends them at once.
    """

    def __init__(self, per_core: int = 2, seconds: float = 300.0) -> None:
        loop = f"import time\nend = time.monotonic() + {seconds}\nwhile time.monotonic() < end: pass\n"
        self.procs = [subprocess.Popen([sys.executable, "-c", loop]) for _ in range(per_core * (os.cpu_count() or 1))]

    def __enter__(self) -> "CpuHogs":
        return self

    def __exit__(self, *exc) -> None:
        for p in self.procs:
            p.kill()
        for p in self.procs:
            p.wait(10)


def tiny_scenario():
    """paper2010's first two tasks, three demonstrations each, one short scene each: the role handlers' lesson."""
    from imitlang.world.scenario import Scenario, load_scenario

    data = json.loads(load_scenario("paper2010").to_json())
    data.update(name="tiny", reproduction_scenes_per_task=1, reproduction_ticks=60, tasks=data["tasks"][:2])
    for task in data["tasks"]:
        task["demonstrations"] = 3
    return Scenario.model_validate(data)


def short_scenario(folder: Path) -> Path:
    """paper2010 with one reproduction scene per task (five episodes), as a scenario file."""
    from imitlang.world.scenario import load_scenario

    data = json.loads(load_scenario("paper2010").to_json())
    data["reproduction_scenes_per_task"] = 1
    data["name"] = "paper2010-short"
    path = folder / "short.json"
    path.write_text(json.dumps(data))
    return path


def reference(scenario: Path, seed: int) -> dict:
    """The undisturbed single-process result of the same seed (oracle speech), as a results file holds it."""
    from imitlang.evaluation.experiment import run_seed
    from imitlang.evaluation.oracle import OracleHearing
    from imitlang.learning.multitask_learner import learner_config
    from imitlang.world.scenario import load_scenario

    loaded = load_scenario(str(scenario))
    return run_seed(loaded, seed, learner_config("default"), OracleHearing(loaded.trigger_words)).model_dump()


def same_results(record: dict, ref: dict) -> list[str]:
    """What differs between a run's results and the reference, in grouping, selections and outcomes."""
    diffs = [key for key in ("tasks_found", "ari", "certain_fraction", "tasks", "selection_correct",
                             "reproduction_success") if record.get(key) != ref[key]]
    for name in ("selected_task", "framing", "ticks", "success", "reproduction_error"):
        if [e.get(name) for e in record.get("episodes", [])] != [e[name] for e in ref["episodes"]]:
            diffs.append(f"episodes.{name}")
    return diffs


def stop_groups(procs, wait: float, resume: bool = False) -> None:
    """SIGTERM the process group of each process still running (SIGCONT first with ``resume``: a stopped one
    cannot act on it), and SIGKILL the groups of those not gone after ``wait`` seconds."""
    for proc in procs:
        if proc.poll() is None:
            try:
                if resume:
                    os.killpg(proc.pid, signal.SIGCONT)
                os.killpg(proc.pid, signal.SIGTERM)
            except ProcessLookupError:
                pass
    for proc in procs:
        try:
            proc.wait(wait)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(10)


class Deployment:
    """A router and the three roles of one run, each a process the test controls.

    Parameters
    ----------
    folder : Path
        Credentials, the learner's data folder and the results go here.
    scenario : Path
    seed : int
    grace : float
        The roles' ``--grace``.
    tls : dict, optional
        ``{"ca", "cert", "key"}``: the router listens on TLS.
    wrap : dict, optional
        Role -> argv prefix (e.g. ``["ip", "netns", "exec", "ns"]``).
    endpoints : dict, optional
        ``{"listen": EP, "connect": EP}`` instead of 127.0.0.1 and a free port.
    """

    def __init__(self, folder: Path, scenario: Path, seed: int = 0, grace: float = 20.0, tls: dict | None = None,
                 wrap: dict | None = None, endpoints: dict | None = None, run_id: str | None = None) -> None:
        from imitlang.services.security import write_credentials

        self.folder = folder
        self.auth = folder / "auth"
        write_credentials(self.auth, tls)
        proto = "tls" if tls else "tcp"
        if endpoints is None:
            port = free_port()
            endpoints = {"listen": f"{proto}/127.0.0.1:{port}", "connect": f"{proto}/127.0.0.1:{port}"}
        self.listen, self.connect = endpoints["listen"], endpoints["connect"]
        self.run_id = run_id or f"t{os.getpid()}-{time.monotonic_ns() % 10**9}"
        self.results = folder / "results.json"
        self.wrap = wrap or {}
        common = ["--connect", self.connect, "--run", self.run_id, "--auth", str(self.auth), "--grace", str(grace),
                  "--lifetime", "400"]
        self.argv = {
            "router": ["--listen", self.listen, "--auth", str(self.auth), "--lifetime", "400"],
            "learner": [*common, "--data-dir", str(folder / "learner")],
            "robot": common,
            "demonstrator": [*common, "--json", str(self.results), "--scenario", str(scenario), "--speech", "oracle",
                             "--seed", str(seed)],
        }
        self.procs: dict[str, subprocess.Popen] = {}
        self.every: list[subprocess.Popen] = []
        self.lines: list[tuple[str, str]] = []
        self._lock = threading.Lock()
        self.status_error = ""

    # -- processes ------------------------------------------------------
    def start(self, role: str, *extra: str) -> subprocess.Popen:
        cmd = [*self.wrap.get(role, []), sys.executable, "-m", "imitlang", role, *self.argv[role], *extra]
        proc = subprocess.Popen(cmd, cwd=ROOT, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                start_new_session=True)
        self.procs[role] = proc
        self.every.append(proc)
        threading.Thread(target=self._read, args=(role, proc), daemon=True).start()
        return proc

    def start_all(self) -> None:
        self.start("router")
        self.wait_for("router", "listening on", 20)
        for role in ("learner", "robot", "demonstrator"):
            self.start(role)

    def _read(self, role: str, proc: subprocess.Popen) -> None:
        for line in proc.stdout:
            with self._lock:
                self.lines.append((role, line.rstrip("\n")))

    def signal(self, role: str, sig: int) -> None:
        os.killpg(self.procs[role].pid, sig)

    def kill(self, role: str) -> None:
        self.signal(role, signal.SIGKILL)
        self.procs[role].wait(10)

    # -- watching -------------------------------------------------------
    def output(self) -> str:
        with self._lock:
            return "\n".join(f"{role}: {line}" for role, line in self.lines)

    def wait_for(self, role: str, text: str, timeout: float) -> None:
        """Until a line of ``role`` (``*``: any) contains ``text``."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self._lock:
                if any(text in line for r, line in self.lines if role in ("*", r)):
                    return
            time.sleep(0.05)
        raise AssertionError(f"no '{text}' from the {role} within {timeout} s:\n{self.output()[-4000:]}")

    def finish(self, timeout: float = 240.0) -> tuple[int, dict | None]:
        """The demonstrator's exit code and results."""
        code = self.procs["demonstrator"].wait(timeout)
        record = json.loads(self.results.read_text()) if self.results.exists() else None
        return code, record

    def wait_for_episode(self, role: str, episode: int, timeout: float) -> None:
        """Until ``role``'s status says it runs ``episode``, asked over the bus from this process every 10 ms with
        the status credentials (as ``imitlang status`` asks, without a process's start per question)."""
        import zenoh

        from imitlang.io.protocol import Keys, StatusMessage, decode
        from imitlang.services.bus import client_config

        key = Keys(self.run_id).status(role)
        deadline = time.monotonic() + timeout
        with zenoh.open(client_config(self.connect, 10000, str(self.auth), "status")) as session:
            while time.monotonic() < deadline:
                for reply in session.get(key, timeout=2.0):
                    if reply.ok is not None and decode(StatusMessage, reply.ok.payload.to_bytes()).episode == episode:
                        return
                time.sleep(0.01)
        raise AssertionError(f"the {role} was not in episode {episode} within {timeout} s:\n{self.output()[-4000:]}")

    def status(self, role: str = "learner", tries: int = 3) -> dict | None:
        """``imitlang status --json`` of a role, with the status credentials; None when it does not answer."""
        for _ in range(tries):
            done = subprocess.run([sys.executable, "-m", "imitlang", "status", "--connect", self.connect, "--run",
                                   self.run_id, "--role", role, "--auth", str(self.auth), "--json", "--timeout", "10"],
                                  cwd=ROOT, env=ENV, capture_output=True, text=True, timeout=60)
            if done.returncode == 0:
                return json.loads(done.stdout)[0]
            self.status_error = done.stderr.strip()[-2000:]
        return None

    # -- closing --------------------------------------------------------
    def close(self) -> list[str]:
        """Stop what is left; the command lines of any process of the run still alive after that."""
        stop_groups(self.every, 10.0, resume=True)
        time.sleep(0.2)
        return pids_matching(f"--run {self.run_id}") + pids_matching(f"router .*{self.folder}")

    def __enter__(self) -> "Deployment":
        return self

    def __exit__(self, *exc) -> None:
        left = self.close()
        assert not left, f"processes left behind: {left}"
