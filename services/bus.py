"""Zenoh plumbing shared by the roles: config, liveliness, validated messages.

A :class:`Service` owns one Zenoh session. Every subscriber and queryable
callback only puts what arrived on one queue; the role's main thread takes
items off it (:meth:`Service.next`) and does the work, so learning code never
runs on a Zenoh thread and replies to queries are sent from the main thread.
Messages are validated with :func:`imitlang.io.protocol.decode`; a payload that
is not valid is reported on ``error/<role>`` (and, for a query, in the error
reply) and the service goes on.

Faults are expected, not fatal: a client waits for its router and
reconnects after a restart by itself (``connect`` retries every 0.1-0.5 s);
a request whose query finds nobody to answer is a miss, retried with backoff
until its deadline (:meth:`Service.request`); a role that disappears from the
liveliness tokens is given a grace period before it counts as gone
(:class:`Peers`). With ``--auth DIR`` a session logs in with the role's
credentials (:mod:`imitlang.services.security`).
"""

from __future__ import annotations

import json
import os
import queue
import socket
import time
from dataclasses import dataclass
from typing import Any, Callable

import zenoh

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
    encode,
)

from .role_options import DEFAULT_GRACE
from .security import client_auth, router_auth

__all__ = ["client_config", "router_config", "Service", "Item", "Peers", "log", "RELIABLE", "ALL_REPLIES"]


RELIABLE = dict(congestion_control=zenoh.CongestionControl.BLOCK, reliability=zenoh.Reliability.RELIABLE)
#: Ask every matching queryable, keep every reply (``status/*`` gets one per role).
ALL_REPLIES = dict(target=zenoh.QueryTarget.ALL, consolidation=zenoh.ConsolidationMode.NONE)


def log(role: str, text: str) -> None:
    """One progress line on stdout, prefixed with the role."""
    print(f"[{role}] {text}", flush=True)


def _common(config: zenoh.Config) -> zenoh.Config:
    config.insert_json5("scouting/multicast/enabled", "false")
    config.insert_json5("scouting/gossip/enabled", "false")
    return config


def router_config(listen: str, auth_dir: str | None = None) -> zenoh.Config:
    """A router listening on ``listen`` (e.g. ``tcp/127.0.0.1:7447``), with ``auth_dir``'s
    authentication and access control when given."""
    if auth_dir is None:
        config = zenoh.Config()
        config.insert_json5("mode", '"router"')
    else:
        config = zenoh.Config.from_json5(json.dumps(router_auth(auth_dir)))
    config.insert_json5("listen/endpoints", json.dumps([listen]))
    return _common(config)


def client_config(connect: str, timeout_ms: int = 30000, auth_dir: str | None = None,
                  role: str | None = None) -> zenoh.Config:
    """A client of the router at ``connect``; waits up to ``timeout_ms`` for it (-1: for ever) and
    logs in as ``role`` with ``auth_dir``'s credentials when given."""
    config = zenoh.Config()
    config.insert_json5("mode", '"client"')
    config.insert_json5("connect/endpoints", json.dumps([connect]))
    config.insert_json5("connect/timeout_ms", str(timeout_ms))
    config.insert_json5("connect/retry", "{period_init_ms: 100, period_max_ms: 500, period_increase_factor: 1.5}")
    if auth_dir is not None:
        for key, value in client_auth(auth_dir, role).items():
            config.insert_json5(key, json.dumps(value))
    return _common(config)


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

    def update(self, item: "Item", keys: Keys) -> None:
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


@dataclass
class Item:
    """Something that arrived: a sample, a query, or a liveliness change."""

    kind: str  # "sample" | "query" | "alive" | "gone"
    key: str
    payload: bytes | None
    query: Any = None


class Service:
    """One role's session on the bus.

    Parameters
    ----------
    role : str
    run_id : str
    connect : str
        Router endpoint.
    """

    def __init__(self, role: str, run_id: str, connect: str, connect_timeout_ms: int = 30000,
                 auth_dir: str | None = None) -> None:
        self.role = role
        self.keys = Keys(run_id)
        self.info = ProcessInfo(role=role, pid=os.getpid(), host=socket.gethostname())
        self.state = "starting"
        self.errors = 0
        self.status_extra: Callable[[], dict] = dict
        self._queue: queue.Queue[Item] = queue.Queue()
        self._declared: list[Any] = []
        self._publishers: dict[str, zenoh.Publisher] = {}
        self.refusals: dict[str, int] = {}
        self.session = zenoh.open(client_config(connect, connect_timeout_ms, auth_dir, role))
        self._token = self.session.liveliness().declare_token(self.keys.alive(role))
        self.queryable(self.keys.status(role), direct=self._reply_status)

    # -- declarations ---------------------------------------------------
    def subscribe(self, key: str) -> None:
        """Queue every sample put on ``key``."""
        def on_sample(sample: zenoh.Sample) -> None:
            self._queue.put(Item("sample", str(sample.key_expr), sample.payload.to_bytes()))
        self._declared.append(self.session.declare_subscriber(key, on_sample))

    def queryable(self, key: str, direct: Callable[[zenoh.Query], None] | None = None) -> None:
        """Queue every query on ``key`` (or answer at once with ``direct``, which must be quick)."""
        def on_query(query: zenoh.Query) -> None:
            if direct is not None:
                try:
                    direct(query)
                finally:
                    query.drop()
                return
            payload = query.payload.to_bytes() if query.payload is not None else None
            self._queue.put(Item("query", str(query.key_expr), payload, query))
        self._declared.append(self.session.declare_queryable(key, on_query))

    def watch(self, key: str) -> None:
        """Queue liveliness changes of tokens matching ``key`` (with the current ones)."""
        def on_token(sample: zenoh.Sample) -> None:
            kind = "alive" if sample.kind == zenoh.SampleKind.PUT else "gone"
            self._queue.put(Item(kind, str(sample.key_expr), None))
        self._declared.append(self.session.liveliness().declare_subscriber(key, on_token, history=True))

    # -- receiving ------------------------------------------------------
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

    # -- sending --------------------------------------------------------
    def lifecycle(self, item: Item, peers: "Peers") -> bool | None:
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

    def put(self, key: str, message: Message) -> None:
        """Publish reliably (blocking rather than dropping under congestion)."""
        publisher = self._publishers.get(key)
        if publisher is None:
            publisher = self.session.declare_publisher(key, encoding=zenoh.Encoding.APPLICATION_JSON, **RELIABLE)
            self._publishers[key] = publisher
        publisher.put(encode(message))

    def reply(self, item: Item, message: Message, error: bool = False) -> None:
        """Answer a queued query (once) and finish it."""
        query = item.query
        try:
            if error:
                query.reply_err(encode(message), encoding=zenoh.Encoding.APPLICATION_JSON)
            else:
                query.reply(query.key_expr, encode(message), encoding=zenoh.Encoding.APPLICATION_JSON)
        finally:
            query.drop()
            item.query = None

    def ack(self, item: Item, id: str, ok: bool = True, detail: str = "") -> None:
        self.reply(item, Ack(ok=ok, id=id, detail=detail))

    def request(self, key: str, message: Message | None, model: type[Message], timeout: float = 10.0,
                deadline: float = 60.0, on_miss: Callable[[], None] | None = None) -> Message:
        """Send a query until it is answered, and return its one validated reply.

        A query that finds no queryable returns at once with no reply (the
        replier is down, restarting, or cut off): that is a miss, tried again
        after a pause that grows from 0.2 s to 2 s, until ``deadline``
        seconds have gone. A query that times out after ``timeout`` s is a
        miss too.

        Parameters
        ----------
        on_miss : callable, optional
            Called after every miss (to handle other input meanwhile).

        Raises
        ------
        TimeoutError
            Not answered within ``deadline`` seconds.
        ProtocolError
            The replier refused the message (its problem is in the text).
        """
        payload = encode(message) if message is not None else None
        give_up = time.monotonic() + deadline
        pause, tries = 0.2, 0
        while True:
            tries += 1
            left = max(give_up - time.monotonic(), 0.05)
            for reply in self.session.get(key, payload=payload, timeout=min(timeout, left),
                                          encoding=zenoh.Encoding.APPLICATION_JSON,
                                          congestion_control=zenoh.CongestionControl.BLOCK):
                if reply.ok is not None:
                    return decode(model, reply.ok.payload.to_bytes())
                raise ProtocolError(f"{key} refused: {reply.err.payload.to_bytes().decode(errors='replace')}")
            if time.monotonic() + pause > give_up:
                raise TimeoutError(f"no reply on {key} within {deadline:g} s ({tries} tries)")
            if on_miss is not None:
                on_miss()
            time.sleep(pause)
            pause = min(pause * 1.5, 2.0)

    def alive_roles(self) -> set[str]:
        """Roles whose liveliness token is up now."""
        roles = set()
        for reply in self.session.liveliness().get(self.keys.alive(), timeout=2.0):
            if reply.ok is not None:
                roles.add(self.keys.last(str(reply.ok.key_expr)))
        return roles

    def _reply_status(self, query: zenoh.Query) -> None:
        status = StatusMessage(**self.info.model_dump(), state=self.state, errors=self.errors,
                               refusals=dict(self.refusals), **self.status_extra())
        # under its own key: the query's may be a wildcard (status/*), which the access control does not let it
        # answer on
        query.reply(self.keys.status(self.role), encode(status), encoding=zenoh.Encoding.APPLICATION_JSON)

    # -- closing --------------------------------------------------------
    def close(self) -> None:
        """Undeclare everything and close the session (Python hangs at exit otherwise)."""
        for entity in reversed(self._declared):
            try:
                entity.undeclare()
            except Exception:  # noqa: BLE001 - closing anyway
                pass
        self._declared.clear()
        for publisher in self._publishers.values():
            try:
                publisher.undeclare()
            except Exception:  # noqa: BLE001
                pass
        self._publishers.clear()
        try:
            self._token.undeclare()
        except Exception:  # noqa: BLE001
            pass
        self.session.close()

    def __enter__(self) -> "Service":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
