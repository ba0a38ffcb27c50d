"""Benchmark: how long ``gpdmp plot report`` takes for the bundled Exp 2 and Sim 2, in-process.

    OPENBLAS_NUM_THREADS=1 python benchmarks/bench_report.py [--dt 0.001] [--format pdf|html]
                                                             [--scenario exp2 --scenario sim2]

Each scenario is run twice into a fresh temporary folder: "cold" (empty cache: record, train,
replays with none / constant / dynamic cooperation at the config's 1 kHz step, including the
arms' IK for Exp 2, then every figure) and "warm" (the cache is reused, so only the figures are
made). The time is split into record+train, replays (simulation, IK, writing replay.h5),
figures (building and rendering the document) and writing the file. The numba kernels are
compiled (or loaded from their cache) before timing. Target: under a minute each, cold.
"""

from __future__ import annotations

import os

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse
import contextlib
import io
import tempfile
import time
from pathlib import Path

from gpdmp_cli.core.team.rollout import warm_up
from gpdmp_cli.pipeline.report import report_files

REPO = Path(__file__).resolve().parents[1]


def _quiet(_line: str) -> None:
    pass


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", action="append", help="bundled config name (repeatable)")
    ap.add_argument("--dt", type=float, default=None, help="replay step [s] (default: config's)")
    ap.add_argument("--format", choices=("pdf", "html"), default="pdf")
    args = ap.parse_args()
    scenarios = args.scenario or ["exp2", "sim2"]
    warm_up()
    print(f"{'scenario':<9} {'run':<5} {'record+train':>13} {'replays':>8} {'figures':>8} "
          f"{'write':>6} {'total':>7}  size")  # fmt: skip
    for name in scenarios:
        config = REPO / "configs" / f"{name}.toml"
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp) / f"{name}.{args.format}"
            for label in ("cold", "warm"):
                t0 = time.perf_counter()
                with contextlib.redirect_stderr(io.StringIO()):  # progress bars, training lines
                    timings = report_files(config, out, dt=args.dt, echo=_quiet)
                total = time.perf_counter() - t0
                size = out.stat().st_size / 1e6
                print(
                    f"{name:<9} {label:<5} {timings['record+train']:>12.2f}s "
                    f"{timings['replays']:>7.2f}s {timings['figures']:>7.2f}s "
                    f"{timings['write']:>5.2f}s {total:>6.2f}s  {size:.2f} MB",
                    flush=True,
                )


if __name__ == "__main__":
    main()
