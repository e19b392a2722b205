"""One role's end of the bus, whatever carries the messages: what arrived, validated, dispatched, refused.

:class:`Endpoint` is what a role's handlers use: the run's keys, the
role's state, the queue of what arrived (:class:`Item`: a sample, a query
or a liveliness change), validation (:meth:`Endpoint.parse`), refusals
(:meth:`Endpoint.reject`, counted by reason in the role's status), the
lifecycle every role shares (liveliness news and ``control`` stop), and
dispatch of an item to the handler of its key (:meth:`Endpoint.dispatch`).
Sending is the carrier's: :class:`imitlang.services.bus.Service` over
Zenoh, :class:`imitlang.services.local_bus.LocalBus` in one process (the
handlers' unit tests). No Zenoh here.
"""

from __future__ import annotations

import os
import queue
import socket
import time
from dataclasses import dataclass
from typing import Any, Callable

from imitlang.io.protocol import (
    MAX_PAYLOAD_BYTES,
    Ack,
    Control,
    ErrorMessage,
    Keys,
    Message,
    ProcessInfo,
    ProtocolError,
    StatusMessage,
    decode,
)

from .role_options import DEFAULT_GRACE

__all__ = ["Endpoint", "Item", "Peers", "Handlers", "log"]


def log(role: str, text: str) -> None:
    """One progress line on stdout, prefixed with the role."""
    print(f"[{role}] {text}", flush=True)


@dataclass
class Item:
    """Something that arrived: a sample, a query, or a liveliness change."""

    kind: str  # "sample" | "query" | "alive" | "gone" | "stored"
    key: str
    payload: bytes | None
    query: Any = None


#: A role's handlers by key expression: a concrete key, or one whose last chunk is ``*``.
Handlers = dict[str, Callable[[Item], None]]


class Peers:
    """Which roles are up, and how long a missing one has been missing.

    A liveliness DELETE comes when a role exits, but also for every role at
    once when the router restarts, and after the lease when a role hangs;
    so a role counts as gone only once it has been missing for ``grace``
    seconds.
    """

    def __init__(self, grace: float = DEFAULT_GRACE) -> None:
        self.grace = grace
        self.up: set[str] = set()
        self.missing_since: dict[str, float] = {}
        self.returns: dict[str, int] = {}

    def update(self, item: Item, keys: Keys) -> None:
        role = keys.last(item.key)
        if item.kind == "alive":
            if role in self.missing_since:
                self.returns[role] = self.returns.get(role, 0) + 1
            self.up.add(role)
            self.missing_since.pop(role, None)
        elif item.kind == "gone":
            self.up.discard(role)
            self.missing_since.setdefault(role, time.monotonic())

    def gone(self, role: str) -> bool:
        """Missing for longer than the grace period."""
        since = self.missing_since.get(role)
        return since is not None and time.monotonic() - since > self.grace

    def all_gone(self, roles: tuple[str, ...]) -> bool:
        """At least one of ``roles`` was seen, none is up, and each seen one is gone."""
        seen = [r for r in roles if r in self.up or r in self.missing_since]
        return bool(seen) and all(self.gone(r) for r in seen)

    def lives(self) -> dict[str, int]:
        """How many times each role came back: a change means something was interrupted."""
        return dict(self.returns)


class Endpoint:
    """A role's end of the bus, less the sending (:meth:`put`, :meth:`reply`), which its carrier does.

    Parameters
    ----------
    role : str
    run_id : str

    Attributes
    ----------
    keys : Keys
    state : str
        What the role is doing, for its status.
    errors : int
        Inputs refused so far; ``refusals`` counts them by reason.
    status_extra : callable
        Returns the role's own fields of its :class:`StatusMessage`.
    """

    def __init__(self, role: str, run_id: str) -> None:
        self.role = role
        self.keys = Keys(run_id)
        self.info = ProcessInfo(role=role, pid=os.getpid(), host=socket.gethostname())
        self.state = "starting"
        self.errors = 0
        self.refusals: dict[str, int] = {}
        self.status_extra: Callable[[], dict] = dict
        self._queue: queue.Queue[Item] = queue.Queue()

    # -- the carrier's ----------------------------------------------------
    def put(self, key: str, message: Message) -> None:
        """Publish ``message`` on ``key``."""
        raise NotImplementedError

    def reply(self, item: Item, message: Message, error: bool = False) -> None:
        """Answer a query item (once) and finish it."""
        raise NotImplementedError

    # -- receiving ----------------------------------------------------------
    def next(self, timeout: float) -> Item | None:
        """The next item, or None after ``timeout`` seconds."""
        try:
            return self._queue.get(timeout=timeout)
        except queue.Empty:
            return None

    def handle_next(self, handler: Callable[[Item], None], timeout: float) -> None:
        """Hand the next item (if one comes within ``timeout``) to ``handler``.

        An exception in the handler rejects that item with its message; the
        service keeps serving.
        """
        item = self.next(timeout)
        if item is None:
            return
        if item.payload is not None and len(item.payload) > MAX_PAYLOAD_BYTES:
            self.reject(item, f"{len(item.payload)} bytes, above the limit of {MAX_PAYLOAD_BYTES}", "size")
            return
        try:
            handler(item)
        except Exception as exc:  # noqa: BLE001 - report and keep serving
            self.reject(item, f"{type(exc).__name__}: {exc}")

    def dispatch(self, item: Item, handlers: Handlers) -> None:
        """Hand ``item`` to the handler of its key: the key itself, or its parent with ``/*``.

        A query that no handler takes is refused (reason ``unknown key``); a
        sample is dropped.
        """
        handler = handlers.get(item.key) or handlers.get(item.key.rpartition("/")[0] + "/*")
        if handler is not None:
            handler(item)
        elif item.query is not None:
            self.reject(item, f"no handler for {item.key}", "unknown key")

    def parse(self, model: type[Message], item: Item) -> Message | None:
        """Validate an item's payload; on failure report it and return None."""
        try:
            return decode(model, item.payload)
        except ProtocolError as exc:
            self.reject(item, str(exc))
            return None

    def reject(self, item: Item, problem: str, reason: str = "invalid") -> None:
        """Report rejected input on ``error/<role>`` (and to the querier), counted by ``reason`` in status."""
        self.errors += 1
        self.refusals[reason] = self.refusals.get(reason, 0) + 1
        log(self.role, f"rejected {item.key}: {problem}")
        message = ErrorMessage(role=self.role, key=item.key, problem=problem)
        self.put(self.keys.error(self.role), message)
        if item.query is not None:
            self.reply(item, message, error=True)

    def lifecycle(self, item: Item, peers: Peers) -> bool | None:
        """What every serving role does alike with liveliness news and ``control``.

        Liveliness news goes to ``peers`` (a role that disappears is given a
        grace period). Returns True when a valid stop arrived on ``control``,
        False for liveliness news, and None when the item is for the role's
        own handler.
        """
        if item.kind in ("alive", "gone"):
            peers.update(item, self.keys)
            return False
        if item.key == self.keys.control:
            return self.parse(Control, item) is not None
        return None

    # -- sending ------------------------------------------------------------
    def ack(self, item: Item, id: str, ok: bool = True, detail: str = "") -> None:
        self.reply(item, Ack(ok=ok, id=id, detail=detail))

    def status(self) -> StatusMessage:
        """The role's answer on ``status/<role>``."""
        return StatusMessage(**self.info.model_dump(), state=self.state, errors=self.errors,
                             refusals=dict(self.refusals), **self.status_extra())
