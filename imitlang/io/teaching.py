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
* :func:`read_wav` reads what the browser recorded, with a one-line error
  (saying nothing is heard as room noise,
  :func:`imitlang.speech.sound.make_silence`: II-A, silence is a sound);
* :func:`environment_of` is what the learner hears before the first
  demonstration (II-A): the person's own words, or the synthesizer's
  environment when they skip that;
* :class:`TeachingSession` keeps what was taught and writes it out as a
  data set that ``imitlang group`` and ``--speech-dir`` read.

References
----------
Cederborg, T. and Oudeyer, P.-Y. (2010). Incremental learning of multiple
tasks from unlabeled demonstrations with context as language. Section III-A
(a person moves the hand with the mouse and speaks into a microphone).
"""

from __future__ import annotations

import io
import json
import re
import zipfile
from dataclasses import dataclass, field

import numpy as np
import soundfile

from imitlang.speech.prototypes import SpeechEncoder, encoder_settings
from imitlang.speech.sound import Sound
from imitlang.speech.sources import SynthesizerSource, WavDirectorySource
from imitlang.world.hand_paths import sample_region
from imitlang.world.scenario import Region, Scenario

from .demonstration_files import resample_path
from .protocol import MAX_SAMPLE_RATE, MAX_SOUND_SECONDS

__all__ = ["TeachingError", "table_of", "random_object", "random_hand_start", "drawn_hand", "read_wav",
           "check_word", "environment_of", "TaughtDemonstration", "TeachingSession"]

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
        raise TeachingError(f"the drawing is {length:.2f} long, too short for a demonstration "
                            f"(at least {MIN_DRAWN_STEPS * step:.2f})")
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
        return list(own), encoder_settings(SpeechEncoder(k=k, **dict(WavDirectorySource.encoder_options)))
    source = SynthesizerSource(words=scenario.trigger_words)
    sounds = source.environment_sample(scenario.speech.environment_sounds, scenario.trigger_words, rng)
    return sounds, encoder_settings(SpeechEncoder(k=k, **dict(source.encoder_options)))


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


@dataclass
class TeachingSession:
    """What a person taught: the environment sounds and the demonstrations, in arrival order.

    ``step`` is the arc length between two hand samples (:func:`drawn_hand`'s).
    """

    step: float
    environment: list[Sound] = field(default_factory=list)
    demonstrations: list[TaughtDemonstration] = field(default_factory=list)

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


def _wav_bytes(sound: Sound) -> bytes:
    buffer = io.BytesIO()
    soundfile.write(buffer, sound.wave, sound.sample_rate, format="WAV", subtype="PCM_16")
    return buffer.getvalue()
