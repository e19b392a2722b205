"""What the learner was taught, on disk: each message stored before it is acknowledged, and checked when read.

``imitlang learner --data-dir DIR`` keeps ``DIR/setup.json``,
``DIR/sounds/<id>.json``, ``DIR/demos/<id>.json`` (each the message as it
arrived) and, once it has grouped, ``DIR/learned.json``. A file is written
whole or not at all (to a temporary name, flushed to the disk, then renamed
over the final one), so a crash mid-write leaves the previous state. A
learner restarted on the same folder reloads everything and, if it had
learned, learns again from the same data and seed, which gives the same
tasks.

The folder checks itself. ``DIR/manifest.json`` maps each stored file
(its path relative to ``DIR``) to the sha256 of its bytes; it is written,
the same way, after each file, so a file and its hash are on the disk
before the learner acknowledges the message. :meth:`TeachingStore.load`
checks every file against it, and moves aside into ``DIR/quarantine/``
(same relative path, ``.1``, ``.2``, ... added when the name is taken),
naming it in one log line, each file that is:

- **missing**: named by the manifest, not on the disk (nothing to move);
- **damaged**: its hash is not the manifest's (a truncated, emptied or
  edited file, a coordinate changed in a file that is still valid), or it
  cannot be read, is not JSON, is a sound or demonstration whose ``id`` is
  not its file name, or is a ``learned.json`` of another shape;
- **unexpected**: not in the manifest (``demos/demo-004-copy.json``, a
  temporary file a crash left), or under a name the store never writes.

What is set aside is left out of what :meth:`~TeachingStore.load` returns,
and so of what the learner holds: the demonstrator, told what the learner
holds (``learner/holds``), sends it again. A ``learned.json`` that names a
demonstration no longer held is set aside too (the learner groups again
when asked). A file written but not yet in the manifest (a crash between
the two writes) is unexpected, or damaged if it replaced one, on the next
start: its message was not acknowledged, so it is sent again anyway.

The manifest itself:

- **missing** while stored files exist: a folder from before the manifest.
  Nothing is set aside for its hash (there is none to check against), but
  each file must still be JSON of the right shape under a name the store
  writes; what passes is adopted in a new manifest. An edit that leaves a
  file valid is not caught in such a folder, once.
- **garbage** (not JSON, or not a map of the store's file names to sha256
  digests: a name outside the folder makes it garbage, so nothing outside
  is ever read or moved): set aside itself, and the folder is then read
  as one without a manifest: a damaged manifest says nothing about the
  files, and setting all of them aside would throw away what cannot
  always be sent again.

Whatever the folder holds, :meth:`~TeachingStore.load` raises nothing but
an error of the disk itself (a folder it may not write).
"""

from __future__ import annotations

import hashlib
import json
import os
import re
from pathlib import Path

from imitlang.io.atomic import write_atomically

from .endpoint import log

__all__ = ["TeachingStore", "MANIFEST", "QUARANTINE"]

_ID = re.compile(r"^[A-Za-z0-9_.-]{1,100}$")
_SHA256 = re.compile(r"^[0-9a-f]{64}$")
MANIFEST = "manifest.json"
QUARANTINE = "quarantine"
#: The folders of messages stored by id, and the files stored at the top.
_BY_ID = ("sounds", "demos")
_SINGLE = ("setup.json", "learned.json")


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _json(data: bytes):
    """The JSON value of ``data``; ValueError when it is none (a deep nesting included)."""
    try:
        return json.loads(data)
    except RecursionError:
        raise ValueError("nested too deep") from None


def _stored_name(relative: str) -> bool:
    """Whether ``relative`` is a name the store writes: a single file, or ``sounds/<id>.json``, ``demos/<id>.json``."""
    if relative in _SINGLE:
        return True
    folder, _, name = relative.partition("/")
    return folder in _BY_ID and name.endswith(".json") and bool(_ID.match(name[: -len(".json")]))


def _learned_problem(learned) -> str | None:
    """What is wrong with the shape of ``learned.json``'s content, or None."""
    if not isinstance(learned, dict):
        return "not a JSON object"
    ids, labels = learned.get("demonstration_ids"), learned.get("labels")
    if not isinstance(ids, list) or not ids or not all(isinstance(i, str) and _ID.match(i) for i in ids):
        return "demonstration_ids is not a list of ids"
    if len(set(ids)) != len(ids):
        return "demonstration_ids names a demonstration twice"
    if not isinstance(labels, list) or len(labels) != len(ids) or not all(
            isinstance(v, int) and not isinstance(v, bool) for v in labels):
        return "labels is not one integer per demonstration"
    return None


class TeachingStore:
    """A folder of accepted messages, checked against its manifest (module docstring).

    None-safe: ``TeachingStore(None)`` stores nothing.

    Parameters
    ----------
    folder : str or Path or None
    role : str
        Whose log lines name what is set aside.

    Attributes
    ----------
    set_aside_files : list of str
        The relative paths moved aside (or found missing) so far, in order.
    """

    def __init__(self, folder: str | Path | None, role: str = "learner") -> None:
        self.folder = None if folder is None else Path(folder)
        self.role = role
        self.set_aside_files: list[str] = []
        self._hashes: dict[str, str] | None = None  # the manifest, once the folder has been checked
        if self.folder is not None:
            for sub in _BY_ID:
                (self.folder / sub).mkdir(parents=True, exist_ok=True)

    @staticmethod
    def check_id(message_id: str) -> None:
        if not _ID.match(message_id or ""):
            raise ValueError(f"id {message_id!r} must be 1-100 letters, digits, '_', '-' or '.'")

    # -- writing --------------------------------------------------------------------------------------------------
    def _write(self, relative: str, payload: bytes) -> None:
        """The file, then its hash in the manifest; a folder not checked yet is checked first (:meth:`load`)."""
        if self.folder is None:
            return
        if self._hashes is None:
            self.load()
        write_atomically(self.folder / relative, payload)
        self._hashes[relative] = _sha256(payload)
        self._write_manifest()

    def _write_manifest(self) -> None:
        body = {"format": 1, "sha256": dict(sorted(self._hashes.items()))}
        write_atomically(self.folder / MANIFEST, json.dumps(body, indent=1).encode())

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

    # -- setting aside --------------------------------------------------------------------------------------------
    def _quarantine_folder(self, make: bool = True) -> None:
        """Make ``quarantine/`` a folder (with ``make``, if it is not there); a file of that name is moved into it."""
        root = self.folder / QUARANTINE
        if root.is_dir() and not root.is_symlink():
            return
        if root.exists() or root.is_symlink():
            aside = self.folder / f".{QUARANTINE}.moving"
            os.replace(root, aside)
            root.mkdir()
            os.replace(aside, root / QUARANTINE)
            log(self.role, f"data folder {self.folder}: set aside {QUARANTINE}: unexpected: not a folder; "
                           f"moved to {QUARANTINE}/{QUARANTINE}")
            self.set_aside_files.append(QUARANTINE)
        elif make:
            root.mkdir()

    def _quarantine_path(self, relative: str) -> Path:
        """Where ``relative`` goes in ``quarantine/``: its own path there, with ``.1``, ``.2``, ... if taken."""
        target = self.folder / QUARANTINE / relative
        n = 0
        while target.exists() or target.is_symlink():
            n += 1
            target = self.folder / QUARANTINE / f"{relative}.{n}"
        return target

    def set_aside(self, relative: str, why: str, write_manifest: bool = True) -> None:
        """Move a stored file into ``quarantine/`` (a missing one is only named), out of the manifest, in one line.

        The learner calls it too, for a file the store found sound but the
        learner cannot take (a message its handlers refuse).
        """
        if self.folder is None:
            return
        source = self.folder / relative
        where = "it is not on the disk"
        if source.exists() or source.is_symlink():
            self._quarantine_folder()
            target = self._quarantine_path(relative)
            target.parent.mkdir(parents=True, exist_ok=True)
            os.replace(source, target)
            where = f"moved to {target.relative_to(self.folder)}"
        log(self.role, f"data folder {self.folder}: set aside {relative}: {why}; {where}")
        self.set_aside_files.append(relative)
        if self._hashes is not None:
            self._hashes.pop(relative, None)
            if write_manifest:
                self._write_manifest()

    # -- reading --------------------------------------------------------------------------------------------------
    def _read_manifest(self) -> dict[str, str] | None:
        """The manifest's hashes; None when there is none, or it is garbage (then set aside)."""
        path = self.folder / MANIFEST
        if not (path.exists() or path.is_symlink()):
            return None
        try:
            body = _json(path.read_bytes())
            hashes = body["sha256"]
            if not isinstance(hashes, dict) or not all(
                    isinstance(k, str) and _stored_name(k) and isinstance(v, str) and _SHA256.match(v)
                    for k, v in hashes.items()):  # a name the store writes: nothing outside the folder is read
                raise ValueError("not a map of the store's file names to sha256 digests")
        except (OSError, ValueError, TypeError, KeyError) as exc:
            self.set_aside(MANIFEST, f"damaged manifest ({type(exc).__name__}: {exc}); the files are checked as "
                                     "JSON only", write_manifest=False)
            return None
        return hashes

    def _files(self) -> list[str]:
        """Every file where the store keeps messages, relative: at the top (not the manifest, quarantine), by id."""
        found = [p.name for p in self.folder.iterdir()
                 if p.name not in (MANIFEST, QUARANTINE) and (p.is_file() or p.is_symlink())]
        for sub in _BY_ID:
            found += [f"{sub}/{p.name}" for p in (self.folder / sub).iterdir() if p.is_file() or p.is_symlink()]
        return found

    def _problem(self, relative: str, data: bytes | None, hashes: dict[str, str] | None) -> str | None:
        """Why the file ``relative`` (bytes ``data``, None: not on the disk) may not be taken; None if it may."""
        if data is None:
            return "missing: the manifest names it"
        if hashes is not None and relative not in hashes:
            return "unexpected: not in the manifest"
        if not _stored_name(relative):
            return "unexpected: not a name the store writes"
        if hashes is not None and _sha256(data) != hashes[relative]:
            return "damaged: its sha256 is not the manifest's"
        try:
            body = _json(data)
        except ValueError as exc:
            return f"damaged: not JSON ({exc})"
        if relative == "learned.json":
            problem = _learned_problem(body)
            return None if problem is None else f"damaged: {problem}"
        if relative != "setup.json":
            stem = relative.partition("/")[2][: -len(".json")]
            if not isinstance(body, dict) or body.get("id") != stem:
                held_id = body.get("id") if isinstance(body, dict) else None
                return f"damaged: it holds the message of id {held_id!r}, not {stem!r}"
        return None

    def _read(self, relative: str) -> tuple[bytes | None, str | None]:
        """The bytes of a stored file (None: not there), and why it could not be read."""
        path = self.folder / relative
        if not (path.exists() or path.is_symlink()):
            return None, None
        try:
            return path.read_bytes(), None
        except OSError as exc:
            return b"", f"unreadable ({exc.strerror or exc})"

    def load(self) -> dict:
        """Check the folder (module docstring) and return what passed.

        Returns
        -------
        dict
            ``{"setup": bytes | None, "sounds": {id: bytes}, "demos": {id: bytes}, "learned": dict | None}``.
        """
        held = {"setup": None, "sounds": {}, "demos": {}, "learned": None}
        if self.folder is None:
            return held
        self._quarantine_folder(make=False)
        had_manifest = (self.folder / MANIFEST).exists()
        manifest = self._read_manifest()
        on_disk = self._files()
        if manifest is None and on_disk and not had_manifest:
            log(self.role, f"data folder {self.folder}: no manifest; {len(on_disk)} files checked as JSON only")
        self._hashes = {}
        for relative in sorted(set(on_disk) | set(manifest or {})):
            data, unreadable = self._read(relative)
            problem = unreadable or self._problem(relative, data, manifest)
            if problem is not None:
                self.set_aside(relative, problem, write_manifest=False)
                continue
            self._hashes[relative] = _sha256(data)
            folder, _, name = relative.partition("/")
            if relative == "setup.json":
                held["setup"] = data
            elif relative == "learned.json":
                held["learned"] = json.loads(data)
            else:
                held[folder][name[: -len(".json")]] = data
        self._check_learned(held)
        self._write_manifest()
        return held

    def _check_learned(self, held: dict) -> None:
        """Set ``learned.json`` aside when it names a demonstration that is not held (any more)."""
        learned = held["learned"]
        if learned is None:
            return
        gone = [i for i in learned["demonstration_ids"] if i not in held["demos"]]
        if gone:
            self.set_aside("learned.json", f"it names demonstrations not held: {', '.join(gone[:5])}"
                                           + (", ..." if len(gone) > 5 else ""), write_manifest=False)
            held["learned"] = None
