"""Generate the raw robot recordings of Exp 3: two KUKA LWR 4+ carry a tray that turns and tilts.

Usage::

    python data/generate_exp3.py [--out DIR]

writes, into ``DIR`` (default: the directory of this script, i.e. ``data/``), overwriting them,
``exp3_left_joints.csv.gz`` and ``exp3_right_joints.csv.gz``: joint-space CSV (gzip, 0.47 MB
each) as ``exp1_*_joints.csv.gz`` (``data/generate_robot.py``). Needs numpy and Pinocchio
(through ``gpdmp_cli.robot``). The scene is ``gpdmp_cli.testing.pose_scenes.exp3`` and its
simulation ``pose_scenes.teach`` (a pure function: numbers in, arrays out); this script only
formats and writes it. The first scenario of gpdmp in which the tool orientation is taught
(issue 20): each tool's rotation follows the tray.

Geometry and movement (world frame, metres, radians)
----------------------------------------------------
Left arm base at (-0.75, 0, 0), right arm base at (0.75, 0, 0) yawed by pi (facing each other).
A rigid tray 0.4 m long is held at its ends by the two tool points (the flanges, tool offset
0). With sigma(t) = 10 s^3 - 15 s^4 + 6 s^5, s = t / 20 s (minimum jerk), its centre and
rotation are::

    c(t)      = (0, -0.15, 0.45) + sigma (0, 0.30, 0.15)              (0.30 m along y, 0.15 m up)
    R_tray(t) = Rz(30 deg sigma) Ry(15 deg sin(pi sigma))             (turn, then tilt and back)

a turn of 30 deg about the vertical (monotonic) and a tilt about the tray's own lateral axis
that peaks at 15 deg halfway (t = 10 s) and returns to level. The tool points are
p_left = c + R_tray (-0.2, 0, 0), p_right = c + R_tray (0.2, 0, 0); each tool's rotation is
R_tray G_side, G_side = R_tray(0)^T R(q_0), q_0 the start configuration solved from
``q_neutral`` at p_side(0) holding q_neutral's orientation (tool pointing down): the tools
hold the tray rigidly (their relative pose is constant). The left tool point moves over
x -0.200 ... -0.173, y -0.150 ... 0.050, z 0.450 ... 0.601 m; the right one over
x 0.173 ... 0.200, y -0.150 ... 0.250, z 0.449 ... 0.600 m; tool speeds <= 0.041 m/s.

Joint trajectories (500 Hz, 20 s)
---------------------------------
t_k = k / 500 s, k = 0 ... 10000 (N = 10001). The IK follows position and rotation per
sample (``solve_trajectory(..., R_world=...)``, tolerances 1e-5 m, 1e-4 rad, two steps per
sample: achieved < 1e-14 m and < 1e-12 rad), checked against Pinocchio's forward kinematics.
The recorded angles carry encoder noise N(0, (1e-5 rad)^2) and are quantised to 2^-24 rad,
as in Exps 1-2.

Guiding force and torques (the model of data/generate_robot.py)
----------------------------------------------------------------
The left arm is guided in [0, 11] s, the right arm in [9, 20] s (both in [9, 11] s): a push of
10 +- 1.5 N along the arm's own tool velocity plus a lateral push of <= 1.7 N, ramped on and
off over 0.3 s (|F| 8.6 ... 11.0 N in between); F = 0 outside the interval. The external
torques tau_ext = J_p^T F + b + n, b_j ~ U(-0.2, 0.2) N m per arm, n_j ~ N(0, sigma_j^2),
sigma = (0.15, 0.15, 0.1, 0.1, 0.1, 0.05, 0.05) N m. The force estimated back from them (the
damped pseudo-inverse of J_p^T, as ``gpdmp record``) is off by at most 2.6 N on a free arm
and at least 7.8 N on a guided one (outside the ramps): configs/exp3.toml's
``force_threshold = 5.5 N`` with ``hysteresis = 1.5 N`` (on above 5.5 N, off at or below
4 N) leaves margins of 1.4 N (free) and 2.3 N (guided).

Timing defects (drawn per arm)
------------------------------
Stamp jitter clip(N(0, (20 us)^2), +-50 us) (none on sample 0); 10 dropped samples, 3
duplicated ones (written twice) and 2 swapped pairs, in [10, N - 11] and >= 5 samples apart.
Rows: N - 10 + 3 = 9994 per arm.

Joint CSV: ``exp3_{left,right}_joints.csv.gz``
-----------------------------------------------
Header ``t,q1,...,q7,tau_ext1,...,tau_ext7``; t = stamp [s] ``%.4f``, q [rad] ``%.7f`` (the
joints A1 ... A7 of ``load_robot("kuka_lwr4")``), tau_ext [N m] ``%.4f``, in recording order;
gzip level 9, mtime 0, no file name.

Determinism
-----------
The noise comes from ``np.random.default_rng([20, 3])`` (``pose_scenes.SEED``, the scene's
number), drawn per arm (left, then right) in the order push signals, torque bias, torque
noise, encoder noise, stamp jitter, defects. The files are byte-identical on every run of one
machine; on another processor the IK's and numpy's last bits may move a value that sits at a
rounding boundary of its format by one unit of its last digit (tests/test_exp3_data.py).
"""

from __future__ import annotations

import runpy
from collections.abc import Sequence
from pathlib import Path

from gpdmp_cli.testing.files import gzip_bytes, replacing
from gpdmp_cli.testing.pose_scenes import SIDES, exp3, joint_csv_text, teach

# The command line shared by the data generators (``generator_main``).
_GEN = runpy.run_path(str(Path(__file__).resolve().with_name("generate.py")))


def file_name(side: str) -> str:
    """The joint CSV of arm ``side``."""
    return f"exp3_{side}_joints.csv.gz"


def generate(out: Path) -> list[Path]:
    """Write the two joint CSVs of Exp 3 into ``out`` (created if missing)."""
    out.mkdir(parents=True, exist_ok=True)
    arms = teach(exp3())
    paths = []
    for side in SIDES:
        path = out / file_name(side)
        with replacing(path) as staged:
            staged.write_bytes(gzip_bytes(joint_csv_text(arms[side])))
        paths.append(path)
    return paths


def main(argv: Sequence[str] | None = None) -> int:
    return _GEN["generator_main"](generate, __doc__, argv)


if __name__ == "__main__":
    raise SystemExit(main())
