"""``njit`` that imports numba when a compiled function is first needed, not at import.

Importing numba costs 0.36-0.75 s on the 2-core machine. A replay that runs the native
library (``gpdmp_cli.native``) calls no numba dispatcher at all, and ``gpdmp inspect``, the
config parser or a Cartesian record need none either; yet the modules they import define
compiled functions. ``njit(**options)`` here returns a ``Deferred``: the Python function and
numba's options. The first call of any deferred function (or a look at a dispatcher
attribute, ``.signatures`` say) runs ``materialise``: numba is imported, every deferred
function becomes its ``numba.njit(**options)`` dispatcher, and every global of the package's
modules that held a Deferred is rebound to its dispatcher, so that compiled code calling
compiled code finds dispatchers where numba resolves globals (at compile time, in the
function's module). Decorations after that are numba's at once. A module that needs numba at
import (a structref) calls ``materialise`` first.

The dispatchers are numba's, with the same options, sources and cache entries as
``numba.njit`` would make: nothing about the compiled code changes, only when numba is
imported.
"""

from __future__ import annotations

import functools
import sys
import threading
from collections.abc import Callable
from typing import Any

_LOCK = threading.RLock()
_PENDING: list[Deferred] = []
_ACTIVE = [False]  # numba imported and every Deferred materialised


class Deferred:
    """A compiled function not yet given to numba (module docstring)."""

    def __init__(self, fn: Callable[..., Any], options: dict[str, Any]) -> None:
        functools.update_wrapper(self, fn)
        self.py_func = fn
        self.options = options
        self.target: Any = None

    def dispatcher(self) -> Any:
        """numba's dispatcher of this function (numba imported on first use)."""
        if self.target is None:
            materialise()
        return self.target

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        return self.dispatcher()(*args, **kwargs)

    def __getattr__(self, name: str) -> Any:  # only for what the Deferred itself lacks
        if name.startswith("__"):
            raise AttributeError(name)
        return getattr(self.dispatcher(), name)


def active() -> bool:
    """Whether numba has been imported for the compiled functions (``materialise``)."""
    return _ACTIVE[0]


def materialise() -> None:
    """Import numba, turn every Deferred into its dispatcher, and rebind the package's
    globals that held one (module docstring). Idempotent; thread-safe."""
    with _LOCK:
        if _ACTIVE[0]:
            return
        import numba

        for d in _PENDING:
            d.target = numba.njit(**d.options)(d.py_func)
        for name, mod in list(sys.modules.items()):
            if name == "gpdmp_cli" or name.startswith("gpdmp_cli."):
                space = getattr(mod, "__dict__", {})
                for key, value in list(space.items()):
                    if type(value) is Deferred:
                        space[key] = value.target
        _PENDING.clear()
        _ACTIVE[0] = True


def njit(**options: Any) -> Callable[[Callable[..., Any]], Any]:
    """``numba.njit(**options)``, deferred until first use (module docstring)."""

    def wrap(fn: Callable[..., Any]) -> Any:
        with _LOCK:
            if _ACTIVE[0]:
                import numba

                return numba.njit(**options)(fn)
            d = Deferred(fn, options)
            _PENDING.append(d)
            return d

    return wrap


def dispatcher_of(fn: Any) -> Any:
    """numba's dispatcher of a compiled function, deferred or not."""
    return fn.dispatcher() if type(fn) is Deferred else fn
