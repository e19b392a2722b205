"""A person teaching through the page, in a real headless Chromium (issue 15, item 4).

``imitlang teach`` runs for real (router, learner, robot, teacher); the
browser is driven as a person would use it: it skips the environment
sounds (the synthesizer's are used), draws three demonstrations of a circle
around the object while "saying" flower into the microphone (a WAV file is
the fake microphone), three of a square on the table with "point" typed for
the synthesizer, checks that the page shows two tasks with the right
members, asks for a reproduction twice (the microphone's word, then the
typed one) and checks that the robot's path is drawn and that the task the
learner chose is the one taught with that word. It also draws a scribble too
short to be a demonstration and checks that the page says so and keeps
nothing of it. The screenshot goes to ``$IMITLANG_SCREENSHOT`` when set (the
README's picture: ``IMITLANG_SCREENSHOT=docs/img/teach.png pytest
tests/test_teach_browser.py``).
"""

from __future__ import annotations

import asyncio
import io
import json
import os
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest
from browser import CHROMIUM, BrowserError, Chromium
from teach_session import TeachSession

from imitlang.cli import main
from imitlang.io.recording import load

pytestmark = pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed (apt-get install chromium)")


def fake_microphone(path, word: str = "flower") -> None:
    """A WAV file of one synthesized word and a pause, at 48 kHz (the file loops as the microphone)."""
    import soundfile
    from scipy.signal import resample_poly

    from imitlang.speech.sources import SynthesizerSource

    sound = SynthesizerSource().utterance(word, np.random.default_rng(5))
    wave = resample_poly(sound.wave, 320, 147)  # 22,050 Hz -> 48,000 Hz
    wave = np.concatenate([wave, np.zeros(int(0.4 * 48000))]).astype(np.float32)
    soundfile.write(str(path), wave, 48000, subtype="PCM_16")


def drawn_by_hand(task: str, hand, obj, seed: int, points: int = 150) -> np.ndarray:
    """A person's mouse path for a paper2010 task from ``hand``, as the simulated demonstrator draws it
    (``"a"``: a circle round the object, ``"c"``: a square on the table), thinned to about ``points``."""
    from imitlang.world.hand_paths import demonstrate
    from imitlang.world.scenario import load_scenario

    scenario = load_scenario("paper2010")
    spec = next(t for t in scenario.tasks if t.name == task)
    path = demonstrate(spec, np.asarray(hand), np.asarray(obj), scenario.noise, np.random.default_rng(seed))
    return path[::max(1, len(path) // points)]


async def to_screen(browser, points) -> list[tuple[float, float]]:
    """Table units to the page's pixels, with the page's own transform."""
    return [tuple(p) for p in await browser.evaluate(
        "(() => { const r = document.getElementById('table').getBoundingClientRect(); "
        f"return {json.dumps(np.asarray(points).tolist())}.map(p => {{ const c = toCanvas(p); "
        "return [r.x + c[0], r.y + c[1]]; }); })()")]


async def demonstrate(browser, task, n_before: int) -> None:
    hand, obj = await browser.evaluate("[teaching.hand, teaching.object]")
    path = drawn_by_hand(task, hand, obj, seed=n_before)
    await browser.drag(await to_screen(browser, path), seconds=1.8)
    await browser.wait_for(f"teaching.state.demonstrations.length === {n_before + 1} && !teaching.busy", 120,
                           f"demonstration {n_before + 1} to be taken")


async def reproduce(browser, said: str, hand=(0.0, -1.4)) -> dict:
    await browser.click(said)
    before = await browser.evaluate("teaching.outcome ? teaching.outcome.episode : -1")
    x, y = (await to_screen(browser, [hand]))[0]
    await browser.mouse("mousePressed", x, y)
    await browser.mouse("mouseReleased", x, y, buttons=0)
    await browser.click("#reproduce")
    await browser.wait_for(f"teaching.outcome && teaching.outcome.episode > {before}", 120, "the robot's episode")
    return await browser.evaluate("({selection: teaching.selection, path: robotPath().length, "
                                  "choice: document.getElementById('choice').textContent})")


async def download(browser, folder) -> Path:
    """Click the page's download link; the file the browser saved."""
    folder.mkdir()
    try:
        await browser.send("Browser.setDownloadBehavior", behavior="allow", downloadPath=str(folder))
    except BrowserError:
        await browser.send("Page.setDownloadBehavior", behavior="allow", downloadPath=str(folder))
    await browser.click("#download")
    deadline = time.monotonic() + 60
    while not [f for f in folder.glob("*.zip")]:
        assert time.monotonic() < deadline, list(folder.iterdir())
        await asyncio.sleep(0.2)
    return next(folder.glob("*.zip"))


async def teach_in_browser(session: TeachSession, microphone, screenshot, downloads) -> dict:
    async with Chromium(fake_microphone=microphone) as browser:
        await browser.navigate(session.url)
        await browser.wait_for("window.teaching && teaching.table", 60, "the page to load")
        await browser.click("#env-skip")
        await browser.wait_for("teaching.state.ready", 120, "the learner to take the synthesizer's sounds")

        # bad input: a scribble too short to be a demonstration
        await browser.drag(await to_screen(browser, [[0.0, 0.0], [0.02, 0.01], [0.03, 0.0]]), seconds=0.2)
        await browser.wait_for("document.getElementById('message').className === 'error'", 30, "the error")
        refused = await browser.evaluate("[document.getElementById('message').textContent, "
                                         "teaching.state.demonstrations.length]")

        await browser.click("#said-mic")
        await browser.type_into("#word", "flower")
        for k in range(3):
            await demonstrate(browser, "a", k)
        await browser.click("#said-synth")
        await browser.type_into("#word", "point")
        for k in range(3, 6):
            await demonstrate(browser, "c", k)
        learned = await browser.evaluate("({learned: teaching.state.learned, "
                                         "shown: document.querySelectorAll('#tasks li').length, "
                                         "summary: document.getElementById('summary').textContent})")

        await browser.click("#mode-ask")
        spoken = await reproduce(browser, "#said-mic")
        typed = await reproduce(browser, "#said-synth")
        await browser.screenshot(screenshot)
        downloaded = await download(browser, downloads)
        await browser.click("#finish")
        return {"refused": refused, "learned": learned, "spoken": spoken, "typed": typed,
                "downloaded": downloaded, "console": browser.console}


def test_a_person_teaches_two_tasks_in_the_browser(tmp_path):
    microphone = tmp_path / "flower.wav"
    fake_microphone(microphone)
    screenshot = os.environ.get("IMITLANG_SCREENSHOT") or str(tmp_path / "teach.png")
    session = TeachSession(tmp_path / "out")
    try:
        seen = asyncio.run(asyncio.wait_for(
            teach_in_browser(session, microphone, screenshot, tmp_path / "downloads"), 600))
        assert session.finish(120) == 0, session.output()
    finally:
        session.close()
    message, kept = seen["refused"]
    assert "too short" in message and kept == 0, seen["refused"]

    learned = seen["learned"]["learned"]
    labels = learned["labels"]
    assert learned["n_tasks"] == 2, (learned, session.output())
    assert len(set(labels[:3])) == 1 and len(set(labels[3:])) == 1 and labels[0] != labels[3], labels
    assert seen["learned"]["shown"] == 2 and seen["learned"]["summary"].startswith("2 task(s)")
    tasks = {t["index"]: t for t in learned["tasks"]}
    assert tasks[labels[0]]["framing"] == "object" and tasks[labels[3]]["framing"] == "absolute", tasks
    assert all(t["speech_triggers"] for t in tasks.values()), tasks

    for said, members in ((seen["spoken"], labels[0]), (seen["typed"], labels[3])):
        assert said["selection"]["task"] == members, (said, labels)
        assert said["path"] > 100, said  # the robot's path, drawn from its states
        assert f"task {members}" in said["choice"]

    assert os.path.getsize(screenshot) > 20_000
    out = tmp_path / "out"
    assert (out / "taught.rrd").stat().st_size > 0
    with zipfile.ZipFile(out / "taught.session.zip") as zf, zipfile.ZipFile(seen["downloaded"]) as got:
        names = zf.namelist()
        npz = np.load(io.BytesIO(zf.read("session.npz")))
        assert got.namelist() == names
        downloaded = np.load(io.BytesIO(got.read("session.npz")))
        assert all(np.array_equal(downloaded[k], npz[k]) for k in npz.files)
    assert sum(n.startswith("speech/flower/") for n in names) == 3
    assert sum(n.startswith("speech/point/") for n in names) == 3
    assert [str(npz[f"label_{i:03d}"]) for i in range(6)] == ["flower"] * 3 + ["point"] * 3

    # the data set is one that imitlang group reads and groups as the learner did
    with zipfile.ZipFile(out / "taught.session.zip") as zf:
        zf.extractall(tmp_path / "session")
    assert main(["group", str(tmp_path / "session" / "session.npz"), "--json", str(tmp_path / "group.json")]) == 0
    grouped = json.loads((tmp_path / "group.json").read_text())
    assert grouped["tasks_found"] == 2 and grouped["ari"] == 1.0, grouped

    # the recording holds one regrouping per demonstration from the second, and the two episodes
    run = load(out / "taught.rrd")
    assert sorted(run.arrivals) == [2, 3, 4, 5, 6]
    assert all(run.arrivals[n].shape[1] == n for n in run.arrivals)  # each regrouping's memberships of all held
    assert run.memberships.shape[1] == 6 and list(run.labels) == labels
    assert [e.episode for e in run.episodes] == [0, 1]
    assert [e.selected_task for e in run.episodes] == [labels[0], labels[3]]
    assert all(len(e.path) > 100 for e in run.episodes)
