"""The :class:`Sound` record and silence (room noise) generation."""

from dataclasses import dataclass, field

import numpy as np

from imitlang.numerics.jit import njit

from .mfcc import check_wave


@dataclass(frozen=True, eq=False)
class Sound:
    """One heard sound.

    Parameters
    ----------
    wave : array, shape (n_samples,), float32
        Samples, full scale +-1.0 (validated: 1-D, finite).
    sample_rate : int
        Hz.
    word : str or None
        The word spoken, ``None`` for silence / room noise. Ground truth for
        evaluation only: the learner never reads it.
    speaker : str or None
        Speaker or synthesizer voice, ``None`` for silence.
    source : str
        Where it comes from: a file path, or a synthesizer/silence tag.
    settings : dict
        How it was made (synthesizer voice, rate, ...), JSON-able.
    """

    wave: np.ndarray
    sample_rate: int
    word: str | None = None
    speaker: str | None = None
    source: str = ""
    settings: dict = field(default_factory=dict)

    def __post_init__(self):
        object.__setattr__(self, "wave", check_wave(self.wave, self.sample_rate))
        object.__setattr__(self, "sample_rate", int(self.sample_rate))

    @property
    def duration(self):
        """Length in seconds."""
        return self.wave.shape[0] / self.sample_rate

    @property
    def is_silence(self):
        """True for a sound with no word (silence / room noise)."""
        return self.word is None


def room_noise(n_samples, level_dbfs, rng):
    """Pink-ish room noise.

    Parameters
    ----------
    n_samples : int
    level_dbfs : float
        RMS level in dB relative to full scale (e.g. -55).
    rng : numpy.random.Generator

    Returns
    -------
    noise : array, shape (n_samples,), float32
    """
    white = rng.standard_normal(n_samples + 64)

    # one-pole low-pass mixed with white: more energy at low frequencies
    a = 0.95

    lp = one_pole_lowpass(white, a)
    out = 0.3 * white + 3.0 * lp
    out = out[64:]
    rms = np.sqrt(np.mean(out ** 2)) if n_samples else 1.0
    return (out / max(rms, 1e-12) * 10.0 ** (level_dbfs / 20.0)).astype(np.float32)


def make_silence(rng, sample_rate, duration_range=(0.5, 1.0), level_range_dbfs=(-65.0, -50.0)):
    """A silence: room noise only, no word (paper II-A: silence is a sound).

    Parameters
    ----------
    rng : numpy.random.Generator
    sample_rate : int
    duration_range : (float, float)
        Seconds, drawn uniformly.
    level_range_dbfs : (float, float)
        Noise RMS level, drawn uniformly.

    Returns
    -------
    sound : Sound
        ``word=None``, ``speaker=None``, ``source="silence"``.
    """
    duration = float(rng.uniform(*duration_range))
    level = float(rng.uniform(*level_range_dbfs))
    wave = room_noise(int(round(duration * sample_rate)), level, rng)
    return Sound(wave, sample_rate, None, None, "silence",
                 {"duration_s": round(duration, 4), "noise_dbfs": round(level, 2)})


@njit
def one_pole_lowpass(x, a):
    """The one-pole low-pass ``y[n] = (1 - a) x[n] + a y[n-1]`` from rest, compiled.

    As ``scipy.signal.lfilter([1 - a], [1, -a], x)`` computes it (its
    transposed direct form, value for value), without importing
    ``scipy.signal``, slow to import (``docs/benchmarks.md``).

    Parameters
    ----------
    x : array, shape (n,), float64
    a : float
        The pole, in [0, 1).

    Returns
    -------
    y : array, shape (n,), float64
    """
    y = np.empty_like(x)
    state = 0.0
    for n in range(x.shape[0]):
        y[n] = (1.0 - a) * x[n] + state
        state = a * y[n]
    return y
