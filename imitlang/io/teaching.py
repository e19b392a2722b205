"""Teaching by a person: the table, a drawn demonstration, a spoken word, the session's data set.

The pieces of ``imitlang teach`` that are neither web nor bus
(:mod:`imitlang.services.teacher` serves the page and talks to the learner):

* :func:`table_of` is the table the page draws: the scenario's extent, the
  hand's start region and the object regions;
* :func:`drawn_hand` turns a mouse or finger capture, positions and times
  as the paper's mouse capture records them (III-A), into the hand samples
  of a demonstration: equal arc-length steps of the scenario's demonstrator
  step, so that a person's drawing speed on a screen does not enter the
  grouping (as :func:`imitlang.io.demonstration_files.normalise` does for files);
* :func:`check_on_table` refuses a drawing, an object or a hand start off
  the table, naming the field and the table's bounds;
* :func:`stable_task_numbers` keeps the number (and colour) the page shows
  each task under across regroupings: a regrouped task keeps the number of
  the task it shares most demonstrations with;
* :func:`read_wav` reads what the browser recorded, with a one-line error
  (saying nothing is heard as room noise,
  :func:`imitlang.speech.sound.make_silence`: II-A, silence is a sound);
* :func:`environment_of` is what the learner hears before the first
  demonstration (II-A): the person's own words, or the synthesizer's
  environment when they skip that;
* :class:`TeachingSession` keeps what was taught and writes it out as a
  data set that ``imitlang group`` and ``--speech-dir`` read, and into a
  folder as it is taught (:meth:`TeachingSession.keep_environment`,
  :meth:`TeachingSession.keep_demonstration`), from which a teacher that
  crashed takes it up again (:meth:`TeachingSession.restore`);

References
----------
Cederborg, T. and Oudeyer, P.-Y. (2010). Incremental learning of multiple
tasks from unlabeled demonstrations with context as language. Section III-A
(a person moves the hand with the mouse and speaks into a microphone).
"""

from __future__ import annotations

import io
import itertools
import json
import re
import zipfile
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import soundfile
from scipy.optimize import linear_sum_assignment

from imitlang.speech.prototypes import SpeechEncoder, encoder_settings
from imitlang.speech.sound import Sound
from imitlang.speech.sources import SynthesizerSource, WavDirectorySource
from imitlang.world.hand_paths import sample_region
from imitlang.world.scenario import Region, Scenario

from .atomic import write_atomically
from .demonstration_files import resample_path
from .protocol import MAX_SAMPLE_RATE, MAX_SOUND_SECONDS

__all__ = ["TeachingError", "table_of", "on_table", "check_on_table", "stable_task_numbers", "random_object",
           "random_hand_start", "drawn_hand", "read_wav", "check_word", "environment_of", "encoder_settings_of",
           "TaughtDemonstration", "TeachingSession", "kept_settings"]

#: The shortest drawing taken as a demonstration, in demonstrator steps of arc length.
MIN_DRAWN_STEPS = 10
_WORD = re.compile(r"^[\w' -]{1,40}$")


class TeachingError(ValueError):
    """Input from the page that cannot be taught; the message says what to do."""


def _object_regions(scenario: Scenario) -> list[Region]:
    """The tasks' object regions, each once, in task order."""
    regions: list[Region] = []
    for task in scenario.tasks:
        if task.object_region not in regions:
            regions.append(task.object_region)
    return regions


def _box(region: Region) -> dict:
    return {"x": list(region.x), "y": list(region.y)}


def table_of(scenario: Scenario, margin: float = 0.3) -> dict:
    """What the page draws: the table's extent, the hand's start region, the object regions.

    The extent holds every region of the scenario and every task's shape
    (its centre give or take its size, for an object-framed task around
    every object of its region), with ``margin`` around.

    Returns
    -------
    table : dict
        ``extent`` ``{"x": [lo, hi], "y": [lo, hi]}``, ``hand_start`` (a box),
        ``object_regions`` (boxes, one per distinct region), ``step`` (the
        demonstrator's step, the length of a drawn sample).
    """
    regions = [scenario.hand_start] + [scenario.hand_start_of(t) for t in scenario.tasks]
    regions += [t.object_region for t in scenario.tasks]
    xs = [v for r in regions for v in r.x]
    ys = [v for r in regions for v in r.y]
    for task in scenario.tasks:
        reach = task.size
        if task.frame == "object":
            xs += [task.object_region.x[0] + task.center[0] - reach, task.object_region.x[1] + task.center[0] + reach]
            ys += [task.object_region.y[0] + task.center[1] - reach, task.object_region.y[1] + task.center[1] + reach]
        else:
            xs += [task.center[0] - reach, task.center[0] + reach]
            ys += [task.center[1] - reach, task.center[1] + reach]
    return {"extent": {"x": [min(xs) - margin, max(xs) + margin], "y": [min(ys) - margin, max(ys) + margin]},
            "hand_start": _box(scenario.hand_start), "object_regions": [_box(r) for r in _object_regions(scenario)],
            "step": scenario.noise.step}


def on_table(points, extent: dict) -> np.ndarray:
    """Whether each position is on the table (its edges included).

    Parameters
    ----------
    points : array-like, shape (n, 2) or more columns
        Positions in table units (the first two columns; a drawing's ``t`` is ignored).
    extent : dict
        ``{"x": [lo, hi], "y": [lo, hi]}``, :func:`table_of`'s ``extent``.

    Returns
    -------
    inside : array of bool, shape (n,)
    """
    a = np.asarray(points, dtype=float).reshape(len(points), -1) if len(points) else np.zeros((0, 2))
    return ((a[:, 0] >= extent["x"][0]) & (a[:, 0] <= extent["x"][1])
            & (a[:, 1] >= extent["y"][0]) & (a[:, 1] <= extent["y"][1]))


def describe_table(extent: dict) -> str:
    """The table's bounds in words, for a refusal."""
    return (f"the table is x {extent['x'][0]:.2f} to {extent['x'][1]:.2f}, y {extent['y'][0]:.2f} to "
            f"{extent['y'][1]:.2f} (table units)")


def check_on_table(points, extent: dict, field: str, what: str) -> None:
    """Refuse positions off the table: what the page would not take, from any client.

    Parameters
    ----------
    points : array-like, shape (n, 2) or (n, 3)
        A drawing (``x, y, t``), or one position as a list of one.
    extent : dict
        :func:`table_of`'s ``extent``.
    field : str
        The request's field, named in the refusal.
    what : str
        What the positions are ("the drawing", "the object").

    Raises
    ------
    TeachingError
        One line: the field, the first position off the table, and the table's bounds.
    """
    off = np.flatnonzero(~on_table(points, extent))
    if not len(off):
        return
    x, y = (float(v) for v in np.asarray(points[off[0]], dtype=float)[:2])
    where = (f"leaves the table at ({x:.2f}, {y:.2f}) (point {off[0] + 1} of {len(points)})" if len(points) > 1
             else f"is off the table, at ({x:.2f}, {y:.2f})")
    raise TeachingError(f"{field}: {what} {where}; {describe_table(extent)}")


def stable_task_numbers(old_labels: Sequence[int], new_labels: Sequence[int],
                        taken: Iterable[int] = ()) -> dict[int, int]:
    """The number the page shows each task of a regrouping under, so that numbers stay with demonstrations.

    The learner numbers its tasks afresh at each regrouping; shown as they
    come, a task's number and colour would jump from one regrouping to the
    next. Each new task takes instead the number of the old task it shares
    most demonstrations with, the pairs chosen together so that the shared
    demonstrations are the most in all (the Hungarian assignment on the
    overlap counts); a new task that shares none with an old one left
    unpaired gets the smallest number not given before.

    Parameters
    ----------
    old_labels : sequence of int
        The number each demonstration was shown under before the regrouping:
        the first ``len(old_labels)`` demonstrations of ``new_labels``.
    new_labels : sequence of int
        The learner's task of each demonstration after the regrouping.
    taken : iterable of int
        Numbers given before to tasks gone since (a robot's path may still
        name one): a new task does not take them. The old labels' numbers are
        taken in any case.

    Returns
    -------
    numbers : dict
        ``{learner's task: number shown}`` for every task of ``new_labels``; the numbers are distinct.

    Raises
    ------
    ValueError
        More old labels than new ones.
    """
    old, new = np.asarray(old_labels, dtype=int), np.asarray(new_labels, dtype=int)
    if len(old) > len(new):
        raise ValueError(f"{len(old)} old labels for {len(new)} demonstrations regrouped")
    new_tasks = list(dict.fromkeys(new.tolist()))  # in the order of their first demonstration
    old_tasks = list(dict.fromkeys(old.tolist()))
    shared = np.array([[np.count_nonzero((new[:len(old)] == a) & (old == b)) for b in old_tasks] for a in new_tasks],
                      dtype=int).reshape(len(new_tasks), len(old_tasks))
    rows, cols = linear_sum_assignment(shared, maximize=True)
    numbers = {new_tasks[r]: old_tasks[c] for r, c in zip(rows, cols) if shared[r, c] > 0}
    given = set(old_tasks) | set(taken) | set(numbers.values())
    free = (n for n in itertools.count() if n not in given)
    for task in new_tasks:
        if task not in numbers:
            numbers[task] = next(free)
    return numbers


def random_object(scenario: Scenario, rng: np.random.Generator) -> np.ndarray:
    """An object position drawn uniformly in one of the object regions, shape (2,)."""
    regions = _object_regions(scenario)
    return sample_region(regions[int(rng.integers(len(regions)))], rng)


def random_hand_start(scenario: Scenario, rng: np.random.Generator) -> np.ndarray:
    """A hand start drawn uniformly in the scenario's hand-start region, shape (2,)."""
    return sample_region(scenario.hand_start, rng)


def drawn_hand(points, step: float) -> np.ndarray:
    """The hand samples of a drawn demonstration.

    Parameters
    ----------
    points : array-like, shape (n, 3)
        ``x, y`` in table units and ``t`` in seconds, in the order drawn.
    step : float
        Arc length between two samples (the scenario's demonstrator step).

    Returns
    -------
    hand : array, shape (n_samples, 2)

    Raises
    ------
    TeachingError
        An empty, non-finite or too short drawing (under
        :data:`MIN_DRAWN_STEPS` steps), or times that go backwards.
    """
    a = np.asarray(points, dtype=float)
    if a.ndim != 2 or a.shape[1] != 3 or len(a) < 2:
        raise TeachingError("the drawing is empty: draw the demonstration on the table")
    if not np.all(np.isfinite(a)):
        raise TeachingError("the drawing has positions or times that are not numbers")
    if np.any(np.diff(a[:, 2]) < 0):
        raise TeachingError("the drawing's times go backwards")
    length = float(np.sum(np.linalg.norm(np.diff(a[:, :2], axis=0), axis=1)))
    if length < MIN_DRAWN_STEPS * step:
        raise TeachingError(f"the drawing is {length:.2f} table units long, too short for a demonstration "
                            f"(at least {MIN_DRAWN_STEPS * step:.2f} table units: {MIN_DRAWN_STEPS} steps of {step:g})")
    return resample_path(a[:, :2], step)


def read_wav(data: bytes, what: str = "the recording") -> Sound:
    """A recorded sound from the bytes of a WAV file (mono, or the channels' mean).

    Raises
    ------
    TeachingError
        Not a readable sound file, empty, or longer than the protocol's
        limit (:data:`imitlang.io.protocol.MAX_SOUND_SECONDS`).
    """
    try:
        wave, rate = soundfile.read(io.BytesIO(data), dtype="float32", always_2d=True)
    except (RuntimeError, soundfile.LibsndfileError, TypeError, ValueError) as exc:
        raise TeachingError(f"{what} is not a sound file that can be read ({exc})") from None
    wave = wave.mean(axis=1)
    if len(wave) == 0:
        raise TeachingError(f"{what} is empty")
    if rate > MAX_SAMPLE_RATE:
        raise TeachingError(f"{what} is sampled at {rate} Hz, above the limit of {MAX_SAMPLE_RATE} Hz")
    if len(wave) > MAX_SOUND_SECONDS * rate:
        raise TeachingError(f"{what} is {len(wave) / rate:.1f} s long; a word is at most {MAX_SOUND_SECONDS:g} s")
    return Sound(wave, int(rate), source="microphone")


def check_word(word: str) -> str:
    """A typed word, stripped; letters, digits, spaces, hyphens and apostrophes, at most 40."""
    word = str(word).strip()
    if not _WORD.match(word):
        raise TeachingError(f"the word {word!r} cannot be used: type letters (at most 40)")
    return word


def environment_of(scenario: Scenario, own: list[Sound] | None, rng: np.random.Generator):
    """The environment sounds and the speech-encoder settings of a teaching session (II-A).

    Parameters
    ----------
    own : list of Sound or None
        The words the person said freely; None or empty to take the
        synthesizer's environment for the scenario's trigger words instead.

    Returns
    -------
    sounds : list of Sound
    settings : dict
        For :func:`imitlang.speech.prototypes.encoder_from_settings`: the
        recorded-speech settings for the person's own voice, the
        synthesizer's otherwise.
    """
    k = scenario.speech.prototypes
    if own:
        if len(own) < k:
            raise TeachingError(f"say at least {k} words (one per speech prototype), or skip")
        return list(own), encoder_settings_of(scenario, own_voice=True)
    source = SynthesizerSource(words=scenario.trigger_words)
    sounds = source.environment_sample(scenario.speech.environment_sounds, scenario.trigger_words, rng)
    return sounds, encoder_settings_of(scenario, own_voice=False)


def encoder_settings_of(scenario: Scenario, own_voice: bool) -> dict:
    """The speech-encoder settings of a teaching session: the recorded-speech ones for the person's own voice.

    They depend on nothing drawn, so a teacher that takes a session up again
    gives the learner the setup it was given before (:func:`environment_of`).
    """
    options = WavDirectorySource.encoder_options if own_voice else SynthesizerSource.encoder_options
    return encoder_settings(SpeechEncoder(k=scenario.speech.prototypes, **dict(options)))


@dataclass
class TaughtDemonstration:
    """One demonstration as the person gave it.

    Attributes
    ----------
    id : str
    hand : array, shape (n_samples, 2)
        What the learner was sent.
    drawn : array, shape (n, 3)
        The capture: x, y, t.
    object_position : array, shape (2,)
    sound : Sound
        What the learner heard.
    said : str
        How it was heard: "microphone", "synthesizer" or "nothing".
    word : str or None
        The word typed with it: names the exported files, scores; never sent to the learner.
    """

    id: str
    hand: np.ndarray
    drawn: np.ndarray
    object_position: np.ndarray
    sound: Sound
    said: str
    word: str | None = None


#: The session's files in its folder, as it is taught (:meth:`TeachingSession.keep_environment`, ...), and the
#: file of the settings it is taught with and of the teacher's counts (written by the teacher: :func:`kept_settings`).
ENVIRONMENT_FILE = "environment.npz"
SETTINGS_FILE = "session.json"
DEMONSTRATIONS_FOLDER = "demos"
_SAID = ("microphone", "synthesizer", "nothing")


@dataclass
class TeachingSession:
    """What a person taught: the environment sounds and the demonstrations, in arrival order.

    ``step`` is the arc length between two hand samples (:func:`drawn_hand`'s);
    ``own_voice`` says whether the environment sounds are the person's words
    (else the synthesizer's).

    As it is taught, the session is kept in a folder, each file written whole
    or not at all (:func:`~imitlang.io.atomic.write_atomically`): ``environment.npz`` once the learner
    has its environment, ``demos/<id>.npz`` once it holds a demonstration.
    These are not the zip of :meth:`archive`: the zip holds what the data set
    needs (the hand, the capture's times at its samples, 16-bit sounds),
    while a session taken up again needs what the person gave (the drawing
    and the sound as they were), so that it writes the same zip in the end.
    """

    step: float
    environment: list[Sound] = field(default_factory=list)
    demonstrations: list[TaughtDemonstration] = field(default_factory=list)
    own_voice: bool = False

    def keep_environment(self, folder: Path) -> None:
        """The environment sounds, to ``folder/environment.npz``: ``wave_000``, ``rate_000``, ..., ``own_voice``."""
        arrays = {"own_voice": np.array(self.own_voice)}
        for i, s in enumerate(self.environment):
            arrays[f"wave_{i:03d}"], arrays[f"rate_{i:03d}"] = s.wave, np.array(s.sample_rate)
        write_atomically(Path(folder) / ENVIRONMENT_FILE, _npz_bytes(arrays))

    def keep_demonstration(self, folder: Path, index: int) -> None:
        """Write demonstration ``index`` to ``folder/demos/<id>.npz``: all of it, its arrival position too."""
        d = self.demonstrations[index]
        arrays = {"index": np.array(index), "id": np.array(d.id), "hand": d.hand, "drawn": d.drawn,
                  "object": d.object_position, "wave": d.sound.wave, "rate": np.array(d.sound.sample_rate),
                  "said": np.array(d.said), "word": np.array(d.word or "")}
        write_atomically(Path(folder) / DEMONSTRATIONS_FOLDER / f"{d.id}.npz", _npz_bytes(arrays))

    @classmethod
    def restore(cls, folder: Path, step: float) -> tuple[TeachingSession, dict[str, str]]:
        """The session kept in ``folder``, from what can be read of it.

        Returns
        -------
        session : TeachingSession
            The environment (none when its file cannot be read) and every
            demonstration whose file can be, in arrival order.
        problems : dict
            ``{file, relative to folder: why it was left out}``.
        """
        folder, session, problems = Path(folder), cls(step), {}
        if (folder / ENVIRONMENT_FILE).exists():
            try:
                session.environment, session.own_voice = _read_environment(folder / ENVIRONMENT_FILE)
            except Exception as exc:  # noqa: BLE001 - whatever the file holds, the session goes on without it
                problems[ENVIRONMENT_FILE] = f"{type(exc).__name__}: {exc}"
        found = []
        for path in sorted((folder / DEMONSTRATIONS_FOLDER).glob("[!.]*.npz")):  # not a temporary file a crash left
            try:
                found.append(_read_demonstration(path))
            except Exception as exc:  # noqa: BLE001
                problems[f"{DEMONSTRATIONS_FOLDER}/{path.name}"] = f"{type(exc).__name__}: {exc}"
        session.demonstrations = [d for _, d in sorted(found, key=lambda pair: pair[0])]
        return session, problems

    def archive(self) -> bytes:
        """The session as a zip: ``session.npz`` for ``imitlang group``, the WAVs for ``--speech-dir``.

        ``session.npz`` holds ``demo_000`` (the hand, shape (n, 2)), ``time_000``
        (the capture's times, resampled to the hand's samples), ``object_000``
        and, where a word was typed, ``label_000`` for every demonstration (a
        label is given for all or none: :mod:`imitlang.io.demonstration_files` reads it so).
        ``speech/<word>/teacher_nohash_<n>.wav`` are the utterances of a typed
        word (one folder per word, speaker "teacher": the Speech Commands
        layout ``--speech-dir`` reads),
        ``unnamed/<id>.wav`` the others, ``environment/<n>.wav`` the sounds
        the prototypes were learned from; ``session.json`` lists it all.
        """
        arrays, listing = {}, []
        labelled = all(d.word for d in self.demonstrations)
        for i, d in enumerate(self.demonstrations):
            arrays[f"demo_{i:03d}"] = d.hand
            arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(d.drawn[:, :2], axis=0), axis=1))])
            arrays[f"time_{i:03d}"] = np.interp(self.step * np.arange(len(d.hand)), arc, d.drawn[:, 2])
            arrays[f"object_{i:03d}"] = d.object_position
            if labelled:
                arrays[f"label_{i:03d}"] = np.array(d.word)
            wav = f"speech/{d.word}/teacher_nohash_{i}.wav" if d.word else f"unnamed/{d.id}.wav"
            listing.append({"id": d.id, "said": d.said, "word": d.word, "wav": wav,
                            "object_position": d.object_position.tolist(), "samples": len(d.hand)})
        out = io.BytesIO()
        with zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as zf:
            npz = io.BytesIO()
            np.savez(npz, **arrays)
            zf.writestr("session.npz", npz.getvalue())
            for entry, d in zip(listing, self.demonstrations):
                zf.writestr(entry["wav"], _wav_bytes(d.sound))
            for i, s in enumerate(self.environment):
                zf.writestr(f"environment/env_{i:03d}.wav", _wav_bytes(s))
            zf.writestr("session.json", json.dumps({"demonstrations": listing,
                                                    "environment_sounds": len(self.environment)}, indent=1))
        return out.getvalue()


def _npz_bytes(arrays: dict) -> bytes:
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    return buffer.getvalue()


def _read_environment(path: Path) -> tuple[list[Sound], bool]:
    with np.load(path, allow_pickle=False) as npz:
        n = sum(1 for name in npz.files if name.startswith("wave_"))
        sounds = [Sound(npz[f"wave_{i:03d}"], int(npz[f"rate_{i:03d}"]), source="environment") for i in range(n)]
        return sounds, bool(npz["own_voice"])


def _read_demonstration(path: Path) -> tuple[int, TaughtDemonstration]:
    """A kept demonstration and its arrival position; ValueError (or the reader's error) for one not whole."""
    with np.load(path, allow_pickle=False) as npz:
        a = {name: npz[name] for name in npz.files}
    hand, drawn, obj = (np.asarray(a[k], dtype=float) for k in ("hand", "drawn", "object"))
    if hand.ndim != 2 or hand.shape[1] != 2 or drawn.ndim != 2 or drawn.shape[1] != 3 or obj.shape != (2,):
        raise ValueError(f"arrays of shapes {hand.shape}, {drawn.shape}, {obj.shape}, not (n, 2), (m, 3), (2,)")
    if not (np.all(np.isfinite(hand)) and np.all(np.isfinite(drawn)) and np.all(np.isfinite(obj))):
        raise ValueError("positions that are not numbers")
    demo_id, said, word = str(a["id"]), str(a["said"]), str(a["word"]) or None
    if f"{demo_id}.npz" != path.name or said not in _SAID:
        raise ValueError(f"it holds demonstration {demo_id!r} said by {said!r}")
    sound = Sound(a["wave"], int(a["rate"]), source=said)
    return int(a["index"]), TaughtDemonstration(demo_id, hand, drawn, obj, sound, said, word)


def kept_settings(folder: Path) -> dict:
    """What ``folder/session.json`` holds: the scenario's name, the variant and the seed a session is taught with.

    Raises
    ------
    OSError, ValueError
        The file is missing, cannot be read, or is not a JSON object.
    """
    try:
        settings = json.loads((Path(folder) / SETTINGS_FILE).read_bytes())
    except RecursionError:
        raise ValueError("nested too deep") from None
    if not isinstance(settings, dict):
        raise ValueError(f"a JSON {type(settings).__name__}, not an object")
    return settings


def _wav_bytes(sound: Sound) -> bytes:
    buffer = io.BytesIO()
    soundfile.write(buffer, sound.wave, sound.sample_rate, format="WAV", subtype="PCM_16")
    return buffer.getvalue()
