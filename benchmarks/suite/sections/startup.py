"""Section [9], start-up (issue 23): what a user waits for around the compiled loops, each as
a whole fresh process (``subprocess``, wall time [s], median of ``startup_repeats``), each
beside its reference run in the same sitting, one after the other (A B A B ...):

- ``gpdmp --help`` beside the bare interpreter (``python -c pass``);
- the CLI's import (``import gpdmp_cli.cli.app``) beside ``import numpy``;
- a warm ``gpdmp replay`` of Exp 2 (150 s at 1 kHz, IK, collision check) with
  ``--rerun none`` and with the .rrd (``--rerun save``), as x real time, beside the same
  process importing what it imports and doing nothing (``python -c`` of the imports): first
  from numba's cache alone (``GPDMP_NO_NATIVE``), then with the native library
  (``gpdmp_cli.native``, built here once and timed: what a replay builds in the background
  and ``gpdmp warm-up`` builds);
- the cold first replay (an empty numba cache, ``NUMBA_CACHE_DIR``, no native library),
  once, beside the warm replay of the same sitting.

The Exp 2 model is recorded and trained here (``configs/exp2.toml``) into the run's folder;
gpdmp's cache (``XDG_CACHE_HOME``) is the run's own, and no replay builds in the background.
gpdmp's bytecode is compiled first (``compileall``), as ``pip install`` leaves it and as an
editable install's first run writes it: where ``PYTHONDONTWRITEBYTECODE`` is set (this
project's sandbox sets it) every process would otherwise compile gpdmp's modules again, about
0.1 s of each command.
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

EXP2_S = 150.0  # [s] the replay's duration
REPO = Path(__file__).resolve().parents[3]
IMPORTS = "import gpdmp_cli.pipeline.replay, gpdmp_cli.robot.arms, gpdmp_cli.robot.clearance"


def _wall(argv: list[str], env: dict[str, str] | None = None, cwd: Path | None = None) -> float:
    t0 = time.perf_counter()
    proc = subprocess.run(argv, env=env, cwd=cwd, capture_output=True, text=True, timeout=600)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(f"{argv[:3]} failed: {proc.stderr[-400:]}")
    return wall


def _pairs(a: list[str], b: list[str], reps: int, **kw) -> tuple[float, float]:
    """Medians [s] of a and b run in turn (a warm-up of each first)."""
    _wall(a, **kw), _wall(b, **kw)
    ta, tb = [], []
    for _ in range(reps):
        ta.append(_wall(a, **kw))
        tb.append(_wall(b, **kw))
    return statistics.median(ta), statistics.median(tb)


def _model(tmp: Path, gpdmp: list[str]) -> Path:
    _wall([*gpdmp, "record", str(REPO / "configs" / "exp2.toml"), "-o", str(tmp / "demos.h5")])
    _wall([*gpdmp, "train", str(tmp / "demos.h5"), "-o", str(tmp / "model.h5")])
    return tmp / "model.h5"


def bench_startup(cfg: dict, tmp: Path) -> dict:
    """Section [9]: {name: {"s": median [s], "reference_s": its reference [s], ...}}."""
    py = sys.executable
    gpdmp = [
        py,
        "-c",
        "import sys; from gpdmp_cli.cli.app import main; sys.argv[0] = 'gpdmp'; main()",
    ]
    reps = cfg["startup_repeats"]
    subprocess.run([py, "-m", "compileall", "-q", str(REPO / "gpdmp_cli")], check=True)
    base = {**os.environ, "XDG_CACHE_HOME": str(tmp / "xdg"), "GPDMP_NO_NATIVE_BUILD": "1"}
    model = _model(tmp, gpdmp)
    replay = [*gpdmp, "replay", str(model), "-o", str(tmp / "r.h5")]
    idle = [py, "-c", IMPORTS]
    rows: dict[str, dict] = {}
    s, ref = _pairs([*gpdmp, "--help"], [py, "-c", "pass"], reps, env=base)
    rows["gpdmp --help"] = {"s": s, "reference": "python -c pass", "reference_s": ref}
    s, ref = _pairs([py, "-c", "import gpdmp_cli.cli.app"], [py, "-c", "import numpy"], reps)
    rows["import gpdmp_cli.cli.app"] = {"s": s, "reference": "import numpy", "reference_s": ref}
    for label, env in (("numba cache", {**base, "GPDMP_NO_NATIVE": "1"}), ("native", None)):
        if env is None:
            build = [py, "-c", "from gpdmp_cli.pipeline.native_build import build; build()"]
            rows["native library build (once)"] = {
                "s": _wall(build, env=base), "reference": "-", "reference_s": float("nan"),
            }  # fmt: skip
            env = base
        for mode in ("none", "save"):
            s, ref = _pairs([*replay, "--rerun", mode], idle, reps, env=env)
            name = f"warm replay, --rerun {mode}" + (" (numba cache)" if label != "native" else "")
            rows[name] = {
                "s": s, "x_real_time": EXP2_S / s, "reference": "its imports alone",
                "reference_s": ref,
            }  # fmt: skip
    with tempfile.TemporaryDirectory() as cache:
        env = {**base, "NUMBA_CACHE_DIR": cache, "XDG_CACHE_HOME": str(Path(cache) / "xdg")}
        cold = _wall([*replay, "--rerun", "none"], env=env)
        warm = _wall([*replay, "--rerun", "none"], env=env)
    rows["cold first replay, --rerun none"] = {
        "s": cold, "reference": "the warm replay after it", "reference_s": warm,
    }  # fmt: skip
    print(f"\n[9] start-up, whole fresh processes, wall [s], medians of {reps} in turn with "
          "their reference (the cold replay: once)")  # fmt: skip
    print(f"  {'what':<47} {'time [s]':>9} {'x real time':>12}   reference")
    for name, r in rows.items():
        xrt = f"{r['x_real_time']:.0f}x" if "x_real_time" in r else "-"
        ref = f"{r['reference']}: {r['reference_s']:.3f} s" if r["reference"] != "-" else "-"
        print(f"  {name:<47} {r['s']:>9.3f} {xrt:>12}   {ref}")
    return rows
