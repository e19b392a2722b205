"""``imitlang run``: a local router and the three roles as separate processes.

Checks the experiment's setup first (scenario, speech folder, recordings,
options: one line naming the option or file, exit status 2, before any
process starts), writes fresh credentials for the run
(:mod:`imitlang.services.security`) into ``DIR/<run-id>.data/auth``, then
starts ``imitlang router`` on 127.0.0.1 and a free port with them, and the
learner (with its data folder ``DIR/<run-id>.data/learner``), the robot and
the demonstrator, each ``python -m imitlang <role> --auth ...`` with this
Python, in one process group; each dies with the launcher, even one killed
with SIGKILL (``PR_SET_PDEATHSIG``).

It supervises them as systemd or compose ``restart: on-failure`` would: a
router, learner or robot that exits while the demonstrator runs is started
again with the same options (the learner takes up its data folder). When
the demonstrator ends, the others get ``control`` stop; anything still
running after the timeouts is killed with its group. The per-process
recordings (one per life of a process) are merged with a default blueprint
into ``DIR/<run-id>.rrd`` (``rerun rrd merge``); with ``--viewer`` every
process also streams live to a Rerun viewer. The demonstrator leaves
``DIR/<run-id>.json``; ``DIR/<run-id>.data/learner`` keeps what the
learner was taught and learned, and the run's credentials are deleted when
it ends. Relative paths are the caller's.
"""

from __future__ import annotations

import ctypes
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

from imitlang.evaluation.records import FailedRun, RunRecord, read_json, write_json
from imitlang.evaluation.results import ORACLE_NOTE, print_episodes, print_results
from imitlang.evaluation.setup import experiment_setup
from imitlang.io.recording import save_blueprint, send_blueprint
from imitlang.io.teaching import kept_settings
from imitlang.learning.multitask_learner import learner_config
from imitlang.world.scenario import builtin_scenarios, load_scenario

from .role_options import DEFAULT_TEACH_OUT
from .security import write_credentials

ROLES = ("learner", "robot", "demonstrator")
#: Roles started again when they exit while the demonstrator runs.
SUPERVISED = ("router", "learner", "robot")
MAX_RESTARTS = 5
_PR_SET_PDEATHSIG = 1


def _die_with_parent() -> None:
    """In the child, before exec: SIGKILL when the launcher dies, however it dies."""
    try:
        ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)
    except (OSError, AttributeError):  # not Linux: the process group is the fallback
        pass


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_for_port(port: int, timeout: float, what: str = "router") -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.05)
    raise TimeoutError(f"{what} not listening on port {port} after {timeout} s")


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
    if getattr(args, "incremental", False):
        argv.append("--incremental")
    if getattr(args, "no_cache", False):
        argv.append("--no-cache")
    return argv


def merge(parts: list[Path], out: Path) -> None:
    """``rerun rrd merge`` the parts into ``out``."""
    present = [str(p) for p in parts if p.exists()]
    cmd = [rerun_cli(), "rrd", "merge", *present, "-o", str(out)]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=120,
                          env={**os.environ, "RERUN_ANALYTICS": "off"})
    if done.returncode != 0:
        raise RuntimeError(f"rerun rrd merge failed ({done.returncode}): {done.stderr.strip()[-2000:]}")


def print_run(record: RunRecord, out=sys.stdout) -> None:
    """The results of a run: one line per episode, the seed's line and summary, the processes."""
    print(file=out)
    print_episodes(record, out)
    print(file=out)
    speech = record.speech_source
    note = ORACLE_NOTE if speech.get("kind") == "oracle" else json.dumps(speech.get("source", speech))
    print_results([record], note, out)
    print("processes: " + ", ".join(f"{p.role} (pid {p.pid}, {p.host})" for p in record.processes), file=out)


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


def resolve_paths(args) -> None:
    """Make the caller's relative paths absolute (the roles may run elsewhere)."""
    args.out = str(Path(args.out).resolve())
    if str(args.scenario) not in builtin_scenarios():
        args.scenario = str(Path(args.scenario).resolve())
    if getattr(args, "speech_dir", None):
        args.speech_dir = str(Path(args.speech_dir).resolve())


def check_setup(args) -> None:
    """Everything the demonstrator would meet in its setup, found now (raises ``ValueError``,
    ``ScenarioError`` or ``FileNotFoundError`` naming the option or file)."""
    if args.grace <= 0:
        raise ValueError(f"--grace must be positive, not {args.grace:g}")
    if args.timeout <= 0:
        raise ValueError(f"--timeout must be positive, not {args.timeout:g}")
    experiment_setup(args, args.seed)


class Supervisor:
    """The run's processes: started, watched, started again when one exits early."""

    def __init__(self, env: dict, stdout, parts_dir: Path) -> None:
        self.env = env
        self.stdout = stdout
        self.parts_dir = parts_dir
        self.procs: dict[str, subprocess.Popen] = {}
        self.argv: dict[str, list[str]] = {}
        self.lives: dict[str, int] = {}
        self.pgid: int | None = None
        self.router_port: int | None = None

    def record(self, name: str) -> Path:
        life = self.lives.get(name, 1)
        return self.parts_dir / (f"{name}.rrd" if life == 1 else f"{name}-{life}.rrd")

    def spawn(self, name: str, argv: list[str], recorded: bool = True) -> None:
        self.argv[name] = argv
        self.lives[name] = self.lives.get(name, 0) + 1
        full = [*argv, "--record", str(self.record(name))] if recorded else argv
        self.procs[name] = subprocess.Popen([sys.executable, "-m", "imitlang", name, *full], env=self.env,
                                            stdout=self.stdout, process_group=0 if self.pgid is None else self.pgid,
                                            preexec_fn=_die_with_parent)
        if self.pgid is None:
            self.pgid = self.procs[name].pid

    def restart_exited(self) -> None:
        """Start again each supervised process that has failed (``restart: on-failure``)."""
        for name in SUPERVISED:
            proc = self.procs.get(name)
            if proc is None or proc.poll() is None or proc.returncode == 0:
                continue
            if self.lives[name] > MAX_RESTARTS:
                continue
            print(f"[launcher] the {name} exited ({proc.returncode}); starting it again", file=sys.stderr, flush=True)
            self.spawn(name, self.argv[name], recorded=name != "router")

    def supervise(self, name: str, timeout: float) -> int | None:
        """Wait for ``name`` to exit, starting failed supervised processes again meanwhile.

        Returns its exit status, or None when it still runs after ``timeout`` seconds.
        """
        deadline = time.monotonic() + timeout
        while True:
            try:
                return self.procs[name].wait(0.5)
            except subprocess.TimeoutExpired:
                if time.monotonic() > deadline:
                    return None
                self.restart_exited()

    def parts(self) -> list[Path]:
        return sorted(self.parts_dir.glob("*.rrd"))

    def kill_all(self) -> None:
        if self.pgid is not None and any(p.poll() is None for p in self.procs.values()):
            try:
                os.killpg(self.pgid, signal.SIGKILL)
            except ProcessLookupError:
                pass


def live_viewer(viewer: str | None, env: dict) -> str | None:
    """The URL to stream to: ``viewer`` itself, or a Rerun viewer started now for ``"spawn"``.

    A spawned viewer is the user's: it is not in the run's process group and
    stays open after the run, for looking at what it received.
    """
    if viewer is None or viewer != "spawn":
        return viewer
    port = free_port()
    subprocess.Popen([rerun_cli(), "--port", str(port), "--bind", "127.0.0.1"], env=env, start_new_session=True,
                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    wait_for_port(port, 30.0, "the Rerun viewer")
    return f"rerun+http://127.0.0.1:{port}/proxy"


def _raise_interrupt(*_) -> None:
    """SIGTERM handler of the launchers: handled as Ctrl-C, so that their ``finally`` stops the processes."""
    raise KeyboardInterrupt("terminated")


def start_bus(runner: Supervisor, auth: Path, run_id: str, lifetime: float, grace: float, viewer: str | None,
              framings: tuple[str, ...]) -> list[str]:
    """Start the router on 127.0.0.1 and a free port (and the live viewer, if asked for).

    Returns the options every role is started with: the router, the run,
    the lifetime, the credentials, the grace period, the viewer. The router
    is not waited for: the roles, started next, connect when it listens
    (their imports take longer than its start); :func:`router_listens`
    checks it did.
    """
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    runner.spawn("router", ["--listen", endpoint, "--auth", str(auth), "--lifetime", str(lifetime + 60)],
                 recorded=False)
    runner.router_port = port
    print(f"[launcher] run {run_id}: router on {endpoint}", flush=True)
    common = ["--connect", endpoint, "--run", run_id, "--lifetime", str(lifetime + 30), "--auth", str(auth),
              "--grace", str(grace)]
    url = live_viewer(viewer, runner.env)
    if url is not None:
        send_blueprint(url, run_id, framings)
        common += ["--viewer", url]
        print(f"[launcher] streaming live to the Rerun viewer at {url}", flush=True)
    return common


def router_listens(runner: Supervisor) -> None:
    """Wait until the router started by :func:`start_bus` listens (``TimeoutError`` after 15 s)."""
    wait_for_port(runner.router_port, 15.0)


def serve(args) -> int:
    """Run the distributed experiment; returns the exit code.

    ``args`` has ``scenario, variant, speech, seed, out, run_id, timeout,
    grace`` (and optionally ``speech_dir, trigger_words, prototype_speakers``,
    ``keep_parts``, ``quiet``).
    """
    os.environ["RERUN_ANALYTICS"] = "off"
    resolve_paths(args)
    check_setup(args)
    run_id = args.run_id or default_run_id(args.seed)
    out_dir = Path(args.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    parts_dir = out_dir / f"{run_id}.parts"
    shutil.rmtree(parts_dir, ignore_errors=True)
    parts_dir.mkdir()
    data_dir = out_dir / f"{run_id}.data"
    shutil.rmtree(data_dir, ignore_errors=True)
    auth = data_dir / "auth"
    write_credentials(auth)
    rrd, results = out_dir / f"{run_id}.rrd", out_dir / f"{run_id}.json"
    results.unlink(missing_ok=True)
    env = {**os.environ, "RERUN_ANALYTICS": "off", "PYTHONUNBUFFERED": "1"}
    stdout = subprocess.DEVNULL if getattr(args, "quiet", False) else None
    runner = Supervisor(env, stdout, parts_dir)
    started = time.monotonic()
    timeout = float(args.timeout)
    previous = signal.signal(signal.SIGTERM, _raise_interrupt)
    try:
        common = start_bus(runner, auth, run_id, timeout, args.grace, args.viewer, framings_for(args))
        # the demonstrator first: it has the most to prepare before the others are needed
        runner.spawn("demonstrator", [*common, "--json", str(results), *_experiment_argv(args)])
        runner.spawn("learner", [*common, "--data-dir", str(data_dir / "learner")])
        runner.spawn("robot", common)
        router_listens(runner)
        save_blueprint(parts_dir / "blueprint.rrd", run_id, framings_for(args))  # for the merge, while they work
        code = runner.supervise("demonstrator", timeout - (time.monotonic() - started))
        if code is None:
            print(f"[launcher] the run took more than {timeout} s; stopping it", file=sys.stderr, flush=True)
            code = 124
        workers = {k: v for k, v in runner.procs.items() if k != "router"}
        _stop(workers, None, 20.0)
        runner.procs["router"].send_signal(signal.SIGTERM)
        codes = {k: p.returncode for k, p in workers.items()}
        if code == 0 and all(c in (0, None) for c in codes.values()):  # the recordings are whole: merged while
            merge(runner.parts(), rrd)  # the router stops
        _stop(runner.procs, runner.pgid, 10.0)
        codes = {k: p.returncode for k, p in runner.procs.items()}
        if code != 0 or any(c not in (0, None) for c in codes.values()):
            print(f"[launcher] failed: exit codes {codes}"
                  + (f"; the results say why: {results}" if results.exists() else ""), file=sys.stderr, flush=True)
            return code or 1
        if not getattr(args, "keep_parts", False):
            shutil.rmtree(parts_dir, ignore_errors=True)
        print_run(read_json(RunRecord, results))
        restarted = {k: n - 1 for k, n in runner.lives.items() if n > 1}
        if restarted:
            print("restarted: " + ", ".join(f"{k} {n} times" for k, n in restarted.items()), flush=True)
        print(f"\nwrote {rrd} and {results} in {time.monotonic() - started:.1f} s; "
              f"view it with: rerun {rrd}", flush=True)
        return 0
    except KeyboardInterrupt as exc:
        signal.signal(signal.SIGTERM, signal.SIG_IGN)  # stopping already: a second signal does not cut it short
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        print("[launcher] interrupted; the demonstrator writes what is finished, every process stops",
              file=sys.stderr, flush=True)
        _interrupted(runner, results, run_id, args.seed,
                     signal.SIGTERM if str(exc) == "terminated" else signal.SIGINT)
        shutil.rmtree(parts_dir, ignore_errors=True)
        print(f"[launcher] interrupted; the finished episodes are in {results}", file=sys.stderr, flush=True)
        return 130
    finally:
        signal.signal(signal.SIGTERM, previous)
        signal.signal(signal.SIGINT, signal.default_int_handler)
        runner.kill_all()
        shutil.rmtree(auth, ignore_errors=True)  # the run's passwords are of no use after it


def _interrupted(runner: Supervisor, results: Path, run_id: str, seed: int, signum: signal.Signals) -> None:
    """Stop an interrupted run so that its results file says so (``status: interrupted``).

    The demonstrator, sent the same signal, writes its finished episodes and
    tells the others to stop; when it had not started (or does not answer
    within the grace of :func:`_stop`), the launcher writes the file itself.
    """
    demonstrator = runner.procs.get("demonstrator")
    if demonstrator is not None and demonstrator.poll() is None:
        demonstrator.send_signal(signum)
        _stop({"demonstrator": demonstrator}, None, 15.0)
    workers = {k: v for k, v in runner.procs.items() if k not in ("router", "demonstrator")}
    _stop(workers, None, 10.0)
    if "router" in runner.procs:
        runner.procs["router"].send_signal(signal.SIGTERM)
    _stop(runner.procs, runner.pgid, 5.0)
    if not results.exists():
        write_json(results, FailedRun(status="interrupted", reason=f"interrupted by {signum.name}", seed=seed,
                                      run_id=run_id, episodes=[]))


def framings_for(args) -> tuple[str, ...]:
    """Names of the framings of the learner variant (the blueprint has a view per framing)."""
    return tuple(f.name for f in learner_config(args.variant).grouping.framings)


def resumed_folder(args) -> Path | None:
    """The data folder that ``--resume`` names (None without it), ``--out`` and ``--run-id`` set from it.

    ``--resume OUT/<run-id>.data`` stands for ``--out OUT --run-id <run-id>``;
    either given as well must say the same (``ValueError`` naming it).
    """
    if args.resume is None:
        args.out = args.out or DEFAULT_TEACH_OUT
        return None
    folder = Path(args.resume).resolve()
    run_id = folder.name[: -len(".data")]
    if args.run_id not in (None, run_id):
        raise ValueError(f"--run-id {args.run_id}: --resume {args.resume} is the session {run_id!r}")
    if args.out is not None and Path(args.out).resolve() != folder.parent:
        raise ValueError(f"--out {args.out}: the session of --resume {args.resume} is in {folder.parent}")
    args.out, args.run_id = str(folder.parent), run_id
    return folder


def check_resumed(args, scenario, folder: Path) -> None:
    """Refuse to take a session up with another scenario, variant or seed than it was taught with (``ValueError``).

    What the teacher kept cannot be read: nothing is checked here, and the
    teacher names the file when it starts.
    """
    try:
        kept = kept_settings(folder / "teacher")
    except (OSError, ValueError):
        return
    for option, given, taught in (("--scenario", scenario.name, kept.get("scenario")),
                                  ("--variant", args.variant, kept.get("variant")),
                                  ("--seed", args.seed, kept.get("seed"))):
        if taught is not None and given != taught:
            raise ValueError(f"{option} {given}: the session of --resume {args.resume} was taught with {option} "
                             f"{taught}; give the same to take it up")


def keep_earlier_recordings(parts_dir: Path, rrd: Path) -> None:
    """Before a session is taken up: its earlier recordings renamed ``earlier-<n>-...`` among the parts.

    Each process writes its recording under its own name (``learner.rrd``);
    a crashed session left its parts unmerged, and a finished one left
    ``<run-id>.rrd``. Renamed, they are not overwritten, and the merge at the
    end puts every life of the session in one recording.
    """
    parts_dir.mkdir(parents=True, exist_ok=True)
    (parts_dir / "blueprint.rrd").unlink(missing_ok=True)  # saved again at the end
    life = next(n for n in range(1, 10_000) if not any(parts_dir.glob(f"earlier-{n}-*")))
    earlier = [p for p in parts_dir.glob("*.rrd") if not p.name.startswith("earlier-")]
    for path in earlier + ([rrd] if rrd.exists() else []):
        os.replace(path, parts_dir / f"earlier-{life}-{path.name}")


def teach(args) -> int:
    """``imitlang teach``: a router, the learner, the robot and the teacher's page; returns the exit code.

    Runs until the person presses "Finish teaching" on the page, or the
    launcher is interrupted (Ctrl-C, SIGTERM), which the teacher is told
    with SIGTERM so that it ends as from the page: it writes the session's
    data set (``DIR/<run-id>.session.zip``) and tells the others to stop;
    the recordings are then merged into ``DIR/<run-id>.rrd``. The learner
    keeps what it holds in ``DIR/<run-id>.data/learner`` and the teacher its
    session in ``DIR/<run-id>.data/teacher``; ``--resume DIR/<run-id>.data``
    starts again on both folders, as they are (:func:`resumed_folder`), and
    the teacher takes the session up.
    """
    os.environ["RERUN_ANALYTICS"] = "off"
    resumed = resumed_folder(args)
    resolve_paths(args)
    scenario = load_scenario(args.scenario)
    if resumed is not None:
        check_resumed(args, scenario, resumed)
    framings = framings_for(args)
    if not 0 <= args.port <= 65535:
        raise ValueError(f"--port must be 0 (any free port) to 65535, not {args.port}")
    if args.port:
        with socket.socket() as s:
            try:
                s.bind(("127.0.0.1", args.port))
            except OSError as exc:
                raise ValueError(f"--port {args.port}: {exc.strerror} on 127.0.0.1 (another page? --port 0 takes "
                                 "any free port)") from None
    run_id = args.run_id or f"teach-{datetime.now().strftime('%Y%m%d-%H%M%S')}"
    out_dir = Path(args.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    parts_dir, data_dir = out_dir / f"{run_id}.parts", out_dir / f"{run_id}.data"
    rrd, session = out_dir / f"{run_id}.rrd", out_dir / f"{run_id}.session.zip"
    if resumed is None:
        for folder in (parts_dir, data_dir):
            shutil.rmtree(folder, ignore_errors=True)
        parts_dir.mkdir()
    else:
        keep_earlier_recordings(parts_dir, rrd)
        print(f"[launcher] taking up the session in {data_dir}", flush=True)
    auth = data_dir / "auth"
    write_credentials(auth)
    env = {**os.environ, "RERUN_ANALYTICS": "off", "PYTHONUNBUFFERED": "1"}
    runner = Supervisor(env, None, parts_dir)
    lifetime = float(args.timeout)
    previous = signal.signal(signal.SIGTERM, _raise_interrupt)
    try:
        common = start_bus(runner, auth, run_id, lifetime, args.grace, args.viewer, framings)
        runner.spawn("learner", [*common, "--data-dir", str(data_dir / "learner")])
        runner.spawn("robot", common)
        router_listens(runner)
        teacher_argv = [*common, "--scenario", str(args.scenario), "--variant", args.variant, "--seed", str(args.seed),
                        "--port", str(args.port), "--session", str(session), "--data-dir", str(data_dir / "teacher")]
        if args.url_file:
            teacher_argv += ["--url-file", str(Path(args.url_file).resolve())]
        runner.spawn("teacher", teacher_argv, recorded=False)
        code = runner.supervise("teacher", lifetime)
        if code is None:
            print(f"[launcher] teaching went on for {lifetime:g} s; stopping", file=sys.stderr, flush=True)
            runner.procs["teacher"].send_signal(signal.SIGTERM)
            code = runner.procs["teacher"].wait(30)
    except KeyboardInterrupt:
        teacher = runner.procs.get("teacher")
        if teacher is None:
            runner.kill_all()
            return 130
        print("[launcher] stopping: the teacher writes the session, the recordings are merged", flush=True)
        teacher.send_signal(signal.SIGTERM)
        try:
            code = teacher.wait(30)
        except subprocess.TimeoutExpired:
            code = 1
    finally:
        signal.signal(signal.SIGTERM, previous)
    try:
        workers = {k: v for k, v in runner.procs.items() if k not in ("router", "teacher")}
        _stop(workers, None, 20.0)
        runner.procs["router"].send_signal(signal.SIGTERM)
        _stop(runner.procs, runner.pgid, 10.0)
        save_blueprint(parts_dir / "blueprint.rrd", run_id, framings)
        merge(runner.parts(), rrd)
        shutil.rmtree(parts_dir, ignore_errors=True)
    finally:
        runner.kill_all()
        shutil.rmtree(auth, ignore_errors=True)
    print(f"\nwrote {rrd} (view it with: rerun {rrd})" + (f" and {session}" if session.exists() else ""), flush=True)
    if code != 0:
        print(f"[launcher] the teacher ended with status {code}; take the session up again with: imitlang teach "
              f"--resume {data_dir}", file=sys.stderr, flush=True)
    return 0 if code == 0 else 1
