"""The paper's experiment end to end, over several seeds, through the command line."""

import pytest

from imitlang.cli import main
from imitlang.evaluation.records import ResultsFile, read_json


def _evaluate(tmp_path, *args) -> ResultsFile:
    """``imitlang evaluate ... --json``, its file read as the record it must be."""
    out = tmp_path / "results.json"
    assert main(["evaluate", "--scenario", "paper2010", *args, "--json", str(out)]) == 0
    return read_json(ResultsFile, out)


@pytest.mark.slow
def test_default_variant_over_four_seeds(tmp_path):
    results = _evaluate(tmp_path, "--seeds", "0-3", "--speech", "oracle")
    assert results.variant == "default" and results.speech["kind"] == "oracle"
    assert results.speech["ablation"] is True
    seeds = results.seeds
    assert [s.seed for s in seeds] == [0, 1, 2, 3]
    perfect = [s for s in seeds if s.ari == 1.0 and s.tasks_found == 5]
    assert len(perfect) >= 3
    for s in perfect:
        assert s.framings_correct == 5
        assert s.speech_relevance_correct == 5  # speech matters for a, b, c and not for d, e
    total = lambda k: sum(getattr(s, k) for s in seeds)  # noqa: E731
    # The thresholds over 20 seeds are 98 % and 90 %; these 4 seeds measured 80/80 and 80/80.
    assert total("selection_correct") >= 0.975 * total("selection_total")
    assert total("reproduction_success") >= 0.9 * total("reproduction_total")
    assert results.summary.selection_rate_in_perfect_seeds >= 0.975
    assert results.summary.seeds == 4


@pytest.mark.slow
def test_paper_variant_runs_and_reports(tmp_path, capsys):
    results = _evaluate(tmp_path, "--seeds", "0-1", "--speech", "oracle", "--variant", "paper")
    assert results.variant == "paper"
    assert len(results.seeds) == 2
    printed = capsys.readouterr().out
    assert "ORACLE ablation" in printed and "perfect grouping" in printed


@pytest.mark.slow
def test_audio_from_the_synthesizer(tmp_path):
    results = _evaluate(tmp_path, "--seeds", "0-1")
    assert results.speech["kind"] == "audio"
    assert results.speech["source"]["kind"] == "synthesizer"
    for s in results.seeds:
        assert s.ari == 1.0 and s.tasks_found == 5  # grouping never uses speech


@pytest.mark.slow
@pytest.mark.parametrize("held_out", [False, True], ids=["all-speakers", "held-out-speakers"])
def test_fsdd_digits_meet_the_learner_thresholds(tmp_path, fsdd, held_out):
    # Issue 3's commands: real speech of four speakers, digits 1, 5, 9 as the trigger words, and
    # the learner issue's thresholds. Measured on these seeds: 10/10 perfect, speech relevance
    # 100 %, selection 98.5 % (all speakers) and 99.5 % (prototypes from jackson and nicolas only).
    args = ["--seeds", "0-9", "--speech-dir", str(fsdd), "--trigger-words", "1,5,9"]
    if held_out:
        args += ["--prototype-speakers", "jackson,nicolas"]
    results = _evaluate(tmp_path, *args)
    assert results.speech["kind"] == "audio" and results.speech["source"]["kind"] == "directory"
    seeds = results.seeds
    perfect = [s for s in seeds if s.ari == 1.0 and s.tasks_found == 5]
    assert len(perfect) >= 9  # 19 of 20 in the learner issue
    for s in perfect:
        assert s.framings_correct == 5
    total = lambda k: sum(getattr(s, k) for s in seeds)  # noqa: E731
    assert total("speech_relevance_correct") == total("speech_relevance_total")
    assert total("selection_correct") >= 0.98 * total("selection_total")
    assert total("reproduction_success") >= 0.9 * total("reproduction_total")
    assert min(results.summary.reproduction_rate_per_task.values()) >= 0.9  # every task included


def test_a_trigger_word_missing_from_the_speech_dir_lists_the_words_there(tmp_path, capsys):
    import numpy as np
    import soundfile

    rng = np.random.default_rng(0)
    for word in ("apple", "river"):
        for take in range(3):
            soundfile.write(tmp_path / f"{word}_anna_{take}.wav", 0.1 * rng.standard_normal(4000), 8000)
    code = main(["evaluate", "--seeds", "0", "--speech-dir", str(tmp_path), "--trigger-words", "apple,5,9"])
    assert code == 2
    err = capsys.readouterr().err
    assert "['5', '9']" in err and "apple" in err and "river" in err
