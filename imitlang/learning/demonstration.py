"""A demonstration as the learner sees it: a hand trajectory in its context.

The learner is never told which task a demonstration is of. It gets the hand
path, the object's position and the static speech vector of what was heard
during the demonstration (paper II-A, III-A). From these it derives the
samples of section II: velocity, policy outputs, task spaces and context.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from .framing import Framing, task_space
from .policy import hand_velocity, policy_outputs

__all__ = ["Demonstration", "context_vector", "SPEECH_DIMS", "CONTEXT_CHANNELS"]

#: Where the speech vector sits in a context (see :func:`context_vector`).
SPEECH_DIMS = slice(4, None)

#: The channels of a context: what is perceived as one thing (see :func:`context_vector`).
CONTEXT_CHANNELS = {"hand": slice(0, 2), "object": slice(2, 4), "speech": SPEECH_DIMS}


def context_vector(hand_start: np.ndarray, object_position: np.ndarray, speech: np.ndarray) -> np.ndarray:
    """The context of a demonstration or of a reproduction scene.

    It is what the learner perceives when a task starts: where its hand is,
    where the object is and what it hears (paper II-D, III-A).

    Returns
    -------
    context : array, shape (4 + n_speech,)
        ``hand_x, hand_y, object_x, object_y, speech_1 .. speech_k``.
    """
    return np.concatenate([np.ravel(hand_start), np.ravel(object_position), np.ravel(speech)]).astype(float)


@dataclass(frozen=True)
class Demonstration:
    """One unlabeled demonstration.

    Parameters
    ----------
    positions : array, shape (n_samples + 1, 2)
        Every absolute hand position, in time order, as captured.
    object_position : array, shape (2,)
    speech : array, shape (n_speech,)
        Static speech vector of the sound heard during the demonstration.
    id : str
        A name for logs; never used for learning.

    Attributes
    ----------
    hand : array, shape (n_samples, 2)
        Hand positions of the samples: every position but the last, which has
        no next displacement.
    velocity : array, shape (n_samples, 2)
    outputs : array, shape (n_samples, 3)
        Policy outputs (:func:`imitlang.learning.policy.policy_outputs`).
    """

    positions: np.ndarray
    object_position: np.ndarray
    speech: np.ndarray
    id: str = ""
    hand: np.ndarray = field(init=False, repr=False)
    velocity: np.ndarray = field(init=False, repr=False)
    outputs: np.ndarray = field(init=False, repr=False)
    _trees: dict = field(init=False, repr=False, compare=False, default_factory=dict)

    def __post_init__(self) -> None:
        positions = np.asarray(self.positions, dtype=float)
        obj = np.asarray(self.object_position, dtype=float)
        speech = np.asarray(self.speech, dtype=float)
        if positions.ndim != 2 or positions.shape[1] != 2 or len(positions) < 3:
            raise ValueError(
                f"demonstration {self.id!r}: positions must have shape (n >= 3, 2), got {positions.shape}")
        if obj.shape != (2,):
            raise ValueError(f"demonstration {self.id!r}: object_position must have shape (2,), got {obj.shape}")
        if speech.ndim != 1 or len(speech) == 0:
            raise ValueError(f"demonstration {self.id!r}: speech must have shape (n_speech,), got {speech.shape}")
        for name, arr in (("positions", positions), ("object_position", obj), ("speech", speech)):
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"demonstration {self.id!r}: {name} contains NaN or infinity")
        object.__setattr__(self, "positions", positions)
        object.__setattr__(self, "hand", positions[:-1])
        object.__setattr__(self, "object_position", obj)
        object.__setattr__(self, "speech", speech)
        object.__setattr__(self, "velocity", hand_velocity(positions)[:-1])
        object.__setattr__(self, "outputs", policy_outputs(positions))

    @property
    def n_samples(self) -> int:
        return len(self.hand)

    @property
    def context(self) -> np.ndarray:
        """Context when the demonstration started, shape (4 + n_speech,)."""
        return context_vector(self.hand[0], self.object_position, self.speech)

    def task_space(self, framing: Framing, velocity_weight: float) -> np.ndarray:
        """Samples in the task space of ``framing``, shape (n_samples, n_dims)."""
        return task_space(framing, self.hand, self.velocity, self.object_position, velocity_weight)

    def task_space_tree(self, framing: Framing, velocity_weight: float):
        """A KD-tree (:class:`scipy.spatial.cKDTree`) of :meth:`task_space`, built once per framing and
        weight: every regrouping after an arrival asks the demonstrations held for their nearest samples again."""
        key = (framing.name, float(velocity_weight))
        if key not in self._trees:
            self._trees[key] = cKDTree(self.task_space(framing, velocity_weight))
        return self._trees[key]
