"""Speech sources: where the interactant's sounds come from.

Every source has the same interface:

* ``words() -> list[str]``: the words it can say;
* ``utterance(word, rng) -> Sound``: a new utterance of a word;
* ``environment_sample(n, words, rng) -> list[Sound]``: the n sounds the
  learner hears around it before learning (paper II-A: 50);
* ``other_words(trigger_words)`` / ``random_other_word(trigger_words, rng)`` /
  ``random_other_words(trigger_words, n, rng)``: words "different from the
  trigger words" (paper III-A, tasks d and e), the last without repeats
  until every other word has been used;
* ``description() -> dict``: JSON-able account of where the sounds come from.

Environment composition (see :meth:`SpeechSource.environment_sample`): the
environment is what the interactant says around the robot, so it is made of
the trigger words above all (about 82 %, evenly spread over them), some
other words (about 12 %, each a different random word where possible) and
some silences (room noise only, about 6 %): for n = 50, 41 trigger-word
utterances (14/14/13), 6 other words and 3 silences.

:class:`WavDirectorySource` never hands out one recording twice (environment
and utterances alike), so the environment and the later utterances are
disjoint; :class:`SynthesizerSource` makes every utterance anew with a random
voice, rate, pitch, gain, room noise and reverberation (the dry voice read from
the cache of sounds, :mod:`imitlang.speech.synth_cache`, when it was made before).
"""

import csv
import json
import re
from pathlib import Path

import numpy as np
import scipy.fft
import soundfile

from . import espeak
from .espeak import synthesize
from .sound import Sound, make_silence, room_noise
from .synth_cache import make_cache

__all__ = ["Sound", "SpeechSource", "WavDirectorySource", "SynthesizerSource", "make_source",
           "ORDINARY_WORDS", "TRIGGER_FRACTION", "SILENCE_FRACTION"]

TRIGGER_FRACTION = 0.82
"""Share of the environment sample made of trigger-word utterances."""

SILENCE_FRACTION = 0.06
"""Share of the environment sample made of silences (room noise only)."""

ORDINARY_WORDS = (
    "table", "apple", "green", "music", "window", "yellow", "garden", "water",
    "bread", "chair", "river", "paper", "orange", "pencil", "summer", "doctor",
    "basket", "monkey", "silver", "kitchen", "butter", "rabbit", "candle",
    "mountain", "happy", "blanket", "tiger", "cookie", "letter", "bottle",
)
"""The synthesizer's built-in ordinary English words (30), used for "a random
word different from the trigger words"."""


def _environment_counts(n, n_trigger_words, n_other_available):
    """(n_trigger, n_other, n_silence) for an environment sample of n sounds."""
    n_silence = int(round(SILENCE_FRACTION * n))
    n_trigger = int(round(TRIGGER_FRACTION * n)) if n_other_available else n - n_silence
    if n_trigger_words == 0:
        n_trigger = 0
    n_trigger = min(n_trigger, n - n_silence)
    n_other = n - n_silence - n_trigger
    if n_other_available == 0 and n_other:
        n_silence += n_other
        n_other = 0
    return n_trigger, n_other, n_silence


class SpeechSource:
    """Base class: the shared environment sampling and word helpers.

    Subclasses implement ``words()``, ``utterance(word, rng)``,
    ``description()``, ``_silence(rng)`` and ``_environment_utterance(word, rng)``.
    """

    encoder_options = {}
    """SpeechEncoder settings measured best for this kind of source (see docs/speech.md)."""

    def words(self):
        """Words this source can say, sorted. Returns list of str."""
        raise NotImplementedError

    def utterance(self, word, rng):
        """A new utterance of ``word``. Returns Sound."""
        raise NotImplementedError

    def description(self):
        """JSON-able dict: where the sounds come from."""
        raise NotImplementedError

    def _environment_utterance(self, word, rng):
        return self.utterance(word, rng)

    def _silence(self, rng):
        raise NotImplementedError

    def _check_word(self, word):
        if not isinstance(word, str) or word not in set(self.words()):
            raise KeyError(f"unknown word {word!r}; words present: {self.words()}")

    def other_words(self, trigger_words):
        """Words of this source that are not trigger words.

        Parameters
        ----------
        trigger_words : sequence of str

        Returns
        -------
        words : list of str
        """
        triggers = set(trigger_words)
        return [w for w in self.words() if w not in triggers]

    def _other_words_or_raise(self, trigger_words):
        """:meth:`other_words`, refused (ValueError naming the words present) when there are none."""
        others = self.other_words(trigger_words)
        if not others:
            raise ValueError(f"no word other than the trigger words {list(trigger_words)} "
                             f"in this source (words present: {self.words()})")
        return others

    def random_other_word(self, trigger_words, rng):
        """A random word different from the trigger words.

        Raises
        ------
        ValueError
            If every word of the source is a trigger word.
        """
        others = self._other_words_or_raise(trigger_words)
        return others[int(rng.integers(len(others)))]

    def random_other_words(self, trigger_words, n, rng):
        """``n`` random words different from the trigger words, none repeated before all are used.

        Successive random permutations of :meth:`other_words`. With few other
        words, independent draws would now and then give one task the same
        "random" word in every demonstration, which then is its trigger word
        as far as anyone can tell.

        Returns
        -------
        words : list of n str

        Raises
        ------
        ValueError
            If every word of the source is a trigger word (and n > 0).
        """
        n = int(n)
        if n <= 0:
            return []
        others = self._other_words_or_raise(trigger_words)
        pool = np.concatenate([rng.permutation(len(others)) for _ in range(int(np.ceil(n / len(others))))])
        return [others[i] for i in pool[:n]]

    def environment_sample(self, n, words, rng):
        """The n sounds the learner samples from its environment before learning.

        Composition: ``round(0.82 n)`` utterances of the trigger words
        ``words`` (as even as possible over them, in random order), ``round(0.06 n)``
        silences (room noise only, ``word=None``), and the rest other words
        of the source (distinct random words where there are enough). For
        n = 50 and three trigger words: 14 + 14 + 13 trigger utterances, 6
        other words, 3 silences. If the source has no other word, their share
        becomes silence. A directory source draws these from recordings
        that are then never given out again (disjoint from later utterances;
        with a speaker hold-out, from the prototype speakers only).

        Parameters
        ----------
        n : int, >= 1
        words : sequence of str
            The trigger words, the words the interactant uses most.
        rng : numpy.random.Generator

        Returns
        -------
        sounds : list of n Sound, shuffled.
        """
        n = int(n)
        if n < 1:
            raise ValueError(f"environment sample size must be >= 1, got {n}")
        words = list(words)
        for w in words:
            self._check_word(w)
        others = self.other_words(words)
        n_trigger, n_other, n_silence = _environment_counts(n, len(words), len(others))
        plan = []
        if words:
            start = int(rng.integers(len(words)))
            plan += [words[(start + i) % len(words)] for i in range(n_trigger)]
        plan += self.random_other_words(words, n_other, rng)
        plan += [None] * n_silence
        order = rng.permutation(len(plan))
        return [self._silence(rng) if plan[i] is None
                else self._environment_utterance(plan[i], rng) for i in order]


_FSDD_NAME = re.compile(r"^(?P<word>[^_]+)_(?P<speaker>.+)_(?P<take>[^_]+)$")
_COMMANDS_NAME = re.compile(r"^(?P<speaker>[^_]+)_nohash_(?P<take>.+)$")


def _entries_by_name(directory):
    """(file, word, speaker) of every recording whose place names its word.

    ``{word}_{speaker}_{take}.wav`` (the Free Spoken Digit Dataset), anywhere
    below ``directory``; or, when there is none, one folder per word
    (``DIR/{word}/*.wav``, the Speech Commands layout), the speaker taken from
    a ``{speaker}_nohash_{n}.wav`` name and unknown (None) otherwise.
    """
    files = sorted(Path(directory).rglob("*.wav"))
    named = [(f, m["word"], m["speaker"]) for f in files
             if (m := _FSDD_NAME.match(f.stem)) and not _COMMANDS_NAME.match(f.stem)]
    if named:
        return named
    folders = []
    for f in files:
        if f.parent != Path(directory) and f.parent.parent == Path(directory):
            m = _COMMANDS_NAME.match(f.stem)
            folders.append((f, f.parent.name, m["speaker"] if m else None))
    return folders


def _check_readable(entries):
    """Every recording's header can be read (a bad file is found before any experiment starts).

    Raises
    ------
    ValueError
        Naming the first file that cannot be read and why.
    """
    for f, _, _ in entries:
        try:
            info = soundfile.info(str(f))
        except Exception as exc:  # noqa: BLE001 - soundfile raises several kinds
            raise ValueError(f"cannot read the recording {str(f)!r}: {str(exc).splitlines()[0]}") from None
        if info.frames == 0:
            raise ValueError(f"the recording {str(f)!r} holds no samples")


def _read_mapping(path, directory):
    """Read a mapping file: {relative file path: (word, speaker)}."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"mapping file {str(path)!r} does not exist")
    rows = []
    if path.suffix.lower() == ".json":
        data = json.loads(path.read_text())
        if isinstance(data, dict):
            data = [dict(file=k, **v) for k, v in data.items()]
        rows = data
    elif path.suffix.lower() == ".csv":
        with open(path, newline="") as f:
            rows = list(csv.DictReader(f))
    else:
        raise ValueError(f"mapping file {str(path)!r} must be .json or .csv")
    mapping = {}
    for row in rows:
        if "file" not in row or not row.get("word"):
            raise ValueError(f"mapping file {str(path)!r}: every entry needs 'file' and 'word', got {row}")
        mapping[str(row["file"])] = (str(row["word"]), row.get("speaker") or None)
    for f in mapping:
        if not (directory / f).is_file():
            raise FileNotFoundError(f"mapping file {str(path)!r} names {f!r}, "
                                    f"which is not in {str(directory)!r}")
    return mapping


class WavDirectorySource(SpeechSource):
    """Recorded speech from a directory of WAV files.

    Files named ``{word}_{speaker}_{take}.wav`` (the Free Spoken Digit
    Dataset layout), or one folder per word (``DIR/{word}/*.wav``, the Speech
    Commands layout, the speaker taken from ``{speaker}_nohash_{n}.wav`` names
    and unknown otherwise), are understood without configuration. Any sample
    rate and sample format ``soundfile`` reads, mono or several channels
    (averaged), are taken. Other layouts need a mapping file, JSON or CSV,
    naming each file (relative to ``path``) with its word and speaker::

        {"a/rec01.wav": {"word": "flower", "speaker": "ann"}, ...}
        [{"file": "a/rec01.wav", "word": "flower", "speaker": "ann"}, ...]

        file,word,speaker
        a/rec01.wav,flower,ann

    Every recording is handed out at most once (environment sample and
    utterances alike): "never using the same speech wave" (paper III-A).

    Parameters
    ----------
    path : str or Path
        The directory (searched recursively for ``*.wav`` when there is no
        mapping file).
    mapping_file : str or Path, optional
        JSON or CSV mapping, see above.
    prototype_speakers : sequence of str, optional
        Speaker hold-out: the environment sample comes only from these
        speakers and utterances only from the others (or from
        ``utterance_speakers`` if given).
    speakers : sequence of str, optional
        Use only these speakers' recordings, as if the directory held nothing
        else (environment, demonstrations and scenes alike).
    check : bool
        Read every file's header now, so that an unreadable one is refused
        before an experiment starts.
    utterance_speakers : sequence of str, optional
        Speakers that utterances come from (default: all, or all but
        ``prototype_speakers``).

    Raises
    ------
    FileNotFoundError
        If the directory is missing or holds no usable WAV file.
    ValueError
        For a speaker not present in the directory.
    """

    encoder_options = {"n_mfcc": 8, "n_mels": 24, "normalise": "environment", "cluster_features": "power",
                       "cluster_power": 0.1, "energy_weight": 0.5, "plp_order": 5}
    """Recorded speech: 8 MFCCs over 24 mel bands standardised over the environment
    (per-utterance CMVN erases the vowel colour that tells short words of different
    speakers apart), the environment clustered on power-law cepstra (exponent 0.1),
    the relative energy contour and 5-pole PLP cepstra of noise-subtracted bands
    (:class:`~imitlang.speech.prototypes.SpeechEncoder`; measured in docs/speech.md)."""

    def __init__(self, path, mapping_file=None, prototype_speakers=None, utterance_speakers=None, speakers=None,
                 check=True):
        self.path = Path(path)
        if not self.path.is_dir():
            raise FileNotFoundError(f"--speech-dir {str(self.path)!r}: no such folder")
        self.mapping_file = None if mapping_file is None else str(mapping_file)
        if mapping_file is not None:
            mapping = _read_mapping(mapping_file, self.path)
            entries = [(self.path / f, w, s) for f, (w, s) in sorted(mapping.items())]
        else:
            entries = _entries_by_name(self.path)
        if not entries:
            raise FileNotFoundError(
                f"no WAV file named {{word}}_{{speaker}}_{{take}}.wav, nor folders of one word each "
                f"(DIR/{{word}}/*.wav), in {str(self.path)!r} (give a mapping_file for another layout)")
        present = sorted({s for _, _, s in entries if s is not None})
        if speakers is not None:
            unknown = [s for s in speakers if s not in present]
            if unknown:
                raise ValueError(f"unknown speakers {unknown}; speakers present: {present}")
            entries = [e for e in entries if e[2] in set(speakers)]
        if check:
            _check_readable(entries)
        self.speakers_kept = None if speakers is None else list(speakers)
        self._entries = entries
        self._used = set()
        speakers = sorted({s for _, _, s in entries if s is not None})
        for group in (prototype_speakers, utterance_speakers):
            for s in group or ():
                if s not in speakers:
                    raise ValueError(f"unknown speaker {s!r}; speakers present: {speakers}")
        self.prototype_speakers = None if prototype_speakers is None else list(prototype_speakers)
        if utterance_speakers is not None:
            self.utterance_speakers = list(utterance_speakers)
        elif prototype_speakers is not None:
            self.utterance_speakers = [s for s in speakers if s not in set(prototype_speakers)]
        else:
            self.utterance_speakers = None
        self._speakers = speakers
        self._sample_rate = None

    def words(self):
        return sorted({w for _, w, _ in self._entries})

    def speakers(self):
        """Speakers present in the directory, sorted."""
        return list(self._speakers)

    @property
    def n_used(self):
        """Number of recordings handed out so far."""
        return len(self._used)

    def _draw(self, word, rng, speakers):
        self._check_word(word)
        allowed = None if speakers is None else set(speakers)
        free = [i for i, (_, w, s) in enumerate(self._entries)
                if w == word and i not in self._used and (allowed is None or s in allowed)]
        if not free:
            who = "any speaker" if speakers is None else f"speakers {sorted(allowed)}"
            raise RuntimeError(f"no unused recording of word {word!r} from {who} is left in "
                               f"{str(self.path)!r}: each recording is heard at most once per "
                               f"experiment ({len(self._used)} used so far)")
        i = free[int(rng.integers(len(free)))]
        self._used.add(i)
        return self._load(i)

    def _load(self, i):
        f, word, speaker = self._entries[i]
        wave, sr = soundfile.read(str(f), dtype="float32", always_2d=True)
        self._sample_rate = sr
        return Sound(wave.mean(axis=1), sr, word, speaker, str(f))

    def utterance(self, word, rng):
        """A recording of ``word`` not handed out before (from the utterance speakers).

        Raises
        ------
        KeyError
            For a word not in the directory (the message lists the words present).
        RuntimeError
            When every recording of the word has been used.
        """
        return self._draw(word, rng, self.utterance_speakers)

    def _environment_utterance(self, word, rng):
        return self._draw(word, rng, self.prototype_speakers)

    def _silence(self, rng):
        if self._sample_rate is None:
            self._sample_rate = soundfile.info(str(self._entries[0][0])).samplerate
        return make_silence(rng, self._sample_rate)

    def description(self):
        return {
            "kind": "directory",
            "path": str(self.path.resolve()),
            "mapping_file": self.mapping_file,
            "n_recordings": len(self._entries),
            "words": self.words(),
            "speakers": self.speakers(),
            "speakers_kept": self.speakers_kept,
            "prototype_speakers": self.prototype_speakers,
            "utterance_speakers": self.utterance_speakers,
            "environment": {"trigger_fraction": TRIGGER_FRACTION,
                            "silence_fraction": SILENCE_FRACTION},
        }


DEFAULT_VOICES = ("en+m1", "en+m2", "en+m3", "en+m4", "en+m5", "en+f1", "en+f2", "en+f3",
                  "en+f4", "en-us+m3", "en-us+f2", "en-us+m1", "en-gb-x-rp+m2")


class SynthesizerSource(SpeechSource):
    """Synthesized speech: espeak-ng, varied so no two utterances are alike.

    Each utterance draws a voice from ``voices``, a speaking rate, a base
    pitch and pitch range, a gain, leading/trailing pauses, a room-noise
    level, and a short reverberation tail; the wave is 22,050 Hz.

    Parameters
    ----------
    words : sequence of str, optional
        Extra words it should know besides :data:`ORDINARY_WORDS` (e.g. the
        trigger words; any text can be spoken, ``words()`` lists these).
    voices : sequence of str
        espeak-ng voice names (language + variant).
    rate_range : (int, int)
        Words per minute.
    pitch_range : (int, int)
        espeak-ng base pitch (0-100).
    intonation_range : (int, int)
        espeak-ng pitch range (0-100).
    gain_db_range : (float, float)
        Gain applied to the synthesized voice.
    noise_dbfs_range : (float, float)
        Room-noise RMS level.
    pause_range : (float, float)
        Seconds of room noise before and after the word.
    reverb_range : (float, float)
        Wet level of the reverberation (0 = dry).
    other_words : sequence of str
        The "ordinary" words (default :data:`ORDINARY_WORDS`).
    cache : bool, str, Path or SoundCache
        Where the synthesized voices are kept (:mod:`imitlang.speech.synth_cache`):
        True (the default) the user's cache folder, False none (every voice
        made anew), or a folder or a cache. The sounds are the same either way.
    """

    encoder_options = {"energy_weight": 0.5}
    """Synthesized speech: the encoder's defaults (per-utterance CMVN) plus the relative
    energy contour (measured in docs/speech.md)."""

    def __init__(self, words=(), voices=DEFAULT_VOICES, rate_range=(130, 200),
                 pitch_range=(30, 70), intonation_range=(30, 70), gain_db_range=(-6.0, 0.0),
                 noise_dbfs_range=(-60.0, -48.0), pause_range=(0.05, 0.25),
                 reverb_range=(0.0, 0.25), other_words=ORDINARY_WORDS, cache=True):
        self.extra_words = [str(w) for w in words]
        for w in self.extra_words:
            if not w.strip():
                raise ValueError("words must be non-empty strings")
        self.voices = list(voices)
        if not self.voices:
            raise ValueError("SynthesizerSource needs at least one voice")
        self.rate_range = tuple(rate_range)
        self.pitch_range = tuple(pitch_range)
        self.intonation_range = tuple(intonation_range)
        self.gain_db_range = tuple(gain_db_range)
        self.noise_dbfs_range = tuple(noise_dbfs_range)
        self.pause_range = tuple(pause_range)
        self.reverb_range = tuple(reverb_range)
        self.ordinary_words = list(other_words)
        self.sample_rate = 22050
        self.n_utterances = 0
        self.cache = make_cache(cache)

    def words(self):
        return sorted(set(self.extra_words) | set(self.ordinary_words))

    def _check_word(self, word):
        if not isinstance(word, str) or not word.strip():
            raise KeyError(f"unknown word {word!r}: a word must be a non-empty string; "
                           f"words present: {self.words()}")

    def other_words(self, trigger_words):
        triggers = set(trigger_words)
        return [w for w in self.ordinary_words if w not in triggers]

    def utterance(self, word, rng):
        """Synthesize a new, randomly varied utterance of ``word`` (any text).

        Returns
        -------
        sound : Sound
            22,050 Hz, ``speaker`` = the espeak-ng voice, ``settings`` = the
            drawn voice, rate, pitch, gain, noise, pauses and reverb.
        """
        self._check_word(word)
        voice = self.voices[int(rng.integers(len(self.voices)))]
        settings = {
            "voice": voice,
            "rate": int(rng.integers(self.rate_range[0], self.rate_range[1] + 1)),
            "pitch": int(rng.integers(self.pitch_range[0], self.pitch_range[1] + 1)),
            "intonation": int(rng.integers(self.intonation_range[0], self.intonation_range[1] + 1)),
            "gain_db": round(float(rng.uniform(*self.gain_db_range)), 3),
            "noise_dbfs": round(float(rng.uniform(*self.noise_dbfs_range)), 3),
            "pause_before_s": round(float(rng.uniform(*self.pause_range)), 4),
            "pause_after_s": round(float(rng.uniform(*self.pause_range)), 4),
            "reverb": round(float(rng.uniform(*self.reverb_range)), 4),
        }
        speak = synthesize if self.cache is None else self.cache.synthesize
        dry, sr = speak(word, voice, settings["rate"], settings["pitch"], settings["intonation"])
        self.sample_rate = sr
        dry = dry * 10.0 ** (settings["gain_db"] / 20.0)
        if settings["reverb"] > 0:
            n_ir = int(0.15 * sr)
            t = np.arange(n_ir) / sr
            ir = rng.standard_normal(n_ir) * np.exp(-t / 0.04)
            ir *= settings["reverb"] / np.sqrt(np.sum(ir ** 2))
            ir[0] += 1.0

            dry = convolve(dry, ir)[: dry.size + n_ir // 2]
        pre = int(settings["pause_before_s"] * sr)
        post = int(settings["pause_after_s"] * sr)
        wave = np.concatenate([np.zeros(pre), dry, np.zeros(post)])
        wave = wave + room_noise(wave.size, settings["noise_dbfs"], rng)
        peak = np.max(np.abs(wave)) if wave.size else 0.0
        if peak > 0.99:
            wave = wave * (0.99 / peak)
        self.n_utterances += 1
        return Sound(wave.astype(np.float32), sr, word, voice,
                     f"synthesizer:espeak-ng#{self.n_utterances}", settings)

    def _silence(self, rng):
        return make_silence(rng, self.sample_rate, level_range_dbfs=self.noise_dbfs_range)

    def description(self):
        return {
            "kind": "synthesizer",
            "engine": "espeak-ng (espeakng-loader wheel, ctypes)",
            "deterministic": espeak.DETERMINISTIC,
            "sample_rate": self.sample_rate,
            "voices": list(self.voices),
            "rate_wpm_range": list(self.rate_range),
            "pitch_range": list(self.pitch_range),
            "intonation_range": list(self.intonation_range),
            "gain_db_range": list(self.gain_db_range),
            "noise_dbfs_range": list(self.noise_dbfs_range),
            "pause_s_range": list(self.pause_range),
            "reverb_range": list(self.reverb_range),
            "words": self.words(),
            "ordinary_words": list(self.ordinary_words),
            "environment": {"trigger_fraction": TRIGGER_FRACTION,
                            "silence_fraction": SILENCE_FRACTION},
        }


def make_source(kind, **options):
    """Build a speech source.

    Parameters
    ----------
    kind : {"synthesizer", "directory"}
    **options
        Keyword arguments of :class:`SynthesizerSource` or
        :class:`WavDirectorySource` (``path`` is required for "directory").

    Returns
    -------
    source : SynthesizerSource or WavDirectorySource
    """
    if kind == "synthesizer":
        return SynthesizerSource(**options)
    if kind == "directory":
        if "path" not in options:
            raise ValueError("a 'directory' speech source needs a 'path' option")
        return WavDirectorySource(**options)
    raise ValueError(f"unknown speech source kind {kind!r}; expected 'synthesizer' or 'directory'")


def convolve(a, b):
    """The full linear convolution of two 1-D signals by FFT.

    As ``scipy.signal.fftconvolve(a, b)`` computes it (the same FFT lengths
    and operations, value for value), without importing ``scipy.signal``,
    slow to import (``docs/benchmarks.md``).

    Parameters
    ----------
    a : array, shape (n,)
    b : array, shape (m,)

    Returns
    -------
    c : array, shape (n + m - 1,)
    """
    if a.size == 0 or b.size == 0:
        return np.array([])
    if a.shape[0] == 1 or b.shape[0] == 1:
        return a * b
    n = a.shape[0] + b.shape[0] - 1
    n_fft = scipy.fft.next_fast_len(n, True)
    spectrum_a = scipy.fft.rfftn(a, [n_fft], axes=[0])
    spectrum_b = scipy.fft.rfftn(b, [n_fft], axes=[0])
    return scipy.fft.irfftn(spectrum_a * spectrum_b, [n_fft], axes=[0])[:n]
