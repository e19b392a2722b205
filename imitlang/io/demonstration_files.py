"""Demonstrations that no simulator made: read from files, brought to one scale, ready to group.

``imitlang group FILE`` reads demonstrations captured anywhere (a mouse, a
pen, a robot's hand) and groups them as the learner groups the simulated
ones. Three formats are read (:func:`read_demonstrations`):

* ``.npz`` with ``demo_000``, ``demo_001``, ... arrays of shape (T, 2), hand
  positions in time order; optional ``time_000`` (seconds), ``object_000``
  (shape (2,)), ``speech_000`` (a vector) and ``label_000`` (a string, used
  only for scoring);
* CSV with columns ``demo,t,x,y`` and optional ``object_x,object_y,label``;
* JSON Lines of the protocol's demonstration message
  (:class:`imitlang.io.protocol.DemonstrationMessage`), with an optional
  ``label`` field.

Captures come in any units and at any rate, pixel-quantised and jittery. The
grouping compares directions and step lengths at nearest states, so both
would change what it finds. :func:`normalise` removes them: every position
(and object) is divided by one length of the data set, the median over the
demonstrations of their root-mean-square distance from their own centroid,
and every path is resampled at equal steps of arc length (a fixed fraction
of that length), so that neither the units nor the sampling rate nor the
speed of the hand enter the grouping; steps shorter than the jitter are
merged first so that the pixel grid does not lengthen the path.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from imitlang.learning.demonstration import Demonstration
from imitlang.learning.grouping import group, group_incrementally

from .protocol import DemonstrationMessage, ProtocolError, decode

__all__ = ["RecordedDemonstrations", "read_demonstrations", "normalise", "resample_path", "STEPS_PER_LENGTH"]

#: Resampled steps per unit of the data set's length (the simulator's demonstrations have about as many).
STEPS_PER_LENGTH = 33


class RecordingError(ValueError):
    """A file of demonstrations that cannot be read; the message names the file and the problem."""


@dataclass
class RecordedDemonstrations:
    """Demonstrations as read, before any normalisation.

    Attributes
    ----------
    positions : list of arrays, each shape (T_i, 2)
    objects : array, shape (n, 2), or None
    speech : array, shape (n, k), or None
    labels : list of str, or None
    times : list of arrays, each shape (T_i,), or None
    """

    positions: list
    objects: np.ndarray | None = None
    speech: np.ndarray | None = None
    labels: list | None = None
    times: list | None = field(default=None, repr=False)

    def __len__(self) -> int:
        return len(self.positions)


def _positions(array, where: str) -> np.ndarray:
    a = np.asarray(array, dtype=float)
    if a.ndim != 2 or a.shape[1] != 2 or len(a) < 3:
        raise RecordingError(f"{where}: positions must have shape (T >= 3, 2), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise RecordingError(f"{where}: positions contain NaN or infinity")
    return a


def _read_npz(path: Path) -> RecordedDemonstrations:
    data = np.load(path, allow_pickle=False)
    keys = sorted(k for k in data.files if k.startswith("demo_"))
    if not keys:
        raise RecordingError(f"{path}: no arrays named demo_000, demo_001, ...")
    suffixes = [k.removeprefix("demo_") for k in keys]
    positions = [_positions(data[k], f"{path}: {k}") for k in keys]

    def optional(prefix, convert):
        present = [f"{prefix}{s}" in data.files for s in suffixes]
        if not any(present):
            return None
        if not all(present):
            missing = [f"{prefix}{s}" for s, p in zip(suffixes, present) if not p]
            raise RecordingError(f"{path}: {prefix}... given for some demonstrations only (missing {missing[:3]})")
        return [convert(data[f"{prefix}{s}"], f"{path}: {prefix}{s}") for s in suffixes]

    def vector(a, where, size=None):
        a = np.asarray(a, dtype=float).reshape(-1)
        if (size is not None and a.shape != (size,)) or not np.all(np.isfinite(a)):
            raise RecordingError(f"{where}: expected {size or 'a'} finite value(s), got {a.tolist()[:4]}")
        return a

    objects = optional("object_", lambda a, w: vector(a, w, 2))
    speech = optional("speech_", vector)
    labels = optional("label_", lambda a, w: str(np.asarray(a).item()))
    times = optional("time_", vector)
    return RecordedDemonstrations(positions, None if objects is None else np.array(objects),
                                  None if speech is None else np.array(speech), labels, times)


def _read_csv(path: Path) -> RecordedDemonstrations:
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        missing = {"demo", "t", "x", "y"} - set(reader.fieldnames or ())
        if missing:
            raise RecordingError(f"{path}: missing columns {sorted(missing)} (need demo,t,x,y)")
        rows: dict[str, list] = {}
        for line, row in enumerate(reader, start=2):
            try:
                values = [float(row["t"]), float(row["x"]), float(row["y"])]
                extra = ([float(row["object_x"]), float(row["object_y"])]
                         if row.get("object_x") not in (None, "") else None)
            except ValueError as exc:
                raise RecordingError(f"{path}, line {line}: {exc}") from None
            rows.setdefault(row["demo"], []).append((values, extra, row.get("label") or None))
    if not rows:
        raise RecordingError(f"{path}: no rows")
    positions, times, objects, labels = [], [], [], []
    for name, entries in rows.items():
        entries.sort(key=lambda e: e[0][0])
        positions.append(_positions([e[0][1:] for e in entries], f"{path}: demo {name}"))
        times.append(np.array([e[0][0] for e in entries]))
        objects.append(entries[0][1])
        labels.append(entries[0][2])
    has_objects = all(o is not None for o in objects)
    return RecordedDemonstrations(positions, np.array(objects) if has_objects else None, None,
                                  labels if all(lab is not None for lab in labels) else None, times)


def _read_jsonl(path: Path) -> RecordedDemonstrations:
    positions, objects, speech, labels = [], [], [], []
    for line_no, line in enumerate(Path(path).read_text().splitlines(), start=1):
        if not line.strip():
            continue
        try:
            data = json.loads(line)
        except json.JSONDecodeError as exc:
            raise RecordingError(f"{path}, line {line_no}: not JSON ({exc.msg})") from None
        labels.append(data.pop("label", None))
        try:
            message = decode(DemonstrationMessage, json.dumps(data))
        except ProtocolError as exc:
            raise RecordingError(f"{path}, line {line_no}: {exc}") from None
        hand, obj = message.arrays()
        positions.append(_positions(hand, f"{path}, line {line_no}"))
        objects.append(obj)
        speech.append(message.speech)
    if not positions:
        raise RecordingError(f"{path}: no demonstrations")
    return RecordedDemonstrations(positions, np.array(objects),
                                  np.array(speech) if all(s is not None for s in speech) else None,
                                  labels if all(lab is not None for lab in labels) else None)


def read_demonstrations(path: str | Path) -> RecordedDemonstrations:
    """Demonstrations from a ``.npz``, ``.csv`` or ``.jsonl`` file (module docstring).

    Raises
    ------
    RecordingError
        A one-line message naming the file (and line or array) and what is wrong.
    """
    path = Path(path)
    if not path.is_file():
        raise RecordingError(f"{path}: no such file")
    readers = {".npz": _read_npz, ".csv": _read_csv, ".jsonl": _read_jsonl}
    reader = readers.get(path.suffix.lower())
    if reader is None:
        raise RecordingError(f"{path}: unknown format {path.suffix!r}; expected one of {sorted(readers)}")
    try:
        demos = reader(path)
    except RecordingError:
        raise
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as exc:
        raise RecordingError(f"{path}: {exc}") from None
    except RecursionError:
        raise RecordingError(f"{path}: nested too deep to be demonstrations") from None
    if len(demos) < 2:
        raise RecordingError(f"{path}: {len(demos)} demonstration(s); grouping needs at least 2")
    return demos


def resample_path(path: np.ndarray, step: float) -> np.ndarray:
    """Points at equal arc-length steps along a path, after merging moves shorter than a step's tenth."""
    kept = [path[0]]
    for point in path[1:]:
        if np.hypot(*(point - kept[-1])) >= 0.1 * step:
            kept.append(point)
    kept = np.array(kept)
    if len(kept) < 2:
        return np.repeat(path[:1], 3, axis=0)
    cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(kept, axis=0), axis=1))])
    s = np.arange(0.0, cum[-1] + 1e-12, step)
    if len(s) < 3:
        s = np.linspace(0.0, cum[-1], 3)
    return np.column_stack([np.interp(s, cum, kept[:, 0]), np.interp(s, cum, kept[:, 1])])


def normalise(demos: RecordedDemonstrations) -> tuple[list[np.ndarray], np.ndarray | None, float]:
    """Positions and objects divided by the data set's length, paths resampled at equal steps.

    Returns
    -------
    positions : list of arrays, each shape (n_i, 2)
    objects : array, shape (n, 2), or None
    length : float
        The data set's length, in the units of the file.
    """
    spread = [np.sqrt(np.mean(np.sum((p - p.mean(axis=0)) ** 2, axis=1))) for p in demos.positions]
    length = float(np.median(spread))
    if not length > 0:
        raise RecordingError("every demonstration stands still: nothing to group")
    step = 1.0 / STEPS_PER_LENGTH
    positions = [resample_path(p / length, step) for p in demos.positions]
    objects = None if demos.objects is None else demos.objects / length
    return positions, objects, length


def group_recorded(demos: RecordedDemonstrations, config, rng: np.random.Generator, observer=None,
                   incremental: bool = False):
    """Group recorded demonstrations as the learner groups simulated ones (:func:`imitlang.learning.grouping.group`).

    Without objects, the object is put at the origin and only the absolute
    framing is compared; without speech, every demonstration hears the same.

    Parameters
    ----------
    demos : RecordedDemonstrations
    config : GroupingConfig
    rng : numpy.random.Generator
    observer : callable, optional
        Receives every grouping state (and, with ``incremental``, the
        arrival first: ``observer(arrival, state)``).
    incremental : bool
        Group them as if they arrived one at a time, in the file's order
        (:func:`imitlang.learning.grouping.group_incrementally`).

    Returns
    -------
    result : GroupingResult
    demonstrations : list of Demonstration
        As grouped: normalised (:func:`normalise`).
    config : GroupingConfig
        As used (framings reduced to the absolute one without objects).
    """
    positions, objects, _ = normalise(demos)
    if objects is None:
        objects = np.zeros((len(positions), 2))
        config = dataclasses.replace(config, framings=tuple(f for f in config.framings if f.origins == ("absolute",)))
    speech = demos.speech if demos.speech is not None else np.ones((len(positions), 1))
    demonstrations = [Demonstration(p, o, s, id=f"demo-{i:03d}")
                      for i, (p, o, s) in enumerate(zip(positions, objects, speech))]
    if incremental:
        return group_incrementally(demonstrations, config, rng, observer)[-1], demonstrations, config
    return group(demonstrations, config, rng, observer), demonstrations, config
