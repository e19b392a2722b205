"""What the learner was taught, on disk: each message stored before it is acknowledged.

``imitlang learner --data-dir DIR`` keeps ``DIR/setup.json``,
``DIR/sounds/<id>.json``, ``DIR/demos/<id>.json`` (each the message as it
arrived) and, once it has grouped, ``DIR/learned.json``. A file is written
whole or not at all (to a temporary name, flushed to the disk, then renamed
over the final one), so a crash mid-write leaves the previous state. A
learner restarted on the same folder reloads everything and, if it had
learned, learns again from the same data and seed, which gives the same
tasks.
"""

from __future__ import annotations

import json
import os
import re
from pathlib import Path

__all__ = ["TeachingStore"]

_ID = re.compile(r"^[A-Za-z0-9_.-]{1,100}$")


def _atomic_write(path: Path, data: bytes) -> None:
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


class TeachingStore:
    """A folder of accepted messages (module docstring); None-safe: ``TeachingStore(None)`` stores nothing."""

    def __init__(self, folder: str | Path | None) -> None:
        self.folder = None if folder is None else Path(folder)
        if self.folder is not None:
            for sub in ("sounds", "demos"):
                (self.folder / sub).mkdir(parents=True, exist_ok=True)

    @staticmethod
    def check_id(message_id: str) -> None:
        if not _ID.match(message_id or ""):
            raise ValueError(f"id {message_id!r} must be 1-100 letters, digits, '_', '-' or '.'")

    def _write(self, relative: str, payload: bytes) -> None:
        if self.folder is not None:
            _atomic_write(self.folder / relative, payload)

    def save_setup(self, payload: bytes) -> None:
        self._write("setup.json", payload)

    def save_sound(self, message_id: str, payload: bytes) -> None:
        self.check_id(message_id)
        self._write(f"sounds/{message_id}.json", payload)

    def save_demo(self, message_id: str, payload: bytes) -> None:
        self.check_id(message_id)
        self._write(f"demos/{message_id}.json", payload)

    def save_learned(self, summary: dict) -> None:
        self._write("learned.json", json.dumps(summary).encode())

    def load(self) -> dict:
        """``{"setup": bytes | None, "sounds": {id: bytes}, "demos": {id: bytes}, "learned": dict | None}``."""
        empty = {"setup": None, "sounds": {}, "demos": {}, "learned": None}
        if self.folder is None:
            return empty
        setup = self.folder / "setup.json"
        learned = self.folder / "learned.json"
        return {
            "setup": setup.read_bytes() if setup.exists() else None,
            "sounds": {p.stem: p.read_bytes() for p in sorted((self.folder / "sounds").glob("*.json"))},
            "demos": {p.stem: p.read_bytes() for p in sorted((self.folder / "demos").glob("*.json"))},
            "learned": json.loads(learned.read_text()) if learned.exists() else None,
        }
