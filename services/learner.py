"""The learner process: groups what it is shown, then drives the robot.

Queryables (answered from the main thread, one reply each):
``learner/setup`` (:class:`ExperimentSetup`), ``sound/*``, ``demo/*``,
``learner/learn`` (replies :class:`LearnResult`), ``scene/*`` (replies
:class:`SelectionMessage`) and ``status/learner``. Subscriptions:
``robot/state`` (answered with ``robot/command`` for the same tick) and
``control``. It never sees the task a scene is set for.

It hears for itself (paper II-A): when the setup carries speech-encoder
settings it learns the speech prototypes from the environment sounds it was
sent (``sound/*``), with the seed's own prototype stream, and encodes every
utterance of a demonstration or a scene into its speech vector. Only the
oracle ablation sends vectors instead.
"""

from __future__ import annotations

import time

import numpy as np

from imitlang.demonstration import Demonstration, context_vector
from imitlang.learner import Learner, learner_config
from imitlang.protocol import (DemonstrationMessage, ExperimentSetup, LearnedTaskMessage, LearnRequest,
                               LearnResult, RobotCommand, RobotState, SceneMessage, SelectionMessage, SoundMessage)
from imitlang.recording import Recorder
from imitlang.seeds import SeedStreams

from .bus import Item, Service, log

ROLE = "learner"


class LearnerService:
    """State of the learner role between messages."""

    def __init__(self, bus: Service, recorder: Recorder) -> None:
        self.bus = bus
        self.recorder = recorder
        self.learner: Learner | None = None
        self.setup: ExperimentSetup | None = None
        self.demos: dict[str, tuple[DemonstrationMessage, np.ndarray]] = {}
        self.sounds: dict[str, SoundMessage] = {}
        self.encoder = None
        self.tasks: list[LearnedTaskMessage] = []
        self.episode: int | None = None
        self.policy = None
        self.object_position = None
        self.commands: dict[int, RobotCommand] = {}
        self.stopped = False
        bus.status_extra = lambda: dict(sounds=len(self.sounds), demonstrations=len(self.demos),
                                        tasks_found=len(self.tasks) if self.learner and self.learner.tasks else None,
                                        tasks=self.tasks, episode=self.episode)

    def handle(self, item: Item) -> None:
        keys = self.bus.keys
        stop = self.bus.lifecycle(item)
        if stop is not None:
            self.stopped = self.stopped or stop
        elif item.key == keys.learner_setup:
            self.on_setup(item)
        elif item.key.startswith(keys.demo("")):
            self.on_demo(item)
        elif item.key.startswith(keys.sound("")):
            message = self.bus.parse(SoundMessage, item)
            if message is not None:
                self.sounds[message.id] = message
                self.bus.ack(item, message.id)
        elif item.key == keys.learner_learn:
            self.on_learn(item)
        elif item.key.startswith(keys.scene("")):
            self.on_scene(item)
        elif item.key == keys.robot_state:
            self.on_state(item)
        elif item.query is not None:
            self.bus.reject(item, f"no handler for {item.key}")

    def on_setup(self, item: Item) -> None:
        setup = self.bus.parse(ExperimentSetup, item)
        if setup is None:
            return
        try:
            config = learner_config(setup.variant)
        except ValueError as exc:
            self.bus.reject(item, str(exc))
            return
        self.setup = setup
        self.learner = Learner(config, SeedStreams.from_seed(setup.seed).learner)
        self.demos.clear()
        self.sounds.clear()
        self.encoder = None
        self.tasks = []
        self.bus.state = "receiving demonstrations"
        log(ROLE, f"set up: seed {setup.seed}, variant {setup.variant}, {setup.n_demonstrations} demonstrations")
        self.bus.ack(item, "setup")

    def speech_encoder(self):
        """The speech prototypes, learned on first use from the environment sounds received."""
        if self.encoder is None:
            from imitlang.speech.prototypes import encoder_from_settings
            from imitlang.speech.sound import Sound

            if self.setup is None or self.setup.encoder is None:
                raise ValueError("an utterance arrived, but the setup carries no speech-encoder settings")
            sounds = [Sound(np.asarray(m.samples, np.float32), m.sample_rate)
                      for m in sorted(self.sounds.values(), key=lambda m: m.index)]
            if len(sounds) < 2:
                raise ValueError(f"{len(sounds)} environment sounds received; the speech prototypes need at least 2")
            self.bus.state = "learning speech prototypes"
            self.encoder = encoder_from_settings(self.setup.encoder).fit(
                sounds, SeedStreams.from_seed(self.setup.seed).prototypes)
            log(ROLE, f"learned {self.encoder.k} speech prototypes from {len(sounds)} environment sounds")
            self.recorder.sounds([p.wave for p in self.encoder.prototype_sounds_],
                                 [f"prototype_{i}" for i in range(self.encoder.k)], prefix="speech/prototypes")
        return self.encoder

    def heard(self, message) -> np.ndarray:
        """The speech vector of a demonstration or scene message, shape (k,)."""
        if message.speech is not None:
            return np.array(message.speech, float)
        from imitlang.speech.sound import Sound

        sound = Sound(np.asarray(message.utterance.samples, np.float32), message.utterance.sample_rate)
        return self.speech_encoder().encode(sound)

    def on_demo(self, item: Item) -> None:
        message = self.bus.parse(DemonstrationMessage, item)
        if message is None:
            return
        try:
            speech = self.heard(message)
            Demonstration(*message.arrays(), speech, id=message.id)  # validates shapes and values
        except ValueError as exc:
            self.bus.reject(item, str(exc))
            return
        self.demos[message.id] = (message, speech)
        if item.query is not None:
            self.bus.ack(item, message.id)

    def on_learn(self, item: Item) -> None:
        request = self.bus.parse(LearnRequest, item)
        if request is None:
            return
        if self.learner is None:
            self.bus.reject(item, "learn before learner/setup")
            return
        missing = [i for i in request.demonstration_ids if i not in self.demos]
        if missing:
            self.bus.reject(item, f"demonstrations not received: {missing}")
            return
        received = sorted((self.demos[i] for i in request.demonstration_ids), key=lambda pair: pair[0].index)
        demos = [Demonstration(*m.arrays(), speech, id=m.id) for m, speech in received]
        self.learner.demonstrations.clear()
        for d in demos:
            self.learner.add_demonstration(d)
        self.bus.state = "grouping"
        log(ROLE, f"grouping {len(demos)} demonstrations")
        self.recorder.demonstrations(demos, self.learner.config.grouping.framings)
        states = []

        def observe(state):
            states.append(state.step)
            self.recorder.grouping_state(state)

        result = self.learner.learn(observe)
        self.tasks = [
            LearnedTaskMessage(index=t.index, column=t.column, members=t.members.tolist(), framing=t.framing.name,
                               speech_relevance=t.speech_relevance, speech_concentration=t.speech_concentration,
                               speech_triggers=t.speech_triggers)
            for t in self.learner.tasks
        ]
        lines = [f"**{result.n_tasks} tasks found**", ""] + [
            f"- task {t.index}: demonstrations {t.members}, framing **{t.framing}**, "
            f"speech {'triggers' if t.speech_triggers else 'irrelevant'} ({t.speech_relevance:.2f})"
            for t in self.tasks]
        shared = self.learner.regions.shared if self.learner.regions is not None else None
        if shared:
            lines += ["", "**Task regions shared, channel by channel**", ""] + [
                f"- {channel}: " + " | ".join("tasks " + ", ".join(map(str, group)) for group in groups)
                for channel, groups in shared.items()]
        self.recorder.grouping_result("\n".join(lines), states[-1] if states else 0)
        self.bus.state = "ready"
        log(ROLE, f"found {result.n_tasks} tasks after {len(states)} grouping states")
        self.bus.reply(item, LearnResult(n_tasks=result.n_tasks, labels=[int(v) for v in result.labels],
                                         certain_fraction=float(result.certain_fraction()), tasks=self.tasks,
                                         steps=len(states)))

    def on_scene(self, item: Item) -> None:
        scene = self.bus.parse(SceneMessage, item)
        if scene is None:
            return
        if self.learner is None or self.learner.regions is None:
            self.bus.reject(item, "scene before the learner has grouped its demonstrations")
            return
        try:
            speech = self.heard(scene)
        except ValueError as exc:
            self.bus.reject(item, str(exc))
            return
        if len(speech) != self.learner.n_speech:
            self.bus.reject(item, f"speech vector of length {len(speech)}, expected {self.learner.n_speech}")
            return
        context = context_vector(np.array(scene.hand_start), np.array(scene.object_position), speech)
        selection = self.learner.select(context)
        self.policy = self.learner.policy(selection.task)
        self.episode = scene.episode
        self.object_position = np.array(scene.object_position)
        self.commands = {}
        self.bus.state = f"reproducing episode {scene.episode}"
        self._selection_record = (selection.task, selection.framing.name, selection.log_scores)
        self.bus.reply(item, SelectionMessage(episode=scene.episode, task=selection.task,
                                              framing=selection.framing.name,
                                              log_scores=[float(s) for s in selection.log_scores]))

    def on_state(self, item: Item) -> None:
        state = self.bus.parse(RobotState, item)
        if state is None:
            return
        if state.episode != self.episode or self.policy is None:
            self.bus.reject(item, f"state of episode {state.episode}, but the learner is on episode {self.episode}")
            return
        if state.tick in self.commands:  # the robot asks again: same answer, no new draw
            self.bus.put(self.bus.keys.robot_command, self.commands[state.tick])
            return
        if state.tick != len(self.commands):
            self.bus.reject(item, f"tick {state.tick} out of order, expected {len(self.commands)}")
            return
        hand = np.array(state.hand)
        if state.tick == 0:
            task, framing, scores = self._selection_record
            text = (f"**episode {state.episode}**: selected task **{task}**, framing **{framing}**\n\n"
                    + "\n".join(f"- log R of task {t}: {s:.1f}" for t, s in enumerate(scores)))
            everything = np.arange(len(self.policy.inputs))
            self.recorder.selection(state.episode, state.step, text,
                                    self.policy.in_scene(everything, np.array(state.object_position)))
        prediction = self.policy.step(hand, np.array(state.velocity), np.array(state.object_position))
        command = RobotCommand(episode=state.episode, tick=state.tick,
                               displacement=prediction.displacement.tolist(),
                               direction=prediction.direction.tolist(), amplitude=float(prediction.amplitude))
        self.commands[state.tick] = command
        self.bus.put(self.bus.keys.robot_command, command)
        self.recorder.prediction(state.episode, state.tick, state.step, hand, prediction.direction,
                                 prediction.amplitude,
                                 self.policy.in_scene(prediction.neighbours, np.array(state.object_position)))


def serve(args) -> int:
    """Run the learner role until stopped; returns the exit code."""
    recorder = Recorder(args.run_id, args.record)
    deadline = time.monotonic() + args.lifetime
    with Service(ROLE, args.run_id, args.connect) as bus:
        service = LearnerService(bus, recorder)
        k = bus.keys
        for key in (k.learner_setup, k.sound(), k.demo(), k.learner_learn, k.scene()):
            bus.queryable(key)
        bus.subscribe(k.robot_state)
        bus.subscribe(k.control)
        bus.watch(k.alive("demonstrator"))
        bus.state = "waiting for the demonstrator"
        log(ROLE, f"up, pid {bus.info.pid}, run {args.run_id}")
        while not service.stopped:
            if time.monotonic() > deadline:
                log(ROLE, f"lifetime of {args.lifetime} s over; stopping")
                break
            bus.handle_next(service.handle, 0.5)
    recorder.close()
    log(ROLE, "stopped")
    return 0
