"""Benchmark: gpdmp's trajectory IK against a plain damped-least-squares loop, in one run.

    OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 python benchmarks/bench_ik.py [--quick]

KUKA LWR 4+ (base at the origin, 10 cm tool), tool point along a smooth 20 s trajectory at
1 kHz (20 000 samples; --quick: 4 s), starting at FK(q_neutral): a 3-D Lissajous curve of
12 / 10 / 5 cm amplitude, peak speed ~0.2 m/s. Each variant solves the whole trajectory, warm-
started sample to sample, with tol = 1e-5 m (and 1e-4 rad when the orientation is held):

- gpdmp:            ``solve_trajectory`` (compiled DLS step, first-order predictor)
- gpdmp, no pred.:  the same without the predictor
- reference:        the straightforward loop: forwardKinematics + updateFramePlacement, error,
                    computeFrameJacobian, np.linalg.solve, pin.integrate, np.clip per iteration

Prints per-solve cost (median over repeats of the total time / samples, [us]), DLS steps per
sample and the worst FK error [m]. Then the collision avoidance (``robot.avoid``) on the
elbow scenario of ``gpdmp_cli.testing.elbow_scene`` (2 s at 1 kHz, 6-D task): the plain IK of
one arm against the same IK with the null-space avoidance, and what the avoidance reached.
BLAS is set to one thread before numpy is imported (on a
2-core machine competing BLAS threads distort timings; a control loop owns one core anyway).
The numba compilation is measured apart and excluded.
"""

from __future__ import annotations

import os

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse
import statistics
import time
from collections.abc import Callable

import numpy as np
import pinocchio as pin

from gpdmp_cli.robot import load_robot, solve_trajectory, tool_pose, tool_positions
from gpdmp_cli.robot.models import RobotModel


def trajectory(p0: np.ndarray, duration: float, dt: float) -> np.ndarray:
    """(T, 3) [m]: p0 + a Lissajous curve (0.12, 0.10, 0.05 m; 0.25, 0.4, 0.3 Hz), eased in."""
    t = np.arange(0.0, duration, dt)
    ease = np.minimum(1.0, t / 1.0) ** 2  # starts at rest at p0
    w = 2 * np.pi * np.array([0.25, 0.4, 0.3])
    a = np.array([0.12, 0.10, 0.05])
    return p0 + ease[:, None] * a * np.sin(w * t[:, None])


def reference(robot: RobotModel, P: np.ndarray, q_init: np.ndarray, hold: bool) -> tuple:
    """The plain DLS loop: (Q (T, nq), iterations (T,))."""
    m, d, fid = robot.model, robot.data, robot.tool_frame
    pin.forwardKinematics(m, d, q_init)
    R_des = pin.updateFramePlacement(m, d, fid).rotation.copy()
    q = q_init.copy()
    Q, its = np.empty((P.shape[0], robot.nq)), np.zeros(P.shape[0], dtype=int)
    for k in range(P.shape[0]):
        for it in range(51):
            pin.forwardKinematics(m, d, q)
            M = pin.updateFramePlacement(m, d, fid)
            e_p = P[k] - M.translation
            e_r = pin.log3(R_des @ M.rotation.T) if hold else np.zeros(3)
            if (np.linalg.norm(e_p) <= 1e-5 and np.linalg.norm(e_r) <= 1e-4) or it == 50:
                break
            J = pin.computeFrameJacobian(m, d, q, fid, pin.LOCAL_WORLD_ALIGNED)
            e = np.concatenate([e_p, e_r]) if hold else e_p
            J = J if hold else J[:3]
            lam = 1e-6 + 0.5 * e @ e
            dq = J.T @ np.linalg.solve(J @ J.T + lam * np.eye(e.size), e)
            q = np.clip(pin.integrate(m, q, dq), robot.lower, robot.upper)
        Q[k], its[k] = q, it
    return Q, its


def ours(robot: RobotModel, P: np.ndarray, hold: bool, predictor: bool) -> tuple:
    """gpdmp's solve_trajectory from q_neutral: (Q (T, nq), iterations (T,))."""
    r = solve_trajectory(
        robot, P, robot.q_neutral, dt=1e-3, hold_orientation=hold, predictor=predictor
    )
    return r.q, r.iterations


def timed(f: Callable[[], tuple], repeats: int) -> tuple[float, tuple]:
    times, out = [], ()
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = f()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="4 s trajectory, 1 repeat")
    args = ap.parse_args()
    duration, repeats = (4.0, 1) if args.quick else (20.0, 3)
    dt = 1e-3
    robot = load_robot("kuka_lwr4", tool=(0.0, 0.0, 0.1))
    q0 = robot.q_neutral
    P = trajectory(tool_pose(robot, q0).translation, duration, dt)
    T = P.shape[0]
    t0 = time.perf_counter()
    solve_trajectory(robot, P[:3], q0, dt=dt)
    warm = time.perf_counter() - t0
    print(f"KUKA LWR 4+, {T} samples at {1 / dt:.0f} Hz; numba load/compile {warm:.2f} s")
    print(f"{'variant':28s} {'us/solve':>9s} {'steps/sample':>13s} {'worst FK error [m]':>19s}")
    for hold in (True, False):
        variants: dict[str, Callable[[], tuple]] = {
            "gpdmp": lambda h=hold: ours(robot, P, h, predictor=True),
            "gpdmp, no predictor": lambda h=hold: ours(robot, P, h, predictor=False),
            "reference (np.linalg.solve)": lambda h=hold: reference(robot, P, q0, h),
        }
        print(f"-- hold_orientation={hold}")
        for name, f in variants.items():
            sec, (Q, its) = timed(f, repeats)
            err = np.linalg.norm(tool_positions(robot, Q) - P, axis=1).max()
            print(f"{name:28s} {sec / T * 1e6:9.2f} {its.mean():13.2f} {err:19.2e}")
    avoidance(repeats=3 if args.quick else 15)


def avoidance(repeats: int) -> None:
    """The elbow scenario: IK of the left arm with and without the avoidance, interleaved."""
    from gpdmp_cli.core.demos.quaternion import matrix_from_quat
    from gpdmp_cli.robot.arms import avoid_collisions
    from gpdmp_cli.robot.clearance import avoidance as avoid_of
    from gpdmp_cli.robot.clearance import check_collisions
    from gpdmp_cli.testing.elbow_scene import DT, elbow_scene

    team, result, arms, t = elbow_scene()
    arm, P = arms[0], result.rollout.x[:, 0]
    R = matrix_from_quat(result.rollout.quat[:, 0])
    av = avoid_of(team, arms, t, 0)
    plain, avoiding = [], []
    solve_trajectory(arm.robot, P, arm.q[0], dt=DT, R_world=R, avoid=av)  # compile / load
    for _ in range(repeats):
        for out, kw in ((plain, {}), (avoiding, {"avoid": av})):
            t0 = time.perf_counter()
            r = solve_trajectory(arm.robot, P, arm.q[0], dt=DT, R_world=R, **kw)
            out.append(time.perf_counter() - t0)
    T = P.shape[0]
    a, b = statistics.median(plain) / T * 1e6, statistics.median(avoiding) / T * 1e6
    print(f"-- collision avoidance, elbow scenario ({T} samples, {av.pairs.shape[0]} pairs, "
          f"active on {np.mean(r.avoided):.0%} of the steps)")  # fmt: skip
    print(f"{'IK, plain':28s} {a:9.2f}\n{'IK, avoiding':28s} {b:9.2f}   ({b / a:.2f}x)")
    before = check_collisions(team, arms, t)
    new, after, rounds = avoid_collisions(team, result, list(arms), before)
    worst = max(float(x.residual.max()) for x in new if x is not None)
    print(f"arm-arm {1e3 * before.closest['arm-arm'].distance:.0f} -> "
          f"{1e3 * after.closest['arm-arm'].distance:.0f} mm in {rounds} round(s), tools within "
          f"{worst:.1e} m")  # fmt: skip


if __name__ == "__main__":
    main()
