"""The results records, defined once: what ``imitlang evaluate`` and ``imitlang run`` write.

A seed's record (:class:`SeedRecord`, with one :class:`TaskRecord` per true
task and one :class:`EpisodeRecord` per reproduction scene) is made by
:func:`imitlang.evaluation.scoring.seed_record`, the same for the
in-process and the distributed run; :class:`Summary` totals records over
seeds (:func:`imitlang.evaluation.results.summarize`). ``imitlang evaluate
--json`` writes a :class:`ResultsFile`; ``imitlang run`` (the demonstrator
service) writes a :class:`RunRecord`, or a :class:`FailedRun` when the run
could not finish.

Every field has its description here; the field list of
``docs/results.md`` is generated from these models
(:func:`records_markdown`; refresh it with ``python -m
imitlang.evaluation.records docs/results.md``). The files are plain JSON
as :func:`write_json` writes it (``Infinity`` for a path that never reached
its shape), and keep the keys and the order of the dictionaries they were
before the models.
"""

from __future__ import annotations

import json
import re
import types
import typing
from pathlib import Path
from typing import Any, Literal, TypeVar, Union

from pydantic import BaseModel, ConfigDict, Field

from imitlang.io.atomic import write_atomically
from imitlang.io.protocol import EpisodeScore, ProcessInfo

__all__ = [
    "Record", "TaskRecord", "EpisodeRecord", "SeedRecord", "EvaluatedSeed", "Summary", "ResultsFile",
    "RunEpisodeRecord", "RunRecord", "FailedRun", "MODELS", "write_json", "read_json", "records_markdown",
]


class Record(BaseModel):
    """Base of every results record: unknown fields are an error."""

    model_config = ConfigDict(extra="forbid", defer_build=True)


class TaskRecord(Record):
    """How one true task was learned, judged on the found task holding most of its demonstrations."""

    task: str = Field(description="the true task's name")
    found_task: int = Field(description="the found task holding most of its demonstrations")
    framing: str = Field(description="that found task's framing")
    framing_correct: bool = Field(description="the framing is the scenario's for the true task")
    speech_relevance: float = Field(
        description="that found task's speech relevance: how much what is said decides its selection "
                    "(`LearnedTask.speech_relevance`), rounded to 4 places")
    speech_triggers: bool = Field(description="the learner's verdict: speech triggers that found task")
    speech_relevance_correct: bool = Field(
        description="the verdict matches the scenario (a trigger word, or none)")


class EpisodeRecord(Record):
    """One reproduction scene: the learner's choice and how its reproduction went."""

    episode: int = Field(description="the scene's number, from 0")
    task: str = Field(description="the true task the scene was set for")
    selected_task: str | None = Field(
        description="the true task the learner's choice stands for (the true task most of its members belong "
                    "to); null for a found task with no member")
    selection_correct: bool = Field(description="`selected_task` is `task`")
    framing: str = Field(description="the framing of the learner's choice")
    ticks: int = Field(description="control ticks until the episode ended")
    reproduction_error: float = Field(
        description="median distance of the path to the ideal outline after reaching it, in shape radii "
                    "(`Infinity` when the path never reached the shape)")
    laps: float = Field(
        description="how far the path went along the shape after reaching it: signed laps (winding or "
                    "progress along the outline, positive in the tracing direction) or, for an open stroke, "
                    "the fraction of it reached; rounded to 3 places")
    success: bool = Field(description="the reproduction succeeds (`imitlang.evaluation.metrics.reproduction_quality`)")


class SeedRecord(Record):
    """The results of one seed, the same for ``imitlang evaluate`` and ``imitlang run``."""

    seed: int = Field(description="the seed")
    tasks_found: int = Field(
        description="candidate tasks that are some demonstration's most probable one: those with a member of "
                    "membership > 0.5 (paper, fig. 2), plus the candidate of any demonstration that joined no "
                    "task; in the `default` variant unsettled fragments nearer each other than any settled task "
                    "count as one (`grouping.join_fragments`)")
    ari: float = Field(description="adjusted Rand index of the found grouping against the true tasks")
    certain_fraction: float = Field(description="fraction of the memberships above 0.95 or below 0.005")
    framings_correct: int = Field(
        description="true tasks whose found task (the one holding most of their demonstrations) has the "
                    "scenario's framing")
    framings_total: int = Field(description="true tasks")
    speech_relevance_correct: int = Field(
        description="true tasks for which the learner's verdict \"speech triggers this task\" matches the "
                    "scenario (a trigger word or none)")
    speech_relevance_total: int = Field(description="true tasks")
    selection_correct: int = Field(description="reproduction scenes whose selected task is the scene's task")
    selection_total: int = Field(description="reproduction scenes")
    reproduction_success: int = Field(description="reproductions that succeed")
    reproduction_total: int = Field(description="reproduction scenes")
    reproduction_error_median: float | None = Field(
        description="median over the scenes of the reproduction error, in shape radii (`Infinity` when a "
                    "path never reached its shape; null without scenes)")
    tasks: list[TaskRecord] = Field(description="per true task, in the scenario's order")
    episodes: list[EpisodeRecord] = Field(description="per reproduction scene, in order")


class EvaluatedSeed(SeedRecord):
    """A seed of ``imitlang evaluate``'s results file: the seed's record and what was heard."""

    trigger_words: list[str] = Field(description="the scenario's trigger words")
    speech_source: dict[str, Any] = Field(
        description="the hearing's description (`Hearing.description()`): as `speech` of the file, for this seed")


class Summary(Record):
    """Totals and rates over seeds (:func:`imitlang.evaluation.results.summarize`)."""

    seeds: int = Field(description="seeds")
    perfect_grouping_seeds: int = Field(
        description="seeds grouped perfectly: as many tasks found as the scenario has, with ARI = 1")
    mean_ari: float = Field(description="mean ARI over the seeds")
    mean_certain_fraction: float = Field(description="mean certain fraction over the seeds")
    framings_correct_in_perfect_seeds: float | None = Field(
        description="framing rate over the perfectly grouped seeds (null when there is none)")
    framing_rate: float = Field(description="true tasks with the right framing, over all seeds")
    speech_relevance_rate: float = Field(description="true tasks with the right speech verdict, over all seeds")
    speech_relevance_rate_in_perfect_seeds: float | None = Field(
        description="the same over the perfectly grouped seeds only (a seed where two tasks merged cannot be "
                    "right for both); null when there is none")
    selection_rate: float = Field(description="scenes whose selected task is right, over all seeds (NaN without "
                                              "scenes)")
    selection_rate_in_perfect_seeds: float | None = Field(
        description="the same over the perfectly grouped seeds only; null when there is none")
    reproduction_rate: float = Field(description="reproductions that succeed, over all seeds (NaN without scenes)")
    reproduction_rate_per_task: dict[str, float] = Field(
        description="reproductions that succeed, per true task (sorted by name)")


class ResultsFile(Record):
    """What ``imitlang evaluate ... --json OUT.json`` writes."""

    scenario: str = Field(description="the scenario's name")
    variant: str = Field(description="the learner variant: `default` or `paper`")
    method: str = Field(description="how the learner grouped: `grouping` (II-C) or a baseline (`--method`)")
    incremental: bool = Field(description="the demonstrations arrived one at a time (`--incremental`)")
    speech: dict[str, Any] = Field(
        description="where the sounds came from: `{\"kind\": \"oracle\", \"ablation\": true, ...}` for the "
                    "label-derived ablation, or `{\"kind\": \"audio\", \"source\": {...}, \"k\": 3, "
                    "\"prototype_medoid_words\": [...], ...}` where `source` names the synthesizer and its "
                    "settings, or the directory and the speakers used")
    seeds: list[EvaluatedSeed] = Field(description="one record per seed, in the order of `--seeds`")
    summary: Summary = Field(description="totals over the seeds")


class RunEpisodeRecord(EpisodeRecord):
    """A reproduction scene of the distributed run: the episode's record and how often it was run."""

    attempts: int = Field(ge=1, description="times the episode was run: 2 or more when a fault interrupted it "
                                            "and it was redone")

    def score(self) -> EpisodeScore:
        """The message published on ``score/<episode>`` (JSON has no infinity: an error never reached is null)."""
        error = self.reproduction_error
        return EpisodeScore(**{**self.model_dump(), "reproduction_error": error if abs(error) < float("inf")
                               else None})


class RunRecord(SeedRecord):
    """What the demonstrator service (``imitlang run``) writes when the run is complete."""

    episodes: list[RunEpisodeRecord] = Field(description="per reproduction scene, in order")
    status: Literal["complete"] = Field(description="`complete`")
    episodes_redone: int = Field(description="episodes run more than once (`attempts` > 1)")
    moments: dict[str, float] = Field({}, description="when (Unix time) each part of the run began, as the "
                                                     "demonstrator saw it: `teaching` (the setup sent), `grouping` "
                                                     "(the grouping asked for), `reproduction` (the grouping "
                                                     "received), `write_out` (the last episode scored)")
    requests_asked_again: int = Field(0, description="the demonstrator's requests asked again after a timeout or "
                                                     "no answer (tries beyond each request's first; the log has "
                                                     "each with its deadline)")
    speech_source: dict[str, Any] = Field(description="the hearing's description, as `speech` of `evaluate`'s file")
    labels: list[int] = Field(description="found task of each demonstration, in the order the learner took them")
    truth: list[str] = Field(description="true task of each demonstration, in the same order")
    run_id: str = Field(description="the run's id (the keys' `imitlang/<run-id>/` prefix)")
    scenario: str = Field(description="the scenario's name")
    variant: str = Field(description="the learner variant")
    processes: list[ProcessInfo] = Field(description="the processes of the run: role, pid and host of each")


class FailedRun(Record):
    """What the demonstrator service writes when the run could not finish (its exit status is then 1), or was
    interrupted (SIGINT or SIGTERM of ``imitlang run``, whose exit status is then 130)."""

    status: Literal["failed", "interrupted"] = Field(
        description="`failed` (a fault ended it) or `interrupted` (SIGINT or SIGTERM)")
    reason: str = Field(description="why: a role gone past its grace period, a request never answered, the signal, "
                                    "...")
    seed: int = Field(description="the seed")
    run_id: str = Field(description="the run's id")
    episodes: list[RunEpisodeRecord] = Field(description="every episode finished before the failure")


#: The records, in the order ``docs/results.md`` lists them.
MODELS: tuple[type[Record], ...] = (ResultsFile, SeedRecord, TaskRecord, EpisodeRecord, EvaluatedSeed, Summary,
                                    RunRecord, RunEpisodeRecord, FailedRun)

R = TypeVar("R", bound=BaseModel)


def write_json(path: str | Path, record: BaseModel) -> Path:
    """Write a record as indented JSON (``Infinity`` and ``NaN`` as Python's ``json`` writes them).

    Written whole or not at all (a temporary file renamed over ``path``): a
    process killed while writing leaves the previous file or none.
    """
    return write_atomically(path, (json.dumps(record.model_dump(), indent=2, default=float) + "\n").encode())


def read_json(model: type[R], path: str | Path) -> R:
    """Read a results file as ``model``.

    Raises
    ------
    ValueError
        Naming the file and what in it does not fit the model.
    """
    try:
        return model.model_validate(json.loads(Path(path).read_text()))
    except (json.JSONDecodeError, ValueError) as exc:
        first = str(exc).splitlines()
        raise ValueError(f"{path}: not a {model.__name__}: {' '.join(first[:3])}") from None


# --------------------------------------------------------------------- the field list of docs/results.md

RECORDS_BEGIN = "<!-- records:begin (generated by `python -m imitlang.evaluation.records docs/results.md`) -->"
RECORDS_END = "<!-- records:end -->"


def _type_name(annotation) -> str:
    """A field's type as the docs say it: ``int``, ``float or null``, ``list of TaskRecord``, ..."""
    origin, args = typing.get_origin(annotation), typing.get_args(annotation)
    if origin in (Union, types.UnionType):
        return " or ".join("null" if a is type(None) else _type_name(a) for a in args)
    if origin is list:
        return f"list of {_type_name(args[0])}"
    if origin is dict:
        return "object" if args[1] is Any else f"object of {_type_name(args[1])}"
    if origin is Literal:
        return " or ".join(f"`{json.dumps(a)}`" for a in args)
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):  # a record here, or a message
        name = annotation.__name__
        return f"[{name}](#{name.lower()})" if annotation in MODELS else f"[{name}](protocol.md)"
    return {bool: "boolean", str: "string"}.get(annotation, getattr(annotation, "__name__", str(annotation)))


def _table(model: type[Record]) -> list[str]:
    parent = next(b for b in model.__mro__[1:] if issubclass(b, BaseModel))
    inherited = parent.model_fields
    own = [name for name, field in model.model_fields.items() if name not in inherited
           or (inherited[name].annotation, inherited[name].description) != (field.annotation, field.description)]
    summary = re.sub(r":(?:func|class|mod|meth):`~?", "`", " ".join(model.__doc__.split())).replace("``", "`")
    lines = [f"### {model.__name__}", "", summary]
    if parent is not Record:
        lines[-1] += f" Every field of [{parent.__name__}](#{parent.__name__.lower()}), and:"
    lines += ["", "| key | type | meaning |", "|---|---|---|"]
    for name in own:
        field = model.model_fields[name]
        lines.append(f"| `{name}` | {_type_name(field.annotation)} | {field.description} |")
    return lines


def records_markdown() -> str:
    """The field list of every record, as the generated block of ``docs/results.md``."""
    lines = [RECORDS_BEGIN]
    for model in MODELS:
        lines += [""] + _table(model)
    return "\n".join(lines + ["", RECORDS_END])


if __name__ == "__main__":  # print, or with a path, refresh the block in docs/results.md
    import sys

    if len(sys.argv) > 1:
        doc = Path(sys.argv[1])
        text = doc.read_text()
        start, end = text.index(RECORDS_BEGIN), text.index(RECORDS_END) + len(RECORDS_END)
        doc.write_text(text[:start] + records_markdown() + text[end:])
    else:
        print(records_markdown())
