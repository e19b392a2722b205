"""The results records (imitlang.evaluation.records): the files they read and write, and the docs' field list."""

import json
import math
from pathlib import Path

import pytest

from imitlang.evaluation.records import (
    MODELS,
    EpisodeRecord,
    FailedRun,
    ResultsFile,
    RunEpisodeRecord,
    RunRecord,
    SeedRecord,
    read_json,
    records_markdown,
    write_json,
)
from imitlang.io.protocol import EpisodeScore

ROOT = Path(__file__).resolve().parents[1]
#: Written before the records were models, by ``imitlang evaluate --scenario SHORT --seeds 0-1 --speech oracle``
#: and ``imitlang run --scenario SHORT --seed 0 --speech oracle`` (SHORT: paper2010 with one scene per task).
BEFORE = {ResultsFile: ROOT / "tests" / "data" / "evaluate-before-models.json",
          RunRecord: ROOT / "tests" / "data" / "run-before-models.json"}


@pytest.mark.parametrize("model", list(BEFORE), ids=lambda m: m.__name__)
def test_a_file_written_before_the_models_reads_and_is_written_back_the_same(model, tmp_path):
    record = read_json(model, BEFORE[model])
    before = json.loads(BEFORE[model].read_text())
    again = json.loads(write_json(tmp_path / "again.json", record).read_text())
    added = {name for name, field in model.model_fields.items() if not field.is_required()} - set(before)
    assert {key: value for key, value in again.items() if key not in added} == before  # fields added later: defaults
    assert all(again[name] == model.model_fields[name].default for name in added)


def _episode(error: float) -> EpisodeRecord:
    return EpisodeRecord(episode=0, task="a", selected_task=None, selection_correct=False, framing="object",
                         ticks=600, reproduction_error=error, laps=0.0, success=False)


def test_an_episode_that_never_reached_its_shape_is_written_as_infinity_and_read_back(tmp_path):
    path = write_json(tmp_path / "e.json", _episode(math.inf))
    assert '"reproduction_error": Infinity' in path.read_text()
    assert read_json(EpisodeRecord, path).reproduction_error == math.inf


def test_the_published_score_of_an_episode_is_its_record_with_no_infinity():
    done = RunEpisodeRecord(**dict(_episode(math.inf)), attempts=2)
    score = done.score()
    assert isinstance(score, EpisodeScore) and score.reproduction_error is None and score.attempts == 2
    assert set(EpisodeScore.model_fields) == set(RunEpisodeRecord.model_fields)
    assert RunEpisodeRecord(**dict(_episode(0.5)), attempts=1).score().reproduction_error == 0.5


def test_a_failed_run_keeps_its_finished_episodes(tmp_path):
    failed = FailedRun(status="failed", reason="the robot has been gone for more than 4 s", seed=0, run_id="r",
                       episodes=[RunEpisodeRecord(**dict(_episode(0.1)), attempts=1)])
    path = write_json(tmp_path / "failed.json", failed)
    assert list(json.loads(path.read_text())) == ["status", "reason", "seed", "run_id", "episodes"]
    assert read_json(FailedRun, path) == failed
    with pytest.raises(ValueError, match="failed.json: not a RunRecord"):
        read_json(RunRecord, path)


def test_a_file_with_a_key_the_record_does_not_have_is_refused_naming_the_file_and_the_key(tmp_path):
    data = json.loads(BEFORE[ResultsFile].read_text())
    data["seeds"][0]["selections"] = 3
    path = tmp_path / "odd.json"
    path.write_text(json.dumps(data))
    with pytest.raises(ValueError, match=r"odd.json: not a ResultsFile.*selections"):
        read_json(ResultsFile, path)


def test_a_run_record_is_a_seed_record_with_the_runs_own_fields():
    assert set(SeedRecord.model_fields) < set(RunRecord.model_fields)
    assert list(RunRecord.model_fields)[:len(SeedRecord.model_fields)] == list(SeedRecord.model_fields)


def test_every_field_is_described_and_the_docs_carry_the_generated_list():
    block = records_markdown()
    for model in MODELS:
        for name, field in model.model_fields.items():
            assert field.description, f"{model.__name__}.{name}"
    doc = (ROOT / "docs" / "results.md").read_text()
    assert block in doc, "run: python -m imitlang.evaluation.records docs/results.md"
