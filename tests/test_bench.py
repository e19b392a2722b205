"""``imitlang bench`` measures what the performance issue names, against its peers, in one run."""

import json
import subprocess
import sys

import numpy as np
import pytest
from deployment import ENV, ROOT

KEYS = {"grouping_paper2010_ms", "grouping_scaling", "grouping_exponent", "ilogmr_tick_ms", "local_fit_ms",
        "local_fit_vs_gmr_speedup", "local_fit_vs_gmr_error_ratio", "dtw_pair_ms", "dtw_vs_dtaidistance_ratio",
        "speech_encode_ms", "evaluate_seed_s", "run_seed0_s", "incremental_add_ms", "grouping_ms"}


@pytest.mark.slow
def test_local_data_sets_leave_the_demonstration_out():
    from imitlang.evaluation.bench import _learned_paper2010, local_data_sets

    learner = _learned_paper2010()
    for samples, query, truth in local_data_sets(learner, 20, np.random.default_rng(0)):
        assert samples.shape == (learner.config.n_neighbours, len(query) + 3)
        # the query's own sample is not among the local data (its demonstration was left out)
        assert not np.any(np.all(np.isclose(samples, np.concatenate([query, truth])), axis=1))


@pytest.mark.slow
def test_quick_bench_writes_every_number_and_the_plot(tmp_path):
    out, png = tmp_path / "bench.json", tmp_path / "scaling.png"
    done = subprocess.run([sys.executable, "-m", "imitlang", "bench", "--quick", "--json", str(out),
                           "--plot", str(png)], cwd=ROOT, env=ENV, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    results = json.loads(out.read_text())
    assert KEYS <= set(results)
    assert [r["demos"] for r in results["grouping_scaling"]] == [20, 40, 80]
    assert all(r["ari"] == 1.0 for r in results["grouping_scaling"])
    for key in KEYS - {"grouping_scaling", "run_seed0_s"}:
        assert results[key] > 0, key
    assert "dtaidistance" in done.stdout and "gmr" in done.stdout
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
