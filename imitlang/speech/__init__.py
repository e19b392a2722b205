"""Speech: MFCC (and PLP) trajectories, DTW, prototypes, speech sources.

Paper section II-A: sounds are MFCC trajectories; k prototypes are found by
clustering sampled environment sounds with DTW as the distance; a sound's
static speech vector is its similarity to each prototype. How an experiment
uses these is :mod:`imitlang.hearing`.

librosa's numba functions share the on-disk cache of :mod:`imitlang.jit`
(``NUMBA_CACHE_DIR``, set when this package is imported), so that they are
compiled once per machine rather than once per process. librosa itself is
imported lazily, on first use.
"""

from .. import jit  # noqa: F401  (sets NUMBA_CACHE_DIR before librosa loads numba)
from .mfcc import mfcc_trajectory, plp_trajectory  # noqa: E402
from .dtw import dtw_distance, pairwise_dtw, dtw_to_many  # noqa: E402
from .prototypes import SpeechEncoder, kmedoids, softmax_similarity, spectral_clusters  # noqa: E402
from .sound import Sound, make_silence  # noqa: E402
from .sources import (ORDINARY_WORDS, SpeechSource, SynthesizerSource, WavDirectorySource,  # noqa: E402
                      make_source)

__all__ = [
    "mfcc_trajectory", "plp_trajectory", "dtw_distance", "pairwise_dtw", "dtw_to_many",
    "SpeechEncoder", "kmedoids", "spectral_clusters", "softmax_similarity",
    "Sound", "make_silence",
    "SpeechSource", "SynthesizerSource", "WavDirectorySource", "ORDINARY_WORDS", "make_source",
]
