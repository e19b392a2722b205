"""The demonstrator process: the experiment of one seed over the bus, and what only a run has.

It plays the demonstrator and the interactant of the paper and is the only
role that knows the true tasks (it scores with them). The experiment is
:func:`imitlang.evaluation.experiment.run_seed`, the same as ``imitlang
evaluate``'s, talking to the learner and the robot services through
:mod:`imitlang.services.remote_roles` (which also survives their faults).
What only a run has is here: it waits for the learner and the robot
(liveliness), lists the processes, records the demonstrations, the ideal
shapes and the scored episodes (:class:`RunObserver`), publishes each
score on ``score/<episode>``, and finally writes the results JSON
(:class:`imitlang.evaluation.records.RunRecord`) and publishes ``control``
stop.

A role missing for longer than the grace period ends the run: the results
file then says why and keeps every finished episode
(:class:`imitlang.evaluation.records.FailedRun`), and the exit status is 1.
SIGINT or SIGTERM ends it the same way, with the status ``interrupted``,
the signal as the reason and exit status 130: a stopped run keeps what it
finished.
"""

from __future__ import annotations

import json
import os
import signal
import time
from concurrent.futures import Future, ThreadPoolExecutor

import numpy as np

from imitlang.evaluation.dataset import Scene
from imitlang.evaluation.experiment import run_seed, seed_material
from imitlang.evaluation.metrics import adjusted_rand_index
from imitlang.evaluation.records import EpisodeRecord, FailedRun, RunEpisodeRecord, RunRecord, write_json
from imitlang.evaluation.roles import Choice, ExperimentObserver, FoundTasks, Lesson, Reproduction
from imitlang.evaluation.setup import experiment_setup
from imitlang.io.protocol import Control, ProcessInfo, ProtocolError, StatusMessage, decode
from imitlang.io.recording import Recorder
from imitlang.speech.hearing import Hearing
from imitlang.world.ideal_shape import IdealShape

from .bus import ALL_REPLIES, Service, log
from .remote_roles import PEERS, RemoteLearner, RemoteRobot, RunFailed, Watch

ROLE = "demonstrator"


def wait_for_peers(bus: Service, roles: set[str], timeout: float) -> None:
    """Block until every role in ``roles`` has a liveliness token up."""
    deadline = time.monotonic() + timeout
    while not roles <= bus.alive_roles():
        if time.monotonic() > deadline:
            raise RunFailed(f"roles {sorted(roles - bus.alive_roles())} not up after {timeout} s")
        time.sleep(0.1)


def processes(bus: Service) -> list[ProcessInfo]:
    """The role, pid and host of every role answering ``status/*``."""
    found = {}
    for reply in bus.session.get(bus.keys.status(), timeout=5.0, **ALL_REPLIES):
        if reply.ok is not None:
            status = decode(StatusMessage, reply.ok.payload.to_bytes())
            found[status.role] = ProcessInfo(role=status.role, pid=status.pid, host=status.host)
    return [found[r] for r in sorted(found)]


class RunObserver(ExperimentObserver):
    """What the run does at each step of the experiment: its recording, its log, the scores it publishes.

    Parameters
    ----------
    bus : Service
    recorder : Recorder
    hearing : Hearing
    finished : list
        Gets each finished episode's :class:`RunEpisodeRecord`, for the results of a run that fails later.

    Attributes
    ----------
    step : int
        Ticks on the recording's reproduction timeline so far, a gap after each episode.
    labels, truth : list
        The found and the true task of each demonstration, once grouped.
    """

    def __init__(self, bus: Service, recorder: Recorder, hearing: Hearing, finished: list[RunEpisodeRecord]) -> None:
        self.bus = bus
        self.recorder = recorder
        self.hearing = hearing
        self.finished = finished
        self.step = 0
        self.labels: list[int] = []
        self.truth: list[str] = []

    def lesson(self, lesson: Lesson, truth: list[str]) -> None:
        demos = lesson.demonstrations
        self.recorder.raw_demonstrations(
            [d.id for d in demos], [d.positions for d in demos], np.array([d.object_position for d in demos]),
            np.array([d.speech for d in demos]),
            "```\n" + json.dumps(self.hearing.description(), indent=1, default=str) + "\n```")

    def grouped(self, found: FoundTasks, truth: list[str]) -> None:
        self.labels, self.truth = [int(v) for v in found.labels], list(truth)
        log(ROLE, f"learner found {found.n_tasks} tasks, ARI {adjusted_rand_index(truth, found.labels):.3f}")

    def scene(self, scene: Scene, shape: IdealShape) -> None:
        self.bus.state = f"scene {scene.episode}"
        self.recorder.ideal_shape(scene.episode, self.step, shape.outline)

    def episode(self, scene: Scene, choice: Choice, reproduction: Reproduction, record: EpisodeRecord) -> None:
        done = RunEpisodeRecord(**dict(record), attempts=reproduction.attempts)
        self.bus.put(self.bus.keys.score(scene.episode), done.score())
        self.finished.append(done)
        self.step += reproduction.ticks + 1
        result = "success" if done.success else "failure"
        self.recorder.result(scene.episode, reproduction.ticks, self.step - 1,
                             f"**episode {scene.episode}**: set for task **{scene.task.name}**, learner chose found "
                             f"task {choice.task} (= {done.selected_task}), framing {choice.framing}; "
                             f"{reproduction.ticks} ticks, ended by {reproduction.ended_by}; error "
                             f"{done.reproduction_error:.3f}, laps {done.laps:.2f}: **{result}**",
                             done.model_dump())
        log(ROLE, f"episode {scene.episode}: task {scene.task.name} -> {done.selected_task} ({choice.framing}), "
                  f"{reproduction.ticks} ticks, {result}"
                  + (f", after {done.attempts} attempts" if done.attempts > 1 else ""))


def prepare(args, recorder: Recorder):
    """The seed's setup and material (:func:`~imitlang.evaluation.experiment.seed_material`), the environment
    sounds recorded: what the demonstrator makes before it needs the others, on a thread while it connects and
    they start."""
    scenario, config, hearing = experiment_setup(args, args.seed)
    material = seed_material(scenario, args.seed, hearing, bool(args.incremental))
    environment = hearing.environment_sounds
    recorder.sounds([s.wave for s in environment], [f"env_{i:03d}" for i in range(len(environment))])
    return scenario, config, hearing, material


def run(args, bus: Service, recorder: Recorder, finished: list[RunEpisodeRecord], prepared: Future) -> RunRecord:
    """The experiment for one seed over the bus; returns the results record.

    ``finished`` gets each finished episode as it comes, for the results of
    a run that fails later; ``prepared`` is :func:`prepare`'s (its error,
    if any, is raised here).
    """
    bus.state = "preparing the demonstrations"
    scenario, config, hearing, material = prepared.result()
    keys = bus.keys
    watch = Watch(bus, args.grace)
    bus.state = "waiting for the learner and the robot"
    wait_for_peers(bus, set(PEERS), args.wait)
    bus.watch(keys.alive())
    bus.subscribe(keys.episode())
    procs = processes(bus)
    log(ROLE, "processes: " + ", ".join(f"{p.role} pid {p.pid} on {p.host}" for p in procs))

    deadline = args.grace + args.wait
    learner = RemoteLearner(bus, watch, hearing, deadline, args.learn_timeout)
    robot = RemoteRobot(bus, watch, learner, args.attempts, args.episode_timeout, deadline)
    observer = RunObserver(bus, recorder, hearing, finished)
    record = run_seed(scenario, args.seed, config, hearing, observer, incremental=bool(args.incremental),
                      roles=(learner, robot), material=material)
    moments = {**learner.moments, "write_out": time.time()}
    return RunRecord(**{**dict(record), "episodes": observer.finished}, status="complete", moments=moments,
                     episodes_redone=sum(e.attempts > 1 for e in observer.finished),
                     speech_source=hearing.description(), labels=observer.labels, truth=observer.truth,
                     run_id=keys.run_id, scenario=scenario.name, variant=config.name, processes=procs)


class Interrupted(BaseException):
    """SIGINT or SIGTERM arrived: the run stops, keeping its finished episodes (a ``BaseException``, as
    ``KeyboardInterrupt``, so that no ``except Exception`` on the way takes it for a fault)."""


def _interrupt(signum, _frame) -> None:
    raise Interrupted(f"interrupted by {signal.Signals(signum).name}")


def _ignore(signals) -> None:
    for signum in signals:
        signal.signal(signum, signal.SIG_IGN)


def serve(args) -> int:
    """Run the demonstrator: the whole experiment of one seed; returns the exit code."""
    os.environ.setdefault("RERUN_ANALYTICS", "off")
    code = 0
    previous = {s: signal.signal(s, _interrupt) for s in (signal.SIGINT, signal.SIGTERM)}
    recorder = Recorder(args.run_id, args.record, viewer=args.viewer)
    preparing = ThreadPoolExecutor(1, thread_name_prefix="prepare")
    prepared = preparing.submit(prepare, args, recorder)
    preparing.shutdown(wait=False)
    with Service(ROLE, args.run_id, args.connect, 30000, args.auth) as bus:
        bus.announce()  # alive once its keys are declared
        log(ROLE, f"up, pid {bus.info.pid}, run {args.run_id}")
        finished: list[RunEpisodeRecord] = []
        try:
            record = run(args, bus, recorder, finished, prepared)
            if not any(p.role == ROLE for p in record.processes):
                record.processes.append(bus.info)
            record.requests_asked_again = bus.requests_asked_again
            _write(args.json, record)
            reason = "done"
        except (RunFailed, TimeoutError, ProtocolError, ValueError) as exc:
            log(ROLE, f"failed: {exc}")
            reason, code = f"failed: {exc}", 1
            _write(args.json, FailedRun(status="failed", reason=str(exc), seed=args.seed, run_id=args.run_id,
                                        episodes=finished))
        except Interrupted as exc:
            _ignore(previous)  # a second signal while writing does not cut the file short
            log(ROLE, f"{exc}; {len(finished)} episodes finished")
            reason, code = str(exc), 130
            _write(args.json, FailedRun(status="interrupted", reason=str(exc), seed=args.seed, run_id=args.run_id,
                                        episodes=finished))
        _ignore(previous)  # the results are written: the others are told to stop, whatever arrives now
        bus.state = "stopping"
        bus.put(bus.keys.control, Control(command="stop", reason=reason))
        time.sleep(0.2)
    recorder.close()
    log(ROLE, "stopped")
    return code


def _write(path: str | None, record: RunRecord | FailedRun) -> None:
    if path:
        write_json(path, record)
        log(ROLE, f"wrote {path}")
