"""espeak-ng through the ``espeakng-loader`` wheel, via ctypes.

No system package and no network: the wheel carries ``libespeak-ng.so`` and
its data. The library is initialised once per process with synchronous
output; a synth callback collects the 16-bit samples (22,050 Hz). espeak-ng
is not thread-safe, so every call goes through one lock.

Determinism. espeak-ng keeps synthesis state from one call to the next in
function-static variables that no API call resets: the pitch-flutter phase
(``Flutter_ix`` in ``wavegen.c``, advanced every 64 samples and never reset),
the voice-roughness cycle counter and the automatic gain: the same word
synthesized twice in one process gives waves of different lengths, and
neither ``espeak_ng_SetRandSeed`` nor ``espeak_Terminate`` +
``espeak_Initialize`` resets them. The output is therefore a function of
everything synthesized before in the process.

So the process initialises espeak-ng once and never synthesizes itself:
each call forks a child (POSIX), which synthesizes from that same initial
state, sends the samples through a pipe and exits. Every call with the same
text and settings then gives the same samples, bit for bit, in any process
and whatever came before, at the cost of a fork per call.
Where ``os.fork`` is unavailable (Windows) synthesis runs in-process and is
not bit-reproducible (:data:`DETERMINISTIC` is then False).

Many at once. Since every child starts from the same state, several can run
side by side: :func:`synthesize_many` keeps up to one child per core at work
and gives, in order, what :func:`synthesize` would give for each request.
:func:`engine_info` names what the samples depend on besides the request
(the espeak-ng and wheel versions, the sample rate), for the cache of
:mod:`imitlang.speech.synth_cache`.
"""

import ctypes
import os
import selectors
import struct
import threading
from importlib import metadata
from typing import NamedTuple

import espeakng_loader
import numpy as np

AUDIO_OUTPUT_SYNCHRONOUS = 2
_INITIALIZE_DONT_EXIT = 0x8000
_POS_CHARACTER = 1
_CHARS_UTF8 = 1
PARAM_RATE = 1
PARAM_VOLUME = 2
PARAM_PITCH = 3
PARAM_RANGE = 4

_CALLBACK = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.POINTER(ctypes.c_short), ctypes.c_int,
                             ctypes.c_void_p)

_lock = threading.Lock()
_state = {}

DETERMINISTIC = hasattr(os, "fork")
_LIBC = ctypes.CDLL(None) if DETERMINISTIC else None
"""True where every synthesis runs in a forked child (bit-reproducible output)."""

_UNKNOWN_VOICE = 1
_SYNTH_FAILED = 2
_HEADER = struct.Struct("<ii")  # status, espeak error code


class Request(NamedTuple):
    """One utterance to synthesize: the arguments of :func:`synthesize`.

    Attributes
    ----------
    text : str
    voice : str
    rate : int
    pitch : int
    pitch_range : int
    """

    text: str
    voice: str = "en+m3"
    rate: int = 160
    pitch: int = 50
    pitch_range: int = 50


def _engine():
    """Load and initialise espeak-ng once; return (lib, sample_rate). Call under _lock."""
    if "lib" in _state:
        return _state["lib"], _state["sample_rate"]
    lib = ctypes.CDLL(espeakng_loader.get_library_path())
    lib.espeak_Initialize.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.c_char_p, ctypes.c_int]
    lib.espeak_Initialize.restype = ctypes.c_int
    lib.espeak_SetVoiceByName.argtypes = [ctypes.c_char_p]
    lib.espeak_SetVoiceByName.restype = ctypes.c_int
    lib.espeak_SetParameter.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.c_int]
    lib.espeak_SetParameter.restype = ctypes.c_int
    lib.espeak_Synth.argtypes = [ctypes.c_char_p, ctypes.c_size_t, ctypes.c_uint, ctypes.c_int,
                                 ctypes.c_uint, ctypes.c_uint, ctypes.c_void_p, ctypes.c_void_p]
    lib.espeak_Synth.restype = ctypes.c_int
    lib.espeak_Synchronize.restype = ctypes.c_int
    sample_rate = lib.espeak_Initialize(AUDIO_OUTPUT_SYNCHRONOUS, 0,
                                        espeakng_loader.get_data_path().encode(),
                                        _INITIALIZE_DONT_EXIT)
    if sample_rate <= 0:
        raise RuntimeError(f"espeak_Initialize failed (returned {sample_rate})")
    chunks = []

    def collect(samples, n, _events):
        if n > 0 and samples:
            chunks.append(np.ctypeslib.as_array(samples, shape=(n,)).copy())
        return 0

    callback = _CALLBACK(collect)
    lib.espeak_SetSynthCallback(callback)
    _state.update(lib=lib, sample_rate=sample_rate, chunks=chunks, callback=callback)
    return lib, sample_rate


def synthesize(text, voice="en+m3", rate=160, pitch=50, pitch_range=50):
    """Speak a text with espeak-ng.

    Parameters
    ----------
    text : str
    voice : str
        espeak-ng voice name with optional variant, e.g. "en+m3", "en-us+f2".
    rate : int
        Words per minute (80-450).
    pitch : int
        Base pitch, 0-100.
    pitch_range : int
        Pitch range (intonation), 0-100.

    Returns
    -------
    wave : array, shape (n_samples,), float32
        Full scale +-1.0.
    sample_rate : int
        22050.

    Raises
    ------
    ValueError
        For an unknown voice or an empty text.
    RuntimeError
        If espeak-ng fails.
    """
    args = _arguments(Request(text, voice, rate, pitch, pitch_range))
    with _lock:
        lib, sample_rate = _engine()
        if DETERMINISTIC:
            outcome = _synth_forked(lib, *args)
        else:  # pragma: no cover - non-POSIX
            outcome = _synth_here(lib, *args)
    return _wave(outcome, voice, sample_rate)


def synthesize_many(requests, processes=None):
    """Speak several texts, up to ``processes`` at once: what :func:`synthesize` gives for each, in order.

    Each request is synthesized in a child forked from the state right after
    initialisation, as :func:`synthesize` does, so the samples are the same,
    bit for bit, whatever the number of processes and the order they finish in.
    Where ``os.fork`` is unavailable they are made one after the other.

    Parameters
    ----------
    requests : sequence of Request or of tuples (text, voice, rate, pitch, pitch_range)
    processes : int, optional
        Children at work at once (default ``os.cpu_count()``).

    Returns
    -------
    results : list of (wave, sample_rate)
        As :func:`synthesize` returns them, one per request.

    Raises
    ------
    ValueError
        For an empty text (before anything is synthesized) or an unknown voice.
    RuntimeError
        If espeak-ng fails.
    """
    requests = [Request(*r) for r in requests]
    jobs = [_arguments(r) for r in requests]
    if not jobs:
        return []
    processes = max(1, int(processes or os.cpu_count() or 1))
    with _lock:
        lib, sample_rate = _engine()
        if DETERMINISTIC:
            outcomes = _synth_forked_many(lib, jobs, processes)
        else:  # pragma: no cover - non-POSIX
            outcomes = [_synth_here(lib, *args) for args in jobs]
    return [_wave(outcome, r.voice, sample_rate) for outcome, r in zip(outcomes, requests)]


def engine_info():
    """What the samples depend on besides the request, JSON-able (a key of the cache of sounds).

    Returns
    -------
    info : dict
        ``engine`` ("espeak-ng"), ``version`` (espeak-ng's own, ``espeak_Info``),
        ``loader`` (the ``espeakng-loader`` wheel's version, which fixes the library
        and its data), ``sample_rate`` (Hz) and ``deterministic`` (:data:`DETERMINISTIC`).
    """
    with _lock:
        lib, sample_rate = _engine()
        if "info" not in _state:
            lib.espeak_Info.argtypes = [ctypes.c_void_p]
            lib.espeak_Info.restype = ctypes.c_char_p
            version = lib.espeak_Info(None)
            try:
                loader = metadata.version("espeakng-loader")
            except metadata.PackageNotFoundError:  # pragma: no cover - run from a source tree
                loader = getattr(espeakng_loader, "__version__", "unknown")
            _state["info"] = {"engine": "espeak-ng", "version": (version or b"").decode(errors="replace"),
                              "loader": loader, "sample_rate": int(sample_rate), "deterministic": DETERMINISTIC}
    return dict(_state["info"])


def _arguments(request):
    """The C arguments of a request, checked: (text, voice, rate, pitch, pitch_range)."""
    text = request.text
    if not isinstance(text, str) or not text.strip():
        raise ValueError("cannot synthesize an empty text")
    return (text.encode("utf-8") + b"\0", str(request.voice).encode(), int(request.rate), int(request.pitch),
            int(request.pitch_range))


def _wave(outcome, voice, sample_rate):
    """(wave, sample_rate) of a synthesis outcome (status, espeak error, int16 samples), or its error raised."""
    status, err, samples = outcome
    if status == _UNKNOWN_VOICE:
        raise ValueError(f"espeak-ng does not know the voice {voice!r}")
    if status != 0:
        raise RuntimeError(f"espeak_Synth failed with error {err}")
    return samples.astype(np.float32) / 32768.0, sample_rate


def _synth_here(lib, data, voice, rate, pitch, pitch_range):
    """Synthesize in this process: (status, espeak error, int16 samples). Call under _lock."""
    if lib.espeak_SetVoiceByName(voice) != 0:
        return _UNKNOWN_VOICE, 0, np.zeros(0, dtype=np.int16)
    lib.espeak_SetParameter(PARAM_RATE, rate, 0)
    lib.espeak_SetParameter(PARAM_PITCH, pitch, 0)
    lib.espeak_SetParameter(PARAM_RANGE, pitch_range, 0)
    chunks = _state["chunks"]
    chunks.clear()
    err = lib.espeak_Synth(data, len(data), 0, _POS_CHARACTER, 0, _CHARS_UTF8, None, None)
    lib.espeak_Synchronize()
    samples = np.concatenate(chunks).astype(np.int16) if chunks else np.zeros(0, dtype=np.int16)
    chunks.clear()
    return (_SYNTH_FAILED if err != 0 else 0), int(err), samples


def _synth_forked(lib, *args):
    """Synthesize in a forked child, from the state right after initialisation."""
    r, pid = _fork_child(lib, args)
    parts = []
    try:
        while True:
            block = os.read(r, 1 << 16)
            if not block:
                break
            parts.append(block)
    finally:
        os.close(r)
        _, wait_status = os.waitpid(pid, 0)
    return _outcome(b"".join(parts), wait_status)


def _synth_forked_many(lib, jobs, processes):
    """Synthesize each job in a forked child, up to ``processes`` children at once; outcomes in the jobs' order."""
    outcomes = [None] * len(jobs)
    waiting = list(range(len(jobs)))[::-1]
    running = {}  # read end of the pipe -> (job index, pid, blocks read)
    with selectors.DefaultSelector() as selector:
        try:
            while waiting or running:
                while waiting and len(running) < processes:
                    i = waiting.pop()
                    r, pid = _fork_child(lib, jobs[i])
                    running[r] = (i, pid, [])
                    selector.register(r, selectors.EVENT_READ)
                for key, _ in selector.select():
                    block = os.read(key.fd, 1 << 16)
                    if block:
                        running[key.fd][2].append(block)
                        continue
                    selector.unregister(key.fd)
                    os.close(key.fd)
                    i, pid, parts = running.pop(key.fd)
                    _, wait_status = os.waitpid(pid, 0)
                    outcomes[i] = _outcome(b"".join(parts), wait_status)
        finally:  # an error or an interrupt: no child left behind
            for r, (_, pid, _) in running.items():
                os.close(r)
                os.waitpid(pid, 0)
    return outcomes


def _fork_child(lib, args):
    """Fork a child that synthesizes ``args`` and writes header + samples to a pipe; (read end, pid)."""
    r, w = os.pipe()
    try:
        pid = os.fork()
    except OSError:
        os.close(r)
        os.close(w)
        raise
    if pid == 0:  # child: synthesize, write header + samples, exit without cleanup
        code = 0
        try:
            os.close(r)
            # espeak-ng draws breath and noise from random generators (its own
            # and libc's rand()) whose state the child inherits from whatever
            # this process did before: reseed both so that the same settings
            # give the same wave in every process.
            _LIBC.srand(1)
            if hasattr(lib, "espeak_ng_SetRandSeed"):
                lib.espeak_ng_SetRandSeed(1)
            status, err, samples = _synth_here(lib, *args)
            view = memoryview(_HEADER.pack(status, err) + samples.tobytes())
            while view:
                view = view[os.write(w, view):]
        except BaseException:  # noqa: BLE001 - nothing may escape a forked child
            code = 1
        finally:
            os._exit(code)
    os.close(w)
    return r, pid


def _outcome(payload, wait_status):
    """(status, espeak error, int16 samples) from what a child wrote and how it exited."""
    if os.waitstatus_to_exitcode(wait_status) != 0 or len(payload) < _HEADER.size:
        raise RuntimeError("espeak-ng synthesis child process failed")
    status, err = _HEADER.unpack_from(payload)
    return status, err, np.frombuffer(payload, dtype=np.int16, offset=_HEADER.size).copy()
