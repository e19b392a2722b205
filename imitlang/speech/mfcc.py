"""MFCC trajectories of sound waves.

Every wave, whatever its sample rate, is resampled to one common rate
(:data:`COMMON_RATE`, 16 kHz) and analysed with the same mel filter bank,
limited to 0-4 kHz (:data:`FMAX`) so that 8 kHz telephone-band recordings
(FSDD) and 22.05 kHz synthesized speech give comparable coefficients.

The trajectory is made speaker- and loudness-independent by

* trimming the leading and trailing frames that are more than ``top_db``
  below the loudest frame (the word, not the room around it);
* dropping c0 (overall log energy), so loudness does not matter.

* normalising each coefficient to zero mean and unit variance over the
  utterance (CMVN).

CMVN was chosen by measuring the whole unsupervised pipeline (50
environment sounds -> k-medoids -> nearest prototype, 4 seeds): synthesized
speech 0.95 with CMVN, 0.84 with mean normalisation only, 0.75 with none;
FSDD held-out speakers 0.63 with CMVN, 0.44 mean only, 0.77 none. The
synthesizer is the default source, so CMVN is the default; see
docs/speech.md for the open FSDD gap.

Silence is a sound like any other: an empty, very short, all-zero or
near-zero wave gives a valid trajectory of at least :data:`MIN_FRAMES` frames
(all zeros for digital silence).

librosa is imported lazily, on the first call.
"""

import numpy as np

COMMON_RATE = 16000
"""Sample rate (Hz) every wave is resampled to before analysis."""

FMAX = 4000.0
"""Upper edge (Hz) of the mel filter bank: the band shared by 8 kHz and wider recordings."""

N_FFT = 512
"""FFT size at :data:`COMMON_RATE` (32 ms)."""

HOP = 160
"""Hop length at :data:`COMMON_RATE` (10 ms)."""

N_MELS = 40
"""Number of mel bands."""

MIN_FRAMES = 10
"""Shortest trajectory (frames) returned, e.g. for an empty wave."""

SILENCE_RMS = 1e-4
"""Frame RMS (full scale 1.0) below which a wave counts as silent and is not trimmed."""


def check_wave(wave, sample_rate):
    """Validate a wave and return it as a 1-D float32 array.

    Parameters
    ----------
    wave : array-like, shape (n_samples,)
        Samples, full scale +-1.0 (an integer array is rescaled from its
        dtype's range).
    sample_rate : int
        Sample rate in Hz, > 0.

    Returns
    -------
    wave : array, shape (n_samples,), float32

    Raises
    ------
    ValueError
        If the wave is not one-dimensional, contains NaN or infinite values,
        or the sample rate is not positive.
    """
    w = np.asarray(wave)
    if np.issubdtype(w.dtype, np.integer):
        w = w.astype(np.float32) / float(np.iinfo(w.dtype).max)
    w = np.asarray(w, dtype=np.float32)
    if w.ndim != 1:
        raise ValueError(f"wave must be one-dimensional (n_samples,), got shape {w.shape}")
    if not np.all(np.isfinite(w)):
        raise ValueError("wave contains NaN or infinite samples")
    if not (np.isscalar(sample_rate) and sample_rate > 0):
        raise ValueError(f"sample_rate must be a positive number, got {sample_rate!r}")
    return w


def resample(wave, sample_rate, target_rate=COMMON_RATE):
    """Resample a wave to ``target_rate``.

    Parameters
    ----------
    wave : array, shape (n_samples,)
    sample_rate : int
    target_rate : int

    Returns
    -------
    wave : array, shape (n_resampled,), float32
    """
    w = check_wave(wave, sample_rate)
    if int(sample_rate) == int(target_rate) or w.size == 0:
        return w
    import librosa

    return librosa.resample(w, orig_sr=int(sample_rate), target_sr=int(target_rate),
                            res_type="soxr_hq").astype(np.float32)


def _trim_frames(log_energy, top_db):
    """Indices [start, stop) of the frames within ``top_db`` of the loudest."""
    keep = np.flatnonzero(log_energy > log_energy.max() - top_db)
    return int(keep[0]), int(keep[-1]) + 1


def mfcc_trajectory(wave, sample_rate, n_mfcc=13, *, drop_c0=True,
                    mean_normalise=True, variance_normalise=True, trim=True, top_db=30.0,
                    n_mels=N_MELS, compression="log", relative_energy=False):
    """MFCC trajectory of a sound wave.

    Parameters
    ----------
    wave : array-like, shape (n_samples,)
        The sound, full scale +-1.0. Empty and silent waves are valid.
    sample_rate : int
        Its sample rate in Hz (any; resampled to :data:`COMMON_RATE`).
    n_mfcc : int, default 13
        Number of coefficients returned (c1..c13 when ``drop_c0``).
    drop_c0 : bool, default True
        Leave out c0 (log energy): makes the trajectory loudness-invariant.
    mean_normalise : bool, default True
        Subtract each coefficient's mean over the (trimmed) utterance.
    variance_normalise : bool, default True
        Divide each coefficient by its standard deviation over the utterance
        (after mean normalisation; constant coefficients are left at 0).
    trim : bool, default True
        Drop leading/trailing frames more than ``top_db`` below the loudest
        frame. Silent waves (loudest frame RMS below :data:`SILENCE_RMS`)
        are never trimmed.
    top_db : float, default 30
        Trimming threshold in dB.
    n_mels : int, default :data:`N_MELS` (40)
        Mel bands over 20 Hz-:data:`FMAX`.
    compression : "log" or float, default "log"
        How the mel band powers are compressed before the DCT: "log" (dB,
        ordinary MFCCs) or a power-law exponent in (0, 1], e.g. 0.2 (band
        power ** 0.2, the intensity-to-loudness compression of PLP; quiet
        bands and the noise floor weigh less than under the log). The
        power-law cepstra are not loudness-invariant by themselves: use them
        with ``variance_normalise`` (CMVN), as the encoder's clustering
        features do (see :class:`~imitlang.speech.prototypes.SpeechEncoder`
        ``cluster_features``).

    relative_energy : bool, default False
        Append one more column: c0 minus its largest value over the (trimmed)
        utterance, i.e. (with ``compression="log"``) each frame's log energy
        relative to the loudest frame, the energy contour: loudness-invariant,
        unlike c0 itself.
        Mean/variance normalisation, when asked, applies to it too.

    Returns
    -------
    trajectory : array, shape (n_frames, n_mfcc [+ 1]), float64
        One row per 10 ms frame, ``n_frames >= MIN_FRAMES``.

    Raises
    ------
    ValueError
        For a NaN/infinite or non-1-D wave, a bad sample rate or ``n_mfcc < 1``.
    """
    if int(n_mfcc) < 1:
        raise ValueError(f"n_mfcc must be >= 1, got {n_mfcc}")
    if not (isinstance(compression, str) and compression == "log"):
        if isinstance(compression, str) or not 0 < float(compression) <= 1:
            raise ValueError(f"compression must be 'log' or an exponent in (0, 1], got {compression!r}")
    w = resample(wave, sample_rate)
    min_len = N_FFT + (MIN_FRAMES - 1) * HOP
    if w.size < min_len:
        w = np.concatenate([w, np.zeros(min_len - w.size, dtype=np.float32)])
    import librosa

    power = np.abs(librosa.stft(w, n_fft=N_FFT, hop_length=HOP, center=False)) ** 2
    mel = librosa.feature.melspectrogram(S=power, sr=COMMON_RATE, n_mels=int(n_mels),
                                         fmin=20.0, fmax=FMAX)
    if isinstance(compression, str):
        compressed = librosa.power_to_db(mel, ref=1.0, amin=1e-10, top_db=None)
    else:
        compressed = (mel + 1e-10) ** float(compression)
    n_total = int(n_mfcc) + (1 if drop_c0 else 0)
    cc = librosa.feature.mfcc(S=compressed, n_mfcc=n_total).T  # (n_frames, n_total)
    if trim:
        frame_rms = np.sqrt(power.sum(axis=0) / (N_FFT * N_FFT / 2.0))
        if frame_rms.max() > SILENCE_RMS:
            start, stop = _trim_frames(10.0 * np.log10(power.sum(axis=0) + 1e-20), top_db)
            if stop - start < MIN_FRAMES:
                mid = (start + stop) // 2
                start = max(0, min(mid - MIN_FRAMES // 2, cc.shape[0] - MIN_FRAMES))
                stop = start + MIN_FRAMES
            cc = cc[start:stop]
    if relative_energy:
        energy = cc[:, :1] - cc[:, :1].max()  # c0 is the first column whether dropped or not
    if drop_c0:
        cc = cc[:, 1:]
    if relative_energy:
        cc = np.hstack([cc, energy])
    if mean_normalise:
        cc = cc - cc.mean(axis=0, keepdims=True)
    if variance_normalise:
        std = cc.std(axis=0, keepdims=True)
        cc = np.where(std > 1e-8, cc / np.maximum(std, 1e-8), 0.0)
    return np.ascontiguousarray(cc, dtype=np.float64)
