"""``imitlang teach`` started for a test: the real router, learner, robot and teacher processes."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import urllib.error
import urllib.request
from pathlib import Path

from deployment import pids_matching, stop_groups


class TeachSession:
    """``imitlang teach --port 0`` in ``out``; the page's URL read from its URL file.

    ``extra`` are more options (``--resume``); a session started again in the
    same ``out`` waits for its own URL, and its output follows the earlier one's
    in ``teach.log``.
    """

    def __init__(self, out: Path, *extra: str) -> None:
        self.out = Path(out)
        self.out.mkdir(parents=True, exist_ok=True)
        url_file = self.out / "url"
        url_file.unlink(missing_ok=True)
        self.log = open(self.out / "teach.log", "a")
        env = {**os.environ, "RERUN_ANALYTICS": "off", "PYTHONUNBUFFERED": "1"}
        self.process = subprocess.Popen(
            [sys.executable, "-m", "imitlang", "teach", "--port", "0", "--out", str(self.out), "--run-id", "taught",
             "--url-file", str(url_file), *extra],
            stdout=self.log, stderr=subprocess.STDOUT, env=env, start_new_session=True)
        deadline = time.monotonic() + 90
        while not (url_file.exists() and url_file.read_text().strip()):
            if self.process.poll() is not None or time.monotonic() > deadline:
                self.close()
                raise RuntimeError("imitlang teach did not serve its page:\n" + self.output())
            time.sleep(0.2)
        self.url = url_file.read_text().strip()
        self.base, self.token = self.url.split("/?token=")

    def output(self) -> str:
        self.log.flush()
        return (self.out / "teach.log").read_text()

    def call(self, path: str, body=None, token: str | None = None, raw: bytes | None = None,
             headers: dict | None = None) -> tuple[int, object]:
        """An HTTP request to the page's server: (status, JSON or text)."""
        data = raw if raw is not None else (None if body is None else json.dumps(body).encode())
        request = urllib.request.Request(self.base + path, data=data, headers={
            "X-Imitlang-Token": self.token if token is None else token, "Content-Type": "application/json",
            **(headers or {})})
        try:
            with urllib.request.urlopen(request, timeout=120) as r:
                payload = r.read()
                status = r.status
        except urllib.error.HTTPError as exc:
            payload, status = exc.read(), exc.code
        try:
            return status, json.loads(payload)
        except ValueError:
            return status, payload.decode(errors="replace")

    def finish(self, timeout: float = 120.0) -> int:
        """Wait for ``imitlang teach`` to end by itself (after "Finish teaching"); its exit status."""
        return self.process.wait(timeout)

    def kill(self, timeout: float = 30.0) -> None:
        """End ``imitlang teach`` at once (SIGKILL to its group: nothing written at the end), and wait until none of
        its processes is left (each dies with the launcher, ``PR_SET_PDEATHSIG``)."""
        os.killpg(self.process.pid, signal.SIGKILL)
        self.process.wait(timeout)
        deadline = time.monotonic() + timeout
        while pids_matching(str(self.out)) and time.monotonic() < deadline:
            time.sleep(0.2)
        self.log.close()
        assert pids_matching(str(self.out)) == [], pids_matching(str(self.out))

    def close(self) -> None:
        """Stop ``imitlang teach`` as Ctrl-C would (it writes the session and merges the recording), or kill it."""
        stop_groups([self.process], 60.0)
        self.log.close()
