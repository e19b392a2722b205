"""How an experiment hears: audio through MFCC and DTW (the default), or the oracle ablation.

:class:`~imitlang.hearing.base.Hearing` is the interface;
:class:`AudioHearing` and :class:`OracleHearing` implement it;
:func:`make_hearing` builds the one a scenario and the command line ask for.
"""

from __future__ import annotations

from pathlib import Path

from ..scenario import Scenario
from .audio import AudioHearing
from .base import Hearing
from .oracle import OracleHearing

__all__ = ["Hearing", "AudioHearing", "OracleHearing", "make_hearing"]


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
    from ..speech.sources import make_source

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
                f"trigger words {missing} have no recordings in {directory}; the words there are {sorted(source.words())}"
            )
    else:
        source = make_source("synthesizer")
    return AudioHearing(source, scenario.trigger_words, spec.environment_sounds, spec.prototypes, printed)
