"""``imitlang bench`` measures what the performance issue names, against its peers, in one run."""

import json
import subprocess
import sys

import numpy as np
import pytest
from deployment import ENV, ROOT

KEYS = {"grouping_paper2010_ms", "grouping_scaling", "grouping_exponent", "ilogmr_tick_ms", "local_fit_ms",
        "local_fit_vs_gmr_speedup", "local_fit_vs_gmr_error_ratio", "dtw_pair_ms", "dtw_vs_dtaidistance_ratio",
        "speech_encode_ms", "evaluate_seed_s", "run_seed0_s", "incremental_add_ms", "grouping_ms", "pairs_add_ms",
        "pairs_scratch_ms", "pairs_add_vs_scratch", "grouping_exponents", "pairs_exponents", "evaluate_seed_cold_s",
        "run_seed0_phases_s"}


@pytest.mark.slow
def test_local_data_sets_leave_the_demonstration_out():
    from imitlang.evaluation.bench import _learned_paper2010, local_data_sets

    learner = _learned_paper2010()
    for samples, query, truth in local_data_sets(learner, 20, np.random.default_rng(0)):
        assert samples.shape == (learner.config.n_neighbours, len(query) + 3)
        # the query's own sample is not among the local data (its demonstration was left out)
        assert not np.any(np.all(np.isclose(samples, np.concatenate([query, truth])), axis=1))


def test_tiny_bench_writes_every_number_and_the_plot(tmp_path):
    """The bench's keys, its table and its plot (``--tiny``: the least work; its numbers are not checked)."""
    out, png = tmp_path / "bench.json", tmp_path / "scaling.png"
    done = subprocess.run([sys.executable, "-m", "imitlang", "bench", "--tiny", "--json", str(out),
                           "--plot", str(png)], cwd=ROOT, env=ENV, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    results = json.loads(out.read_text())
    assert KEYS <= set(results)
    rows = results["grouping_scaling"]
    assert [(r["set"], r["demos"]) for r in rows] == [("paper2010", 20), ("paper2010", 60), ("paper2010", 130),
                                                     ("random12", 24), ("random12", 60), ("random12", 132)]
    for r in rows:  # every pair up to 100 demonstrations, a sparse graph above, in less memory than the matrix
        everyone = r["demos"] * (r["demos"] - 1) // 2
        assert r["pairs"] == everyone if r["demos"] <= 100 else r["pairs"] < everyone, r
        assert r["memory_bytes"] < r["dense_memory_bytes"] or r["demos"] <= 100, r
        assert (r["ms"] is None) == (r["ari"] is None) != (r["predicted_s"] is None), r
    assert all(r["ari"] == 1.0 for r in rows if r["set"] == "paper2010" and r["ari"] is not None)
    for key in KEYS - {"grouping_scaling", "run_seed0_s", "run_seed0_phases_s", "grouping_exponents",
                       "pairs_exponents"}:
        assert results[key] > 0, key
    assert results["run_seed0_s"] is None and results["run_seed0_phases_s"] is None  # not run by --tiny
    assert set(results["pairs_exponents"]) == {"paper2010", "random12"}
    assert "dtaidistance" in done.stdout and "gmr" in done.stdout and "its sounds cached" in done.stdout
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
