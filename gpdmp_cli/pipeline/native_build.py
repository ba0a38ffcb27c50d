"""Build the replay's native library (``gpdmp_cli.native``) with numba's ahead-of-time
compiler, once per installation: by ``gpdmp warm-up``, or in the background after a replay
that found none (``start_background``).

The build runs the code a replay runs, on synthetic teams and arms: the rollout kernel with
and without pose links (``core.team.rollout.warm_up``), the IK and the collision check
(``pipeline.precompile.compile_kernels``). That compiles (or loads from numba's cache) each
entry of ``native.ENTRIES`` for exactly the argument types a replay passes; each of those
signatures is then exported from one extension module (``numba.pycc.CC``), compiled from the
same Python functions. Exported functions release the GIL (the arms' IK runs in two threads),
and are compiled for the host's processor, as numba's JIT compiles (the folder names it,
``native.cpu_key``). pycc's default, a generic processor of the architecture, ran the IK
1.10x slower than the JIT (3.57-3.64 against 3.24-3.32 us per sample, in turn in one process,
three runs); for the host it runs at 0.98-1.00x.

The library is written to a temporary folder beside its own and renamed into place, so a
replay never reads half a library; one build runs at a time (a lock file, released when its
process ends). A failed build (no C compiler, say) is remembered (``failed``) and not tried in
the background again for that numba and gpdmp; ``gpdmp warm-up`` always tries and says why.
Needs a C compiler (pycc compiles its module glue with the system's).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
import warnings
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from gpdmp_cli import native
from gpdmp_cli._version import __version__
from gpdmp_cli.native.jit import dispatcher_of

#: The file that says a background build failed (for this numba and gpdmp): not retried.
FAILED = "failed.json"
#: Whether this process started a background build (one per process: ``gpdmp plot`` replays
#: many times).
_STARTED: list[bool] = []


def spec_of(t: Any) -> list[Any] | None:
    """The argument spec (``native.matches``) of a numba type, or None if the library does
    not take it (the export is then not made, and such calls stay with the dispatcher)."""
    from numba.core import types

    if isinstance(t, types.Array):
        if t.layout not in ("C", "A") or not t.aligned:
            return None
        return ["a", str(t.dtype), t.ndim, t.layout, bool(t.mutable)]
    if isinstance(t, types.Boolean):
        return ["b"]
    if isinstance(t, types.Integer):
        return ["i"] if t == types.int64 else None
    if isinstance(t, types.Float):
        return ["f"] if t == types.float64 else None
    if isinstance(t, types.NoneType):
        return ["n"]
    if isinstance(t, types.BaseTuple):
        tup: Any = t  # numba's tuple types: .types, and .instance_class if named
        items = [spec_of(x) for x in tup.types]
        if any(i is None for i in items):
            return None
        name = tup.instance_class.__name__ if isinstance(t, types.BaseNamedTuple) else None
        return ["t", name, items]
    return None


def host_cpu_name() -> str:
    """LLVM's name of this machine's processor (what numba's JIT compiles for)."""
    import llvmlite.binding as llvm

    return str(llvm.get_host_cpu_name())


def _compile_entries() -> None:
    """Run the replay's code on synthetic teams and arms (module docstring)."""
    from gpdmp_cli.core.team.rollout import warm_up
    from gpdmp_cli.pipeline.precompile import compile_kernels

    warm_up(pose=False)
    warm_up(pose=True)
    compile_kernels("all")


def _sources() -> dict[str, str]:
    """The digests the library depends on: every imported module of the package that defines
    a compiled function (a superset of the entries and their callees: what the build
    compiled), and numba's version file."""
    from numba.core.registry import CPUDispatcher

    out: dict[str, str] = {}
    for name, mod in sorted(sys.modules.items()):
        path = getattr(mod, "__file__", None)
        if not name.startswith("gpdmp_cli.") or not path or not path.endswith(".py"):
            continue
        if any(
            isinstance(v, CPUDispatcher) and v.py_func.__module__ == name
            for v in vars(mod).values()
        ):
            out[name] = native.file_digest(Path(path))
    numba_file = native.numba_version_file()
    if numba_file is not None:
        out["numba"] = native.file_digest(numba_file)
    return out


def _export_name(key: str, i: int) -> str:
    return "k_" + key.replace(".", "_").replace(":", "__") + f"_{i}"


@contextmanager
def _gil_released_exports() -> Iterator[None]:
    """numba.pycc compiles its exports' Python wrappers with default flags, which hold the GIL;
    the replay's arms run the IK in two threads, so the wrappers release it (the compiled
    code touches no Python object)."""
    import numba.pycc.compiler as pycc_compiler

    base = pycc_compiler.Flags

    class _Flags(base):  # type: ignore[misc, valid-type]
        def __init__(self, *args: Any, **kwargs: Any) -> None:
            super().__init__(*args, **kwargs)
            self.release_gil = True

    setattr(pycc_compiler, "Flags", _Flags)  # noqa: B010 (a class, to mypy not assignable)
    try:
        yield
    finally:
        setattr(pycc_compiler, "Flags", base)  # noqa: B010


@contextmanager
def _locked(root: Path) -> Iterator[bool]:
    """Whether this process holds the build lock (another build holds it: False). Without
    POSIX file locks (fcntl) there is no lock: two builds then write two temporary folders,
    and the second rename wins."""
    root.mkdir(parents=True, exist_ok=True)
    try:
        import fcntl
    except ImportError:
        yield True
        return
    with open(root / "build.lock", "a+") as fh:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            yield False
            return
        try:
            yield True
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def build(echo: Callable[[str], None] = lambda _l: None) -> Path | None:
    """Build the library into ``native.library_dir()`` (module docstring); its folder, or None
    if another process is building it. Raises what the compiler raises."""
    folder = native.library_dir()
    with _locked(folder.parent) as mine:
        if not mine:
            echo("native library: another process is building it")
            return None
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # numba.pycc's pending deprecation
            from numba.pycc import CC

            t0 = time.perf_counter()
            before = os.environ.get("GPDMP_NO_NATIVE")
            os.environ["GPDMP_NO_NATIVE"] = "1"  # the dispatchers, not an older library
            try:
                _compile_entries()
            finally:
                if before is None:
                    del os.environ["GPDMP_NO_NATIVE"]
                else:
                    os.environ["GPDMP_NO_NATIVE"] = before
            cc = CC(native.MODULE)
            cc.target_cpu = host_cpu_name()  # as the JIT compiles (module docstring)
            exports: dict[str, list[dict[str, Any]]] = {}
            for key, entry in sorted(native.ENTRIES.items()):
                dispatcher = dispatcher_of(entry)
                for sig in dispatcher.signatures:
                    specs = [spec_of(t) for t in sig]
                    if any(s is None for s in specs):
                        continue
                    name = _export_name(key, len(exports.get(key, [])))
                    ret = dispatcher.overloads[sig].signature.return_type
                    cc.export(name, ret(*sig))(dispatcher.py_func)
                    exports.setdefault(key, []).append({"name": name, "args": specs})
            n = sum(len(v) for v in exports.values())
            echo(f"native library: compiling {n} kernels (once) ...")
            tmp = folder.parent / f".build-{os.getpid()}"
            shutil.rmtree(tmp, ignore_errors=True)
            tmp.mkdir(parents=True)
            try:
                cc.output_dir = str(tmp)
                with _gil_released_exports():
                    cc.compile()
                so = next(p.name for p in tmp.iterdir() if p.name.startswith(native.MODULE))
                manifest = {
                    "format": native.FORMAT,
                    "gpdmp": __version__,
                    "cpu": cc.target_cpu,
                    "file": so,
                    "exports": exports,
                    "sources": _sources(),
                }
                (tmp / "manifest.json").write_text(json.dumps(manifest, indent=1))
                old = folder.parent / f".old-{os.getpid()}"
                if folder.exists():
                    os.replace(folder, old)
                os.replace(tmp, folder)
                shutil.rmtree(old, ignore_errors=True)
            finally:
                shutil.rmtree(tmp, ignore_errors=True)
            (folder.parent / FAILED).unlink(missing_ok=True)
            echo(f"native library: {n} kernels in {time.perf_counter() - t0:.1f} s -> {folder}")
    native.forget()
    return folder


def build_native(echo: Callable[[str], None]) -> bool:
    """``build`` for ``gpdmp warm-up``: a failure (no C compiler, say) is one line, not an
    error (replays then load numba's cache, as before) and is remembered (``FAILED``);
    whether the library was built."""
    try:
        return build(echo) is not None
    except Exception as exc:  # any failure of the compiler: said, not raised
        _remember_failure(exc)
        echo(f"native library not built ({type(exc).__name__}: {exc}); replays load numba's "
             "cache instead")  # fmt: skip
        return False


def _remember_failure(exc: BaseException) -> None:
    info = {**_failure_key(), "error": f"{type(exc).__name__}: {exc}"}
    try:
        native.cache_root().mkdir(parents=True, exist_ok=True)
        (native.cache_root() / FAILED).write_text(json.dumps(info))
    except OSError:  # an unwritable cache: the next replay tries the build again
        pass


def _failure_key() -> dict[str, str]:
    """What a failure is remembered for: the library's folder name (``native.tag``: Python,
    numpy, numba, gpdmp, the processor)."""
    return {"tag": native.tag()}


def failed() -> bool:
    """Whether a background build failed for this library (``_failure_key``)."""
    try:
        info = json.loads((native.cache_root() / FAILED).read_text())
    except (OSError, ValueError):
        return False
    return isinstance(info, dict) and all(info.get(k) == v for k, v in _failure_key().items())


def start_background(echo: Callable[[str], None]) -> bool:
    """Start a build in a process of its own (lower priority, outliving this one) if there is
    no current library, none failed, and neither GPDMP_NO_NATIVE nor GPDMP_NO_NATIVE_BUILD is
    set; ``echo`` one line saying so. Whether it was started."""
    if os.environ.get("GPDMP_NO_NATIVE_BUILD") or native.disabled() or _STARTED:
        return False
    if native.library() is not None or failed():
        return False
    try:
        with _locked(native.cache_root()) as free:
            if not free:  # a build runs
                return False
        subprocess.Popen(
            [sys.executable, "-m", "gpdmp_cli.pipeline.native_build"],
            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            start_new_session=True,
        )  # fmt: skip
    except OSError:
        return False
    _STARTED.append(True)
    why = native.status()
    again = "" if why == "not built" else f" again ({why})"
    echo(f"building the replay's kernels ahead of time{again}, in the background at low "
         "priority (once, about 35 s of CPU): later replays start without numba "
         "(GPDMP_NO_NATIVE_BUILD=1 skips this)")  # fmt: skip
    return True


def _main() -> int:
    """The background build: at low priority; a failure is remembered (``FAILED``)."""
    if hasattr(os, "nice"):
        os.nice(10)
    try:
        build()
    except Exception as exc:  # any failure of the compiler: remembered, not raised
        _remember_failure(exc)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(_main())
