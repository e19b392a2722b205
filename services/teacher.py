"""The teacher process: a page in a browser where a person teaches the robot (paper III-A).

The person draws a demonstration on the table with the mouse or a finger
and says a word into the microphone (or types one for the synthesizer to
say, or says nothing); the teacher sends it to the learner exactly as the
demonstrator sends its own (``demo/<id>``, the same message and the same
checks), then asks it to regroup (``learner/learn``: a teaching learner
regroups from its last grouping, II-C incremental) and shows the page the
tasks it found. A reproduction is a scene (``scene/<n>``) and an episode
(``robot/setup/<n>``); the page draws the robot's path from ``robot/state``
as it arrives, and a path that leaves the table is stopped there (the
episode's setup sent again with the ticks it has made: the robot ends it).

Every page that holds the token shows the same session: each change (the
environment sounds, a demonstration and its regrouping, a selection, an
episode's end, the end of teaching) is pushed to all of them on the event
stream as the whole state (:meth:`Teacher.state`), which the pages redraw
from. The tasks keep their numbers and colours across regroupings
(:func:`imitlang.io.teaching.stable_task_numbers`), the same on every page.

The page is served by aiohttp (one library for the HTTP routes, the
server-sent events of the robot's path, and a client the browser test
uses) on 127.0.0.1 only. Every request needs the session's secret token
(in the URL the terminal prints, as Jupyter does, or the
``X-Imitlang-Token`` header) and a ``Host`` of 127.0.0.1 or localhost;
anything else is refused before any route, so another local process, or a
web page the person visits, cannot teach through it. The body of each POST
route is a pydantic model (:class:`DemonstrationRequest`, ...). The bus work
runs on one worker thread, in the order the page asked; a bad input (a field
missing or of the wrong kind, an empty drawing, a sound too long, a broken
upload, a refusal by the learner) is a 400 with the reason in one line, and
nothing is kept of it.

With ``--data-dir DIR`` (``imitlang teach`` gives it
``<run-id>.data/teacher``) the teacher keeps its session there as it goes,
each file whole or not at all: the environment sounds and each
demonstration as the person gave them (:class:`TeachingSession`'s files),
``session.json`` (the settings, whether the learner has its setup, the
demonstrations sent, the teacher's lives), ``learned.json`` (the learner's
last grouping and the numbers the pages show its tasks under) and
``episodes.json`` (each episode with its task, framing, path and end).
Started again on the same folder (``imitlang teach --resume``) it takes the
session up (:meth:`Teacher.restore`): a file it cannot read is named in one
line and left out; then, before any request of a page, it asks the learner
what it holds, sends only what the learner lacks, and has it group the
demonstrations restored (:meth:`Teacher.catch_up`).

Another local process, without the token, may still open connections and
send what it likes; :mod:`imitlang.services.page_limits` bounds what that
costs the page (issue 24, item 4).
"""

from __future__ import annotations

import asyncio
import base64
import binascii
import hmac
import json
import secrets
import signal
import socket
import threading
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from importlib import resources
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
from aiohttp import web
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from imitlang.io.atomic import write_atomically
from imitlang.io.protocol import (
    Ack,
    Control,
    DemonstrationMessage,
    EpisodeOutcome,
    EpisodeSetup,
    ExperimentSetup,
    Finite,
    LearnerHoldings,
    LearnRequest,
    LearnResult,
    ProtocolError,
    RobotState,
    SceneMessage,
    SelectionMessage,
    SoundMessage,
    StatusMessage,
    Utterance,
    decode,
)
from imitlang.io.teaching import (
    DEMONSTRATIONS_FOLDER,
    ENVIRONMENT_FILE,
    SETTINGS_FILE,
    TaughtDemonstration,
    TeachingError,
    TeachingSession,
    check_on_table,
    check_word,
    drawn_hand,
    encoder_settings_of,
    environment_of,
    kept_settings,
    on_table,
    random_hand_start,
    random_object,
    read_wav,
    stable_task_numbers,
    table_of,
)
from imitlang.learning.multitask_learner import learner_config
from imitlang.speech.mfcc import COMMON_RATE
from imitlang.speech.sound import Sound, make_silence
from imitlang.speech.sources import SynthesizerSource
from imitlang.world.control import CHECK_EVERY
from imitlang.world.scenario import load_scenario

from .bus import Service, log
from .page_limits import (
    MAX_DRAWN_POINTS,
    MAX_REQUEST_BYTES,
    Connections,
    PageLimits,
    PageSite,
    Refusal,
    RefusalLog,
    check_drawn_length,
    check_lengths,
    loop_errors,
    page_socket,
    parse_json,
    read_body,
    server_logger,
)
from .security import write_private

ROLE = "teacher"
TOKEN_HEADER = "X-Imitlang-Token"
#: Seconds a request to the learner waits before it is asked again, the pages told what the learner is doing.
PROGRESS_EVERY = 5.0
#: Seconds a regrouping may take (beyond the deadline of any request), on a loaded machine.
LONG_WORK = 600.0
#: Seconds the robot is asked for to stop an episode whose path left the table (it answers at once).
STOP_DEADLINE = 10.0
#: The teacher's files in its folder (``--data-dir``), beside the session's own (:class:`TeachingSession`).
GROUPING_FILE, EPISODES_FILE = "learned.json", "episodes.json"
#: What an episode's record holds (:meth:`Teacher.reproduce`); a kept one lacking any of it is left out
#: (:func:`whole_episode`).
EPISODE_FIELDS = frozenset({"episode", "task", "learner_task", "framing", "hand_start", "object", "path", "ticks",
                            "ended_by", "left"})


# -- what the page sends ----------------------------------------------------------
TablePoint = Annotated[list[Finite], Field(min_length=2, max_length=2)]
DrawnPoint = Annotated[list[Finite], Field(min_length=3, max_length=3)]


class PageRequest(BaseModel):
    """Base of the bodies of the page's POST routes: unknown fields are an error.

    They are the page's API, not messages of the bus: only the teacher reads
    them, and it turns each into the protocol's own messages (a drawn
    demonstration into a ``DemonstrationMessage`` with its ``Utterance``),
    so they live beside it rather than in :mod:`imitlang.io.protocol`.
    """

    model_config = ConfigDict(extra="forbid")


class EnvironmentRequest(PageRequest):
    """``POST /api/environment``: the sounds the speech prototypes are learned from (II-A)."""

    sounds: list[str] = Field(default=[], description="the person's words, each a base64 WAV; none for the "
                                                      "synthesizer's sounds")


class Heard(PageRequest):
    """What the person said with a demonstration or a request for a reproduction."""

    said: Literal["microphone", "synthesizer", "nothing"] = Field(description="how the word was said")
    wav: str | None = Field(default=None, description="the microphone's recording, a base64 WAV")
    word: str | None = Field(default=None, description="the typed word: what the synthesizer says, or the "
                                                       "label of the microphone's word")


class DemonstrationRequest(Heard):
    """``POST /api/demonstration``: a drawn demonstration."""

    points: list[DrawnPoint] = Field(max_length=MAX_DRAWN_POINTS,
                                     description="the drawing, [x, y, t] in table units and seconds")
    object: TablePoint = Field(description="the object's position [x, y]")


class ReproductionRequest(Heard):
    """``POST /api/reproduce``: a scene for the robot to reproduce a task in."""

    hand: TablePoint = Field(description="the hand's start [x, y]")
    object: TablePoint = Field(description="the object's position [x, y]")


class FinishRequest(PageRequest):
    """``POST /api/finish``: the end of the session (no field)."""


def read_request(model: type[PageRequest], data: dict) -> PageRequest:
    """Validate a request body as ``model``.

    Raises
    ------
    TeachingError
        One line: each wrong field, what it is, and what is wrong with it.
    """
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        first: dict[str, str] = {}  # the first problem of each field (a drawing can have hundreds)
        for e in exc.errors():
            field = str(e["loc"][0]) if e["loc"] else ""
            described = model.model_fields.get(field)
            about = f" ({described.description})" if described is not None and described.description else ""
            first.setdefault(field, f"{'.'.join(map(str, e['loc']))}{about}: {e['msg']}")
        more = exc.error_count() - len(first)
        raise TeachingError("; ".join(first.values()) + (f" (and {more} more)" if more else "")) from None


class Teacher:
    """The teaching session over the bus: what the page asks for, one thing at a time.

    Parameters
    ----------
    bus : Service
    scenario : Scenario
        Its table and demonstrator step; no task of it is used.
    variant : str
        The learner variant (``default`` or ``paper``).
    seed : int
        Draws the objects, the silences, the synthesizer's voices, and the
        learner's initial memberships and speech prototypes.
    deadline : float
        Seconds a request to the learner or the robot is tried for.
    folder : Path, optional
        Where the session is kept as it goes, and taken up from (:meth:`restore`).
    """

    def __init__(self, bus: Service, scenario, variant: str, seed: int, deadline: float = 60.0,
                 folder: Path | None = None) -> None:
        self.bus = bus
        self.scenario = scenario
        self.variant = variant
        self.seed = seed
        self.deadline = deadline
        self.rng = np.random.default_rng([seed, 7])
        self.session = TeachingSession(scenario.noise.step)
        self.extent = table_of(scenario)["extent"]
        self.ready = False
        #: The number the page shows each demonstration's task under, and every number given so far.
        self.labels_shown: list[int] = []
        self.numbers_given: set[int] = set()
        self.task_numbers: dict[int, int] = {}  # the learner's task -> the number shown
        self.learned: LearnResult | None = None
        self.episode = 0
        self.moving: int | None = None  # the episode the robot runs now
        #: Each episode asked for: its task (the number shown), framing, path so far, end, where it left the table.
        self.episodes: list[dict] = []
        self.setups: dict[int, EpisodeSetup] = {}
        self.lock = threading.Lock()  # the episodes change on the relay's thread too
        self.version = 0  # counts the changes pushed to the pages: a page keeps the newest state it got
        self.sent = 0  # demonstrations sent to the learner, held or not: each drawing gets an id of its own
        #: Where the session's data set and recording are written when teaching ends (set by :func:`serve`).
        self.files: dict[str, str] = {}
        self.finished: dict | None = None
        #: Tells every open page an event (set by the page's server; progress while the learner works).
        self.notify: Callable[[dict], None] = lambda event: None
        self._synthesizer = None
        self.folder = None if folder is None else Path(folder)
        self.lives = 1  # this teacher's life on its folder: the first, or one more for each restore
        self.restored = False  # a session was taken up from the folder: the learner is caught up first
        self.keeping = threading.Lock()  # the folder is written from the relay's thread too

    @property
    def learned(self) -> LearnResult | None:
        """The learner's last grouping; setting it numbers its tasks as the pages show them.

        Each task keeps the number of the task it shares most demonstrations
        with in the grouping before (:func:`stable_task_numbers`), so that a
        demonstration keeps its colour while the learner renumbers its tasks,
        and a robot's path still names the task it reproduced.
        """
        return self._learned

    @learned.setter
    def learned(self, result: LearnResult | None) -> None:
        self._learned = result
        if result is not None:
            self.task_numbers = stable_task_numbers(self.labels_shown, result.labels, self.numbers_given)
            self.labels_shown = [self.task_numbers[label] for label in result.labels]
            self.numbers_given |= set(self.task_numbers.values())

    # -- what the person says -------------------------------------------------
    def sound_of(self, heard: Heard) -> tuple[Sound, str | None]:
        """The sound the learner hears, and the typed word (a label, or what the synthesizer says)."""
        word = check_word(heard.word) if heard.word else None
        if heard.said == "microphone":
            return read_wav(decode_base64(heard.wav, "the microphone's recording"), "the microphone's recording"), word
        if heard.said == "synthesizer":
            if word is None:
                raise TeachingError("type the word the synthesizer is to say")
            return self.synthesizer().utterance(word, self.rng), word
        return make_silence(self.rng, COMMON_RATE), word  # said nothing: room noise, silence is a sound (II-A)

    def synthesizer(self):
        if self._synthesizer is None:
            self._synthesizer = SynthesizerSource()
        return self._synthesizer

    # -- the bus ------------------------------------------------------------
    def start(self, own: list[Sound]) -> dict:
        """Send the setup and the environment sounds (the person's words, or the synthesizer's)."""
        if self.ready:
            raise TeachingError("the learner has its environment sounds already")
        sounds, _ = environment_of(self.scenario, own, self.rng)
        self.bus.state = "sending the environment sounds"
        self.bus.request(self.bus.keys.learner_setup, self.setup_message(bool(own)), Ack, deadline=self.deadline)
        for i, s in enumerate(sounds):
            message = sound_message(i, s)
            self.bus.request(self.bus.keys.sound(message.id), message, Ack, deadline=self.deadline)
        self.session.environment, self.session.own_voice = list(sounds), bool(own)
        self.ready = True
        self.keep_environment()
        self.bus.state = "teaching"
        log(ROLE, f"sent the setup and {len(sounds)} environment sounds ({'own voice' if own else 'synthesizer'})")
        return {"environment_sounds": len(sounds), "own_voice": bool(own)}

    def setup_message(self, own_voice: bool) -> ExperimentSetup:
        """The learner's setup: the same for a session taken up again (nothing in it is drawn)."""
        return ExperimentSetup(seed=self.seed, variant=self.variant, n_demonstrations=0, incremental=True,
                               teaching=True, encoder=encoder_settings_of(self.scenario, own_voice),
                               hearing={"kind": "audio", "source": "teaching", "own_voice": own_voice})

    def demonstrate(self, drawn: DemonstrationRequest) -> dict:
        """Send one demonstration and, from the second on, have the learner regroup.

        ``drawn.points`` (n, 3) are the drawing's x, y and t; the rest is
        what the person said (:meth:`sound_of`).
        """
        check_drawn_length(drawn.points, self.scenario.noise.step)  # the drawing's problems first: they are seen
        check_on_table(drawn.points, self.extent, "points", "the drawing")
        check_on_table([drawn.object], self.extent, "object", "the object")
        hand = drawn_hand(drawn.points, self.scenario.noise.step)
        if not self.ready:
            raise TeachingError("first give the learner its environment sounds (say a few words, or skip)")
        points, obj = np.asarray(drawn.points, dtype=float), np.asarray(drawn.object, dtype=float)
        sound, word = self.sound_of(drawn)
        n = len(self.session.demonstrations)
        demo_id = f"demo-{self.sent:03d}"  # never the id of a drawing sent before, even one whose request failed
        self.sent += 1
        taught = TaughtDemonstration(demo_id, hand, points, obj, sound, drawn.said, word)
        self.bus.request(self.bus.keys.demo(demo_id), demonstration_message(taught, n), Ack, deadline=self.deadline,
                         on_miss=self.progress(f"demonstration {n + 1} is sent"))
        self.session.demonstrations.append(taught)
        self.keep_demonstration(n)
        log(ROLE, f"demonstration {demo_id}: {len(hand)} samples, {drawn.said}" + (f" ({word})" if word else ""))
        if n + 1 >= 2:
            self.regroup()
        return self.state()

    def regroup(self) -> None:
        """Have the learner group the session's demonstrations (from its last grouping); keep what it found."""
        self.bus.state = "waiting for the grouping"
        ids = [d.id for d in self.session.demonstrations]
        self.learned = self.bus.request(self.bus.keys.learner_learn, LearnRequest(demonstration_ids=ids),
                                        LearnResult, timeout=PROGRESS_EVERY, deadline=self.deadline + LONG_WORK,
                                        on_miss=self.progress(f"{len(ids)} demonstrations are regrouped"))
        self.keep_grouping()
        self.bus.state = "teaching"

    def progress(self, what: str) -> Callable[[], None]:
        """What a request that waits does between its tries: tell the pages what the learner is doing."""
        started = time.monotonic()

        def tell() -> None:
            state = next((decode(StatusMessage, r.ok.payload.to_bytes()).state
                          for r in self.bus.session.get(self.bus.keys.status("learner"), timeout=1.0)
                          if r.ok is not None), "not answering")
            self.notify({"type": "progress", "text": f"{what}: the learner is {state} "
                                                     f"({time.monotonic() - started:.0f} s)"})
        return tell

    def reproduce(self, asked: ReproductionRequest) -> dict:
        """A scene for the learner, then the episode for the robot; the path comes as robot states."""
        if self.learned is None:
            raise TeachingError("show the learner at least two demonstrations before asking for a reproduction")
        if self.moving is not None:
            raise TeachingError(f"the robot is still reproducing episode {self.moving}; wait until it is over")
        check_on_table([asked.hand], self.extent, "hand", "the hand's start")
        check_on_table([asked.object], self.extent, "object", "the object")
        hand, obj = np.asarray(asked.hand, dtype=float), np.asarray(asked.object, dtype=float)
        sound, _ = self.sound_of(asked)
        episode = self.episode
        selection = self.bus.request(
            self.bus.keys.scene(episode),
            SceneMessage(episode=episode, hand_start=hand.tolist(), object_position=obj.tolist(),
                         utterance=Utterance.from_sound(sound)),
            SelectionMessage, timeout=30.0, deadline=self.deadline)
        task = self.task_numbers.get(selection.task, selection.task)
        setup = EpisodeSetup(episode=episode, hand_start=hand.tolist(), object_position=obj.tolist(),
                             n_ticks=self.scenario.reproduction_ticks, check_every=CHECK_EVERY)
        record = {"episode": episode, "task": task, "learner_task": selection.task, "framing": selection.framing,
                  "hand_start": hand.tolist(), "object": obj.tolist(), "path": [], "ticks": 0, "ended_by": None,
                  "left": None}
        with self.lock:  # before the robot starts: its first state and its outcome find the episode
            self.episodes.append(record)
            self.setups[episode] = setup
            self.moving = episode
        try:
            self.bus.request(self.bus.keys.robot_setup(episode), setup, Ack, deadline=self.deadline)
        except BaseException:
            with self.lock:
                self.episodes.remove(record)
                self.moving = None
            raise
        self.episode += 1
        self.keep_episodes()
        log(ROLE, f"episode {episode}: the learner chose task {selection.task} ({selection.framing}), "
                  f"shown as task {task}")
        return {"episode": episode, "task": task, "learner_task": selection.task, "framing": selection.framing,
                "log_scores": selection.log_scores, "n_ticks": self.scenario.reproduction_ticks}

    def placement(self) -> dict:
        """A new random object and hand start for the next demonstration."""
        return {"object": random_object(self.scenario, self.rng).tolist(),
                "hand": random_hand_start(self.scenario, self.rng).tolist()}

    def table(self) -> dict:
        """The table, a placement and the state: what the page starts from."""
        return {**table_of(self.scenario), "scenario": self.scenario.name, **self.placement(), **self.state()}

    def state(self) -> dict:
        """What every page shows: the demonstrations, the learner's tasks, the episodes, the end.

        ``learned.labels`` and each task's ``index`` are the numbers the
        pages show (:attr:`learned`); ``learned.learner_labels`` and
        ``learner_index`` are the learner's own. ``version`` counts the
        changes pushed so far (:meth:`changed`).
        """
        demos = [{"id": d.id, "hand": d.hand.tolist(), "object": d.object_position.tolist(), "said": d.said,
                  "word": d.word} for d in self.session.demonstrations]
        learned = None
        if self.learned is not None:
            tasks = [{**t.model_dump(), "index": self.task_numbers[t.index], "learner_index": t.index}
                     for t in self.learned.tasks]
            learned = {"n_tasks": self.learned.n_tasks, "labels": list(self.labels_shown),
                       "learner_labels": self.learned.labels, "tasks": sorted(tasks, key=lambda t: t["index"])}
        with self.lock:
            episodes = [{**e, "path": list(e["path"])} for e in self.episodes]
            moving, version = self.moving, self.version
        return {"ready": self.ready, "demonstrations": demos, "learned": learned, "moving": moving,
                "episodes": episodes, "extent": self.extent, "finished": self.finished, "version": version}

    def changed(self) -> None:
        """Push the whole state to every open page: one more change (the pages keep the newest version)."""
        with self.lock:
            self.version += 1
        self.notify({"type": "session", "state": self.state()})

    def over(self, episode: int) -> None:
        """The robot's outcome of ``episode`` arrived."""
        if self.moving == episode:
            self.moving = None

    def robot_moved(self, state: RobotState) -> list[dict]:
        """A robot state, as the pages' events; a path that leaves the table is stopped there.

        The state's hand extends the episode's path. The first hand off the
        table (:func:`on_table`) is kept with its episode and told to the
        pages, and the episode's setup is sent again with the ticks made so
        far, which ends it on the robot (:mod:`imitlang.services.robot`).
        """
        events = [{"type": "state", "episode": state.episode, "tick": state.tick, "hand": list(state.hand)}]
        with self.lock:
            record = self._record(state.episode)
            if record is None or record["ended_by"] is not None:
                return events
            path = record["path"]
            path[len(path):] = [list(state.hand)] * (state.tick + 1 - len(path))  # a state missed: its neighbour
            path[state.tick] = list(state.hand)
            left = record["left"] is None and not on_table([state.hand], self.extent)[0]
            if left:
                record["left"] = {"at": list(state.hand), "tick": state.tick}
        if left:
            x, y = state.hand
            log(ROLE, f"episode {state.episode}: the robot's path left the table at ({x:.2f}, {y:.2f}), tick "
                      f"{state.tick}; stopping it")
            events.append({"type": "left", "episode": state.episode, "at": list(state.hand), "tick": state.tick})
            self.stop_episode(state.episode, state.tick)
        return events

    def stop_episode(self, episode: int, ticks: int) -> None:
        """End ``episode`` on the robot after ``ticks`` ticks: its setup again, with that many ticks."""
        setup = self.setups[episode].model_copy(update={"n_ticks": max(ticks, 1)})
        try:
            self.bus.request(self.bus.keys.robot_setup(episode), setup, Ack, deadline=STOP_DEADLINE)
        except (TimeoutError, ProtocolError) as exc:  # it runs to its own end, still drawn as having left
            log(ROLE, f"episode {episode}: the robot was not stopped ({exc})")

    def robot_done(self, outcome: EpisodeOutcome) -> dict:
        """An episode's outcome: kept with its episode; the pages' event."""
        with self.lock:
            record = self._record(outcome.episode)
            if record is not None:
                record.update(path=[list(p) for p in outcome.path], ticks=outcome.ticks, ended_by=outcome.ended_by)
            left = None if record is None else record["left"]
            self.over(outcome.episode)
        self.keep_episodes()
        return {"type": "outcome", "episode": outcome.episode, "ticks": outcome.ticks, "ended_by": outcome.ended_by,
                "path": outcome.path, "left": left}

    def _record(self, episode: int) -> dict | None:
        return next((e for e in self.episodes if e["episode"] == episode), None)

    def finish(self) -> dict:
        """Teaching is over: where its files are written, kept in the state; the pages' event."""
        if self.finished is None:
            self.finished = dict(self.files)
        return {"type": "finished", **self.finished}

    def stop(self, reason: str) -> None:
        self.bus.put(self.bus.keys.control, Control(command="stop", reason=reason))

    # -- the session's folder ---------------------------------------------------
    def _keep(self, name: str, write: Callable[[Path], None]) -> None:
        """``write(folder)`` under the folder's lock; a disk that refuses it is one line, and teaching goes on."""
        if self.folder is None:
            return
        try:
            with self.keeping:
                write(self.folder)
        except OSError as exc:
            log(ROLE, f"warning: {self.folder / name} was not written ({exc}); the session goes on without it there")

    def _keep_json(self, name: str, value: dict) -> None:
        self._keep(name, lambda folder: write_atomically(folder / name, json.dumps(value).encode()))

    def keep_settings(self) -> None:
        """``session.json``: the settings, whether the learner has its setup, the ids given, this life."""
        self._keep_json(SETTINGS_FILE, {"scenario": self.scenario.name, "variant": self.variant, "seed": self.seed,
                                        "ready": self.ready, "sent": self.sent, "lives": self.lives})

    def keep_environment(self) -> None:
        """The environment sounds, once the learner holds them, and the settings."""
        self._keep(ENVIRONMENT_FILE, self.session.keep_environment)
        self.keep_settings()

    def keep_demonstration(self, index: int) -> None:
        """Demonstration ``index``, once the learner holds it, and the ids given so far."""
        name = f"{DEMONSTRATIONS_FOLDER}/{self.session.demonstrations[index].id}.npz"
        self._keep(name, lambda folder: self.session.keep_demonstration(folder, index))
        self.keep_settings()

    def keep_grouping(self) -> None:
        """``learned.json``: the learner's last grouping, its ids, and the numbers the pages show its tasks under."""
        if self.learned is not None:
            self._keep_json(GROUPING_FILE, {
                "demonstration_ids": [d.id for d in self.session.demonstrations][:len(self.learned.labels)],
                "result": self.learned.model_dump(), "labels_shown": self.labels_shown,
                "numbers_given": sorted(self.numbers_given),
                "task_numbers": [[task, shown] for task, shown in self.task_numbers.items()]})

    def keep_episodes(self) -> None:
        """``episodes.json``: every episode asked for, with its path so far and its end, and the next number."""
        with self.lock:
            kept = {"next": self.episode, "episodes": [{**e, "path": list(e["path"])} for e in self.episodes]}
        self._keep_json(EPISODES_FILE, kept)

    def restore(self) -> bool:
        """Take up the session kept in the folder; whether there was one.

        What cannot be read is named in one line and left out, and the
        session goes on from the rest: a demonstration not read is not
        shown (the learner may hold it; it is not in a grouping asked for
        again), a grouping that does not match the demonstrations read is
        asked for again, an episode not read is not listed. An episode that
        was under way ends as "interrupted" (the robot's outcome, should it
        still come, replaces that). Draws from a stream of its own life
        (placements, silences), and gives each later drawing an id after
        every one given before (:attr:`sent`).
        """
        if self.folder is None or not self.folder.is_dir() or not any(self.folder.iterdir()):
            return False
        self.session, problems = TeachingSession.restore(self.folder, self.scenario.noise.step)
        settings = self._read(SETTINGS_FILE, kept_settings, problems)
        ids = [d.id for d in self.session.demonstrations]
        if settings is None and SETTINGS_FILE not in problems:
            problems[SETTINGS_FILE] = "it is missing"
        self._check_settings(settings or {})
        settings = settings or {}
        # the environment is kept once the learner holds it: without settings, it says whether the learner was set up
        self.ready = settings["ready"] is True if "ready" in settings else bool(self.session.environment)
        self.lives = _count(settings.get("lives")) + 1
        self.sent = max(_count(settings.get("sent")), next_number(ids))
        self.rng = np.random.default_rng([self.seed, 7, self.lives])
        grouping = self._read(GROUPING_FILE, _json_in(GROUPING_FILE), problems)
        if grouping is not None:
            self._take_up_grouping(grouping, ids, problems)
        episodes = self._read(EPISODES_FILE, _json_in(EPISODES_FILE), problems)
        if episodes is not None:
            self._take_up_episodes(episodes, problems)
        for name, why in problems.items():
            log(ROLE, f"resuming: {self.folder / name} cannot be taken up ({why}); the session goes on without it")
        self.restored = True
        self.keep_settings()
        log(ROLE, f"took up the session in {self.folder} (life {self.lives}): {len(ids)} demonstrations, "
                  f"{len(self.episodes)} episodes, {'grouped' if self.learned else 'not grouped'}")
        return True

    def _check_settings(self, settings: dict) -> None:
        """Say in one line a setting the session was kept with that is not this teacher's (``imitlang teach
        --resume`` refuses it before anything starts; a teacher started by hand goes on with its own)."""
        given = {"scenario": self.scenario.name, "variant": self.variant, "seed": self.seed}
        differ = [f"{k} {settings[k]!r}, not {v!r}" for k, v in given.items() if k in settings and settings[k] != v]
        if differ:
            log(ROLE, f"warning: the session in {self.folder} was taught with {'; '.join(differ)}; "
                      "it goes on with this teacher's")

    def _read(self, name: str, read, problems: dict) -> dict | None:
        """``read(folder)`` of a file that is there, or None; what goes wrong is kept in ``problems``."""
        if not (self.folder / name).exists():
            return None
        try:
            value = read(self.folder)
            if not isinstance(value, dict):
                raise ValueError(f"a JSON {type(value).__name__}, not an object")
            return value
        except Exception as exc:  # noqa: BLE001 - whatever the file holds, the teacher comes up
            problems[name] = f"{type(exc).__name__}: {exc}"
            return None

    def _take_up_grouping(self, kept: dict, ids: list[str], problems: dict) -> None:
        """The grouping kept, if it is of the first demonstrations read, with the numbers the pages showed."""
        try:
            result = LearnResult.model_validate(kept["result"])
            grouped, shown = list(kept["demonstration_ids"]), [int(n) for n in kept["labels_shown"]]
            numbers = {int(task): int(number) for task, number in kept["task_numbers"]}
            if grouped != ids[:len(grouped)] or not len(shown) == len(grouped) == len(result.labels):
                raise ValueError(f"it groups {', '.join(grouped[:5])}, not the first of the demonstrations read")
            if set(result.labels) - set(numbers):
                raise ValueError("a task of the grouping has no number to be shown under")
            given = {int(n) for n in kept["numbers_given"]}
        except Exception as exc:  # noqa: BLE001 - a grouping not taken up is asked for again
            problems[GROUPING_FILE] = f"{type(exc).__name__}: {exc}"
            return
        self._learned, self.labels_shown, self.task_numbers = result, shown, numbers
        self.numbers_given = given | set(numbers.values()) | set(shown)

    def _take_up_episodes(self, kept: dict, problems: dict) -> None:
        """The episodes kept that are whole (:func:`whole_episode`); the next episode's number."""
        records = kept.get("episodes")
        if not isinstance(records, list):
            problems[EPISODES_FILE] = "it lists no episodes"
            return
        whole = [e for e in records if whole_episode(e)]
        if len(whole) < len(records):
            problems[EPISODES_FILE] = f"{len(records) - len(whole)} of its {len(records)} episodes are not whole"
        for record in whole:
            if record["ended_by"] is None:
                record.update(ended_by="interrupted", ticks=len(record["path"]))
        self.episodes = whole
        self.episode = max([_count(kept.get("next"))] + [e["episode"] + 1 for e in whole])

    def catch_up(self) -> None:
        """After :meth:`restore`: give the learner what it does not hold, and take its grouping of the session.

        The learner takes up its own data folder when it starts; what it
        holds (``learner/holds``) is not sent again (the setup, each sound,
        each demonstration), and a later drawing's id comes after every
        demonstration it holds. The grouping of the demonstrations restored
        is then asked for: a learner that holds it answers at once, one that
        set it aside groups again, and the pages keep their task numbers
        (:attr:`learned`). A learner that does not answer is said in one
        line; each later request then says so itself.
        """
        self.bus.state = "taking the session up again"
        try:
            holds = self.bus.request(self.bus.keys.learner_holds, None, LearnerHoldings, deadline=self.deadline)
            self.sent = max(self.sent, next_number(holds.demonstration_ids))
            if self.ready:
                self.resend(holds)
            if len(self.session.demonstrations) >= 2:
                self.regroup()
        except (TimeoutError, ProtocolError) as exc:
            log(ROLE, f"resuming: the learner was not caught up with the session ({exc})")
        self.keep_settings()
        self.bus.state = "teaching" if self.ready else "waiting for the person"

    def resend(self, holds: LearnerHoldings) -> None:
        """Send the learner the setup, environment sounds and demonstrations of the session that it does not hold."""
        keys, sent = self.bus.keys, 0
        if not holds.setup:
            self.bus.request(keys.learner_setup, self.setup_message(self.session.own_voice), Ack,
                             deadline=self.deadline)
            sent += 1
        for i, sound in enumerate(self.session.environment):
            message = sound_message(i, sound)
            if message.id not in holds.sound_ids:
                self.bus.request(keys.sound(message.id), message, Ack, deadline=self.deadline)
                sent += 1
        for n, taught in enumerate(self.session.demonstrations):
            if taught.id not in holds.demonstration_ids:
                self.bus.request(keys.demo(taught.id), demonstration_message(taught, n), Ack, deadline=self.deadline,
                                 on_miss=self.progress(f"demonstration {n + 1} is sent again"))
                sent += 1
        log(ROLE, f"resuming: the learner held {len(holds.demonstration_ids)} demonstrations; sent it {sent} messages "
                  "it lacked")


def sound_message(index: int, sound: Sound) -> SoundMessage:
    """Environment sound ``index`` as the learner is sent it."""
    return SoundMessage(id=f"env-{index:03d}", index=index, sample_rate=sound.sample_rate,
                        samples=np.asarray(sound.wave, float).tolist())


def demonstration_message(taught: TaughtDemonstration, index: int) -> DemonstrationMessage:
    """A taught demonstration as the learner is sent it, the ``index``-th of the session."""
    return DemonstrationMessage.from_arrays(taught.id, index, taught.hand, taught.object_position,
                                            utterance=Utterance.from_sound(taught.sound))


def next_number(ids) -> int:
    """The number after the highest of the ids ``demo-<n>`` (0 for none): a later drawing's id is new."""
    numbers = [int(i[len("demo-"):]) for i in ids if i.startswith("demo-") and i[len("demo-"):].isdigit()]
    return max(numbers, default=-1) + 1


def _json_in(name: str) -> Callable[[Path], object]:
    """A reader of the JSON file ``name`` of a folder."""
    return lambda folder: json.loads((folder / name).read_bytes())


def whole_episode(record) -> bool:
    """Whether a kept episode holds every field of one (:data:`EPISODE_FIELDS`), its number, task and path as made."""
    if not (isinstance(record, dict) and EPISODE_FIELDS <= set(record)):
        return False
    number = record["episode"]
    return (isinstance(number, int) and not isinstance(number, bool) and number >= 0
            and isinstance(record["task"], int) and isinstance(record["path"], list)
            and all(isinstance(p, list) and len(p) == 2 for p in record["path"]))


def _count(value) -> int:
    """A count kept in a file: a non-negative int, or 0."""
    return value if isinstance(value, int) and not isinstance(value, bool) and value >= 0 else 0


def decode_base64(text: str | None, what: str) -> bytes:
    if not text:
        raise TeachingError(f"{what} is missing")
    try:
        return base64.b64decode(text, validate=True)
    except (binascii.Error, ValueError):
        raise TeachingError(f"{what} is a broken upload (not base64)") from None


# -- the web page -------------------------------------------------------------
#: What :func:`make_app` keeps in its application for :func:`_serve_page` and :func:`start_page` (and a test).
BROADCAST = web.AppKey("broadcast", object)
WORKER = web.AppKey("worker", ThreadPoolExecutor)
LIMITS = web.AppKey("limits", PageLimits)
REFUSALS = web.AppKey("refusals", RefusalLog)
CONNECTIONS = web.AppKey("connections", Connections)


def make_app(teacher: Teacher, token: str, port_of, finish: asyncio.Event, limits: PageLimits = PageLimits()):
    """The aiohttp application: the page, its API, the robot's path as server-sent events.

    ``port_of()`` is the port the page is served on (for the ``Host`` check).
    Serve it with :func:`start_page`, which applies the rest of ``limits``.
    """
    worker = ThreadPoolExecutor(max_workers=1, thread_name_prefix="bus")
    listeners: set[asyncio.Queue] = set()
    page = resources.files("imitlang.services").joinpath("web/teach.html").read_text()
    refusals = RefusalLog(limits.refusal_log_interval)
    connections = Connections(limits.max_anonymous, refusals)

    @web.middleware
    async def guard(request, handler):
        host = request.headers.get("Host", "")
        if host not in (f"127.0.0.1:{port_of()}", f"localhost:{port_of()}"):
            refusals.count("refused (403) a Host that is not the page's")
            return web.Response(status=403, text=f"refused: Host {host!r} is not this page's\n")
        given = request.query.get("token") or request.headers.get(TOKEN_HEADER, "")
        if not hmac.compare_digest(given.encode(), token.encode()):
            refusals.count("refused (403) a request without the token or with a wrong one")
            return web.Response(status=403, text="refused: this page needs the token that 'imitlang teach' "
                                                 "printed in its URL\n")
        connections.trust(request.protocol)
        response = await handler(request)
        response.headers["Referrer-Policy"] = "no-referrer"
        response.headers["Cache-Control"] = "no-store"
        return response

    async def on_bus(fn, *args, changes: bool = False):
        """``fn(*args)`` on the bus's thread, as JSON; when it ``changes`` the session, every page is told."""
        def run():
            answer = fn(*args)
            if changes:
                teacher.changed()
            return answer

        try:
            return web.json_response(await asyncio.get_running_loop().run_in_executor(worker, run))
        except Refusal as exc:
            return refused(exc)
        except (TeachingError, ProtocolError, ValueError) as exc:
            return web.json_response({"error": str(exc)}, status=400)
        except TimeoutError as exc:
            return web.json_response({"error": f"the learner or the robot did not answer: {exc}"}, status=503)

    async def body(request, model: type[PageRequest]) -> PageRequest:
        """The body as ``model``: its size, time, nesting and list lengths checked before each next step."""
        data = parse_json(await read_body(request, limits.body_timeout))
        if not isinstance(data, dict):
            raise Refusal("the request must be a JSON object", reason="refused (400) a body that is not a JSON object")
        check_lengths(model, data)
        try:
            return read_request(model, data)
        except TeachingError as exc:
            raise Refusal(str(exc), reason="refused (400) a field missing or of the wrong kind") from None

    def refused(exc: TeachingError):
        """The one-line answer to a request refused before the bus; a body-level refusal closes the connection."""
        if not isinstance(exc, Refusal):  # a word that cannot be read, say
            exc = Refusal(str(exc), reason="refused (400) input that cannot be taught")
        status, reason = exc.status, exc.reason
        refusals.count(reason)
        response = web.json_response({"error": str(exc)}, status=status)
        if status in (408, 413):  # the rest of the body is not read: the connection cannot serve another request
            response.force_close()
        return response

    async def index(request):
        return web.Response(text=page, content_type="text/html")

    async def table(request):
        return await on_bus(teacher.table)

    async def environment(request):
        try:
            asked = await body(request, EnvironmentRequest)
            own = [read_wav(decode_base64(w, f"word {i + 1}"), f"word {i + 1}") for i, w in enumerate(asked.sounds)]
        except TeachingError as exc:
            return refused(exc)
        return await on_bus(teacher.start, own, changes=True)

    async def demonstration(request):
        try:
            drawn = await body(request, DemonstrationRequest)
        except TeachingError as exc:
            return refused(exc)
        return await on_bus(teacher.demonstrate, drawn, changes=True)

    async def reproduce(request):
        try:
            asked = await body(request, ReproductionRequest)
        except TeachingError as exc:
            return refused(exc)
        return await on_bus(teacher.reproduce, asked, changes=True)

    async def state(request):
        return await on_bus(teacher.state)

    async def next_object(request):
        return await on_bus(teacher.placement)

    async def events(request):
        response = web.StreamResponse(headers={"Content-Type": "text/event-stream", "Cache-Control": "no-store"})
        await response.prepare(request)
        queue: asyncio.Queue = asyncio.Queue()
        listeners.add(queue)
        try:
            await response.write(b": connected\n\n")
            while not finish.is_set():
                try:
                    event = await asyncio.wait_for(queue.get(), 15.0)
                except asyncio.TimeoutError:
                    await response.write(b": keep-alive\n\n")
                    continue
                if event is None:  # the page's server shuts down
                    break
                await response.write(f"data: {json.dumps(event)}\n\n".encode())
        except (ConnectionResetError, asyncio.CancelledError):
            pass
        finally:
            listeners.discard(queue)
        return response

    async def archive(request):
        data = await asyncio.get_running_loop().run_in_executor(worker, teacher.session.archive)
        return web.Response(body=data, content_type="application/zip",
                            headers={"Content-Disposition": 'attachment; filename="imitlang-session.zip"'})

    async def end(request):
        try:
            await body(request, FinishRequest)
        except TeachingError as exc:
            return refused(exc)
        ended = teacher.finish()
        broadcast(ended)  # before the streams end: every page says where the files are
        finish.set()
        return web.json_response({"finished": True, **ended})

    app = web.Application(middlewares=[guard], client_max_size=MAX_REQUEST_BYTES)
    app.router.add_get("/", index)
    app.router.add_get("/api/table", table)
    app.router.add_get("/api/state", state)
    app.router.add_get("/api/next", next_object)
    app.router.add_post("/api/environment", environment)
    app.router.add_post("/api/demonstration", demonstration)
    app.router.add_post("/api/reproduce", reproduce)
    app.router.add_get("/api/events", events)
    app.router.add_get("/api/session.zip", archive)
    app.router.add_post("/api/finish", end)
    def broadcast(event: dict) -> None:
        for queue in list(listeners):
            queue.put_nowait(event)

    app[BROADCAST] = broadcast
    app[WORKER] = worker
    app[LIMITS], app[REFUSALS], app[CONNECTIONS] = limits, refusals, connections

    async def end_streams(app):
        """End the event streams at once on shutdown (aiohttp waits for their handlers)."""
        for queue in list(listeners):
            queue.put_nowait(None)

    async def write_refusals(app):
        refusals.close()

    app.on_shutdown.append(end_streams)
    app.on_cleanup.append(write_refusals)
    return app


async def start_page(app: web.Application, sock: socket.socket) -> web.AppRunner:
    """Serve ``app`` (from :func:`make_app`) on the listening ``sock``, under its :class:`PageLimits`.

    The header timeout is aiohttp's keep-alive timer, which runs from a
    connection's opening and from each answer, and closes a connection that
    has not sent a whole request by then; the lingering time bounds the
    rest of a body left unread; aiohttp's server log goes through the
    application's :class:`RefusalLog`; each connection is counted by its
    :class:`Connections`. Stop it with ``runner.cleanup()``.
    """
    limits = app[LIMITS]
    handler_args = {"access_log": None, "keepalive_timeout": limits.header_timeout,
                    "lingering_time": limits.linger_timeout, "logger": server_logger(app[REFUSALS])}
    runner = web.AppRunner(app, **handler_args)
    await runner.setup()
    try:
        await PageSite(runner, sock, app[CONNECTIONS], handler_args).start()
    except BaseException:
        await runner.cleanup()
        sock.close()
        raise
    return runner


def relay(teacher: Teacher, loop: asyncio.AbstractEventLoop, broadcast, finish: asyncio.Event) -> None:
    """The bus's robot states and episode outcomes, to every page listening (runs on its own thread).

    A state goes through :meth:`Teacher.robot_moved` (which stops a path
    that leaves the table), an outcome through :meth:`Teacher.robot_done`,
    after which the whole state is pushed (:meth:`Teacher.changed`).
    """
    bus = teacher.bus
    while not finish.is_set():
        item = bus.next(0.2)
        if item is None or item.payload is None:
            continue
        try:
            if item.key == bus.keys.robot_state:
                events = teacher.robot_moved(decode(RobotState, item.payload))
            elif item.key.startswith(bus.keys.episode("")):
                events = [teacher.robot_done(decode(EpisodeOutcome, item.payload))]
            else:
                continue
        except ProtocolError:
            continue
        for event in events:
            loop.call_soon_threadsafe(broadcast, event)
        if events[0]["type"] == "outcome":
            teacher.changed()


def _catch_up(teacher: Teacher) -> None:
    """:meth:`Teacher.catch_up`, then every page told; whatever goes wrong is one line, and the page stays up."""
    try:
        teacher.catch_up()
    except Exception as exc:  # noqa: BLE001 - the session goes on; each later request says what is wrong
        log(ROLE, f"resuming: catching the learner up failed ({type(exc).__name__}: {exc})")
    teacher.changed()


async def _serve_page(args, teacher: Teacher) -> None:
    finish = asyncio.Event()
    token = secrets.token_urlsafe(24)
    sock = page_socket(args.port)
    port = sock.getsockname()[1]
    app = make_app(teacher, token, lambda: port, finish)
    loop = asyncio.get_running_loop()
    loop.set_exception_handler(loop_errors(app[REFUSALS]))  # accept() out of files: a count, not a traceback each
    runner = await start_page(app, sock)
    url = f"http://127.0.0.1:{port}/?token={token}"
    print(f"[teacher] the teaching page: {url}", flush=True)
    if args.url_file:  # for a program that starts the page (mode 600: the token is a secret)
        write_private(args.url_file, url + "\n")
    for sig in (signal.SIGTERM, signal.SIGINT):
        loop.add_signal_handler(sig, finish.set)
    teacher.notify = lambda event: loop.call_soon_threadsafe(app[BROADCAST], event)
    if teacher.restored:  # on the bus's thread, before any request of a page
        app[WORKER].submit(_catch_up, teacher)
    threading.Thread(target=relay, args=(teacher, loop, app[BROADCAST], finish), daemon=True).start()
    try:
        await asyncio.wait_for(finish.wait(), args.lifetime)
    except asyncio.TimeoutError:
        log(ROLE, f"lifetime of {args.lifetime} s over; stopping")
    if teacher.finished is None:  # Ctrl-C or the lifetime, not the page's button: the pages are told as well
        app[BROADCAST](teacher.finish())
    await asyncio.sleep(0.2)  # the event streams write the end before they close
    await runner.cleanup()
    app[WORKER].shutdown(wait=True)


def serve(args) -> int:
    """Run the teacher role: the page, until the person finishes or the process is stopped."""
    scenario = load_scenario(args.scenario)
    learner_config(args.variant)  # an unknown variant is an error now, not at the first demonstration
    with Service(ROLE, args.run_id, args.connect, 30000, args.auth) as bus:
        bus.subscribe(bus.keys.robot_state)
        bus.subscribe(bus.keys.episode())
        teacher = Teacher(bus, scenario, args.variant, args.seed, deadline=args.grace + 30.0,
                          folder=Path(args.data_dir) if args.data_dir else None)
        teacher.restore()
        if args.session:  # the launcher merges the recording beside the session's data set, as <run-id>.rrd
            session = Path(args.session).resolve()
            teacher.files = {"session": str(session), "recording": str(session.parent / f"{args.run_id}.rrd")}
        bus.state = "waiting for the person"
        bus.announce()  # alive once its keys are declared
        log(ROLE, f"up, pid {bus.info.pid}, run {args.run_id}")
        asyncio.run(_serve_page(args, teacher))
        if args.session:
            Path(args.session).parent.mkdir(parents=True, exist_ok=True)
            Path(args.session).write_bytes(teacher.session.archive())
            log(ROLE, f"wrote the session's data set to {args.session}")
        teacher.stop("the person finished teaching")
    log(ROLE, "stopped")
    return 0
