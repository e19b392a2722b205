"""The hearing interface: where an experiment's speech vectors come from.

An experiment hears twice: once for the demonstrations (with audio this first
samples the environment and learns the speech prototypes, paper II-A) and
then once per reproduction scene. A learner in another process hears the
waveforms itself; the hearing hands it what it needs (the environment
sounds, each demonstration's utterance, the encoder settings).
Implementations: :class:`~imitlang.hearing.audio.AudioHearing` (the
default) and :class:`~imitlang.hearing.oracle.OracleHearing` (the
label-derived ablation).
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

__all__ = ["Hearing"]


class Hearing(Protocol):
    """What an experiment needs of its hearing.

    ``hear_demonstrations`` comes first; ``hear`` then gives each new
    utterance and its vector. ``environment_sounds``,
    ``demonstration_sounds`` and ``encoder_settings`` are empty, None and
    None when nothing but vectors can be sent (the oracle).
    """

    def hear_demonstrations(
        self, words: list[str | None], rng: np.random.Generator, encoder_rng: np.random.Generator | None = None
    ) -> np.ndarray:
        """The speech vector of each demonstration, shape (n_demos, k).

        ``words`` holds each demonstration's trigger word, or None for a
        random other word; ``rng`` draws the sounds, ``encoder_rng`` the
        speech clustering's starts.
        """

    def hear(self, word: str | None, rng: np.random.Generator) -> tuple[object | None, np.ndarray]:
        """A new utterance of ``word`` (None: another word) and its speech vector, shape (k,)."""

    def description(self) -> dict:
        """JSON-able account of the hearing (the results' ``speech`` field)."""

    @property
    def environment_sounds(self) -> list: ...

    @property
    def demonstration_sounds(self) -> list | None: ...

    @property
    def encoder_settings(self) -> dict | None: ...
