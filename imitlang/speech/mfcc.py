"""MFCC and PLP trajectories of sound waves.

Every wave, whatever its sample rate, is resampled to one common rate
(:data:`COMMON_RATE`, 16 kHz) and analysed with the same mel filter bank,
limited to 0-4 kHz (:data:`FMAX`) so that 8 kHz telephone-band recordings
(FSDD) and 22.05 kHz synthesized speech give comparable coefficients.

The trajectory is made speaker- and loudness-independent by

* trimming the leading and trailing frames that are more than ``top_db``
  below the loudest frame (the word, not the room around it);
* dropping c0 (overall log energy), so loudness does not matter.

* normalising each coefficient to zero mean and unit variance over the
  utterance (CMVN), by default; the recorded-speech encoder standardises
  over the environment instead
  (:class:`~imitlang.speech.prototypes.SpeechEncoder` ``normalise``).

:func:`plp_trajectory` gives, frame for frame, the cepstra of a low-order
all-pole model of the same mel band powers (perceptual linear prediction,
Hermansky 1990) after subtracting the utterance's noise floor: the
recorded-speech encoder appends them to the MFCCs
(:class:`~imitlang.speech.prototypes.SpeechEncoder` ``plp_order``).

Silence is a sound like any other: an empty, very short, all-zero or
near-zero wave gives a valid trajectory of at least :data:`MIN_FRAMES` frames
(all zeros for digital silence).

The analysis is librosa's (resampling by soxr in its high-quality mode, the
STFT of a periodic Hann window, the Slaney mel filter bank, dB and the
orthonormal DCT-II), computed here with NumPy, SciPy's FFT and soxr, value for
value as librosa 0.11 computes it: librosa compiles dozens of numba functions
when it is imported, in every process and anew on each installation
(``docs/speech.md``, "Hearing without importing librosa").
``tests/test_speech_core.py`` checks every step against librosa's.

References
----------
.. [1] Davis, S., Mermelstein, P. (1980). Comparison of parametric
   representations for monosyllabic word recognition in continuously spoken
   sentences. IEEE Transactions on ASSP 28(4).
.. [2] Hermansky, H. (1990). Perceptual linear predictive (PLP) analysis of
   speech. Journal of the Acoustical Society of America 87(4).
.. [3] Boll, S. (1979). Suppression of acoustic noise in speech using spectral
   subtraction. IEEE Transactions on ASSP 27(2).
"""

import functools

import numpy as np
import scipy.fft
import soxr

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
    n_out = int(np.ceil(w.size * (float(target_rate) / int(sample_rate))))
    out = soxr.resample(w, int(sample_rate), int(target_rate), quality="soxr_hq")
    if out.size >= n_out:  # librosa.resample's fix_length: cut or zero-pad to ceil(n * ratio)
        return np.asarray(out[:n_out], dtype=np.float32)
    return np.concatenate([out, np.zeros(n_out - out.size, dtype=out.dtype)]).astype(np.float32)


def _trim_frames(log_energy, top_db):
    """Indices [start, stop) of the frames within ``top_db`` of the loudest."""
    keep = np.flatnonzero(log_energy > log_energy.max() - top_db)
    return int(keep[0]), int(keep[-1]) + 1


def band_powers(wave, sample_rate, n_mels=N_MELS):
    """Frame powers and mel band powers of a wave: the analysis that
    :func:`mfcc_trajectory` and :func:`plp_trajectory` share.

    Parameters
    ----------
    wave : array-like, shape (n_samples,)
    sample_rate : int
    n_mels : int, default :data:`N_MELS`

    Returns
    -------
    power : array, shape (n_fft // 2 + 1, n_frames)
        STFT power at :data:`COMMON_RATE`.
    mel : array, shape (n_mels, n_frames)
        Mel band powers over 20 Hz-:data:`FMAX`.
    """
    w = resample(wave, sample_rate)
    min_len = N_FFT + (MIN_FRAMES - 1) * HOP
    if w.size < min_len:
        w = np.concatenate([w, np.zeros(min_len - w.size, dtype=np.float32)])
    power = np.abs(stft(w)) ** 2
    # librosa.feature.melspectrogram(S=power, ...) computes exactly this, building the filter bank anew each call
    mel = np.einsum("...ft,mf->...mt", power, mel_filters(int(n_mels)), optimize=True)
    return power, mel


def stft(wave):
    """Short-time Fourier transform of a wave at :data:`COMMON_RATE`, frames not centred.

    As ``librosa.stft(wave, n_fft=N_FFT, hop_length=HOP, center=False)``: a periodic Hann window of
    :data:`N_FFT` samples every :data:`HOP` samples, the real FFT of each frame in float64, kept as complex64.

    Parameters
    ----------
    wave : array, shape (n_samples,), float32
        At least :data:`N_FFT` samples.

    Returns
    -------
    spectrum : array, shape (N_FFT // 2 + 1, n_frames), complex64
        ``n_frames = 1 + (n_samples - N_FFT) // HOP``.
    """
    frames = np.lib.stride_tricks.sliding_window_view(wave, N_FFT)[::HOP].T  # (N_FFT, n_frames)
    return scipy.fft.rfft(_hann_window()[:, None] * frames, axis=0).astype(np.complex64)


@functools.cache
def _hann_window() -> np.ndarray:
    """The periodic Hann window of :data:`N_FFT` samples, as ``scipy.signal.get_window("hann", N_FFT)`` builds it
    (the cosine sum on a symmetric window one sample longer, its last sample dropped), read-only."""
    fac = np.linspace(-np.pi, np.pi, N_FFT + 1)
    window = np.zeros(N_FFT + 1)
    for k, a in enumerate(np.array([0.5, 0.5])):
        window += a * np.cos(k * fac)
    window = window[:-1]
    window.setflags(write=False)
    return window


def hz_to_mel(frequencies):
    """Slaney's mel scale (the Auditory Toolbox's; librosa's default): linear below 1 kHz, logarithmic above.

    Parameters
    ----------
    frequencies : array, shape (n,)
        In Hz.

    Returns
    -------
    mels : array, shape (n,)
    """
    frequencies = np.asarray(frequencies, dtype=np.float64)
    f_sp = 200.0 / 3
    mels = (frequencies - 0.0) / f_sp
    min_log_hz, min_log_mel, logstep = 1000.0, (1000.0 - 0.0) / f_sp, np.log(6.4) / 27.0
    log_t = frequencies >= min_log_hz
    mels[log_t] = min_log_mel + np.log(frequencies[log_t] / min_log_hz) / logstep
    return mels


def mel_to_hz(mels):
    """The inverse of :func:`hz_to_mel`.

    Parameters
    ----------
    mels : array, shape (n,)

    Returns
    -------
    frequencies : array, shape (n,)
        In Hz.
    """
    mels = np.asarray(mels, dtype=np.float64)
    f_sp = 200.0 / 3
    freqs = 0.0 + f_sp * mels
    min_log_hz, min_log_mel, logstep = 1000.0, (1000.0 - 0.0) / f_sp, np.log(6.4) / 27.0
    log_t = mels >= min_log_mel
    freqs[log_t] = min_log_hz * np.exp(logstep * (mels[log_t] - min_log_mel))
    return freqs


@functools.lru_cache(maxsize=8)
def mel_filters(n_mels: int) -> np.ndarray:
    """The mel filter bank over 20 Hz-:data:`FMAX` at :data:`COMMON_RATE`, shape (n_mels, N_FFT // 2 + 1),
    float32, read-only (built once per ``n_mels``: it is the same for every wave).

    Triangles between band edges equally spaced on :func:`hz_to_mel`'s scale, each scaled to the same area
    (Slaney's normalisation), as ``librosa.filters.mel(sr=COMMON_RATE, n_fft=N_FFT, n_mels=n_mels, fmin=20,
    fmax=FMAX)`` builds them.
    """
    weights = np.zeros((n_mels, 1 + N_FFT // 2), dtype=np.float32)
    fft_frequencies = np.fft.rfftfreq(n=N_FFT, d=1.0 / COMMON_RATE)
    edges = mel_to_hz(np.linspace(hz_to_mel(np.array([20.0]))[0], hz_to_mel(np.array([FMAX]))[0], n_mels + 2))
    widths = np.diff(edges)
    ramps = np.subtract.outer(edges, fft_frequencies)
    for i in range(n_mels):
        lower = -ramps[i] / widths[i]
        upper = ramps[i + 2] / widths[i + 1]
        weights[i] = np.maximum(0, np.minimum(lower, upper))
    weights *= (2.0 / (edges[2:n_mels + 2] - edges[:n_mels]))[:, np.newaxis]
    weights.setflags(write=False)
    return weights


def power_to_db(power):
    """Band powers in dB relative to full scale, floored at -100 dB (``librosa.power_to_db(power, ref=1.0,
    amin=1e-10, top_db=None)``).

    Parameters
    ----------
    power : array, shape (n_bands, n_frames)

    Returns
    -------
    db : array, shape (n_bands, n_frames)
    """
    return 10.0 * np.log10(np.maximum(1e-10, power))


def _trimmed_frames(power, top_db):
    """Frames [start, stop) kept by trimming: within ``top_db`` of the loudest frame,
    at least :data:`MIN_FRAMES`; a silent wave is kept whole."""
    n_frames = power.shape[1]
    frame_rms = np.sqrt(power.sum(axis=0) / (N_FFT * N_FFT / 2.0))
    if frame_rms.max() <= SILENCE_RMS:
        return 0, n_frames
    start, stop = _trim_frames(10.0 * np.log10(power.sum(axis=0) + 1e-20), top_db)
    if stop - start < MIN_FRAMES:
        mid = (start + stop) // 2
        start = max(0, min(mid - MIN_FRAMES // 2, n_frames - MIN_FRAMES))
        stop = start + MIN_FRAMES
    return start, stop


def mfcc_trajectory(wave, sample_rate, n_mfcc=13, *, drop_c0=True,
                    mean_normalise=True, variance_normalise=True, trim=True, top_db=30.0,
                    n_mels=N_MELS, compression="log", relative_energy=False, bands=None):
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
    bands : tuple (power, mel), optional
        ``band_powers(wave, sample_rate, n_mels)``, when already computed
        (one analysis for the MFCC and the PLP features of a sound).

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
    power, mel = band_powers(wave, sample_rate, n_mels) if bands is None else bands
    if isinstance(compression, str):
        compressed = power_to_db(mel)
    else:
        compressed = (mel + 1e-10) ** float(compression)
    n_total = int(n_mfcc) + (1 if drop_c0 else 0)
    # the orthonormal DCT-II of each frame's compressed bands, as librosa.feature.mfcc(S=compressed)
    cc = scipy.fft.dct(compressed, axis=-2, type=2, norm="ortho")[..., :n_total, :].T  # (n_frames, n_total)
    if trim:
        start, stop = _trimmed_frames(power, top_db)
        cc = cc[start:stop]
    if relative_energy:
        energy = cc[:, :1] - cc[:, :1].max()  # c0 is the first column whether dropped or not
    if drop_c0:
        cc = cc[:, 1:]
    if relative_energy:
        cc = np.hstack([cc, energy])
    return _normalise(cc, mean_normalise, variance_normalise)


def _normalise(cc, mean_normalise, variance_normalise):
    """Per-utterance mean and variance normalisation of a (n_frames, n_dims) trajectory
    (constant columns are left at 0), as float64."""
    if mean_normalise:
        cc = cc - cc.mean(axis=0, keepdims=True)
    if variance_normalise:
        std = cc.std(axis=0, keepdims=True)
        cc = np.where(std > 1e-8, cc / np.maximum(std, 1e-8), 0.0)
    return np.ascontiguousarray(cc, dtype=np.float64)


def subtract_noise(band_power, quantile=20.0, over_subtraction=0.7, floor=0.05):
    """Spectral subtraction of an utterance's own noise floor (Boll 1979; Berouti et al. 1979).

    The noise of each band is its ``quantile``-th percentile over the
    utterance's frames; ``over_subtraction`` times it is subtracted, and no
    band power goes below ``floor`` times its value before.

    Parameters
    ----------
    band_power : array, shape (n_bands, n_frames)
    quantile : float, default 20
        Percentile (0-100) taken as the band's noise.
    over_subtraction : float, default 0.7
    floor : float, default 0.05
        Spectral floor, a fraction of the band power, in (0, 1].

    Returns
    -------
    band_power : array, shape (n_bands, n_frames)
    """
    p = np.asarray(band_power, dtype=np.float64)
    noise = np.percentile(p, quantile, axis=1, keepdims=True)
    return np.maximum(p - over_subtraction * noise, floor * p)


def plp_cepstra(band_power, order=5, n_ceps=8):
    """Cepstra of a low-order all-pole model of the auditory spectrum (PLP, Hermansky 1990).

    Each frame's band powers are compressed by the cube root (intensity to
    loudness), their inverse DFT is the autocorrelation of that auditory
    spectrum, Levinson-Durbin fits an all-pole model ``1 / A(z)`` of
    ``order`` poles, and the cepstrum of ``1 / A(z)`` follows by the usual
    recursion ``c_m = -a_m - sum_{k<m} (k / m) c_k a_{m-k}`` (gain left out,
    so loudness does not matter). A low order keeps the first formants and
    smooths away the speaker-specific detail (Hermansky's argument for
    5th-order PLP in speaker-independent recognition). Equal-loudness
    pre-emphasis is left out: the bands are the mel bands below :data:`FMAX`.

    Parameters
    ----------
    band_power : array, shape (n_bands, n_frames)
        Mel band powers, > 0.
    order : int, default 5
        Poles of the all-pole model, < n_bands.
    n_ceps : int, default 8
        Cepstral coefficients returned (c1..c_n_ceps).

    Returns
    -------
    cepstra : array, shape (n_frames, n_ceps)
    """
    p = np.asarray(band_power, dtype=np.float64)
    order, n_ceps = int(order), int(n_ceps)
    if not 1 <= order < p.shape[0]:
        raise ValueError(f"order must be between 1 and n_bands - 1 ({p.shape[0] - 1}), got {order}")
    if n_ceps < 1:
        raise ValueError(f"n_ceps must be >= 1, got {n_ceps}")
    auditory = np.cbrt(np.maximum(p, 0.0) + 1e-10)
    even = np.concatenate([auditory, auditory[-2:0:-1]], axis=0)
    r = np.fft.ifft(even, axis=0).real[:order + 1].T  # (n_frames, order + 1)
    # Levinson-Durbin, all frames at once: a[:, 0] = 1, A(z) = sum_j a_j z^-j
    n_frames = r.shape[0]
    a = np.zeros((n_frames, order + 1))
    a[:, 0] = 1.0
    err = r[:, 0].copy()
    for i in range(1, order + 1):
        acc = r[:, i] + (a[:, 1:i] * r[:, i - 1:0:-1]).sum(axis=1)
        k = -acc / np.maximum(err, 1e-300)
        a[:, 1:i] = a[:, 1:i] + k[:, None] * a[:, i - 1:0:-1]
        a[:, i] = k
        err = err * (1.0 - k * k)
    c = np.zeros((n_frames, n_ceps + 1))
    for m in range(1, n_ceps + 1):
        acc = -a[:, m] if m <= order else np.zeros(n_frames)
        for j in range(max(1, m - order), m):
            acc = acc - (j / m) * c[:, j] * a[:, m - j]
        c[:, m] = acc
    return c[:, 1:]


def plp_trajectory(wave, sample_rate, n_ceps=8, *, order=5, n_mels=24, noise_subtraction=True,
                   mean_normalise=False, variance_normalise=False, trim=True, top_db=30.0, bands=None):
    """PLP cepstra trajectory of a sound wave, frame for frame with :func:`mfcc_trajectory`.

    Parameters
    ----------
    wave : array-like, shape (n_samples,)
    sample_rate : int
    n_ceps : int, default 8
    order : int, default 5
        All-pole model order (:func:`plp_cepstra`).
    n_mels : int, default 24
    noise_subtraction : bool, default True
        Remove the utterance's noise floor first (:func:`subtract_noise`,
        estimated over the whole wave, before trimming).
    mean_normalise, variance_normalise : bool, default False
        Per-utterance CMVN, as :func:`mfcc_trajectory`.
    trim, top_db, bands
        As :func:`mfcc_trajectory` (the same frames are kept).

    Returns
    -------
    trajectory : array, shape (n_frames, n_ceps), float64
    """
    power, mel = band_powers(wave, sample_rate, n_mels) if bands is None else bands
    if noise_subtraction:
        mel = subtract_noise(mel + 1e-10)
    if trim:
        start, stop = _trimmed_frames(power, top_db)
        mel = mel[:, start:stop]  # the cepstra are frame by frame: only the kept frames are modelled
    return _normalise(plp_cepstra(mel, order, n_ceps), mean_normalise, variance_normalise)
