"""Run ids: the one name a run's keys (``imitlang/<run-id>/...``) and files (``DIR/<run-id>.json``) are made of."""

from __future__ import annotations

import re

__all__ = ["check_run_id"]

_RUN_ID = re.compile(r"^[A-Za-z0-9_.-]+$")


def check_run_id(run_id: str) -> str:
    """The run id itself, if it is one path component and one key segment: letters, digits, ``_``, ``-`` and
    ``.``, not ``.`` or ``..``; else ValueError."""
    if not isinstance(run_id, str) or not _RUN_ID.match(run_id) or run_id in (".", ".."):
        raise ValueError(f"run id {run_id!r} must be letters, digits, '_', '-' or '.' (one name, not '.' or '..')")
    return run_id
