"""Message models and keys of the bus protocol (no Zenoh needed)."""

import json

import numpy as np
import pytest

from imitlang.io import protocol as p


def test_keys_live_under_the_run_prefix():
    k = p.Keys("run-1")
    assert k.demo("demo-003") == "imitlang/run-1/demo/demo-003"
    assert k.scene(4) == "imitlang/run-1/scene/4"
    assert k.episode() == "imitlang/run-1/episode/*"
    assert k.robot_state == "imitlang/run-1/robot/state"
    assert k.robot_command == "imitlang/run-1/robot/command"
    assert k.error("learner") == "imitlang/run-1/error/learner"
    assert k.alive("robot") == "imitlang/run-1/alive/robot"
    assert k.status("learner") == "imitlang/run-1/status/learner"
    assert k.last(k.scene(12)) == "12"


@pytest.mark.parametrize("bad", ["", "a/b", "x*", "run 1", "**"])
def test_run_ids_cannot_escape_the_prefix(bad):
    with pytest.raises(ValueError, match="run id"):
        p.Keys(bad)


def test_demonstration_round_trip_is_exact():
    rng = np.random.default_rng(0)
    hand, obj, speech = rng.normal(size=(50, 2)), rng.normal(size=2), rng.uniform(size=3)
    message = p.DemonstrationMessage.from_arrays("demo-000", 0, hand, obj, speech)
    back = p.decode(p.DemonstrationMessage, p.encode(message))
    h, o = back.arrays()
    assert np.array_equal(h, hand) and np.array_equal(o, obj) and np.array_equal(back.speech, speech)


def test_an_utterance_round_trip_is_exact_and_one_kind_of_speech_is_given():
    rng = np.random.default_rng(1)
    wave = rng.uniform(-1, 1, 800).astype(np.float32)
    utterance = p.Utterance(sample_rate=8000, samples=wave.astype(float).tolist())
    message = p.DemonstrationMessage.from_arrays("demo-001", 1, np.zeros((4, 2)), np.zeros(2), utterance=utterance)
    back = p.decode(p.DemonstrationMessage, p.encode(message))
    assert np.array_equal(np.asarray(back.utterance.samples, np.float32), wave)
    with pytest.raises(p.ProtocolError, match="exactly one of 'speech'"):
        p.decode(p.DemonstrationMessage, p.encode(message).replace(b'"speech":null', b'"speech":[1.0]'))
    with pytest.raises(p.ProtocolError, match="exactly one of 'speech'"):
        p.decode(p.SceneMessage, json.dumps({"episode": 0, "hand_start": [0, 0], "object_position": [0, 0]}))


@pytest.mark.parametrize("payload, field", [
    (b"not json", "DemonstrationMessage"),
    (json.dumps({"id": "d", "index": 0, "hand": [[0, 0], [1, 1]], "object_position": [0, 0],
                 "speech": [1.0]}), "hand"),
    (json.dumps({"id": "d", "index": 0, "hand": [[0, 0]] * 3, "object_position": [0, "x"],
                 "speech": [1.0]}), "object_position"),
    (json.dumps({"id": "d", "index": 0, "hand": [[0, 0]] * 3, "object_position": [0, 0],
                 "speech": [1.0], "task": "a"}), "task"),
])
def test_malformed_payloads_name_the_problem(payload, field):
    with pytest.raises(p.ProtocolError, match=field):
        p.decode(p.DemonstrationMessage, payload)


def test_non_finite_numbers_are_rejected():
    state = {"episode": 0, "tick": 0, "step": 0, "hand": [0.0, 0.0], "velocity": [0, 0], "object_position": [0, 0]}
    p.decode(p.RobotState, json.dumps(state))
    for bad in ("NaN", "Infinity"):
        text = json.dumps(state).replace('"hand": [0.0', f'"hand": [{bad}')
        with pytest.raises(p.ProtocolError, match="hand"):
            p.decode(p.RobotState, text)


def test_empty_payload():
    with pytest.raises(p.ProtocolError, match="empty"):
        p.decode(p.Ack, None)


def test_scene_message_carries_no_task():
    fields = set(p.SceneMessage.model_fields)
    assert fields == {"episode", "attempt", "hand_start", "object_position", "speech", "utterance"}


def test_a_stop_rule_crosses_the_bus_as_the_world_has_it():
    from imitlang.world.control import StopRule
    from imitlang.world.shapes import outline

    rule = StopRule(outline("square", 1.0, np.array([0.3, -0.2]), "cw"), np.array([0.3, -0.2]), 0.5, 1.5, 10,
                    "progress")
    setup = p.EpisodeSetup(episode=0, hand_start=(0, 0), object_position=(1, 1), n_ticks=60,
                           check_every=rule.check_every, stop=p.StopRule.from_rule(rule))
    back = p.decode(p.EpisodeSetup, p.encode(setup)).stop_rule()
    assert isinstance(back, StopRule)
    assert np.array_equal(back.outline, rule.outline) and np.array_equal(back.center, rule.center)
    assert (back.scale, back.laps, back.check_every, back.measure) == (0.5, 1.5, 10, "progress")
    assert p.EpisodeSetup(episode=0, hand_start=(0, 0), object_position=(1, 1), n_ticks=60).stop_rule() is None


def test_every_model_exports_a_json_schema():
    schemas = p.json_schemas()
    assert {"DemonstrationMessage", "RobotState", "RobotCommand", "EpisodeOutcome", "StatusMessage",
            "ErrorMessage"} <= set(schemas)
    for schema in schemas.values():
        json.dumps(schema)
        assert schema["type"] == "object"


def test_docs_carry_the_current_schemas():
    from pathlib import Path

    doc = (Path(__file__).resolve().parents[1] / "docs" / "protocol.md").read_text()
    assert p.schema_markdown() in doc, "run: python -m imitlang.io.protocol docs/protocol.md"
