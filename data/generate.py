"""Generate the bundled recordings of gpdmp (Sims 1-3 and Exps 1-2 of Fanger et al., IROS 2016).

Usage::

    python data/generate.py [--out DIR]

writes the CSV files below into ``DIR`` (default: the directory of this script, i.e. ``data/``),
overwriting them. Only numpy is needed. The output is deterministic: the same bytes on every run
(the noise comes from ``np.random.default_rng`` seeded with the constant ``SEED`` and the scenario
number; every number is written with a fixed format).

File format
-----------
One CSV per agent: a header row, then one row per sample, comma-separated, ``\\n`` line ends.
Columns: ``t`` [s], the position ``x`` (1-D) or ``x,y`` (2-D) [position units, arbitrary like the
paper's], and, where the scenario has them, the external force ``f`` (1-D) or ``fx,fy`` (2-D) [N]
that a human would exert while guiding the arm ("teaching"). ``gpdmp record`` keeps a sample as
training data while the force norm exceeds ``[record] force_threshold`` (1 N in the bundled
configs). All recordings are sampled at 100 Hz over t = k / 100 s, k = 0 ... 10000 (t in [0, 100] s,
10001 samples); the bundled configs downsample them to 10 Hz (Sim 1: 5 Hz). Positions are
analytic and noise-free (hence ``smooth_window = 0`` in the configs); only the forces carry noise.
Formats: t ``%.2f``, positions ``%.6f``, forces ``%.4f``.

Force model (Sims 2 and 3): while an agent is taught, the force is 5 N (along the agent's velocity
in 2-D) plus noise; otherwise it is 0 N plus noise. The noise is i.i.d. uniform in [-0.2, 0.2] N
per component, so taught samples have |f| >= 4.7 N and untaught ones |f| <= 0.29 N: the 1 N
threshold separates them without ambiguity. Interval bounds are on the 100 Hz sample grid and
closed (t = 35.00 s belongs to [0, 35]).

Sim 1 -- one agent, 1-D, no force column (every sample is training data): ``sim1.csv``
----------------------------------------------------------------------------------------
A goal-directed movement from x = 20 to x = 200 with an overshoot, so that it is not the response
of the DMP's spring-damper alone::

    S(t) = (tanh((t - 40)/7) - tanh(-40/7)) / (tanh(60/7) - tanh(-40/7))   (S(0) = 0, S(100) = 1)
    B(t) = exp(-(t - 55)^2 / (2 * 7^2))                                     (Gaussian bump)
    x(t) = 20 + 180 S(t) + 30 B(t)

The maximum is x = 227.9 at t = 55.9 s (28 units beyond the goal), the peak speed 13.8 units/s. It
starts and ends at rest to within 6e-4 units/s (the residual slope of tanh at +-5.7 widths). With
Table I's gains (alpha = 0.1, beta = 0.025, tau = 1) the DMP forcing targets
f = tau^2 xdd - alpha (beta (g - x) - tau xd) lie in [-0.7, 2.2] (order 1), f(0) = -0.45.

Sim 2 -- two agents, 1-D, the paper's equations: ``sim2_agent1.csv``, ``sim2_agent2.csv``
-------------------------------------------------------------------------------------------
::

    x1(t) = 200 + 100 tanh((t - 50)/10)
    x2(t) = 300 + 100 tanh((t - 50)/10)      (x2 - x1 = d12 = 100 at all times)

Force column ``f``. Agent 1 is taught in [0, 35] s and [65, 100] s, agent 2 in [28, 72] s. So
agent 1 has a 30 s gap (35, 65) in the middle of the transition, agent 2 has 28 s gaps at the
start [0, 28) and at the end (72, 100], the taught intervals overlap in [28, 35] and [65, 72], and
at every sample at least one agent is taught: the knowledge moves from agent 1 to agent 2 and back.

Sim 3 -- three agents, 2-D: ``sim3_agent1.csv``, ``sim3_agent2.csv``, ``sim3_agent3.csv``
--------------------------------------------------------------------------------------------
An equilateral triangle (circumradius R = 100, side R sqrt(3) = 173.2) in the xy-plane rotates
about its centre by 120 degrees (counter-clockwise) while the centre translates along x by 500::

    c(t)      = (500 P(t) / 90, 0)
    P(t)      = t/2 - (5/pi) sin(pi t/10)                 for 0 <= t <= 10   (cosine speed ramp)
              = t - 5                                     for 10 <= t <= 90  (constant speed)
              = 90 - P(100 - t)                           for 90 <= t <= 100 (cosine speed ramp)
    theta(t)  = pi/2 + (2 pi / 3) m(t / 100),  m(u) = 10 u^3 - 15 u^4 + 6 u^5   (minimum jerk)
    p_i(t)    = c(t) + R (cos(theta(t) + phi_i), sin(theta(t) + phi_i)),  phi_i = 2 pi (i - 1)/3

The centre speed is (500/90) (1 - cos(pi t/10))/2 on the first ramp, 500/90 = 5.56 units/s in the
middle and mirrored on the last ramp, so every agent starts and ends exactly at rest. Agent 1
starts at the top (0, 100), agent 2 at (-86.6, -50), agent 3 at (86.6, -50). Force columns
``fx,fy``: 5 N along the agent's analytic velocity (along +x where the velocity is zero, i.e. at
t = 0 and t = 100) plus noise. Agents 1 and 2 are taught over the whole motion [0, 100] s; agent 3
only in [0, 5] s and [95, 100] s (its start and goal), so it has no data for 90 s.

Exp 1 / Exp 2 -- two KUKA LWR 4+ arms carrying a 0.4 m object: the tool paths
-----------------------------------------------------------------------------
``exp_tool_path`` below defines the movement; ``data/generate_robot.py`` simulates the
kinesthetic teaching of it on the two arm models and writes the raw robot logs.
The arms stand facing each other (bases at x = -0.75 m and x = +0.75 m, the right one yawed by pi,
see ``configs/exp1.toml``); their tool points keep x = -0.2 m and x = +0.2 m (the 0.4 m object
between them) and move together. Positions in metres, world frame::

    S(t)   = (tanh((t - 50)/12) - tanh(-50/12)) / (2 tanh(50/12))     (S(0) = 0, S(100) = 1)
    y(t)   = -0.2 + 0.4 S(t)                                           (Exp 1 and Exp 2)
    z(t)   = 0.55                                                      (Exp 1: along y only)
    z(t)   = 0.45 + 0.2 sin(pi S(t))                                   (Exp 2: an arc in zy)

Kinesthetic teaching without the object, one part of the movement on each arm: the human guides
the left arm in [0, 55] s and the right arm in [45, 100] s, so each arm's training data cover
about half of the movement and the two overlap in [45, 55] s.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

SEED = 20161009  # IROS 2016; combined with the scenario number for each scenario's noise
RATE = 100  # recording rate [Hz]
DURATION = 100.0  # [s]
N_SAMPLES = int(DURATION * RATE) + 1  # 10001: t = 0.00, 0.01, ..., 100.00
FORCE = 5.0  # teaching force [N]
NOISE = 0.2  # half-width of the uniform force noise [N]

T_FMT = "%.2f"
X_FMT = "%.6f"
F_FMT = "%.4f"


def sample_times() -> tuple[np.ndarray, np.ndarray]:
    """The integer sample indices k and the times t = k / RATE [s]."""
    k = np.arange(N_SAMPLES)
    return k, k / RATE


def taught(k: np.ndarray, intervals: Sequence[tuple[float, float]]) -> np.ndarray:
    """Bool mask of the samples inside any of the closed time intervals [a, b] (in s)."""
    mask = np.zeros(k.shape, dtype=bool)
    for a, b in intervals:
        mask |= (k >= round(a * RATE)) & (k <= round(b * RATE))
    return mask


def force_noise(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    """I.i.d. uniform noise in [-NOISE, NOISE] N."""
    return rng.uniform(-NOISE, NOISE, size=shape)


def write_csv(
    path: Path, header: Sequence[str], columns: Sequence[np.ndarray], fmts: Sequence[str]
) -> None:
    """Write columns as CSV with fixed formats; rounding first avoids "-0.000000"."""
    rows = []
    cleaned = []
    for col, fmt in zip(columns, fmts, strict=True):
        decimals = int(fmt[2:-1])  # "%.6f" -> 6
        cleaned.append(np.round(np.asarray(col, dtype=float), decimals) + 0.0)
    line_fmt = ",".join(fmts)
    for row in zip(*(c.tolist() for c in cleaned), strict=True):
        rows.append(line_fmt % row)
    with open(path, "w", encoding="ascii", newline="\n") as fh:
        fh.write(",".join(header) + "\n")
        fh.write("\n".join(rows) + "\n")


def sim1(out: Path) -> list[Path]:
    """Sim 1: one agent, 1-D tanh transition 20 -> 200 with a Gaussian overshoot bump."""
    _, t = sample_times()
    lo, hi = math.tanh(-40.0 / 7.0), math.tanh(60.0 / 7.0)
    s = (np.tanh((t - 40.0) / 7.0) - lo) / (hi - lo)
    bump = np.exp(-((t - 55.0) ** 2) / (2.0 * 7.0**2))
    x = 20.0 + 180.0 * s + 30.0 * bump
    path = out / "sim1.csv"
    write_csv(path, ["t", "x"], [t, x], [T_FMT, X_FMT])
    return [path]


def sim2(out: Path) -> list[Path]:
    """Sim 2: two agents, 1-D, the paper's tanh pair; teaching split with gaps and overlaps."""
    rng = np.random.default_rng([SEED, 2])
    k, t = sample_times()
    base = 100.0 * np.tanh((t - 50.0) / 10.0)
    agents = [
        (200.0 + base, [(0.0, 35.0), (65.0, 100.0)]),
        (300.0 + base, [(28.0, 72.0)]),
    ]
    paths = []
    for i, (x, intervals) in enumerate(agents, start=1):
        f = np.where(taught(k, intervals), FORCE, 0.0) + force_noise(rng, t.shape)
        path = out / f"sim2_agent{i}.csv"
        write_csv(path, ["t", "x", "f"], [t, x, f], [T_FMT, X_FMT, F_FMT])
        paths.append(path)
    return paths


def _ramp_distance(t: np.ndarray) -> np.ndarray:
    """P(t) of the docstring for 0 <= t <= 10: integral of (1 - cos(pi t / 10)) / 2."""
    return t / 2.0 - (5.0 / math.pi) * np.sin(math.pi * t / 10.0)


def sim3_centre(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Centre x-position c_x(t) and its speed [units, units/s]: 500 units, cosine ramps of 10 s."""
    speed = 500.0 / 90.0
    p = np.where(
        t <= 10.0,
        _ramp_distance(np.minimum(t, 10.0)),
        np.where(t <= 90.0, t - 5.0, 90.0 - _ramp_distance(np.minimum(100.0 - t, 10.0))),
    )
    r = np.where(
        t <= 10.0,
        (1.0 - np.cos(math.pi * t / 10.0)) / 2.0,
        np.where(t <= 90.0, 1.0, (1.0 - np.cos(math.pi * (100.0 - t) / 10.0)) / 2.0),
    )
    return speed * p, speed * r


def sim3_angle(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotation angle theta(t) [rad] and its rate [rad/s]: 120 degrees, minimum-jerk profile."""
    u = t / DURATION
    m = 10.0 * u**3 - 15.0 * u**4 + 6.0 * u**5
    md = (30.0 * u**2 - 60.0 * u**3 + 30.0 * u**4) / DURATION
    turn = 2.0 * math.pi / 3.0
    return math.pi / 2.0 + turn * m, turn * md


def sim3(out: Path) -> list[Path]:
    """Sim 3: rotating, translating equilateral triangle; agent 3 taught only at start and goal."""
    rng = np.random.default_rng([SEED, 3])
    k, t = sample_times()
    radius = 100.0
    cx, cxd = sim3_centre(t)
    theta, thetad = sim3_angle(t)
    teach = [[(0.0, 100.0)], [(0.0, 100.0)], [(0.0, 5.0), (95.0, 100.0)]]
    paths = []
    for i, intervals in enumerate(teach, start=1):
        a = theta + 2.0 * math.pi * (i - 1) / 3.0
        x = cx + radius * np.cos(a)
        y = radius * np.sin(a)
        vx = cxd - radius * thetad * np.sin(a)
        vy = radius * thetad * np.cos(a)
        speed = np.hypot(vx, vy)
        moving = speed > 1e-9
        ux = np.where(moving, vx / np.where(moving, speed, 1.0), 1.0)
        uy = np.where(moving, vy / np.where(moving, speed, 1.0), 0.0)
        mag = np.where(taught(k, intervals), FORCE, 0.0)
        noise = force_noise(rng, (t.size, 2))
        fx = mag * ux + noise[:, 0]
        fy = mag * uy + noise[:, 1]
        path = out / f"sim3_agent{i}.csv"
        write_csv(
            path,
            ["t", "x", "y", "fx", "fy"],
            [t, x, y, fx, fy],
            [T_FMT, X_FMT, X_FMT, F_FMT, F_FMT],
        )
        paths.append(path)
    return paths


def exp_tool_path(t: np.ndarray, zy: bool) -> tuple[np.ndarray, np.ndarray]:
    """(y, z) of both tool points [m] and their velocity (T, 2) [m/s] for Exp 1 / Exp 2."""
    w = 12.0
    norm = 2.0 * math.tanh(50.0 / w)
    S = (np.tanh((t - 50.0) / w) - math.tanh(-50.0 / w)) / norm
    Sd = (1.0 - np.tanh((t - 50.0) / w) ** 2) / (w * norm)
    y = -0.2 + 0.4 * S
    yd = 0.4 * Sd
    if zy:
        z = 0.45 + 0.2 * np.sin(math.pi * S)
        zd = 0.2 * math.pi * np.cos(math.pi * S) * Sd
    else:
        z = np.full_like(t, 0.55)
        zd = np.zeros_like(t)
    return np.column_stack([y, z]), np.column_stack([yd, zd])


def generate(out: Path) -> list[Path]:
    """Write every scenario's CSV files into ``out`` (created if missing); return their paths."""
    out.mkdir(parents=True, exist_ok=True)
    return sim1(out) + sim2(out) + sim3(out)


def _size(path: Path) -> int:
    """The size of the file ``path`` [bytes], or the sum of its files' for a folder (a bag)."""
    if path.is_dir():
        return sum(p.stat().st_size for p in path.rglob("*") if p.is_file())
    return path.stat().st_size


def generator_main(
    generate: Callable[[Path], list[Path]], doc: str | None, argv: Sequence[str] | None
) -> int:
    """The command line of a data generator (this one, ``generate_robot.py`` and
    ``generate_exp3.py``, which load it with ``runpy``): ``[--out DIR]`` (default: ``data/``),
    ``generate(DIR)``, then a line ``wrote PATH (SIZE bytes)`` per path it returns; the
    description is the first line of ``doc`` (the script's docstring)."""
    parser = argparse.ArgumentParser(description=(doc or "").splitlines()[0])
    parser.add_argument(
        "--out",
        type=Path,
        default=Path(__file__).resolve().parent,
        help="output directory (default: the directory of this script, data/)",
    )
    args = parser.parse_args(argv)
    for path in generate(args.out):
        print(f"wrote {path} ({_size(path)} bytes)")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    return generator_main(generate, __doc__, argv)


if __name__ == "__main__":
    raise SystemExit(main())
