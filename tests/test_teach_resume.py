"""A teaching session survives the teacher's crash: ``imitlang teach --resume DIR`` (issue 25, item 5).

The real processes run: a session is taught over HTTP, ``imitlang teach`` is
killed hard (every process of it, with nothing written at the end), and
started again on its data folder; the page then shows the same session. A
folder the teacher cannot read in part is tried with a stand-in bus.
"""

from __future__ import annotations

import json
import time
import zipfile

import numpy as np
import pytest
from teach_session import TeachSession
from test_teach import circle

from imitlang.cli import main
from imitlang.io.protocol import Ack, Keys, LearnerHoldings, LearnResult, SelectionMessage
from imitlang.services.teacher import DemonstrationRequest, ReproductionRequest, Teacher
from imitlang.speech.sound import Sound
from imitlang.world.scenario import load_scenario

#: What the person teaches before the crash: two circles with one word, a third elsewhere with another.
FLOWER = {"said": "synthesizer", "word": "flower"}
TAUGHT = [(FLOWER, [0.0, 1.5]), (FLOWER, [0.4, 1.2]), ({"said": "synthesizer", "word": "point"}, [-1.5, -1.0])]


def _teach(session: TeachSession) -> dict:
    """The environment, :data:`TAUGHT`, and one reproduction waited for to its end; the state then."""
    status, answer = session.call("/api/environment", {"sounds": []})
    assert status == 200, answer
    for heard, centre in TAUGHT:
        status, answer = session.call("/api/demonstration", {**heard, "points": circle(centre), "object": centre})
        assert status == 200, answer
    status, answer = session.call("/api/reproduce", {**FLOWER, "hand": [0.0, -1.4], "object": [0.2, 1.4]})
    assert status == 200, answer
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        status, state = session.call("/api/state")
        if state["moving"] is None and state["episodes"][-1]["ended_by"] is not None:
            return state
        time.sleep(0.3)
    raise AssertionError(f"the reproduction did not end: {state['episodes']}")


def _shown(state: dict) -> dict:
    """What a page shows of a state: the demonstrations, the tasks and their numbers, the episodes."""
    learned = state["learned"]
    return {"demonstrations": state["demonstrations"], "labels": learned["labels"],
            "tasks": [(t["index"], t["members"], t["framing"]) for t in learned["tasks"]],
            "episodes": state["episodes"], "ready": state["ready"]}


def test_a_session_killed_hard_is_taken_up_with_its_demonstrations_tasks_and_episode(tmp_path):
    first = TeachSession(tmp_path)
    try:
        before = _teach(first)
    finally:
        first.kill()  # the launcher and every process of it: no session.zip, no recording merged
    assert not (tmp_path / "taught.session.zip").exists()

    second = TeachSession(tmp_path, "--resume", str(tmp_path / "taught.data"))
    try:
        status, after = second.call("/api/state")
        assert status == 200 and _shown(after) == _shown(before), (_shown(after), second.output())
        assert _shown(second.call("/api/table")[1]) == _shown(before)  # what a page loads
        assert [d["id"] for d in after["demonstrations"]] == ["demo-000", "demo-001", "demo-002"]
        assert "sent it 0 messages it lacked" in second.output()  # the learner held the setup, sounds, demos

        status, answer = second.call("/api/demonstration", {**FLOWER, "points": circle([0.2, 1.4]),
                                                            "object": [0.2, 1.4]})
        assert status == 200, answer
        assert [d["id"] for d in answer["demonstrations"]][-1] == "demo-003"
        assert len(answer["learned"]["labels"]) == 4 and answer["episodes"] == before["episodes"]
        assert before["episodes"][0]["task"] in answer["learned"]["labels"]  # the episode's task keeps its number
        assert second.call("/api/finish", {})[0] == 200
        assert second.finish(120) == 0, second.output()
    finally:
        second.close()
    with zipfile.ZipFile(tmp_path / "taught.session.zip") as zf:
        assert sorted(n for n in zf.namelist() if n.startswith("speech/")) == [
            "speech/flower/teacher_nohash_0.wav", "speech/flower/teacher_nohash_1.wav",
            "speech/flower/teacher_nohash_3.wav", "speech/point/teacher_nohash_2.wav"]
        assert sum(n.startswith("environment/") for n in zf.namelist()) == 50
    assert (tmp_path / "taught.rrd").exists() and not (tmp_path / "taught.parts").exists()


@pytest.mark.parametrize("argv, named", [
    (["teach", "--resume", "nowhere"], "is not a folder"),
    (["teach", "--resume", "empty"], "holds no teaching session"),
    (["teach", "--resume", "out"], "is an output folder: name the session's data folder in it, out/s.data"),
    (["teach", "--resume", "out/plain"], "is not a <run-id>.data folder"),
    (["teach", "--resume", "s.data"], "--seed 0: the session of --resume s.data was taught with --seed 5"),
    (["teach", "--resume", "s.data", "--seed", "5", "--run-id", "t"], "--run-id t: --resume s.data is the session 's'"),
], ids=["missing", "empty", "the --out folder", "not a data folder", "another seed", "another run id"])
def test_resume_of_a_folder_without_its_session_is_one_line_naming_it(argv, named, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "empty").mkdir()
    for kept in ("out/s.data/teacher", "out/plain/teacher", "s.data/teacher"):
        (tmp_path / kept).mkdir(parents=True)
        (tmp_path / kept / "session.json").write_text('{"scenario": "paper2010", "variant": "default", "seed": 5}')
    try:
        code = main(argv)
    except SystemExit as exit_:
        code = exit_.code
    err = capsys.readouterr().err
    errors = [line for line in err.splitlines() if "error" in line]
    assert code == 2 and len(errors) == 1 and "--resume" in errors[0] and named in errors[0], err
    assert "Traceback" not in err and not (tmp_path / "recordings").exists()


# -- a folder read in part, with a stand-in bus --------------------------------------------------------------------
class _Learner:
    """A stand-in bus for :class:`Teacher`: a learner that holds what it was sent and groups all in one task."""

    def __init__(self) -> None:
        self.keys, self.state, self.held, self.sent = Keys("t"), "", set(), []

    def request(self, key, message, model, **_):
        self.sent.append(key)
        if model is LearnerHoldings:
            return LearnerHoldings(setup="setup" in self.held, sound_ids=sorted(i for i in self.held if "env" in i),
                                   demonstration_ids=sorted(i for i in self.held if "demo" in i), learned=False)
        if model is LearnResult:
            return LearnResult(n_tasks=1, labels=[0] * len(message.demonstration_ids), certain_fraction=1.0,
                               tasks=[], steps=1)
        if model is SelectionMessage:
            return SelectionMessage(episode=message.episode, task=0, framing="object", log_scores=[0.0])
        self.held.add(getattr(message, "id", "setup"))
        return Ack(ok=True, id=getattr(message, "id", "setup"))


def test_a_damaged_file_of_the_teacher_is_named_and_the_session_goes_on_from_the_rest(tmp_path, capsys):
    scenario, bus, folder = load_scenario("paper2010"), _Learner(), tmp_path / "teacher"
    teacher = Teacher(bus, scenario, "default", 0, folder=folder)
    rng = np.random.default_rng(0)
    teacher.start([Sound(0.1 * rng.standard_normal(4000), 8000) for _ in range(3)])
    for centre in ([0.0, 1.5], [0.4, 1.2], [-1.2, 0.3]):
        teacher.demonstrate(DemonstrationRequest(said="nothing", points=circle(centre), object=centre))
    teacher.reproduce(ReproductionRequest(said="nothing", hand=[0.0, -1.4], object=[0.0, 1.5]))  # no outcome comes
    (folder / "demos" / "demo-001.npz").write_bytes(b"PK\x03\x04 not a zip")
    (folder / "learned.json").write_text('{"result": ')
    kept = json.loads((folder / "episodes.json").read_text())
    (folder / "episodes.json").write_text(json.dumps({**kept, "episodes": kept["episodes"] + [{"episode": "x"}]}))
    capsys.readouterr()

    again = Teacher(bus, scenario, "default", 0, folder=folder)
    assert again.restore() and again.ready
    lines = [line for line in capsys.readouterr().out.splitlines() if "cannot be taken up" in line]
    assert [line.split(" cannot")[0].rsplit("/", 1)[-1] for line in lines] == [
        "demo-001.npz", "learned.json", "episodes.json"], lines
    assert [d.id for d in again.session.demonstrations] == ["demo-000", "demo-002"] and again.learned is None
    assert [(e["episode"], e["ended_by"]) for e in again.episodes] == [(0, "interrupted")] and again.episode == 1
    assert len(again.session.environment) == 3 and again.session.own_voice
    bus.sent.clear()
    again.catch_up()  # the learner holds all: nothing is sent again, and the two read are grouped
    assert bus.sent == [bus.keys.learner_holds, bus.keys.learner_learn] and again.learned.labels == [0, 0]
    state = again.demonstrate(DemonstrationRequest(said="nothing", points=circle([0, 1]), object=[0, 1]))
    assert [d["id"] for d in state["demonstrations"]] == ["demo-000", "demo-002", "demo-003"]
