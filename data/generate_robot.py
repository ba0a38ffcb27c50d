"""Generate the raw robot recordings of Exps 1-2: simulated kinesthetic teaching on two KUKA LWR 4+.

Usage::

    python data/generate_robot.py [--out DIR]

writes, into ``DIR`` (default: the directory of this script, i.e. ``data/``), overwriting them:

- ``exp1_left_joints.csv.gz``, ``exp1_right_joints.csv.gz``: Exp 1 as joint-space CSV (gzip,
  4.2 MB each);
- ``exp2_teaching/``: Exp 2 as ONE ROS 2 bag (rosbag2 version 9, MCAP storage with zstd chunk
  compression: ``metadata.yaml`` + ``exp2_teaching.mcap``, 13.2 MB) holding both arms.

Needs numpy, Pinocchio (through ``gpdmp_cli.robot``) and rosbags. The tool paths come from
``data/generate.py`` (``exp_tool_path``, the same ``SEED``), loaded with ``runpy``: the joint
recordings are the same movements as the Cartesian ``exp{1,2}_{left,right}.csv``, as a pair of
real arms would have recorded them. ``simulate_teaching`` is the whole simulation as a pure
function (numbers in, arrays out); the writers only format its output.

The pieces are those of the test fixtures' simulator, ``gpdmp_cli.testing``: the IK along the
tool path (``motion``), the envelope and the push along the motion (``guiding``), the torque
and sensor models (``sensors``), jitter, stamps, log times and defects (``timing``), the CSV and
gzip writers (``files``) and the bag writer (``bags``). This script holds the scenario: the
constants below, the draw order, the file formats and the topics.

Geometry and movement (as ``data/generate.py``; world frame, metres)
---------------------------------------------------------------------
Left arm base at (-0.75, 0, 0), right arm base at (0.75, 0, 0) yawed by pi (the arms face each
other). The tool points (the flanges, tool offset 0) follow::

    S(t)       = (tanh((t - 50)/12) - tanh(-50/12)) / (2 tanh(50/12))
    y(t)       = -0.2 + 0.4 S(t)
    z(t)       = 0.55                          (Exp 1)
               = 0.45 + 0.2 sin(pi S(t))       (Exp 2)
    p_left(t)  = (-0.2, y(t), z(t)),   p_right(t) = (0.2, y(t), z(t))

Both arms move together, 0.4 m apart (the teaching without the object).

Joint trajectories (1 kHz, 100 s)
---------------------------------
Samples t_k = k / 1000 s, k = 0 ... 100000 (N = 100001). Start configuration
``q0 = solve_point(robot, p(0), robot.q_neutral)`` (tool pointing down, as at q_neutral), then
``q_true = solve_trajectory(robot, p, q0, dt=1e-3)`` (damped-least-squares IK holding the start
orientation, tolerance 1e-5 m; the achieved residual is below 1e-11 m). The recorded angles
carry encoder noise and are quantised to the encoder resolution 2^-24 rad (6.0e-8 rad; with the
low mantissa bits zero, the bag's float64 positions compress 2.5 times better)::

    q_k = round((q_true,k + n_q) 2^24) / 2^24,    n_q ~ N(0, (1e-5 rad)^2) i.i.d. per joint

Guiding force (the human's hand at the tool point, world frame)
----------------------------------------------------------------
One arm at a time: the left arm is guided in [a, b] = [0, 55] s, the right arm in [45, 100] s;
outside its interval an arm feels no force (F = 0). With u(t) the unit vector of the tool
velocity dp/dt (the same for both arms)::

    F(t)     = e(t) (m(t) u(t) + d(t) - (d(t) . u(t)) u(t))            [N]
    e(t)     = r((t - a) / 0.3) r((b - t) / 0.3),  r(s) = (1 - cos(pi clip(s, 0, 1))) / 2
    m(t)     = 10 + 1.5 xi_0(t)                                         (8.5 ... 11.5 N)
    d(t)     = 1.0 (xi_1(t), xi_2(t), xi_3(t))                          (lateral push, <= 1.7 N)
    xi_j(t)  = sum_i A_ji sin(2 pi f_ji t + phi_ji) / sum_i A_ji,   i = 1 ... 4   (|xi_j| <= 1)
    A_ji ~ U(0.5, 1),  f_ji ~ U(0.05, 0.5) Hz,  phi_ji ~ U(0, 2 pi)     (drawn per arm)

so e ramps on over the first 0.3 s of the interval and off over its last 0.3 s (raised cosine),
and |F| is 8.5 ... 11.7 N in between. The external joint torques, as the LWR's torque sensors
report them (the CSV's ``tau_ext``; a reader estimates F from them)::

    tau_ext,k = J_p(q_true,k)^T F(t_k) + b + n_tau      [N m]
    J_p       = rows 0-2 of tool_jacobian (d p_tool / dq, LOCAL_WORLD_ALIGNED)
    b_j       ~ U(-0.2, 0.2) N m, drawn once per arm (a constant sensor bias)
    n_tau,j   ~ N(0, sigma_j^2) i.i.d.,  sigma = (0.15, 0.15, 0.1, 0.1, 0.1, 0.05, 0.05) N m

The force estimated back from these torques by the (damped) pseudo-inverse of J_p^T,
F^ = (J_p J_p^T + lambda I)^-1 J_p tau_ext, has a noise std of up to 0.5 N per component (worst
along x, the arm's reach: the smallest singular value of J_p is 0.21 m) and is off by at most
2.5 N over a whole recording (bias and noise), while the guidance gives |F| >= 8.5 N (>= 8 N
estimated): ``[record] force_threshold = 4 N`` with ``hysteresis = 2 N`` (configs/exp*_raw.toml)
separates guided from free samples with margins of >= 1.6 N (free) and >= 6 N (guided).

Timing defects of the joint streams (CSV rows and JointState messages, drawn per arm)
--------------------------------------------------------------------------------------
- stamp jitter: stamp_k = t_k + clip(N(0, (20 us)^2), -50 us, 50 us) for k >= 1, stamp_0 = 0;
- 100 dropped samples (0.1 %, rows missing), 5 duplicated samples (the row or message written
  twice in a row, same stamp and values) and 3 swapped pairs (samples s and s + 1 written in
  the order s + 1, s: the stamps go back once). The defect samples lie in [10, N - 11] and at
  least 5 samples apart, so the first and last samples (start and goal) are always there.
  Rows: N - 100 + 5 = 99906 per arm.

Wrench stream (bag only, 500 Hz, no defects)
--------------------------------------------
Its own clock, started before and stopped after the joint stream: t_w,j = -1.7 ms + j / 500 s,
j = 0 ... 50001 (-1.7 ms ... 100.0003 s, 50002 samples; never on a joint stamp). The
force F(t_w) + N(0, (0.2 N)^2) i.i.d. per component, quantised to 2^-14 N (6.1e-5 N), in the
world frame (``frame_id = "world"``), torque 0.

Joint CSV (Exp 1): ``exp1_{left,right}_joints.csv.gz``
--------------------------------------------------------
Header ``t,q1,...,q7,tau_ext1,...,tau_ext7``, one row per recorded sample in recording order,
``\\n`` line ends; t = stamp [s] ``%.4f`` (starting at 0), q [rad] ``%.7f`` (the joints A1 ... A7
in the order of ``load_robot("kuka_lwr4").joint_names``), tau_ext [N m] ``%.4f``. gzip level 9
with mtime 0 and no file name in the header.

ROS 2 bag (Exp 2): ``exp2_teaching/``
-------------------------------------
Storage ``mcap`` (chunks of about 1 MiB, zstd-compressed), rosbag2 metadata version 9, CDR
serialised with the ROS 2 Humble type store. Topics:

- ``/left/joint_states``, ``/right/joint_states``: ``sensor_msgs/msg/JointState``, 1 kHz less the
  defects (99906 messages each); ``header.stamp`` = T0 + stamp_k, ``frame_id`` empty, ``name`` =
  ``kuka_lwr4_a1 ... kuka_lwr4_a7``, ``position`` = q_k [rad], ``velocity`` = ``effort`` = [];
- ``/left/wrench``, ``/right/wrench``: ``geometry_msgs/msg/WrenchStamped``, 500 Hz (50002 each);
  ``header.stamp`` = T0 + t_w, ``frame_id = "world"``, ``wrench.force`` [N], ``wrench.torque`` 0.

T0 = 1475996400 s (2016-10-09 07:00:00 UTC, an epoch stamp as a live recording has; readers
subtract the first stamp). The bag's log (receive) time of a message is its stamp plus a
latency (0.4 ms joint states, 0.5 ms wrenches), made strictly increasing per topic (at least
1 us after the previous message: a duplicated or swapped message arrives after its
predecessor, so the header stamps, not the log times, show the defects). Messages are written
in the order of their log times.

Determinism
-----------
All noise comes from ``np.random.default_rng([SEED, 10 + number])`` (``SEED`` of
``data/generate.py``), drawn in a fixed order (left arm, then right; per arm: force parameters,
torque bias, torque noise, encoder noise, stamp jitter, defects, wrench noise): the same
arrays on every run. The CSV.gz files
are byte-identical on every run (fixed formats, gzip mtime 0; on another machine only a
different zlib could change the compressed bytes, not the text). The bag's content (topics,
stamps, message bytes) is deterministic; its files (MCAP from rosbags' writer, metadata.yaml)
came out byte-identical in every run so far (the MCAP header names the rosbags version), but
only the content is promised.
"""

from __future__ import annotations

import functools
import math
import runpy
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gpdmp_cli.robot import load_robot
from gpdmp_cli.robot.force import tool_jacobians
from gpdmp_cli.testing.bags import JOINT_STATE, WRENCH_STAMPED, Stream, write_bag
from gpdmp_cli.testing.files import csv_text as table_csv_text
from gpdmp_cli.testing.files import gzip_bytes, joint_csv_columns, replacing
from gpdmp_cli.testing.guiding import PushModel, SineSignals, push_force
from gpdmp_cli.testing.motion import follow_tool_path
from gpdmp_cli.testing.sensors import external_torques, read_sensor
from gpdmp_cli.testing.timing import Defects, jittered, log_times_ns, stamps_ns

_GEN = runpy.run_path(str(Path(__file__).resolve().with_name("generate.py")))
exp_tool_path = _GEN["exp_tool_path"]
SEED: int = _GEN["SEED"]

ROBOT = "kuka_lwr4"
RATE = 1000  # joint sampling rate [Hz]
DURATION = 100.0  # [s]
N_SAMPLES = int(DURATION * RATE) + 1  # 100001
SIDES = ("left", "right")
BASES = {
    "left": (-0.75, 0.0, 0.0, 0.0, 0.0, 0.0),
    "right": (0.75, 0.0, 0.0, 0.0, 0.0, math.pi),
}
TOOL_X = {"left": -0.2, "right": 0.2}  # [m]
GUIDED = {"left": (0.0, 55.0), "right": (45.0, 100.0)}  # [s]

PUSH = PushModel(
    mean=10.0,  # [N] along the velocity
    variation=1.5,  # [N] amplitude of the smooth magnitude variation
    lateral=1.0,  # [N] amplitude per component of the lateral push
    ramp=0.3,  # [s] raised-cosine ramps on and off
    n_sines=4,  # sinusoids per smooth random signal xi_j
    freq=(0.05, 0.5),  # [Hz]
)
FORCE_RAMP = PUSH.ramp

Q_NOISE = 1e-5  # [rad] encoder noise std
Q_STEP = 2.0**-24  # [rad] encoder resolution
TAU_NOISE = (0.15, 0.15, 0.1, 0.1, 0.1, 0.05, 0.05)  # [N m] torque sensor noise std per joint
TAU_BIAS = 0.2  # [N m] half-width of the uniform per-joint bias

JITTER = 20e-6  # [s] stamp jitter std
JITTER_MAX = 50e-6  # [s] clip
N_DROPPED = round(0.001 * N_SAMPLES)  # 100
N_DUPLICATED = 5
N_SWAPPED = 3

WRENCH_RATE = 500  # [Hz]
WRENCH_START = -1.7e-3  # [s] first wrench sample (clock phase 0.3 ms against the joints)
WRENCH_NOISE = 0.2  # [N] std per component
WRENCH_STEP = 2.0**-14  # [N] resolution

T0_NS = 1_475_996_400 * 10**9  # header stamp of t = 0: 2016-10-09 07:00:00 UTC [ns]
LATENCY_JOINTS_NS = 400_000  # log time - header stamp [ns]
LATENCY_WRENCH_NS = 500_000
MIN_GAP_NS = 1_000  # log times strictly increasing per topic by at least this [ns]

BAG_NAME = "exp2_teaching"
T_FMT, Q_FMT, TAU_FMT = "%.4f", "%.7f", "%.4f"
DECIMALS = (4, 7, 4)  # of T_FMT, Q_FMT, TAU_FMT: the values are rounded to them first


@dataclass(frozen=True, eq=False)
class Teaching:
    """One arm's simulated kinesthetic teaching (N = N_SAMPLES samples at 1 kHz).

    t (N,) nominal sample times [s]; stamp (N,) recorded stamps [s] (jittered); p (N, 3) tool
    path [m, world]; q_true (N, 7) IK joint angles [rad]; q (N, 7) recorded angles (noise,
    quantised) [rad]; force_true (N, 3) guiding force F(t_k) [N, world]; tau_ext (N, 7)
    recorded external joint torques [N m]; tau_bias (7,) their constant bias [N m]; guided (N,)
    t_k in the arm's guided interval; dropped, duplicated, swapped: sample indices of the
    defects (swapped s: s and s + 1 are written as s + 1, s); order (M,): the sample index of
    each recorded row/message, in recording order. Wrench stream: wrench_t (W,) [s],
    wrench_force (W, 3) recorded [N], wrench_force_true (W, 3) F(wrench_t) [N].
    """

    side: str
    t: np.ndarray
    stamp: np.ndarray
    p: np.ndarray
    q_true: np.ndarray
    q: np.ndarray
    force_true: np.ndarray
    tau_ext: np.ndarray
    tau_bias: np.ndarray
    guided: np.ndarray
    dropped: np.ndarray
    duplicated: np.ndarray
    swapped: np.ndarray
    order: np.ndarray
    wrench_t: np.ndarray
    wrench_force: np.ndarray
    wrench_force_true: np.ndarray


def sample_times() -> np.ndarray:
    """t_k = k / RATE [s], k = 0 ... N_SAMPLES - 1."""
    return np.arange(N_SAMPLES) / RATE


def tool_path(t: np.ndarray, number: int, side: str) -> tuple[np.ndarray, np.ndarray]:
    """Tool-point position (T, 3) [m] and velocity (T, 3) [m/s] of one arm (world frame)."""
    yz, vyz = exp_tool_path(t, zy=number == 2)
    p = np.column_stack([np.full(t.shape, TOOL_X[side]), yz])
    v = np.column_stack([np.zeros(t.shape), vyz])
    return p, v


def _readonly(*arrays: np.ndarray) -> tuple[np.ndarray, ...]:
    for a in arrays:
        a.setflags(write=False)
    return arrays


@functools.lru_cache(maxsize=4)
def kinematics(number: int, side: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(t (N,), p (N, 3), q_true (N, 7), J_p (N, 3, 7)) of one arm: the noise-free part of the
    simulation (no randomness; cached, read-only)."""
    robot = load_robot(ROBOT, BASES[side])
    t = sample_times()
    p, _ = tool_path(t, number, side)
    q = follow_tool_path(robot, p, 1.0 / RATE, f"exp{number} {side}")
    return _readonly(t, p, q, tool_jacobians(robot, q))  # type: ignore[return-value]


def guidance_force(t: np.ndarray, number: int, side: str, signals: SineSignals) -> np.ndarray:
    """F(t) (T, 3) [N, world] of the module docstring: 0 outside the arm's guided interval."""
    _, v = tool_path(t, number, side)
    return push_force(t, v, [GUIDED[side]], PUSH, signals)


def simulate_arm(number: int, side: str, rng: np.random.Generator) -> Teaching:
    """One arm's teaching of Exp ``number`` (1 or 2); draws from ``rng`` in a fixed order."""
    t, p, q_true, jp = kinematics(number, side)
    signals = PUSH.draw_signals(rng)
    force = guidance_force(t, number, side, signals)
    tau_bias = rng.uniform(-TAU_BIAS, TAU_BIAS, 7)
    tau_ext = external_torques(jp, force, rng, np.asarray(TAU_NOISE), bias=tau_bias)
    q = read_sensor(q_true, rng, Q_NOISE, Q_STEP)
    stamp = jittered(t, rng, JITTER, JITTER_MAX)
    defects = Defects.draw(rng, t.size, N_DROPPED, N_DUPLICATED, N_SWAPPED)
    n_w = round(DURATION * WRENCH_RATE) + 2  # brackets [0, DURATION]
    wrench_t = WRENCH_START + np.arange(n_w) / WRENCH_RATE
    wrench_true = guidance_force(wrench_t, number, side, signals)
    a, b = GUIDED[side]
    return Teaching(
        side=side,
        t=t,
        stamp=stamp,
        p=p,
        q_true=q_true,
        q=q,
        force_true=force,
        tau_ext=tau_ext,
        tau_bias=tau_bias,
        guided=(t >= a) & (t <= b),
        dropped=defects.dropped,
        duplicated=defects.duplicated,
        swapped=defects.swapped,
        order=defects.order(t.size),
        wrench_t=wrench_t,
        wrench_force=read_sensor(wrench_true, rng, WRENCH_NOISE, WRENCH_STEP),
        wrench_force_true=wrench_true,
    )


def make_rng(number: int) -> np.random.Generator:
    """The generator's random stream of Exp ``number``."""
    return np.random.default_rng([SEED, 10 + number])


def simulate_teaching(number: int, rng: np.random.Generator) -> dict[str, Teaching]:
    """Both arms' teaching of Exp ``number`` (1: along y, 2: arc in zy): left, then right."""
    if number not in (1, 2):
        raise ValueError(f"number must be 1 or 2, got {number!r}")
    return {side: simulate_arm(number, side, rng) for side in SIDES}


def csv_text(teaching: Teaching) -> str:
    """The joint CSV of one arm (header and rows in recording order, fixed formats)."""
    o = teaching.order
    d_t, d_q, d_tau = DECIMALS
    cols = [
        np.round(teaching.stamp[o], d_t)[:, None],
        np.round(teaching.q[o], d_q),
        np.round(teaching.tau_ext[o], d_tau),
    ]
    table = np.hstack(cols) + 0.0  # + 0.0: no "-0.0000"
    formats = [T_FMT] + [Q_FMT] * 7 + [TAU_FMT] * 7
    return table_csv_text(joint_csv_columns(7), table, formats)


def csv_gz_bytes(teaching: Teaching) -> bytes:
    """``csv_text`` gzip-compressed (level 9, mtime 0, no file name): deterministic bytes."""
    return gzip_bytes(csv_text(teaching))


def write_exp1(out: Path) -> list[Path]:
    """Exp 1 as joint CSV: ``exp1_left_joints.csv.gz``, ``exp1_right_joints.csv.gz``."""
    paths = []
    for side, teaching in simulate_teaching(1, make_rng(1)).items():
        path = out / f"exp1_{side}_joints.csv.gz"
        with replacing(path) as staged:
            staged.write_bytes(csv_gz_bytes(teaching))
        paths.append(path)
    return paths


def bag_streams(teachings: dict[str, Teaching]) -> list[Stream]:
    """The bag's four topics, joint states (left, right) then wrenches (left, right), each in
    recording order with its header stamps and log times."""
    names = load_robot(ROBOT).joint_names
    streams = []
    for side in SIDES:
        tc = teachings[side]
        ns = stamps_ns(tc.stamp[tc.order], T0_NS)
        log = log_times_ns(ns, LATENCY_JOINTS_NS, MIN_GAP_NS)
        streams.append(
            Stream(f"/{side}/joint_states", JOINT_STATE, ns, log, tc.q[tc.order], names=names)
        )
    for side in SIDES:
        tc = teachings[side]
        ns = stamps_ns(tc.wrench_t, T0_NS)
        log = log_times_ns(ns, LATENCY_WRENCH_NS, MIN_GAP_NS)
        streams.append(
            Stream(f"/{side}/wrench", WRENCH_STAMPED, ns, log, tc.wrench_force, frame_id="world")
        )
    return streams


def write_exp2(out: Path) -> Path:
    """Exp 2 as one ROS 2 bag ``exp2_teaching/`` (replaced if present)."""
    streams = bag_streams(simulate_teaching(2, make_rng(2)))
    return write_bag(
        out / BAG_NAME,
        streams,
        storage="mcap",
        compression="zstd",
        custom_data={"generator": "data/generate_robot.py"},
    )


def generate(out: Path) -> list[Path]:
    """Write the Exp 1 CSVs and the Exp 2 bag into ``out`` (created if missing)."""
    out.mkdir(parents=True, exist_ok=True)
    return [*write_exp1(out), write_exp2(out)]


def main(argv: Sequence[str] | None = None) -> int:
    return _GEN["generator_main"](generate, __doc__, argv)


if __name__ == "__main__":
    raise SystemExit(main())
