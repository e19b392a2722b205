"""A headless Chromium driven over the DevTools protocol, for the tests of the teaching page.

Debian's ``chromium`` is started headless with a fresh profile and
``--remote-debugging-port=0``; the port it chose is read from its
"DevTools listening on" line, and the page target is driven over its
WebSocket (aiohttp's client) with plain protocol commands: ``Page.navigate``,
``Runtime.evaluate``, ``Input.dispatchMouseEvent`` (which the page receives
as pointer events), ``Input.insertText`` and ``Page.captureScreenshot``.
A WAV file can be the microphone (``fake_microphone``): the flags that make
``getUserMedia`` take it without asking, as documented for Chromium's media
tests.
"""

from __future__ import annotations

import asyncio
import base64
import json
import re
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

import aiohttp

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


class BrowserError(RuntimeError):
    pass


class Chromium:
    """One headless Chromium with one page. Use as an async context manager."""

    def __init__(self, fake_microphone: str | Path | None = None, width: int = 1280, height: int = 860) -> None:
        if CHROMIUM is None:
            raise BrowserError("chromium is not installed")
        self.profile = tempfile.mkdtemp(prefix="imitlang-chromium-")
        argv = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run", "--no-default-browser-check",
                "--remote-debugging-port=0", "--remote-debugging-address=127.0.0.1", f"--user-data-dir={self.profile}",
                f"--window-size={width},{height}", "--autoplay-policy=no-user-gesture-required"]
        if fake_microphone is not None:
            argv += ["--use-fake-ui-for-media-stream", "--use-fake-device-for-media-stream",
                     f"--use-file-for-fake-audio-capture={fake_microphone}"]
        self.process = subprocess.Popen([*argv, "about:blank"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                        text=True, start_new_session=True)
        self.width, self.height = width, height
        self._next_id = 0
        self._pending: dict[int, asyncio.Future] = {}
        self.console: list[str] = []

    async def __aenter__(self) -> "Chromium":
        port = self._devtools_port(60.0)
        self.http = aiohttp.ClientSession()
        deadline = time.monotonic() + 30
        while True:
            async with self.http.get(f"http://127.0.0.1:{port}/json/list") as r:
                pages = [t for t in await r.json() if t["type"] == "page"]
            if pages or time.monotonic() > deadline:
                break
            await asyncio.sleep(0.2)
        if not pages:
            raise BrowserError("chromium opened no page")
        self.ws = await self.http.ws_connect(pages[0]["webSocketDebuggerUrl"], max_msg_size=0)
        self._reader = asyncio.create_task(self._read())
        await self.send("Page.enable")
        await self.send("Runtime.enable")
        await self.send("Emulation.setDeviceMetricsOverride", width=self.width, height=self.height,
                        deviceScaleFactor=1, mobile=False)
        return self

    async def __aexit__(self, *exc) -> None:
        self._reader.cancel()
        await self.ws.close()
        await self.http.close()
        self.process.kill()
        self.process.wait(10)
        shutil.rmtree(self.profile, ignore_errors=True)

    def _devtools_port(self, timeout: float) -> int:
        deadline = time.monotonic() + timeout
        seen = []
        while time.monotonic() < deadline:
            line = self.process.stderr.readline()
            if not line:
                if self.process.poll() is not None:
                    break
                continue
            seen.append(line)
            found = re.search(r"DevTools listening on ws://[^:]+:(\d+)/", line)
            if found:
                return int(found.group(1))
        self.process.kill()
        raise BrowserError("chromium did not start: " + "".join(seen[-5:]))

    async def _read(self) -> None:
        async for message in self.ws:
            data = json.loads(message.data)
            if "id" in data and data["id"] in self._pending:
                self._pending.pop(data["id"]).set_result(data)
            elif data.get("method") == "Runtime.consoleAPICalled":
                args = data["params"]["args"]
                self.console.append(" ".join(str(a.get("value", a.get("description", ""))) for a in args))
            elif data.get("method") == "Runtime.exceptionThrown":
                self.console.append("exception: " + data["params"]["exceptionDetails"].get("text", "")
                                    + " " + str(data["params"]["exceptionDetails"].get("exception", {})
                                                .get("description", "")))

    async def send(self, method: str, **params) -> dict:
        """One protocol command; its result (raises on a protocol error)."""
        self._next_id += 1
        future = asyncio.get_running_loop().create_future()
        self._pending[self._next_id] = future
        await self.ws.send_str(json.dumps({"id": self._next_id, "method": method, "params": params}))
        reply = await asyncio.wait_for(future, 60.0)
        if "error" in reply:
            raise BrowserError(f"{method}: {reply['error']}")
        return reply["result"]

    async def navigate(self, url: str) -> None:
        await self.send("Page.navigate", url=url)

    async def evaluate(self, expression: str):
        """The value of a JavaScript expression in the page (promises awaited)."""
        result = await self.send("Runtime.evaluate", expression=expression, returnByValue=True, awaitPromise=True)
        if "exceptionDetails" in result:
            problem = result["exceptionDetails"].get("exception", {}).get("description")
            raise BrowserError(f"{expression[:80]}: {problem}")
        return result["result"].get("value")

    async def wait_for(self, expression: str, timeout: float = 60.0, what: str | None = None):
        """Wait until ``expression`` is truthy in the page; its value."""
        deadline = time.monotonic() + timeout
        while True:
            value = await self.evaluate(expression)
            if value:
                return value
            if time.monotonic() > deadline:
                said = await self.evaluate("(document.getElementById('message') || {}).textContent")
                raise BrowserError(f"timed out after {timeout:g} s waiting for {what or expression}; "
                                   f"console: {self.console[-5:]}; the page's message: {said!r}")
            await asyncio.sleep(0.1)

    async def centre(self, selector: str) -> tuple[float, float]:
        """The middle of the element on the screen, scrolled into view first (as a person scrolls to it)."""
        box = await self.evaluate(f"(() => {{ const e = document.querySelector({json.dumps(selector)}); "
                                  "if (!e) return null; e.scrollIntoView({block: 'nearest'}); "
                                  "const r = e.getBoundingClientRect(); "
                                  "return [r.x + r.width / 2, r.y + r.height / 2]; })()")
        if box is None:
            raise BrowserError(f"no element {selector}")
        return box[0], box[1]

    async def mouse(self, kind: str, x: float, y: float, buttons: int = 1, clicks: int = 1) -> None:
        moved = kind == "mouseMoved"
        await self.send("Input.dispatchMouseEvent", type=kind, x=x, y=y, button="left" if buttons or not moved
                        else "none", buttons=buttons, clickCount=0 if moved else clicks, pointerType="mouse")

    async def click(self, selector: str, clicks: int = 1) -> None:
        """A mouse click in the middle of the element, as a person's; ``clicks=2``: a double click."""
        x, y = await self.centre(selector)
        await self.mouse("mouseMoved", x, y, buttons=0)
        for n in range(1, clicks + 1):  # as Chromium sends a double click: press, release, press, release
            await self.mouse("mousePressed", x, y, clicks=n)
            await self.mouse("mouseReleased", x, y, buttons=0, clicks=n)

    async def drag(self, points: list[tuple[float, float]], seconds: float) -> None:
        """Press at the first point, move through the others over ``seconds``, release at the last."""
        pause = seconds / max(len(points) - 1, 1)
        await self.mouse("mouseMoved", *points[0], buttons=0)
        await self.mouse("mousePressed", *points[0])
        for x, y in points[1:]:
            await asyncio.sleep(pause)
            await self.mouse("mouseMoved", x, y)
        await self.mouse("mouseReleased", *points[-1], buttons=0)

    async def type_into(self, selector: str, text: str) -> None:
        """Click the field, select what it holds, type ``text`` over it."""
        await self.click(selector)
        await self.evaluate(f"document.querySelector({json.dumps(selector)}).select()")
        await self.send("Input.insertText", text=text)

    async def screenshot(self, path: str | Path | None = None) -> bytes:
        """The viewport as a PNG (written to ``path`` too when given)."""
        data = base64.b64decode((await self.send("Page.captureScreenshot", format="png"))["data"])
        if path is not None:
            Path(path).write_bytes(data)
        return data
