"""An experiment's scenario, learner configuration and hearing, from its options.

:func:`experiment_setup` reads the options of
:func:`imitlang.evaluation.options.add_experiment_options`;
:func:`make_hearing` builds the hearing they ask for: audio through MFCC
and DTW (the default), or the oracle ablation. Nothing here touches the bus
or the recordings, so the experiment commands load neither Zenoh nor Rerun.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from imitlang.learning.multitask_learner import learner_config
from imitlang.speech.hearing import AudioHearing, Hearing
from imitlang.speech.sources import WavDirectorySource, make_source
from imitlang.world.scenario import Scenario, load_scenario
from imitlang.world.vocabulary import TRIGGER_VOCABULARY, random_words

from .options import split_list
from .oracle import OracleHearing

__all__ = ["experiment_setup", "make_hearing", "random_trigger_words", "RANDOM_WORDS_STREAM"]


#: ``--trigger-words random`` draws a seed's words from this stream of it.
RANDOM_WORDS_STREAM = 7919


def random_trigger_words(scenario: Scenario, seed: int, speech_dir: str | None = None,
                         speakers: list[str] | None = None) -> list[str]:
    """As many different words as the scenario has trigger words, drawn for ``seed``: from the trigger
    vocabulary (:data:`imitlang.world.vocabulary.TRIGGER_VOCABULARY`), or from the words of a speech folder."""
    vocabulary = TRIGGER_VOCABULARY
    if speech_dir is not None:
        source = WavDirectorySource(speech_dir, speakers=speakers, check=False)
        # leave at least one word of the folder to be the other tasks' "other word"
        vocabulary = tuple(source.words())
        if len(vocabulary) <= len(scenario.trigger_words):
            raise ValueError(f"--trigger-words random: {speech_dir} has {len(vocabulary)} words, "
                             f"the scenario needs {len(scenario.trigger_words)} and one more")
    rng = np.random.default_rng(np.random.SeedSequence([seed, RANDOM_WORDS_STREAM]))
    return random_words(len(scenario.trigger_words), rng, vocabulary)


def make_hearing(
    scenario: Scenario,
    speech: str = "audio",
    speech_dir: str | Path | None = None,
    prototype_speakers: list[str] | None = None,
    speakers: list[str] | None = None,
    printed: bool = False,
    cache: bool | str | Path = True,
) -> Hearing:
    """The hearing of an experiment.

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
    speakers : list of str, optional
        Use only these speakers of a directory source, as if it held nothing else.
    printed : bool
        Hear as section II-A prints it (:class:`~imitlang.speech.prototypes.PrintedSpeechEncoder`,
        the ``paper`` variant) rather than with the default's encoder.
    cache : bool or str or Path
        Keep the synthesizer's voices in the cache of sounds and read them back
        (:mod:`imitlang.speech.synth_cache`; ``--no-cache``: False), or in this
        folder. The sounds are the same either way.

    Raises
    ------
    ValueError
        For an unknown ``speech``, or trigger words the directory has no recording of.
    """
    if speech == "oracle":
        return OracleHearing(scenario.trigger_words)
    if speech != "audio":
        raise ValueError(f"--speech must be 'audio' or 'oracle', not {speech!r}")
    spec = scenario.speech
    directory = speech_dir if speech_dir is not None else (spec.directory if spec.kind == "directory" else None)
    if spec.kind == "oracle" and directory is None:
        return OracleHearing(scenario.trigger_words)
    if directory is not None:
        options = {"path": str(directory)}
        if prototype_speakers:
            options["prototype_speakers"] = list(prototype_speakers)
        if speakers:
            options["speakers"] = list(speakers)
        source = make_source("directory", **options)
        missing = [w for w in scenario.trigger_words if w not in source.words()]
        if missing:
            raise ValueError(
                f"trigger words {missing} have no recordings in {directory}; "
                f"the words there are {sorted(source.words())}"
            )
    else:
        source = make_source("synthesizer", cache=cache)
    return AudioHearing(source, scenario.trigger_words, spec.environment_sounds, spec.prototypes, printed)


def experiment_setup(args: argparse.Namespace, seed: int | None = None):
    """Scenario, learner config and hearing from the options of :func:`add_experiment_options`.

    Parameters
    ----------
    args : argparse.Namespace
    seed : int, optional
        The seed of the experiment, for ``--trigger-words random`` (0 when not given).

    Returns
    -------
    scenario : Scenario
    config : LearnerConfig
    hearing : Hearing
    """
    scenario: Scenario = load_scenario(args.scenario)
    config = learner_config(args.variant)
    speakers = split_list(getattr(args, "speakers", None))
    if args.trigger_words == "random":
        scenario = scenario.with_trigger_words(random_trigger_words(scenario, seed or 0, args.speech_dir, speakers))
    elif args.trigger_words:
        scenario = scenario.with_trigger_words(split_list(args.trigger_words))
    hearing = make_hearing(scenario, args.speech, args.speech_dir, split_list(args.prototype_speakers), speakers,
                           printed=config.hearing == "printed", cache=not getattr(args, "no_cache", False))
    return scenario, config, hearing
