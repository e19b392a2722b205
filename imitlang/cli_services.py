"""The distributed commands of ``imitlang``: run, router, learner, robot, demonstrator, status.

:func:`add_service_commands` registers them on the ``imitlang`` argparse
subparsers; each handler takes the parsed arguments and returns an exit code.
The roles themselves live in ``services/`` (one module per role).
"""

from __future__ import annotations

import argparse
import json
import sys

__all__ = ["add_service_commands"]


def _run(args: argparse.Namespace) -> int:
    from services.launcher import launch

    return launch(args)


def _router(args: argparse.Namespace) -> int:
    from services.router import serve

    return serve(args.listen, args.lifetime)


def _role(name: str):
    def handler(args: argparse.Namespace) -> int:
        import importlib

        return importlib.import_module(f"services.{name}").serve(args)
    return handler


def _status(args: argparse.Namespace) -> int:
    import zenoh

    from services.bus import ALL_REPLIES, client_config

    from .protocol import Keys, StatusMessage, decode

    keys = Keys(args.run_id)
    statuses = []
    with zenoh.open(client_config(args.connect, int(args.timeout * 1000))) as session:
        role = args.role or "*"
        for reply in session.get(keys.status(role), timeout=args.timeout, **ALL_REPLIES):
            if reply.ok is not None:
                statuses.append(decode(StatusMessage, reply.ok.payload.to_bytes()))
    if not statuses:
        print(f"imitlang: no role of run {args.run_id!r} answered on {args.connect}", file=sys.stderr)
        return 1
    statuses.sort(key=lambda s: s.role)
    if args.json:
        print(json.dumps([s.model_dump() for s in statuses], indent=2))
        return 0
    for s in statuses:
        line = f"{s.role:<12} pid {s.pid:<7} on {s.host}: {s.state}"
        if s.role == "learner":
            line += f"; {s.sounds} sounds, {s.demonstrations} demonstrations"
            if s.tasks_found is not None:
                line += f", {s.tasks_found} tasks: " + "; ".join(
                    f"task {t.index} ({len(t.members)} demos, {t.framing}, "
                    f"speech {'triggers' if t.speech_triggers else 'irrelevant'})" for t in s.tasks)
        if s.errors:
            line += f"; {s.errors} inputs rejected"
        print(line)
    return 0


def add_service_commands(subparsers) -> None:
    """Register ``run``, ``router``, ``learner``, ``robot``, ``demonstrator`` and ``status``."""
    from .cli import add_experiment_options

    run = subparsers.add_parser("run", help="the distributed experiment: a local router and three processes")
    add_experiment_options(run)
    run.add_argument("--seed", type=int, default=0)
    run.add_argument("--out", default="recordings", help="folder of <run-id>.rrd and <run-id>.json")
    run.add_argument("--run-id", default=None, help="default: seed<N>-<date>-<time>")
    run.add_argument("--timeout", type=float, default=600.0, help="stop everything after this many seconds")
    run.add_argument("--keep-parts", action="store_true", help="keep each process's own .rrd")
    run.add_argument("--quiet", action="store_true", help="no progress lines from the roles")
    run.set_defaults(func=_run)

    router = subparsers.add_parser("router", help="a Zenoh router in this process")
    router.add_argument("--listen", default="tcp/127.0.0.1:7447")
    router.add_argument("--lifetime", type=float, default=None)
    router.set_defaults(func=_router)

    for name, text in (("learner", "the learner role"), ("robot", "the simulated robot role"),
                       ("demonstrator", "the demonstrator role (drives the experiment, writes the results)")):
        import importlib

        p = subparsers.add_parser(name, help=text, description=text)
        importlib.import_module(f"services.{name}").add_options(p)
        p.set_defaults(func=_role(name))

    status = subparsers.add_parser("status", help="ask the roles of a run what they hold and do")
    status.add_argument("--connect", default="tcp/127.0.0.1:7447")
    status.add_argument("--run", dest="run_id", required=True)
    status.add_argument("--role", default="learner", help="role to ask (default learner; '*' for all)")
    status.add_argument("--timeout", type=float, default=5.0)
    status.add_argument("--json", action="store_true")
    status.set_defaults(func=_status)
