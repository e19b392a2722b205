"""The simulated demonstrator: human-like mouse demonstrations of a task.

A person teaching with a mouse moves from where the hand rests to the shape
on a slightly curved path, speeding up and slowing down, then draws the
shape a few times. The hand trembles, the drawn shape is never the ideal
one, the speed changes unevenly, and the mouse reports positions on a pixel
grid. All randomness comes from the ``numpy.random.Generator`` passed in.
"""

from __future__ import annotations

import numpy as np

from .scenario import DemonstratorNoise, Region, TaskSpec
from .shapes import stroke

__all__ = ["sample_region", "object_for_task", "task_stroke", "shape_in_table", "demonstrate"]


def sample_region(region: Region, rng: np.random.Generator) -> np.ndarray:
    """A point drawn uniformly in ``region``, shape (2,)."""
    return np.array([rng.uniform(*region.x), rng.uniform(*region.y)])


def task_stroke(task: TaskSpec, center, n_points: int = 400) -> np.ndarray:
    """The path the task traces round ``center``: its whole outline, or its open stroke
    (:func:`imitlang.world.shapes.stroke`)."""
    return stroke(task.shape, task.size, center, task.direction, task.extent if task.open else 1.0, n_points)


def shape_in_table(task: TaskSpec, object_position: np.ndarray, n_points: int = 400) -> np.ndarray:
    """The task's ideal outline (or open stroke) in absolute coordinates, shape (n, 2)."""
    points = task_stroke(task, task.center, n_points)
    return points + object_position if task.frame == "object" else points


def object_for_task(task: TaskSpec, rng: np.random.Generator) -> np.ndarray:
    """Where the object lies in a scene of ``task``, shape (2,)."""
    return sample_region(task.object_region, rng)


def _smooth_noise(n: int, correlation: int, rng: np.random.Generator) -> np.ndarray:
    """Unit-variance noise smoothed over about ``correlation`` samples, shape (n,)."""
    if n == 0:
        return np.zeros(0)
    kernel = np.hanning(2 * correlation + 1)
    raw = rng.standard_normal(n + 2 * correlation)
    smooth = np.convolve(raw, kernel / kernel.sum(), mode="valid")[:n]
    return smooth / max(np.std(smooth), 1e-12)


def _resample_by_arc_length(path: np.ndarray, steps: np.ndarray) -> np.ndarray:
    """Points at cumulative arc lengths ``cumsum(steps)`` along a dense path."""
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    s = np.concatenate([[0.0], np.cumsum(steps)])
    s = s[s <= cum[-1]]
    return np.column_stack([np.interp(s, cum, path[:, 0]), np.interp(s, cum, path[:, 1])])


def demonstrate(
    task: TaskSpec,
    hand_start: np.ndarray,
    object_position: np.ndarray,
    noise: DemonstratorNoise,
    rng: np.random.Generator,
) -> np.ndarray:
    """One human-like demonstration of ``task``.

    Parameters
    ----------
    task : TaskSpec
    hand_start : array, shape (2,)
        Where the hand is when the demonstration starts.
    object_position : array, shape (2,)
    noise : DemonstratorNoise
    rng : numpy.random.Generator

    Returns
    -------
    hand : array, shape (n_samples, 2)
        Absolute hand positions as the mouse reports them.
    """
    hand_start = np.asarray(hand_start, dtype=float)
    # The shape as this person draws it today: a little off in size, angle and place.
    ideal = task_stroke(task, (0.0, 0.0), n_points=600)
    angle = rng.normal(0.0, noise.shape_wobble)
    rotation = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    scale = 1.0 + rng.normal(0.0, noise.shape_wobble, size=2)
    offset = rng.normal(0.0, noise.shape_wobble * task.size / 2, size=2)
    drawn = (ideal * scale) @ rotation.T + np.asarray(task.center) + offset
    if task.frame == "object":
        drawn = drawn + object_position

    if task.open:  # go to the stroke's start and trace it once
        loop = drawn
    else:  # join the shape at its point nearest the hand, and go round a few times
        entry = int(np.argmin(np.linalg.norm(drawn - hand_start, axis=1)))
        laps = rng.uniform(*noise.laps)
        n_lap_points = int(round(laps * len(drawn)))
        loop = np.roll(drawn, -entry, axis=0)[np.arange(n_lap_points) % len(drawn)]

    # The approach: a gently curved path from the hand to the entry point.
    target = loop[0]
    chord = target - hand_start
    normal = np.array([-chord[1], chord[0]])
    bend = rng.normal(0.0, noise.approach_bend)
    u = np.linspace(0.0, 1.0, 200)[:, None]
    control = hand_start + 0.5 * chord + bend * normal
    approach = (1 - u) ** 2 * hand_start + 2 * (1 - u) * u * control + u**2 * target
    path = np.vstack([approach[:-1], loop])

    # Uneven speed: slow start, slow random changes along the way; an open stroke slows to its end.
    length = np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1))
    n_steps = int(length / noise.step * 1.5) + 10
    speed = 1.0 + noise.speed_variation * _smooth_noise(n_steps, 15, rng)
    speed = np.clip(speed, 0.3, None)
    ramp = np.minimum(1.0, 0.3 + np.arange(n_steps) / 12.0)
    steps = noise.step * speed * ramp
    if task.open:
        left = length - np.concatenate([[0.0], np.cumsum(steps)[:-1]])  # path still ahead of each step
        steps = steps * np.clip(left / (12 * noise.step), 0.15, 1.0)
    hand = _resample_by_arc_length(path, steps)

    # Tremor and the pixel grid of the mouse.
    n = len(hand)
    tremor = noise.tremor * np.column_stack([_smooth_noise(n, 2, rng), _smooth_noise(n, 2, rng)])
    hand = hand + tremor
    if noise.pixel > 0:
        hand = np.round(hand / noise.pixel) * noise.pixel
    return hand
