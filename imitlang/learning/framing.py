"""Framings: the reference frames in which a task's policy may be defined.

Paper, section III-A: framing 1 is the hand in the absolute frame, framing 2
the hand relative to the object, framing 3 both. A framing is data: a name
and the origins the hand position is measured from. A new framing is a new
entry of :data:`FRAMINGS` (or of the tuple passed to the learner), not code.

The task space of a framing (paper, section I: ``s_i = f_i(s)``) is, for each
sample, the hand position relative to each origin followed by the hand
velocity scaled by a weight.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Framing", "FRAMINGS", "framings_by_name", "task_space"]

ORIGINS = ("absolute", "object")


@dataclass(frozen=True)
class Framing:
    """A reference frame for the hand.

    Attributes
    ----------
    name : str
        Short name, e.g. ``"absolute"``.
    origins : tuple of str
        Each entry is ``"absolute"`` (the table's origin) or ``"object"``
        (the object's position); the hand position is measured from each.
    """

    name: str
    origins: tuple[str, ...]

    def __post_init__(self) -> None:
        unknown = [o for o in self.origins if o not in ORIGINS]
        if unknown or not self.origins:
            raise ValueError(f"framing {self.name!r}: origins must be a non-empty subset of {ORIGINS}, "
                             f"got {self.origins}")

    def hand_positions(self, hand: np.ndarray, object_position: np.ndarray) -> np.ndarray:
        """Hand positions seen in this framing.

        Parameters
        ----------
        hand : array, shape (n_samples, 2)
            Absolute hand positions.
        object_position : array, shape (2,)

        Returns
        -------
        positions : array, shape (n_samples, 2 * len(origins))
        """
        parts = [hand if o == "absolute" else hand - object_position for o in self.origins]
        return np.concatenate(parts, axis=1)


#: The paper's three framings, numbered as in section III-A.
FRAMINGS: tuple[Framing, ...] = (
    Framing("absolute", ("absolute",)),
    Framing("object", ("object",)),
    Framing("both", ("absolute", "object")),
)


def framings_by_name(names) -> tuple[Framing, ...]:
    """Look up framings of :data:`FRAMINGS` by name, keeping the given order."""
    table = {f.name: f for f in FRAMINGS}
    missing = [n for n in names if n not in table]
    if missing:
        raise ValueError(f"unknown framings {missing}; known: {sorted(table)}")
    return tuple(table[n] for n in names)


def task_space(
    framing: Framing,
    hand: np.ndarray,
    velocity: np.ndarray,
    object_position: np.ndarray,
    velocity_weight: float,
) -> np.ndarray:
    """Samples of a demonstration in the task space of a framing.

    Parameters
    ----------
    framing : Framing
    hand : array, shape (n_samples, 2)
    velocity : array, shape (n_samples, 2)
    object_position : array, shape (2,)
    velocity_weight : float
        Scale of the velocity dimensions relative to positions (0 drops
        their influence on nearest-neighbour distances).

    Returns
    -------
    x : array, shape (n_samples, 2 * len(framing.origins) + 2)
    """
    return np.concatenate(
        [framing.hand_positions(hand, object_position), velocity_weight * velocity], axis=1
    )
