"""The closed loop of a reproduction: one control step, one world step, and when an episode ends.

A reproduction alternates two steps until the episode ends:

* the policy's step, :meth:`imitlang.ilogmr.ILOGMR.step`: the robot's state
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

from .robot import SimulatedRobot
from .shapes import LapCounter, laps_traced

__all__ = ["EPISODE_LAPS", "CHECK_EVERY", "StopRule", "Episode", "Policy", "reproduce"]

#: An episode ends once the hand has gone this many times round the scene's shape.
EPISODE_LAPS = 2.0
#: The stop rule is checked every this many ticks.
CHECK_EVERY = 20


@dataclass(frozen=True)
class StopRule:
    """When the world ends an episode: the scene's shape traced ``laps`` times.

    Attributes
    ----------
    outline : array, shape (n_vertices, 2)
        The shape in absolute coordinates.
    center : array, shape (2,)
    scale : float
        The shape's radius (:func:`imitlang.shapes.shape_scale`).
    laps : float
    check_every : int
        Ticks between two checks.
    """

    outline: np.ndarray
    center: np.ndarray
    scale: float
    laps: float = EPISODE_LAPS
    check_every: int = CHECK_EVERY

    def ends(self, path: np.ndarray, ticks: int) -> bool:
        """Whether an episode whose hand went along ``path`` (shape (ticks + 1, 2)) is over."""
        return (ticks % self.check_every == 0
                and laps_traced(path, self.center, self.outline, self.scale) >= self.laps)

    def lap_counter(self) -> LapCounter:
        """The laps of one episode's growing path, counted as it grows (what :meth:`ends` measures)."""
        return LapCounter(self.center, self.outline, self.scale)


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
        self._laps = None if stop is None else stop.lap_counter()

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
                and self._laps.update(self.robot.path) >= self.stop.laps):
            self.ended_by = "laps"
        elif self.ticks >= self.n_ticks:
            self.ended_by = "ticks"
        return self.over

    @property
    def path(self) -> np.ndarray:
        """Every hand position so far, shape (ticks + 1, 2)."""
        return self.robot.path


class Policy(Protocol):
    """What steps a reproduction: :class:`imitlang.ilogmr.ILOGMR`."""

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
