"""The closed loop of a reproduction: one control step, one world step, and when an episode ends.

A reproduction alternates two steps until the episode ends:

* the policy's step, :meth:`imitlang.learning.ilogmr.ILOGMR.step`: the robot's state
  (hand, velocity, object) in, a motor command (a displacement) out;
* the world's step, :meth:`Episode.advance`: the robot applies the command,
  and the stop rule says whether the episode is over.

:func:`reproduce` runs them in one process (``imitlang evaluate``). Over the
bus, the learner service calls the policy's step for each robot state it
receives and the robot service calls :meth:`Episode.advance` for each
command, so both runs make the same ticks and end at the same one.

The stop rule belongs to the world, not to the learner: it knows the shape
the scene was set for (:class:`StopRule`), which the learner never sees.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Protocol

import numpy as np

from .shapes import LapCounter, OutlineTracker
from .simulated_robot import SimulatedRobot

__all__ = ["EPISODE_LAPS", "STROKE_START", "STROKE_END", "CHECK_EVERY", "StopRule", "Episode", "Policy", "reproduce",
           "warm_up"]

#: An episode ends once the hand has gone this many times round the scene's shape (a cyclic shape) ...
EPISODE_LAPS = 2.0
#: ... or, having joined an open stroke within its first STROKE_START, has come this far along it.
STROKE_END = 0.95
STROKE_START = 0.25
#: The stop rule is checked every this many ticks.
CHECK_EVERY = 20


@dataclass(frozen=True)
class StopRule:
    """When the world ends an episode: the scene's shape traced ``laps`` times, or an open stroke to its end.

    How far the hand has gone is measured as the shape asks
    (:func:`imitlang.world.shapes.trace_measure`): laps round the centre
    (``"winding"``), laps along the outline (``"progress"``), or the place
    along an open stroke (``"stroke"``: over once past :data:`STROKE_END`).

    Attributes
    ----------
    outline : array, shape (n_vertices, 2)
        The shape (or open stroke) in absolute coordinates, in tracing order.
    center : array, shape (2,)
    scale : float
        The shape's radius (:func:`imitlang.world.shapes.shape_scale`).
    laps : float
    check_every : int
        Ticks between two checks.
    measure : {"winding", "progress", "stroke"}
    """

    outline: np.ndarray
    center: np.ndarray
    scale: float
    laps: float = EPISODE_LAPS
    check_every: int = CHECK_EVERY
    measure: str = "winding"

    def tracker(self) -> LapCounter | OutlineTracker:
        """What follows one episode's growing path for :meth:`done`."""
        if self.measure == "winding":
            return LapCounter(self.center, self.outline, self.scale)
        return OutlineTracker(self.outline, self.scale, closed=self.measure != "stroke")

    def done(self, tracker: LapCounter | OutlineTracker, path: np.ndarray) -> bool:
        """Whether the shape has been traced, ``tracker`` (:meth:`tracker`) taking in the path's new points."""
        if self.measure == "winding":
            return tracker.update(path) >= self.laps
        tracker.update(path)
        if self.measure == "progress":
            return abs(tracker.laps) >= self.laps
        return tracker.reach_along(STROKE_START) >= STROKE_END

    def ends(self, path: np.ndarray, ticks: int) -> bool:
        """Whether an episode whose hand went along ``path`` (shape (ticks + 1, 2)) is over."""
        return ticks % self.check_every == 0 and self.done(self.tracker(), path)


class Episode:
    """The world's side of one reproduction: the robot, a tick budget and the stop rule.

    Parameters
    ----------
    robot : SimulatedRobot
    n_ticks : int
        Most control ticks.
    stop : StopRule, optional
        None: the episode lasts ``n_ticks``.

    Attributes
    ----------
    ticks : int
        Commands applied so far.
    ended_by : {None, "laps", "ticks"}
        Why the episode is over; None while it goes on.
    """

    def __init__(self, robot: SimulatedRobot, n_ticks: int, stop: StopRule | None = None) -> None:
        if n_ticks < 1:
            raise ValueError(f"an episode needs at least one tick, got {n_ticks}")
        self.robot = robot
        self.n_ticks = int(n_ticks)
        self.stop = stop
        self.ticks = 0
        self.ended_by: str | None = None
        self._tracker = None if stop is None else stop.tracker()

    @property
    def over(self) -> bool:
        return self.ended_by is not None

    def state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """What the policy steps from: hand, velocity and object position, each shape (2,)."""
        return self.robot.hand.copy(), self.robot.velocity, self.robot.object_position.copy()

    def advance(self, displacement) -> bool:
        """Apply one command; returns True once the episode is over.

        Raises
        ------
        RuntimeError
            For a command after the episode ended.
        """
        if self.over:
            raise RuntimeError(f"the episode ended by {self.ended_by} after {self.ticks} ticks")
        self.robot.apply(displacement)
        self.ticks += 1
        if (self.stop is not None and self.ticks % self.stop.check_every == 0
                and self.stop.done(self._tracker, self.robot.path)):
            self.ended_by = "laps"
        elif self.ticks >= self.n_ticks:
            self.ended_by = "ticks"
        return self.over

    @property
    def path(self) -> np.ndarray:
        """Every hand position so far, shape (ticks + 1, 2)."""
        return self.robot.path


class Policy(Protocol):
    """What steps a reproduction: :class:`imitlang.learning.ilogmr.ILOGMR`."""

    def step(self, hand: np.ndarray, velocity: np.ndarray, object_position: np.ndarray): ...


def reproduce(policy: Policy, episode: Episode, on_tick: Callable | None = None) -> np.ndarray:
    """Closed-loop reproduction in one process: the policy's step, then the world's, until the end.

    Parameters
    ----------
    policy : Policy
    episode : Episode
    on_tick : callable, optional
        ``on_tick(tick, hand_before, prediction)`` after each command.

    Returns
    -------
    path : array, shape (ticks + 1, 2)
    """
    while not episode.over:
        tick = episode.ticks
        hand, velocity, object_position = episode.state()
        prediction = policy.step(hand, velocity, object_position)
        episode.advance(prediction.displacement)
        if on_tick is not None:
            on_tick(tick, hand, prediction)
    return episode.path


def warm_up() -> None:
    """Compile, or load from numba's cache, what the stop rule runs: a rule checked once on a tiny path.

    The distance of a path to its shape's outline
    (:func:`imitlang.world.shapes.distance_to_outline`) is compiled, and numba
    imported, on its first call, which would otherwise be at the first check
    of the first episode. A process that will run episodes calls this on a
    thread while it waits.
    """
    square = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]])
    rule = StopRule(square, np.zeros(2), 1.0)
    rule.done(rule.tracker(), square)
