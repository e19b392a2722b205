"""The demonstrator process: teaches, sets the scenes, scores, writes the results.

It plays the demonstrator and the interactant of the paper and is the only
role that knows the true tasks (it scores with them, as ``evaluate`` does).
It waits for the learner and the robot (liveliness), announces everything
it will send (``learner/setup``: the ids of the sounds and demonstrations,
the number of scenes), sends the environment sounds and the demonstrations
the learner does not hold yet (``learner/holds``; ``sound/<id>``,
``demo/<id>``: queries, the reply is the acknowledgement), asks it to group
(``learner/learn``), then for each reproduction scene sends the learner what
it perceives (``scene/<episode>``), has the robot run the episode
(``robot/setup/<episode>``), waits for ``episode/<episode>``, publishes the
score on ``score/<episode>`` and finally writes the results JSON and
publishes ``control`` stop.

Faults are survived: every request is retried until its deadline, a
learner that restarts is asked what it holds and sent the rest, and an
episode that a fault interrupts (a role restarted or reconnected while it
ran, or an outcome that is an error) is redone with the next attempt
number, which the results record. A role missing for longer than the grace
period ends the run: the results file then says why and keeps every
finished episode, and the exit status is 1.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import numpy as np

from imitlang.evaluation.dataset import make_demonstrations, make_scenes
from imitlang.evaluation.metrics import adjusted_rand_index
from imitlang.evaluation.scoring import majority_labels, score_episode, seed_record
from imitlang.evaluation.setup import experiment_setup
from imitlang.io.protocol import (
    Ack,
    Control,
    DemonstrationMessage,
    EpisodeOutcome,
    EpisodeScore,
    EpisodeSetup,
    ExperimentSetup,
    LearnerHoldings,
    LearnRequest,
    LearnResult,
    ProcessInfo,
    ProtocolError,
    SceneMessage,
    SelectionMessage,
    SoundMessage,
    StatusMessage,
    StopRule,
    Utterance,
    decode,
)
from imitlang.io.recording import Recorder
from imitlang.numerics.seeds import SeedStreams, episode_rng
from imitlang.world.ideal_shape import IdealShape

from .bus import ALL_REPLIES, Item, Peers, Service, log

ROLE = "demonstrator"
PEERS = ("learner", "robot")


class RunFailed(RuntimeError):
    """The experiment could not go on (a peer gone, no reply)."""


def wait_for_peers(bus: Service, roles: set[str], timeout: float) -> None:
    """Block until every role in ``roles`` has a liveliness token up."""
    deadline = time.monotonic() + timeout
    while not roles <= bus.alive_roles():
        if time.monotonic() > deadline:
            raise RunFailed(f"roles {sorted(roles - bus.alive_roles())} not up after {timeout} s")
        time.sleep(0.1)


def processes(bus: Service) -> list[dict]:
    """``{"role", "pid", "host"}`` of every role answering ``status/*``."""
    found = {}
    for reply in bus.session.get(bus.keys.status(), timeout=5.0, **ALL_REPLIES):
        if reply.ok is not None:
            status = decode(StatusMessage, reply.ok.payload.to_bytes())
            found[status.role] = ProcessInfo(role=status.role, pid=status.pid, host=status.host).model_dump()
    return [found[r] for r in sorted(found)]


class Watch:
    """What the demonstrator learns between its requests: who is up, and the episodes' outcomes."""

    def __init__(self, bus: Service, grace: float) -> None:
        self.bus = bus
        self.peers = Peers(grace)
        self.outcomes: dict[tuple[int, int], EpisodeOutcome] = {}

    def take(self, item: Item) -> None:
        if item.kind in ("alive", "gone"):
            role = self.bus.keys.last(item.key)
            back = item.kind == "alive" and role in self.peers.missing_since
            self.peers.update(item, self.bus.keys)
            if role in PEERS and (back or item.kind == "gone"):
                log(ROLE, f"the {role} is {'up again' if back else 'missing'}")
        elif item.key.startswith(self.bus.keys.episode("")):
            outcome = self.bus.parse(EpisodeOutcome, item)
            if outcome is not None:
                self.outcomes[(outcome.episode, outcome.attempt)] = outcome

    def pump(self) -> None:
        """Take what arrived; raise :class:`RunFailed` when a peer has been gone past the grace period."""
        while (item := self.bus.next(0)) is not None:
            self.take(item)
        for role in PEERS:
            if self.peers.gone(role):
                raise RunFailed(f"the {role} has been gone for more than {self.peers.grace:g} s")

    def lives(self) -> dict[str, int]:
        return self.peers.lives()

    def outcome(self, episode: int, attempt: int, lives: dict[str, int], timeout: float) -> EpisodeOutcome | None:
        """The robot's outcome of (episode, attempt), or None when a peer came back meanwhile (interrupted)."""
        deadline = time.monotonic() + timeout
        last_poll = time.monotonic()
        while time.monotonic() < deadline:
            item = self.bus.next(0.2)
            if item is not None:
                self.take(item)
            self.pump()
            if (episode, attempt) in self.outcomes:
                return self.outcomes[(episode, attempt)]
            if self.lives() != lives:
                return None
            if time.monotonic() - last_poll > 2.0:  # the put may have been lost: ask the robot
                last_poll = time.monotonic()
                for reply in self.bus.session.get(self.bus.keys.episode(episode), timeout=2.0):
                    if reply.ok is not None:
                        outcome = decode(EpisodeOutcome, reply.ok.payload.to_bytes())
                        self.outcomes[(outcome.episode, outcome.attempt)] = outcome
        raise RunFailed(f"episode {episode} not over after {timeout:g} s")


def teach(bus: Service, watch: Watch, setup: ExperimentSetup, sounds: list[SoundMessage],
          demos: list[DemonstrationMessage], deadline: float, learn_timeout: float, passes: int = 10) -> LearnResult:
    """Send the learner what it does not hold, then have it group; again after each restart of it."""
    keys = bus.keys
    for _ in range(passes):
        lives = watch.lives().get("learner", 0)
        try:
            holds: LearnerHoldings = bus.request(keys.learner_holds, None, LearnerHoldings, deadline=deadline,
                                                 on_miss=watch.pump)
            if holds.setup:
                log(ROLE, f"the learner holds {len(holds.sound_ids)} sounds and {len(holds.demonstration_ids)} "
                          "demonstrations already")
            else:
                bus.request(keys.learner_setup, setup, Ack, deadline=deadline, on_miss=watch.pump)
            bus.state = "sending sounds"
            for sound in sounds:
                if sound.id not in holds.sound_ids:
                    bus.request(keys.sound(sound.id), sound, Ack, deadline=deadline, on_miss=watch.pump)
            bus.state = "demonstrating"
            for demo in demos:
                if demo.id not in holds.demonstration_ids:
                    bus.request(keys.demo(demo.id), demo, Ack, deadline=deadline, on_miss=watch.pump)
            watch.pump()
            if watch.lives().get("learner", 0) != lives:
                continue  # it restarted meanwhile: ask again what it holds
            bus.state = "waiting for the grouping"
            result = bus.request(keys.learner_learn, LearnRequest(demonstration_ids=[d.id for d in demos]),
                                 LearnResult, timeout=learn_timeout, deadline=deadline + learn_timeout,
                                 on_miss=watch.pump)
            return result
        except ProtocolError as exc:
            watch.pump()
            if "before learner/setup" not in str(exc) and watch.lives().get("learner", 0) == lives:
                raise
            log(ROLE, f"the learner lost what it was taught ({exc}); teaching again")
    raise RunFailed(f"the learner restarted {passes} times while being taught")


def run(args, bus: Service, recorder: Recorder, progress: dict) -> dict:
    """The experiment for one seed over the bus; returns the results record.

    ``progress`` gets ``episodes`` (each finished one) as they come, for the
    results of a run that fails later.
    """
    scenario, config, hearing = experiment_setup(args, args.seed)
    keys = bus.keys
    watch = Watch(bus, args.grace)
    bus.state = "waiting for the learner and the robot"
    wait_for_peers(bus, set(PEERS), args.wait)
    bus.watch(keys.alive())
    bus.subscribe(keys.episode())
    procs = processes(bus)
    log(ROLE, "processes: " + ", ".join(f"{p['role']} pid {p['pid']} on {p['host']}" for p in procs))

    streams = SeedStreams.from_seed(args.seed)
    demos, plan = make_demonstrations(scenario, hearing, streams)
    scenes = list(make_scenes(scenario, hearing, streams))
    truth = [t.name for t in plan]
    speech_description = hearing.description()
    recorder.raw_demonstrations([d.id for d in demos], [d.positions for d in demos],
                                np.array([d.object_position for d in demos]), np.array([d.speech for d in demos]),
                                "```\n" + json.dumps(speech_description, indent=1, default=str) + "\n```")
    environment = hearing.environment_sounds
    sounds = [SoundMessage(id=f"env-{i:03d}", index=i, sample_rate=int(sound.sample_rate),
                           samples=np.asarray(sound.wave, float).tolist()) for i, sound in enumerate(environment)]
    utterances = hearing.demonstration_sounds  # None: the oracle sends vectors
    # the order the learner takes them in: as drawn, or for an incremental run the seed's arrival order (run_seed's)
    order = (episode_rng(args.seed, "arrival", 0).permutation(len(demos)) if args.incremental
             else np.arange(len(demos)))
    messages = [DemonstrationMessage.from_arrays(
        demos[i].id, k, demos[i].positions, demos[i].object_position,
        **({"speech": demos[i].speech} if utterances is None else {"utterance": Utterance.from_sound(utterances[i])}))
        for k, i in enumerate(order)]
    truth = [truth[i] for i in order]
    setup = ExperimentSetup(seed=args.seed, variant=config.name, n_demonstrations=len(demos),
                            sound_ids=[s.id for s in sounds], demonstration_ids=[d.id for d in demos],
                            n_episodes=len(scenes), incremental=bool(args.incremental), hearing=speech_description,
                            encoder=hearing.encoder_settings)
    deadline = args.grace + args.wait
    result = teach(bus, watch, setup, sounds, messages, deadline, args.learn_timeout)
    recorder.sounds([s.wave for s in environment], [f"env_{i:03d}" for i in range(len(environment))])
    log(ROLE, f"sent {len(environment)} environment sounds and {len(demos)} demonstrations")
    labels = np.array(result.labels)
    log(ROLE, f"learner found {result.n_tasks} tasks, ARI {adjusted_rand_index(truth, labels):.3f}")
    found_as = majority_labels(labels, truth, result.n_tasks)

    episodes = progress.setdefault("episodes", [])
    step = 0
    for scene in scenes:
        bus.state = f"scene {scene.episode}"
        shape = IdealShape.in_scene(scene.task, scene.object_position)
        rule = shape.stop_rule()
        stop = StopRule(outline=rule.outline.tolist(), center=rule.center.tolist(), scale=rule.scale, laps=rule.laps,
                        measure=rule.measure)
        recorder.ideal_shape(scene.episode, step, shape.outline)
        heard = ({"speech": scene.speech.tolist()} if scene.sound is None
                 else {"utterance": Utterance.from_sound(scene.sound)})
        for attempt in range(args.attempts):
            lives = watch.lives()
            selection: SelectionMessage = bus.request(
                keys.scene(scene.episode),
                SceneMessage(episode=scene.episode, attempt=attempt, hand_start=scene.hand_start.tolist(),
                             object_position=scene.object_position.tolist(), **heard),
                SelectionMessage, timeout=30.0, deadline=deadline, on_miss=watch.pump)
            bus.request(keys.robot_setup(scene.episode),
                        EpisodeSetup(episode=scene.episode, attempt=attempt, hand_start=scene.hand_start.tolist(),
                                     object_position=scene.object_position.tolist(),
                                     n_ticks=scenario.reproduction_ticks, check_every=rule.check_every, stop=stop),
                        Ack, deadline=deadline, on_miss=watch.pump)
            outcome = watch.outcome(scene.episode, attempt, lives, args.episode_timeout)
            if outcome is not None and outcome.ended_by not in ("error", "aborted"):
                break
            why = "a role came back meanwhile" if outcome is None else f"{outcome.ended_by}: {outcome.detail}"
            log(ROLE, f"episode {scene.episode} (attempt {attempt}) interrupted ({why}); redoing it")
        else:
            raise RunFailed(f"episode {scene.episode}: interrupted in each of {args.attempts} attempts")
        selected_name = found_as[selection.task]
        record = score_episode(scene.episode, scene.task, scene.object_position, selected_name, selection.framing,
                               np.array(outcome.path))
        record["attempts"] = attempt + 1
        error = record["reproduction_error"]
        score = EpisodeScore(**{**record, "reproduction_error": error if np.isfinite(error) else None})
        bus.put(keys.score(scene.episode), score)
        episodes.append(record)
        step += outcome.ticks + 1
        recorder.result(scene.episode, outcome.ticks, step - 1,
                        f"**episode {scene.episode}**: set for task **{scene.task.name}**, learner chose found "
                        f"task {selection.task} (= {selected_name}), framing {selection.framing}; "
                        f"{outcome.ticks} ticks, ended by {outcome.ended_by}; error {error:.3f}, "
                        f"laps {record['laps']:.2f}: **{'success' if record['success'] else 'failure'}**",
                        record)
        log(ROLE, f"episode {scene.episode}: task {scene.task.name} -> {selected_name} ({selection.framing}), "
                  f"{outcome.ticks} ticks, {'success' if record['success'] else 'failure'}"
                  + (f", after {attempt + 1} attempts" if attempt else ""))

    learned = ([t.framing for t in result.tasks], [t.speech_triggers for t in result.tasks],
               [t.speech_relevance for t in result.tasks])
    return {
        **seed_record(args.seed, scenario, truth, labels, result.n_tasks, result.certain_fraction, learned,
                      episodes),
        "status": "complete",
        "episodes_redone": sum(e["attempts"] > 1 for e in episodes),
        "speech_source": speech_description,
        "labels": [int(v) for v in labels],
        "truth": truth,
        "run_id": keys.run_id,
        "scenario": scenario.name,
        "variant": config.name,
        "processes": procs,
    }


def _write(path: str | None, record: dict) -> None:
    if path:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        Path(path).write_text(json.dumps(record, indent=2, default=float) + "\n")
        log(ROLE, f"wrote {path}")


def serve(args) -> int:
    """Run the demonstrator: the whole experiment of one seed; returns the exit code."""
    os.environ.setdefault("RERUN_ANALYTICS", "off")
    recorder = Recorder(args.run_id, args.record, viewer=args.viewer)
    code = 0
    with Service(ROLE, args.run_id, args.connect, 30000, args.auth) as bus:
        log(ROLE, f"up, pid {bus.info.pid}, run {args.run_id}")
        processes_self = bus.info.model_dump()
        progress: dict = {}
        try:
            record = run(args, bus, recorder, progress)
            if not any(p["role"] == ROLE for p in record["processes"]):
                record["processes"].append(processes_self)
            _write(args.json, record)
            reason = "done"
        except (RunFailed, TimeoutError, ProtocolError, ValueError) as exc:
            log(ROLE, f"failed: {exc}")
            reason, code = f"failed: {exc}", 1
            _write(args.json, {"status": "failed", "reason": str(exc), "seed": args.seed, "run_id": args.run_id,
                               "episodes": progress.get("episodes", [])})
        bus.state = "stopping"
        bus.put(bus.keys.control, Control(command="stop", reason=reason))
        time.sleep(0.2)
    recorder.close()
    log(ROLE, "stopped")
    return code
