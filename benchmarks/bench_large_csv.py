"""Benchmark: peak memory and time of reading a large Cartesian CSV (issue 24).

    python benchmarks/bench_large_csv.py [--rows N] [--folder DIR]

Writes a t,x,y,z recording of N rows (default 5 000 000: 5000 s at 1 kHz, ``%.6f``; 199 MB)
and runs, each in a fresh process under ``/usr/bin/time -v`` (maximum resident set size):

- read: ``io.recording.read_cartesian_csv`` alone;
- import: the same imports without reading (the interpreter's own share of the peak);
- record: the whole ``gpdmp record`` (reading, stamp check, smoothing, derivatives, demos.h5).

Measured 2026-12-24 (2 shared cores; 5 M rows, 199 MB): read 3.44 GB / 8.9 s before the
block-wise reader, 0.52 GB / 2.3 s after (imports alone 0.10 GB); ``gpdmp record`` 3.49 GB /
42 s before, 2.18 GB / 31 s after — its peak then lies in the smoothing
(``core.demos.preprocess.process_recording_report``), not in the reader.
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

READ = "from gpdmp_cli.io.recording import read_cartesian_csv as r; r({path!r})"
IMPORT = "from gpdmp_cli.io.recording import read_cartesian_csv"


def write_recording(path: Path, rows: int) -> None:
    """t [s] at 1 kHz and a slow circle with a drift [m], ``%.6f``."""
    t = np.arange(rows) / 1000.0
    x = np.stack([t, 0.1 * np.sin(t / 50), 0.1 * np.cos(t / 50), 2e-6 * t], axis=1)
    np.savetxt(path, x, fmt="%.6f", delimiter=",", header="t,x,y,z", comments="")


def peak(cmd: list[str], cwd: Path) -> tuple[float, float]:
    """(maximum resident set size [GB], wall time [s]) of ``cmd``."""
    t0 = time.perf_counter()
    res = subprocess.run(["/usr/bin/time", "-v", *cmd], cwd=cwd, capture_output=True, text=True,
                         check=True)  # fmt: skip
    wall = time.perf_counter() - t0
    kb = int(re.search(r"Maximum resident set size \(kbytes\): (\d+)", res.stderr).group(1))  # type: ignore[union-attr]
    return kb / 1e6, wall


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", type=int, default=5_000_000)
    ap.add_argument("--folder", type=Path, default=None)
    args = ap.parse_args()
    folder = args.folder or Path(tempfile.mkdtemp(prefix="gpdmp-large-csv-"))
    csv = folder / "big.csv"
    if not csv.is_file():
        write_recording(csv, args.rows)
    (folder / "big.toml").write_text('[[agent]]\nname = "a"\nrecording = "big.csv"\n')
    size = csv.stat().st_size / 1e9
    gpdmp = str(Path(sys.executable).with_name("gpdmp"))
    print(f"{csv}: {args.rows} rows, {1e3 * size:.0f} MB")
    for name, cmd in (
        ("import", [sys.executable, "-c", IMPORT]),
        ("read", [sys.executable, "-c", READ.format(path=str(csv))]),
        ("record", [gpdmp, "record", "big.toml", "-o", "demos.h5"]),
    ):
        gb, wall = peak(cmd, folder)
        print(f"{name:7s} peak {gb:.2f} GB ({gb / size:.1f}x the file)  {wall:.1f} s")


if __name__ == "__main__":
    main()
