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

import functools
import os
import sys
from pathlib import Path

__all__ = ["njit", "Compiled"]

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
    """``numba.njit`` with the on-disk cache, no Python objects and no fast-math, made when first called.

    numba is imported and the function compiled
    or loaded from the cache on its first call, not when it is defined: a
    process that imports a module with compiled functions but never calls
    them (the router, the launcher) does not import numba. A compiled
    function may call another: numba types the other by its dispatcher.

    Returns
    -------
    Compiled
        Called as the function is.
    """
    return Compiled(function)


class Compiled:
    """A function compiled by numba on its first call (:func:`njit`).

    Parameters
    ----------
    function : callable
        The Python function; ``py_func`` keeps it.
    """

    def __init__(self, function) -> None:
        self.py_func = function
        self._dispatcher = None
        functools.update_wrapper(self, function)

    @property
    def dispatcher(self):
        """The numba dispatcher, made (and numba imported) on first use.

        It then also takes this object's place in its module, so that the
        module's own later calls go to it without this wrapper's call.
        """
        if self._dispatcher is None:
            import numba

            _register_type()
            self._dispatcher = numba.njit(cache=True, nogil=True)(self.py_func)
            module = sys.modules.get(self.py_func.__module__)
            if module is not None and getattr(module, self.py_func.__name__, None) is self:
                setattr(module, self.py_func.__name__, self._dispatcher)
        return self._dispatcher

    def __call__(self, *args):
        return self.dispatcher(*args)


@functools.cache
def _register_type() -> None:
    """Let numba type a :class:`Compiled` that a compiled function calls as its dispatcher."""
    from numba.extending import typeof_impl

    @typeof_impl.register(Compiled)
    def _typeof_compiled(value, context):
        return typeof_impl(value.dispatcher, context)
