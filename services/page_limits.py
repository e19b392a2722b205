"""The teaching page's limits: what another local process, without the token, can cost the page.

The page (:mod:`imitlang.services.teacher`) is served on 127.0.0.1 only
and needs its token, but any local process may still open connections and
send what it likes. This module bounds what that costs: a request's line
and headers must arrive within :data:`HEADER_TIMEOUT`, its body within
:data:`BODY_TIMEOUT`; at most :data:`MAX_ANONYMOUS_CONNECTIONS`
connections that have not shown the token stay open (:class:`Connections`,
counted from their opening by :class:`PageProtocol` on a
:class:`PageSite`); a body's size, JSON nesting and list lengths are
checked before it is parsed, validated or made an array
(:func:`read_body`, :func:`parse_json`, :func:`check_lengths`,
:func:`check_drawn_length`); and each kind of refusal is one log line per
interval with its count (:class:`RefusalLog`, :class:`ServerLog`,
:func:`loop_errors`), never a line or a traceback per request.
"""

from __future__ import annotations

import asyncio
import json
import logging
import math
import re
import socket
import time
import traceback
from collections import Counter
from dataclasses import dataclass

import numpy as np
from aiohttp import web
from aiohttp.http import HttpProcessingError
from pydantic import BaseModel

from imitlang.io.protocol import MAX_DEMONSTRATION_SAMPLES
from imitlang.io.teaching import TeachingError

from .bus import log

ROLE = "teacher"
#: Largest request the page may send (a 10 s WAV at 96 kHz in base64 is under 3 MiB).
MAX_REQUEST_BYTES = 16 * 1024 * 1024
#: Seconds a connection has to send a whole request line and headers, from its opening or from its last answer
#: (aiohttp's keep-alive timer, which also closes a connection left idle that long): a browser sends them at once,
#: and a connection that trickles them only holds one of the process's open files.
HEADER_TIMEOUT = 10.0
#: Seconds a request's body has to arrive in whole: the page's largest is a few MiB over the loopback; a slower body
#: is a 408 and its connection is closed.
BODY_TIMEOUT = 30.0
#: Seconds aiohttp goes on reading, and dropping, the rest of a body that a refusal did not read before it closes
#: the connection (so that the client reads the refusal rather than a reset).
LINGER_TIMEOUT = 2.0
#: Open connections that have not shown the token; a new one above it closes the oldest, so that another local
#: process can neither use up the process's open files nor keep the person's page out. Connections that have shown
#: it (the page's own requests, its event stream) are counted apart and not capped: they are the person's.
MAX_ANONYMOUS_CONNECTIONS = 32
#: Deepest nesting of brackets in a request body, checked on the raw bytes before parsing: the page's deepest is 3
#: (the body, the drawing, a point), and the JSON parser recurses, so a deep enough body would exhaust its stack.
MAX_JSON_DEPTH = 32
#: Most points a drawing may have, checked before it is validated or made an array (a pointer's coalesced events
#: over a long stroke stay well under it).
MAX_DRAWN_POINTS = 50_000
#: Most lists and objects a request body may hold, counted on the raw bytes before parsing: a drawing's points are
#: lists, and the page's other bodies hold a few, so a drawing of too many points is refused before it is parsed.
MAX_JSON_CONTAINERS = MAX_DRAWN_POINTS + 16
#: Seconds between two log lines of one reason of refusal; each line gives the count since the last, so that a
#: flood of refused requests is a line per interval, not a line (or a traceback) per request.
REFUSAL_LOG_INTERVAL = 10.0
#: Connections the kernel queues for the page before it accepts them.
BACKLOG = 128


@dataclass(frozen=True)
class PageLimits:
    """What a client of the page may hold or take: the module's constants, shortened by a test."""

    header_timeout: float = HEADER_TIMEOUT
    body_timeout: float = BODY_TIMEOUT
    linger_timeout: float = LINGER_TIMEOUT
    max_anonymous: int = MAX_ANONYMOUS_CONNECTIONS
    refusal_log_interval: float = REFUSAL_LOG_INTERVAL


class Refusal(TeachingError):
    """A request refused by one of the page's limits: its HTTP status, and the reason it is counted under.

    The message is the one line the client reads (it names the field or the
    limit); ``reason`` is one of a few fixed texts, so that the log counts
    refusals by kind rather than by what each request sent.
    """

    def __init__(self, message: str, status: int = 400, reason: str | None = None) -> None:
        super().__init__(message)
        self.status = status
        self.reason = reason or f"refused ({status}) {message}"


_JSON_STRING = re.compile(rb'"[^"\\]*(?:\\.[^"\\]*)*"', re.DOTALL)
_BRACKET_STEPS = bytes.maketrans(b"[{]}", b"\x01\x01\xff\xff")  # an opening bracket +1, a closing one -1 (int8)
_NOT_A_BRACKET = bytes(sorted(set(range(256)) - set(b"[]{}")))
_DEPTH_CHUNK = 1 << 20  # brackets summed at a time: the running sum's array stays small


def json_nesting(raw: bytes) -> tuple[int, int]:
    """The deepest nesting of brackets in a JSON text (UTF-8) outside its strings, and how many lists and objects
    it holds, without parsing it.

    A pass in C (a regular expression drops the strings, a translation keeps
    the brackets as +1 and -1, a running sum gives the depth), so that a body
    nested too deep, or holding too many lists, is refused before the
    parser, which recurses and makes an object of each, meets it.
    """
    steps = np.frombuffer(_JSON_STRING.sub(b"", raw).translate(_BRACKET_STEPS, _NOT_A_BRACKET), np.int8)
    depth = deepest = opened = 0
    for start in range(0, len(steps), _DEPTH_CHUNK):
        chunk = steps[start:start + _DEPTH_CHUNK]
        running = np.cumsum(chunk, dtype=np.int64) + depth
        deepest, depth = max(deepest, int(running.max())), int(running[-1])
        opened += int(np.count_nonzero(chunk == 1))
    return deepest, opened


def parse_json(raw: bytes):
    """A request body as JSON; refused before parsing when nested deeper than :data:`MAX_JSON_DEPTH` or holding
    more than :data:`MAX_JSON_CONTAINERS` lists and objects."""
    depth, containers = json_nesting(raw)
    if depth > MAX_JSON_DEPTH:
        raise Refusal(f"the request is nested {depth} deep; at most {MAX_JSON_DEPTH}",
                      reason=f"refused (400) JSON nested deeper than {MAX_JSON_DEPTH}")
    if containers > MAX_JSON_CONTAINERS:
        raise Refusal(f"the request holds {containers} lists and objects; at most {MAX_JSON_CONTAINERS} (points, "
                      f"the drawing, has at most {MAX_DRAWN_POINTS} items)",
                      reason=f"refused (400) JSON of more than {MAX_JSON_CONTAINERS} lists and objects")
    try:
        return json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, ValueError):
        raise Refusal("the request is not JSON (a broken upload)",
                      reason="refused (400) a body that is not JSON") from None


def check_lengths(model: type[BaseModel], data: dict) -> None:
    """Refuse a list above its field's ``max_length`` before the model validates it item by item.

    A drawing of too many points is refused on its length, before any of its
    points is checked or an array is made of it (one of numbers rather than
    lists is not caught by :data:`MAX_JSON_CONTAINERS`).
    """
    for name, field in model.model_fields.items():
        most = next((m.max_length for m in field.metadata if getattr(m, "max_length", None) is not None), None)
        value = data.get(name)
        if most is not None and isinstance(value, list) and len(value) > most:
            about = f" ({field.description})" if field.description else ""
            raise Refusal(f"{name}{about}: {len(value)} items; at most {most}",
                          reason=f"refused (400) {name} of more than {most} items")


def check_drawn_length(points: list, step: float) -> None:
    """Refuse a drawing too long for a demonstration before it is resampled at ``step``.

    The hand samples are an array of the drawing's arc length over the step,
    and a demonstration has at most
    :data:`imitlang.io.protocol.MAX_DEMONSTRATION_SAMPLES`: a longer drawing
    is refused on its length, computed from its points (at most
    :data:`MAX_DRAWN_POINTS`), before that array is made.
    """
    a = np.asarray(points, dtype=float)
    if a.ndim != 2 or a.shape[1] < 2 or len(a) < 2:
        return  # not a drawing at all: drawn_hand says so
    with np.errstate(over="ignore", invalid="ignore"):
        length = float(np.sum(np.hypot(*np.diff(a[:, :2], axis=0).T)))
    most = MAX_DEMONSTRATION_SAMPLES * step
    if not length <= most:
        raise Refusal(f"points (the drawing): {length:.3g} long in table units; at most {most:g} "
                      f"({MAX_DEMONSTRATION_SAMPLES} samples of {step:g})",
                      reason="refused (400) a drawing longer than a demonstration")


async def read_body(request: web.BaseRequest, timeout: float) -> bytes:
    """The request's body, within ``timeout`` seconds and :data:`MAX_REQUEST_BYTES`.

    A ``Content-Length`` above the limit is refused before a byte is read
    (a claimed length drives no allocation: aiohttp gathers the body as it
    comes, and stops at the limit).
    """
    too_large = Refusal(f"the request is larger than {MAX_REQUEST_BYTES // 2**20} MiB", 413,
                        f"refused (413) a body above {MAX_REQUEST_BYTES // 2**20} MiB")
    if (request.content_length or 0) > MAX_REQUEST_BYTES:
        raise too_large
    try:
        async with asyncio.timeout(timeout):
            return await request.read()
    except TimeoutError:
        raise Refusal(f"the request's body did not arrive within {timeout:g} s", 408,
                      "refused (408) a body slower than the body timeout") from None
    except web.HTTPRequestEntityTooLarge:
        raise too_large from None
    except (web.RequestPayloadError, ConnectionError):
        raise Refusal("the request's body broke off (a broken upload)",
                      reason="refused (400) a body that broke off") from None


class RefusalLog:
    """The page's refusals by reason: one log line per reason and interval, with the count since the last.

    A reason is the whole line (``refused (403) a request without the token
    or with a wrong one``), one of a few whatever the requests held. The
    first refusal of a reason is written at once; later ones within the
    interval are counted and written together when it is over (a timer of
    the event loop) or at :meth:`close`. ``detail`` (a server error's
    traceback) is written with its line, so once per interval at most.
    """

    def __init__(self, interval: float, say=None) -> None:
        self.interval = interval
        self.say = say or (lambda text: log(ROLE, text))
        self.total: Counter[str] = Counter()
        self._unwritten: Counter[str] = Counter()
        self._since: dict[str, float] = {}
        self._written: dict[str, float] = {}
        self._detail: dict[str, str] = {}
        self._timers: dict[str, asyncio.TimerHandle] = {}

    def count(self, reason: str, detail: str | None = None) -> None:
        """One more refusal of ``reason`` (called on the event loop's thread)."""
        now = time.monotonic()
        self.total[reason] += 1
        self._unwritten[reason] += 1
        self._since.setdefault(reason, now)
        if detail is not None:
            self._detail[reason] = detail
        wait = self._written.get(reason, -math.inf) + self.interval - now
        if wait <= 0:
            self._write(reason)
        elif reason not in self._timers:
            self._timers[reason] = asyncio.get_running_loop().call_later(wait, self._write, reason)

    def _write(self, reason: str) -> None:
        self._timers.pop(reason, None)
        n, since = self._unwritten.pop(reason, 0), self._since.pop(reason, None)
        if not n:
            return
        now = time.monotonic()
        self._written[reason] = now
        self.say(reason if n == 1 else f"{reason}: {n} in the last {now - since:.0f} s")
        if reason in self._detail:
            self.say(self._detail.pop(reason).rstrip())

    def close(self) -> None:
        """Write what is counted and not written yet."""
        for timer in self._timers.values():
            timer.cancel()
        for reason in list(self._unwritten):
            self._write(reason)


class ServerLog(logging.Handler):
    """aiohttp's server log through a :class:`RefusalLog`: a client's malformed request is a count, not a traceback.

    aiohttp logs each request it cannot parse (a bad request line, a header
    too long) with its traceback; that is the client's fault, and counted as
    one reason. Anything else it logs is the page's own error, counted by
    its kind with the traceback written once per interval.
    """

    def __init__(self, refusals: RefusalLog) -> None:
        super().__init__(logging.DEBUG)
        self.refusals = refusals

    def emit(self, record: logging.LogRecord) -> None:
        exc = record.exc_info[1] if record.exc_info else None
        if isinstance(exc, (HttpProcessingError, ConnectionError)):
            self.refusals.count("refused (400) a malformed HTTP request")
        elif exc is not None:
            self.refusals.count(f"an error of the page (500, {type(exc).__name__})",
                                "".join(traceback.format_exception(exc)))
        else:
            self.refusals.count(f"the page's server: {record.getMessage()}")


def server_logger(refusals: RefusalLog) -> logging.Logger:
    """A logger of its own for aiohttp's server (not the root's: nothing of it reaches stderr as is)."""
    logger = logging.Logger("imitlang.teacher.page", logging.DEBUG)
    logger.addHandler(ServerLog(refusals))
    return logger


def loop_errors(refusals: RefusalLog):
    """An event loop's exception handler: an ``OSError`` (``accept`` out of files, a reset) is a count, one line per
    interval; anything else goes to the loop's default handler."""
    def handle(loop: asyncio.AbstractEventLoop, context: dict) -> None:
        exc = context.get("exception")
        if isinstance(exc, OSError):
            refusals.count(f"{context.get('message', 'the event loop')} ({type(exc).__name__}: {exc.strerror or exc})")
        else:
            loop.default_exception_handler(context)
    return handle


class Connections:
    """The page's open connections: at most ``limit`` of those that have not shown the token, the oldest closed first.

    A connection shows the token with a request that passes the page's
    guard (:meth:`trust`); from then on it is counted apart and never closed
    for the cap. Each connection is counted from its opening
    (:class:`PageProtocol`): above the cap the oldest without the token are
    closed, so that idle connections of another process cannot keep the
    person's out, and the process's open files stay bounded.
    """

    def __init__(self, limit: int, refusals: RefusalLog) -> None:
        self.limit = limit
        self.refusals = refusals
        self._anonymous: dict[web.RequestHandler, None] = {}  # in the order they were opened
        self._trusted: set[web.RequestHandler] = set()

    def opened(self, protocol: web.RequestHandler) -> None:
        self._anonymous[protocol] = None
        while len(self._anonymous) > self.limit:
            oldest = next(iter(self._anonymous))
            del self._anonymous[oldest]
            oldest.force_close()
            self.refusals.count(f"closed a connection without the token (above the cap of {self.limit})")

    def trust(self, protocol: web.RequestHandler) -> None:
        if protocol in self._anonymous:  # (not one closed already)
            del self._anonymous[protocol]
            self._trusted.add(protocol)

    def closed(self, protocol: web.RequestHandler) -> None:
        self._anonymous.pop(protocol, None)
        self._trusted.discard(protocol)

    def counts(self) -> dict[str, int]:
        """Open connections without the token and with it."""
        return {"without the token": len(self._anonymous), "with the token": len(self._trusted)}


class PageProtocol(web.RequestHandler):
    """aiohttp's protocol of one connection, which tells :class:`Connections` of its opening and its end."""

    __slots__ = ("_connections",)

    def __init__(self, manager: web.Server, connections: Connections, **kwargs) -> None:
        super().__init__(manager, **kwargs)
        self._connections = connections

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        super().connection_made(transport)
        self._connections.opened(self)

    def connection_lost(self, exc: BaseException | None) -> None:
        self._connections.closed(self)
        super().connection_lost(exc)


class PageSite(web.BaseSite):
    """aiohttp's site on a listening socket, each connection's protocol a :class:`PageProtocol`.

    (aiohttp's own sites hand its server to the event loop, which makes a
    plain protocol of each connection; ``handler_args`` are what the server
    would give it.)
    """

    def __init__(self, runner: web.BaseRunner, sock: socket.socket, connections: Connections,
                 handler_args: dict) -> None:
        super().__init__(runner, backlog=BACKLOG)
        self._sock = sock
        self._connections = connections
        self._handler_args = handler_args

    @property
    def name(self) -> str:
        host, port = self._sock.getsockname()[:2]
        return f"http://{host}:{port}"

    async def start(self) -> None:
        await super().start()
        loop, server = asyncio.get_running_loop(), self._runner.server
        self._server = await loop.create_server(
            lambda: PageProtocol(server, self._connections, loop=loop, **self._handler_args), sock=self._sock,
            backlog=self._backlog)


def page_socket(port: int) -> socket.socket:
    """A socket listening on 127.0.0.1:``port`` (0: any free port), for :func:`start_page`.

    Raises
    ------
    ValueError
        The port is taken or cannot be had; one line naming ``--port``.
    """
    try:
        return socket.create_server(("127.0.0.1", port), backlog=BACKLOG)
    except (OSError, OverflowError) as exc:
        raise ValueError(f"--port {port}: {getattr(exc, 'strerror', None) or exc} on 127.0.0.1") from None
