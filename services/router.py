"""A Zenoh router in this process (``imitlang router --listen tcp/127.0.0.1:7447``).

Zenoh's Python package runs in router mode, so no other binary is needed; a
deployment may use the official ``eclipse/zenoh`` router instead.
"""

from __future__ import annotations

import argparse
import signal
import threading

import zenoh

from .bus import log, router_config

ROLE = "router"


def add_router_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--listen", default="tcp/127.0.0.1:7447", help="endpoint to listen on (default %(default)s)")
    parser.add_argument("--lifetime", type=float, default=None, help="exit after this many seconds (default: never)")


def serve(listen: str, lifetime: float | None = None) -> int:
    """Run a router until SIGTERM/SIGINT (or ``lifetime`` seconds)."""
    done = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: done.set())
    session = zenoh.open(router_config(listen))
    try:
        log(ROLE, f"listening on {listen}")
        done.wait(lifetime)
    finally:
        session.close()
    log(ROLE, "stopped")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="imitlang router", description=__doc__.splitlines()[0])
    add_router_options(parser)
    args = parser.parse_args(argv)
    return serve(args.listen, args.lifetime)


if __name__ == "__main__":
    raise SystemExit(main())
