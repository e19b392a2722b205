"""``imitlang teach`` over HTTP, without a browser: the token, the Host, bad input (issue 15, item 2).

The real processes run (router, learner, robot, teacher); requests come from
this test as another local process would send them.
"""

from __future__ import annotations

import base64
import io
import urllib.request

import numpy as np
import pytest
import soundfile
from deployment import CpuHogs
from teach_session import TeachSession

from imitlang.io.protocol import Ack, Keys, LearnResult
from imitlang.services.teacher import DemonstrationRequest, Teacher
from imitlang.world.scenario import load_scenario


def wav_base64(seconds: float, rate: int = 8000) -> str:
    buffer = io.BytesIO()
    soundfile.write(buffer, np.zeros(int(seconds * rate), np.float32), rate, format="WAV", subtype="PCM_16")
    return base64.b64encode(buffer.getvalue()).decode()


def circle(centre, radius=0.5, laps=2.2, n=150):
    s = np.linspace(0, 2 * np.pi * laps, n)
    return np.c_[centre[0] + radius * np.cos(s), centre[1] + radius * np.sin(s), np.linspace(0, 2, n)].tolist()


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    s = TeachSession(tmp_path_factory.mktemp("teach"))
    yield s
    s.close()


def test_the_page_is_served_only_with_its_token_and_only_as_127_0_0_1(session):
    assert session.base.startswith("http://127.0.0.1:")
    for token in ("", "wrong", session.token[:-1]):
        status, text = session.call("/", token=token)
        assert status == 403 and "token" in text and session.token not in text
    status, text = session.call("/api/table", token="")
    assert status == 403
    request = urllib.request.Request(session.base + "/?token=" + session.token, headers={"Host": "attacker.example"})
    with pytest.raises(urllib.error.HTTPError) as refused:
        urllib.request.urlopen(request, timeout=30)
    assert refused.value.code == 403
    status, page = session.call("/?token=" + session.token, token="")
    assert status == 200 and "<canvas" in page and session.token not in page


def test_bad_input_gets_its_reason_and_changes_nothing(session):
    obj = [0.0, 1.5]
    status, answer = session.call("/api/demonstration", {"said": "nothing", "points": circle(obj), "object": obj})
    assert status == 400 and "environment sounds" in answer["error"]
    status, answer = session.call("/api/environment", {"sounds": []})
    assert status == 200 and answer["environment_sounds"] > 0, answer

    bad = [
        ({"raw": b"{not json"}, "not JSON"),
        ({"body": ["a", "list"]}, "JSON object"),
        ({"body": {"said": "nothing", "points": [], "object": obj}}, "empty"),
        ({"body": {"said": "microphone", "wav": "%%%", "points": circle(obj), "object": obj}}, "broken upload"),
        ({"body": {"said": "microphone", "wav": base64.b64encode(b"RIFFxxxxWAVE").decode(), "points": circle(obj),
                   "object": obj}}, "not a sound file"),
        ({"body": {"said": "microphone", "wav": wav_base64(11.0), "points": circle(obj), "object": obj}},
         "at most 10 s"),
        ({"body": {"said": "synthesizer", "points": circle(obj), "object": obj}}, "type the word"),
        ({"body": {"said": "nothing", "points": circle(obj), "object": "here"}},
         "object (the object's position [x, y]): Input should be a valid list"),
        ({"body": {"said": "nothing", "points": circle(obj)}}, "object (the object's position [x, y]): Field required"),
        ({"body": {"said": "nothing", "points": [[0, 1.5]] * 20, "object": obj}},
         "points.0 (the drawing, [x, y, t] in table units and seconds): List should have at least 3 items"),
        ({"body": {"said": "shouting", "points": circle(obj), "object": obj}},
         "said (how the word was said): Input should be 'microphone', 'synthesizer' or 'nothing'"),
        ({"body": {"said": "nothing", "points": circle(obj), "object": obj, "colour": "red"}},
         "colour: Extra inputs are not permitted"),
    ]
    for request, reason in bad:
        status, answer = session.call("/api/demonstration", request.get("body"), raw=request.get("raw"))
        assert status == 400 and reason in answer["error"] and "\n" not in answer["error"], (request, answer)
    status, answer = session.call("/api/reproduce", {"said": "nothing", "hand": [0], "object": obj})
    assert status == 400 and answer["error"].startswith("hand (the hand's start [x, y]): List should have at least 2")
    status, answer = session.call("/api/reproduce", {"said": "nothing", "hand": [0, -1.4], "object": obj})
    assert status == 400 and "at least two demonstrations" in answer["error"]
    status, answer = session.call("/api/environment", {"sounds": "apple"})
    assert status == 400 and answer["error"].startswith("sounds (the person's words, each a base64 WAV"), answer
    status, state = session.call("/api/state")
    assert state["demonstrations"] == [] and state["learned"] is None

    status, answer = session.call("/api/demonstration", {"said": "nothing", "points": circle(obj), "object": obj})
    assert status == 200 and [d["id"] for d in answer["demonstrations"]] == ["demo-000"], answer
    status, answer = session.call("/api/demonstration", {"said": "synthesizer", "word": "flower",
                                                         "points": circle([0.5, 1.2]), "object": [0.5, 1.2]})
    assert status == 200 and answer["learned"]["n_tasks"] >= 1 and len(answer["learned"]["labels"]) == 2


@pytest.mark.parametrize("problem", ["busy port", "no scenario", "bad port"])
def test_a_setup_error_of_teach_is_one_line_naming_it_and_nothing_starts(tmp_path, problem):
    import socket
    import subprocess
    import sys

    from deployment import ENV, pids_matching

    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        argv, named = {"busy port": (["--port", str(busy.getsockname()[1])], "--port"),
                       "no scenario": (["--scenario", "nowhere.json"], "nowhere.json"),
                       "bad port": (["--port", "70000"], "--port")}[problem]
        done = subprocess.run([sys.executable, "-m", "imitlang", "teach", "--out", "out", "--run-id", "bad", *argv],
                              cwd=tmp_path, env=ENV, capture_output=True, text=True, timeout=120)
    assert done.returncode == 2, done.stdout + done.stderr
    error = [line for line in done.stderr.splitlines() if "error" in line]
    assert len(error) == 1 and named in error[0] and "Traceback" not in done.stderr, done.stderr
    assert pids_matching("--run bad") == [] and not (tmp_path / "out").exists()


def test_the_persons_own_words_become_the_learners_environment(tmp_path):
    """Step 1 with one's own voice: a handful of recorded words, then demonstrations said into the microphone,
    on a loaded machine (the first heard demonstration makes the learner learn its speech prototypes)."""
    from imitlang.speech.sources import SynthesizerSource

    rng = np.random.default_rng(3)
    voice = SynthesizerSource()

    def said(word):
        sound = voice.utterance(word, rng)
        buffer = io.BytesIO()
        soundfile.write(buffer, sound.wave, sound.sample_rate, format="WAV", subtype="PCM_16")
        return base64.b64encode(buffer.getvalue()).decode()

    with CpuHogs(per_core=2, seconds=300):  # two busy processes per core: the long work must time nothing out
        session = TeachSession(tmp_path)
        try:
            status, answer = session.call("/api/environment", {"sounds": [said("apple"), said("river")]})
            assert status == 400 and "at least 3 words" in answer["error"]
            words = ["apple", "river", "flower", "point", "garden", "flower"]
            status, answer = session.call("/api/environment", {"sounds": [said(w) for w in words]})
            assert status == 200 and answer == {"environment_sounds": 6, "own_voice": True}, answer
            for word, centre in [("flower", [0.0, 1.5]), ("flower", [0.4, 1.2]), ("point", [-0.3, 1.8])]:
                status, answer = session.call("/api/demonstration", {
                    "said": "microphone", "wav": said(word), "word": word, "points": circle(centre), "object": centre})
                assert status == 200, answer
            assert len(answer["learned"]["labels"]) == 3
            assert session.call("/api/finish", {})[0] == 200
            assert session.finish(120) == 0, session.output()
        finally:
            session.close()
    import zipfile

    with zipfile.ZipFile(tmp_path / "taught.session.zip") as zf:
        assert sum(n.startswith("environment/") for n in zf.namelist()) == 6
        assert sorted(n for n in zf.namelist() if n.startswith("speech/")) == [
            "speech/flower/teacher_nohash_0.wav", "speech/flower/teacher_nohash_1.wav",
            "speech/point/teacher_nohash_2.wav"]


class _TimingOutBus:
    """A stand-in bus for :class:`Teacher`: the first demonstration's request times out, the rest are held."""

    def __init__(self) -> None:
        self.keys, self.state, self.sent, self.timed_out = Keys("t"), "", [], False

    def request(self, key, message, model, **_):
        self.sent.append(key)
        if model is Ack:
            if not self.timed_out:
                self.timed_out = True
                raise TimeoutError(f"no reply on {key} within 60 s (12 tries)")
            return Ack(ok=True, id=message.id)
        return LearnResult(n_tasks=1, labels=[0] * len(message.demonstration_ids), certain_fraction=1.0, tasks=[],
                           steps=1)


def test_a_drawing_after_a_timed_out_one_gets_an_id_of_its_own():
    teacher = Teacher(_TimingOutBus(), load_scenario("paper2010"), "default", 0)
    teacher.ready = True
    drawn = DemonstrationRequest(said="nothing", points=circle([0.0, 1.5]), object=[0.0, 1.5])
    with pytest.raises(TimeoutError):
        teacher.demonstrate(drawn)
    teacher.demonstrate(drawn)
    state = teacher.demonstrate(drawn)
    assert [d["id"] for d in state["demonstrations"]] == ["demo-001", "demo-002"]
    assert teacher.bus.sent[:3] == [teacher.bus.keys.demo(f"demo-00{i}") for i in range(3)]
