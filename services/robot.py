"""The robot process: owns the hand and the object, integrates the commands.

Queryables: ``robot/setup/*`` (:class:`EpisodeSetup`, acknowledged at once;
the episode then runs on the main thread), ``episode/*`` (the outcome of a
finished episode, for a demonstrator that missed the publication) and
``status/robot``. Per tick it publishes :class:`RobotState` on
``robot/state``, waits for the :class:`RobotCommand` of that tick on
``robot/command`` (asking again every ``--resend`` seconds) and takes the
world's step (:meth:`imitlang.control.Episode.advance`); it publishes
:class:`EpisodeOutcome` on ``episode/<episode>`` when the episode is over.
"""

from __future__ import annotations

import time
from collections import deque

import numpy as np

from imitlang.control import Episode, StopRule
from imitlang.protocol import EpisodeOutcome, EpisodeSetup, RobotCommand, RobotState, encode
from imitlang.recording import Recorder
from imitlang.robot import SimulatedRobot

from .bus import Item, Service, log

ROLE = "robot"


class RobotService:
    """State of the robot role between messages."""

    def __init__(self, bus: Service, recorder: Recorder, resend: float, give_up: float) -> None:
        self.bus = bus
        self.recorder = recorder
        self.resend = resend
        self.give_up = give_up
        self.pending: deque[EpisodeSetup] = deque()
        self.outcomes: dict[int, EpisodeOutcome] = {}
        self.commands: dict[tuple[int, int], RobotCommand] = {}
        self.step = 0
        self.episode: int | None = None
        self.stopped = False
        bus.status_extra = lambda: dict(episode=self.episode)

    def handle(self, item: Item) -> None:
        keys = self.bus.keys
        stop = self.bus.lifecycle(item)
        if stop is not None:
            self.stopped = self.stopped or stop
        elif item.key == keys.robot_command:
            command = self.bus.parse(RobotCommand, item)
            if command is not None:
                self.commands[(command.episode, command.tick)] = command
        elif item.key.startswith(keys.robot_setup("")):
            setup = self.bus.parse(EpisodeSetup, item)
            if setup is not None:
                self.pending.append(setup)
                self.bus.ack(item, str(setup.episode))
        elif item.query is not None:
            self.bus.reject(item, f"no handler for {item.key}")

    def serve_outcome(self, query) -> None:
        """Direct answer of ``episode/<n>`` from the finished episodes."""
        episode = self.bus.keys.last(str(query.key_expr))
        outcome = self.outcomes.get(int(episode)) if episode.isdigit() else None
        if outcome is not None:
            query.reply(query.key_expr, encode(outcome))

    def _command(self, episode: int, tick: int) -> RobotCommand | None:
        """Wait for the command of a tick, handling other input meanwhile."""
        start = last_sent = time.monotonic()
        while (episode, tick) not in self.commands:
            now = time.monotonic()
            if now - start > self.give_up or self.stopped:
                return None
            if now - last_sent > self.resend:
                self.bus.put(self.bus.keys.robot_state, self._state)
                last_sent = now
            item = self.bus.next(0.05)
            if item is not None:
                self.handle(item)
        return self.commands.pop((episode, tick))

    def run_episode(self, setup: EpisodeSetup) -> EpisodeOutcome:
        """Closed loop until the episode is over, or no command comes."""
        self.episode = setup.episode
        self.bus.state = f"episode {setup.episode}"
        stop = None if setup.stop is None else StopRule(
            np.array(setup.stop.outline), np.array(setup.stop.center), setup.stop.scale, setup.stop.laps,
            setup.check_every, setup.stop.measure)
        episode = Episode(SimulatedRobot(np.array(setup.hand_start), np.array(setup.object_position)),
                          setup.n_ticks, stop)
        failed, detail = False, ""
        while not episode.over:
            tick = episode.ticks
            hand, velocity, _ = episode.state()
            self._state = RobotState(episode=setup.episode, tick=tick, step=self.step, hand=hand.tolist(),
                                     velocity=velocity.tolist(), object_position=setup.object_position)
            self.bus.put(self.bus.keys.robot_state, self._state)
            command = self._command(setup.episode, tick)
            if command is None:
                failed = True
                detail = "stopped" if self.stopped else f"no command for tick {tick} within {self.give_up} s"
                log(ROLE, detail)
                break
            episode.advance(np.array(command.displacement))
            self.recorder.robot_tick(setup.episode, tick, self.step, episode.path, setup.object_position)
            self.step += 1
        path = episode.path
        self.recorder.episode_end(setup.episode, len(path) - 1, self.step, path)
        self.step += 1  # a gap between episodes on the reproduction timeline
        self.commands = {k: v for k, v in self.commands.items() if k[0] != setup.episode}
        outcome = EpisodeOutcome(episode=setup.episode, ticks=len(path) - 1, path=path.tolist(),
                                 ended_by="error" if failed else episode.ended_by, detail=detail)
        self.outcomes[setup.episode] = outcome
        self.episode = None
        self.bus.state = "idle"
        return outcome


def serve(args) -> int:
    """Run the robot role until stopped; returns the exit code."""
    recorder = Recorder(args.run_id, args.record)
    deadline = time.monotonic() + args.lifetime
    with Service(ROLE, args.run_id, args.connect) as bus:
        service = RobotService(bus, recorder, args.resend, args.give_up)
        k = bus.keys
        bus.queryable(k.robot_setup())
        bus.queryable(k.episode(), direct=service.serve_outcome)
        bus.subscribe(k.robot_command)
        bus.subscribe(k.control)
        bus.watch(k.alive("demonstrator"))
        bus.state = "idle"
        log(ROLE, f"up, pid {bus.info.pid}, run {args.run_id}")
        while not service.stopped and time.monotonic() < deadline:
            if service.pending:
                outcome = service.run_episode(service.pending.popleft())
                bus.put(k.episode(outcome.episode), outcome)
                continue
            bus.handle_next(service.handle, 0.5)
    recorder.close()
    log(ROLE, "stopped")
    return 0
