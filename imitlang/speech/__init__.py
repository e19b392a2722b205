"""Speech: MFCC (and PLP) trajectories, DTW, prototypes, speech sources.

Paper section II-A: sounds are MFCC trajectories; k prototypes are found by
clustering sampled environment sounds with DTW as the distance; a sound's
static speech vector is its similarity to each prototype. How an experiment
uses these is :mod:`imitlang.hearing`.

Importing this package sets ``NUMBA_CACHE_DIR`` to
``~/.cache/imitlang/numba`` when it is unset, so that librosa's numba
functions are compiled once per machine rather than once per process. Import
``imitlang.speech`` before librosa/numba for this to take effect (if numba is
already imported, its cache folder is set through ``numba.config`` instead).
librosa itself is imported lazily, on first use.
"""

import os
import sys
from pathlib import Path

if not os.environ.get("NUMBA_CACHE_DIR"):
    _cache = Path.home() / ".cache" / "imitlang" / "numba"
    try:
        _cache.mkdir(parents=True, exist_ok=True)
        os.environ["NUMBA_CACHE_DIR"] = str(_cache)
        if "numba" in sys.modules:  # too late for the environment variable
            sys.modules["numba"].config.CACHE_DIR = str(_cache)
    except OSError:  # read-only home: numba falls back to its default
        pass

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
