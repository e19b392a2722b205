"""The random streams of one seed.

One experiment draws from several independent streams spawned from its
seed (``numpy.random.SeedSequence.spawn``), so that changing one part (say,
the learner variant, which draws initial memberships and EM starts) leaves
what the other parts draw (the demonstrations, the sounds, the scenes)
unchanged, and a learner in another process, told only the seed, draws what
the single-process experiment draws.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["SeedStreams", "episode_rng", "PURPOSES"]

#: What a stream of :func:`episode_rng` is for, as the integer mixed into its seed.
PURPOSES = {"reproduction": 1, "arrival": 2}


@dataclass(frozen=True)
class SeedStreams:
    """Independent random streams of one seed.

    Attributes
    ----------
    demonstrations : numpy.random.Generator
        Demonstration order, hand starts, object positions, the demonstrator's noise.
    speech : numpy.random.Generator
        The environment sample and every utterance.
    learner : numpy.random.Generator
        The learner's initial memberships and EM starts.
    scenes : numpy.random.Generator
        Hand starts and object positions of the reproduction scenes.
    prototypes : numpy.random.Generator
        The speech clustering's initialisations.
    """

    demonstrations: np.random.Generator
    speech: np.random.Generator
    learner: np.random.Generator
    scenes: np.random.Generator
    prototypes: np.random.Generator

    @classmethod
    def from_seed(cls, seed: int) -> "SeedStreams":
        """The five streams of ``seed``, always the same for the same seed."""
        return cls(*(np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(5)))


def episode_rng(seed: int, purpose: str, episode: int) -> np.random.Generator:
    """A stream of its own for one purpose in one episode of a seed.

    Drawn from (seed, purpose, episode) rather than taken from a running
    stream, so that an episode redone after a fault, or a learner restarted
    between episodes, draws the same numbers as an undisturbed run.
    """
    return np.random.default_rng(np.random.SeedSequence([int(seed), PURPOSES[purpose], int(episode)]))
