"""A person teaching through the page, in real headless Chromiums (issue 15, item 4; issue 25, items 2 to 4).

``imitlang teach`` runs for real (router, learner, robot, teacher), with
two busy processes per core beside it the whole time (``CpuHogs``); two
tabs hold the page, as two browsers, one at 1400 x 900 with a WAV file as
its microphone, one narrow (900 x 1000), and both are driven as a person
would use them:

* the layout: the canvas keeps the table's aspect ratio with the side
  panel at its tallest, the hand's dot stays round and the object square on
  the screen (read from screenshots), Download and Finish are in view;
* a double-clicked Skip (the synthesizer's sounds) sends one request and
  shows no error; a stroke that leaves the table is refused on the page,
  and by the server for a client that sends one; a scribble too short says
  how long it was, in table units;
* three circles around the object "said" into the wide tab's microphone
  (flower), then three squares on the table typed for the synthesizer
  (point) in the narrow tab: each drawing starts on the dot seen on the
  screen and what the teacher got follows the drawn path within a pixel; the
  other tab shows each demonstration and regrouping as it comes, and a task
  keeps its number and colour over the six regroupings;
* reproductions: the microphone's word (a second Reproduce while the robot
  moves is refused and changes nothing), the typed word from the narrow
  tab (both tabs show the episode with its label), and the object at the
  table's edge, where the circle's path leaves the table and is stopped;
* the session downloaded, then finished: both tabs say where the files are,
  and a later action says the session is over.

It then checks the data set (``imitlang group`` reads it) and the
recording. The screenshot of the wide tab after the typed reproduction goes
to ``$IMITLANG_SCREENSHOT`` when set (the README's picture:
``IMITLANG_SCREENSHOT=docs/img/teach.png pytest tests/test_teach_browser.py``).
"""

from __future__ import annotations

import asyncio
import contextlib
import io
import json
import os
import signal
import threading
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest
from browser import CHROMIUM, BrowserError, Chromium
from deployment import CpuHogs, pids_matching
from teach_session import TeachSession

from imitlang.cli import main
from imitlang.io.recording import load
from imitlang.io.teaching import stable_task_numbers

pytestmark = pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed (apt-get install chromium)")

WIDE, NARROW = (1400, 900), (900, 1000)


def fake_microphone(path, word: str = "flower") -> None:
    """A WAV file of one synthesized word and a pause, at 48 kHz (the file loops as the microphone)."""
    import soundfile
    from scipy.signal import resample_poly

    from imitlang.speech.sources import SynthesizerSource

    sound = SynthesizerSource().utterance(word, np.random.default_rng(5))
    wave = resample_poly(sound.wave, 320, 147)  # 22,050 Hz -> 48,000 Hz
    wave = np.concatenate([wave, np.zeros(int(0.4 * 48000))]).astype(np.float32)
    soundfile.write(str(path), wave, 48000, subtype="PCM_16")


def drawn_by_hand(task: str, hand, obj, seed: int, points: int = 120) -> np.ndarray:
    """A person's mouse path for a paper2010 task from ``hand``, as the simulated demonstrator draws it
    (``"a"``: a circle round the object, ``"c"``: a square on the table), thinned to about ``points``."""
    from imitlang.world.hand_paths import demonstrate
    from imitlang.world.scenario import load_scenario

    scenario = load_scenario("paper2010")
    spec = next(t for t in scenario.tasks if t.name == task)
    path = demonstrate(spec, np.asarray(hand), np.asarray(obj), scenario.noise, np.random.default_rng(seed))
    return np.vstack([[hand], path[::max(1, len(path) // points)]])


# -- the page as it is drawn on the screen ----------------------------------------------------------------------
#: The canvas's box on the screen (without its border), its pixels, the table units per canvas pixel, the side
#: panel's height, where Download and Finish are, and whether step 1 shows: read by the test, not the page.
GEOMETRY = """(() => {
  const c = document.getElementById('table'), r = c.getBoundingClientRect(), css = getComputedStyle(c);
  const b = (side) => parseFloat(css['border' + side + 'Width']);
  const bottom = (id) => document.getElementById(id).getBoundingClientRect().bottom;
  return {x: r.left + b('Left'), y: r.top + b('Top'), w: r.width - b('Left') - b('Right'),
          h: r.height - b('Top') - b('Bottom'), pixels: [c.width, c.height], unit: 1 / scale().s,
          aside: document.querySelector('aside').getBoundingClientRect().height,
          buttons: Math.max(bottom('download'), bottom('finish')), viewport: [innerWidth, innerHeight],
          step1: getComputedStyle(document.getElementById('setup')).display !== 'none',
          tasks: document.querySelectorAll('#tasks li').length};
})()"""


#: Counts the requests the page sends, by route (the browser test's own instrument, not the page's).
COUNT_REQUESTS = """(() => {
  window.requested = {}; const send = window.fetch;
  window.fetch = (path, ...rest) => { requested[path] = (requested[path] || 0) + 1; return send(path, ...rest); };
})()"""


async def geometry(browser) -> dict:
    return await browser.evaluate(GEOMETRY)


async def to_screen(browser, points) -> np.ndarray:
    """Table units to screen pixels: the page's drawing transform (``toCanvas``), then the canvas's box."""
    g = await geometry(browser)
    canvas = np.array(await browser.evaluate(f"{json.dumps(np.asarray(points)[:, :2].tolist())}.map(toCanvas)"))
    return np.c_[g["x"] + canvas[:, 0] * g["w"] / g["pixels"][0], g["y"] + canvas[:, 1] * g["h"] / g["pixels"][1]]


def screen_pixel(g: dict) -> float:
    """Table units per screen pixel."""
    return g["unit"] * g["pixels"][0] / g["w"]


async def shapes_seen(browser) -> dict:
    """The hand's dot (black) and the object (orange) as they are on the screen: centre and width, height."""
    from PIL import Image

    g = await geometry(browser)
    image = np.asarray(Image.open(io.BytesIO(await browser.screenshot())).convert("RGB")).astype(int)
    x0, y0 = int(np.ceil(g["x"])), int(np.ceil(g["y"]))
    part = image[y0:int(g["y"] + g["h"]), x0:int(g["x"] + g["w"])]
    seen = {}
    for name, colour in (("dot", (0, 0, 0)), ("object", (255, 140, 0))):
        ys, xs = np.nonzero(np.abs(part - colour).sum(axis=2) < 60)
        seen[name] = {"centre": [x0 + xs.mean() + 0.5, y0 + ys.mean() + 0.5],
                      "size": [int(xs.max() - xs.min() + 1), int(ys.max() - ys.min() + 1)]}
    return seen


def distance_to_path(points: np.ndarray, path: np.ndarray) -> np.ndarray:
    """Each point's distance to the polyline ``path``."""
    a, b = path[:-1], path[1:]
    ab = b - a
    t = np.clip(np.einsum("pij,ij->pi", points[:, None, :] - a, ab) / np.maximum((ab ** 2).sum(axis=1), 1e-12), 0, 1)
    nearest = a + t[..., None] * ab
    return np.linalg.norm(points[:, None, :] - nearest, axis=2).min(axis=1)


# -- what a person does -------------------------------------------------------------------------------------------
async def open_page(browser, url: str) -> dict:
    await browser.navigate(url)
    await browser.wait_for("window.teaching && teaching.table && teaching.state.version >= 0", 60, "the page")
    return await geometry(browser)


async def demonstrate(browser, task: str, n_before: int, look: bool = False) -> dict:
    """Draw a demonstration of ``task``; what was drawn and what the teacher got (the hand it was sent)."""
    await browser.evaluate("document.getElementById('table').scrollIntoView({block: 'nearest'})")
    hand, obj = await browser.evaluate("[teaching.hand, teaching.object]")
    path = drawn_by_hand(task, hand, obj, seed=n_before)
    screen = await to_screen(browser, path)
    seen = await shapes_seen(browser) if look else None
    await browser.drag([tuple(p) for p in screen], seconds=1.2)
    await browser.wait_for(f"teaching.state.demonstrations.length === {n_before + 1} && !teaching.busy", 120,
                           f"demonstration {n_before + 1} to be taken")
    got = await browser.evaluate(f"({{hand: teaching.state.demonstrations[{n_before}].hand, sent: teaching.sent, "
                                 "learned: teaching.state.learned, version: teaching.state.version, "
                                 "message: document.getElementById('message').textContent})")
    return {"path": path, "screen": screen, "hand_before": hand, "seen": seen, "geometry": await geometry(browser),
            **got}


async def reproduce(browser, said: str, hand=(0.0, -1.4)) -> dict:
    await browser.click(said)
    await browser.evaluate("document.getElementById('table').scrollIntoView({block: 'nearest'})")
    before = await browser.evaluate("teaching.state.episodes.length")
    x, y = (await to_screen(browser, np.array([hand])))[0]
    await browser.mouse("mousePressed", x, y)
    await browser.mouse("mouseReleased", x, y, buttons=0)
    await browser.click("#reproduce")
    await browser.wait_for(f"teaching.state.episodes.length > {before}", 60, "the learner's selection")
    return await browser.evaluate("latestEpisode()")


async def episode_over(browser, episode: int, shown: str | None = None) -> dict:
    """The page once ``episode`` has ended there (and, with ``shown``, once its label says that too: the
    outcome and the teacher's word on it come as two events)."""
    ended = f"(e => e && e.ended_by)(episodeOf({episode}))"
    if shown is not None:
        ended += (f" && [...document.querySelectorAll('#episodes li')][{episode}]?.textContent.includes("
                  f"{shown!r})")
    await browser.wait_for(ended, 120, f"episode {episode} to end" + (f", said: {shown}" if shown else ""))
    return await browser.evaluate(f"({{episode: episodeOf({episode}), path: robotPath().length, "
                                  "labels: [...document.querySelectorAll('#episodes li')].map(li => li.textContent), "
                                  "message: document.getElementById('message').textContent})")


async def message(browser) -> list[str]:
    return await browser.evaluate("[document.getElementById('message').textContent, "
                                  "document.getElementById('message').className]")


async def tasks_shown(browser) -> list:
    """Each task listed: its number and its swatch's colour; and the number of each demonstration."""
    return await browser.evaluate("({labels: teaching.state.learned && teaching.state.learned.labels, "
                                  "learner: teaching.state.learned && teaching.state.learned.learner_labels, "
                                  "listed: [...document.querySelectorAll('#tasks li')].map(li => [li.value, "
                                  "li.querySelector('.swatch').style.background]), version: teaching.state.version})")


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


@contextlib.contextmanager
def robot_slowed(session: TeachSession, running: float = 0.01, paused: float = 0.09):
    """The session's robot process let run ``running`` s in every ``running + paused`` (SIGSTOP, SIGCONT) for
    the ``with`` block: an episode lasts ten times longer, so that a person's second Reproduce comes during it
    however fast the closed loop is."""
    pids = [int(line.split()[0]) for line in pids_matching(str(session.out)) if " robot " in f" {line} "]
    assert len(pids) == 1, pids
    done = threading.Event()

    def throttle():
        while not done.is_set():
            os.kill(pids[0], signal.SIGSTOP)
            done.wait(paused)
            os.kill(pids[0], signal.SIGCONT)
            done.wait(running)

    thread = threading.Thread(target=throttle, daemon=True)
    thread.start()
    try:
        yield
    finally:
        done.set()
        thread.join()
        os.kill(pids[0], signal.SIGCONT)


async def teach_in_two_tabs(session: TeachSession, microphone, screenshot, downloads) -> dict:
    seen: dict = {"drawn": [], "shown": []}
    async with Chromium(fake_microphone=microphone, width=WIDE[0], height=WIDE[1]) as wide, \
            Chromium(width=NARROW[0], height=NARROW[1]) as narrow:
        seen["at load"] = [await open_page(wide, session.url), await open_page(narrow, session.url)]

        await wide.evaluate(COUNT_REQUESTS)
        await wide.click("#env-skip", clicks=2)  # a double click: one request
        await wide.wait_for("teaching.state.ready && !teaching.busy", 120, "the learner to take the sounds")
        await narrow.wait_for("teaching.state.ready", 30, "the other tab to be told")
        await asyncio.sleep(0.5)  # the answer to a second request would have come by now
        seen["skip"] = [*await message(wide), await wide.evaluate("window.requested")]
        seen["narrow step 1"] = await narrow.evaluate("getComputedStyle(document.getElementById('setup')).display")

        # a stroke that leaves the table, in the narrow tab: refused there, nothing sent
        version = await narrow.evaluate("teaching.state.version")
        off = await to_screen(narrow, np.c_[np.full(15, -2.0), np.linspace(-1.0, -2.3, 15)])
        await narrow.drag([tuple(p) for p in off], seconds=0.3)
        await narrow.wait_for("document.getElementById('message').className === 'error'", 30, "the refusal")
        await asyncio.sleep(0.5)  # a request it sent would have changed the session by now
        seen["off the table"] = [*await message(narrow), version, await narrow.evaluate(
            "[teaching.state.version, teaching.state.demonstrations.length]")]
        # ... and by the server, for a client that sends one
        far = [[0.0, y, 0.1 * i] for i, y in enumerate(np.linspace(-1.0, -4.7, 30))]
        seen["server off the table"] = session.call("/api/demonstration", {"said": "nothing", "points": far,
                                                                           "object": [0.0, 1.5]})
        # a scribble too short
        await wide.drag([tuple(p) for p in await to_screen(wide, np.array([[0.0, 0.0], [0.02, 0.01], [0.03, 0.0]]))],
                        seconds=0.2)
        await wide.wait_for("document.getElementById('message').textContent.includes('too short')", 30, "too short")
        seen["too short"] = [*await message(wide), await wide.evaluate("teaching.state.demonstrations.length")]

        await wide.click("#said-mic")
        await wide.type_into("#word", "flower")
        await narrow.type_into("#word", "point")
        for k in range(6):
            tab, other = (wide, narrow) if k < 3 else (narrow, wide)
            seen["drawn"].append(await demonstrate(tab, "a" if k < 3 else "c", k, look=k in (0, 3)))
            await other.wait_for(f"teaching.state.version >= {seen['drawn'][-1]['version']}", 30, "the other tab")
            seen["shown"].append([await tasks_shown(wide), await tasks_shown(narrow)])
        seen["tallest"] = [await geometry(wide), await geometry(narrow)]

        await wide.click("#mode-ask")
        with robot_slowed(session):  # Reproduce again while the episode runs
            first = await reproduce(wide, "#said-mic")
            await wide.wait_for("robotPath().length > 0", 60, "the robot to move")
            before = await wide.evaluate("[robotPath().length, document.querySelectorAll('#episodes li').length]")
            await wide.click("#reproduce")
            await wide.wait_for("document.getElementById('message').textContent.includes('still reproducing')", 30,
                                "the refusal")
            seen["second reproduce"] = [before, await wide.evaluate(
                "[robotPath().length, document.querySelectorAll('#episodes li').length, latestEpisode().episode]"),
                *await message(wide)]
        seen["spoken"] = await episode_over(wide, first["episode"])

        await narrow.click("#mode-ask")
        typed = await reproduce(narrow, "#said-synth")
        seen["typed"] = [await episode_over(narrow, typed["episode"]), await episode_over(wide, typed["episode"])]
        await wide.screenshot(screenshot)

        # the object at the table's top edge: a circle round it leaves the table
        x, y = (await to_screen(wide, np.array([await wide.evaluate("teaching.object")])))[0]
        top = await geometry(wide)
        await wide.drag([(x, y), (top["x"] + top["w"] / 2, (y + top["y"]) / 2), (top["x"] + top["w"] / 2,
                                                                                 top["y"] - 20)], seconds=0.3)
        seen["edge object"] = await wide.evaluate("teaching.object")
        edge = await reproduce(wide, "#said-mic")
        seen["left"] = await episode_over(wide, edge["episode"], "left the table")
        seen["left narrow"] = await episode_over(narrow, edge["episode"], "left the table")

        # one more demonstration after the episodes: their paths keep their task's number and label
        await wide.click("#mode-teach")
        await wide.click("#new-object")  # off the edge again
        await wide.wait_for("teaching.object[1] < 2.5 && !teaching.busy", 30, "a new place for the object")
        seen["drawn"].append(await demonstrate(wide, "a", 6))
        await narrow.wait_for(f"teaching.state.version >= {seen['drawn'][-1]['version']}", 30, "the other tab")
        seen["shown"].append([await tasks_shown(wide), await tasks_shown(narrow)])
        seen["after"] = await episode_over(wide, first["episode"])
        seen["tallest"].append(await geometry(wide))

        seen["downloaded"] = await download(wide, downloads)
        await wide.click("#finish")
        await wide.wait_for("teaching.finished", 30, "the end")
        await narrow.wait_for("teaching.finished", 30, "the other tab to be told of the end")
        seen["over"] = [await message(wide), await message(narrow)]
        await asyncio.sleep(1.0)  # the server is gone now
        await narrow.evaluate("say('')")  # what the next action says, alone
        await narrow.click("#new-object")
        seen["after the end"] = await message(narrow)
        seen["console"] = wide.console + narrow.console
    return seen


@pytest.fixture(scope="module")
def taught(tmp_path_factory):
    tmp_path = tmp_path_factory.mktemp("browser")
    microphone = tmp_path / "flower.wav"
    fake_microphone(microphone)
    screenshot = os.environ.get("IMITLANG_SCREENSHOT") or str(tmp_path / "teach.png")
    with CpuHogs(per_core=2, seconds=600):  # a loaded machine: the long work must time nothing out
        session = TeachSession(tmp_path / "out")
        try:
            seen = asyncio.run(asyncio.wait_for(
                teach_in_two_tabs(session, microphone, screenshot, tmp_path / "downloads"), 600))
            assert session.finish(120) == 0, session.output()
        finally:
            session.close()
    return {**seen, "tmp": tmp_path, "out": tmp_path / "out", "log": (tmp_path / "out" / "teach.log").read_text(),
            "screenshot": screenshot}


def test_the_canvas_keeps_the_tables_aspect_and_the_page_draws_where_the_person_draws(taught):
    for g in [*taught["at load"], *taught["tallest"]]:
        assert g["w"] / g["h"] == pytest.approx(g["pixels"][0] / g["pixels"][1], rel=0.01), g
    wide_load, narrow_load = taught["at load"]
    assert wide_load["viewport"] == list(WIDE) and narrow_load["viewport"] == list(NARROW)
    assert wide_load["step1"] and taught["tallest"][-1]["tasks"] >= 2
    assert max(g["aside"] for g in [wide_load, taught["tallest"][-1]]) > wide_load["h"]  # the panel at its tallest
    assert wide_load["buttons"] <= WIDE[1] and taught["tallest"][-1]["buttons"] <= WIDE[1]  # Download and Finish

    for drawn in taught["drawn"]:
        pixel = screen_pixel(drawn["geometry"])
        hand = np.array(drawn["hand"])
        assert np.linalg.norm(hand[0] - drawn["hand_before"]) <= pixel, drawn["hand_before"]  # starts at the hand
        assert distance_to_path(hand, drawn["path"]).max() <= pixel  # what the teacher got, on the drawn path
        sent = np.array(drawn["sent"])[:, :2]
        assert len(sent) == len(drawn["path"]) and np.abs(sent - drawn["path"]).max() <= pixel
    for drawn in (taught["drawn"][0], taught["drawn"][3]):  # the dot and the object as the person sees them
        seen, at = drawn["seen"], drawn["screen"][0]
        assert np.linalg.norm(np.array(seen["dot"]["centre"]) - at) <= 1.0, (seen, at)  # drawn from the dot
        assert abs(seen["dot"]["size"][0] - seen["dot"]["size"][1]) <= 1, seen  # round
        assert abs(seen["object"]["size"][0] - seen["object"]["size"][1]) <= 1, seen  # square


def test_bad_strokes_and_double_clicks_are_refused_where_they_are_made(taught):
    text, kind, requested = taught["skip"]
    assert kind != "error" and "heard" in text, taught["skip"]
    assert requested == {"/api/environment": 1}, requested  # the double-clicked Skip sent one request
    assert taught["log"].count("sent the setup and") == 1
    assert taught["narrow step 1"] == "none"
    text, kind, version, (version_after, kept) = taught["off the table"]
    assert version_after == version and kept == 0  # nothing was sent
    assert kind == "error" and text.startswith("the drawing left the table at (") and "the table is x -2.60 to 2.30, " \
        "y -2.00 to 2.80 (table units)" in text, text
    status, answer = taught["server off the table"]
    assert status == 400 and answer["error"].startswith("points: the drawing leaves the table at (0.00, -2.") \
        and "the table is x -2.60 to 2.30, y -2.00 to 2.80 (table units)" in answer["error"], answer
    assert "\n" not in answer["error"]
    text, kind, kept = taught["too short"]
    assert kind == "error" and kept == 0 and "table units long, too short" in text and "at least 0.30 table units" \
        in text, text


def test_the_tabs_show_one_session_and_each_task_keeps_its_number_and_colour(taught):
    shown = taught["shown"]
    for wide, narrow in shown:  # the two tabs alike
        assert wide == narrow
    labels, learner = [wide["labels"] for wide, _ in shown], [wide["learner"] for wide, _ in shown]
    assert labels[0] is None and len(labels) == 7
    circles, squares = labels[5][0], labels[5][3]  # the six demonstrations before the reproductions
    assert labels[5] == [circles] * 3 + [squares] * 3 and labels[6][:6] == labels[5] and labels[6][6] == circles, \
        labels
    given: set[int] = set()
    for k in range(1, 7):  # six regroupings, each numbered from the one before as the teacher does it
        numbers = stable_task_numbers(labels[k - 1] or [], learner[k], given)
        assert labels[k] == [numbers[t] for t in learner[k]], (labels, learner)
        given |= set(labels[k])
        assert labels[k][0] == circles, labels  # the first demonstration's task never changes its number
    settled = next(k for k in range(1, 7) if squares in labels[k])  # the squares have a task of their own
    assert settled <= 4 and all(labels[k][:6] == labels[5][:len(labels[k][:6])] for k in range(settled, 7)), labels
    colours = {number: colour for wide, _ in shown[1:] for number, colour in wide["listed"]}
    assert len(colours) == 2 and colours[circles] != colours[squares]
    assert all(dict(wide["listed"]) == {n: colours[n] for n in dict(wide["listed"])} for wide, _ in shown[1:])

    learned = taught["drawn"][5]["learned"]
    tasks = {t["index"]: t for t in learned["tasks"]}
    assert tasks[circles]["framing"] == "object" and tasks[squares]["framing"] == "absolute", tasks
    assert all(t["speech_triggers"] for t in tasks.values()), tasks


def test_the_robots_paths_keep_their_task_a_refused_reproduce_changes_nothing_and_a_path_off_the_table_stops(
        taught):
    circles, squares = taught["shown"][5][0]["labels"][0], taught["shown"][5][0]["labels"][3]
    (length, listed), (length_after, listed_after, latest), text, kind = taught["second reproduce"]
    assert kind == "error" and "still reproducing episode 0" in text
    assert length_after >= length and listed_after == listed == 1 and latest == 0  # the path is still there
    spoken = taught["spoken"]
    assert spoken["episode"]["task"] == circles and spoken["path"] > 100
    assert spoken["labels"][0].startswith(f"episode 0: the robot reproduces task {circles} (framing object)")
    in_narrow, in_wide = taught["typed"]
    assert in_narrow["episode"]["task"] == squares and in_narrow["labels"] == in_wide["labels"]
    assert in_wide["labels"][1].startswith(f"episode 1: the robot reproduces task {squares}") and in_wide["path"] > 100
    assert len(in_wide["labels"]) == 2  # only the session's episodes, each with its own label

    assert taught["edge object"][1] == pytest.approx(2.8)  # dragged up to the edge, and kept on the table
    left = taught["left"]
    where = left["episode"]["left"]
    assert left["episode"]["task"] == circles and where is not None and where["at"][1] > 2.8, left
    said = f"the robot's path left the table at ({where['at'][0]:.2f}, {where['at'][1]:.2f}); stopped"
    assert said in left["message"] and said in left["labels"][2] and said in taught["left narrow"]["labels"][2]
    assert left["episode"]["ended_by"] == "aborted" and left["episode"]["ticks"] <= where["tick"] + 20, left

    after = taught["after"]  # a regrouping later, every episode keeps its task, its colour and its label
    assert after["labels"][:3] == left["labels"][:3]


def test_after_finish_every_tab_says_where_the_files_are_and_later_actions_say_it_is_over(taught):
    out = taught["out"].resolve()
    for text, kind in taught["over"]:
        assert text.startswith(f"Teaching is over: the session's data set is written to {out}/taught.session.zip "
                               f"and the recording to {out}/taught.rrd"), text
        assert kind == "over"
    text, kind = taught["after the end"]
    assert text.startswith("Teaching is over") and "Failed to fetch" not in text and kind != "error"
    assert not [c for c in taught["console"] if c.startswith("exception")], taught["console"]


def test_the_session_is_the_data_set_and_the_recording_of_what_was_taught(taught):
    assert os.path.getsize(taught["screenshot"]) > 20_000
    out, learned = taught["out"], taught["drawn"][-1]["learned"]
    assert (out / "taught.rrd").stat().st_size > 0
    with zipfile.ZipFile(out / "taught.session.zip") as zf, zipfile.ZipFile(taught["downloaded"]) as got:
        names = zf.namelist()
        npz = np.load(io.BytesIO(zf.read("session.npz")))
        downloaded = np.load(io.BytesIO(got.read("session.npz")))
        assert sum(n.startswith("demo_") for n in downloaded.files) == 7
        assert all(np.array_equal(downloaded[k], npz[k]) for k in downloaded.files)
    assert sum(n.startswith("speech/flower/") for n in names) == 4
    assert sum(n.startswith("speech/point/") for n in names) == 3
    assert [str(npz[f"label_{i:03d}"]) for i in range(7)] == ["flower"] * 3 + ["point"] * 3 + ["flower"]

    # the data set is one that imitlang group reads and groups as the learner did
    with zipfile.ZipFile(out / "taught.session.zip") as zf:
        zf.extractall(taught["tmp"] / "session")
    assert main(["group", str(taught["tmp"] / "session" / "session.npz"), "--json",
                 str(taught["tmp"] / "group.json")]) == 0
    grouped = json.loads((taught["tmp"] / "group.json").read_text())
    assert grouped["tasks_found"] == 2 and grouped["ari"] == 1.0, grouped

    # the recording holds one regrouping per demonstration from the second, and the three episodes
    run = load(out / "taught.rrd")
    assert sorted(run.arrivals) == [2, 3, 4, 5, 6, 7]
    assert all(run.arrivals[n].shape[1] == n for n in run.arrivals)  # each regrouping's memberships of all held
    assert run.memberships.shape[1] == 7 and list(run.labels) == learned["learner_labels"]
    assert [e.episode for e in run.episodes] == [0, 1, 2]
    asked = [taught["spoken"]["episode"], taught["typed"][0]["episode"], taught["left"]["episode"]]
    assert [e.selected_task for e in run.episodes] == [e["learner_task"] for e in asked]
    assert len(run.episodes[0].path) > 100 and len(run.episodes[1].path) > 100
    assert len(run.episodes[2].path) == taught["left"]["episode"]["ticks"] + 1  # stopped where it left the table
