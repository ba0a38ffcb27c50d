"""Benchmark: the whole `gpdmp replay` of the bundled Exp 2 (2 KUKA arms, 1 kHz, 150 s).

    python benchmarks/bench_replay.py [--repeats N]

Records and trains Exp 2 into a temp folder once, then times (medians over N runs, one BLAS
thread) the simulation (compiled cooperative RK4), the IK of both arms, writing replay.h5 and
the Rerun .rrd; the end-to-end `replay_files` call; and the whole `gpdmp replay MODEL` command
in a fresh process (interpreter start, imports, loading the compiled kernels from numba's
cache), each against the replay's real time (target >= 50x for ``replay_files``). The numba
compilation (first use; later runs load it from the cache) is measured apart.
"""

from __future__ import annotations

import os

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from gpdmp_cli.config import load_config
from gpdmp_cli.core.team.replay import replay
from gpdmp_cli.core.team.rollout import warm_up
from gpdmp_cli.io.model import read_model
from gpdmp_cli.io.replay_file import write_replay
from gpdmp_cli.pipeline.bundled import bundled_config
from gpdmp_cli.pipeline.record import record_files
from gpdmp_cli.pipeline.replay import ReplayOptions, joint_metrics, replay_files
from gpdmp_cli.pipeline.train import train_files
from gpdmp_cli.robot.arms import solve_arms
from gpdmp_cli.viz.rerun.replay_scene import stream_to_rerun


def quiet(_: str) -> None:
    return None


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        cfg = load_config(bundled_config("exp2"))
        t0 = time.perf_counter()
        record_files(cfg, d / "demos.h5", echo=quiet)
        train_files(d / "demos.h5", cfg, d / "model.h5", echo=quiet)
        print(f"record + train Exp 2: {time.perf_counter() - t0:.2f} s (once)")
        t0 = time.perf_counter()
        compile_s = warm_up()
        print(f"numba replay kernel: {compile_s:.2f} s (compile or cache load, excluded)")
        team = read_model(d / "model.h5")
        parts: dict[str, list[float]] = {k: [] for k in ("simulation", "ik", "files", "rerun")}
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            result = replay(team)
            t1 = time.perf_counter()
            arms = solve_arms(team, result)
            result = joint_metrics(team, result, arms)
            t2 = time.perf_counter()
            write_replay(d / "replay.h5", team, result, arms=arms)
            t3 = time.perf_counter()
            stream_to_rerun(team, result, arms, mode="save", path=d / "replay.rrd", url=None,
                            display_rate=team.display_rate)  # fmt: skip
            t4 = time.perf_counter()
            for key, dt in zip(parts, (t1 - t0, t2 - t1, t3 - t2, t4 - t3), strict=True):
                parts[key].append(dt)
        real = float(result.rollout.t[-1])
        steps = result.rollout.t.shape[0] - 1
        ends = []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            replay_files(d / "model.h5", ReplayOptions(output=d / "e2e.h5"), quiet)
            ends.append(time.perf_counter() - t0)
        print(f"\nExp 2 replay: {real:.0f} s at 1 kHz ({steps} steps), 2 arms, dynamic cooperation")
        print(f"{'part':<12} {'median [s]':>11} {'per step [us]':>14}")
        for key, values in parts.items():
            med = statistics.median(values)
            print(f"{key:<12} {med:>11.3f} {1e6 * med / steps:>14.2f}")
        total = sum(statistics.median(v) for v in parts.values())
        e2e = statistics.median(ends)
        print(f"{'sum':<12} {total:>11.3f} {1e6 * total / steps:>14.2f}")
        print(
            f"end to end (replay_files, incl. reading the model): {e2e:.2f} s = "
            f"{real / e2e:.1f}x faster than real time (target >= 50x)"
        )
        gpdmp = Path(sys.executable).with_name("gpdmp")
        cmd = [str(gpdmp), "replay", str(d / "model.h5"), "-o", str(d / "cmd.h5"), "--force"]
        walls = []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            subprocess.run(cmd, check=True, capture_output=True)
            walls.append(time.perf_counter() - t0)
        wall = statistics.median(walls)
        print(
            f"the whole command (gpdmp replay, a fresh process): {wall:.2f} s = "
            f"{real / wall:.1f}x faster than real time; of it {wall - e2e:.2f} s interpreter "
            "start, imports (numpy, scipy, numba, h5py, pinocchio, rerun) and loading the "
            "compiled kernels from numba's cache"
        )
        print(
            f"replay.h5 {os.path.getsize(d / 'replay.h5') / 1e6:.1f} MB, "
            f"replay.rrd {os.path.getsize(d / 'replay.rrd') / 1e6:.1f} MB"
        )


if __name__ == "__main__":
    main()
