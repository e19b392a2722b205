"""The teaching page under a hostile local process (issue 24, item 4).

Another process on the machine, without the token, opens connections and
sends what it likes: it must not keep the person's page out, use up the
teacher's open files, or fill its log. Most cases serve the page's
application (``imitlang.services.teacher.make_app``) in this process, on a thread of
its own, with short limits and a teacher that has no bus (nothing here
reaches the learner); one case runs the real ``imitlang teach``. Traffic
goes to 127.0.0.1 only.
"""

from __future__ import annotations

import asyncio
import http.client
import json
import re
import selectors
import socket
import threading
import time
import tracemalloc

import numpy as np
import pytest
from teach_session import TeachSession

from imitlang.services.page_limits import (
    BACKLOG,
    HEADER_TIMEOUT,
    MAX_ANONYMOUS_CONNECTIONS,
    MAX_DRAWN_POINTS,
    MAX_JSON_CONTAINERS,
    MAX_JSON_DEPTH,
    PageLimits,
    RefusalLog,
    json_nesting,
    loop_errors,
)
from imitlang.services.teacher import BROADCAST, CONNECTIONS, REFUSALS, WORKER, Teacher, make_app, start_page
from imitlang.world.scenario import load_scenario

TOKEN = "the-test-token"
#: Short limits, so that no case waits the real ones out.
SHORT = PageLimits(header_timeout=0.6, body_timeout=0.6, linger_timeout=0.2, refusal_log_interval=60.0)
SLACK = 1.0  # seconds a close may come after its bound on a loaded machine
#: Seconds after which the kernel sends its SYN-ACK again when the accept queue was full: a connection of a burst
#: larger than the backlog is seen by the server that much later than by the client.
SYN_ACK_RETRY = 1.0


class Page:
    """``make_app`` served on 127.0.0.1 by ``start_page``, on an event loop of its own thread.

    The teacher has no bus: the routes that reach it answer from its state,
    or refuse before it; ``lines`` are the refusal log's lines.
    """

    def __init__(self, limits: PageLimits) -> None:
        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(BACKLOG)
        self.port = self.sock.getsockname()[1]
        self.lines: list[str] = []
        self.loop = asyncio.new_event_loop()
        self.thread = threading.Thread(target=self.loop.run_forever, daemon=True)
        self.thread.start()
        self.on_loop(self._start(limits))

    async def _start(self, limits: PageLimits) -> None:
        teacher = Teacher(None, load_scenario("paper2010"), "default", 0)
        self.finish = asyncio.Event()
        self.app = make_app(teacher, TOKEN, lambda: self.port, self.finish, limits)
        self.app[REFUSALS].say = self.lines.append
        self.runner = await start_page(self.app, self.sock)

    def on_loop(self, coroutine, timeout: float = 30.0):
        return asyncio.run_coroutine_threadsafe(coroutine, self.loop).result(timeout)

    def counts(self) -> dict[str, int]:
        async def counts():
            return self.app[CONNECTIONS].counts()
        return self.on_loop(counts())

    def broadcast(self, event: dict) -> None:
        self.loop.call_soon_threadsafe(self.app[BROADCAST], event)

    def request(self, method: str, path: str, body: bytes | None = None, token: str | None = TOKEN,
                headers: dict | None = None) -> tuple[int, object, float]:
        """One request on a new connection: (status, JSON or text, seconds)."""
        start = time.monotonic()
        connection = http.client.HTTPConnection("127.0.0.1", self.port, timeout=30)
        try:
            connection.request(method, path, body=body, headers={
                **({"X-Imitlang-Token": token} if token is not None else {}), "Content-Type": "application/json",
                **(headers or {})})
            response = connection.getresponse()
            payload, status = response.read(), response.status
        finally:
            connection.close()
        try:
            answer = json.loads(payload)
        except ValueError:
            answer = payload.decode(errors="replace")
        return status, answer, time.monotonic() - start

    async def _cancel_the_rest(self) -> None:
        """Cancel what is left on the loop (a connection's task aiohttp did not wait for), before it is closed."""
        rest = [t for t in asyncio.all_tasks() if t is not asyncio.current_task()]
        for task in rest:
            task.cancel()
        await asyncio.gather(*rest, return_exceptions=True)

    def close(self) -> None:
        self.loop.call_soon_threadsafe(self.finish.set)  # as the person's "Finish teaching": event streams end
        self.on_loop(self.runner.cleanup())
        self.on_loop(self._cancel_the_rest())
        self.app[WORKER].shutdown(wait=True)
        self.loop.call_soon_threadsafe(self.loop.stop)
        self.thread.join(10)
        self.loop.close()


@pytest.fixture
def serve():
    """Start a :class:`Page` with the limits given; each is stopped at the end of the test."""
    pages = []

    def start(limits: PageLimits = SHORT) -> Page:
        pages.append(Page(limits))
        return pages[-1]

    yield start
    for page in pages:
        page.close()


def partial_request(port: int) -> bytes:
    """A request line and a header, without the blank line that ends the headers."""
    return f"GET /api/state HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\n".encode()


def posted(port: int, claimed_length: int, body_start: bytes) -> tuple[socket.socket, float]:
    """A connection that sends a demonstration's headers with the token, claiming ``claimed_length`` bytes of body,
    and then ``body_start`` only; the socket and when it was opened."""
    s = socket.create_connection(("127.0.0.1", port), timeout=10)
    start = time.monotonic()
    s.sendall(f"POST /api/demonstration HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nX-Imitlang-Token: {TOKEN}\r\n"
              f"Content-Type: application/json\r\nContent-Length: {claimed_length}\r\n\r\n".encode() + body_start)
    return s, start


def idle_connections(port: int, n: int, send: bytes = b"") -> list[socket.socket]:
    """``n`` connections to the page, each sending ``send`` and then nothing."""
    socks = []
    for _ in range(n):
        s = socket.create_connection(("127.0.0.1", port), timeout=10)
        if send:
            s.sendall(send)
        s.setblocking(False)
        socks.append(s)
    return socks


def closed_times(socks: list[socket.socket], within: float, start: float | None = None,
                 enough: int | None = None) -> dict[int, float]:
    """For each connection the server closed within ``within`` seconds (or until ``enough`` are): its index and
    when, from ``start``."""
    start = time.monotonic() if start is None else start
    enough = len(socks) if enough is None else enough
    selector = selectors.DefaultSelector()
    for i, s in enumerate(socks):
        selector.register(s, selectors.EVENT_READ, i)
    closed: dict[int, float] = {}
    deadline = time.monotonic() + within
    while len(closed) < enough and time.monotonic() < deadline:
        for key, _ in selector.select(max(0.0, deadline - time.monotonic())):
            try:
                data = key.fileobj.recv(65536)
            except BlockingIOError:
                continue
            except ConnectionResetError:
                data = b""
            if not data:
                closed[key.data] = time.monotonic() - start
                selector.unregister(key.fileobj)
    selector.close()
    return closed


def trickle(sock: socket.socket, data: bytes, every: float, within: float, start: float) -> float | None:
    """Send ``data`` a byte every ``every`` seconds until the server closes ``sock``: when it did (from ``start``)."""
    for byte in data:
        try:
            sock.send(bytes([byte]))
        except OSError:
            pass
        closed = closed_times([sock], every, start)
        if closed or time.monotonic() - start > within:
            return closed.get(0)
    return None


def circle(centre, radius=0.5, laps=2.2, n=150):
    s = np.linspace(0, 2 * np.pi * laps, n)
    return np.c_[centre[0] + radius * np.cos(s), centre[1] + radius * np.sin(s), np.linspace(0, 2, n)].tolist()


# -- timeouts ---------------------------------------------------------------------------------------------------------
def test_a_connection_that_trickles_or_never_ends_its_headers_is_closed_within_the_header_timeout(serve):
    page = serve()
    bound = SHORT.header_timeout + SLACK
    start = time.monotonic()
    silent, partial = idle_connections(page.port, 1) + idle_connections(page.port, 1, partial_request(page.port))
    trickling = idle_connections(page.port, 1)[0]
    trickled = trickle(trickling, partial_request(page.port) * 10, 0.05, bound, start)
    closed = closed_times([silent, partial], bound, start)
    for s in (silent, partial, trickling):
        s.close()
    assert trickled is not None and trickled <= bound, trickled
    assert sorted(closed) == [0, 1] and max(closed.values()) <= bound, closed
    status, answer, _ = page.request("GET", "/api/state")  # a whole request sent at once is answered
    assert status == 200 and answer["demonstrations"] == []


def test_after_an_answer_the_next_requests_headers_are_bounded_too(serve):
    page = serve()
    s = socket.create_connection(("127.0.0.1", page.port), timeout=10)
    s.sendall(f"GET /api/state?token={TOKEN} HTTP/1.1\r\nHost: 127.0.0.1:{page.port}\r\n\r\n".encode())
    assert s.recv(65536).startswith(b"HTTP/1.1 200")
    start = time.monotonic()
    s.sendall(partial_request(page.port))  # the connection is kept alive; the next request never ends
    s.setblocking(False)
    closed = closed_times([s], SHORT.header_timeout + SLACK, start)
    s.close()
    assert closed and closed[0] <= SHORT.header_timeout + SLACK, closed


def test_a_body_slower_than_the_body_timeout_is_a_408_and_its_connection_is_closed(serve):
    page = serve()
    s, start = posted(page.port, 100_000, b'{"said": "')
    s.setblocking(False)
    received, ended = b"", None
    selector = selectors.DefaultSelector()
    selector.register(s, selectors.EVENT_READ)
    while ended is None and time.monotonic() - start < 10:
        try:
            s.send(b"a" * 10)  # ten bytes every 50 ms: the whole body would take minutes
        except OSError:
            pass
        if selector.select(0.05):
            try:
                data = s.recv(65536)
            except ConnectionResetError:
                data = b""
            received += data
            if not data:
                ended = time.monotonic() - start
    selector.close()
    s.close()
    assert ended is not None and ended <= SHORT.body_timeout + SHORT.linger_timeout + SLACK, ended
    head, _, text = received.partition(b"\r\n\r\n")
    assert head.startswith(b"HTTP/1.1 408"), received
    error = json.loads(text)["error"]
    assert error == f"the request's body did not arrive within {SHORT.body_timeout:g} s", error
    assert page.app[REFUSALS].total["refused (408) a body slower than the body timeout"] == 1


# -- the cap on connections without the token ------------------------------------------------------------------------
def test_300_idle_connections_without_the_token_are_capped_and_the_page_still_answers(serve):
    page = serve(PageLimits(header_timeout=2.5, refusal_log_interval=60.0))
    events = http.client.HTTPConnection("127.0.0.1", page.port, timeout=10)
    events.request("GET", f"/api/events?token={TOKEN}")
    stream = events.getresponse()
    assert stream.status == 200 and stream.readline() == b": connected\n" and stream.readline() == b"\n"
    start = time.monotonic()
    idle = idle_connections(page.port, 300, partial_request(page.port))
    status, answer, seconds = page.request("GET", "/api/state")
    assert status == 200 and answer["demonstrations"] == [] and seconds < 2.0, (status, seconds)
    early = closed_times(idle, SYN_ACK_RETRY + SLACK, start, enough=300 - MAX_ANONYMOUS_CONNECTIONS)
    assert len(early) >= 300 - MAX_ANONYMOUS_CONNECTIONS and max(early.values()) < 2.5, early  # for the cap
    counts = page.counts()
    assert counts["without the token"] <= MAX_ANONYMOUS_CONNECTIONS and counts["with the token"] >= 1, counts
    page.broadcast({"type": "state", "episode": 0, "tick": 1, "hand": [0.0, 1.0]})  # the stream was not closed
    assert stream.readline() == b'data: {"type": "state", "episode": 0, "tick": 1, "hand": [0.0, 1.0]}\n'
    rest = [s for i, s in enumerate(idle) if i not in early]
    bound = 2.5 + SYN_ACK_RETRY + SLACK
    late = closed_times(rest, bound, start)
    assert len(late) == len(rest) and max(late.values(), default=0) <= bound, late
    events.close()
    for s in idle:
        s.close()
    cap = [line for line in page.lines if "above the cap" in line]
    assert len(cap) == 1, page.lines  # one line, not one per connection closed


# -- what the body holds ----------------------------------------------------------------------------------------------
def test_json_nested_100000_deep_is_a_400_in_one_line_naming_the_depth(serve):
    page = serve()
    deep = b'{"said": ' + b"[" * 100_000 + b"]" * 100_000 + b"}"
    status, answer, seconds = page.request("POST", "/api/demonstration", deep)
    assert status == 400 and seconds < 1.0, (status, answer)
    assert answer["error"] == f"the request is nested 100001 deep; at most {MAX_JSON_DEPTH}", answer
    status, answer, _ = page.request("POST", "/api/demonstration", b'{"said": "[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[["}')
    assert status == 400 and "nested" not in answer["error"], answer  # brackets in a string are not nesting


def test_the_depth_and_the_lists_are_counted_outside_strings_and_escapes():
    assert json_nesting(b'{"a": [[1, 2]], "b": "]]]}\\"[[[[", "c": {}}') == (3, 4)
    assert json_nesting(b"[" * 40 + b"]" * 40) == (40, 40)
    assert json_nesting(b"3") == (0, 0)
    assert json_nesting(b"[" + b"[]," * 2_000_000 + b"[]]") == (2, 2_000_002)


@pytest.mark.parametrize("points, error", [
    ([[0.1, 1.5, 0.01]] * 200_000, f"the request holds 200003 lists and objects; at most {MAX_JSON_CONTAINERS} "
                                   f"(points, the drawing, has at most {MAX_DRAWN_POINTS} items)"),
    ([0.1] * 200_000, "points (the drawing, [x, y, t] in table units and seconds): 200000 items; "
                      f"at most {MAX_DRAWN_POINTS}"),
    ([[0.1, 1.5, 0.01]] * (MAX_DRAWN_POINTS + 10), "points (the drawing, [x, y, t] in table units and seconds): "
                                                   f"{MAX_DRAWN_POINTS + 10} items; at most {MAX_DRAWN_POINTS}"),
], ids=["200000 points", "200000 numbers", "just above the maximum"])
def test_a_drawing_of_too_many_points_is_a_400_naming_the_field_and_the_maximum_before_it_is_checked(
        serve, points, error):
    page = serve()
    body = json.dumps({"said": "nothing", "points": points, "object": [0, 1.5]}).encode()
    status, answer, seconds = page.request("POST", "/api/demonstration", body)
    assert status == 400 and answer["error"] == error and seconds < 1.0, (status, seconds, answer)


def test_a_drawing_1e9_long_is_a_400_naming_the_field_and_the_maximum_with_no_large_allocation(serve):
    page = serve()
    far = json.dumps({"said": "nothing", "points": [[0, 1.5, 0], [1e9, 1.5, 1], [1e9, 1e9, 2]],
                      "object": [0, 1.5]}).encode()
    tracemalloc.start()
    try:
        status, answer, seconds = page.request("POST", "/api/demonstration", far)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert status == 400 and seconds < 1.0 and peak < 16 * 2**20, (status, seconds, peak, answer)
    assert answer["error"] == "points (the drawing): 2e+09 long in table units; at most 600 (20000 samples of 0.03)"


def test_a_claimed_length_of_1e9_bytes_is_a_413_before_any_byte_is_read(serve):
    page = serve()
    s, start = posted(page.port, 1_000_000_000, b"{}")
    received = b""
    while not received.endswith(b"}"):
        data = s.recv(65536)
        if not data:
            break
        received += data
    seconds = time.monotonic() - start
    s.close()
    head, _, text = received.partition(b"\r\n\r\n")
    assert head.startswith(b"HTTP/1.1 413") and seconds < 1.0, received
    assert json.loads(text) == {"error": "the request is larger than 16 MiB"}


def test_a_body_of_no_claimed_length_is_a_413_once_it_passes_the_limit(serve):
    page = serve(PageLimits())  # the real lingering time: the rest of the body is read and dropped before the answer
    chunks = (b"[" + b"0," * 2**20 for _ in range(9))  # 18 MiB in chunks, no Content-Length
    connection = http.client.HTTPConnection("127.0.0.1", page.port, timeout=30)
    try:
        connection.request("POST", "/api/demonstration", body=chunks, encode_chunked=True,
                           headers={"X-Imitlang-Token": TOKEN, "Content-Type": "application/json"})
        response = connection.getresponse()
        status, answer = response.status, json.loads(response.read())
    finally:
        connection.close()
    assert status == 413 and answer == {"error": "the request is larger than 16 MiB"}, (status, answer)
    assert page.app[REFUSALS].total["refused (413) a body above 16 MiB"] == 1


# -- the log ----------------------------------------------------------------------------------------------------------
def test_refusals_are_logged_once_per_reason_per_interval_with_their_count_and_no_traceback(serve, capfd):
    interval = 1.0
    page = serve(PageLimits(header_timeout=2.0, refusal_log_interval=interval))
    for _ in range(30):
        assert page.request("GET", "/api/state", token="wrong")[0] == 403
    for _ in range(10):
        assert page.request("POST", "/api/demonstration", b"{not json")[0] == 400
    for _ in range(5):
        assert page.request("GET", "/api/state", headers={"Host": "attacker.example"})[0] == 403
    for _ in range(5):
        s = socket.create_connection(("127.0.0.1", page.port), timeout=10)
        s.sendall(b"NOT HTTP AT ALL\r\n\r\n")
        assert s.recv(65536).split(b" ")[1] == b"400"
        s.close()
    reasons = ["refused (403) a request without the token or with a wrong one", "refused (400) a body that is not JSON",
               "refused (403) a Host that is not the page's", "refused (400) a malformed HTTP request"]
    assert page.lines == reasons, page.lines
    time.sleep(interval + 0.5)  # the counts since the first line, one line each, when the interval is over
    later = sorted(re.sub(r"in the last \d+ s", "in the last N s", line) for line in page.lines[4:])
    assert later == sorted(f"{r}: {n} in the last N s" for n, r in zip([29, 9, 4, 4], reasons)), page.lines
    assert dict(page.app[REFUSALS].total) == dict(zip(reasons, [30, 10, 5, 5]))
    out, err = capfd.readouterr()
    assert "Traceback" not in out + err and "Error handling request" not in out + err, out + err


def test_an_accept_out_of_files_is_counted_not_logged_each_time():
    lines: list[str] = []

    async def flood():
        refusals = RefusalLog(60.0, lines.append)
        handle = loop_errors(refusals)
        for _ in range(1000):
            handle(asyncio.get_running_loop(), {"message": "socket.accept() out of system resource",
                                                "exception": OSError(24, "Too many open files")})
        refusals.close()

    asyncio.run(flood())
    reason = "socket.accept() out of system resource (OSError: Too many open files)"
    assert len(lines) == 2 and lines[0] == reason, lines
    assert re.fullmatch(rf"{re.escape(reason)}: 999 in the last \d+ s", lines[1]), lines


# -- the real system --------------------------------------------------------------------------------------------------
def test_300_idle_connections_to_a_real_teach_page_do_not_keep_a_demonstration_out(tmp_path):
    session = TeachSession(tmp_path)
    try:
        port = int(session.base.rsplit(":", 1)[1])
        status, answer = session.call("/api/environment", {"sounds": []})
        assert status == 200, answer
        start = time.monotonic()
        idle = idle_connections(port, 300, partial_request(port))
        obj = [0.0, 1.5]
        status, answer = session.call("/api/demonstration", {"said": "nothing", "points": circle(obj), "object": obj})
        seconds = time.monotonic() - start
        assert status == 200 and [d["id"] for d in answer["demonstrations"]] == ["demo-000"], answer
        assert seconds < HEADER_TIMEOUT, seconds  # through before the idle ones would have timed out
        bound = HEADER_TIMEOUT + SYN_ACK_RETRY + SLACK
        closed = closed_times(idle, bound, start)
        assert len(closed) == 300 and max(closed.values()) <= bound, closed
        assert sum(t < HEADER_TIMEOUT / 2 for t in closed.values()) >= 300 - MAX_ANONYMOUS_CONNECTIONS, closed
        for s in idle:
            s.close()
        assert session.call("/api/finish", {})[0] == 200
        assert session.finish(120) == 0, session.output()
    finally:
        session.close()
    output = (tmp_path / "teach.log").read_text()
    assert "Traceback" not in output, output
    assert 1 <= sum("above the cap" in line for line in output.splitlines()) <= 3, output
