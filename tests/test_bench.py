"""The benchmark's peer computes the same DTW as ours, so its ratio compares like with like."""

import numpy as np

from imitlang.bench import python_dtw
from imitlang.speech.dtw import dtw_distance


def test_python_peer_matches_dtw_distance():
    rng = np.random.default_rng(0)
    for n, m in [(5, 9), (12, 7), (20, 20)]:
        x, y = rng.normal(size=(n, 4)), rng.normal(size=(m, 4))
        assert abs(python_dtw(x, y) - dtw_distance(x, y)) < 1e-9
