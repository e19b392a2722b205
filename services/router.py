"""A Zenoh router in this process (``imitlang router --listen tcp/127.0.0.1:7447``).

Zenoh's Python package runs in router mode, so no other binary is needed; a
deployment may use the official ``eclipse/zenoh`` router instead, with the
same configuration. With ``--auth DIR`` it reads ``DIR/router.json5``
(``imitlang credentials``): user/password authentication and the access
control of :mod:`imitlang.services.security`; ``--listen`` replaces the
endpoint written there.
"""

from __future__ import annotations

import signal
import threading

import zenoh

from .bus import log, router_config

ROLE = "router"


def serve(args) -> int:
    """Run a router on ``args.listen`` until SIGTERM/SIGINT (or ``args.lifetime`` seconds)."""
    done = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: done.set())
    session = zenoh.open(router_config(args.listen, args.auth))
    try:
        log(ROLE, f"listening on {args.listen}")
        done.wait(args.lifetime)
    finally:
        session.close()
    log(ROLE, "stopped")
    return 0
