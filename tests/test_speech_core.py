"""MFCC, DTW and k-medoids: pure numerical parts of imitlang.speech."""

import numpy as np
import pytest

from imitlang.numerics.clustering import kmedoids, spectral_clusters
from imitlang.speech import (
    Sound,
    SpeechEncoder,
    dtw_distance,
    make_silence,
    mfcc_trajectory,
    pairwise_dtw,
    softmax_similarity,
)
from imitlang.speech.mfcc import plp_cepstra, plp_trajectory, subtract_noise


def _tone_word(rng, sr=16000, stretch=1.0):
    """A synthetic 'word': three tone segments with noise."""
    parts = []
    for f in (300.0, 900.0, 500.0):
        n = int(0.12 * stretch * sr)
        t = np.arange(n) / sr
        parts.append(0.3 * np.sin(2 * np.pi * f * t) + 0.3 * np.sin(2 * np.pi * 2.1 * f * t))
    w = np.concatenate(parts)
    return (w + 0.003 * rng.standard_normal(w.size)).astype(np.float32)


def test_mfcc_shape_and_rates():
    rng = np.random.default_rng(0)
    w = _tone_word(rng)
    x = mfcc_trajectory(w, 16000)
    assert x.ndim == 2 and x.shape[1] == 13 and x.shape[0] >= 10
    assert np.all(np.isfinite(x))
    import soxr

    x8 = mfcc_trajectory(soxr.resample(w, 16000, 8000), 8000)
    assert abs(x8.shape[0] - x.shape[0]) <= 2


@pytest.mark.parametrize("wave", [np.zeros(0), np.zeros(5), np.zeros(8000), 1e-7 * np.ones(4000)])
def test_silence_is_a_valid_trajectory(wave):
    x = mfcc_trajectory(wave.astype(np.float32), 8000)
    assert x.shape[1] == 13 and x.shape[0] >= 10 and np.all(np.isfinite(x))


def test_bad_waves_rejected():
    with pytest.raises(ValueError, match="NaN"):
        mfcc_trajectory(np.array([0.0, np.nan, 0.1]), 8000)
    with pytest.raises(ValueError, match="one-dimensional"):
        mfcc_trajectory(np.zeros((2, 100)), 8000)
    with pytest.raises(ValueError, match="sample_rate"):
        mfcc_trajectory(np.zeros(100), 0)
    with pytest.raises(ValueError, match="NaN"):
        Sound(np.array([np.inf], dtype=np.float32), 8000)


def test_dtw_identity_symmetry_and_stretch():
    rng = np.random.default_rng(1)
    a = mfcc_trajectory(_tone_word(rng), 16000)
    b = mfcc_trajectory(_tone_word(rng, stretch=1.4), 16000)
    c = mfcc_trajectory(rng.standard_normal(8000).astype(np.float32) * 0.1, 16000)
    assert dtw_distance(a, a) == pytest.approx(0.0, abs=1e-12)
    assert dtw_distance(a, b) == pytest.approx(dtw_distance(b, a))
    assert dtw_distance(a, b) < 0.5 * dtw_distance(a, c)
    d = pairwise_dtw([a, b, c])
    assert d.shape == (3, 3) and np.allclose(d, d.T) and np.allclose(np.diag(d), 0)
    with pytest.raises(ValueError, match="feature"):
        dtw_distance(a, a[:, :5])
    with pytest.raises(ValueError, match="non-empty"):
        dtw_distance(a, np.zeros((0, 13)))


def _three_cluster_matrix(rng):
    centres = np.array([[0, 0], [10, 0], [0, 10]])
    pts = np.concatenate([c + rng.standard_normal((12, 2)) for c in centres])
    truth = np.repeat(np.arange(3), 12)
    d = np.linalg.norm(pts[:, None] - pts[None], axis=-1)
    return d, truth


def test_kmedoids_finds_obvious_clusters_for_every_seed():
    d, truth = _three_cluster_matrix(np.random.default_rng(0))
    results = []
    for seed in range(5):
        medoids, labels, cost = kmedoids(d, 3, rng=np.random.default_rng(seed))
        assert medoids.shape == (3,) and cost > 0
        # same partition as the truth
        for c in range(3):
            assert len(set(truth[labels == c])) == 1
        results.append(tuple(medoids))
    assert len(set(results)) == 1


def test_kmedoids_bad_input():
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match="square"):
        kmedoids(np.zeros((3, 4)), 2, rng=rng)
    with pytest.raises(ValueError, match="k must be"):
        kmedoids(np.zeros((2, 2)), 3, rng=rng)


def test_encoder_on_tone_words_and_silence():
    rng = np.random.default_rng(2)
    sounds = []
    for f0, word in ((200.0, "a"), (700.0, "b"), (1500.0, "c")):
        for i in range(6):
            n = int(rng.uniform(0.25, 0.45) * 16000)
            t = np.arange(n) / 16000
            sweep = np.sin(2 * np.pi * (f0 * t + 400 * t ** 2 * (1 if word != "b" else -1)))
            w = 0.3 * sweep + 0.01 * rng.standard_normal(n)
            sounds.append(Sound(w.astype(np.float32), 16000, word, "tone", "test"))
    enc = SpeechEncoder(k=3).fit(sounds, np.random.default_rng(0))
    words = [[s.word for s, lab in zip(sounds, enc.labels_) if lab == c] for c in range(3)]
    assert sorted(ws[0] for ws in words) == ["a", "b", "c"]
    assert all(len(set(ws)) == 1 for ws in words)
    v = enc.encode(make_silence(rng, 8000))
    assert v.shape == (3,) and np.all(np.isfinite(v)) and np.all((v > 0) & (v <= 1))
    v0 = enc.encode(Sound(np.zeros(0, dtype=np.float32), 8000))
    assert v0.shape == (3,) and np.all(np.isfinite(v0))
    assert enc.encode_many(sounds[:4]).shape == (4, 3)
    for options in ({"cluster_features": "power"}, {"energy_weight": 0.5},
                    {"energy_weight": 0.5, "normalise": "environment"}, {"plp_order": 5}):
        other = SpeechEncoder(k=3, **options).fit(sounds, np.random.default_rng(0))
        v = other.encode(sounds[0])
        assert v.shape == (3,) and np.all((v > 0) & (v <= 1))
    power = SpeechEncoder(k=3, cluster_features="power").fit(sounds, np.random.default_rng(0))
    words = [[s.word for s, lab in zip(sounds, power.labels_) if lab == c] for c in range(3)]
    assert sorted(ws[0] for ws in words) == ["a", "b", "c"] and all(len(set(ws)) == 1 for ws in words)
    # clustered on other distances, scaled and encoded with the encoding features
    assert not np.allclose(power.cluster_distances_, power.distances_)
    assert power.scale_ == pytest.approx(np.median(power.distances_[np.triu_indices(len(sounds), 1)]))
    assert enc.cluster_distances_ is enc.distances_
    with pytest.raises(RuntimeError, match="not fitted"):
        SpeechEncoder().encode(sounds[0])


def test_spectral_clusters_find_obvious_clusters_for_every_seed():
    d, truth = _three_cluster_matrix(np.random.default_rng(0))
    results = []
    for seed in range(5):
        medoids, labels = spectral_clusters(d, 3, rng=np.random.default_rng(seed))
        assert medoids.shape == (3,) and np.all(np.diff(medoids) > 0)
        assert all(labels[m] == c for c, m in enumerate(medoids))
        for c in range(3):
            assert len(set(truth[labels == c])) == 1
        results.append(tuple(medoids))
    assert len(set(results)) == 1
    with pytest.raises(ValueError, match="square"):
        spectral_clusters(np.zeros((3, 4)), 2, rng=np.random.default_rng(0))
    with pytest.raises(ValueError, match="k must be"):
        spectral_clusters(np.zeros((2, 2)), 3, rng=np.random.default_rng(0))


def test_spectral_clusters_follow_chains_where_kmedoids_cuts_across():
    # Two long parallel chains ("words"), each spread along x ("speakers"):
    # the cheapest k-medoids cut is across the chains (by x); the kNN graph
    # keeps each chain whole.
    x = np.linspace(0.0, 12.0, 25)
    pts = np.concatenate([np.c_[x, np.zeros_like(x)], np.c_[x, np.full_like(x, 2.0)]])
    truth = np.repeat([0, 1], 25)
    d = np.linalg.norm(pts[:, None] - pts[None], axis=-1)
    _, labels = spectral_clusters(d, 2, rng=np.random.default_rng(0), n_neighbors=4)
    assert all(len(set(labels[truth == t])) == 1 for t in (0, 1))
    _, km = kmedoids(d, 2, rng=np.random.default_rng(0))[:2]
    assert not all(len(set(km[truth == t])) == 1 for t in (0, 1))


def test_softmax_similarity():
    v = softmax_similarity(np.array([1.0, 2.0, 3.0]), 0.5)
    assert v.shape == (3,) and np.all((v > 0) & (v <= 1)) and v.sum() == pytest.approx(1.0)
    assert v[0] > v[1] > v[2]
    assert np.allclose(softmax_similarity(np.array([1.0, 2.0, 3.0]) + 7.0, 0.5), v)
    far = softmax_similarity(np.array([0.0, 1e6]), 1.0)
    assert far[1] > 0 and far[0] == pytest.approx(1.0)
    m = softmax_similarity(np.ones((4, 3)), 1.0)
    assert m.shape == (4, 3) and np.allclose(m, 1 / 3)


def test_encoder_options_validated():
    with pytest.raises(TypeError, match="clustering"):  # one clustering, one prototype, one similarity
        SpeechEncoder(clustering="kmedoids")
    with pytest.raises(ValueError, match="temperature"):
        SpeechEncoder(temperature=0.0)
    with pytest.raises(ValueError, match="cluster_features"):
        SpeechEncoder(cluster_features="plp")
    with pytest.raises(ValueError, match="cluster_power"):
        SpeechEncoder(cluster_power=0.0)
    with pytest.raises(ValueError, match="energy_weight"):
        SpeechEncoder(energy_weight=-1.0)
    with pytest.raises(ValueError, match="plp_order"):
        SpeechEncoder(plp_order=40, n_mels=40)


def test_power_law_cepstra():
    rng = np.random.default_rng(3)
    w = _tone_word(rng)
    x = mfcc_trajectory(w, 16000, 8, n_mels=24, compression=0.2)
    assert x.shape[1] == 8 and x.shape[0] >= 10 and np.all(np.isfinite(x))
    # with CMVN (the default) loudness does not matter
    assert np.allclose(mfcc_trajectory(0.1 * w, 16000, 8, n_mels=24, compression=0.2), x, atol=1e-3)
    assert not np.allclose(mfcc_trajectory(w, 16000, 8, n_mels=24), x)
    s = mfcc_trajectory(np.zeros(4000, dtype=np.float32), 8000, 8, n_mels=24, compression=0.2)
    assert s.shape[0] >= 10 and np.all(np.isfinite(s))
    for bad in (0.0, 1.5, "cube"):
        with pytest.raises(ValueError, match="compression"):
            mfcc_trajectory(w, 16000, compression=bad)


def test_relative_energy_column_and_its_weight():
    rng = np.random.default_rng(4)
    w = _tone_word(rng)
    plain = mfcc_trajectory(w, 16000, 8, mean_normalise=False, variance_normalise=False)
    x = mfcc_trajectory(w, 16000, 8, mean_normalise=False, variance_normalise=False, relative_energy=True)
    assert x.shape == (plain.shape[0], 9) and np.allclose(x[:, :8], plain)
    assert x[:, 8].max() == pytest.approx(0.0) and np.all(x[:, 8] <= 0)
    quiet = mfcc_trajectory(0.1 * w, 16000, 8, mean_normalise=False, variance_normalise=False,
                            relative_energy=True)
    assert np.allclose(quiet[:, 8], x[:, 8], atol=1e-2)  # loudness-invariant
    sounds = [Sound(_tone_word(np.random.default_rng(i)), 16000, "a") for i in range(4)]
    full = SpeechEncoder(k=2, n_mfcc=8, normalise="environment", energy_weight=1.0).fit(sounds)
    half = SpeechEncoder(k=2, n_mfcc=8, normalise="environment", energy_weight=0.5).fit(sounds)
    a, b = full.trajectory(sounds[0]), half.trajectory(sounds[0])
    assert a.shape[1] == 9 and np.allclose(b[:, :8], a[:, :8]) and np.allclose(b[:, 8], 0.5 * a[:, 8])


def test_noise_subtraction_by_hand():
    # one band: four frames of noise at 1 and a word at 10; the 20th percentile is 1
    out = subtract_noise(np.array([[1.0, 1.0, 1.0, 1.0, 10.0]]))
    assert np.allclose(out, [[0.3, 0.3, 0.3, 0.3, 9.3]])
    # the spectral floor: never below 5 % of the band's power
    out = subtract_noise(np.array([[1.0, 1.0, 1.0, 1.0, 10.0]]), over_subtraction=1.0)
    assert np.allclose(out, [[0.05, 0.05, 0.05, 0.05, 9.0]])


@pytest.mark.parametrize("rho", [-0.6, 0.3, 0.5])
def test_plp_cepstra_of_a_one_pole_spectrum(rho):
    # auditory spectrum S(w) = 1 / |1 - rho e^{-jw}|^2 on 256 bands over [0, pi]: 1 / A(z) has
    # A(z) = 1 - rho z^-1, whose cepstrum is c_m = rho^m / m, for any model order >= 1
    w = np.linspace(0.0, np.pi, 256)
    spectrum = 1.0 / np.abs(1.0 - rho * np.exp(-1j * w)) ** 2
    power = np.repeat((spectrum ** 3)[:, None], 2, axis=1)  # the cube root undoes ** 3
    expected = rho ** np.arange(1, 7) / np.arange(1, 7)
    for order in (1, 4):
        c = plp_cepstra(power, order=order, n_ceps=6)
        assert c.shape == (2, 6)
        assert np.allclose(c, expected, atol=2e-3)
    flat = plp_cepstra(np.ones((24, 3)), order=5, n_ceps=8)
    assert np.allclose(flat, 0.0, atol=1e-9)
    with pytest.raises(ValueError, match="order"):
        plp_cepstra(np.ones((24, 3)), order=24)


def test_plp_trajectory_frames_loudness_and_the_encoder_block():
    rng = np.random.default_rng(5)
    w = _tone_word(rng)
    m = mfcc_trajectory(w, 16000, 8, n_mels=24)
    p = plp_trajectory(w, 16000, 8, order=5, n_mels=24)
    assert p.shape == m.shape and np.all(np.isfinite(p))  # the same frames as the MFCCs
    assert np.allclose(plp_trajectory(0.1 * w, 16000, 8, order=5, n_mels=24), p, atol=1e-3)
    s = plp_trajectory(np.zeros(4000, dtype=np.float32), 8000)
    assert s.shape[0] >= 10 and np.all(np.isfinite(s))
    sounds = [Sound(_tone_word(np.random.default_rng(i)), 16000, "a") for i in range(4)]
    plain = SpeechEncoder(k=2, n_mfcc=8, n_mels=24, normalise="environment", energy_weight=0.5).fit(sounds)
    both = SpeechEncoder(k=2, n_mfcc=8, n_mels=24, normalise="environment", energy_weight=0.5,
                         plp_order=5).fit(sounds)
    a, b = plain.trajectory(sounds[0]), both.trajectory(sounds[0])
    assert b.shape == (a.shape[0], 17)  # 8 MFCC, 8 PLP, the energy contour last
    assert np.allclose(b[:, :8], a[:, :8]) and np.allclose(b[:, -1], a[:, -1])
    utt = SpeechEncoder(k=2, n_mfcc=8, n_mels=24, plp_order=5).fit(sounds).trajectory(sounds[0])
    assert utt.shape[1] == 16 and np.allclose(utt[:, 8:].mean(axis=0), 0.0, atol=1e-9)


def _python_dtw_path(x, y):
    """The optimal alignment by a plain dynamic programme (same steps and weights as ours), for the test."""
    cost = np.sqrt(((x[:, None, :] - y[None, :, :]) ** 2).sum(axis=2))
    n, m = cost.shape
    acc = np.full((n, m), np.inf)
    acc[0, 0] = cost[0, 0]
    for i in range(n):
        for j in range(m):
            if i == j == 0:
                continue
            acc[i, j] = min(acc[i - 1, j - 1] + 2 * cost[i, j] if i and j else np.inf,
                            acc[i - 1, j] + cost[i, j] if i else np.inf,
                            acc[i, j - 1] + cost[i, j] if j else np.inf)
    path, (i, j) = [(n - 1, m - 1)], (n - 1, m - 1)
    while (i, j) != (0, 0):
        before = [(a, b, w) for a, b, w in ((i - 1, j - 1, 2), (i - 1, j, 1), (i, j - 1, 1)) if a >= 0 and b >= 0]
        i, j, _ = min(before, key=lambda s: acc[s[0], s[1]] + s[2] * cost[i, j])
        path.append((i, j))
    return path[::-1]


def test_dtw_barycenter_is_the_mean_of_the_aligned_frames():
    """One DBA iteration (Petitjean et al. 2011) worked independently: align each sequence to the
    average with a plain DTW, average the frames aligned to each average frame."""
    from imitlang.speech.dtw import dtw_barycenter

    rng = np.random.default_rng(3)
    base = np.cumsum(rng.normal(size=(12, 3)), axis=0)
    seqs = [base[np.sort(rng.integers(0, 12, size=rng.integers(9, 16)))] + 0.1 * rng.normal(size=(1, 3))
            for _ in range(4)]
    init = seqs[0]
    total, count = np.zeros_like(init), np.zeros(len(init))
    for s in seqs:
        for i, j in _python_dtw_path(init, s):
            total[i] += s[j]
            count[i] += 1
    np.testing.assert_allclose(dtw_barycenter(seqs, init, n_iter=1), total / count[:, None], rtol=1e-10)


def test_the_dtw_distance_and_alignment_are_librosa_s():
    """The compiled distance and the alignment against librosa.sequence.dtw (same steps, weights, tie-breaking
    and normalisation): integer features make ties, which must fall the same way."""
    import librosa
    from scipy.spatial.distance import cdist

    from imitlang.speech.dtw import dtw_path

    rng = np.random.default_rng(4)
    for trial in range(200):
        n, m = int(rng.integers(1, 40)), int(rng.integers(1, 40))
        if trial % 2:
            x, y = rng.integers(0, 3, size=(n, 2)).astype(float), rng.integers(0, 3, size=(m, 2)).astype(float)
        else:
            x, y = rng.normal(size=(n, 5)), rng.normal(size=(m, 5))
        accumulated, warping = librosa.sequence.dtw(C=cdist(x, y), weights_mul=np.array([2.0, 1.0, 1.0]),
                                                    backtrack=True)
        path, distance = dtw_path(x, y)
        np.testing.assert_array_equal(path, warping[::-1])
        assert distance == accumulated[-1, -1] / (n + m)
        assert dtw_distance(x, y) == pytest.approx(distance, rel=1e-12, abs=1e-12)


def _as_librosa(ours, theirs):
    np.testing.assert_allclose(ours, theirs, rtol=1e-6, atol=1e-6 * max(float(np.abs(theirs).max(initial=0.0)), 1e-30))


def test_the_analysis_is_librosa_s_value_for_value():
    """Resampling, the STFT, the filter bank, dB and the DCT give what librosa gives at every rate a source uses,
    for empty, short, silent and loud waves: the same operations (bit for bit with the versions of
    docs/speech.md; to float32 rounding here, so that a new librosa or NumPy build cannot fail this)."""
    import librosa

    from imitlang.speech import mfcc

    rng = np.random.default_rng(5)
    for trial in range(40):
        rate = int(rng.choice([8000, 11025, 16000, 22050, 44100]))
        wave = (rng.normal(size=int(rng.integers(0, rate))) * rng.uniform(0.0, 1.0)).astype(np.float32)
        if trial % 5 == 0:
            wave[:] = 0.0
        resampled = mfcc.resample(wave, rate)
        if rate != mfcc.COMMON_RATE and wave.size:
            expected = librosa.resample(wave, orig_sr=rate, target_sr=mfcc.COMMON_RATE, res_type="soxr_hq")
            _as_librosa(resampled, expected)
            assert resampled.dtype == np.float32
        padded = np.concatenate([resampled, np.zeros(mfcc.N_FFT + 9 * mfcc.HOP, dtype=np.float32)])
        spectrum = mfcc.stft(padded)
        expected = librosa.stft(padded, n_fft=mfcc.N_FFT, hop_length=mfcc.HOP, center=False)
        _as_librosa(spectrum, expected)
        assert spectrum.dtype == expected.dtype
        power, mel = mfcc.band_powers(wave, rate)
        _as_librosa(mfcc.power_to_db(mel), librosa.power_to_db(mel, ref=1.0, amin=1e-10,
                                                                                  top_db=None))
        _as_librosa(
            mfcc.mfcc_trajectory(wave, rate, drop_c0=False, mean_normalise=False, variance_normalise=False,
                                 trim=False),
            librosa.feature.mfcc(S=librosa.power_to_db(mel, ref=1.0, amin=1e-10, top_db=None), n_mfcc=13).T)
    for n_mels in (13, 24, 40, 64):
        expected = librosa.filters.mel(sr=mfcc.COMMON_RATE, n_fft=mfcc.N_FFT, n_mels=n_mels, fmin=20.0,
                                       fmax=mfcc.FMAX)
        _as_librosa(mfcc.mel_filters(n_mels), expected)
        assert mfcc.mel_filters(n_mels).dtype == expected.dtype


def test_the_room_s_filters_are_scipy_s():
    """The room noise's low-pass and the reverberation's convolution give what scipy.signal's lfilter and
    fftconvolve give (the same operations; to rounding here, so that a new SciPy or NumPy build cannot fail
    this), for sizes from one sample up, a float32 wave against a float64 response as the synthesizer has."""
    from scipy.signal import fftconvolve, lfilter

    from imitlang.speech.sound import one_pole_lowpass
    from imitlang.speech.sources import convolve

    rng = np.random.default_rng(6)
    for _ in range(60):
        x = rng.standard_normal(int(rng.integers(1, 30000)))
        np.testing.assert_allclose(one_pole_lowpass(x, 0.95), lfilter([1.0 - 0.95], [1.0, -0.95], x),
                                   rtol=1e-12, atol=1e-12)
        wave = (0.3 * rng.standard_normal(int(rng.integers(1, 30000)))).astype(np.float32)
        response = rng.standard_normal(int(rng.integers(1, 4000)))
        expected = fftconvolve(wave, response)
        np.testing.assert_allclose(convolve(wave, response), expected, rtol=0,
                                   atol=1e-12 * np.abs(expected).max())
    assert convolve(np.zeros(0), np.ones(3)).size == 0


def test_hearing_does_not_import_librosa():
    """A process that hears (the encoder learning prototypes, a synthesized utterance in its room) imports
    neither librosa, whose import compiles numba functions, nor scipy.signal, slow to import."""
    import subprocess
    import sys

    code = ("import sys, numpy as np\n"
            "from imitlang.speech.prototypes import SpeechEncoder, warm_up\n"
            "from imitlang.speech.sound import Sound\n"
            "warm_up()\n"
            "rng = np.random.default_rng(0)\n"
            "SpeechEncoder().fit([Sound(rng.normal(0, .1, 8000).astype(np.float32), 8000) for _ in range(6)], rng)\n"
            "from imitlang.speech.sources import SynthesizerSource\n"
            "SynthesizerSource(cache=False).utterance('flower', rng)\n"
            "print(sorted(m for m in sys.modules if m.split('.')[0] in ('librosa', 'scipy.signal')))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    assert out.stdout.strip() == "[]", out.stdout


def test_band_powers_are_librosas_melspectrogram_exactly():
    """The cached filter bank gives what librosa.feature.melspectrogram gives, bit for bit."""
    import librosa

    from imitlang.speech.mfcc import COMMON_RATE, FMAX, band_powers

    rng = np.random.default_rng(3)
    for rate, n_mels in [(8000, 24), (22050, 40), (16000, 24)]:
        wave = rng.normal(size=rate // 2).astype(np.float32)
        power, mel = band_powers(wave, rate, n_mels)
        expected = librosa.feature.melspectrogram(S=power, sr=COMMON_RATE, n_mels=n_mels, fmin=20.0, fmax=FMAX)
        np.testing.assert_array_equal(mel, expected)
