"""``imitlang status``: ask the roles of a run what they hold and do (``status/<role>``)."""

from __future__ import annotations

import json
import sys

import zenoh

from imitlang.io.protocol import Keys, StatusMessage, decode

from .bus import ALL_REPLIES, client_config


def serve(args) -> int:
    """Print each answering role's status (or JSON with ``args.json``); 1 when none answers."""
    keys = Keys(args.run_id)
    statuses = []
    try:
        session = zenoh.open(client_config(args.connect, int(args.timeout * 1000), args.auth, "status"))
    except zenoh.ZError:
        print(f"imitlang: no router answered on {args.connect} within {args.timeout:g} s (--connect)", file=sys.stderr)
        return 1
    with session:
        for reply in session.get(keys.status(args.role or "*"), timeout=args.timeout, **ALL_REPLIES):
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
            if s.refusals:
                line += " (" + ", ".join(f"{n} {reason}" for reason, n in sorted(s.refusals.items())) + ")"
        print(line)
    return 0
