"""``imitlang bench``: the speeds that matter, measured and printed.

- speech: encoding one utterance after warm-up (MFCC plus DTW to the k
  prototypes), with the synthesizer's settings and with the recorded-speech
  settings (MFCC and PLP cepstra, :attr:`WavDirectorySource.encoder_options`,
  fitted on the same synthesized environment, so no recordings are needed),
  against the naive peer: a pure-Python DTW double loop on the same MFCC
  trajectories;
- ILO-GMR: one control tick (N nearest samples, EM for M Gaussians, GMR);
- grouping: the 50 steps over the paper's 20 demonstrations, with the
  policy differences.

Every number is a median over repetitions on this machine; nothing is
asserted. The speech issue's target is "a few milliseconds" per utterance.
"""

from __future__ import annotations

import time

import numpy as np

__all__ = ["python_dtw", "run_bench"]


def python_dtw(x: np.ndarray, y: np.ndarray) -> float:
    """DTW as a pure-Python double loop (the peer), same steps and normalisation
    as :func:`imitlang.speech.dtw.dtw_distance` (diagonal step weight 2, divided
    by ``n + m``)."""
    n, m = len(x), len(y)
    cost = np.sqrt(((x[:, None, :] - y[None, :, :]) ** 2).sum(axis=2)).tolist()
    inf = float("inf")
    acc = [[inf] * (m + 1) for _ in range(n + 1)]
    for i in range(1, n + 1):
        row, prev, c = acc[i], acc[i - 1], cost[i - 1]
        for j in range(1, m + 1):
            d = c[j - 1]
            if i == j == 1:
                row[j] = d  # the first cell is its own cost, as in librosa
            else:
                row[j] = min(prev[j - 1] + 2 * d, prev[j] + d, row[j - 1] + d)
    return acc[n][m] / (n + m)


def _median_time(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return float(np.median(times))


def bench_speech(rng: np.random.Generator, repeat: int) -> dict:
    from .hearing import AudioHearing
    from .speech.dtw import dtw_distance
    from .speech.mfcc import mfcc_trajectory
    from .speech.prototypes import SpeechEncoder
    from .speech.sources import WavDirectorySource, make_source

    words = ["flower", "triangle", "point"]
    source = make_source("synthesizer")
    hearing = AudioHearing(source, words)
    hearing.hear_demonstrations([], rng)
    sounds = [source.utterance(words[i % 3], rng) for i in range(repeat)]
    encoder = hearing.encoder
    encoder.encode(sounds[0])  # warm-up: numba compilation or cache load
    it = iter(sounds)
    ours = _median_time(lambda: encoder.encode(next(it)), repeat)
    recorded = SpeechEncoder(k=encoder.k, **WavDirectorySource.encoder_options)
    recorded.fit(hearing.environment, rng)
    recorded.encode(sounds[0])
    it = iter(sounds)
    ours_recorded = _median_time(lambda: recorded.encode(next(it)), repeat)
    a = mfcc_trajectory(sounds[0].wave, sounds[0].sample_rate)
    b = mfcc_trajectory(sounds[1].wave, sounds[1].sample_rate)
    dtw_ours = _median_time(lambda: dtw_distance(a, b), repeat)
    dtw_peer = _median_time(lambda: python_dtw(a, b), max(3, repeat // 10))
    return {"encode_ms": 1e3 * ours, "encode_recorded_ms": 1e3 * ours_recorded,
            "dtw_ms": 1e3 * dtw_ours, "dtw_python_ms": 1e3 * dtw_peer,
            "dtw_speedup": dtw_peer / dtw_ours, "frames": (len(a), len(b))}


def bench_learner(rng: np.random.Generator, repeat: int) -> dict:
    from .dataset import make_demonstrations
    from .grouping import group
    from .hearing import OracleHearing
    from .learner import Learner, learner_config
    from .scenario import load_scenario
    from .seeds import SeedStreams

    scenario = load_scenario("paper2010")
    demos, _ = make_demonstrations(scenario, OracleHearing(scenario.trigger_words), SeedStreams.from_seed(0))
    config = learner_config("default")
    grouping = _median_time(lambda: group(demos, config.grouping, np.random.default_rng(0)), max(1, repeat // 20))
    learner = Learner(config, rng)
    for d in demos:
        learner.add_demonstration(d)
    learner.learn()
    policy = learner.policy(0)
    states = [(policy.hand[i], np.zeros(2), demos[learner.tasks[0].members[0]].object_position)
              for i in rng.integers(len(policy.hand), size=repeat)]
    it = iter(states)
    tick = _median_time(lambda: policy.step(*next(it)), repeat)
    return {"grouping_s": grouping, "ilogmr_tick_ms": 1e3 * tick}


def run_bench(repeat: int = 100, seed: int = 0) -> dict:
    """Run every benchmark; returns the numbers and prints a table."""
    rng = np.random.default_rng(seed)
    speech = bench_speech(rng, repeat)
    learner = bench_learner(rng, repeat)
    print(f"speech encode, one utterance (MFCC + DTW to k prototypes): {speech['encode_ms']:8.2f} ms")
    print(f"  the same, recorded-speech settings (MFCC + PLP):      {speech['encode_recorded_ms']:8.2f} ms")
    print(f"DTW {speech['frames'][0]}x{speech['frames'][1]} frames, librosa (numba):       {speech['dtw_ms']:8.3f} ms")
    print(f"DTW, same, pure-Python double loop (peer):        {speech['dtw_python_ms']:8.3f} ms"
          f"   ratio {speech['dtw_speedup']:.0f}x")
    print(f"ILO-GMR control tick (N=30, M=2, EM + GMR):       {learner['ilogmr_tick_ms']:8.2f} ms")
    print(f"grouping, 20 demonstrations, 50 steps:            {learner['grouping_s']:8.2f} s")
    return {**speech, **learner}
