"""``pipeline.native_build``: a library built from the dispatchers replays a two-arm team to the
same bits as numba's dispatchers, in a process that never imports numba."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest
from two_arms import two_arm_model

#: A replay in a fresh interpreter that reports what ran it: numba imported or not, and the
#: native functions called.
REPLAY = """
import sys
from gpdmp_cli.cli.app import app
from gpdmp_cli import native
try:
    app(sys.argv[1:])
except SystemExit as exc:
    assert exc.code in (0, None), exc.code
print("REPORT", "numba" in sys.modules, ",".join(native.used()), native.status())
"""


def _replay(model: Path, out: Path, env: dict[str, str]) -> list[str]:
    done = subprocess.run(
        [sys.executable, "-c", REPLAY, "replay", str(model), "-o", str(out), "--duration", "3",
         "--rerun", "none"],
        env=env, capture_output=True, text=True, timeout=600, cwd=out.parent,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    return next(ln for ln in done.stdout.splitlines() if ln.startswith("REPORT")).split()[1:]


def _datasets(path: Path) -> dict[str, np.ndarray]:
    out: dict[str, np.ndarray] = {}
    with h5py.File(path, "r") as f:
        f.visititems(lambda n, o: out.__setitem__(n, o[()]) if isinstance(o, h5py.Dataset)
                     else None)  # fmt: skip
    return out


@pytest.mark.slow
def test_the_native_library_replays_the_dispatchers_bits_without_numba(tmp_path: Path) -> None:
    model = two_arm_model(tmp_path)
    env = {**os.environ, "XDG_CACHE_HOME": str(tmp_path / "cache"), "GPDMP_NO_PRECOMPILE": "1"}
    numba_run = _replay(model, tmp_path / "numba.h5", {**env, "GPDMP_NO_NATIVE": "1"})
    assert numba_run[0] == "True"  # numba's dispatchers ran it
    built = subprocess.run(
        [sys.executable, "-c", "from gpdmp_cli.pipeline.native_build import build; build(print)"],
        env=env, capture_output=True, text=True, timeout=900,
    )  # fmt: skip
    assert built.returncode == 0, built.stderr[-3000:]
    folder = Path(built.stdout.strip().splitlines()[-1].split(" -> ")[-1])
    manifest = json.loads((folder / "manifest.json").read_text())
    assert "gpdmp_cli.robot.ik:_track_chain" in manifest["exports"]
    assert "gpdmp_cli.robot.ik" in manifest["sources"] and "numba" in manifest["sources"]
    imported, used, status = _replay(model, tmp_path / "native.h5", env)
    assert (imported, status) == ("False", "loaded")
    assert set(used.split(",")) == {
        "gpdmp_cli.core.team.rollout_kernel:_loop",
        "gpdmp_cli.robot.collision:_chain_points",
        "gpdmp_cli.robot.collision:bounded_sweep",
        "gpdmp_cli.robot.ik:_track_chain",
    }
    a, b = _datasets(tmp_path / "numba.h5"), _datasets(tmp_path / "native.h5")
    assert a.keys() == b.keys()
    for name in a:  # the same compiled code: every sample the same bits
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)
