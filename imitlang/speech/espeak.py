"""espeak-ng through the ``espeakng-loader`` wheel, via ctypes.

No system package and no network: the wheel carries ``libespeak-ng.so`` and
its data. The library is initialised once per process with synchronous
output; a synth callback collects the 16-bit samples (22,050 Hz). espeak-ng
is not thread-safe, so every call goes through one lock.
"""

import ctypes
import threading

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


def _engine():
    """Load and initialise espeak-ng once; return (lib, sample_rate). Call under _lock."""
    if "lib" in _state:
        return _state["lib"], _state["sample_rate"]
    try:
        import espeakng_loader
    except ImportError as exc:  # pragma: no cover - declared dependency
        raise RuntimeError("the speech synthesizer needs the 'espeakng-loader' package") from exc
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
    if not text or not text.strip():
        raise ValueError("cannot synthesize an empty text")
    with _lock:
        lib, sample_rate = _engine()
        if lib.espeak_SetVoiceByName(voice.encode()) != 0:
            raise ValueError(f"espeak-ng does not know the voice {voice!r}")
        lib.espeak_SetParameter(PARAM_RATE, int(rate), 0)
        lib.espeak_SetParameter(PARAM_PITCH, int(pitch), 0)
        lib.espeak_SetParameter(PARAM_RANGE, int(pitch_range), 0)
        chunks = _state["chunks"]
        chunks.clear()
        data = text.encode("utf-8") + b"\0"
        err = lib.espeak_Synth(data, len(data), 0, _POS_CHARACTER, 0, _CHARS_UTF8, None, None)
        lib.espeak_Synchronize()
        if err != 0:
            raise RuntimeError(f"espeak_Synth failed with error {err}")
        samples = np.concatenate(chunks) if chunks else np.zeros(0, dtype=np.int16)
        chunks.clear()
    return samples.astype(np.float32) / 32768.0, sample_rate
