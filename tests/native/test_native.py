"""``gpdmp_cli.native``: which arguments a native function takes (against numba's own typing),
when a library is used (current, stale, disabled), and ``native.jit``'s deferred numba."""

from __future__ import annotations

import collections
import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from gpdmp_cli import native
from gpdmp_cli.pipeline.native_build import spec_of

Pair = collections.namedtuple("Pair", "a b")
Other = collections.namedtuple("Other", "a b")


def _values() -> list[Any]:
    a = np.arange(12.0).reshape(3, 4)
    ro = a.copy()
    ro.flags.writeable = False
    return [
        a, a[:, ::2], ro, np.arange(4.0), np.arange(4), np.zeros(3, dtype=bool),
        np.zeros(3, dtype=np.float32), np.zeros((2, 3, 3)), 3, np.int64(3), np.int32(3), True,
        np.bool_(False), 2.5, np.float64(2.5), np.float32(2.5), None, (a, 3), (a, 3.0),
        Pair(np.arange(4.0), 1), Other(np.arange(4.0), 1), Pair(np.arange(4.0), True),
    ]  # fmt: skip


def _numba_accepts(have: Any, compiled_for: Any) -> bool:
    """numba's reference: code compiled for the type ``compiled_for`` runs a value of type
    ``have`` as is: the same type, or an array of its dtype and ndim where it was compiled for
    that layout or any (A), writable where it was compiled writable (read-only code reads a
    writable array as well)."""
    from numba.core import types

    if have == compiled_for:
        return True
    if isinstance(have, types.Array) and isinstance(compiled_for, types.Array):
        return (compiled_for.layout in ("A", have.layout) and have.dtype == compiled_for.dtype
                and have.ndim == compiled_for.ndim
                and (have.mutable or not compiled_for.mutable))  # fmt: skip
    return False


def test_a_native_function_takes_exactly_what_numba_would_run_as_compiled() -> None:
    """Each value's spec (from numba.typeof) against every value: ``matches`` agrees with
    numba's typing. A wrong yes would hand a native function memory it misreads."""
    from numba import typeof

    values = _values()
    checked = 0
    for v in values:
        spec = spec_of(typeof(v))
        if spec is None:  # not exported (int32, float32 here): such calls stay with numba
            continue
        for w in values:
            assert native.matches(w, spec) == _numba_accepts(typeof(w), typeof(v)), (v, w)
            checked += 1
    assert checked > 300  # most of the values are exportable


def test_types_the_library_does_not_take_are_not_exported() -> None:
    from numba import typeof

    assert spec_of(typeof(np.float32(3))) is None
    assert spec_of(typeof(np.int32(3))) is None
    assert spec_of(typeof((np.int32(3), 1.0))) is None  # a tuple with one such item
    assert spec_of(typeof(np.zeros((3, 4)).T)) is None  # F layout


class _Dispatcher:
    """Stands in for a numba dispatcher: records its calls."""

    def __init__(self) -> None:
        self.calls: list[tuple[Any, ...]] = []

    def py_func(self) -> None:  # pragma: no cover (never called: only named)
        pass

    def __call__(self, *args: Any) -> str:
        self.calls.append(args)
        return "numba"


def test_without_a_library_the_dispatcher_runs(monkeypatch: pytest.MonkeyPatch,
                                               tmp_path: Path) -> None:  # fmt: skip
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    native.forget()
    d = _Dispatcher()
    fn = native.prefer(d)
    assert fn(1.0) == "numba" and d.calls == [(1.0,)]
    assert native.status() == "not built"
    monkeypatch.setenv("GPDMP_NO_NATIVE", "1")
    assert native.status().startswith("disabled")
    native.forget()
    del native.ENTRIES[fn.key]


def _fake_library(tmp_path: Path, sources: dict[str, str], fmt: int = native.FORMAT) -> Path:
    folder = tmp_path / "gpdmp" / "native" / native.tag()
    folder.mkdir(parents=True)
    manifest = {"format": fmt, "file": "missing.so", "exports": {}, "sources": sources}
    (folder / "manifest.json").write_text(json.dumps(manifest))
    return folder


def test_a_library_built_from_other_sources_is_not_used(monkeypatch: pytest.MonkeyPatch,
                                                        tmp_path: Path) -> None:  # fmt: skip
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    _fake_library(tmp_path, {"gpdmp_cli.robot.ik": "0" * 64})
    native.forget()
    assert native.library() is None
    assert native.status() == "stale: gpdmp_cli.robot.ik changed since the build"
    native.forget()


def test_a_library_of_another_format_or_a_broken_manifest_is_not_used(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    folder = _fake_library(tmp_path, {}, fmt=native.FORMAT + 1)
    native.forget()
    assert native.status() == "built by another version of gpdmp"
    (folder / "manifest.json").write_text("{not json")
    native.forget()
    assert native.status().startswith("unreadable manifest")
    (folder / "manifest.json").write_text(json.dumps({"format": native.FORMAT, "file": "x.so"}))
    native.forget()
    assert native.status() == "missing x.so"
    native.forget()


def test_module_files_are_found_without_importing_them() -> None:
    code = (
        "import sys; from gpdmp_cli import native; "
        "p = native.module_file('gpdmp_cli.robot.ik'); "
        "print(p.name, p.is_file(), 'gpdmp_cli.robot' in sys.modules, 'pinocchio' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, timeout=120).stdout.split()  # fmt: skip
    assert out == ["ik.py", "True", "False", "False"]


def test_the_replay_modules_import_no_numba_until_a_kernel_runs() -> None:
    """``native.jit``: importing the replay, the IK and the collision check defines their
    compiled functions without numba; the first call imports it and rebinds every module's
    deferred function to numba's dispatcher (callers in other modules included)."""
    code = """
import sys
import gpdmp_cli.pipeline.replay, gpdmp_cli.robot.clearance, gpdmp_cli.robot.ik
import gpdmp_cli.core.team.rollout as ro
before = 'numba' in sys.modules
from gpdmp_cli.core.team.rollout import warm_up
warm_up()
from numba.core.registry import CPUDispatcher
from gpdmp_cli.robot import avoid, ik
from gpdmp_cli.core.team import rollout_kernel
print(before, 'numba' in sys.modules, isinstance(ik._track_chain, CPUDispatcher),
      isinstance(ik.cholesky_solve, CPUDispatcher), isinstance(rollout_kernel._loop, CPUDispatcher),
      isinstance(ro._loop, CPUDispatcher), ro._LOOP.dispatcher is not ro._loop)
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, timeout=600).stdout.split()  # fmt: skip
    # ro._LOOP holds the Deferred it was given, which forwards to the dispatcher
    assert out == ["False", "True", "True", "True", "True", "True", "True"]


def test_a_failed_build_is_said_in_one_line_and_not_tried_again_in_the_background(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    """``gpdmp warm-up``'s build that fails (no C compiler, say) is one line, remembered, and
    a replay then starts no background build for that gpdmp, numba and interpreter; another
    numba (a marker that does not match) is tried again."""
    from gpdmp_cli.pipeline import native_build

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    monkeypatch.delenv("GPDMP_NO_NATIVE_BUILD", raising=False)
    monkeypatch.setattr(native_build, "_STARTED", [])
    native.forget()
    started: list[list[str]] = []
    monkeypatch.setattr(native_build.subprocess, "Popen",
                        lambda argv, **kw: started.append(argv))  # fmt: skip

    def no_compiler(echo: Any = None) -> None:
        raise OSError("error: command 'gcc' failed: No such file or directory")

    monkeypatch.setattr(native_build, "build", no_compiler)
    lines: list[str] = []
    assert native_build.build_native(lines.append) is False
    assert len(lines) == 1 and "gcc" in lines[0] and "numba's cache instead" in lines[0]
    assert native_build.failed()
    assert native_build.start_background(lines.append) is False and started == []
    marker = native.cache_root() / native_build.FAILED
    marker.write_text(json.dumps({**json.loads(marker.read_text()), "tag": "another numba"}))
    assert not native_build.failed()
    assert native_build.start_background(lines.append) is True
    assert started[0][-2:] == ["-m", "gpdmp_cli.pipeline.native_build"]
    assert "in the background" in lines[-1] and "GPDMP_NO_NATIVE_BUILD=1" in lines[-1]
    assert native_build.start_background(lines.append) is False  # once per process
    native.forget()


def test_no_background_build_where_it_is_switched_off(monkeypatch: pytest.MonkeyPatch,
                                                      tmp_path: Path) -> None:  # fmt: skip
    from gpdmp_cli.pipeline import native_build

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    monkeypatch.setattr(native_build, "_STARTED", [])
    monkeypatch.setattr(native_build.subprocess, "Popen",
                        lambda argv, **kw: pytest.fail("started"))  # fmt: skip
    for env in ("GPDMP_NO_NATIVE_BUILD", "GPDMP_NO_NATIVE"):
        with monkeypatch.context() as m:
            m.setenv(env, "1")
            assert native_build.start_background(print) is False
