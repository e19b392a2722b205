"""Zenoh plumbing shared by the roles: config, liveliness, validated messages.

A :class:`Service` owns one Zenoh session and carries a role's
:class:`~imitlang.services.endpoint.Endpoint` (the queue, validation,
refusals and dispatch, which it shares with the in-process
:class:`~imitlang.services.local_bus.LocalBus`). Every subscriber and queryable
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
import time
from typing import Any, Callable

import zenoh

from imitlang.io.protocol import Message, ProtocolError, decode, encode

from .endpoint import Endpoint, Item, Peers, log
from .security import client_auth, router_auth

__all__ = ["client_config", "router_config", "Service", "Item", "Peers", "log", "RELIABLE", "ALL_REPLIES"]


RELIABLE = dict(congestion_control=zenoh.CongestionControl.BLOCK, reliability=zenoh.Reliability.RELIABLE)
#: Ask every matching queryable, keep every reply (``status/*`` gets one per role).
ALL_REPLIES = dict(target=zenoh.QueryTarget.ALL, consolidation=zenoh.ConsolidationMode.NONE)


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


def is_refusal(payload: bytes) -> bool:
    """Whether an error reply is a role's refusal (an :class:`~imitlang.io.protocol.ErrorMessage`, JSON), rather
    than the transport's own error reply, such as Zenoh's ``Timeout`` when the replier did not answer in time."""
    try:
        body = json.loads(payload)
    except (ValueError, UnicodeDecodeError):
        return False
    return isinstance(body, dict) and "problem" in body


class Service(Endpoint):
    """One role's session on the bus: an :class:`~imitlang.services.endpoint.Endpoint` carried by Zenoh.

    Parameters
    ----------
    role : str
    run_id : str
    connect : str
        Router endpoint.
    """

    def __init__(self, role: str, run_id: str, connect: str, connect_timeout_ms: int = 30000,
                 auth_dir: str | None = None) -> None:
        super().__init__(role, run_id)
        self._declared: list[Any] = []
        self._publishers: dict[str, zenoh.Publisher] = {}
        #: Tries of :meth:`request` beyond each request's first (a timeout or a miss), for the results.
        self.requests_asked_again = 0
        self.session = zenoh.open(client_config(connect, connect_timeout_ms, auth_dir, role))
        self._token = None
        self.queryable(self.keys.status(role), direct=self._reply_status)

    def announce(self) -> None:
        """Put up the role's liveliness token (``alive/<role>``): once its keys are declared, so that a peer that
        sees it alive finds it serving (a query before its queryables would find no one, and not be retried)."""
        if self._token is None:
            self._token = self.session.liveliness().declare_token(self.keys.alive(self.role))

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

    # -- sending --------------------------------------------------------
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

    def request(self, key: str, message: Message | None, model: type[Message], timeout: float = 10.0,
                deadline: float = 60.0, on_miss: Callable[[], None] | None = None) -> Message:
        """Send a query until it is answered, and return its one validated reply.

        A query that finds no queryable returns at once with no reply (the
        replier is down, restarting, or cut off): that is a miss, tried again
        after a pause that grows from 0.2 s to 2 s, until ``deadline``
        seconds have gone. A query that times out after ``timeout`` s is a
        miss too, whether Zenoh ends it with no reply or with its own error
        reply (``Timeout``, :func:`is_refusal`); each is logged with the try
        and the time left. Only a role's refusal ends the request early.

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
                text = reply.err.payload.to_bytes()
                if is_refusal(text):
                    raise ProtocolError(f"{key} refused: {text.decode(errors='replace')}")
                # Zenoh's own error reply ("Timeout"): the replier was slow, not unwilling
                log(self.role, f"{key}: no answer within {min(timeout, left):.3g} s (try {tries}, "
                               f"{max(give_up - time.monotonic(), 0):.0f} s left of {deadline:g} s): asking again")
            if time.monotonic() + pause > give_up:
                raise TimeoutError(f"no reply on {key} within {deadline:g} s ({tries} tries)")
            self.requests_asked_again += 1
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
        status = self.status()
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
            if self._token is not None:
                self._token.undeclare()
        except Exception:  # noqa: BLE001
            pass
        self.session.close()

    def __enter__(self) -> "Service":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
