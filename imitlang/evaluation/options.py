"""The experiment's options, shared by ``evaluate``, ``run`` and the demonstrator role.

:func:`add_experiment_options` declares them on a command line and
:func:`experiment_setup` turns them into a scenario, a learner
configuration and a hearing (:func:`make_hearing`: audio through MFCC and
DTW, the default, or the oracle ablation). Nothing
here touches the bus or the recordings, so the experiment commands load
neither Zenoh nor Rerun.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from imitlang.learning.learner import learner_config
from imitlang.speech.hearing import AudioHearing, Hearing
from imitlang.speech.sources import WavDirectorySource, make_source
from imitlang.world.scenario import Scenario, load_scenario
from imitlang.world.vocabulary import TRIGGER_VOCABULARY, random_words

from .oracle import OracleHearing

__all__ = ["parse_seeds", "parse_floats", "non_negative_int", "positive_int", "non_negative_float",
           "add_experiment_options", "experiment_setup", "make_hearing", "random_trigger_words", "split_list"]


def parse_seeds(text: str) -> list[int]:
    """``"0-19"``, ``"3"`` or ``"0,4,7-9"`` to a list of seeds (a minus sign only makes a range, so
    every seed is >= 0)."""
    seeds: list[int] = []
    try:
        for part in text.split(","):
            part = part.strip()
            if "-" in part:
                lo, hi = (int(v) for v in part.split("-", 1))
                if hi < lo:
                    raise ValueError
                seeds.extend(range(lo, hi + 1))
            else:
                seeds.append(int(part))
    except ValueError:
        raise argparse.ArgumentTypeError(f"seeds must look like 0-19, 5 or 0,3,7-9; got {text!r}") from None
    return seeds


def parse_floats(text: str) -> list[float]:
    """``"0.5,1,2"`` to ``[0.5, 1.0, 2.0]`` (each >= 0)."""
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be numbers separated by commas, like 0.5,1,2; got {text!r}") from None
    if not values or any(not v >= 0 for v in values):
        raise argparse.ArgumentTypeError(f"must be numbers >= 0 separated by commas, like 0.5,1,2; got {text!r}")
    return values


def _bounded(kind, low: float, strict: bool, text: str):
    what = f"{'an integer' if kind is int else 'a number'} {'>' if strict else '>='} {low:g}"
    try:
        value = kind(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be {what}, got {text!r}") from None
    if value < low or (strict and value == low) or value != value:
        raise argparse.ArgumentTypeError(f"must be {what}, got {text!r}")
    return value


def non_negative_int(text: str) -> int:
    """An argparse type: an integer >= 0 (a seed)."""
    return _bounded(int, 0, False, text)


def positive_int(text: str) -> int:
    """An argparse type: an integer >= 1 (a count)."""
    return _bounded(int, 0, True, text)


def non_negative_float(text: str) -> float:
    """An argparse type: a number >= 0 (a scale)."""
    return _bounded(float, 0.0, False, text)


def split_list(text: str | None) -> list[str] | None:
    """``"a, b,c"`` to ``["a", "b", "c"]`` (None stays None)."""
    return None if not text else [w.strip() for w in text.split(",") if w.strip()]


def add_experiment_options(parser: argparse.ArgumentParser) -> None:
    """Scenario, variant and speech: the options ``evaluate``, ``run`` and ``demonstrator`` share."""
    parser.add_argument("--scenario", default="paper2010", help="built-in scenario name or a scenario file")
    parser.add_argument("--variant", default="default", choices=["default", "paper"],
                        help="grouping and selection as printed (paper) or as measured best (default)")
    parser.add_argument("--speech", default="audio", choices=["audio", "oracle"],
                        help="audio through MFCC and DTW, or the label-derived oracle (an ablation)")
    parser.add_argument("--speech-dir", default=None, help="take every sound from this directory of WAV files")
    parser.add_argument("--trigger-words", default=None,
                        help="comma-separated words replacing the scenario's trigger words, in order; 'random': "
                             "other words for every seed, from the vocabulary (or the words of --speech-dir)")
    parser.add_argument("--speakers", default=None,
                        help="comma-separated speakers of --speech-dir: use only theirs, as if it held nothing else")
    parser.add_argument("--prototype-speakers", default=None,
                        help="comma-separated speakers of --speech-dir used only for the speech prototypes; "
                             "utterances come from the other speakers")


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
        source = make_source("synthesizer")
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
                           printed=config.hearing == "printed")
    return scenario, config, hearing
