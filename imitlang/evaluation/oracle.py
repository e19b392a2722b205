"""The label-derived speech ablation (``--speech oracle``).

Not the paper's learner: it replaces hearing with a noisy similarity to the
true word, so that the rest of the pipeline can be measured without the
errors of hearing. Every output made with it says so. The speech vector has
one dimension per trigger word: 0.9 for the word spoken, 0.2 for the others,
plus Gaussian noise; any other word is a random sound whose similarities are
drawn uniformly in [0.1, 0.6].
"""

from __future__ import annotations

import numpy as np

__all__ = ["OracleHearing"]


class OracleHearing:
    """Speech vectors made from the true words (implements :class:`~imitlang.speech.hearing.Hearing`).

    Parameters
    ----------
    trigger_words : list of str
    noise : float
        Standard deviation of the Gaussian noise on every similarity.
    """

    def __init__(self, trigger_words: list[str], noise: float = 0.05) -> None:
        self.trigger_words = list(trigger_words)
        self.noise = noise

    @property
    def n_speech(self) -> int:
        """Length of a speech vector: one per trigger word (at least 1)."""
        return max(len(self.trigger_words), 1)

    def hear(self, word: str | None, rng: np.random.Generator) -> tuple[None, np.ndarray]:
        """No sound, and the speech vector of ``word`` (None: some other word), shape (n_speech,)."""
        return None, self._vector(word, rng)

    def _vector(self, word: str | None, rng: np.random.Generator) -> np.ndarray:
        if word is None:
            return rng.uniform(0.1, 0.6, self.n_speech)
        if word not in self.trigger_words:
            raise ValueError(f"oracle knows only the trigger words {self.trigger_words}, not {word!r}")
        v = np.full(self.n_speech, 0.2)
        v[self.trigger_words.index(word)] = 0.9
        return v + rng.normal(0.0, self.noise, self.n_speech)

    def hear_demonstrations(self, words: list[str | None], rng: np.random.Generator, encoder_rng=None) -> np.ndarray:
        """Speech vectors of the demonstrations, shape (n_demos, n_speech)."""
        return np.array([self._vector(w, rng) for w in words])

    @property
    def environment_sounds(self) -> list:
        """The oracle hears no waveform: nothing to send a learner but vectors."""
        return []

    @property
    def demonstration_sounds(self) -> None:
        return None

    @property
    def encoder_settings(self) -> None:
        return None

    def description(self) -> dict:
        return {"kind": "oracle", "ablation": True, "noise": self.noise,
                "note": "label-derived speech vectors, not audio"}
