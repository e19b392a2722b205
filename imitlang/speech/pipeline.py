"""What the rest of the library calls: hear an experiment's speech.

:func:`hear_experiment` samples the environment, learns the k speech
prototypes from it, and makes the utterance heard during each demonstration
with its static speech vector. :meth:`SpeechExperiment.hear` then makes the
utterances of later reproduction scenes, from recordings not used before.
"""

from dataclasses import dataclass, field

import numpy as np

from .prototypes import SpeechEncoder
from .sources import SynthesizerSource, WavDirectorySource


def make_source(kind, **options):
    """Build a speech source.

    Parameters
    ----------
    kind : {"synthesizer", "directory"}
    **options
        Keyword arguments of :class:`SynthesizerSource` or
        :class:`WavDirectorySource` (``path`` is required for "directory").

    Returns
    -------
    source : SynthesizerSource or WavDirectorySource
    """
    if kind == "synthesizer":
        return SynthesizerSource(**options)
    if kind == "directory":
        if "path" not in options:
            raise ValueError("a 'directory' speech source needs a 'path' option")
        return WavDirectorySource(**options)
    raise ValueError(f"unknown speech source kind {kind!r}; expected 'synthesizer' or 'directory'")


@dataclass
class SpeechExperiment:
    """The speech side of one experiment.

    Attributes
    ----------
    source : SpeechSource
    trigger_words : list of str
    encoder : SpeechEncoder
        Fitted on ``environment``.
    environment : list of Sound
        The sampled environment sounds (n_environment).
    demo_words : list of (str or None)
        As given: each demonstration's trigger word, or None.
    demo_sounds : list of Sound
        The utterance heard during each demonstration.
    demo_speech : array, shape (n_demos, k)
        Static speech vector of each demonstration's sound.
    """

    source: object
    trigger_words: list
    encoder: SpeechEncoder
    environment: list
    demo_words: list
    demo_sounds: list
    demo_speech: np.ndarray = field(repr=False)

    def utter(self, word_or_none, rng):
        """A new utterance: of the word, or of a random non-trigger word for None."""
        word = word_or_none
        if word is None:
            word = self.source.random_other_word(self.trigger_words, rng)
        return self.source.utterance(word, rng)

    def hear(self, word_or_none, rng):
        """Utterance for a reproduction scene and its speech vector.

        Parameters
        ----------
        word_or_none : str or None
            A trigger word, or None for a random word different from the
            trigger words.
        rng : numpy.random.Generator

        Returns
        -------
        sound : Sound
            Never a recording used before in this experiment.
        vector : array, shape (k,)
        """
        sound = self.utter(word_or_none, rng)
        return sound, self.encoder.encode(sound)

    def description(self):
        """JSON-able summary: source, k, scale, environment make-up, prototypes."""
        env_words = [s.word for s in self.environment]
        return {
            "source": self.source.description(),
            "k": self.encoder.k,
            "prototype": self.encoder.prototype,
            "similarity": ("softmax(-dtw / (temperature * scale))" if self.encoder.similarity == "softmax"
                           else "exp(-dtw / scale)"),
            "temperature": self.encoder.temperature,
            "clustering": self.encoder.clustering,
            "cluster_features": (self.encoder.cluster_features if self.encoder.cluster_features == "same"
                                 else f"power-law cepstra (exponent {self.encoder.cluster_power}), CMVN"),
            "features": {"n_mfcc": self.encoder.n_mfcc, "n_mels": self.encoder.n_mels,
                         "normalise": self.encoder.normalise,
                         "energy_weight": self.encoder.energy_weight,
                         "plp_order": self.encoder.plp_order},
            "scale": self.encoder.scale_,
            "trigger_words": list(self.trigger_words),
            "n_environment": len(self.environment),
            "environment_words": {str(w): env_words.count(w) for w in sorted(set(env_words), key=str)},
            "prototype_medoid_words": [s.word for s in self.encoder.prototype_sounds_],
        }


def hear_experiment(source, demo_words, *, n_environment=50, k=3, rng, trigger_words, encoder_rng=None):
    """Sample the environment, learn speech prototypes, hear the demonstrations.

    Parameters
    ----------
    source : SpeechSource
    demo_words : sequence of (str or None), length n_demos
        For each demonstration its trigger word, or None for "a random word
        different from the trigger words" (paper III-A, tasks d and e); these
        random words are drawn without repeats until every other word of the
        source has been used (:meth:`~imitlang.speech.sources.SpeechSource.random_other_words`).
    n_environment : int, default 50
        Environment sounds sampled before learning (paper II-A).
    k : int, default 3
        Number of prototypes (paper: 3).
    rng : numpy.random.Generator
        Draws the environment sample and the utterances.
    trigger_words : sequence of str
    encoder_rng : numpy.random.Generator, optional
        Draws the clustering's initialisations (``rng`` when None). A stream
        of its own lets a learner in another process, given the same
        environment sounds and seed, find the same prototypes.

    Returns
    -------
    experiment : SpeechExperiment
    """
    trigger_words = list(trigger_words)
    demo_words = list(demo_words)
    for w in demo_words:
        if w is not None and w not in trigger_words:
            raise ValueError(f"demonstration word {w!r} is not one of the trigger words {trigger_words}")
    environment = source.environment_sample(n_environment, trigger_words, rng)
    encoder = SpeechEncoder(k=k, **dict(getattr(source, "encoder_options", {})))
    encoder.fit(environment, rng if encoder_rng is None else encoder_rng)
    exp = SpeechExperiment(source, trigger_words, encoder, environment, demo_words, [],
                           np.zeros((0, k)))
    # the demonstrations' random words vary as a demonstrator's would: no repeat before all are used
    random_words = iter(source.random_other_words(trigger_words, demo_words.count(None), rng))
    exp.demo_sounds = [exp.utter(next(random_words) if w is None else w, rng) for w in demo_words]
    exp.demo_speech = encoder.encode_many(exp.demo_sounds)
    return exp
