"""The replay's compiled kernels ahead of time: one native library, loaded without numba.

A warm ``gpdmp replay`` spends about as long starting numba as it spends on the work: the first
kernel loaded from numba's cache builds numba's typing and target registries (0.45-0.74 s on
the 2-core machine, 0.23 s of it importing scipy.linalg for numba's BLAS check), before any
kernel runs. The kernels a replay calls from Python (the rollout loop, the IK, the collision
sweep; ``ENTRIES``) are therefore also compiled once into one CPython extension
(``pipeline.native_build``, numba's ahead-of-time compiler ``numba.pycc``), and ``prefer``
calls that library's function when it was built from the same sources with the same numba
and numpy; otherwise, or for argument types it was not built for, the numba dispatcher, as
before. The results are the same code's: the library is compiled from the dispatchers' own
Python functions, for the signatures that the dispatchers compiled in the build.

The library, one per Python ABI, numpy, numba and gpdmp version and processor (``tag``):
``$XDG_CACHE_HOME/gpdmp/native/<tag>/`` (``~/.cache/gpdmp`` without XDG_CACHE_HOME), the
extension and ``manifest.json``:

- ``exports``: per dispatcher (``module:name``), its exported functions and each one's
  argument types (``spec_of`` in the build: arrays by dtype, ndim, layout and writability;
  int64, float64, bool, None; tuples and named tuples by their items). A call whose arguments
  do not match every item of one export goes to the dispatcher: a native function reads its
  arguments as it was compiled for them and would misread others;
- ``sources``: the sha256 of every module whose compiled code the library holds (the entries
  and their callees) and of numba's version file. Any change, and the library is not used
  (``status`` says why) until it is built again.

``GPDMP_NO_NATIVE`` set: never use or build the library (the numba dispatchers only).
Only the standard library and numpy here: this module is imported by the core, and loading a
library must not import numba.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.machinery
import importlib.util
import json
import os
import platform
import sys
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gpdmp_cli._version import __version__

#: The library's module name (its file is ``_gpdmp_native`` + the interpreter's suffix).
MODULE = "_gpdmp_native"
#: The manifest's version: a library with another is rebuilt.
FORMAT = 1
#: The dispatchers ``prefer`` was given, by key (``module:name``): what a build compiles.
ENTRIES: dict[str, Any] = {}


def cache_root() -> Path:
    """``$XDG_CACHE_HOME/gpdmp/native`` (``~/.cache/gpdmp/native`` without it)."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "gpdmp" / "native"


def cpu_key() -> str:
    """A digest of this machine's processor (vendor, model, instruction-set flags of the first
    one in /proc/cpuinfo; elsewhere ``platform``'s names): the library is compiled for the
    host's processor, and a cache folder shared with another machine must not hand it code
    for instructions it lacks."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as fh:
            lines = []
            for line in fh:
                if not line.strip():
                    break  # the first processor's block
                if line.startswith(("vendor_id", "model name", "flags")):
                    lines.append(line)
        text = "".join(lines)
    except OSError:
        text = ""
    if not text:
        text = f"{platform.machine()} {platform.processor()}"
    return hashlib.sha256(text.encode()).hexdigest()[:10]


@functools.cache
def tag() -> str:
    """The library's folder name: the interpreter's ABI, numpy's version, numba's (a digest of
    its version file), gpdmp's and the processor (``cpu_key``), so that environments and
    machines sharing one cache folder each keep their own library. Computed once per process
    (none of them changes while it runs; ``library`` asks at every call)."""
    nb = numba_version_file()
    try:
        numba = file_digest(nb)[:10] if nb is not None else "none"
    except OSError:
        numba = "none"
    return (f"{sys.implementation.cache_tag}-np{np.__version__}-numba{numba}-gpdmp{__version__}"
            f"-cpu{cpu_key()}")  # fmt: skip


def library_dir() -> Path:
    return cache_root() / tag()


def numba_version_file() -> Path | None:
    """numba's ``_version.py``, found without importing numba; None if numba is missing."""
    spec = importlib.util.find_spec("numba")
    if spec is None or spec.origin is None:
        return None
    return Path(spec.origin).parent / "_version.py"


def file_digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def module_file(module: str) -> Path | None:
    """The source file of a module of the package (``gpdmp_cli.x.y``), found without importing
    it or its parent packages (the robot package would import Pinocchio)."""
    parts = module.split(".")
    if parts[0] != "gpdmp_cli":
        return None
    base = Path(__file__).resolve().parents[1].joinpath(*parts[1:])
    for path in (base.with_suffix(".py"), base / "__init__.py"):
        if path.is_file():
            return path
    return None


@dataclass
class Library:
    """A loaded native library: its exported functions by dispatcher key, with their
    argument specs (module docstring)."""

    path: Path
    exports: dict[str, list[tuple[Callable[..., Any], list[Any]]]]
    #: the export names called in this process (what ``used`` reports)
    called: set[str] = field(default_factory=set)


@dataclass
class _State:
    lock: threading.Lock = field(default_factory=threading.Lock)
    #: per library folder: the loaded library, or None with the reason it is not used
    loaded: dict[Path, tuple[Library | None, str]] = field(default_factory=dict)


_STATE = _State()


def disabled() -> bool:
    return bool(os.environ.get("GPDMP_NO_NATIVE"))


def _read(folder: Path) -> tuple[Library | None, str]:
    """The library in ``folder`` if it is current (module docstring), else None and why."""
    manifest = folder / "manifest.json"
    if not manifest.is_file():
        return None, "not built"
    try:
        info = json.loads(manifest.read_text())
    except (OSError, ValueError) as exc:
        return None, f"unreadable manifest ({exc})"
    if not isinstance(info, dict) or info.get("format") != FORMAT:
        return None, "built by another version of gpdmp"
    for key, digest in info.get("sources", {}).items():
        path = numba_version_file() if key == "numba" else module_file(key)
        try:
            current = None if path is None else file_digest(path)
        except OSError:
            current = None
        if current != digest:
            return None, f"stale: {key} changed since the build"
    so = folder / str(info.get("file", ""))
    loader = importlib.machinery.ExtensionFileLoader(MODULE, str(so))
    spec = importlib.util.spec_from_file_location(MODULE, so, loader=loader)
    if spec is None or not so.is_file():
        return None, f"missing {so.name}"
    try:
        mod = importlib.util.module_from_spec(spec)
        loader.exec_module(mod)
    except (ImportError, OSError) as exc:
        return None, f"cannot load ({exc})"
    exports: dict[str, list[tuple[Callable[..., Any], list[Any]]]] = {}
    for key, items in info.get("exports", {}).items():
        exports[key] = [(getattr(mod, item["name"]), item["args"]) for item in items]
    return Library(so, exports), "loaded"


def library() -> Library | None:
    """The current library of this interpreter (read once per folder and process), or None."""
    if disabled():
        return None
    folder = library_dir()
    with _STATE.lock:
        if folder not in _STATE.loaded:
            _STATE.loaded[folder] = _read(folder)
        return _STATE.loaded[folder][0]


def status() -> str:
    """Why the library is or is not used: "loaded", "not built", "stale: ...", "disabled"."""
    if disabled():
        return "disabled (GPDMP_NO_NATIVE)"
    library()
    return _STATE.loaded[library_dir()][1]


def forget() -> None:
    """Read the library again on next use (after a build in this process, or in tests)."""
    with _STATE.lock:
        _STATE.loaded.clear()


def used() -> list[str]:
    """The native functions called in this process, sorted."""
    return sorted(n for lib, _ in _STATE.loaded.values() if lib for n in lib.called)


def matches(value: Any, spec: list[Any]) -> bool:
    """Whether ``value`` has the argument type ``spec`` (module docstring) as numba would
    type it: ``["a", dtype, ndim, layout, writable]``, ``["i"]`` (int64), ``["f"]``
    (float64), ``["b"]``, ``["n"]`` (None), ``["t", class name or None, [items]]``."""
    kind = spec[0]
    if kind == "a":
        if not isinstance(value, np.ndarray) or value.ndim != spec[2]:
            return False
        if value.dtype != np.dtype(spec[1]) or not value.flags.aligned:
            return False
        if spec[4] and not value.flags.writeable:
            return False
        if spec[3] == "C":
            return bool(value.flags.c_contiguous)
        return spec[3] == "A"  # an F-layout export is never made: numba types 1-D as C
    if kind == "i":
        return (type(value) is int and -(2**63) <= value < 2**63) or type(value) is np.int64
    if kind == "f":
        return type(value) is float or type(value) is np.float64
    if kind == "b":
        return type(value) is bool or type(value) is np.bool_
    if kind == "n":
        return value is None
    if kind == "t":
        if not isinstance(value, tuple) or len(value) != len(spec[2]):
            return False
        if spec[1] is not None and type(value).__name__ != spec[1]:
            return False
        if spec[1] is None and type(value) is not tuple:
            return False
        return all(matches(v, s) for v, s in zip(value, spec[2], strict=True))
    return False


class Preferred:
    """A dispatcher that calls the native library's function for arguments it was built for
    (``prefer``); attribute access goes to the dispatcher."""

    def __init__(self, dispatcher: Any, key: str) -> None:
        self.dispatcher = dispatcher
        self.key = key

    def native(self, args: tuple[Any, ...]) -> Callable[..., Any] | None:
        """The native function for ``args``, or None (no library, or not these types)."""
        lib = library()
        if lib is None:
            return None
        for fn, specs in lib.exports.get(self.key, ()):
            if len(specs) == len(args) and all(
                matches(a, s) for a, s in zip(args, specs, strict=True)
            ):
                lib.called.add(self.key)
                return fn
        return None

    def __call__(self, *args: Any) -> Any:
        fn = self.native(args)
        return (fn or self.dispatcher)(*args)

    def __getattr__(self, name: str) -> Any:
        return getattr(self.dispatcher, name)


def prefer(dispatcher: Any) -> Preferred:
    """``dispatcher`` (a numba ``@njit`` function called from Python), calling the native
    library's compiled twin where there is one (module docstring); registered in ENTRIES."""
    fn = dispatcher.py_func
    key = f"{fn.__module__}:{fn.__qualname__}"
    ENTRIES[key] = dispatcher
    return Preferred(dispatcher, key)
