"""A free tool (no arm): a Cartesian recording with the tool's quaternion (issue 20, held out).

A hand-held, tracked tool (a motion-capture marker set, say) reaches 0.3 m along a slanted
straight line with a 2 cm sideways bump, while it turns 120 deg about a slanted axis with a
wobble of +-8 deg (2 cycles) about a perpendicular axis. With sigma = min_jerk(t / D)
(``testing.motion``, D = 4 s) and R(n, theta) of ``testing.rotations``::

    p(t) = p_0 + REACH sigma d + BUMP sin(pi sigma) b                       [m, world]
    R(t) = R(a, TURN sigma) R(n, WOBBLE sin(2 pi CYCLES sigma)) R_0         tool -> world

d = (2, 2, 1) / 3 (the reach), b = (-1, 1, 0) / sqrt(2) (the bump, b . d = 0), a = (1, 2, 2) / 3
(the turn), n = (2, -1, 0) / sqrt(5) (the wobble, n . a = 0), all in the world frame;
R_0 = R(x, 150 deg): the tool points 30 deg off straight down. The tool starts and ends at rest
(sigma' = sigma'' = 0 there; the wobble's sine, too).

The recording (200 Hz, t_k = k / 200 s, k = 0 ... 800): positions with noise N(0, (0.1 mm)^2)
per component; the rotation perturbed by R(r_k), r_k ~ N(0, (0.05 deg / sqrt 3)^2) per axis
(an RMS angle of 0.05 deg, the noise of an optical tracker's orientation); the hand's push
along the motion (the push of ``testing.guiding`` with data/generate_robot.py's numbers, on
over the whole movement, >= 8.5 N) read with N(0, (0.2 N)^2) per component. Draws from
``rng``: push signals, position noise, rotation noise, force noise, then the rows whose
quaternion the flipped file negates (a random half: q and -q are one rotation).

The turn passes the tool's rotation through 180 deg from the world frame (w = 0 at t = 2.11 s):
a sign-continuous series (as written) has w < 0 after it, a series kept at w >= 0 jumps there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gpdmp_cli.core.demos.quaternion import quat_from_matrix, sign_continuous
from gpdmp_cli.testing.files import csv_text
from gpdmp_cli.testing.guiding import push_force
from gpdmp_cli.testing.motion import min_jerk
from gpdmp_cli.testing.pose_scenes import PUSH, SEED
from gpdmp_cli.testing.rotations import axis_rotations, rotvec_rotations

DURATION, RATE = 4.0, 200.0  # [s], [Hz]
START = (0.45, -0.15, 0.3)  # p_0 [m]
REACH, REACH_DIR = 0.3, (2.0, 2.0, 1.0)  # [m] along d (normalised)
BUMP, BUMP_DIR = 0.02, (-1.0, 1.0, 0.0)  # [m] along b
TURN, TURN_AXIS = math.radians(120.0), (1.0, 2.0, 2.0)  # [rad] about a
WOBBLE, WOBBLE_AXIS, CYCLES = math.radians(8.0), (2.0, -1.0, 0.0), 2  # [rad] about n
START_TILT = math.radians(150.0)  # R_0 = R(x, START_TILT)
NUMBER = 104  # the noise stream: np.random.default_rng([SEED, NUMBER])

P_NOISE = 1e-4  # [m] position noise std per component
ANGLE_NOISE = math.radians(0.05)  # [rad] RMS angle of the rotation noise (/ sqrt 3 per axis)
F_NOISE = 0.2  # [N] force noise std per component (the wrench of data/generate_robot.py)
COLUMNS = ("t", "x", "y", "z", "qw", "qx", "qy", "qz", "fx", "fy", "fz")
FORMATS = ("%.4f", *["%.6f"] * 7, *["%.4f"] * 3)  # t [s]; x [m] (1 um); q (5e-7); f [N]


def _unit(v: tuple[float, float, float]) -> np.ndarray:
    a = np.asarray(v, dtype=np.float64)
    return a / np.linalg.norm(a)


@dataclass(frozen=True, eq=False)
class FreeTool:
    """The free tool's recording: t (T,) [s]; true p, v (T, 3) [m, m/s], R (T, 3, 3); what is
    recorded: p_rec (T, 3) [m], quat (T, 4) (w, x, y, z, sign-continuous), force_true and
    force (T, 3) [N]; flip (T,) bool: the rows the flipped file negates."""

    t: np.ndarray
    p: np.ndarray
    v: np.ndarray
    R: np.ndarray
    p_rec: np.ndarray
    quat: np.ndarray
    force_true: np.ndarray
    force: np.ndarray
    flip: np.ndarray


@dataclass(frozen=True, eq=False)
class ToolPath:
    """The true motion at t (T,) [s]: p, v (T, 3) [m, m/s]; R (T, 3, 3) tool -> world;
    heading (T, 3) = v / sigma' [m], the direction of motion, defined at rest too (the limit)."""

    p: np.ndarray
    v: np.ndarray
    R: np.ndarray
    heading: np.ndarray


def tool_path(t: np.ndarray) -> ToolPath:
    """The motion of the module docstring at t (T,) [s]."""
    s = np.clip(t / DURATION, 0.0, 1.0)
    sigma = min_jerk(s)
    sigma_dot = np.where((t > 0) & (t < DURATION), 30.0 * s**2 * (1 - s) ** 2 / DURATION, 0.0)
    d, b = _unit(REACH_DIR), _unit(BUMP_DIR)
    p = np.asarray(START) + (REACH * sigma)[:, None] * d
    p = p + (BUMP * np.sin(math.pi * sigma))[:, None] * b
    heading = REACH * d + (BUMP * math.pi * np.cos(math.pi * sigma))[:, None] * b
    R0 = axis_rotations(np.array([1.0, 0.0, 0.0]), np.array([START_TILT]))[0]
    turn = axis_rotations(np.array(TURN_AXIS), TURN * sigma)
    wobble = axis_rotations(np.array(WOBBLE_AXIS), WOBBLE * np.sin(2 * math.pi * CYCLES * sigma))
    return ToolPath(p, sigma_dot[:, None] * heading, turn @ wobble @ R0, heading)


def simulate_free_tool(rng: np.random.Generator | None = None) -> FreeTool:
    """The recording of the module docstring (rng: default its own stream [SEED, NUMBER])."""
    rng = np.random.default_rng([SEED, NUMBER]) if rng is None else rng
    t = np.arange(round(DURATION * RATE) + 1) / RATE
    path = tool_path(t)
    whole = [(-PUSH.ramp, DURATION + PUSH.ramp)]  # ramped on before t = 0, off after the end
    force = push_force(t, path.heading, whole, PUSH, PUSH.draw_signals(rng))  # along the motion
    p_rec = path.p + rng.normal(0.0, P_NOISE, path.p.shape)
    r = rng.normal(0.0, ANGLE_NOISE / math.sqrt(3.0), path.p.shape)
    R_rec = rotvec_rotations(r) @ path.R
    f_rec = force + rng.normal(0.0, F_NOISE, force.shape)
    flip = np.zeros(t.size, dtype=bool)
    flip[rng.choice(t.size, size=t.size // 2, replace=False)] = True
    quat = sign_continuous(quat_from_matrix(R_rec))
    return FreeTool(t, path.p, path.v, path.R, p_rec, quat, force, f_rec, flip)


def csv_text_of(tool: FreeTool, flipped: bool = False) -> str:
    """The Cartesian CSV (COLUMNS, FORMATS; values rounded to the formats first); with
    ``flipped`` the quaternions of the rows ``tool.flip`` negated (the same rotations)."""
    quat = np.where(tool.flip[:, None], -tool.quat, tool.quat) if flipped else tool.quat
    table = np.column_stack([tool.t, tool.p_rec, quat, tool.force])
    decimals = [int(f[2:-1]) for f in FORMATS]
    table = np.column_stack([np.round(table[:, j], d) for j, d in enumerate(decimals)]) + 0.0
    return csv_text(COLUMNS, table, FORMATS)
