"""A file written whole or not at all.

The learner's data folder, the teacher's session and the results files are
read back after a crash or by another process; each is written to a
temporary name beside it (starting with a dot, so that a reader that skips
such names never takes one up), flushed to the disk, renamed over the final
name, and the folder's entry flushed too: a crash mid-write leaves the
previous file, or none.
"""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["write_atomically"]


def write_atomically(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` (its folder made if missing) whole or not at all; returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    directory = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(directory)
    finally:
        os.close(directory)
    return path
