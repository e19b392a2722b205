"""Incremental Local Online Gaussian Mixture Regression (paper, section II-E).

At every control tick the learner takes the N samples of the selected task
nearest to the current state in the task's framing, fits a GMM with M
components to them by EM, and reads the desired output off Gaussian Mixture
Regression. Only the data of the selected task is used (II-E), which is what
the grouping buys.

:meth:`ILOGMR.step` is the one control step of a reproduction: the
in-process experiment (:func:`imitlang.world.control.reproduce`) and the learner
service both call it, once per robot state (the service ahead of the state,
for the one it expects, on a copy of the policy's generator).
:func:`warm_up` compiles its compiled parts before the first step.

References
----------
.. [1] Cederborg, T., Oudeyer, P.-Y., Ly, O. (2010). Incremental local online
   Gaussian mixture regression for imitation learning of multiple tasks.
   IEEE/RSJ IROS.
.. [2] Calinon, S., Guenter, F., Billard, A. (2007). On learning,
   representing and generalizing a task in a humanoid robot. IEEE
   Transactions on Systems, Man and Cybernetics, Part B 37(2).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
from scipy.spatial import cKDTree

from imitlang.numerics.neighbours import nearest_neighbours

from .demonstration import Demonstration
from .framing import Framing
from .gmm import fit_gmm
from .gmr import regress

__all__ = ["LocalPrediction", "ILOGMR", "warm_up"]


@dataclass(frozen=True)
class LocalPrediction:
    """What ILO-GMR decided at one tick.

    Attributes
    ----------
    direction : array, shape (2,)
        Unit vector of the desired direction.
    amplitude : float
        Desired step length.
    neighbours : array of int, shape (N,)
        Indices into the task's stacked samples of the local data used.
    """

    direction: np.ndarray
    amplitude: float
    neighbours: np.ndarray

    @property
    def displacement(self) -> np.ndarray:
        """The motor command, ``amplitude * direction``, shape (2,)."""
        return self.amplitude * self.direction


class ILOGMR:
    """Local GMR over the data of one task, seen in its framing.

    Parameters
    ----------
    demonstrations : sequence of Demonstration
        The task's members.
    framing : Framing
    velocity_weight : float
        As in the grouping: the task space of a sample is its hand position
        in the framing and its weighted velocity.
    n_neighbours : int
        N, the number of local samples (30 in the paper).
    n_components : int
        M, the number of Gaussians (2 in the paper).
    rng : numpy.random.Generator
        Seeds the EM starts.
    """

    def __init__(
        self,
        demonstrations: Sequence[Demonstration],
        framing: Framing,
        velocity_weight: float,
        rng: np.random.Generator,
        n_neighbours: int = 30,
        n_components: int = 2,
    ) -> None:
        if not demonstrations:
            raise ValueError("ILO-GMR needs the data of at least one demonstration")
        self.framing = framing
        self.velocity_weight = velocity_weight
        self.n_components = n_components
        self.rng = rng
        #: Task-space inputs, shape (n_samples, n_inputs).
        self.inputs = np.vstack([d.task_space(framing, velocity_weight) for d in demonstrations])
        #: Policy outputs (cos, sin, amplitude), shape (n_samples, 3).
        self.outputs = np.vstack([d.outputs for d in demonstrations])
        #: Absolute hand positions of the samples, shape (n_samples, 2), for display.
        self.hand = np.vstack([d.hand for d in demonstrations])
        self.n_neighbours = min(n_neighbours, len(self.inputs))
        self._tree = cKDTree(self.inputs)
        self._samples = np.hstack([self.inputs, self.outputs])  # [x, v] of every sample, for the local fits

    def in_scene(self, indices: np.ndarray, object_position: np.ndarray) -> np.ndarray:
        """Hand positions of samples as the framing places them in the current scene.

        A sample of an object-framed task sits where it was relative to its
        own object; placed in this scene it sits at that offset from this
        scene's object.

        Parameters
        ----------
        indices : array of int, shape (n,)
        object_position : array, shape (2,)

        Returns
        -------
        positions : array, shape (n, 2)
        """
        xy = self.inputs[indices, :2]
        return xy + np.asarray(object_position) if self.framing.origins[0] == "object" else xy

    def query(self, hand: np.ndarray, velocity: np.ndarray, object_position: np.ndarray) -> np.ndarray:
        """The current state in the task space, shape (n_inputs,) (:func:`imitlang.learning.framing.task_space`)."""
        hand = np.asarray(hand, dtype=float)
        parts = [hand if o == "absolute" else hand - object_position for o in self.framing.origins]
        return np.concatenate([*parts, self.velocity_weight * np.asarray(velocity, dtype=float)])

    def step(self, hand: np.ndarray, velocity: np.ndarray, object_position: np.ndarray,
             rng: np.random.Generator | None = None) -> LocalPrediction:
        """One control step: the desired direction and amplitude at the current state.

        The N samples nearest the state in the task space, a GMM of M
        components fitted to them by EM (a start drawn from ``rng``), and the
        GMR estimate of the output. GMR is locally linear and extrapolates,
        so the amplitude is kept within the range of the local samples' (the
        hand at rest, a state only a demonstration's first sample has, then
        neither stalls nor jumps).

        Parameters
        ----------
        hand : array, shape (2,)
            Absolute hand position.
        velocity : array, shape (2,)
        object_position : array, shape (2,)
        rng : numpy.random.Generator, optional
            Draws the EM start instead of the policy's own ``rng`` (a step worked out ahead, on a copy of it).
        """
        xq = self.query(hand, velocity, object_position)
        if not np.isfinite(xq).all():
            raise ValueError(f"state contains NaN or infinity: {xq}")
        neighbours = nearest_neighbours(self._tree, xq, self.n_neighbours)
        gmm = fit_gmm(self._samples[neighbours], self.n_components, self.rng if rng is None else rng)
        out = regress(gmm, xq, self.inputs.shape[1])
        norm = np.hypot(out[0], out[1])
        if norm < 1e-9:  # no preferred direction: follow the local data's mean
            mean = self.outputs[neighbours, :2].mean(axis=0)
            norm = max(np.hypot(*mean), 1e-12)
            out[:2] = mean
        local_amplitude = self.outputs[neighbours, 2]
        amplitude = min(max(float(out[2]), float(local_amplitude.min())), float(local_amplitude.max()))
        return LocalPrediction(out[:2] / norm, amplitude, neighbours)


def warm_up() -> None:
    """Compile, or load from numba's cache, what a control step runs: one tiny EM fit and regression.

    numba compiles :func:`~imitlang.learning.gmm.fit_gmm`'s and
    :func:`~imitlang.learning.gmr.regress`'s compiled parts for the types of
    their arguments on their first call, for seconds on a machine whose
    cache is empty. The fit and the regression here pass arrays of the types
    :meth:`ILOGMR.step` does, so that a process that will reproduce can call
    this on a thread while it waits, and its first control step then waits
    only for what is left.
    """
    rng = np.random.default_rng(0)
    samples = rng.normal(size=(12, 5))
    gmm = fit_gmm(samples, 2, rng)
    regress(gmm, np.ascontiguousarray(samples[0, :3]), 3)
