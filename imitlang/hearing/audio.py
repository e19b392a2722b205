"""How an experiment hears: audio through MFCC and DTW (the default), or the oracle ablation.

:class:`AudioHearing` wraps :mod:`imitlang.speech`: it samples the
environment sounds, learns the speech prototypes, and turns every utterance
(of the demonstrations and of the reproduction scenes) into its static speech
vector (paper II-A). :func:`make_hearing` builds the hearing that a scenario
and the command line ask for.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .oracle import OracleHearing
from .scenario import Scenario

__all__ = ["AudioHearing", "make_hearing"]


class AudioHearing:
    """Speech vectors computed from real or synthesized waveforms.

    Parameters
    ----------
    source : speech source of :mod:`imitlang.speech.sources`
    trigger_words : list of str
    n_environment : int
        Environment sounds sampled before learning (II-A: 50).
    k : int
        Number of speech prototypes (II-A: 3).
    """

    def __init__(self, source, trigger_words: list[str], n_environment: int = 50, k: int = 3) -> None:
        self.source = source
        self.trigger_words = list(trigger_words)
        self.n_environment = n_environment
        self.k = k
        self.experiment = None

    def hear_demonstrations(
        self, words: list[str | None], rng: np.random.Generator, encoder_rng: np.random.Generator | None = None
    ) -> np.ndarray:
        """Sample the environment, learn the prototypes, hear each demonstration.

        Returns
        -------
        speech : array, shape (n_demos, k)
        """
        from .speech.pipeline import hear_experiment

        self.experiment = hear_experiment(
            self.source, words, n_environment=self.n_environment, k=self.k, rng=rng,
            trigger_words=self.trigger_words, encoder_rng=encoder_rng,
        )
        return self.experiment.demo_speech

    def _experiment(self):
        if self.experiment is None:
            raise RuntimeError("hear_demonstrations must come first: it learns the speech prototypes")
        return self.experiment

    def hear(self, word: str | None, rng: np.random.Generator):
        """A new utterance of ``word`` (None: another word) and its speech vector, shape (k,)."""
        return self._experiment().hear(word, rng)

    @property
    def environment_sounds(self) -> list:
        """The sampled environment sounds the prototypes were learned from."""
        return list(self._experiment().environment)

    @property
    def demonstration_sounds(self) -> list:
        """The utterance heard during each demonstration."""
        return list(self._experiment().demo_sounds)

    @property
    def encoder_settings(self) -> dict:
        """Everything a :class:`~imitlang.speech.prototypes.SpeechEncoder` needs to learn the
        same prototypes from the same environment sounds."""
        from dataclasses import fields

        encoder = self._experiment().encoder
        return {f.name: getattr(encoder, f.name) for f in fields(encoder)}

    def description(self) -> dict:
        if self.experiment is not None:
            return {"kind": "audio", **self.experiment.description()}
        return {"kind": "audio", "source": self.source.description()}


def make_hearing(
    scenario: Scenario,
    speech: str = "audio",
    speech_dir: str | Path | None = None,
    prototype_speakers: list[str] | None = None,
):
    """The hearing for an experiment.

    Parameters
    ----------
    scenario : Scenario
        Its trigger words, and its ``speech`` section for the source.
    speech : {"audio", "oracle"}
        ``oracle`` is the label-derived ablation.
    speech_dir : path, optional
        Take every sound from this directory of WAV recordings instead of the
        scenario's source.
    prototype_speakers : list of str, optional
        Learn the prototypes only from these speakers (of a directory source);
        utterances then come from the others.
    """
    if speech == "oracle":
        return OracleHearing(scenario.trigger_words)
    if speech != "audio":
        raise ValueError(f"--speech must be 'audio' or 'oracle', not {speech!r}")
    from .speech.pipeline import make_source

    spec = scenario.speech
    directory = speech_dir if speech_dir is not None else (spec.directory if spec.kind == "directory" else None)
    if spec.kind == "oracle" and directory is None:
        return OracleHearing(scenario.trigger_words)
    if directory is not None:
        options = {"path": str(directory)}
        if prototype_speakers:
            options["prototype_speakers"] = list(prototype_speakers)
        source = make_source("directory", **options)
        missing = [w for w in scenario.trigger_words if w not in source.words()]
        if missing:
            raise ValueError(
                f"trigger words {missing} have no recordings in {directory}; the words there are {sorted(source.words())}"
            )
    else:
        source = make_source("synthesizer")
    return AudioHearing(source, scenario.trigger_words, spec.environment_sounds, spec.prototypes)
