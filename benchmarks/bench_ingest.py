"""Benchmark: `gpdmp record` of a 60 s, 1 kHz, two-arm KUKA LWR 4+ log, per recording format.

    python benchmarks/bench_ingest.py [--repeats N] [--duration S]

Simulates a two-arm kinesthetic-teaching log (gpdmp_cli.io.sim_logs: 60 001 joint samples
per arm, external torques from the guiding force plus noise) and writes it, one file per arm,
as joint CSV, joint CSV.gz, FRI CSV, ROS 1 bag, ROS 2 sqlite3 and ROS 2 MCAP bags
(JointState at 1 kHz, WrenchStamped at 500 Hz) and HDF5, in a temp folder. Then times
(median of N runs, one BLAS thread):

- ingest: ``cli.record.ingest`` — read + forward kinematics + force estimate from the torques
  (or merge of the wrench topic) + processing (Savitzky-Golay derivatives, hysteresis filter,
  minimum segment, idle trim) for both arms, i.e. ``gpdmp record`` without writing demos.h5;
- record: ``record_files``, the whole command including writing demos.h5.

Target: ingest under 2 s per format.
"""

from __future__ import annotations

import os

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from gpdmp_cli.config import config_from_text
from gpdmp_cli.pipeline.record import ingest, record_files
from gpdmp_cli.robot.force import forces_from_joint_torques
from gpdmp_cli.robot.models import load_robot
from gpdmp_cli.testing import sim_logs

RECORD = """
[record]
force_threshold = 3.0
hysteresis = 1.0
min_segment = 0.2
derivative = "savgol"
trim_idle = true
"""

ARMS = {"left": [-0.6, 0.0, 0.0, 0.0, 0.0, 0.0], "right": [0.6, 0.0, 0.0, 0.0, 0.0, 3.14159]}

FORMATS = {  # name -> (file suffix, extra agent keys)
    "joint CSV": (".csv", ""),
    "joint CSV.gz": (".csv.gz", ""),
    "FRI CSV": ("_fri.csv", ""),
    "ROS 1 bag": (".bag", 'wrench_topic = "/wrench"'),
    "ROS 2 sqlite3": ("_sqlite3", 'wrench_topic = "/wrench"'),
    "ROS 2 MCAP": ("_mcap", 'wrench_topic = "/wrench"'),
    "HDF5": (".h5", 'datasets = { t = "/log/time", q = "/log/q", tau_ext = "/log/tau_ext" }'),
}


def _write(d: Path, duration: float) -> None:
    rng = np.random.default_rng(0)
    guiding = [(a, a + 8.0) for a in np.arange(3.0, duration - 10.0, 10.0)]
    for arm, base in ARMS.items():
        robot = load_robot("kuka_lwr4", base)
        log = sim_logs.simulate_guiding(
            robot, rng, duration=duration, rate=1000.0, move=(2.0, duration - 2.0),
            guiding=guiding,
        )  # fmt: skip
        force = forces_from_joint_torques(robot, log.q, log.tau_ext)
        sim_logs.write_joint_csv(d / f"{arm}.csv", log)
        sim_logs.write_joint_csv(d / f"{arm}.csv.gz", log)
        sim_logs.write_fri_csv(d / f"{arm}_fri.csv", log)
        sim_logs.write_hdf5(d / f"{arm}.h5", log)
        sim_logs.write_rosbag1(d / f"{arm}.bag", log, force=force, wrench_every=2)
        for storage in ("sqlite3", "mcap"):
            sim_logs.write_rosbag2(
                d / f"{arm}_{storage}", log, storage=storage, force=force, wrench_every=2
            )


def _config(d: Path, suffix: str, extra: str) -> str:
    text = RECORD
    for arm, base in ARMS.items():
        text += (
            f'\n[[agent]]\nname = "{arm}"\nrecording = "{arm}{suffix}"\nrobot = "kuka_lwr4"\n'
            f"base = {base}\n{extra}\n"
        )
    return text


def _size(p: Path) -> float:
    files = [p] if p.is_file() else list(p.rglob("*"))
    return sum(f.stat().st_size for f in files if f.is_file()) / 1e6


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--duration", type=float, default=60.0, help="log duration [s] (1 kHz)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        t0 = time.perf_counter()
        _write(d, args.duration)
        print(f"writing the logs: {time.perf_counter() - t0:.1f} s (excluded)")
        rows = []
        for name, (suffix, extra) in FORMATS.items():
            cfg = config_from_text(_config(d, suffix, extra), d)
            ingest_s, record_s = [], []
            for _ in range(args.repeats):
                t0 = time.perf_counter()
                done = ingest(cfg)
                ingest_s.append(time.perf_counter() - t0)
                t0 = time.perf_counter()
                record_files(cfg, d / "demos.h5", echo=lambda _: None)
                record_s.append(time.perf_counter() - t0)
            n = sum(it.raw.n_samples for items in done.values() for it in items)
            size = sum(_size(d / f"{arm}{suffix}") for arm in ARMS)
            rows.append((name, n, size, statistics.median(ingest_s), statistics.median(record_s)))
    print(f"\n{args.duration:g} s at 1 kHz, 2 arms (kuka_lwr4), median of {args.repeats}")
    print(f"{'format':<15} {'samples':>8} {'size [MB]':>10} {'ingest [s]':>11} {'record [s]':>11}")
    for name, n, size, a, b in rows:
        flag = "" if a < 2.0 else "  (over the 2 s target)"
        print(f"{name:<15} {n:>8} {size:>10.1f} {a:>11.3f} {b:>11.3f}{flag}")


if __name__ == "__main__":
    main()
