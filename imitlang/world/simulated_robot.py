"""The simulated robot: it owns the hand and the object and integrates commands.

The learner's low-level controller is assumed (paper III-A): a motor command
is a displacement of the hand on the table, applied as is.
"""

from __future__ import annotations

import numpy as np

from imitlang.learning.policy import VELOCITY_WINDOW, causal_velocity

__all__ = ["SimulatedRobot"]

#: Rows of hand positions a robot holds before it first grows its path.
_FIRST_CAPACITY = 512


class SimulatedRobot:
    """A hand on a 2D table next to an object.

    Parameters
    ----------
    hand_start : array, shape (2,)
    object_position : array, shape (2,)
    max_step : float
        Commands longer than this are clipped (a safety limit of the arm).
    """

    def __init__(self, hand_start, object_position, max_step: float = 0.2) -> None:
        self.object_position = np.asarray(object_position, dtype=float).copy()
        self.max_step = max_step
        self._positions = np.empty((_FIRST_CAPACITY, 2))  # the path so far in its first rows, grown by doubling
        self._positions[0] = np.asarray(hand_start, dtype=float)
        self._n = 1

    @property
    def hand(self) -> np.ndarray:
        """Current hand position, shape (2,)."""
        return self._positions[self._n - 1]

    @property
    def velocity(self) -> np.ndarray:
        """Mean of the last few displacements, as in the demonstrations, shape (2,)."""
        return causal_velocity(self._positions[max(self._n - VELOCITY_WINDOW - 1, 0):self._n])

    @property
    def path(self) -> np.ndarray:
        """Every hand position so far, shape (n_ticks + 1, 2)."""
        return self._positions[:self._n].copy()

    def apply(self, displacement) -> np.ndarray:
        """Move the hand by a command; returns the new hand position.

        Raises
        ------
        ValueError
            For a command that is not two finite numbers.
        """
        d = np.asarray(displacement, dtype=float)
        if d.shape != (2,) or not np.all(np.isfinite(d)):
            raise ValueError(f"a command is a finite displacement of shape (2,), got {displacement!r}")
        norm = np.hypot(*d)
        if norm > self.max_step:
            d = d * (self.max_step / norm)
        if self._n == len(self._positions):
            self._positions = np.concatenate([self._positions, np.empty_like(self._positions)])
        self._positions[self._n] = self.hand + d
        self._n += 1
        return self.hand
