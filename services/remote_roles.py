"""The learner and the robot over the bus, as the demonstrator's experiment talks to them.

:class:`RemoteLearner` and :class:`RemoteRobot` implement the experiment's
roles (:class:`imitlang.evaluation.roles.LearnerRole`,
:class:`~imitlang.evaluation.roles.RobotRole`) with the requests of the
protocol (``docs/protocol.md``): the learner is announced everything it
will be sent (``learner/setup``), sent the environment sounds and the
demonstrations it does not hold yet (``learner/holds``, ``sound/<id>``,
``demo/<id>``), asked to group (``learner/learn``) and, in each scene, to
choose a task (``scene/<episode>``); the robot is set up for the episode
(``robot/setup/<episode>``) and its outcome awaited on
``episode/<episode>``, while the learner drives it directly.

Faults are survived here: every request is retried until its deadline, a
learner that restarts is asked what it holds and sent the rest, and an
episode that a fault interrupts (a role restarted or reconnected while it
ran, or an outcome that is an error) is redone with the next attempt
number: the learner is given the scene again, then the robot the episode.
A role missing for longer than the grace period raises :class:`RunFailed`.
"""

from __future__ import annotations

import time

import numpy as np

from imitlang.evaluation.dataset import Scene
from imitlang.evaluation.roles import Choice, FoundTasks, Lesson, Reproduction
from imitlang.io.protocol import (
    Ack,
    DemonstrationMessage,
    EpisodeOutcome,
    EpisodeSetup,
    ExperimentSetup,
    LearnerHoldings,
    LearnRequest,
    LearnResult,
    ProtocolError,
    SceneMessage,
    SelectionMessage,
    SoundMessage,
    StopRule,
    Utterance,
    decode,
)
from imitlang.speech.hearing import Hearing
from imitlang.world import control

from .bus import Item, Peers, Service, log

__all__ = ["RunFailed", "Watch", "RemoteLearner", "RemoteRobot", "PEERS", "lesson_messages", "scene_message",
           "episode_setup"]

ROLE = "demonstrator"
#: The roles the demonstrator's experiment needs up.
PEERS = ("learner", "robot")


class RunFailed(RuntimeError):
    """The experiment could not go on (a peer gone, no reply)."""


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


def _heard(sound, speech) -> dict:
    """What a demonstration or scene message carries of what was said: the waveform, or (oracle) the vector."""
    if sound is None:
        return {"speech": np.asarray(speech, float).tolist()}
    return {"utterance": Utterance.from_sound(sound)}


def lesson_messages(lesson: Lesson, hearing: Hearing
                    ) -> tuple[ExperimentSetup, list[SoundMessage], list[DemonstrationMessage]]:
    """The lesson as the learner service is sent it: the setup, the environment sounds, the demonstrations.

    The setup announces every sound and demonstration by id, and the
    number of scenes; a demonstration's index is its place in the lesson.
    """
    environment = hearing.environment_sounds
    sounds = [SoundMessage(id=f"env-{i:03d}", index=i, sample_rate=int(sound.sample_rate),
                           samples=np.asarray(sound.wave, float).tolist()) for i, sound in enumerate(environment)]
    heard = lesson.utterances or [None] * len(lesson.demonstrations)
    demos = [DemonstrationMessage.from_arrays(d.id, k, d.positions, d.object_position, **_heard(sound, d.speech))
             for k, (d, sound) in enumerate(zip(lesson.demonstrations, heard))]
    setup = ExperimentSetup(seed=lesson.seed, variant=lesson.config.name, n_demonstrations=len(demos),
                            sound_ids=[s.id for s in sounds], demonstration_ids=[d.id for d in demos],
                            n_episodes=lesson.n_scenes, incremental=bool(lesson.incremental),
                            hearing=hearing.description(), encoder=hearing.encoder_settings)
    return setup, sounds, demos


def scene_message(scene: Scene, attempt: int = 0) -> SceneMessage:
    """What the learner perceives of a scene: hand start, object, what is said (never the task)."""
    return SceneMessage(episode=scene.episode, attempt=attempt, hand_start=scene.hand_start.tolist(),
                        object_position=scene.object_position.tolist(), **_heard(scene.sound, scene.speech))


def episode_setup(scene: Scene, attempt: int, stop: control.StopRule, n_ticks: int) -> EpisodeSetup:
    """What the robot is told of a scene's episode: where the hand and the object are, and when it ends."""
    return EpisodeSetup(episode=scene.episode, attempt=attempt, hand_start=scene.hand_start.tolist(),
                        object_position=scene.object_position.tolist(), n_ticks=n_ticks,
                        check_every=stop.check_every, stop=StopRule.from_rule(stop))


class RemoteLearner:
    """The learner service, as the experiment's :class:`~imitlang.evaluation.roles.LearnerRole`.

    Parameters
    ----------
    bus : Service
    watch : Watch
    hearing : Hearing
        What the learner is told of the hearing, and the environment sounds it is sent.
    deadline : float
        Seconds each request is tried for.
    learn_timeout : float
        Seconds the grouping may take.
    passes : int
        Times the lesson is given again after the learner restarted while being taught.

    Attributes
    ----------
    lives : dict
        The roles' lives when the last scene was set (:meth:`Watch.lives`): a
        change while the robot runs the episode interrupts it.
    """

    def __init__(self, bus: Service, watch: Watch, hearing: Hearing, deadline: float, learn_timeout: float,
                 passes: int = 10) -> None:
        self.bus = bus
        self.watch = watch
        self.hearing = hearing
        self.deadline = deadline
        self.learn_timeout = learn_timeout
        self.passes = passes
        self.lives: dict[str, int] = {}
        self._lesson: tuple[ExperimentSetup, list[SoundMessage], list[DemonstrationMessage]] | None = None
        self._learned: LearnResult | None = None
        #: When (Unix time) the teaching began and the grouping was asked for and received, for the results.
        self.moments: dict[str, float] = {}

    def learn(self, lesson: Lesson) -> FoundTasks:
        """Announce the lesson, send what the learner does not hold, have it group; again after each restart."""
        setup, sounds, demos = lesson_messages(lesson, self.hearing)
        self._lesson = (setup, sounds, demos)
        result = self._teach(setup, sounds, demos)
        self._learned = result
        log(ROLE, f"sent {len(sounds)} environment sounds and {len(demos)} demonstrations")
        return FoundTasks(np.array(result.labels), result.n_tasks, result.certain_fraction,
                          [t.framing for t in result.tasks], [t.speech_triggers for t in result.tasks],
                          [t.speech_relevance for t in result.tasks])

    def _teach(self, setup: ExperimentSetup, sounds: list[SoundMessage],
               demos: list[DemonstrationMessage]) -> LearnResult:
        bus, watch, keys, deadline = self.bus, self.watch, self.bus.keys, self.deadline
        self.moments.setdefault("teaching", time.time())
        for _ in range(self.passes):
            lives = watch.lives().get("learner", 0)
            try:
                holds: LearnerHoldings = bus.request(keys.learner_holds, None, LearnerHoldings, deadline=deadline,
                                                     on_miss=watch.pump)
                if holds.setup:
                    log(ROLE, f"the learner holds {len(holds.sound_ids)} sounds and "
                              f"{len(holds.demonstration_ids)} demonstrations already")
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
                self.moments.setdefault("grouping", time.time())
                result = bus.request(keys.learner_learn, LearnRequest(demonstration_ids=[d.id for d in demos]),
                                     LearnResult, timeout=self.learn_timeout, deadline=deadline + self.learn_timeout,
                                     on_miss=watch.pump)
                self.moments.setdefault("reproduction", time.time())
                return result
            except ProtocolError as exc:
                watch.pump()
                if "before learner/setup" not in str(exc) and watch.lives().get("learner", 0) == lives:
                    raise
                log(ROLE, f"the learner lost what it was taught ({exc}); teaching again")
        raise RunFailed(f"the learner restarted {self.passes} times while being taught")

    def select(self, scene: Scene, attempt: int = 0) -> Choice:
        """Send the learner what it perceives of the scene (``attempt``: 1, 2, ... when redone); its choice."""
        self.lives = self.watch.lives()
        message = scene_message(scene, attempt)
        try:
            selection = self._select(scene, message)
        except ProtocolError:
            if not self._lost_its_grouping():
                raise
            self._teach_again()
            self.lives = self.watch.lives()
            selection = self._select(scene, message)
        return Choice(selection.task, selection.framing)

    def _select(self, scene: Scene, message: SceneMessage) -> SelectionMessage:
        return self.bus.request(self.bus.keys.scene(scene.episode), message, SelectionMessage, timeout=30.0,
                                deadline=self.deadline, on_miss=self.watch.pump)

    def _lost_its_grouping(self) -> bool:
        """Whether a learner that refused a scene holds no grouping (it set a damaged file aside at restart)."""
        if self._lesson is None:
            return False
        holds: LearnerHoldings = self.bus.request(self.bus.keys.learner_holds, None, LearnerHoldings,
                                                  deadline=self.deadline, on_miss=self.watch.pump)
        return not holds.learned

    def _teach_again(self) -> None:
        """Resend what the learner lost and have it group again: the same tasks, or the run fails."""
        log(ROLE, "the learner lost its grouping (a damaged data folder); teaching it again")
        result = self._teach(*self._lesson)
        if result.labels != self._learned.labels:
            raise RunFailed("the learner, taught again after losing its grouping, found other tasks")


class RemoteRobot:
    """The robot service, as the experiment's :class:`~imitlang.evaluation.roles.RobotRole`.

    Parameters
    ----------
    bus : Service
    watch : Watch
    learner : RemoteLearner
        Given the scene again when an episode is redone (the learner drives the robot).
    attempts : int
        Times an interrupted episode is run before the run fails.
    episode_timeout : float
        Seconds an episode may take.
    deadline : float
        Seconds each request is tried for.
    """

    def __init__(self, bus: Service, watch: Watch, learner: RemoteLearner, attempts: int, episode_timeout: float,
                 deadline: float) -> None:
        self.bus = bus
        self.watch = watch
        self.learner = learner
        self.attempts = attempts
        self.episode_timeout = episode_timeout
        self.deadline = deadline

    def reproduce(self, scene: Scene, stop: control.StopRule, n_ticks: int) -> Reproduction:
        """Have the robot run the scene's episode, redone with the next attempt while a fault interrupts it."""
        for attempt in range(self.attempts):
            if attempt:
                self.learner.select(scene, attempt)  # a fresh policy with the episode's own EM starts
            self.bus.request(self.bus.keys.robot_setup(scene.episode), episode_setup(scene, attempt, stop, n_ticks),
                             Ack, deadline=self.deadline, on_miss=self.watch.pump)
            outcome = self.watch.outcome(scene.episode, attempt, self.learner.lives, self.episode_timeout)
            if outcome is not None and outcome.ended_by not in ("error", "aborted"):
                return Reproduction(np.array(outcome.path), outcome.ended_by, attempt + 1)
            why = "a role came back meanwhile" if outcome is None else f"{outcome.ended_by}: {outcome.detail}"
            log(ROLE, f"episode {scene.episode} (attempt {attempt}) interrupted ({why}); redoing it")
        raise RunFailed(f"episode {scene.episode}: interrupted in each of {self.attempts} attempts")
