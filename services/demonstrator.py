"""The demonstrator process: teaches, sets the scenes, scores, writes the results.

It plays the demonstrator and the interactant of the paper and is the only
role that knows the true tasks (it scores with them, as ``evaluate`` does).
It waits for the learner and the robot (liveliness), sends the environment
sounds and the demonstrations to the learner (``sound/<id>``, ``demo/<id>``:
queries, the reply is the acknowledgement), asks it to group
(``learner/learn``), then for each reproduction scene sends the learner what
it perceives (``scene/<episode>``), has the robot run the episode
(``robot/setup/<episode>``), waits for ``episode/<episode>``, publishes the
score on ``score/<episode>`` and finally writes the results JSON and
publishes ``control`` stop.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import numpy as np

from imitlang.dataset import make_demonstrations, make_scenes
from imitlang.metrics import adjusted_rand_index
from imitlang.options import experiment_setup
from imitlang.protocol import (Ack, Control, DemonstrationMessage, EpisodeOutcome, EpisodeScore, EpisodeSetup,
                               ExperimentSetup, LearnRequest, LearnResult, ProcessInfo, SceneMessage,
                               SelectionMessage, SoundMessage, StatusMessage, StopRule, Utterance, decode)
from imitlang.recording import Recorder
from imitlang.scoring import IdealShape, majority_labels, score_episode, seed_record
from imitlang.seeds import SeedStreams

from .bus import ALL_REPLIES, Service, log

ROLE = "demonstrator"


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


def await_outcome(bus: Service, episode: int, timeout: float) -> EpisodeOutcome:
    """The robot's outcome of an episode: from ``episode/<n>``, or asked for if missed."""
    deadline = time.monotonic() + timeout
    last_poll = time.monotonic()
    while time.monotonic() < deadline:
        item = bus.next(0.2)
        if item is not None:
            if item.kind == "gone" and bus.keys.last(item.key) in ("learner", "robot"):
                raise RunFailed(f"the {bus.keys.last(item.key)} has gone")
            if item.key == bus.keys.episode(episode):
                outcome = bus.parse(EpisodeOutcome, item)
                if outcome is not None:
                    return outcome
        if time.monotonic() - last_poll > 2.0:  # the put may have been lost: ask the robot
            last_poll = time.monotonic()
            for reply in bus.session.get(bus.keys.episode(episode), timeout=2.0):
                if reply.ok is not None:
                    return decode(EpisodeOutcome, reply.ok.payload.to_bytes())
    raise RunFailed(f"episode {episode} not over after {timeout} s")


def run(args, bus: Service, recorder: Recorder) -> dict:
    """The experiment for one seed over the bus; returns the results record."""
    scenario, config, hearing = experiment_setup(args, args.seed)
    keys = bus.keys
    bus.state = "waiting for the learner and the robot"
    wait_for_peers(bus, {"learner", "robot"}, args.wait)
    bus.watch(keys.alive())
    bus.subscribe(keys.episode())
    procs = processes(bus)
    log(ROLE, "processes: " + ", ".join(f"{p['role']} pid {p['pid']} on {p['host']}" for p in procs))

    streams = SeedStreams.from_seed(args.seed)
    demos, plan = make_demonstrations(scenario, hearing, streams)
    truth = [t.name for t in plan]
    speech_description = hearing.description()
    recorder.raw_demonstrations([d.id for d in demos], [d.positions for d in demos],
                                np.array([d.object_position for d in demos]), np.array([d.speech for d in demos]),
                                "```\n" + json.dumps(speech_description, indent=1, default=str) + "\n```")

    bus.request(keys.learner_setup, ExperimentSetup(seed=args.seed, variant=config.name,
                                                    n_demonstrations=len(demos), hearing=speech_description,
                                                    encoder=hearing.encoder_settings), Ack)
    environment = hearing.environment_sounds
    bus.state = "sending sounds"
    for i, sound in enumerate(environment):
        bus.request(keys.sound(f"env-{i:03d}"), SoundMessage(id=f"env-{i:03d}", index=i,
                                                             sample_rate=int(sound.sample_rate),
                                                             samples=np.asarray(sound.wave, float).tolist()), Ack)
    recorder.sounds([s.wave for s in environment], [f"env_{i:03d}" for i in range(len(environment))])
    log(ROLE, f"sent {len(environment)} environment sounds")

    bus.state = "demonstrating"
    utterances = hearing.demonstration_sounds  # None: the oracle sends vectors
    for i, d in enumerate(demos):
        heard = ({"speech": d.speech} if utterances is None else {"utterance": Utterance.from_sound(utterances[i])})
        bus.request(keys.demo(d.id), DemonstrationMessage.from_arrays(d.id, i, d.positions, d.object_position, **heard),
                    Ack)
    log(ROLE, f"sent {len(demos)} demonstrations")

    bus.state = "waiting for the grouping"
    result: LearnResult = bus.request(keys.learner_learn, LearnRequest(demonstration_ids=[d.id for d in demos]),
                                      LearnResult, timeout=args.learn_timeout, attempts=1)
    labels = np.array(result.labels)
    log(ROLE, f"learner found {result.n_tasks} tasks, ARI {adjusted_rand_index(truth, labels):.3f}")
    found_as = majority_labels(labels, truth, result.n_tasks)

    episodes = []
    step = 0
    for scene in make_scenes(scenario, hearing, streams):
        bus.state = f"scene {scene.episode}"
        selection: SelectionMessage = bus.request(
            keys.scene(scene.episode),
            SceneMessage(episode=scene.episode, hand_start=scene.hand_start.tolist(),
                         object_position=scene.object_position.tolist(),
                         **({"speech": scene.speech.tolist()} if scene.sound is None
                            else {"utterance": Utterance.from_sound(scene.sound)})),
            SelectionMessage, timeout=30.0)
        shape = IdealShape.in_scene(scene.task, scene.object_position)
        rule = shape.stop_rule()
        stop = StopRule(outline=rule.outline.tolist(), center=rule.center.tolist(), scale=rule.scale, laps=rule.laps,
                        measure=rule.measure)
        recorder.ideal_shape(scene.episode, step, shape.outline)
        bus.request(keys.robot_setup(scene.episode),
                    EpisodeSetup(episode=scene.episode, hand_start=scene.hand_start.tolist(),
                                 object_position=scene.object_position.tolist(),
                                 n_ticks=scenario.reproduction_ticks, check_every=rule.check_every, stop=stop),
                    Ack)
        outcome = await_outcome(bus, scene.episode, args.episode_timeout)
        if outcome.ended_by == "error":
            raise RunFailed(f"episode {scene.episode}: {outcome.detail}")
        selected_name = found_as[selection.task]
        record = score_episode(scene.episode, scene.task, scene.object_position, selected_name, selection.framing,
                               np.array(outcome.path))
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
                  f"{outcome.ticks} ticks, {'success' if record['success'] else 'failure'}")

    learned = ([t.framing for t in result.tasks], [t.speech_triggers for t in result.tasks],
               [t.speech_relevance for t in result.tasks])
    return {
        **seed_record(args.seed, scenario, truth, labels, result.n_tasks, result.certain_fraction, learned,
                      episodes),
        "speech_source": speech_description,
        "labels": [int(v) for v in labels],
        "truth": truth,
        "run_id": keys.run_id,
        "scenario": scenario.name,
        "variant": config.name,
        "processes": procs,
    }


def serve(args) -> int:
    """Run the demonstrator: the whole experiment of one seed; returns the exit code."""
    os.environ.setdefault("RERUN_ANALYTICS", "off")
    recorder = Recorder(args.run_id, args.record)
    code = 0
    with Service(ROLE, args.run_id, args.connect) as bus:
        log(ROLE, f"up, pid {bus.info.pid}, run {args.run_id}")
        processes_self = bus.info.model_dump()
        try:
            record = run(args, bus, recorder)
            if not any(p["role"] == ROLE for p in record["processes"]):
                record["processes"].append(processes_self)
            if args.json:
                Path(args.json).parent.mkdir(parents=True, exist_ok=True)
                Path(args.json).write_text(json.dumps(record, indent=2, default=float) + "\n")
                log(ROLE, f"wrote {args.json}")
            reason = "done"
        except (RunFailed, TimeoutError, ValueError) as exc:
            log(ROLE, f"failed: {exc}")
            reason, code = f"failed: {exc}", 1
        bus.state = "stopping"
        bus.put(bus.keys.control, Control(command="stop", reason=reason))
        time.sleep(0.2)
    recorder.close()
    log(ROLE, "stopped")
    return code
