"""Scenario files: the task set a demonstrator teaches, validated with pydantic.

A scenario names the tasks (shape, frame, direction, trigger word, object
region), where the hand starts, how many demonstrations each task gets, the
demonstrator's noise and where the speech comes from. The paper's experiment
(section III-A) is the built-in scenario ``paper2010``; a user copies it with
``imitlang scenario show paper2010 > mine.json``, edits it, and passes it back
with ``--scenario mine.json``.
"""

from __future__ import annotations

import json
from importlib import resources
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

__all__ = [
    "Region",
    "TaskSpec",
    "DemonstratorNoise",
    "SpeechSpec",
    "Scenario",
    "ScenarioError",
    "load_scenario",
    "builtin_scenarios",
]


class ScenarioError(ValueError):
    """A scenario file that cannot be used; the message names the problem."""


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, defer_build=True)


class Region(_Strict):
    """An axis-aligned box ``x[0] < x < x[1]``, ``y[0] < y < y[1]``."""

    x: tuple[float, float]
    y: tuple[float, float]

    @field_validator("x", "y")
    @classmethod
    def _ordered(cls, value: tuple[float, float]) -> tuple[float, float]:
        if not value[0] < value[1]:
            raise ValueError(f"lower bound {value[0]} must be below upper bound {value[1]}")
        return value


class TaskSpec(_Strict):
    """One task of the scenario.

    The shape is defined in the task's frame: ``frame="absolute"`` places it
    at ``center`` on the table (framing 1 of the paper), ``frame="object"``
    places it at ``center`` relative to the object (framing 2). A cyclic
    shape is drawn round and round; an open one (``open``) is traced once
    from its start point to its end point, like a letter: the first
    ``extent`` of its outline. What triggers the task is what its
    demonstrations have in common and the others do not: its trigger word,
    its object region, or where the hand starts (``hand_start``, the
    scenario's region when null).
    """

    name: str = Field(min_length=1)
    shape: Literal["circle", "square", "triangle", "pentagon", "figure_eight"]
    size: float = Field(gt=0, description="circle radius; square, triangle or pentagon side; figure-eight half-width")
    center: tuple[float, float] = Field(description="shape centre in the task's frame")
    frame: Literal["absolute", "object"]
    direction: Literal["ccw", "cw"]
    open: bool = Field(default=False, description="traced once from start to end (true) or round and round")
    extent: float = Field(default=0.75, gt=0, lt=1, description="fraction of the outline an open shape traces")
    trigger_word: str | None = Field(
        default=None, description="word spoken with every demonstration, or null for a random other word"
    )
    object_region: Region
    hand_start: Region | None = Field(default=None, description="where the hand starts; null: the scenario's region")
    demonstrations: int = Field(default=4, ge=1)


class DemonstratorNoise(_Strict):
    """How human the simulated mouse demonstrations are (see ``imitlang.world.hand_paths``)."""

    step: float = Field(default=0.03, gt=0, description="mean hand displacement per sample (table units)")
    speed_variation: float = Field(default=0.3, ge=0, lt=1, description="relative amplitude of slow speed changes")
    tremor: float = Field(default=0.004, ge=0, description="standard deviation of hand tremor")
    pixel: float = Field(default=0.005, ge=0, description="size of the mouse pixel grid (0 for none)")
    shape_wobble: float = Field(default=0.03, ge=0, description="relative error of the drawn shape")
    approach_bend: float = Field(default=0.15, ge=0, description="standard deviation of the approach's bend")
    laps: tuple[float, float] = Field(default=(2.0, 3.0), description="range of laps drawn around the shape")

    @field_validator("laps")
    @classmethod
    def _laps(cls, value: tuple[float, float]) -> tuple[float, float]:
        if not 0 < value[0] <= value[1]:
            raise ValueError("laps must be a range (lo, hi) with 0 < lo <= hi")
        return value

    def scaled(self, factor: float) -> "DemonstratorNoise":
        """Every noise times ``factor``: a steadier (< 1) or a shakier (> 1) hand.

        The step, the laps and the speed variation's cap (below 1, so the hand
        never stops) are kept.
        """
        if not factor >= 0:
            raise ValueError(f"noise factor must be >= 0, got {factor}")
        return self.model_copy(update={
            "speed_variation": min(self.speed_variation * factor, 0.9),
            "tremor": self.tremor * factor, "pixel": self.pixel * factor,
            "shape_wobble": self.shape_wobble * factor, "approach_bend": self.approach_bend * factor})


class SpeechSpec(_Strict):
    """Where the sounds come from.

    ``kind="synthesizer"`` is the built-in espeak-ng voice; ``kind="directory"``
    reads WAV recordings from ``directory``; ``kind="oracle"`` is the
    label-derived ablation (a noisy similarity to the true word).
    """

    kind: Literal["synthesizer", "directory", "oracle"] = "synthesizer"
    directory: str | None = None
    prototypes: int = Field(default=3, ge=1, description="k, the number of speech prototypes (II-A)")
    environment_sounds: int = Field(default=50, ge=2, description="sounds sampled before learning (II-A)")

    @model_validator(mode="after")
    def _directory(self) -> "SpeechSpec":
        if self.kind == "directory" and not self.directory:
            raise ValueError("speech.kind 'directory' needs speech.directory")
        return self


class Scenario(_Strict):
    """A task set with everything needed to simulate its demonstrations."""

    name: str
    description: str = ""
    hand_start: Region
    tasks: list[TaskSpec] = Field(min_length=1)
    noise: DemonstratorNoise = DemonstratorNoise()
    speech: SpeechSpec = SpeechSpec()
    reproduction_scenes_per_task: int = Field(default=4, ge=0)
    reproduction_ticks: int = Field(default=400, ge=1, description="control ticks of one reproduction")

    @field_validator("tasks")
    @classmethod
    def _unique_names(cls, tasks: list[TaskSpec]) -> list[TaskSpec]:
        names = [t.name for t in tasks]
        duplicated = sorted({n for n in names if names.count(n) > 1})
        if duplicated:
            raise ValueError(f"task names must be unique, repeated: {duplicated}")
        return tasks

    def hand_start_of(self, task: TaskSpec) -> Region:
        """Where the hand starts in the demonstrations and scenes of ``task``."""
        return task.hand_start if task.hand_start is not None else self.hand_start

    @property
    def trigger_words(self) -> list[str]:
        """The trigger words of the scenario, in task order."""
        return [t.trigger_word for t in self.tasks if t.trigger_word is not None]

    def with_trigger_words(self, words: list[str]) -> "Scenario":
        """Replace the trigger words, in task order, by ``words``."""
        if len(words) != len(self.trigger_words):
            raise ScenarioError(
                f"{len(words)} trigger words given, the scenario has {len(self.trigger_words)}: "
                f"{self.trigger_words}"
            )
        it = iter(words)
        tasks = [t.model_copy(update={"trigger_word": next(it)}) if t.trigger_word else t for t in self.tasks]
        return self.model_copy(update={"tasks": tasks})

    def to_json(self) -> str:
        return json.dumps(self.model_dump(mode="json"), indent=2) + "\n"


def builtin_scenarios() -> list[str]:
    """Names of the scenarios shipped with imitlang."""
    folder = resources.files("imitlang.world") / "scenarios"
    return sorted(p.name.removesuffix(".json") for p in folder.iterdir() if p.name.endswith(".json"))


def _format_validation_error(error: ValidationError, source: str) -> str:
    lines = [f"scenario {source} is not valid:"]
    for e in error.errors():
        where = ".".join(str(part) for part in e["loc"]) or "(top level)"
        lines.append(f"  {where}: {e['msg']}")
    return "\n".join(lines)


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Load a built-in scenario by name, or a scenario file by path.

    Raises
    ------
    ScenarioError
        When the file is missing, is not JSON, or a field is wrong; the
        message names the field and the problem.
    """
    text: str
    source = str(name_or_path)
    if str(name_or_path) in builtin_scenarios():
        text = (resources.files("imitlang.world") / "scenarios" / f"{name_or_path}.json").read_text()
    else:
        path = Path(name_or_path)
        if not path.is_file():
            raise ScenarioError(
                f"--scenario {source!r}: not a file, and the built-in scenarios are {builtin_scenarios()}"
            )
        text = path.read_text()
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ScenarioError(f"scenario {source} is not JSON: line {exc.lineno} column {exc.colno}: {exc.msg}") from exc
    except RecursionError:
        raise ScenarioError(f"scenario {source}: nested too deep to be a scenario") from None
    try:
        return Scenario.model_validate(data)
    except ValidationError as exc:
        raise ScenarioError(_format_validation_error(exc, source)) from exc
