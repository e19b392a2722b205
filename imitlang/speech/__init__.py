"""Speech (paper II-A): MFCC and PLP trajectories, DTW, prototypes, speech sources, and hearing.

Sounds are MFCC trajectories; k prototypes are found by clustering sampled
environment sounds with DTW as the distance; a sound's static speech vector
is its similarity to each prototype. How an experiment hears with these is
:mod:`imitlang.speech.hearing`.

The compiled DTW uses the on-disk cache of :mod:`imitlang.numerics.jit`
(``NUMBA_CACHE_DIR``, set when this package is imported), so that it is
compiled once per machine rather than once per process. Hearing never imports
librosa (:mod:`imitlang.speech.mfcc` computes its analysis); the tests compare
the two.
"""

from imitlang.numerics import jit  # noqa: F401  (sets NUMBA_CACHE_DIR before numba is imported)

from .dtw import dtw_distance, dtw_to_many, pairwise_dtw
from .hearing import AudioHearing, Hearing
from .mfcc import mfcc_trajectory, plp_trajectory
from .prototypes import PrintedSpeechEncoder, SpeechEncoder, softmax_similarity
from .sound import Sound, make_silence
from .sources import ORDINARY_WORDS, SpeechSource, SynthesizerSource, WavDirectorySource, make_source

__all__ = [
    "mfcc_trajectory", "plp_trajectory", "dtw_distance", "pairwise_dtw", "dtw_to_many",
    "SpeechEncoder", "PrintedSpeechEncoder", "softmax_similarity",
    "Sound", "make_silence",
    "SpeechSource", "SynthesizerSource", "WavDirectorySource", "ORDINARY_WORDS", "make_source",
    "Hearing", "AudioHearing",
]
