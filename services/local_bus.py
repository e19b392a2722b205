"""A role's end of the bus carried in this process: the role's handlers, served without Zenoh.

:class:`LocalBus` is an :class:`~imitlang.services.endpoint.Endpoint`
whose carrier is the caller: it queues what the caller sends or asks
(:meth:`LocalBus.send`, :meth:`LocalBus.ask`, :meth:`LocalBus.alive`,
:meth:`LocalBus.gone`), and keeps what the role publishes
(:attr:`LocalBus.published`) and the answer of each query
(:class:`LocalQuery`). The learner and robot services run on it unchanged
(``tests/test_role_handlers.py``): the same validation, refusals and
dispatch as over Zenoh, in one process and without a router.

Several roles' buses joined in a :class:`LocalHub` pass each other what
they put (the robot's states to the learner, the learner's commands to the
robot), and a role that waits for input lets the others handle theirs
meanwhile: the roles' handlers then run together in one thread, as their
processes do over a router.
"""

from __future__ import annotations

from typing import Callable, Iterable

from imitlang.io.protocol import ErrorMessage, Message, encode

from .endpoint import Endpoint, Item

__all__ = ["LocalBus", "LocalQuery", "LocalHub"]


class LocalQuery:
    """A query asked on a :class:`LocalBus`, and its one answer once given.

    Attributes
    ----------
    answer : Message or None
        The reply; an :class:`~imitlang.io.protocol.ErrorMessage` when refused.
    refused : bool
    """

    def __init__(self) -> None:
        self.answer: Message | None = None
        self.refused = False

    @property
    def answered(self) -> bool:
        return self.answer is not None


class LocalBus(Endpoint):
    """An :class:`~imitlang.services.endpoint.Endpoint` in this process.

    Parameters
    ----------
    role : str
    run_id : str

    Attributes
    ----------
    published : list of (str, Message)
        Every message the role put, with its key, in order.
    """

    def __init__(self, role: str, run_id: str = "local") -> None:
        super().__init__(role, run_id)
        self.published: list[tuple[str, Message]] = []
        self.hub: LocalHub | None = None

    # -- the carrier: what the role sends -----------------------------------
    def put(self, key: str, message: Message) -> None:
        self.published.append((key, message))
        if self.hub is not None:
            self.hub.deliver(self, key, message)

    def reply(self, item: Item, message: Message, error: bool = False) -> None:
        query: LocalQuery = item.query
        if query.answered:
            raise RuntimeError(f"a second answer to the query on {item.key}")
        query.answer, query.refused = message, error
        item.query = None

    def published_on(self, key: str) -> list[Message]:
        """What the role put on ``key``, in order."""
        return [m for k, m in self.published if k == key]

    def refusals_published(self) -> list[ErrorMessage]:
        """What the role reported on ``error/<role>``, in order."""
        return self.published_on(self.keys.error(self.role))

    # -- the carrier: what arrives ------------------------------------------
    def next(self, timeout: float) -> Item | None:
        """The next item; when none is queued, the hub's other roles handle theirs first (which may send one)."""
        if self.hub is not None and self._queue.empty():
            self.hub.serve_others(self)
        return super().next(timeout if self._queue.empty() else 0)

    @staticmethod
    def _payload(message: Message | bytes | None) -> bytes | None:
        return encode(message) if isinstance(message, Message) else message

    def send(self, key: str, message: Message | bytes | None) -> None:
        """Queue a sample on ``key`` (a message, or raw bytes as a peer might send)."""
        self._queue.put(Item("sample", key, self._payload(message)))

    def ask(self, key: str, message: Message | bytes | None = None) -> LocalQuery:
        """Queue a query on ``key``; its answer comes once the role has handled it."""
        query = LocalQuery()
        self._queue.put(Item("query", key, self._payload(message), query))
        return query

    def alive(self, role: str) -> None:
        """Queue the liveliness token of ``role`` coming up."""
        self._queue.put(Item("alive", self.keys.alive(role), None))

    def gone(self, role: str) -> None:
        """Queue the liveliness token of ``role`` going away."""
        self._queue.put(Item("gone", self.keys.alive(role), None))

    def serve(self, handler: Callable[[Item], None]) -> int:
        """Hand every queued item to ``handler`` (as the role's loop does); returns how many there were."""
        n = 0
        while not self._queue.empty():
            self.handle_next(handler, 0)
            n += 1
        return n


class LocalHub:
    """The buses of several roles in one process, passing each other what they put.

    A role joins with its handler and the keys it subscribes to
    (:meth:`join`); a message put on one of those keys by another role is
    queued on its bus, and a role waiting on an empty queue
    (:meth:`LocalBus.next`) first lets every other role handle what it has.
    """

    def __init__(self) -> None:
        self._members: list[tuple[LocalBus, Callable[[Item], None], set[str]]] = []

    def join(self, bus: LocalBus, handler: Callable[[Item], None], subscriptions: Iterable[str]) -> None:
        bus.hub = self
        self._members.append((bus, handler, set(subscriptions)))

    def deliver(self, sender: LocalBus, key: str, message: Message) -> None:
        """Queue ``message`` on every other member subscribed to ``key``."""
        for bus, _, keys in self._members:
            if bus is not sender and key in keys:
                bus.send(key, message)

    def serve_others(self, waiting: LocalBus) -> None:
        """Let every member but ``waiting`` handle what is queued for it."""
        for bus, handler, _ in self._members:
            if bus is not waiting:
                bus.serve(handler)
