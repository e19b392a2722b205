"""Compiled fast paths: numba, with a cache that outlives the process.

numba compiles a function on its first call, which takes seconds; with
``cache=True`` the machine code is written to ``NUMBA_CACHE_DIR`` and later
processes load it. Importing this module sets ``NUMBA_CACHE_DIR`` to
``~/.cache/imitlang/numba`` when it is unset, so that every role of a run and
every worker of an evaluation compiles once per machine. Import it before
numba (or a library that imports it) for the environment variable to take
effect; if numba is already imported its configuration is set instead.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

__all__ = ["njit"]

if not os.environ.get("NUMBA_CACHE_DIR"):
    _cache = Path.home() / ".cache" / "imitlang" / "numba"
    try:
        _cache.mkdir(parents=True, exist_ok=True)
        os.environ["NUMBA_CACHE_DIR"] = str(_cache)
        if "numba" in sys.modules:  # too late for the environment variable
            sys.modules["numba"].config.CACHE_DIR = str(_cache)
    except OSError:  # read-only home: numba falls back to its default
        pass



def njit(function):
    """``numba.njit`` with the on-disk cache, no Python objects and no fast-math.

    numba is imported here, when the first compiled function is defined, so
    that importing this module for its cache folder alone costs nothing.
    """
    import numba

    return numba.njit(cache=True, nogil=True)(function)
