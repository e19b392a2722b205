"""Sounds made once: a content-addressed cache of synthesized utterances.

What. Every utterance espeak-ng makes (:func:`imitlang.speech.espeak.synthesize`)
is kept in a folder, one file per utterance, named by the SHA-256 of
everything its samples depend on: the text, the voice, the rate, the pitch,
the pitch range, the engine (espeak-ng's version, the ``espeakng-loader``
wheel's, the sample rate, whether synthesis is isolated in a forked child:
:func:`imitlang.speech.espeak.engine_info`) and :data:`FORMAT_VERSION`. An
utterance asked for again is read back instead of synthesized.

Why. The synthesizer is deterministic (each utterance is made in a child
forked from the state right after initialisation), and one seed of
``imitlang evaluate`` with synthesizer speech spends much of its time making
its 87 utterances; with the cache a second run of the seed synthesizes
nothing, and its results are the same, bit for bit (the samples are kept as
the float32 they were made as).

Where. ``$IMITLANG_CACHE_DIR/sounds`` when :data:`CACHE_DIR_ENV` is set, else
``sounds`` in the user's cache folder (``platformdirs.user_cache_dir("imitlang")``,
``~/.cache/imitlang/sounds`` on Linux). ``--no-cache`` on the experiment
commands bypasses it: nothing is read or written.

How it stays sound.

- An entry is an ``.npz`` (the float32 wave and the sample rate) written to a
  temporary file in the same folder and renamed over its name
  (``os.replace``): a reader sees a whole entry or none, and two processes
  writing the same entry write the same bytes.
- The zip format checks each member's CRC-32 as it is read, so a damaged
  entry (truncated, overwritten) fails to load; it is then treated as
  missing, synthesized again and rewritten, never an error. A folder that
  cannot be written only stops the caching (one warning).
- Reading an entry sets its modification time to now; after a write, when
  the folder holds more than the limit (:data:`DEFAULT_LIMIT_BYTES`), the
  least recently used entries are removed, oldest first, down to
  :data:`_LOW_WATER` of it.
  A process counts what it writes since it last looked at the folder and
  looks again when its count passes the limit, so several processes writing
  at once can pass it by what each wrote since.

:class:`SoundCache` is a thin class over the pure functions of this module
(:func:`request_key`, :func:`read_entry`, :func:`write_entry`, :func:`evict`).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import os
import tempfile
import time
from pathlib import Path

import numpy as np
import platformdirs

from . import espeak
from .espeak import Request

__all__ = ["SoundCache", "Request", "make_cache", "cache_folder", "request_key", "entry_path", "read_entry",
           "write_entry", "folder_entries", "evict", "FORMAT_VERSION", "DEFAULT_LIMIT_BYTES", "CACHE_DIR_ENV"]

FORMAT_VERSION = 1
"""Changed whenever what an entry holds, or how a key is made, changes: old entries are then never read."""

DEFAULT_LIMIT_BYTES = 256 * 2 ** 20
"""The most the folder of sounds may hold (256 MiB, about 6,000 utterances of a word)."""

CACHE_DIR_ENV = "IMITLANG_CACHE_DIR"
"""The environment variable naming imitlang's cache folder (the sounds go in its ``sounds`` folder)."""

SUFFIX = ".npz"
"""The ending of an entry's name."""

#: The share of the limit an eviction goes down to, so that the writes just after it do not each evict again.
_LOW_WATER = 0.9
_STALE_TEMPORARY_S = 3600.0
_log = logging.getLogger(__name__)


def cache_folder(environ=None):
    """The folder of the cached sounds.

    Parameters
    ----------
    environ : mapping, optional
        The environment (default ``os.environ``).

    Returns
    -------
    folder : Path
        ``$IMITLANG_CACHE_DIR/sounds``, or ``sounds`` in ``platformdirs.user_cache_dir("imitlang")``.
    """
    environ = os.environ if environ is None else environ
    root = environ.get(CACHE_DIR_ENV) or platformdirs.user_cache_dir("imitlang")
    return Path(root).expanduser() / "sounds"


def request_key(request, engine):
    """The key of a synthesized utterance: the SHA-256 of everything its samples depend on.

    Parameters
    ----------
    request : Request or tuple (text, voice, rate, pitch, pitch_range)
    engine : dict
        What the engine adds (:func:`imitlang.speech.espeak.engine_info`), JSON-able.

    Returns
    -------
    key : str
        64 hexadecimal digits.
    """
    request = Request(*request)
    content = {"format": FORMAT_VERSION, "engine": engine, "text": str(request.text), "voice": str(request.voice),
               "rate": int(request.rate), "pitch": int(request.pitch), "pitch_range": int(request.pitch_range)}
    text = json.dumps(content, sort_keys=True, ensure_ascii=False, separators=(",", ":"))
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def entry_path(folder, key):
    """Where the entry of ``key`` lives in ``folder``. Returns Path."""
    return Path(folder) / f"{key}{SUFFIX}"


def read_entry(path, touch=True):
    """The wave and sample rate kept in an entry, or None when it is missing or damaged.

    Parameters
    ----------
    path : Path
    touch : bool
        Set the entry's modification time to now (it was just used), so that
        eviction removes it last.

    Returns
    -------
    entry : (wave, sample_rate) or None
        ``wave`` float32, shape (n_samples,); None for an entry that is not
        there or cannot be read whole (a bad CRC, a truncated file, a wrong
        shape or type).
    """
    try:
        with np.load(path, allow_pickle=False) as data:
            wave, sample_rate = data["wave"], int(data["sample_rate"])
    except FileNotFoundError:
        return None
    except Exception as exc:  # noqa: BLE001 - a damaged entry is a missing one, whatever the error
        _log.debug("damaged sound cache entry %s (%s): made anew", path, exc)
        return None
    if wave.dtype != np.float32 or wave.ndim != 1 or sample_rate <= 0:
        return None
    if touch:
        with contextlib.suppress(OSError):  # a read-only folder: the entry is still good
            os.utime(path)
    return wave, sample_rate


def write_entry(path, wave, sample_rate):
    """Write an entry atomically: to a temporary file of the same folder, renamed over ``path``.

    Parameters
    ----------
    path : Path
    wave : array, shape (n_samples,)
        Kept as float32.
    sample_rate : int

    Returns
    -------
    size : int
        Bytes the entry takes.

    Raises
    ------
    OSError
        If the folder cannot be made or written (nothing is left behind).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem[:16]}-", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            np.savez(f, wave=np.asarray(wave, dtype=np.float32), sample_rate=np.int64(sample_rate))
            size = f.tell()
        os.replace(temporary, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(temporary)
        raise
    return size


def folder_entries(folder):
    """The entries of a folder, least recently used first.

    Returns
    -------
    entries : list of (mtime_ns, size, Path)
        Sorted by modification time, then name.
    """
    entries = []
    try:
        with os.scandir(folder) as it:
            for item in it:
                if not item.name.endswith(SUFFIX) or item.name.startswith("."):
                    continue
                with contextlib.suppress(OSError):  # removed meanwhile
                    st = item.stat()
                    entries.append((st.st_mtime_ns, st.st_size, Path(item.path)))
    except FileNotFoundError:
        return []
    return sorted(entries, key=lambda e: (e[0], e[2].name))


def evict(folder, limit_bytes, target_bytes=None):
    """Keep a folder within its limit: remove the least recently used entries when it holds more.

    Temporary files of writes that never finished (an hour old) are removed too.

    Parameters
    ----------
    folder : Path
    limit_bytes : int
        Nothing is removed while the entries take at most this.
    target_bytes : int, optional
        When over the limit, remove entries, oldest first, until they take at
        most this (default ``limit_bytes``).

    Returns
    -------
    kept_bytes : int
        What the entries left take.
    removed : list of Path
    """
    _remove_stale_temporaries(folder)
    entries = folder_entries(folder)
    total = sum(size for _, size, _ in entries)
    removed = []
    if total <= limit_bytes:
        return total, removed
    target = limit_bytes if target_bytes is None else min(target_bytes, limit_bytes)
    for _, size, path in entries:
        if total <= target:
            break
        with contextlib.suppress(FileNotFoundError):
            path.unlink()
            removed.append(path)
        total -= size
    return total, removed


def _remove_stale_temporaries(folder):
    cutoff = time.time() - _STALE_TEMPORARY_S
    with contextlib.suppress(FileNotFoundError), os.scandir(folder) as it:
        for item in it:
            if item.name.startswith(".") and item.name.endswith(".tmp"):
                with contextlib.suppress(OSError):
                    if item.stat().st_mtime < cutoff:
                        os.unlink(item.path)


class SoundCache:
    """Synthesized utterances, made once and kept in a folder (see the module's account).

    Parameters
    ----------
    folder : str or Path, optional
        Default :func:`cache_folder` (``$IMITLANG_CACHE_DIR/sounds`` or the user's cache folder), read when
        the cache is made.
    limit_bytes : int
        The most the folder may hold (:data:`DEFAULT_LIMIT_BYTES`).
    engine : callable, optional
        ``engine(requests, processes) -> [(wave, sample_rate), ...]``, what makes the missing
        utterances (default :func:`imitlang.speech.espeak.synthesize_many`).
    engine_info : dict, optional
        What the engine adds to every key (default :func:`imitlang.speech.espeak.engine_info`,
        asked for when first needed).

    Attributes
    ----------
    hits, misses : int
        Utterances read back, and made, by this cache object.
    """

    def __init__(self, folder=None, limit_bytes=DEFAULT_LIMIT_BYTES, engine=None, engine_info=None):
        self.folder = cache_folder() if folder is None else Path(folder)
        self.limit_bytes = int(limit_bytes)
        self.engine = espeak.synthesize_many if engine is None else engine
        self._engine_info = None if engine_info is None else dict(engine_info)
        self.hits = 0
        self.misses = 0
        self._size = None  # bytes the folder held when last looked at, plus what this object wrote since
        self._writable = True

    def __repr__(self):
        return f"SoundCache({str(self.folder)!r}, limit_bytes={self.limit_bytes})"

    def __getstate__(self):  # a worker process gets the folder and the limit, and looks for itself
        state = dict(self.__dict__)
        state.update(_size=None, hits=0, misses=0)
        return state

    @property
    def engine_info(self):
        """What the engine adds to every key (dict)."""
        if self._engine_info is None:
            self._engine_info = espeak.engine_info()
        return self._engine_info

    def key(self, request):
        """The key of a request (:func:`request_key`). Returns str."""
        return request_key(request, self.engine_info)

    def synthesize(self, text, voice="en+m3", rate=160, pitch=50, pitch_range=50):
        """:func:`imitlang.speech.espeak.synthesize`, read from the cache when it was made before.

        Returns
        -------
        wave : array, shape (n_samples,), float32
        sample_rate : int
        """
        return self.synthesize_many([Request(text, voice, rate, pitch, pitch_range)], processes=1)[0]

    def synthesize_many(self, requests, processes=None):
        """Each request's utterance: read from the cache, the missing ones made at once, in parallel.

        Parameters
        ----------
        requests : sequence of Request or of tuples (text, voice, rate, pitch, pitch_range)
        processes : int, optional
            Children making the missing ones at once (default one per core).

        Returns
        -------
        results : list of (wave, sample_rate)
            In the order of ``requests``, the same samples as without the cache.
        """
        requests = [Request(*r) for r in requests]
        for r in requests:
            if not isinstance(r.text, str) or not r.text.strip():
                raise ValueError("cannot synthesize an empty text")
        keys = [self.key(r) for r in requests]
        found, missing = {}, {}
        for key, request in zip(keys, requests):
            if key in found or key in missing:
                continue
            entry = read_entry(entry_path(self.folder, key))
            if entry is None:
                missing[key] = request
            else:
                found[key] = entry
                self.hits += 1
        if missing:
            made = self.engine(list(missing.values()), processes)
            self.misses += len(missing)
            for key, (wave, sample_rate) in zip(missing, made):
                found[key] = (wave, sample_rate)
                self._store(key, wave, sample_rate)
        results, given = [], set()
        for key in keys:
            wave, sample_rate = found[key]
            results.append((wave.copy() if key in given else wave, sample_rate))
            given.add(key)
        return results

    def _store(self, key, wave, sample_rate):
        if not self._writable:
            return
        try:
            if self._size is None:
                self._size, _ = evict(self.folder, self.limit_bytes, int(_LOW_WATER * self.limit_bytes))
            self._size += write_entry(entry_path(self.folder, key), wave, sample_rate)
            if self._size > self.limit_bytes:
                self._size, _ = evict(self.folder, self.limit_bytes, int(_LOW_WATER * self.limit_bytes))
        except OSError as exc:
            self._writable = False
            _log.warning("cannot write the cache of sounds in %s (%s): sounds are made anew", self.folder, exc)

    def clear(self):
        """Remove every entry of the folder. Returns the number removed."""
        _, removed = evict(self.folder, -1)
        self._size = 0
        return len(removed)


def make_cache(cache=True):
    """The cache a synthesizer source uses.

    Parameters
    ----------
    cache : bool, str, Path or SoundCache
        True: the default folder; False or None: no cache; a folder; or a cache itself.

    Returns
    -------
    cache : SoundCache or None
    """
    if cache is None or cache is False:
        return None
    if cache is True:
        return SoundCache()
    if isinstance(cache, SoundCache):
        return cache
    if isinstance(cache, (str, os.PathLike)):
        return SoundCache(cache)
    raise TypeError(f"cache must be True, False, a folder or a SoundCache, not {cache!r}")
