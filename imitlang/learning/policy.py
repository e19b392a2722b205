"""Policy outputs and hand velocity of a demonstrated trajectory (paper III-A).

The output at each sample is the desired direction of the hand, encoded as
``(cos, sin)`` of the displacement angle so that linear regression never
meets the wrap-around at ``-pi = pi``, and the step amplitude. Raw mouse
data is jittery (pixel grid, tremor), so the displacement is averaged over
the 7 samples nearest in time before its angle and length are taken.
"""

from __future__ import annotations

import numpy as np

__all__ = ["SMOOTHING_WINDOW", "VELOCITY_WINDOW", "policy_outputs", "hand_velocity", "causal_velocity"]

#: Samples nearest in time over which a displacement is averaged (III-A).
SMOOTHING_WINDOW = 7
#: Past displacements averaged into the hand velocity (an input, not an output).
VELOCITY_WINDOW = 3


def _moving_average(values: np.ndarray, window: int) -> np.ndarray:
    """Centred moving average over the ``window`` samples nearest in time.

    At a trajectory's ends the window is cut, not shifted: the first and last
    samples average ``window // 2 + 1`` values (4 of 7), the next ones 5 and
    6. ``values`` has shape (n_samples, n_dims)."""
    n = len(values)
    half = window // 2
    cum = np.vstack([np.zeros((1, values.shape[1])), np.cumsum(values, axis=0)])
    lo = np.clip(np.arange(n) - half, 0, n)
    hi = np.clip(np.arange(n) + half + 1, 0, n)
    return (cum[hi] - cum[lo]) / (hi - lo)[:, None]


def policy_outputs(hand: np.ndarray, window: int = SMOOTHING_WINDOW) -> np.ndarray:
    """Desired direction and amplitude at each sample but the last.

    Parameters
    ----------
    hand : array, shape (n_samples, 2)
        Hand positions in time order.
    window : int
        Number of displacements, nearest in time, averaged.

    Returns
    -------
    outputs : array, shape (n_samples - 1, 3)
        Columns ``cos``, ``sin`` of the direction and ``amplitude``.
    """
    if len(hand) < 2:
        raise ValueError("a trajectory needs at least 2 samples to have a displacement")
    displacement = _moving_average(np.diff(hand, axis=0), window)
    amplitude = np.linalg.norm(displacement, axis=1)
    direction = displacement / np.maximum(amplitude, 1e-12)[:, None]
    return np.column_stack([direction, amplitude])


def hand_velocity(hand: np.ndarray, window: int = VELOCITY_WINDOW) -> np.ndarray:
    """Hand velocity at each sample: the mean of the last ``window`` displacements.

    Causal, so that a robot computes the same quantity from its own past.

    Parameters
    ----------
    hand : array, shape (n_samples, 2)

    Returns
    -------
    velocity : array, shape (n_samples, 2)
        Zero at the first sample.
    """
    d = np.vstack([np.zeros((1, 2)), np.diff(hand, axis=0)])
    cum = np.vstack([np.zeros((1, 2)), np.cumsum(d, axis=0)])
    n = len(hand)
    idx = np.arange(n)
    lo = np.clip(idx - window + 1, 1, None)
    count = np.maximum(idx - lo + 1, 1)
    v = (cum[idx + 1] - cum[lo]) / count[:, None]
    v[0] = 0.0
    return v


def causal_velocity(recent_hand: np.ndarray, window: int = VELOCITY_WINDOW) -> np.ndarray:
    """Velocity at the last of a few recent hand positions, as :func:`hand_velocity`.

    Parameters
    ----------
    recent_hand : array, shape (n_recent, 2)

    Returns
    -------
    velocity : array, shape (2,)
        ``(p[-1] - p[-1 - c]) / c`` with ``c = min(window, n_recent - 1)``; zero for one position.
    """
    recent_hand = np.asarray(recent_hand, dtype=float)
    c = min(window, len(recent_hand) - 1)
    return np.zeros(2) if c < 1 else (recent_hand[-1] - recent_hand[-1 - c]) / c
