"""How the learner hears (paper II-A): the hearing interface, and hearing from waveforms.

An experiment hears twice: once for the demonstrations (with audio this
first samples the sounds of the environment, 50, and learns k prototypes
from them, :class:`~imitlang.speech.prototypes.SpeechEncoder`) and then
once per reproduction scene; every sound heard becomes its static speech
vector, its similarity to each prototype. The sounds come from a speech
source (:mod:`imitlang.speech.sources`: recordings or the synthesizer); no
recording is heard twice in one experiment. A learner in another process
hears the waveforms itself; the hearing hands it what it needs (the
environment sounds, each demonstration's utterance, the encoder settings).

:class:`Hearing` is the interface; :class:`AudioHearing` implements it
from waveforms, and :class:`~imitlang.evaluation.oracle.OracleHearing`
with label-derived vectors (an ablation of the evaluation).
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from .dtw import pairwise_dtw
from .prototypes import PrintedSpeechEncoder, SpeechEncoder, encoder_settings

__all__ = ["Hearing", "AudioHearing", "DemonstrationSounds"]


class DemonstrationSounds:
    """The sounds heard during the demonstrations, as a learner compares later sounds with them.

    What :mod:`imitlang.learning.task_sounds` needs from the hearing: the
    dissimilarities of the demonstrations' sounds among themselves (for
    :meth:`imitlang.learning.multitask_learner.Learner.learn`) and of a
    scene's sound to each of them (for ``Learner.select``), in units of the
    encoder's softmax temperature
    (:meth:`~imitlang.speech.prototypes.SpeechEncoder.dissimilarities`).

    Parameters
    ----------
    encoder : SpeechEncoder
        Fitted.
    sounds : sequence of Sound
        Each demonstration's utterance, in the learner's order.
    """

    def __init__(self, encoder: SpeechEncoder, sounds) -> None:
        self.encoder = encoder
        self.references = [encoder.trajectory(s) for s in sounds]

    @classmethod
    def of(cls, encoder, sounds) -> "DemonstrationSounds | None":
        """For an encoder that compares sounds (not the printed one) and a sound per demonstration; else None."""
        if encoder is None or sounds is None or not hasattr(encoder, "dissimilarities") or any(
                s is None for s in sounds):
            return None
        return cls(encoder, sounds)

    def among_themselves(self) -> np.ndarray:
        """Dissimilarities between the demonstrations' sounds, shape (n_demos, n_demos)."""
        return pairwise_dtw(self.references) / (self.encoder.temperature * self.encoder.scale_)

    def to(self, sound) -> np.ndarray:
        """Dissimilarities of a new sound to each demonstration's sound, shape (n_demos,)."""
        return self.encoder.dissimilarities([sound], self.references)[0]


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


class AudioHearing:
    """Speech vectors computed from real or synthesized waveforms (implements
    :class:`~imitlang.speech.hearing.Hearing`).

    Parameters
    ----------
    source : speech source of :mod:`imitlang.speech.sources`
    trigger_words : list of str
    n_environment : int
        Environment sounds sampled before learning (II-A: 50).
    k : int
        Number of speech prototypes (II-A: 3).
    printed : bool
        Hear as II-A prints it (:class:`~imitlang.speech.prototypes.PrintedSpeechEncoder`)
        instead of with the default's encoder and the source's settings.

    Attributes
    ----------
    encoder : SpeechEncoder or None
        The prototypes, once :meth:`hear_demonstrations` has learned them.
    environment : list of Sound
        The sampled environment sounds, length ``n_environment``.
    demonstration_sounds : list of Sound
        The utterance heard during each demonstration.
    """

    def __init__(self, source, trigger_words: list[str], n_environment: int = 50, k: int = 3,
                 printed: bool = False) -> None:
        self.source = source
        self.trigger_words = list(trigger_words)
        self.n_environment = n_environment
        self.k = k
        self.printed = printed
        self.encoder = None
        self.environment: list = []
        self.demonstration_sounds: list = []

    def hear_demonstrations(
        self, words: list[str | None], rng: np.random.Generator, encoder_rng: np.random.Generator | None = None
    ) -> np.ndarray:
        """Sample the environment, learn the prototypes, hear each demonstration.

        Parameters
        ----------
        words : list of (str or None), length n_demos
            Each demonstration's trigger word, or None for "a random word
            different from the trigger words" (III-A); these are drawn without
            repeats until every other word of the source has been used
            (:meth:`~imitlang.speech.sources.SpeechSource.random_other_words`).
        rng : numpy.random.Generator
            Draws the environment sample and the utterances.
        encoder_rng : numpy.random.Generator, optional
            Draws the clustering's initialisations (``rng`` when None). A stream
            of its own lets a learner in another process, given the same
            environment sounds and seed, find the same prototypes.

        Returns
        -------
        speech : array, shape (n_demos, k)
        """
        words = list(words)
        for w in words:
            if w is not None and w not in self.trigger_words:
                raise ValueError(f"demonstration word {w!r} is not one of the trigger words {self.trigger_words}")
        self.environment = self.source.environment_sample(self.n_environment, self.trigger_words, rng)
        self.encoder = (PrintedSpeechEncoder(k=self.k) if self.printed
                        else SpeechEncoder(k=self.k, **dict(self.source.encoder_options)))
        self.encoder.fit(self.environment, rng if encoder_rng is None else encoder_rng)
        others = iter(self.source.random_other_words(self.trigger_words, words.count(None), rng))
        self.demonstration_sounds = [self.utter(next(others) if w is None else w, rng) for w in words]
        return self.encoder.encode_many(self.demonstration_sounds)

    def _fitted_encoder(self):
        if self.encoder is None:
            raise RuntimeError("hear_demonstrations must come first: it learns the speech prototypes")
        return self.encoder

    def utter(self, word: str | None, rng: np.random.Generator):
        """A new utterance of ``word``, or of a random non-trigger word for None."""
        if word is None:
            word = self.source.random_other_word(self.trigger_words, rng)
        return self.source.utterance(word, rng)

    def hear(self, word: str | None, rng: np.random.Generator):
        """A new utterance for a reproduction scene, never heard before, and its vector, shape (k,)."""
        encoder = self._fitted_encoder()
        sound = self.utter(word, rng)
        return sound, encoder.encode(sound)

    @property
    def environment_sounds(self) -> list:
        """The sampled environment sounds the prototypes were learned from."""
        self._fitted_encoder()
        return list(self.environment)

    @property
    def encoder_settings(self) -> dict:
        """What an encoder needs to learn the same prototypes from the same environment sounds
        (:func:`~imitlang.speech.prototypes.encoder_from_settings` makes it)."""
        return encoder_settings(self._fitted_encoder())

    def description(self) -> dict:
        """The results' ``speech`` field: source, encoder, environment make-up, prototypes."""
        if self.encoder is None:
            return {"kind": "audio", "source": self.source.description()}
        encoder = self.encoder
        env_words = [s.word for s in self.environment]
        return {
            "kind": "audio",
            "source": self.source.description(),
            "k": encoder.k,
            **encoder.description(),
            "trigger_words": list(self.trigger_words),
            "n_environment": len(self.environment),
            "environment_words": {str(w): env_words.count(w) for w in sorted(set(env_words), key=str)},
            "prototype_medoid_words": [s.word for s in encoder.prototype_sounds_],
        }
