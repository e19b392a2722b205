"""The robot process: owns the hand and the object, integrates the commands.

Queryables: ``robot/setup/*`` (:class:`EpisodeSetup`, acknowledged at once;
the episode then runs on the main thread), ``episode/*`` (the outcome of a
finished episode, for a demonstrator that missed the publication) and
``status/robot``. Per tick it publishes :class:`RobotState` on
``robot/state``, waits for the :class:`RobotCommand` of that tick on
``robot/command`` (publishing the state again every ``--resend`` seconds:
a put made while the router is down is lost) and takes the world's step
(:meth:`imitlang.world.control.Episode.advance`); it publishes
:class:`EpisodeOutcome` on ``episode/<episode>`` when the episode is over.

An episode is identified by (episode, attempt): a setup of the episode it
is running with a higher attempt (the demonstrator redoes an episode a fault
interrupted) aborts the current one and starts again; a setup it has seen
already is acknowledged and changes nothing, except that the running
episode's own setup sent again with fewer ticks ends it once it has made
that many (the teacher stops a reproduction whose path left the table:
ended by "aborted", "stopped" in the outcome's detail, and nothing is
redone). With no command it waits while
the learner is up or within its grace period (a restarting learner, a
router outage), and ends the episode as an error when the learner has been
gone longer, or after ``--give-up`` seconds.
"""

from __future__ import annotations

import threading
import time
from collections import deque

import numpy as np

from imitlang.io.protocol import EpisodeOutcome, EpisodeSetup, RobotCommand, RobotState, encode
from imitlang.io.recording import Recorder
from imitlang.io.recording import warm_up as warm_up_recording
from imitlang.world.control import Episode
from imitlang.world.control import warm_up as warm_up_stop_rule
from imitlang.world.simulated_robot import SimulatedRobot

from .bus import Service
from .endpoint import Endpoint, Handlers, Item, Peers, log

ROLE = "robot"


class RobotService:
    """State of the robot role between messages."""

    def __init__(self, bus: Endpoint, recorder: Recorder, resend: float, give_up: float, grace: float) -> None:
        self.bus = bus
        self.recorder = recorder
        self.resend = resend
        self.give_up = give_up
        self.peers = Peers(grace)
        self.pending: deque[EpisodeSetup] = deque()
        self.seen: set[tuple[int, int]] = set()
        self.outcomes: dict[int, EpisodeOutcome] = {}
        self.commands: dict[tuple[int, int, int], RobotCommand] = {}
        self.step = 0
        self.running: tuple[int, int] | None = None
        self.budget = 0  # the ticks the running episode may make: its setup's, or fewer when sent again so
        self.stopped = False
        bus.status_extra = lambda: dict(episode=None if self.running is None else self.running[0])
        #: The handler of each key the robot serves (``robot/setup/*``, and ``robot/command``).
        self.handlers: Handlers = {bus.keys.robot_command: self.on_command, bus.keys.robot_setup(): self.on_setup}

    def handle(self, item: Item) -> None:
        """Liveliness news and ``control`` as every role, then the item's handler (:attr:`handlers`)."""
        stop = self.bus.lifecycle(item, self.peers)
        if stop is not None:
            self.stopped = self.stopped or stop
        else:
            self.bus.dispatch(item, self.handlers)

    def on_command(self, item: Item) -> None:
        command = self.bus.parse(RobotCommand, item)
        if command is not None:
            self.commands[(command.episode, command.attempt, command.tick)] = command

    def on_setup(self, item: Item) -> None:
        """Acknowledge an episode's setup and queue it, once per (episode, attempt)."""
        setup = self.bus.parse(EpisodeSetup, item)
        if setup is None:
            return
        self.bus.ack(item, str(setup.episode))
        if (setup.episode, setup.attempt) in self.seen:  # a resend; with fewer ticks, of the running one: a stop
            if (setup.episode, setup.attempt) == self.running:
                self.budget = min(self.budget, setup.n_ticks)
            return
        self.seen.add((setup.episode, setup.attempt))
        self.pending.append(setup)

    def outcome_of(self, key: str) -> EpisodeOutcome | None:
        """The outcome of the finished episode ``episode/<n>`` names; None if there is none."""
        episode = self.bus.keys.last(key)
        return self.outcomes.get(int(episode)) if episode.isdigit() else None

    def serve_outcome(self, query) -> None:
        """Direct answer of ``episode/<n>`` from the finished episodes (a Zenoh query)."""
        outcome = self.outcome_of(str(query.key_expr))
        if outcome is not None:
            query.reply(query.key_expr, encode(outcome))

    def run_next(self) -> EpisodeOutcome | None:
        """Run the first pending episode and publish its outcome; None when a later attempt supersedes it."""
        setup = self.pending.popleft()
        if self.superseded(setup):
            return None
        outcome = self.run_episode(setup)
        self.bus.put(self.bus.keys.episode(outcome.episode), outcome)
        return outcome

    def superseded(self, setup: EpisodeSetup) -> bool:
        return any(p.episode == setup.episode and p.attempt > setup.attempt for p in self.pending)

    def _command(self, setup: EpisodeSetup, tick: int, state: RobotState) -> tuple[RobotCommand | None, str]:
        """Wait for the command of a tick, handling other input meanwhile; (None, why) when there is none."""
        key = (setup.episode, setup.attempt, tick)
        start = last_sent = time.monotonic()
        while tick < self.budget and key not in self.commands:
            now = time.monotonic()
            if self.stopped:
                return None, "stopped"
            if self.superseded(setup):
                return None, "aborted: the episode is redone"
            if self.peers.gone("learner"):
                return None, f"the learner has been gone for {self.peers.grace:g} s"
            if now - start > self.give_up:
                return None, f"no command for tick {tick} within {self.give_up:g} s"
            if now - last_sent > self.resend:
                self.bus.put(self.bus.keys.robot_state, state)
                last_sent = now
            self.bus.handle_next(self.handle, 0.05)
        if tick >= self.budget:
            return None, f"aborted: stopped after {tick} ticks, its setup came again with {self.budget}"
        return self.commands.pop(key), ""

    def run_episode(self, setup: EpisodeSetup) -> EpisodeOutcome:
        """Closed loop until the episode is over, or no command comes.

        Each tick is recorded once the next state is sent, while the learner works on its command.
        """
        self.running = (setup.episode, setup.attempt)
        self.budget = setup.n_ticks
        self.bus.state = f"episode {setup.episode}"
        episode = Episode(SimulatedRobot(np.array(setup.hand_start), np.array(setup.object_position)),
                          setup.n_ticks, setup.stop_rule())
        first_step = self.step
        ended_by, detail = None, ""
        while not episode.over:
            tick = episode.ticks
            hand, velocity, _ = episode.state()
            state = RobotState(episode=setup.episode, attempt=setup.attempt, tick=tick, step=self.step,
                               hand=hand.tolist(), velocity=velocity.tolist(), object_position=setup.object_position)
            self.bus.put(self.bus.keys.robot_state, state)
            if tick > 0:
                self._record_tick(setup, episode, tick - 1, first_step)
            command, detail = self._command(setup, tick, state)
            if command is None:
                ended_by = "aborted" if detail.startswith("aborted") else "error"
                log(ROLE, f"episode {setup.episode} (attempt {setup.attempt}): {detail}")
                break
            episode.advance(np.array(command.displacement))
            self.step += 1
        path = episode.path
        if episode.over:
            self._record_tick(setup, episode, episode.ticks - 1, first_step)
        self.recorder.episode_end(setup.episode, len(path) - 1, self.step, path)
        self.step += 1  # a gap between episodes on the reproduction timeline
        self.commands = {k: v for k, v in self.commands.items() if k[:2] != self.running}
        outcome = EpisodeOutcome(episode=setup.episode, attempt=setup.attempt, ticks=len(path) - 1,
                                 path=path.tolist(), ended_by=ended_by or episode.ended_by, detail=detail)
        self.outcomes[setup.episode] = outcome
        self.running = None
        self.bus.state = "idle"
        return outcome

    def _record_tick(self, setup: EpisodeSetup, episode: Episode, tick: int, first_step: int) -> None:
        """Record the robot after ``tick`` of the running episode, whose first tick was ``first_step``."""
        self.recorder.robot_tick(setup.episode, tick, first_step + tick, episode.path[:tick + 2],
                                 setup.object_position)


def warm_up() -> None:
    """Load what the robot's first episode would otherwise wait for, while it waits for it: the stop rule's
    compiled code and the recording's archetypes."""
    warm_up_stop_rule()
    warm_up_recording()


def serve(args) -> int:
    """Run the robot role until stopped; returns the exit code."""
    recorder = Recorder(args.run_id, args.record, viewer=args.viewer)
    deadline = time.monotonic() + args.lifetime
    with Service(ROLE, args.run_id, args.connect, -1, args.auth) as bus:
        service = RobotService(bus, recorder, args.resend, args.give_up, args.grace)
        k = bus.keys
        bus.queryable(k.robot_setup())
        bus.queryable(k.episode(), direct=service.serve_outcome)
        bus.subscribe(k.robot_command)
        bus.subscribe(k.control)
        bus.watch(k.alive("demonstrator"))
        bus.watch(k.alive("learner"))
        bus.state = "idle"
        bus.announce()  # alive once its keys are declared
        threading.Thread(target=warm_up, name="warm-up", daemon=True).start()  # once up: it waits for episodes
        log(ROLE, f"up, pid {bus.info.pid}, run {args.run_id}")
        while not service.stopped and time.monotonic() < deadline:
            if service.peers.all_gone(("demonstrator", "teacher")):
                log(ROLE, f"the demonstrator has been gone for {args.grace:g} s; stopping")
                break
            if service.pending:
                service.run_next()
                continue
            bus.handle_next(service.handle, 0.5)
    recorder.close()
    log(ROLE, "stopped")
    return 0
