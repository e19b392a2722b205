"""The learner process: groups what it is shown, then drives the robot.

Queryables (answered from the main thread, one reply each):
``learner/setup`` (:class:`ExperimentSetup`), ``sound/*``, ``demo/*``,
``learner/learn`` (replies :class:`LearnResult`), ``scene/*`` (replies
:class:`SelectionMessage`) and ``status/learner``. Subscriptions:
``robot/state`` (answered with ``robot/command`` for the same tick) and
``control``. It never sees the task a scene is set for. While the robot
moves, it works out the next tick's command for the state the robot should
reach, and sends it when exactly that state arrives
(:meth:`LearnerService._prepare_next`): the same commands, sooner.

It hears for itself (paper II-A): when the setup carries speech-encoder
settings it learns the speech prototypes from the environment sounds it was
sent (``sound/*``), with the seed's own prototype stream, and encodes every
utterance of a demonstration or a scene into its speech vector. Only the
oracle ablation sends vectors instead.

It accepts only what the setup announced (the ids of the sounds and
demonstrations, the number of scenes), or, when a person teaches
(``teaching`` in the setup, ``imitlang teach``), what comes in order, and
then regroups at each learn request from its last grouping (II-C,
incremental); a second message under an id it
holds is accepted if identical (a resend) and refused otherwise; every
refusal is an ``error/learner`` message and counted in its status. With
``--data-dir`` it stores each accepted message before acknowledging it and,
restarted on the same folder, takes up where it was
(:class:`imitlang.services.store.TeachingStore`), after checking the
folder: a file missing, damaged, unexpected or refused is set aside, named
in one line, and sent again by the demonstrator (:meth:`LearnerService.restore`).
"""

from __future__ import annotations

import copy
import json
import threading
import time
from dataclasses import dataclass, replace

import numpy as np

from imitlang.io.protocol import (
    DemonstrationMessage,
    ExperimentSetup,
    LearnedTaskMessage,
    LearnerHoldings,
    LearnRequest,
    LearnResult,
    ProtocolError,
    RobotCommand,
    RobotState,
    SceneMessage,
    SelectionMessage,
    SoundMessage,
    decode,
)
from imitlang.io.recording import Recorder
from imitlang.learning.demonstration import Demonstration, context_vector
from imitlang.learning.ilogmr import ILOGMR, LocalPrediction
from imitlang.learning.ilogmr import warm_up as warm_up_reproduction
from imitlang.learning.multitask_learner import Learner, learner_config
from imitlang.learning.policy import VELOCITY_WINDOW, causal_velocity
from imitlang.numerics.seeds import SeedStreams
from imitlang.speech.hearing import DemonstrationSounds
from imitlang.speech.prototypes import encoder_from_settings
from imitlang.speech.prototypes import warm_up as warm_up_hearing
from imitlang.speech.sound import Sound

from .bus import Service
from .endpoint import Endpoint, Handlers, Item, Peers, log
from .store import TeachingStore

ROLE = "learner"


class SetAside(Exception):
    """A message taken up from the data folder that the learner refuses: its file is moved aside."""


def _has_utterance(payload: bytes) -> bool:
    """Whether a stored demonstration (valid JSON, checked by the store) carries a waveform to hear."""
    body = json.loads(payload)
    return isinstance(body, dict) and body.get("utterance") is not None


def _sound(utterance) -> Sound:
    """The :class:`~imitlang.speech.sound.Sound` of a message's utterance."""
    return Sound(np.asarray(utterance.samples, np.float32), utterance.sample_rate)


def _state_key(hand: np.ndarray, velocity: np.ndarray, object_position: np.ndarray) -> bytes:
    """What a control step is worked out from, as bytes: equal only for bit-identical states."""
    return hand.tobytes() + velocity.tobytes() + object_position.tobytes()


@dataclass(frozen=True)
class Prepared:
    """A control step worked out before its robot state arrived, for the state the robot was expected to reach.

    Attributes
    ----------
    policy : ILOGMR
        The policy that stepped (the episode's).
    episode, attempt, tick : int
        The tick it answers.
    state : bytes
        The expected hand, velocity and object position (:func:`_state_key`).
    prediction : LocalPrediction
    draws_after : dict
        The state of the policy's generator once the step has drawn its EM start.
    """

    policy: ILOGMR
    episode: int
    attempt: int
    tick: int
    state: bytes
    prediction: LocalPrediction
    draws_after: dict


class LearnerService:
    """State of the learner role between messages."""

    def __init__(self, bus: Endpoint, recorder: Recorder, store: TeachingStore, grace: float) -> None:
        self.bus = bus
        self.recorder = recorder
        self.store = store
        self.peers = Peers(grace)
        self.learner: Learner | None = None
        self.setup: ExperimentSetup | None = None
        self.demos: dict[str, tuple[DemonstrationMessage, np.ndarray]] = {}
        self.sounds: dict[str, SoundMessage] = {}
        self.encoder = None
        self.heard: DemonstrationSounds | None = None  # the grouped demonstrations' sounds, for selection
        self.tasks: list[LearnedTaskMessage] = []
        self.learned: LearnResult | None = None
        self.learned_ids: list[str] = []
        self.recorded_steps = 0  # grouping steps recorded so far, when teaching
        self.episode: int | None = None
        self.attempt = 0
        self.selection: SelectionMessage | None = None
        self.policy = None
        self.commands: dict[int, RobotCommand] = {}
        self.recent_hands: list[np.ndarray] = []  # the episode's last hand positions, for the velocity ahead
        self.prepared: Prepared | None = None
        self.draws_ahead: np.random.Generator | None = None  # takes the draws of a step worked out ahead
        self.stopped = False
        bus.status_extra = lambda: dict(sounds=len(self.sounds), demonstrations=len(self.demos),
                                        tasks_found=len(self.tasks) if self.learned is not None else None,
                                        tasks=self.tasks, episode=self.episode, learned=self.learned is not None)
        keys = bus.keys
        #: The handler of each key the learner serves (queryables, and ``robot/state``).
        self.handlers: Handlers = {
            keys.learner_setup: self.on_setup,
            keys.sound(): self.on_sound,
            keys.demo(): self.on_demo,
            keys.learner_learn: self.on_learn,
            keys.scene(): self.on_scene,
            keys.learner_holds: self.on_holds,
            keys.robot_state: self.on_state,
        }

    # -- the queue --------------------------------------------------------
    def handle(self, item: Item) -> None:
        """Liveliness news and ``control`` as every role, then the item's handler (:attr:`handlers`)."""
        stop = self.bus.lifecycle(item, self.peers)
        if stop is not None:
            self.stopped = self.stopped or stop
        else:
            self.bus.dispatch(item, self.handlers)

    def on_holds(self, item: Item) -> None:
        if item.query is not None:
            self.bus.reply(item, self.holdings())

    def holdings(self) -> LearnerHoldings:
        return LearnerHoldings(setup=self.setup is not None, sound_ids=sorted(self.sounds),
                               demonstration_ids=sorted(self.demos), learned=self.learned is not None)

    # -- what the teaching handlers answer: over the bus, or, for a stored message, to :meth:`restore` -------
    def parse(self, model, item: Item):
        """:meth:`Endpoint.parse`; a stored message that is not valid raises :class:`SetAside` instead."""
        if item.kind != "stored":
            return self.bus.parse(model, item)
        try:
            return decode(model, item.payload)
        except ProtocolError as exc:
            raise SetAside(str(exc)) from None

    def refuse(self, item: Item, problem: str, reason: str = "invalid") -> None:
        """:meth:`Endpoint.reject`; a stored message raises :class:`SetAside` instead, as no one asked for it."""
        if item.kind == "stored":
            raise SetAside(problem)
        self.bus.reject(item, problem, reason)

    def ack(self, item: Item, message_id: str, detail: str = "") -> None:
        """:meth:`Endpoint.ack` of a query (a stored message has no one to answer)."""
        if item.query is not None:
            self.bus.ack(item, message_id, detail=detail)

    # -- teaching ---------------------------------------------------------
    def on_setup(self, item: Item, stored: bool = False) -> None:
        setup = self.parse(ExperimentSetup, item)
        if setup is None:
            return
        if self.setup is not None:
            if setup == self.setup:  # a resend: nothing changes
                self.ack(item, "setup", detail="held already")
            else:
                self.refuse(item, "a different setup arrived for a run already set up", "conflict")
            return
        try:
            config = learner_config(setup.variant)
        except ValueError as exc:
            self.refuse(item, str(exc))
            return
        if not stored:
            self.store.save_setup(item.payload)
        self.setup = setup
        self.learner = Learner(config, SeedStreams.from_seed(setup.seed).learner, setup.seed)
        self.bus.state = "receiving demonstrations"
        log(ROLE, f"set up: seed {setup.seed}, variant {setup.variant}, {setup.n_demonstrations} demonstrations")
        self.ack(item, "setup")

    def _admit(self, item: Item, message_id: str, announced: list[str], held: dict, message, kind: str) -> bool:
        """Whether a sound or demonstration may be taken: set up, announced, and new or identical."""
        if self.setup is None:
            self.refuse(item, f"{kind} {message_id!r} before learner/setup", "order")
            return False
        if announced and message_id not in announced:
            self.refuse(item, f"{kind} {message_id!r} was not announced in the setup", "not announced")
            return False
        if message_id in held:
            previous = held[message_id][0] if isinstance(held[message_id], tuple) else held[message_id]
            if previous == message:
                self.ack(item, message_id, detail="held already")
            else:
                self.refuse(item, f"a different {kind} under the id {message_id!r}, which is held", "conflict")
            return False
        if self.learned is not None and not self.setup.teaching:
            self.refuse(item, f"{kind} {message_id!r} after the learner has grouped", "order")
            return False
        return True

    def on_sound(self, item: Item, stored: bool = False) -> None:
        message = self.parse(SoundMessage, item)
        if message is None or not self._admit(item, message.id, self.setup.sound_ids if self.setup else [],
                                               self.sounds, message, "sound"):
            return
        if self.encoder is not None:
            self.refuse(item, f"sound {message.id!r} after the speech prototypes were learned", "order")
            return
        if not stored:
            self.store.save_sound(message.id, item.payload)
        self.sounds[message.id] = message
        self.ack(item, message.id)

    def environment_sounds(self) -> list[Sound]:
        """The sounds the speech prototypes are learned from, in order; ``ValueError`` when they cannot be yet."""
        if self.setup is None or self.setup.encoder is None:
            raise ValueError("an utterance arrived, but the setup carries no speech-encoder settings")
        missing = [i for i in self.setup.sound_ids if i not in self.sounds]
        if missing:
            raise ValueError(f"an utterance arrived before the environment sounds {missing[:3]}...")
        sounds = [_sound(m) for m in sorted(self.sounds.values(), key=lambda m: m.index)]
        if len(sounds) < 2:
            raise ValueError(f"{len(sounds)} environment sounds received; the speech prototypes need at least 2")
        return sounds

    def speech_encoder(self):
        """The speech prototypes, learned on first use from the environment sounds received."""
        if self.encoder is None:
            sounds = self.environment_sounds()
            self.bus.state = "learning speech prototypes"
            self.encoder = encoder_from_settings(self.setup.encoder).fit(
                sounds, SeedStreams.from_seed(self.setup.seed).prototypes)
            log(ROLE, f"learned {self.encoder.k} speech prototypes from {len(sounds)} environment sounds")
            self.recorder.sounds([p.wave for p in self.encoder.prototype_sounds_],
                                 [f"prototype_{i}" for i in range(self.encoder.k)], prefix="speech/prototypes")
        return self.encoder

    def speech_of(self, message) -> np.ndarray:
        """The speech vector of a demonstration or scene message, shape (k,)."""
        if message.speech is not None:
            return np.array(message.speech, float)

        return self.speech_encoder().encode(_sound(message.utterance))

    def on_demo(self, item: Item, stored: bool = False) -> None:
        message = self.parse(DemonstrationMessage, item)
        if message is None or not self._admit(item, message.id, self.setup.demonstration_ids if self.setup else [],
                                               self.demos, message, "demonstration"):
            return
        heard = message.speech is None
        prototypes_first = heard and self.encoder is None
        try:
            Demonstration(*message.arrays(), [0.0] if heard else message.speech, id=message.id)  # shapes, values
            if prototypes_first:
                self.environment_sounds()  # what the prototypes need: refused now, not after the acknowledgement
        except ValueError as exc:
            self.refuse(item, str(exc))
            return
        if not stored:
            self.store.save_demo(message.id, item.payload)
        if prototypes_first:  # long work next: acknowledged as held first, so the sender waits for nothing
            self.ack(item, message.id, detail="held; learning the speech prototypes to hear it")
        self.demos[message.id] = (message, self.speech_of(message))
        if not stored:
            log(ROLE, f"holds demonstration {message.id} ({len(self.demos)} of {self.setup.n_demonstrations})")
        if not prototypes_first:
            self.ack(item, message.id)

    def on_learn(self, item: Item) -> None:
        request = self.bus.parse(LearnRequest, item)
        if request is None:
            return
        if self.learner is None:
            self.bus.reject(item, "learn before learner/setup", "order")
            return
        if self.learned is not None and (not self.setup.teaching
                                         or request.demonstration_ids == self.learned_ids):
            if item.query is not None:  # asked again (a resend, or after a restart): the same answer
                self.bus.reply(item, self.learned)
            return
        if len(request.demonstration_ids) < 2:
            self.bus.reject(item, f"{len(request.demonstration_ids)} demonstration(s): grouping needs at least 2",
                            "order")
            return
        missing = [i for i in request.demonstration_ids if i not in self.demos]
        if missing:
            self.bus.reject(item, f"demonstrations not received: {missing}", "order")
            return
        announced = set(self.setup.demonstration_ids)
        if announced and set(request.demonstration_ids) != announced:
            self.bus.reject(item, "the learn request does not name the announced demonstrations", "not announced")
            return
        self.learned = self._learn(request)
        self.learned_ids = list(request.demonstration_ids)
        self.store.save_learned({"demonstration_ids": request.demonstration_ids,
                                 "n_tasks": self.learned.n_tasks, "labels": self.learned.labels})
        if item.query is not None:
            self.bus.reply(item, self.learned)

    def _learn(self, request: LearnRequest) -> LearnResult:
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
            # a teaching session's regroupings follow one another on the grouping_step timeline
            shown = replace(state, step=state.step + self.recorded_steps)
            states.append(shown.step)
            self.recorder.grouping_state(shown)
            if self.setup.teaching:  # each learn request is one arrival
                self.recorder.arrival_state(len(demos), state)

        self.heard = None
        if self.learner.config.task_sounds:
            self.heard = DemonstrationSounds.of(self.encoder, [None if m.speech is not None or m.utterance is None
                                                               else _sound(m.utterance) for m, _ in received])
        result = self.learner.learn(observe, incremental=self.setup.incremental,
                                    arrival_observer=self.recorder.arrival_state,
                                    sound_dissimilarities=None if self.heard is None else self.heard.among_themselves())
        if self.setup.teaching and states:
            self.recorded_steps = states[-1] + 1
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
        self.recorder.grouping_result("\n".join(lines), states[-1] if states else 0, result.labels,
                                      [t.framing for t in self.tasks])
        self.bus.state = "ready"
        log(ROLE, f"found {result.n_tasks} tasks after {len(states)} grouping states")
        return LearnResult(n_tasks=result.n_tasks, labels=[int(v) for v in result.labels],
                           certain_fraction=float(result.certain_fraction()), tasks=self.tasks, steps=len(states))

    def restore(self) -> None:
        """Take up what the data folder holds: the setup, the sounds, the demonstrations, the grouping.

        Whatever the folder holds, the learner comes up: the store sets aside
        what is missing, damaged or unexpected (:meth:`TeachingStore.load`),
        and this method what the handlers refuse, each named in one line. What
        is set aside is not held, so the demonstrator sends it again (it asks
        ``learner/holds``); a stored setup refused leaves the learner empty,
        to be taught from the start. The grouping is restored only when
        learning again from the demonstrations held gives the labels
        ``learned.json`` holds (:meth:`_restore_grouping`).
        """
        held = self.store.load()
        keys = self.bus.keys
        if held["setup"] is None or not self._take_up("setup.json", self.on_setup, keys.learner_setup, held["setup"]):
            return
        for sid, payload in held["sounds"].items():
            self._take_up(f"sounds/{sid}.json", self.on_sound, keys.sound(sid), payload)
        missing = [i for i in self.setup.sound_ids if i not in self.sounds] if self.setup.encoder else []
        waiting = [did for did, payload in held["demos"].items() if missing and _has_utterance(payload)]
        if waiting:  # not damaged: their utterances are heard once the sounds are sent again, with them
            log(ROLE, f"{len(waiting)} stored demonstrations wait for the environment sounds "
                      f"{', '.join(missing[:3])}{', ...' if len(missing) > 3 else ''}, which are not held")
        for did, payload in held["demos"].items():
            if did not in waiting:
                self._take_up(f"demos/{did}.json", self.on_demo, keys.demo(did), payload)
        log(ROLE, f"restored from {self.store.folder}: {len(self.sounds)} sounds, {len(self.demos)} demonstrations"
                  + (f"; set aside: {', '.join(self.store.set_aside_files)}" if self.store.set_aside_files else ""))
        if held["learned"] is not None:
            self._restore_grouping(held["learned"])

    def _take_up(self, relative: str, handler, key: str, payload: bytes) -> bool:
        """Hand a stored message to its handler; set its file aside when it is refused. Whether it was taken."""
        try:
            handler(Item("stored", key, payload), stored=True)
            return True
        except SetAside as exc:
            why = f"the learner refuses it: {exc}"
        except Exception as exc:  # noqa: BLE001 - whatever a stored file holds, the learner comes up
            why = f"the learner cannot take it: {type(exc).__name__}: {exc}"
        self.store.set_aside(relative, why)
        return False

    def _restore_grouping(self, learned: dict) -> None:
        """Group again as ``learned.json`` says, and keep the grouping only if it gives the same labels.

        A grouping that cannot be given again exactly is dropped rather than
        served, since the demonstrator may hold the labels it was told: the
        learner reports ``learned=False``, refuses scenes naming what it set
        aside, and groups again when asked (the demonstrator, told of the
        refusal, teaches it again: :class:`~imitlang.services.remote_roles.RemoteLearner`).
        """
        ids = list(learned["demonstration_ids"])
        gone = [i for i in ids if i not in self.demos]
        announced = set(self.setup.demonstration_ids)
        problem = (f"it names demonstrations not held: {', '.join(gone[:5])}" if gone
                   else "it does not name the announced demonstrations" if announced and set(ids) != announced
                   else "it names fewer than 2 demonstrations" if len(ids) < 2 else None)
        if problem is None:
            try:
                result = self._learn(LearnRequest(demonstration_ids=ids))
            except Exception as exc:  # noqa: BLE001 - the learner comes up without the grouping
                problem = f"grouping again failed: {type(exc).__name__}: {exc}"
            else:
                if result.labels == learned["labels"]:
                    self.learned, self.learned_ids = result, ids
                    return
                problem = ("warning: learning again from the stored demonstrations gives other labels than it "
                           "holds; the grouping is dropped, to be done again when asked")
        self._forget_grouping()
        self.store.set_aside("learned.json", problem)

    def _forget_grouping(self) -> None:
        """Back to a learner that holds the demonstrations but has not grouped them (a fresh seed stream)."""
        self.learner = Learner(learner_config(self.setup.variant), SeedStreams.from_seed(self.setup.seed).learner,
                               self.setup.seed)
        self.learned, self.learned_ids, self.tasks, self.heard = None, [], [], None
        self.bus.state = "receiving demonstrations"

    # -- reproduction ---------------------------------------------------------
    def on_scene(self, item: Item) -> None:
        scene = self.bus.parse(SceneMessage, item)
        if scene is None:
            return
        if self.learner is None or self.learner.regions is None:
            aside = self.store.set_aside_files
            self.bus.reject(item, "scene before the learner has grouped its demonstrations" + (
                f" (at start it set aside {', '.join(aside)} of its data folder)" if aside else ""), "order")
            return
        if self.setup.n_episodes and scene.episode >= self.setup.n_episodes:
            self.bus.reject(item, f"scene {scene.episode}: the setup announced {self.setup.n_episodes}",
                            "not announced")
            return
        try:
            speech = self.speech_of(scene)
        except ValueError as exc:
            self.bus.reject(item, str(exc))
            return
        if len(speech) != self.learner.n_speech:
            self.bus.reject(item, f"speech vector of length {len(speech)}, expected {self.learner.n_speech}")
            return
        if (scene.episode, scene.attempt) == (self.episode, self.attempt) and self.selection is not None:
            self.bus.reply(item, self.selection)  # a resend: the same answer, the policy goes on
            return
        context = context_vector(np.array(scene.hand_start), np.array(scene.object_position), speech)
        sounds = None
        if self.heard is not None and scene.speech is None and scene.utterance is not None:
            sounds = self.heard.to(_sound(scene.utterance))
        selection = self.learner.select(context, sounds)
        # a fresh policy with the episode's own EM starts: a redone episode reproduces the same path
        self.policy = self.learner.policy(selection.task, scene.episode)
        self.draws_ahead = copy.deepcopy(self.policy.rng)
        self.episode, self.attempt = scene.episode, scene.attempt
        self.commands = {}
        self.bus.state = f"reproducing episode {scene.episode}"
        self._selection_record = (selection.task, selection.framing.name, selection.log_scores)
        self.selection = SelectionMessage(episode=scene.episode, task=selection.task, framing=selection.framing.name,
                                          log_scores=[float(s) for s in selection.log_scores])
        self.bus.reply(item, self.selection)

    def on_state(self, item: Item) -> None:
        state = self.bus.parse(RobotState, item)
        if state is None:
            return
        if (state.episode, state.attempt) != (self.episode, self.attempt) or self.policy is None:
            self.bus.reject(item, f"state of episode {state.episode} (attempt {state.attempt}), but the learner is "
                                  f"on episode {self.episode} (attempt {self.attempt})", "order")
            return
        if state.tick in self.commands:  # the robot asks again: same answer, no new draw
            self.bus.put(self.bus.keys.robot_command, self.commands[state.tick])
            return
        if state.tick != len(self.commands):
            self.bus.reject(item, f"tick {state.tick} out of order, expected {len(self.commands)}", "order")
            return
        hand, velocity, object_position = (np.array(state.hand), np.array(state.velocity),
                                           np.array(state.object_position))
        if state.tick == 0:
            self._record_selection(state.episode, state.step, object_position)
        prediction = self._prepared_step(state, _state_key(hand, velocity, object_position))
        if prediction is None:
            prediction = self.policy.step(hand, velocity, object_position)
        command = RobotCommand(episode=state.episode, attempt=state.attempt, tick=state.tick,
                               displacement=prediction.displacement.tolist(),
                               direction=prediction.direction.tolist(), amplitude=float(prediction.amplitude))
        self.commands[state.tick] = command
        self.bus.put(self.bus.keys.robot_command, command)
        # recorded once the command is sent, while the robot moves
        self.recorder.prediction(state.episode, state.tick, state.step, hand, prediction.direction,
                                 prediction.amplitude, self.policy.in_scene(prediction.neighbours, object_position))
        self._prepare_next(state, hand, object_position, prediction)

    def _prepared_step(self, state: RobotState, key: bytes) -> LocalPrediction | None:
        """The step worked out ahead for this state, if it was (the same tick, bit for bit the same state).

        Taken, it leaves the policy's generator as the step itself would: past this tick's draws.
        """
        prepared, self.prepared = self.prepared, None
        if (prepared is None or prepared.policy is not self.policy or key != prepared.state
                or (prepared.episode, prepared.attempt, prepared.tick) != (state.episode, state.attempt, state.tick)):
            return None
        self.policy.rng.bit_generator.state = prepared.draws_after
        return prepared.prediction

    def _prepare_next(self, state: RobotState, hand: np.ndarray, object_position: np.ndarray,
                      prediction: LocalPrediction) -> None:
        """Work out the next tick's step while the robot moves, for the state it should reach.

        The robot applies the command as is (paper III-A: the low-level
        controller is assumed), so its next hand position is this one plus
        the displacement, and its velocity that of the hand's last positions
        (:func:`~imitlang.learning.policy.causal_velocity`). The step draws on
        a copy of the policy's generator, which the policy's own takes over
        only if the state that arrives is that one (:meth:`_prepared_step`);
        any other state is stepped from when it arrives, with the same draws,
        so the commands, the draws and the recording are those of stepping
        from each state as it comes.
        """
        previous = self.recent_hands[-VELOCITY_WINDOW:] if state.tick > 0 else []
        self.recent_hands = previous + [hand]
        expected_hand = hand + prediction.displacement
        expected_velocity = causal_velocity(np.array(self.recent_hands + [expected_hand]))
        self.draws_ahead.bit_generator.state = self.policy.rng.bit_generator.state
        try:
            ahead = self.policy.step(expected_hand, expected_velocity, object_position, rng=self.draws_ahead)
        except Exception:  # noqa: BLE001 - stepped again from the state that arrives, which reports any error
            return
        self.prepared = Prepared(self.policy, state.episode, state.attempt, state.tick + 1,
                                 _state_key(expected_hand, expected_velocity, object_position), ahead,
                                 self.draws_ahead.bit_generator.state)

    def _record_selection(self, episode: int, step: int, object_position: np.ndarray) -> None:
        """Record the task and framing selected for ``episode``, and the task's data in its scene."""
        task, framing, scores = self._selection_record
        text = (f"**episode {episode}**: selected task **{task}**, framing **{framing}**\n\n"
                + "\n".join(f"- log R of task {t}: {s:.1f}" for t, s in enumerate(scores)))
        everything = np.arange(len(self.policy.inputs))
        self.recorder.selection(episode, step, text, self.policy.in_scene(everything, object_position), task, framing)


def warm_up() -> None:
    """Load what the learner will need while it waits for the demonstrator: hearing's libraries and
    compiled code, then ILO-GMR's compiled EM and GMR. Its first heard demonstration then waits only for the
    speech prototypes themselves, and its first control step only for its own work."""
    warm_up_hearing()
    warm_up_reproduction()


def serve(args) -> int:
    """Run the learner role until stopped; returns the exit code."""
    threading.Thread(target=warm_up, name="warm-up", daemon=True).start()
    recorder = Recorder(args.run_id, args.record, viewer=args.viewer)
    deadline = time.monotonic() + args.lifetime
    with Service(ROLE, args.run_id, args.connect, -1, args.auth) as bus:
        service = LearnerService(bus, recorder, TeachingStore(args.data_dir), args.grace)
        service.restore()
        k = bus.keys
        for key in (k.learner_setup, k.sound(), k.demo(), k.learner_learn, k.scene(), k.learner_holds):
            bus.queryable(key)
        bus.subscribe(k.robot_state)
        bus.subscribe(k.control)
        bus.watch(k.alive("demonstrator"))
        bus.watch(k.alive("teacher"))
        if bus.state == "starting":
            bus.state = "waiting for the demonstrator"
        bus.announce()  # alive once its keys are declared
        log(ROLE, f"up, pid {bus.info.pid}, run {args.run_id}")
        bus.put(k.learner_holds, service.holdings())  # tell the demonstrator what needs no resend
        while not service.stopped:
            if time.monotonic() > deadline:
                log(ROLE, f"lifetime of {args.lifetime} s over; stopping")
                break
            if service.peers.all_gone(("demonstrator", "teacher")):
                log(ROLE, f"the demonstrator has been gone for {args.grace:g} s; stopping")
                break
            bus.handle_next(service.handle, 0.5)
    recorder.close()
    log(ROLE, "stopped")
    return 0
