"""The learner's data folder checks itself (issue 24, item 2): nothing it holds makes the learner crash.

The store's own tests fill a folder through :class:`TeachingStore` (a
setup, two sounds, five demonstrations, a grouping), damage one thing, and
check what :meth:`TeachingStore.load` returns, what lies in
``quarantine/`` and that each file set aside is named in one line. The
learner's tests restore a :class:`LearnerService` (over the in-process
bus) from a damaged folder of a real lesson and check that it comes up,
holds the rest, and, sent again what it set aside, finds what the
undisturbed learner found. The last test does it with real processes: a
learner killed mid-teaching, one of its demonstrations truncated, started
again; the run equals the undisturbed one.
"""

from __future__ import annotations

import hashlib
import json
import time

import pytest
from deployment import Deployment, same_results, tiny_scenario

from imitlang.evaluation.dataset import make_demonstrations
from imitlang.evaluation.oracle import OracleHearing
from imitlang.evaluation.roles import Lesson
from imitlang.io.protocol import LearnerHoldings, LearnRequest, LearnResult
from imitlang.io.recording import Recorder
from imitlang.learning.multitask_learner import learner_config
from imitlang.numerics.seeds import SeedStreams
from imitlang.services.learner import LearnerService
from imitlang.services.local_bus import LocalBus
from imitlang.services.remote_roles import lesson_messages
from imitlang.services.store import MANIFEST, TeachingStore

DEMOS = [f"demo-{i:03d}" for i in range(5)]
SOUNDS = ["env-000", "env-001"]
LEARNED = {"demonstration_ids": DEMOS, "n_tasks": 2, "labels": [0, 0, 1, 1, 1]}


def _demo(message_id: str, x: float = 0.25) -> bytes:
    return json.dumps({"id": message_id, "index": int(message_id[-3:]), "positions": [[x, 1.0], [x, 1.5]]}).encode()


def _filled(folder) -> TeachingStore:
    """A folder as a learner leaves it: the setup, the sounds, the demonstrations, what it learned."""
    store = TeachingStore(folder)
    store.save_setup(json.dumps({"seed": 0, "variant": "default"}).encode())
    for sid in SOUNDS:
        store.save_sound(sid, json.dumps({"id": sid, "samples": [0.0, 0.1]}).encode())
    for did in DEMOS:
        store.save_demo(did, _demo(did))
    store.save_learned(LEARNED)
    return store


def _set_aside(capsys) -> list[str]:
    """The lines that named a file set aside, since the last call."""
    return [line for line in capsys.readouterr().out.splitlines() if "data folder" in line and "set aside" in line]


def _quarantined(folder) -> dict[str, bytes]:
    root = folder / "quarantine"
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def _manifest(folder) -> dict[str, str]:
    return json.loads((folder / MANIFEST).read_text())["sha256"]


# --- the store -----------------------------------------------------------------


def test_an_undisturbed_folder_loads_whole_and_its_manifest_holds_each_file_s_sha256(tmp_path, capsys):
    _filled(tmp_path)
    held = TeachingStore(tmp_path).load()
    assert sorted(held["sounds"]) == SOUNDS and sorted(held["demos"]) == DEMOS and held["learned"] == LEARNED
    assert json.loads(held["setup"]) == {"seed": 0, "variant": "default"}
    manifest = _manifest(tmp_path)
    assert sorted(manifest) == sorted(["setup.json", "learned.json", *(f"sounds/{s}.json" for s in SOUNDS),
                                       *(f"demos/{d}.json" for d in DEMOS)])
    stored = (tmp_path / "demos/demo-002.json").read_bytes()
    assert manifest["demos/demo-002.json"] == hashlib.sha256(stored).hexdigest()
    assert _set_aside(capsys) == [] and not (tmp_path / "quarantine").exists()


@pytest.mark.parametrize("damage", ["truncated", "empty", "deleted"])
def test_a_truncated_empty_or_deleted_demonstration_is_set_aside_with_the_grouping_that_names_it(
        tmp_path, capsys, damage):
    _filled(tmp_path)
    path = tmp_path / "demos/demo-003.json"
    whole = path.read_bytes()
    if damage == "deleted":
        path.unlink()
    else:
        path.write_bytes(whole[: len(whole) // 2] if damage == "truncated" else b"")
    capsys.readouterr()
    held = TeachingStore(tmp_path).load()
    assert sorted(held["demos"]) == [d for d in DEMOS if d != "demo-003"]
    assert held["learned"] is None and held["setup"] is not None and sorted(held["sounds"]) == SOUNDS
    expected = {"learned.json": json.dumps(LEARNED).encode()}
    if damage != "deleted":
        expected["demos/demo-003.json"] = whole[: len(whole) // 2] if damage == "truncated" else b""
    assert _quarantined(tmp_path) == expected
    lines = _set_aside(capsys)
    assert len(lines) == 2 and "demos/demo-003.json" in lines[0] and "learned.json" in lines[1]
    assert ("not on the disk" if damage == "deleted" else "damaged") in lines[0]
    assert "demos/demo-003.json" not in _manifest(tmp_path)
    assert TeachingStore(tmp_path).load()["demos"] == held["demos"] and _set_aside(capsys) == []  # settled


def test_an_extra_copy_of_a_demonstration_is_unexpected_and_set_aside(tmp_path, capsys):
    _filled(tmp_path)
    copy = (tmp_path / "demos/demo-004.json").read_bytes()
    (tmp_path / "demos/demo-004-copy.json").write_bytes(copy)
    capsys.readouterr()
    held = TeachingStore(tmp_path).load()
    assert sorted(held["demos"]) == DEMOS and held["learned"] == LEARNED
    assert _quarantined(tmp_path) == {"demos/demo-004-copy.json": copy}
    lines = _set_aside(capsys)
    assert len(lines) == 1 and "demos/demo-004-copy.json" in lines[0] and "not in the manifest" in lines[0]


def test_a_coordinate_changed_by_half_in_a_valid_file_is_caught_by_its_hash(tmp_path, capsys):
    _filled(tmp_path)
    changed = _demo("demo-001", x=0.75)
    json.loads(changed)  # still valid
    (tmp_path / "demos/demo-001.json").write_bytes(changed)
    capsys.readouterr()
    held = TeachingStore(tmp_path).load()
    assert "demo-001" not in held["demos"] and held["learned"] is None
    assert _quarantined(tmp_path)["demos/demo-001.json"] == changed
    lines = _set_aside(capsys)
    assert "demos/demo-001.json" in lines[0] and "sha256" in lines[0]


def test_a_garbage_setup_is_set_aside_and_the_rest_is_loaded(tmp_path, capsys):
    _filled(tmp_path)
    (tmp_path / "setup.json").write_bytes(b"\x00garbage{")
    capsys.readouterr()
    held = TeachingStore(tmp_path).load()
    assert held["setup"] is None and sorted(held["demos"]) == DEMOS and held["learned"] == LEARNED
    assert _quarantined(tmp_path) == {"setup.json": b"\x00garbage{"}
    assert len(lines := _set_aside(capsys)) == 1 and "setup.json" in lines[0]


@pytest.mark.parametrize("content", [b"garbage", b"[" * 100_000 + b"]" * 100_000, b'{"demonstration_ids": "demo-000"}'])
def test_a_garbage_learned_json_is_set_aside_naming_the_file(tmp_path, capsys, content):
    store = _filled(tmp_path)
    store._write("learned.json", content)  # in the manifest too: the shape is checked, not only the hash
    capsys.readouterr()
    held = TeachingStore(tmp_path).load()
    assert held["learned"] is None and sorted(held["demos"]) == DEMOS
    assert _quarantined(tmp_path) == {"learned.json": content}
    lines = _set_aside(capsys)
    assert len(lines) == 1 and "learned.json" in lines[0] and "damaged" in lines[0]


def test_labels_changed_in_learned_json_are_caught_by_its_hash(tmp_path, capsys):
    _filled(tmp_path)
    changed = json.dumps({**LEARNED, "labels": [1, 1, 0, 0, 0]}).encode()
    (tmp_path / "learned.json").write_bytes(changed)
    capsys.readouterr()
    held = TeachingStore(tmp_path).load()
    assert held["learned"] is None and sorted(held["demos"]) == DEMOS
    assert _quarantined(tmp_path) == {"learned.json": changed}
    assert "sha256" in _set_aside(capsys)[0]


@pytest.mark.parametrize("manifest", [b"not json", b'{"format": 1}', b'{"sha256": {"../../outside": "' +
                                                                         b"0" * 64 + b'"}}'])
def test_a_garbage_manifest_is_set_aside_and_the_files_are_checked_as_json(tmp_path, capsys, manifest):
    _filled(tmp_path)
    outside = tmp_path.parent / "outside"
    outside.write_text("not the store's")
    (tmp_path / MANIFEST).write_bytes(manifest)
    (tmp_path / "demos/demo-002.json").write_bytes(b'{"id": "demo-002", "posit')  # damaged, now not JSON
    capsys.readouterr()
    held = TeachingStore(tmp_path).load()
    assert sorted(held["demos"]) == [d for d in DEMOS if d != "demo-002"] and held["learned"] is None
    assert held["setup"] is not None and sorted(held["sounds"]) == SOUNDS
    assert sorted(_quarantined(tmp_path)) == ["demos/demo-002.json", "learned.json", MANIFEST]
    assert outside.read_text() == "not the store's"  # a name in a manifest never reaches out of the folder
    lines = _set_aside(capsys)
    assert len(lines) == 3 and MANIFEST in lines[0]
    assert sorted(_manifest(tmp_path)) == sorted(["setup.json", *(f"sounds/{s}.json" for s in SOUNDS),
                                                  *(f"demos/{d}.json" for d in DEMOS if d != "demo-002")])


def test_a_folder_from_before_the_manifest_is_adopted_but_what_is_not_json_or_misnamed_is_set_aside(tmp_path,
                                                                                                     capsys):
    _filled(tmp_path)
    (tmp_path / MANIFEST).unlink()
    (tmp_path / "demos/demo-000.json").write_bytes(b"")
    (tmp_path / "demos/demo-004-copy.json").write_bytes(_demo("demo-004"))  # holds demo-004, not its name
    (tmp_path / "demos/.demo-001.json.tmp").write_bytes(b"half a wri")  # a write a crash interrupted
    capsys.readouterr()
    held = TeachingStore(tmp_path).load()
    assert sorted(held["demos"]) == DEMOS[1:] and held["learned"] is None
    assert sorted(_quarantined(tmp_path)) == ["demos/.demo-001.json.tmp", "demos/demo-000.json",
                                              "demos/demo-004-copy.json", "learned.json"]
    out = _set_aside(capsys)
    assert len(out) == 4 and "id 'demo-004'" in next(line for line in out if "copy" in line)
    assert "demos/demo-001.json" in _manifest(tmp_path)  # adopted: from now on checked by its hash
    (tmp_path / "demos/demo-001.json").write_bytes(_demo("demo-001", x=0.75))
    assert "demo-001" not in TeachingStore(tmp_path).load()["demos"]


def test_a_name_taken_in_quarantine_gets_a_suffix_and_writes_go_on_after_a_check(tmp_path, capsys):
    store = _filled(tmp_path)
    (tmp_path / "quarantine").write_bytes(b"a file in the way")
    for n in range(2):
        (tmp_path / "demos/demo-004-copy.json").write_bytes(b"copy %d" % n)
        TeachingStore(tmp_path).load()
    assert _quarantined(tmp_path) == {"demos/demo-004-copy.json": b"copy 0", "demos/demo-004-copy.json.1": b"copy 1",
                                      "quarantine": b"a file in the way"}
    fresh = TeachingStore(tmp_path)
    fresh.save_demo("demo-005", _demo("demo-005"))  # checks the folder first, then adds to its manifest
    assert sorted(TeachingStore(tmp_path).load()["demos"]) == [*DEMOS, "demo-005"]
    with pytest.raises(ValueError, match="must be 1-100"):
        store.save_demo("../escape", _demo("demo-006"))
    assert TeachingStore(None).load() == {"setup": None, "sounds": {}, "demos": {}, "learned": None}


# --- the learner restored from a damaged folder ------------------------------------------------------------------


@pytest.fixture(scope="module")
def lesson():
    """(setup, demonstration messages) of a small lesson: two tasks of paper2010, three demonstrations each."""
    scenario = tiny_scenario()
    hearing = OracleHearing(scenario.trigger_words)
    demos, _ = make_demonstrations(scenario, hearing, SeedStreams.from_seed(0))
    setup, _, messages = lesson_messages(Lesson(0, learner_config("default"), demos, None, 2), hearing)
    return setup, messages


def _learner(folder) -> tuple[LocalBus, LearnerService]:
    bus = LocalBus("learner")
    return bus, LearnerService(bus, Recorder("t", None), TeachingStore(folder), grace=30.0)


def _ask(bus: LocalBus, service: LearnerService, key: str, message=None):
    query = bus.ask(key, message)
    bus.serve(service.handle)
    return query.answer


def _taught(folder, setup, messages) -> LearnResult:
    """Teach a learner on ``folder`` what the demonstrator sends it: what it does not hold, then learn."""
    bus, service = _learner(folder)
    service.restore()
    holds = service.holdings()
    if not holds.setup:
        _ask(bus, service, bus.keys.learner_setup, setup)
    for m in messages:
        if m.id not in holds.demonstration_ids:
            assert _ask(bus, service, bus.keys.demo(m.id), m).ok
    return _ask(bus, service, bus.keys.learner_learn, LearnRequest(demonstration_ids=[m.id for m in messages]))


def test_a_learner_on_a_damaged_folder_comes_up_without_what_it_set_aside_and_learns_the_same_when_resent(
        tmp_path, capsys, lesson):
    setup, messages = lesson
    undisturbed = _taught(tmp_path / "clean", setup, messages)
    folder = tmp_path / "damaged"
    assert _taught(folder, setup, messages) == undisturbed
    (folder / "demos" / f"{messages[2].id}.json").write_bytes(b'{"id": "')  # truncated
    (folder / "demos" / f"{messages[4].id}-copy.json").write_bytes((folder / "demos" / f"{messages[4].id}.json")
                                                                   .read_bytes())
    capsys.readouterr()
    bus, service = _learner(folder)
    service.restore()  # no KeyError, no AttributeError: it comes up
    assert service.holdings() == LearnerHoldings(setup=True, sound_ids=[], learned=False, demonstration_ids=sorted(
        m.id for m in messages if m.id != messages[2].id))
    assert len(_set_aside(capsys)) == 3  # the truncated one, the copy, learned.json
    assert _taught(folder, setup, messages) == undisturbed  # resent what it lacks: the same tasks


@pytest.mark.parametrize("garbage, manifest", [(b'{"seed": "nonsense"', True), (b'{"seed": "nonsense"}', False)])
def test_a_garbage_setup_leaves_the_learner_empty_and_taught_again_it_finds_the_same(tmp_path, capsys, lesson,
                                                                                     garbage, manifest):
    setup, messages = lesson
    undisturbed = _taught(tmp_path, setup, messages)
    if not manifest:
        (tmp_path / MANIFEST).unlink()  # valid JSON and no hash to check: the learner, not the store, refuses it
    (tmp_path / "setup.json").write_bytes(garbage)
    capsys.readouterr()
    bus, service = _learner(tmp_path)
    service.restore()
    assert service.holdings() == LearnerHoldings(setup=False, sound_ids=[], demonstration_ids=[], learned=False)
    assert [line for line in _set_aside(capsys) if "setup.json" in line]
    assert _taught(tmp_path, setup, messages) == undisturbed


def test_a_stored_message_the_learner_refuses_is_set_aside(tmp_path, capsys, lesson):
    setup, messages = lesson
    _taught(tmp_path, setup, messages)
    (tmp_path / MANIFEST).unlink()  # a folder from before the manifest: JSON and names are all it checks
    stranger = messages[0].model_copy(update={"id": "demo-999"}).model_dump_json().encode()
    (tmp_path / "demos/demo-999.json").write_bytes(stranger)  # not announced
    (tmp_path / "demos" / f"{messages[1].id}.json").write_bytes(json.dumps({"id": messages[1].id}).encode())
    capsys.readouterr()
    bus, service = _learner(tmp_path)
    service.restore()
    lines = _set_aside(capsys)
    assert [line for line in lines if "demos/demo-999.json" in line and "not announced" in line]
    assert [line for line in lines if f"demos/{messages[1].id}.json" in line and "DemonstrationMessage" in line]
    assert sorted(_quarantined(tmp_path)) == sorted(["demos/demo-999.json", f"demos/{messages[1].id}.json",
                                                     "learned.json"])
    assert bus.errors == 0 and bus.refusals_published() == []  # refused to no one: nobody sent it
    assert sorted(service.demos) == sorted(m.id for m in messages if m.id != messages[1].id)


def test_labels_that_learning_again_does_not_give_drop_the_grouping_with_a_warning(tmp_path, capsys, lesson):
    setup, messages = lesson
    undisturbed = _taught(tmp_path, setup, messages)
    (tmp_path / MANIFEST).unlink()  # no hash to catch the change: only learning again can
    learned = json.loads((tmp_path / "learned.json").read_text())
    (tmp_path / "learned.json").write_text(json.dumps({**learned, "labels": [1 - v for v in learned["labels"]]}))
    capsys.readouterr()
    bus, service = _learner(tmp_path)
    service.restore()
    lines = _set_aside(capsys)
    assert len([line for line in lines if "learned.json" in line and "warning" in line and "labels" in line]) == 1
    assert service.learned is None and not service.holdings().learned
    assert _ask(bus, service, bus.keys.learner_learn,
                LearnRequest(demonstration_ids=[m.id for m in messages])) == undisturbed


# --- real processes ------------------------------------------------------------


def _truncated_while_down(d: Deployment, folder, after: tuple[str, str], which: int):
    """Start the run; once ``after`` (role, line) is seen, kill the learner, cut its ``which``-th stored
    demonstration to 100 bytes and start it again. The file and what it held."""
    d.start_all()
    d.wait_for(*after, 120)
    d.kill("learner")
    damaged = sorted((folder / "learner" / "demos").glob("*.json"))[which]
    whole = damaged.read_bytes()
    damaged.write_bytes(whole[:100])
    time.sleep(1.0)
    d.start("learner")
    return damaged, whole


def test_a_demonstration_truncated_while_the_learner_was_down_is_resent_and_the_run_equals_the_undisturbed_one(
        tmp_path, scenario_file, undisturbed):
    with Deployment(tmp_path, scenario_file, 0) as d:
        damaged, whole = _truncated_while_down(d, tmp_path, ("learner", "(5 of 20)"), 0)
        d.wait_for("learner", "restored from", 60)
        code, record = d.finish()
        assert code == 0, d.output()[-4000:]
        assert record["status"] == "complete" and same_results(record, undisturbed) == [], d.output()[-4000:]
        assert f"set aside demos/{damaged.name}: damaged" in d.output()
        assert (tmp_path / "learner" / "quarantine" / "demos" / damaged.name).read_bytes() == whole[:100]
        assert damaged.read_bytes() == whole  # sent again by the demonstrator, and stored again


def test_a_demonstration_damaged_after_grouping_is_resent_the_learner_groups_again_and_the_run_equals_the_undisturbed(
        tmp_path, scenario_file, undisturbed):
    with Deployment(tmp_path, scenario_file, 0) as d:
        _truncated_while_down(d, tmp_path, ("demonstrator", "episode 0:"), 3)
        code, record = d.finish()
        assert code == 0, d.output()[-4000:]
        assert record["status"] == "complete" and same_results(record, undisturbed) == [], d.output()[-4000:]
        assert "teaching it again" in d.output()
        assert record["episodes_redone"] <= 1  # the episode the kill cut short, when it came during one
