"""Benchmark: one control cycle of the online team (``gpdmp_cli.Team.step``, issue 21) beside
movement_primitives' ``DMP.step`` (its Cython RK4 step) on the same machine.

    python benchmarks/bench_online.py [--repeats N]

Records and trains Exp 2 (two KUKA LWR 4+, position only) and Exp 3 (the same arms with
orientation and a pose link) into a temp folder, then times, each as the median of N runs of
a Python loop over the whole replay (Python call overhead included, one BLAS thread):
``Team.step`` without IK and with both arms' IK, per call [us]; with both arms' IK and their
measured joint angles fed back (what a robot loop calls: the commands of the cycle before,
turned into tool poses by the FK; the copy into the measurement included) [us]; the whole
1 kHz loop of 100 s with IK [s of CPU]; and movement_primitives' ``DMP.step`` of one 3-D
DMP (50 weights per dimension, its default gains, trained on the left arm's Exp 2 path) per
call, for each of the team's agents (two calls per cycle), as the reference. Targets (issue
21): a step without IK <= 5 us, with IK <= 15 us, 100 s at 1 kHz with IK <= 2 s of CPU.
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

import gpdmp_cli
from gpdmp_cli.config import load_config
from gpdmp_cli.pipeline.bundled import bundled_config
from gpdmp_cli.pipeline.record import record_files
from gpdmp_cli.pipeline.train import train_files


def quiet(_: str) -> None:
    return None


def loop(team: gpdmp_cli.Team, steps: int, fed_back: bool = False) -> tuple[float, float]:
    """(us per step() call, s of CPU for the loop) over ``steps`` cycles from a reset;
    fed_back: each cycle measures the arms' joints at the last command (copied in place)."""
    out = team.reset()
    q = {name: c.q.copy() for name, c in out.items() if c.q is not None}
    measured = q if fed_back else None
    c0, t0 = time.process_time(), time.perf_counter()
    for _ in range(steps):
        out = team.step(measured=measured)
        if fed_back:
            for name, v in q.items():
                v[:] = out[name].q
    return 1e6 * (time.perf_counter() - t0) / steps, time.process_time() - c0


def peer_step(model_path: Path, steps: int) -> float:
    """us per movement_primitives DMP.step call (rk4-cython) of a 3-D DMP imitating the left
    arm's demonstration of the model."""
    from movement_primitives.dmp import DMP

    from gpdmp_cli.io.model import read_model

    demo = read_model(model_path).agents[0].demos[0]
    dmp = DMP(n_dims=3, execution_time=float(demo.duration), dt=1e-3, n_weights_per_dim=50)
    dmp.imitate(demo.t, demo.x)
    dmp.configure(start_y=demo.x[0], goal_y=demo.x[-1])
    y, yd = demo.x[0].copy(), np.zeros(3)
    t0 = time.perf_counter()
    for _ in range(steps):
        y, yd = dmp.step(y, yd)
    return 1e6 * (time.perf_counter() - t0) / steps


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        rows = []
        for name in ("exp2", "exp3"):
            cfg = load_config(bundled_config(name))
            record_files(cfg, d / f"{name}_demos.h5", echo=quiet)
            train_files(d / f"{name}_demos.h5", cfg, d / f"{name}.h5", echo=quiet)
            free = gpdmp_cli.Team.load(d / f"{name}.h5", robots=False)
            arms = gpdmp_cli.Team.load(d / f"{name}.h5")
            loop(free, 100), loop(arms, 100)  # compiled kernels loaded
            steps = 100_000  # 100 s at 1 kHz
            no_ik = [loop(free, steps)[0] for _ in range(args.repeats)]
            with_ik = [loop(arms, steps) for _ in range(args.repeats)]
            fed = [loop(arms, steps, fed_back=True)[0] for _ in range(args.repeats)]
            rows.append((name, statistics.median(no_ik),
                         statistics.median(u for u, _ in with_ik),
                         statistics.median(c for _, c in with_ik),
                         statistics.median(fed)))  # fmt: skip
        peer = statistics.median(peer_step(d / "exp2.h5", 100_000) for _ in range(args.repeats))
    print(
        f"movement_primitives DMP.step (rk4-cython, one 3-D DMP): {peer:.2f} us per call; "
        f"two agents: {2 * peer:.2f} us per cycle"
    )
    print(
        f"{'team':6s} {'step() no IK [us]':>18s} {'ratio to peer x2':>17s} "
        f"{'step() with IK [us]':>20s} {'with IK, q fed back [us]':>25s} "
        f"{'100 s at 1 kHz, CPU [s]':>24s}"
    )
    for name, no_ik, ik, cpu, fed in rows:
        print(f"{name:6s} {no_ik:18.2f} {no_ik / (2 * peer):17.2f} {ik:20.2f} {fed:25.2f} "
              f"{cpu:24.2f}")  # fmt: skip
    e2 = rows[0]
    print("targets (Exp 2): step without IK <= 5 us: "
          f"{'met' if e2[1] <= 5 else 'NOT MET'}; with IK <= 15 us: "
          f"{'met' if e2[2] <= 15 else 'NOT MET'}; 100 s loop <= 2 s CPU: "
          f"{'met' if e2[3] <= 2 else 'NOT MET'}")  # fmt: skip


if __name__ == "__main__":
    main()
