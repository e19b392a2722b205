"""The bus protocol: key expressions and message models (no Zenoh here).

Every message that crosses the bus is one of the pydantic models below,
serialized as JSON (encoding ``application/json``) and validated on receipt
with :func:`decode`. Keys live under ``imitlang/<run-id>/`` so that several
runs can share one router; :class:`Keys` builds them. ``docs/protocol.md``
says who publishes and who listens on each key, with which QoS, and
:func:`json_schemas` exports every model as JSON Schema.

Numbers are plain JSON floats: Python's float repr round-trips exactly, so a
demonstration received by the learner is bit-identical to the one the
demonstrator made, and the distributed run reproduces the single-process one.
"""

from __future__ import annotations

import json
from typing import Annotated, Literal, TypeVar

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from imitlang.io.run_ids import check_run_id
from imitlang.world import control
from imitlang.world.control import CHECK_EVERY, EPISODE_LAPS

__all__ = [
    "PROTOCOL_VERSION", "ROLES", "Keys", "ProtocolError", "decode", "encode", "json_schemas",
    "Message", "ProcessInfo", "Ack", "ExperimentSetup", "SoundMessage", "Utterance", "DemonstrationMessage",
    "LearnRequest", "LearnedTaskMessage", "LearnResult", "SceneMessage", "SelectionMessage",
    "StopRule", "EpisodeSetup", "RobotState", "RobotCommand", "EpisodeOutcome", "EpisodeScore",
    "ErrorMessage", "StatusMessage", "Control", "LearnerHoldings",
]

PROTOCOL_VERSION = 1
ROLES = ("demonstrator", "learner", "robot")

#: Limits of what a role accepts (``docs/protocol.md``); larger is refused with the reason.
MAX_PAYLOAD_BYTES = 16 * 1024 * 1024
MAX_SOUND_SECONDS = 10.0
MAX_SAMPLE_RATE = 96_000
MAX_DEMONSTRATION_SAMPLES = 20_000

Finite = Annotated[float, Field(allow_inf_nan=False)]
Vec2 = tuple[Finite, Finite]


class ProtocolError(ValueError):
    """A payload that is not a valid message; the text names the problem."""


class Message(BaseModel):
    """Base of every message: unknown fields are an error."""

    model_config = ConfigDict(extra="forbid", defer_build=True)


class ProcessInfo(Message):
    """A process taking part in a run."""

    role: str
    pid: int
    host: str


class Ack(Message):
    """Reply to a submission made with a query: it arrived, and was it accepted."""

    ok: bool
    id: str
    detail: str = ""


class ExperimentSetup(Message):
    """Demonstrator -> learner, first: which learner to be, and everything it is to be sent.

    The learner accepts only the sounds and demonstrations announced here,
    and scenes ``0 .. n_episodes - 1``.
    """

    seed: int
    variant: str
    n_demonstrations: int = Field(ge=0, description="0 when teaching: a person shows as many as they like")
    sound_ids: list[str] = Field(default_factory=list, description="the environment sounds that will be sent")
    demonstration_ids: list[str] = Field(default_factory=list, description="the demonstrations that will be sent")
    n_episodes: int = Field(default=0, ge=0, description="the reproduction scenes that will be sent")
    incremental: bool = Field(default=False, description="group as the demonstrations arrived, in their index order "
                                                        "(II-C, incremental grouping); false: all at once")
    teaching: bool = Field(default=False, description="a person teaches (imitlang teach): nothing is announced, "
                                                     "the learner regroups at each learn request, from its last "
                                                     "grouping, and takes scenes at any time after")
    hearing: dict = Field(default_factory=dict, description="the Hearing's description()")
    encoder: dict | None = Field(
        default=None,
        description="SpeechEncoder settings: the learner learns the speech prototypes from the environment "
                    "sounds and hears every utterance itself; null when vectors are sent (the oracle ablation)")

    @model_validator(mode="after")
    def _announced(self):
        if not self.teaching and self.n_demonstrations < 1:
            raise ValueError("n_demonstrations must be at least 1 (0 only when teaching)")
        return self


def _short_enough(sample_rate: int, samples: list) -> None:
    if sample_rate > MAX_SAMPLE_RATE:
        raise ValueError(f"sample_rate {sample_rate} is above the limit of {MAX_SAMPLE_RATE} Hz")
    if len(samples) > MAX_SOUND_SECONDS * sample_rate:
        raise ValueError(f"a sound of {len(samples) / sample_rate:.1f} s is longer than the limit of "
                         f"{MAX_SOUND_SECONDS:g} s")


class SoundMessage(Message):
    """An environment sound (paper II-A): a waveform, never a label."""

    id: str
    index: int = Field(ge=0)
    sample_rate: int = Field(gt=0)
    samples: list[Finite] = Field(description="mono waveform, shape (n_samples,)")

    @model_validator(mode="after")
    def _limits(self):
        _short_enough(self.sample_rate, self.samples)
        return self


class Utterance(Message):
    """What was said, as a waveform (paper II-A: the learner hears sounds, not labels)."""

    sample_rate: int = Field(gt=0)
    samples: list[Finite] = Field(description="mono waveform, shape (n_samples,)")

    @model_validator(mode="after")
    def _limits(self):
        _short_enough(self.sample_rate, self.samples)
        return self

    @classmethod
    def from_sound(cls, sound) -> "Utterance":
        return cls(sample_rate=int(sound.sample_rate), samples=np.asarray(sound.wave, float).tolist())


class _Heard(Message):
    """A message carrying what the learner heard: a waveform, or (oracle) a vector."""

    speech: list[Finite] | None = Field(default=None, min_length=1,
                                        description="static speech vector, shape (k,), for the oracle ablation")
    utterance: Utterance | None = Field(default=None, description="the sound heard; the learner encodes it")

    @model_validator(mode="after")
    def _one_of(self):
        if (self.speech is None) == (self.utterance is None):
            raise ValueError("give exactly one of 'speech' (a vector) and 'utterance' (a waveform)")
        return self


class DemonstrationMessage(_Heard):
    """An unlabeled demonstration: hand path, object, and the sound heard during it."""

    id: str
    index: int = Field(ge=0)
    hand: list[Vec2] = Field(min_length=3, max_length=MAX_DEMONSTRATION_SAMPLES,
                             description="absolute hand positions, shape (n_samples, 2)")
    object_position: Vec2

    @classmethod
    def from_arrays(cls, id: str, index: int, hand, object_position, speech=None,
                    utterance: Utterance | None = None) -> "DemonstrationMessage":
        """Build from arrays of shapes (n, 2), (2,) and a speech vector (k,) or an utterance."""
        return cls(id=id, index=index, hand=np.asarray(hand, float).tolist(),
                   object_position=np.asarray(object_position, float).tolist(),
                   speech=None if speech is None else np.asarray(speech, float).tolist(), utterance=utterance)

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """``hand`` (n, 2), ``object_position`` (2,)."""
        return np.array(self.hand, float), np.array(self.object_position, float)


class LearnRequest(Message):
    """Demonstrator -> learner: every demonstration is sent; group them."""

    demonstration_ids: list[str] = Field(min_length=1)


class LearnerHoldings(Message):
    """Learner -> demonstrator (``learner/holds``): what it holds, so that only the rest is resent.

    Put once when the learner starts (after reloading its data folder) and
    the answer to a query on the same key.
    """

    setup: bool
    sound_ids: list[str]
    demonstration_ids: list[str]
    learned: bool


class LearnedTaskMessage(Message):
    """One task the learner found."""

    index: int
    column: int
    members: list[int]
    framing: str
    speech_relevance: float
    speech_concentration: float
    speech_triggers: bool


class LearnResult(Message):
    """Learner's reply to :class:`LearnRequest`."""

    n_tasks: int
    labels: list[int] = Field(description="found task of each demonstration, in index order")
    certain_fraction: float
    tasks: list[LearnedTaskMessage]
    steps: int


class SceneMessage(_Heard):
    """Demonstrator -> learner: what the learner perceives when a scene starts.

    The task the scene is set for is *not* in it.
    """

    episode: int = Field(ge=0)
    attempt: int = Field(default=0, ge=0, description="0, then 1, 2, ... for each redo of the episode after a fault")
    hand_start: Vec2
    object_position: Vec2


class SelectionMessage(Message):
    """Learner's reply to a scene: the task it will reproduce."""

    episode: int
    task: int
    framing: str
    log_scores: list[float]


class StopRule(Message):
    """When the world ends an episode: the shape traced ``laps`` times, or an open stroke to its end
    (:class:`imitlang.world.control.StopRule`)."""

    outline: list[Vec2] = Field(min_length=2)
    center: Vec2
    scale: Finite = Field(gt=0)
    laps: Finite = EPISODE_LAPS
    measure: Literal["winding", "progress", "stroke"] = "winding"

    @classmethod
    def from_rule(cls, rule: control.StopRule) -> "StopRule":
        """The message of the world's rule (its ``check_every`` travels in :class:`EpisodeSetup`)."""
        return cls(outline=np.asarray(rule.outline, float).tolist(), center=np.asarray(rule.center, float).tolist(),
                   scale=rule.scale, laps=rule.laps, measure=rule.measure)

    def to_rule(self, check_every: int = CHECK_EVERY) -> control.StopRule:
        """The world's rule, checked every ``check_every`` ticks."""
        return control.StopRule(np.array(self.outline), np.array(self.center), self.scale, self.laps, check_every,
                                self.measure)


class EpisodeSetup(Message):
    """Demonstrator -> robot: place hand and object, then run the episode."""

    episode: int = Field(ge=0)
    attempt: int = Field(default=0, ge=0, description="0, then 1, 2, ... for each redo of the episode after a fault")
    hand_start: Vec2
    object_position: Vec2
    n_ticks: int = Field(ge=1)
    check_every: int = Field(default=CHECK_EVERY, ge=1)
    stop: StopRule | None = None

    def stop_rule(self) -> control.StopRule | None:
        """The world's rule for ending the episode; None: it lasts ``n_ticks``."""
        return None if self.stop is None else self.stop.to_rule(self.check_every)


class RobotState(Message):
    """Robot -> learner, every tick: the state before the next command."""

    episode: int
    attempt: int = Field(default=0, ge=0, description="0, then 1, 2, ... for each redo of the episode")
    tick: int = Field(ge=0)
    step: int = Field(ge=0, description="ticks since the run began, over all episodes")
    hand: Vec2
    velocity: Vec2
    object_position: Vec2


class RobotCommand(Message):
    """Learner -> robot, answering :class:`RobotState` of the same tick."""

    episode: int
    attempt: int = Field(default=0, ge=0, description="0, then 1, 2, ... for each redo of the episode")
    tick: int = Field(ge=0)
    displacement: Vec2
    direction: Vec2
    amplitude: Finite


class EpisodeOutcome(Message):
    """Robot: an episode ended."""

    episode: int
    attempt: int = Field(default=0, ge=0, description="0, then 1, 2, ... for each redo of the episode")
    ticks: int
    path: list[Vec2] = Field(description="hand positions, shape (ticks + 1, 2)")
    ended_by: Literal["laps", "ticks", "error", "aborted"]
    detail: str = ""


class EpisodeScore(Message):
    """Demonstrator: how the reproduction went (the evaluate record of an episode)."""

    episode: int
    task: str
    selected_task: str | None
    selection_correct: bool
    framing: str
    ticks: int
    reproduction_error: float | None
    laps: float
    success: bool
    attempts: int = Field(default=1, ge=1, description="2 or more: redone after a fault interrupted it")


class ErrorMessage(Message):
    """Published on ``error/<role>`` when a role rejects input."""

    role: str
    key: str
    problem: str


class StatusMessage(Message):
    """Reply of a role's ``status/<role>`` queryable."""

    role: str
    pid: int
    host: str
    state: str
    sounds: int = 0
    demonstrations: int = 0
    tasks_found: int | None = None
    tasks: list[LearnedTaskMessage] = Field(default_factory=list)
    episode: int | None = None
    errors: int = 0
    refusals: dict[str, int] = Field(default_factory=dict, description="inputs refused, by reason")
    learned: bool = False


class Control(Message):
    """Demonstrator -> everyone: the run is over."""

    command: Literal["stop"]
    reason: str = ""


class Keys:
    """Key expressions of one run, all under ``imitlang/<run-id>/``.

    Parameters
    ----------
    run_id : str
        Letters, digits, ``_``, ``-`` and ``.``: no ``/`` or wildcards.
    """

    def __init__(self, run_id: str) -> None:
        self.run_id = check_run_id(run_id)
        self.prefix = f"imitlang/{run_id}"

    def _k(self, *parts) -> str:
        return "/".join([self.prefix, *map(str, parts)])

    def sound(self, id="*") -> str: return self._k("sound", id)
    def demo(self, id="*") -> str: return self._k("demo", id)
    def scene(self, episode="*") -> str: return self._k("scene", episode)
    def episode(self, episode="*") -> str: return self._k("episode", episode)
    def score(self, episode="*") -> str: return self._k("score", episode)
    def robot_setup(self, episode="*") -> str: return self._k("robot", "setup", episode)
    def error(self, role="*") -> str: return self._k("error", role)
    def alive(self, role="*") -> str: return self._k("alive", role)
    def status(self, role="*") -> str: return self._k("status", role)

    @property
    def robot_state(self) -> str: return self._k("robot", "state")
    @property
    def robot_command(self) -> str: return self._k("robot", "command")
    @property
    def learner_setup(self) -> str: return self._k("learner", "setup")
    @property
    def learner_learn(self) -> str: return self._k("learner", "learn")
    @property
    def learner_holds(self) -> str: return self._k("learner", "holds")
    @property
    def control(self) -> str: return self._k("control")

    def last(self, key: str) -> str:
        """The last chunk of a concrete key (an id or episode number)."""
        return str(key).rsplit("/", 1)[-1]


M = TypeVar("M", bound=Message)


def encode(message: Message) -> bytes:
    """JSON bytes of a message."""
    return message.model_dump_json().encode()


def decode(model: type[M], payload: bytes | str | None) -> M:
    """Validate a payload as ``model``.

    Raises
    ------
    ProtocolError
        With the model's name and every field that is wrong.
    """
    if payload is None:
        raise ProtocolError(f"{model.__name__}: empty payload")
    try:
        return model.model_validate_json(payload)
    except ValidationError as exc:
        problems = "; ".join(
            f"{'.'.join(map(str, e['loc'])) or '<root>'}: {e['msg']}" for e in exc.errors()[:5]
        )
        raise ProtocolError(f"{model.__name__}: {problems}") from None


MODELS: tuple[type[Message], ...] = (
    ProcessInfo, Ack, ExperimentSetup, SoundMessage, DemonstrationMessage, LearnRequest, LearnedTaskMessage,
    LearnResult, SceneMessage, SelectionMessage, StopRule, EpisodeSetup, RobotState, RobotCommand,
    EpisodeOutcome, EpisodeScore, ErrorMessage, StatusMessage, Control, LearnerHoldings,
)


def json_schemas() -> dict[str, dict]:
    """JSON Schema of every message model, by model name."""
    return {m.__name__: m.model_json_schema() for m in MODELS}


SCHEMA_BEGIN = "<!-- schema:begin (generated by `python -m imitlang.io.protocol`) -->"
SCHEMA_END = "<!-- schema:end -->"


def schema_markdown() -> str:
    """The JSON Schemas as the generated block of ``docs/protocol.md``."""
    body = json.dumps(json_schemas(), indent=1, sort_keys=True)
    return f"{SCHEMA_BEGIN}\n```json\n{body}\n```\n{SCHEMA_END}"


if __name__ == "__main__":  # print, or with a path, refresh the block in docs/protocol.md
    import sys
    from pathlib import Path

    if len(sys.argv) > 1:
        doc = Path(sys.argv[1])
        text = doc.read_text()
        start, end = text.index(SCHEMA_BEGIN), text.index(SCHEMA_END) + len(SCHEMA_END)
        doc.write_text(text[:start] + schema_markdown() + text[end:])
    else:
        print(schema_markdown())
