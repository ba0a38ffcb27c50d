"""Pose scenes: simulated teaching in which the tool's orientation matters (issue 20).

Two KUKA LWR 4+ arms carry a rigid tray between their tool points (bases at (-0.75, 0, 0) and
(0.75, 0, 0) yawed by pi: the arms face each other); the tray moves, turns and tilts, so each
tool's rotation changes with it. The scenes: :func:`exp3` (bundled, ``data/generate_exp3.py``)
and :func:`tray_task` (held out, ``benchmarks/pose_task_data.py``); the held-out free tool
without an arm is :mod:`~gpdmp_cli.testing.free_tool`.

=================  ===========================================================================
symbol             meaning [unit]
=================  ===========================================================================
c (T, 3)           tray centre [m, world]
R_tray (T, 3, 3)   tray rotation (tray frame -> world); tray x from the left grasp to the right
a_side (3,)        grasp point in the tray frame: (-L/2, 0, 0) left, (L/2, 0, 0) right [m]
G_side (3, 3)      the tool frame in the tray frame (the grip), constant
p, R (T, 3[, 3])   tool point [m, world] and tool rotation (tool frame -> world)
sigma(t)           min_jerk(t / D) [Flash1985], D the duration [s] (``testing.motion``)
=================  ===========================================================================

Geometry (L = TRAY_LENGTH = 0.4 m)::

    c(t)      = c_0 + sigma (0, shift, lift)
    R_tray(t) = Rz(turn sigma) R_axis(tilt sin(pi sigma))      axis x (roll) or y (tilt)
    p_side    = c + R_tray a_side,      R_side = R_tray G_side                          (1)
    G_side    = R_tray(0)^T R(q_0,side),  q_0,side = solve_point(p_side(0), q_neutral)

so the tools start as at ``q_neutral`` (pointing down) and T_left^-1 T_right =
(G_l^T G_r, G_l^T (a_r - a_l)) is constant: the tray is rigid. Tool velocities, for the push::

    omega = turn sigma' e_z + tilt pi cos(pi sigma) sigma' Rz(turn sigma) e_axis
    v_side = c' + omega x (R_tray a_side)

The joint angles follow (1) by damped-least-squares IK with a rotation per sample
(``testing.motion.follow_tool_pose``, 1e-5 m and 1e-4 rad) and are checked against Pinocchio's
forward kinematics (``robot.tool_pose``, not the IK's compiled chain) to those tolerances.

Teaching, per arm (the sensor and hand models of ``data/generate_robot.py``): the push along
the tool velocity (``testing.guiding``, PUSH: 10 +- 1.5 N, lateral <= 1.7 N, 0.3 s ramps) in
the arm's guided interval, tau_ext = J_p^T F + b + n (``testing.sensors``: b_j ~ U(+-0.2) N m,
n_j ~ N(0, TAU_NOISE_j^2)), encoder noise 1e-5 rad quantised to 2^-24 rad, stamp jitter
20 us clipped at 50 us, dropped / duplicated / swapped samples (``testing.timing``). Draws from
``np.random.default_rng([SEED, scene.number])``, per arm (left, then right): push signals,
torque bias, torque noise, encoder noise, stamp jitter, defects.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from gpdmp_cli.errors import IKError
from gpdmp_cli.robot import RobotModel, load_robot, solve_point, tool_pose
from gpdmp_cli.robot.force import tool_jacobians
from gpdmp_cli.testing.files import csv_text, joint_csv_columns
from gpdmp_cli.testing.guiding import PushModel, push_force
from gpdmp_cli.testing.motion import follow_tool_pose, min_jerk
from gpdmp_cli.testing.rotations import axis_rotations, rotation_angles
from gpdmp_cli.testing.sensors import external_torques, read_sensor
from gpdmp_cli.testing.timing import Defects, jittered

ROBOT = "kuka_lwr4"
SIDES = ("left", "right")
BASES = {
    "left": (-0.75, 0.0, 0.0, 0.0, 0.0, 0.0),
    "right": (0.75, 0.0, 0.0, 0.0, 0.0, math.pi),
}
TRAY_LENGTH = 0.4  # [m] between the two tool points (Exps 1-2's object)
GRASP = {"left": (-TRAY_LENGTH / 2, 0.0, 0.0), "right": (TRAY_LENGTH / 2, 0.0, 0.0)}  # a_side
SEED = 20  # issue 20; combined with the scene's number for its noise
POSITION_TOL, ANGLE_TOL = 1e-5, 1e-4  # [m], [rad]: the IK's tolerances, checked by FK

# The hand and the sensors of data/generate_robot.py (the same arms, the same teacher)
PUSH = PushModel(mean=10.0, variation=1.5, lateral=1.0, ramp=0.3, n_sines=4, freq=(0.05, 0.5))
Q_NOISE = 1e-5  # [rad] encoder noise std
Q_STEP = 2.0**-24  # [rad] encoder resolution
TAU_NOISE = (0.15, 0.15, 0.1, 0.1, 0.1, 0.05, 0.05)  # [N m] torque sensor noise std per joint
TAU_BIAS = 0.2  # [N m] half-width of the uniform per-joint bias
JITTER, JITTER_MAX = 20e-6, 50e-6  # [s] stamp jitter std and clip

DECIMALS = (4, 7, 4)  # of the joint CSV's t [s], q [rad], tau_ext [N m] (as Exp 1)


@dataclass(frozen=True)
class TrayMotion:
    """The tray's movement (module docstring): duration D [s]; start c_0 (3,) [m, world];
    lift (z) and shift (y) [m]; turn [rad] about the world vertical; tilt [rad], the peak of
    the rotation about the tray's own tilt_axis ("x": its long axis, "y": its lateral)."""

    duration: float
    start: tuple[float, float, float]
    lift: float
    shift: float
    turn: float
    tilt: float
    tilt_axis: str

    def __post_init__(self) -> None:
        if self.tilt_axis not in ("x", "y") or not self.duration > 0:
            raise ValueError(f"need tilt_axis 'x' or 'y' and duration > 0 s, got {self}")


@dataclass(frozen=True)
class TrayScene:
    """One scene: name (file names); motion; rate [Hz] of the joint logs; guided (left, right)
    intervals [s]; number: the noise stream; defects: (dropped, duplicated, swapped) counts."""

    name: str
    motion: TrayMotion
    rate: float
    guided: tuple[tuple[float, float], tuple[float, float]]
    number: int
    defects: tuple[int, int, int]

    def times(self) -> np.ndarray:
        """t_k = k / rate [s], k = 0 ... D rate (N,)."""
        return np.arange(round(self.motion.duration * self.rate) + 1) / self.rate

    def interval(self, side: str) -> tuple[float, float]:
        """The guided interval [s] of arm ``side``."""
        return self.guided[SIDES.index(side)]


def exp3() -> TrayScene:
    """Exp 3 (bundled): 20 s at 500 Hz; the tray rises 0.15 m and moves 0.30 m along y, turns
    30 deg about the vertical and tilts 15 deg about its lateral axis and back; left guided in
    [0, 11] s, right in [9, 20] s."""
    motion = TrayMotion(20.0, (0.0, -0.15, 0.45), 0.15, 0.30, math.radians(30.0),
                        math.radians(15.0), "y")  # fmt: skip
    return TrayScene("exp3", motion, 500.0, ((0.0, 11.0), (9.0, 20.0)), 3, (10, 3, 2))


def tray_task() -> TrayScene:
    """The held-out tray task: 12 s at 100 Hz; rises 0.10 m, moves 0.25 m along y, turns 25 deg
    about the vertical and rolls 30 deg about its long axis and back; left guided in [0, 7] s,
    right in [5, 12] s."""
    motion = TrayMotion(12.0, (0.0, -0.125, 0.45), 0.10, 0.25, math.radians(25.0),
                        math.radians(30.0), "x")  # fmt: skip
    return TrayScene("tray_task", motion, 100.0, ((0.0, 7.0), (5.0, 12.0)), 103, (2, 1, 1))


@dataclass(frozen=True, eq=False)
class TrayPath:
    """The tray along t (T,) [s]: c, c_dot (T, 3) [m, m/s]; R (T, 3, 3); omega (T, 3) [rad/s]
    its angular velocity in the world."""

    c: np.ndarray
    c_dot: np.ndarray
    R: np.ndarray
    omega: np.ndarray


def tray_path(t: np.ndarray, motion: TrayMotion) -> TrayPath:
    """The tray pose and its velocities at t (T,) [s] (module docstring)."""
    D = motion.duration
    s = np.clip(t / D, 0.0, 1.0)
    sigma = min_jerk(s)
    sigma_dot = np.where((t > 0) & (t < D), 30.0 * s**2 * (1.0 - s) ** 2 / D, 0.0)
    step = np.array([0.0, motion.shift, motion.lift])
    e_axis = np.eye(3)[0 if motion.tilt_axis == "x" else 1]
    yaw = axis_rotations(np.array([0.0, 0.0, 1.0]), motion.turn * sigma)
    tilt = axis_rotations(e_axis, motion.tilt * np.sin(math.pi * sigma))
    tilt_rate = motion.tilt * math.pi * np.cos(math.pi * sigma) * sigma_dot
    omega = (motion.turn * sigma_dot)[:, None] * np.array([0.0, 0.0, 1.0])
    omega = omega + tilt_rate[:, None] * (yaw @ e_axis)
    return TrayPath(
        c=np.asarray(motion.start) + sigma[:, None] * step,
        c_dot=sigma_dot[:, None] * step,
        R=yaw @ tilt,
        omega=omega,
    )


@dataclass(frozen=True, eq=False)
class ArmPose:
    """One arm holding the tray (noise-free): grip G (3, 3); tool point p, v (T, 3) [m, m/s]
    and rotation R (T, 3, 3) of eq. (1); q_true (T, 7) [rad] from the IK; J_p (T, 3, 7)."""

    side: str
    grip: np.ndarray
    p: np.ndarray
    v: np.ndarray
    R: np.ndarray
    q_true: np.ndarray
    jp: np.ndarray


def _check_fk(robot: RobotModel, q: np.ndarray, p: np.ndarray, R: np.ndarray, what: str) -> None:
    """IKError unless Pinocchio's FK of q (T, nq) meets p (T, 3), R (T, 3, 3) to the IK's
    tolerances."""
    poses = [tool_pose(robot, qk) for qk in q]
    dp = np.linalg.norm(np.array([x.translation for x in poses]) - p, axis=1)
    da = rotation_angles(np.array([x.rotation for x in poses]), R)
    if dp.max() > POSITION_TOL or da.max() > ANGLE_TOL:
        raise IKError(
            f"{what}: the FK of the IK's joint angles misses the tray pose by "
            f"{dp.max():.3g} m / {da.max():.3g} rad (tolerances {POSITION_TOL:g} m, "
            f"{ANGLE_TOL:g} rad)"
        )


@functools.lru_cache(maxsize=8)
def hold_tray(scene: TrayScene, side: str) -> ArmPose:
    """Arm ``side`` holding the tray of ``scene`` (no randomness; cached, read-only). Raises
    IKError where the IK or its FK check fails."""
    robot = load_robot(ROBOT, BASES[side])
    t = scene.times()
    tray = tray_path(t, scene.motion)
    a = np.array(GRASP[side])
    arm = tray.R @ a
    p = tray.c + arm
    what = f"{scene.name} {side}"
    q0, residual, ok = solve_point(robot, p[0], robot.q_neutral)
    if not ok:
        raise IKError(f"{what}: the start {np.round(p[0], 4).tolist()} m is out of reach "
                      f"({residual:.3g} m); move the tray or the bases")  # fmt: skip
    grip = tray.R[0].T @ tool_pose(robot, q0).rotation
    R = tray.R @ grip
    q = follow_tool_pose(robot, p, R, q0, 1.0 / scene.rate, what)
    _check_fk(robot, q, p, R, what)
    out = ArmPose(side, grip, p, tray.c_dot + np.cross(tray.omega, arm), R, q,
                  tool_jacobians(robot, q))  # fmt: skip
    for x in vars(out).values():
        if isinstance(x, np.ndarray):
            x.setflags(write=False)
    return out


@dataclass(frozen=True, eq=False)
class ArmTeaching:
    """One arm's recording (N samples at scene.rate): t (N,) nominal times and stamp (N,)
    recorded ones [s]; pose (the noise-free ArmPose); q (N, 7) recorded angles [rad];
    force_true (N, 3) the hand's force [N, world]; tau_ext (N, 7) recorded torques and
    tau_bias (7,) their bias [N m]; guided (N,) t in the arm's interval; defects; order (M,):
    the sample index of each written row."""

    side: str
    t: np.ndarray
    stamp: np.ndarray
    pose: ArmPose
    q: np.ndarray
    force_true: np.ndarray
    tau_ext: np.ndarray
    tau_bias: np.ndarray
    guided: np.ndarray
    defects: Defects
    order: np.ndarray


def teach_arm(scene: TrayScene, side: str, rng: np.random.Generator) -> ArmTeaching:
    """One arm's teaching (module docstring); draws from ``rng`` in the documented order."""
    pose = hold_tray(scene, side)
    t = scene.times()
    a, b = scene.interval(side)
    force = push_force(t, pose.v, [(a, b)], PUSH, PUSH.draw_signals(rng))
    tau_bias = rng.uniform(-TAU_BIAS, TAU_BIAS, 7)
    tau_ext = external_torques(pose.jp, force, rng, np.asarray(TAU_NOISE), bias=tau_bias)
    q = read_sensor(pose.q_true, rng, Q_NOISE, Q_STEP)
    stamp = jittered(t, rng, JITTER, JITTER_MAX)
    defects = Defects.draw(rng, t.size, *scene.defects)
    return ArmTeaching(side, t, stamp, pose, q, force, tau_ext, tau_bias, (t >= a) & (t <= b),
                       defects, defects.order(t.size))  # fmt: skip


def make_rng(scene: TrayScene) -> np.random.Generator:
    """The scene's random stream."""
    return np.random.default_rng([SEED, scene.number])


def teach(scene: TrayScene, rng: np.random.Generator | None = None) -> dict[str, ArmTeaching]:
    """Both arms' teaching of ``scene``, left then right (rng: default the scene's own)."""
    rng = make_rng(scene) if rng is None else rng
    return {side: teach_arm(scene, side, rng) for side in SIDES}


def joint_csv_text(arm: ArmTeaching) -> str:
    """The joint CSV of one arm (``t, q1..q7, tau_ext1..tau_ext7``; rows in recording order;
    t ``%.4f`` s, q ``%.7f`` rad, tau_ext ``%.4f`` N m, the values rounded to them first)."""
    o = arm.order
    d_t, d_q, d_tau = DECIMALS
    table = np.hstack([np.round(arm.stamp[o], d_t)[:, None], np.round(arm.q[o], d_q),
                       np.round(arm.tau_ext[o], d_tau)]) + 0.0  # fmt: skip  # + 0.0: no "-0.0"
    formats = [f"%.{d_t}f"] + [f"%.{d_q}f"] * 7 + [f"%.{d_tau}f"] * 7
    return csv_text(joint_csv_columns(7), table, formats)
