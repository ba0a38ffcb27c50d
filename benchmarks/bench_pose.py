"""Benchmark: the tool's orientation (issue 20): accuracy against a Cartesian DMP, and its costs.

    python benchmarks/bench_pose.py [--repeats N] [--fit-repeats N] [--base CHECKOUT] [--pairs N]

Every number is measured in this run and printed beside its target; a final list says which
targets are met. BLAS runs on one thread (set before numpy is imported): on this 2-core
machine competing BLAS threads distort timings, and a control loop owns one core anyway.
Times are medians (min-max in brackets) of N runs after a warm-up run that loads numba's
cache (its time is excluded); absolute times vary by up to 2x from run to run on a shared
machine, ratios within one run less so. The 1-minute load average is printed with each part.

1. The held-out free tool (``benchmarks/pose_task_data.py``'s free_tool.csv: 4 s at 200 Hz,
   a 0.3 m reach with a 120 deg turn and a +-8 deg wobble; 0.1 mm and 0.05 deg noise) against
   movement_primitives' ``CartesianDMP`` (50 weights per dimension, its default gains
   alpha_y = 25, beta_y = 6.25, dt = 1 ms; ``imitate`` on the recorded x, y, z, qw, qx, qy,
   qz, ``configure`` with the first and last recorded samples, ``open_loop`` over its
   execution time, the duration). gpdmp: ``gpdmp record`` + ``gpdmp train`` with the
   defaults (``pipeline.record.record_files``, ``pipeline.train.train_team``), replayed by
   ``core.team.replay.replay`` for its default 1.5 x the duration. RMSEs at the
   demonstration's sample times over 1.0 x its duration (both replays run at 1 ms, so the
   samples coincide): the orientation angle [deg] and position distance [mm] of each against
   the recorded samples; of gpdmp also against what it trained on (the model's
   demonstration: the smoothed rotation coordinates and positions); of both against the
   noise-free motion (``testing.free_tool``), for scale. Goal errors at each replay's end
   against its own goal. Fit: gpdmp ``train_team``, movement_primitives construction +
   ``imitate`` + ``configure``; replay: gpdmp ``replay`` (the rollout and its metrics),
   movement_primitives ``open_loop``. Two lines say where each DMP's goal sits: how far
   gpdmp's trained orientation ends from the goal orientation its replay converges to, and
   how far CartesianDMP strays from its goal when run on past its execution time.
   Then ``gpdmp replay --goal tool=x,y,z,qw,qx,qy,qz`` (``pipeline.replay.replay_files``)
   with the goal orientation turned 30 deg about the world z axis, and the same pipeline on
   free_tool_flipped.csv (the quaternions of a random half of the rows negated).
2. The compiled cooperative rollout (``core.team.rollout.rollout_packed``, RK4 at the model's
   dt, the model's duration) per agent and control step, on packed teams: Exp 3 with
   orientation and its pose link (6 state dims per agent), the same team with the link made
   a displacement link (6 dims, no tool frames), Exp 3 trained with [dmp] orientation = "off"
   (3 dims, displacement link), Exp 2 (3 dims). The packed inputs are those of
   ``core.team.replay.replay``; the benchmark checks that its rollout equals replay's. Beside
   it, the whole ``replay`` per agent and control step (the kernel, the quaternions of the
   rotation coordinates, the metrics): what ``gpdmp replay`` prints as "us per agent-step".
3. The 6-D IK of Exp 3's two arms along the Exp 3 replay (``robot.ik.solve_trajectory`` per
   arm, one after the other), with [ik] orientation "taught" (R_world from the replay's
   quaternions) and "hold"; per control step for both arms. ``robot.arms.solve_arms`` (the
   arms in threads, with the forward kinematics sweep) as it runs in ``gpdmp replay``.
4. The whole ``gpdmp replay MODEL --rerun none`` of Exp 2 in fresh processes, this checkout
   against ``--base CHECKOUT`` (the code before issue 20, e.g. made by
   ``git worktree add ../gpdmp_base 45cebcc``; skipped without it): each checkout records and
   trains its own model from its own configs/exp2.toml (PYTHONPATH picks the code), one
   replay warms numba's cache, then N pairs run interleaved (the order alternating), and the
   ratios now / before are taken pair by pair: wall, and with /usr/bin/time (GNU time) the
   child's CPU seconds and peak RSS, and the simulation and IK seconds the command prints.
   The two replay.h5 files are compared too.
"""

from __future__ import annotations

import os

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_v] = "1"

import argparse
import dataclasses
import math
import re
import statistics
import subprocess
import sys
import tempfile
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

_HERE = Path(__file__).resolve().parent
if sys.path[:1] != [str(_HERE)]:
    sys.path.insert(0, str(_HERE))  # pose_task_data, beside this script

from pose_task_data import write_free_tool  # beside this script, after the BLAS settings

import gpdmp_cli
from gpdmp_cli.config import Config, load_config
from gpdmp_cli.config.parse import config_from_text
from gpdmp_cli.core.demos.quaternion import (
    matrix_from_quat,
    multiply,
    normalised,
    quat_from_matrix,
    rotation_angle,
)
from gpdmp_cli.core.dmp.orientation import coordinates
from gpdmp_cli.core.team.model import TeamModel
from gpdmp_cli.core.team.replay import ReplayResult, replay
from gpdmp_cli.core.team.rollout import (
    AgentDynamics,
    PackedTeam,
    pack_team,
    rollout_packed,
    warm_up,
)
from gpdmp_cli.io.demos import read_demos
from gpdmp_cli.io.model import read_model
from gpdmp_cli.pipeline.bundled import bundled_config
from gpdmp_cli.pipeline.record import record_files
from gpdmp_cli.pipeline.replay import ReplayOptions, replay_files
from gpdmp_cli.pipeline.train import train_files, train_team
from gpdmp_cli.robot.arms import solve_arms
from gpdmp_cli.robot.ik import IKResult, solve_point, solve_trajectory
from gpdmp_cli.robot.models import load_robot
from gpdmp_cli.testing import free_tool

#: The repository this script belongs to (benchmarks/bench_pose.py -> the root).
REPO = _HERE.parent
DT = 1e-3  # [s] movement_primitives' step, = gpdmp's default control step
MP_WEIGHTS = 50  # movement_primitives' weights per dimension
NEW_GOAL_TURN = 30.0  # [deg] the new goal orientation, about the world z axis


@dataclass(frozen=True)
class Check:
    """One target: ``value`` [unit] against ``limit``, met when value <= limit (or >= with
    ``at_least``)."""

    name: str
    value: float
    limit: float
    unit: str = ""
    at_least: bool = False

    @property
    def met(self) -> bool:
        return self.value >= self.limit if self.at_least else self.value <= self.limit

    def line(self) -> str:
        op = ">=" if self.at_least else "<="
        verdict = "met" if self.met else "NOT MET"
        return f"{self.name}: {self.value:.4g} {self.unit} (target {op} {self.limit:g}): {verdict}"


def timed(fn: Callable[[], Any], repeats: int) -> tuple[list[float], Any]:
    """Wall times [s] of ``repeats`` calls of fn (after the caller's warm-up), the last result."""
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return times, out


def spread(times: Sequence[float], scale: float = 1.0, fmt: str = ".3g") -> str:
    """'median (min-max)' of times x scale."""
    med, lo, hi = (scale * v for v in (statistics.median(times), min(times), max(times)))
    return f"{med:{fmt}} ({lo:{fmt}}-{hi:{fmt}})"


def load_line(part: str) -> None:
    print(f"\n== {part} (load average {os.getloadavg()[0]:.2f})")


def deg_rms(qa: np.ndarray, qb: np.ndarray) -> float:
    """RMS angle [deg] between two series of quaternions (T, 4)."""
    return float(np.degrees(np.sqrt(np.mean(rotation_angle(qa, qb) ** 2))))


def mm_rms(xa: np.ndarray, xb: np.ndarray) -> float:
    """RMS distance [mm] between two series of positions (T, 3) [m]."""
    return float(1e3 * np.sqrt(np.mean(np.sum((xa - xb) ** 2, axis=1))))


def at_times(t: np.ndarray, td: np.ndarray) -> np.ndarray:
    """Indices of t (a 1 ms grid) at the demonstration's times td, which lie on it."""
    k = np.rint(td / (t[1] - t[0])).astype(np.int64)
    if np.max(np.abs(t[k] - td)) > 1e-9:
        raise RuntimeError("the demonstration's samples are not on the replay's time grid")
    return k


# -- 1. the free tool -------------------------------------------------------------------------


@dataclass(frozen=True)
class Fitted:
    """One method's replay of the free tool: t (T,) [s], x (T, 3) [m], quat (T, 4); its goal
    position (3,) [m] and orientation (4,); fit and replay times [s] (each repeat)."""

    t: np.ndarray
    x: np.ndarray
    quat: np.ndarray
    goal_x: np.ndarray
    goal_q: np.ndarray
    fit_s: list[float]
    replay_s: list[float]


def recorded(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """t (T,) [s] and Y (T, 7) = x, y, z [m], qw, qx, qy, qz (normalised) of a free-tool CSV."""
    table = np.loadtxt(path, delimiter=",", skiprows=1)
    return table[:, 0], np.column_stack([table[:, 1:4], normalised(table[:, 4:8])])


def gpdmp_free_tool(cfg: Config, d: Path, fit_repeats: int, repeats: int) -> tuple[Fitted, Any]:
    """gpdmp record + train (timed: train_team) + replay (timed) of the free tool; the
    Fitted and the trained agent. Writes demos.h5 and model.h5 into d."""
    record_files(cfg, d / "demos.h5")
    demos = read_demos(d / "demos.h5").demos
    train_team(cfg, demos)  # warm-up: numba's cache of the GP kernels
    fit_s, _ = timed(lambda: train_team(cfg, demos), fit_repeats)
    team = train_files(d / "demos.h5", cfg, d / "model.h5")
    replay(team)  # warm-up
    replay_s, res = timed(lambda: replay(team), repeats)
    ro, agent = res.rollout, team.agents[0]
    assert agent.orientation is not None and ro.quat is not None
    fitted = Fitted(
        ro.t, ro.x[:, 0], ro.quat[:, 0], agent.goal, agent.orientation.goal, fit_s, replay_s
    )
    return fitted, agent


def mp_free_tool(T: np.ndarray, Y: np.ndarray, repeats: int) -> tuple[Fitted, np.ndarray]:
    """movement_primitives' CartesianDMP on the recording t (T,), Y (T, 7): imitate,
    configure (start and goal: the first and last samples), open_loop over its execution
    time (the duration); and Y (T', 7) of one open_loop run on to 1.5 x the duration."""
    from movement_primitives.dmp import CartesianDMP

    D = float(T[-1] - T[0])

    def fit() -> Any:
        dmp = CartesianDMP(execution_time=D, dt=DT, n_weights_per_dim=MP_WEIGHTS)
        dmp.imitate(T - T[0], Y)
        dmp.configure(start_y=Y[0], goal_y=Y[-1])
        return dmp

    fit().open_loop()  # warm-up: imports, Cython set-up
    fit_s, dmp = timed(fit, repeats)
    replay_s, (tm, ym) = timed(dmp.open_loop, repeats)
    longer = dmp.open_loop(run_t=1.5 * D)[1]
    fitted = Fitted(np.asarray(tm), ym[:, :3], ym[:, 3:], Y[-1, :3], Y[-1, 3:], fit_s, replay_s)
    return fitted, longer


def accuracy_rows(
    fits: dict[str, Fitted], agent: Any, td: np.ndarray, Y: np.ndarray, tool: Any
) -> dict[str, dict[str, float]]:
    """Per method: orientation RMSE [deg] and position RMSE [mm] against the recorded, the
    trained (gpdmp) and the true motion, at the demonstration's times td (T,); goal errors
    [mm, deg] at the replay's end."""
    demo = agent.demos[0]
    q_true, rows = quat_from_matrix(tool.R), {}
    for name, f in fits.items():
        k = at_times(f.t, td)
        row = {
            "rot_recorded": deg_rms(f.quat[k], Y[:, 3:]),
            "rot_true": deg_rms(f.quat[k], q_true),
            "pos_recorded": mm_rms(f.x[k], Y[:, :3]),
            "pos_true": mm_rms(f.x[k], tool.p),
            "goal_mm": float(1e3 * np.linalg.norm(f.x[-1] - f.goal_x)),
            "goal_deg": float(np.degrees(rotation_angle(f.quat[-1], f.goal_q))),
        }
        if name == "gpdmp":
            row["rot_trained"] = deg_rms(f.quat[k], demo.quat)
            row["pos_trained"] = mm_rms(f.x[k], demo.x)
        rows[name] = row
    return rows


ACCURACY_COLUMNS = (
    ("rot_trained", "rot. RMSE, trained [deg]"),
    ("rot_recorded", "rot. RMSE, recorded [deg]"),
    ("rot_true", "rot. RMSE, true [deg]"),
    ("pos_trained", "pos. RMSE, trained [mm]"),
    ("pos_recorded", "pos. RMSE, recorded [mm]"),
    ("pos_true", "pos. RMSE, true [mm]"),
    ("goal_mm", "goal error [mm]"),
    ("goal_deg", "goal error [deg]"),
)


def print_accuracy(rows: dict[str, dict[str, float]], fits: dict[str, Fitted]) -> None:
    print(f"  {'':<27}{'gpdmp':>24}{'CartesianDMP':>24}")
    for key, label in ACCURACY_COLUMNS:
        vals = "".join(f"{r[key]:>24.4g}" if key in r else f"{'-':>24}" for r in rows.values())
        print(f"  {label:<27}{vals}")
    for label, key in (("fit [ms]", "fit_s"), ("replay [ms]", "replay_s")):
        vals = "".join(f"{spread(getattr(f, key), 1e3, '.4g'):>24}" for f in fits.values())
        print(f"  {label:<27}{vals}")
    steps = "".join(f"{f.t.size - 1:>24}" for f in fits.values())
    print(f"  {'replay: control steps':<27}{steps}")


def new_goal(d: Path, agent: Any) -> tuple[float, float, np.ndarray]:
    """gpdmp replay --goal tool=<the taught position>,<the goal quaternion turned
    NEW_GOAL_TURN about world z>: (angle at the end to that goal [deg], the metrics' number,
    the new goal quaternion)."""
    half = math.radians(NEW_GOAL_TURN) / 2
    g = multiply(np.array([math.cos(half), 0.0, 0.0, math.sin(half)]), agent.orientation.goal)
    goals = {agent.name: (*agent.goal, *g)}
    opts = ReplayOptions(goals=goals, output=d / "goal.h5", metrics=d / "goal.json", rerun="none")
    run = replay_files(d / "model.h5", opts)
    quat = run.result.rollout.quat
    assert quat is not None
    end = float(np.degrees(rotation_angle(quat[-1, 0], g)))
    return end, run.result.metrics["agents"][agent.name]["orientation_goal_error_deg"], g


def flipped_difference(cfg: Config, d: Path) -> tuple[float, float]:
    """record + train + replay of free_tool_flipped.csv (the config's recording swapped):
    max angle [deg] and max position difference [mm] to the replay of model.h5 in d."""
    text = cfg.text.replace('recording = "free_tool.csv"', 'recording = "free_tool_flipped.csv"')
    if text == cfg.text:
        raise RuntimeError("free_tool.toml no longer names free_tool.csv as its recording")
    flip_cfg = config_from_text(text, d, d / "free_tool_flipped.toml")
    record_files(flip_cfg, d / "flipped_demos.h5")
    flip = replay(train_files(d / "flipped_demos.h5", flip_cfg, d / "flipped_model.h5")).rollout
    plain = replay(read_model(d / "model.h5")).rollout
    assert plain.quat is not None and flip.quat is not None
    angle = float(np.degrees(np.max(rotation_angle(plain.quat, flip.quat))))
    return angle, float(1e3 * np.max(np.abs(plain.x - flip.x)))


def goal_offsets(agent: Any, mp_longer: np.ndarray, mp: Fitted) -> None:
    """Print where each DMP's goal sits against what it reproduces: gpdmp's trained rotation
    coordinates end off the goal orientation its replay converges to (the positions' goal is
    their trained end); movement_primitives beyond its execution time."""
    demo = agent.demos[0]
    off = float(np.degrees(np.linalg.norm(coordinates(demo.quat, agent.orientation.goal)[-1])))
    print(
        f"  gpdmp: the trained orientation ends {off:.3g} deg from the goal orientation the "
        "replay converges to (the recorded last sample); its positions' goal is their "
        "trained end"
    )
    n = mp.t.size
    drift_mm = 1e3 * np.linalg.norm(mp_longer[n:, :3] - mp.goal_x, axis=1)
    drift_deg = np.degrees(rotation_angle(mp_longer[n:, 3:], mp.goal_q))
    print(
        f"  CartesianDMP run on to 1.5 x the duration (gpdmp's replay length): up to "
        f"{drift_mm.max():.3g} mm / {drift_deg.max():.3g} deg from its goal after its "
        f"execution time, {drift_mm[-1]:.3g} mm / {drift_deg[-1]:.3g} deg at the end"
    )


def part_free_tool(d: Path, fit_repeats: int, repeats: int) -> list[Check]:
    load_line("1. the held-out free tool: gpdmp vs movement_primitives' CartesianDMP")
    write_free_tool(d)
    cfg = load_config(d / "free_tool.toml")
    td, Y = recorded(d / "free_tool.csv")
    gp, agent = gpdmp_free_tool(cfg, d, fit_repeats, repeats)
    mp, mp_longer = mp_free_tool(td, Y, repeats)
    fits = {"gpdmp": gp, "movement_primitives": mp}
    rows = accuracy_rows(fits, agent, td, Y, free_tool.simulate_free_tool())
    D = float(td[-1])
    print(
        f"  {td.size} samples over {D:g} s, both at dt = {DT * 1e3:g} ms; gpdmp's replay "
        f"{1.5 * D:g} s (its default), CartesianDMP's its execution time {D:g} s; RMSEs over "
        f"[0, {D:g}] s at the samples; CartesianDMP {MP_WEIGHTS} weights per dim, alpha_y = "
        f"25, beta_y = 6.25; fits: medians of {fit_repeats} (gpdmp) and {repeats}, replays "
        f"of {repeats}"
    )
    print_accuracy(rows, fits)
    goal_offsets(agent, mp_longer, mp)
    end, reported, goal_q = new_goal(d, agent)
    print(
        f"  --goal with the goal orientation turned {NEW_GOAL_TURN:g} deg about world z "
        f"(qw, qx, qy, qz = {', '.join(f'{v:.6f}' for v in goal_q)}): the replay ends "
        f"{end:.3g} deg from it (metrics.json: {reported:.3g} deg)"
    )
    flip_deg, flip_mm = flipped_difference(cfg, d)
    print(
        f"  free_tool_flipped.csv: max angle between the two replays {flip_deg:.3g} deg, "
        f"max position difference {flip_mm:.3g} mm"
    )
    return free_tool_checks(rows["gpdmp"], rows["movement_primitives"], end, flip_deg)


def free_tool_checks(
    g: dict[str, float], m: dict[str, float], end: float, flip_deg: float
) -> list[Check]:
    """Part 1's targets from gpdmp's and movement_primitives' rows (``accuracy_rows``), the
    angle to the new goal and between the plain and flipped replays [deg]."""
    ratio = "free tool: CartesianDMP / gpdmp orientation RMSE"
    rmse = "free tool: gpdmp orientation RMSE vs what it trained on"
    return [
        Check(rmse, g["rot_trained"], 0.05, "deg"),
        Check(
            f"{ratio} (vs recorded / vs trained)",
            m["rot_recorded"] / g["rot_trained"],
            10,
            "x",
            at_least=True,
        ),
        Check(
            f"{ratio}, both vs recorded",
            m["rot_recorded"] / g["rot_recorded"],
            10,
            "x",
            at_least=True,
        ),
        Check(
            f"free tool: angle to a goal turned {NEW_GOAL_TURN:g} deg, at the end", end, 0.1, "deg"
        ),
        Check("free tool: flipped-sign file, max angle between the replays", flip_deg, 1e-6, "deg"),
    ]


# -- 2. the replay step -----------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Packed:
    """A team packed for ``rollout_packed`` as ``core.team.replay.replay`` packs it."""

    team: PackedTeam
    x0: np.ndarray
    z0: np.ndarray
    lns0: np.ndarray
    duration: float
    dt: float
    n_pos: int

    def run(self) -> Any:
        return rollout_packed(self.team, self.x0, self.z0, self.lns0, self.duration, self.dt)


def packed_as_replay(team: TeamModel, coop: Any = None) -> Packed:
    """The packed team and start of ``core.team.replay.replay`` at the model's settings
    (``_rollout_with_orientation`` for a team with orientation); coop replaces the model's."""
    agents = team.agents
    coop = team.cooperation if coop is None else coop
    x0 = np.stack([a.start for a in agents]).astype(float)
    z0 = np.stack([a.params.tau * a.v0 for a in agents])
    goal = np.stack([a.goal for a in agents]).astype(float)
    n_pos, goal_rot = x0.shape[1], None
    if all(a.orientation is not None for a in agents):
        gq = np.stack([a.orientation.goal for a in agents])  # type: ignore[union-attr]
        sq = np.stack([a.orientation.start for a in agents])  # type: ignore[union-attr]
        e0 = np.stack([coordinates(s[None], g)[0] for s, g in zip(sq, gq, strict=True)])
        w0 = np.stack([a.params.tau * a.orientation.rate0 for a in agents])  # type: ignore[union-attr]
        x0, z0 = np.concatenate([x0, e0], axis=1), np.concatenate([z0, w0], axis=1)
        goal, goal_rot = np.concatenate([goal, np.zeros_like(e0)], axis=1), matrix_from_quat(gq)
    dyn = [AgentDynamics(a.params, a.table) for a in agents]
    packed = pack_team(dyn, coop, goal, goal_rot)
    lns0 = np.array([np.log(a.params.s0) for a in agents])
    duration = team.duration or 1.5 * max(a.duration for a in agents)
    return Packed(packed, x0, z0, lns0, float(duration), team.dt, n_pos)


def train_scenarios(d: Path) -> dict[str, TeamModel]:
    """Exp 3 (orientation), Exp 3 with [dmp] orientation = "off", Exp 2: trained into d."""
    teams, t0 = {}, time.perf_counter()
    for name in ("exp3", "exp2"):
        cfg = load_config(bundled_config(name))
        record_files(cfg, d / f"{name}_demos.h5")
        teams[name] = train_files(d / f"{name}_demos.h5", cfg, d / f"{name}_model.h5")
        if name == "exp3":
            path = Path(bundled_config(name))
            off = config_from_text(cfg.text + '\n[dmp]\norientation = "off"\n', path.parent, path)
            teams["exp3_off"] = train_files(d / "exp3_demos.h5", off, d / "exp3_off_model.h5")
    print(f"  record + train Exp 3 (twice) and Exp 2: {time.perf_counter() - t0:.1f} s (once)")
    return teams


def quiet_replay(team: TeamModel, coop: Any) -> ReplayResult:
    """core.team.replay.replay with coop; its warnings dropped (the position-only Exp 3: its
    displacement link's goals disagree with the starts' offset, as the tray turns)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return replay(team, cooperation=coop)


def part_replay_step(teams: dict[str, TeamModel], repeats: int) -> tuple[list[Check], Any]:
    load_line("2. the compiled rollout per agent and control step")
    print(
        f"  numba rollout kernel: {warm_up():.2f} s (cache load or compile, excluded); "
        "replay(): the whole core.team.replay.replay (the kernel, the quaternions, the "
        "metrics), whose time gpdmp replay prints as 'us per agent-step'"
    )
    pose = teams["exp3"]
    disp = dataclasses.replace(pose.cooperation, formation=("displacement",))
    cases = {
        "Exp 3, orientation, pose link": (pose, None),
        "Exp 3, orientation, displacement link": (pose, disp),
        'Exp 3, [dmp] orientation = "off"': (teams["exp3_off"], None),
        "Exp 2 (position only)": (teams["exp2"], None),
    }
    print(
        f"  {'team':<38} {'dims':>4} {'steps':>7} {'kernel [us/agent-step]':>24} "
        f"{'replay() [us/agent-step]':>25}  kernel = replay()"
    )
    med, exp3_result = {}, None
    for label, (team, coop) in cases.items():
        p = packed_as_replay(team, coop)
        ref = quiet_replay(team, coop)  # warm-up
        ro = p.run()  # warm-up, and the check against replay()
        same = float(np.max(np.abs(ro.x[:, :, : p.n_pos] - ref.rollout.x)))
        times, _ = timed(p.run, repeats)
        whole, _ = timed(partial(quiet_replay, team, coop), repeats)
        per = 1e6 / ((ro.t.shape[0] - 1) * p.team.n_agents)
        med[label] = per * statistics.median(times)
        print(
            f"  {label:<38} {p.team.n_dims:>4} {ro.t.shape[0] - 1:>7} "
            f"{spread(times, per):>24} {spread(whole, per):>25}  max |dx| {same:.1g}"
        )
        if coop is None and team is pose:
            exp3_result = ref
    ratio = med["Exp 3, orientation, pose link"] / med['Exp 3, [dmp] orientation = "off"']
    print(f"  kernel with orientation and the pose link: {ratio:.2f} x the position-only Exp 3")
    check = Check(
        "Exp 3 rollout kernel with orientation and pose link, per agent-step",
        med["Exp 3, orientation, pose link"],
        2.0,
        "us",
    )
    return [check], exp3_result


# -- 3. the IK ------------------------------------------------------------------------------


def arm_inputs(team: TeamModel, result: ReplayResult, mode: str) -> list[tuple]:
    """Per arm, as ``robot.arms`` starts it: (robot, path (T, 3), R_world (T, 3, 3) or None,
    q0 (nq,)); mode "taught" (the replay's rotations) or "hold"."""
    out = []
    for i, a in enumerate(team.agents):
        spec = a.robot
        assert spec is not None and result.rollout.quat is not None
        robot = load_robot(spec.robot, spec.base, spec.tool)
        x = result.rollout.x[:, i]
        R = matrix_from_quat(result.rollout.quat[:, i]) if mode == "taught" else None
        q_init = robot.q_neutral if spec.q_init is None else np.asarray(spec.q_init, dtype=float)
        q0, _, _ = solve_point(
            robot,
            x[0],
            q_init,
            hold_orientation=mode == "hold",
            tol=team.ik.tolerance,
            R_world=None if R is None else R[0],
        )
        out.append((robot, x, R, q0))
    return out


def solve_both(team: TeamModel, arms: list[tuple], dt: float) -> list[IKResult]:
    return [
        solve_trajectory(
            robot,
            x,
            q0,
            dt=dt,
            hold_orientation=R is None,
            tol=team.ik.tolerance,
            max_iter=team.ik.max_iterations,
            R_world=R,
        )
        for robot, x, R, q0 in arms
    ]


def part_ik(team: TeamModel, result: ReplayResult, repeats: int) -> list[Check]:
    load_line("3. the IK of Exp 3's two arms along its replay")
    T = result.rollout.t.shape[0]
    print(
        f"  {T} control steps; solve_trajectory of both arms one after the other; "
        f"solve_arms: threads (one per arm) + FK sweep, as gpdmp replay runs it"
    )
    print(
        f"  {'[ik] orientation':<18} {'us per step, both arms':>24} {'DLS steps/sample':>17} "
        f"{'max pos. err [m]':>17} {'max angle [rad]':>16} {'solve_arms [us]':>22}"
    )
    med = {}
    for mode in ("taught", "hold"):
        arms = arm_inputs(team, result, mode)
        solve_both(team, arms, result.settings.dt)  # warm-up
        times, res = timed(partial(solve_both, team, arms, result.settings.dt), repeats)
        med[mode] = 1e6 * statistics.median(times) / T
        its = np.mean([r.iterations.mean() for r in res])
        pos = max(float(r.residual.max()) for r in res)
        ang = max(float(np.nanmax(r.orientation_error)) for r in res)
        moded = dataclasses.replace(team, ik=dataclasses.replace(team.ik, orientation=mode))
        walls, _ = timed(partial(solve_arms, moded, result), repeats)
        print(
            f"  {mode:<18} {spread(times, 1e6 / T):>24} {its:>17.2f} {pos:>17.2g} "
            f"{ang:>16.2g} {spread(walls, 1e6 / T):>22}"
        )
    print(f"  taught / hold: {med['taught'] / med['hold']:.2f}")
    return [
        Check(
            "Exp 3 IK with the taught orientation, per control step (both arms)",
            med["taught"],
            10.0,
            "us",
        )
    ]


# -- 4. Exp 2's whole gpdmp replay, before and after ---------------------------------------------

#: GNU time: the child's own wall, user, system seconds and peak RSS [KiB] (``ru_maxrss`` read
#: in this process would carry this process's peak across the child's exec).
GNU_TIME = Path("/usr/bin/time")
TIME_FORMAT = "bench-pose-time %e %U %S %M"
#: The line ``gpdmp replay`` prints: "simulated ... in 0.16 s (...); IK 0.71 s".
SPLIT = re.compile(r"^simulated .* in ([0-9.]+) s .*; IK ([0-9.]+) s", re.MULTILINE)


def gpdmp_cmd(root: Path, *args: str | Path) -> tuple[list[str], dict[str, str]]:
    """The gpdmp command of this interpreter's environment, with PYTHONPATH = root (its code)."""
    exe = Path(sys.executable).with_name("gpdmp")
    return [str(exe), *map(str, args)], {**os.environ, "PYTHONPATH": str(root)}


def prepare_exp2(root: Path, d: Path) -> tuple[list[str], dict[str, str]]:
    """Record and train Exp 2 with the code and config of checkout root into d, warm numba's
    cache with one replay; returns the timed replay command and its environment."""
    d.mkdir(parents=True, exist_ok=True)
    env = gpdmp_cmd(root)[1]
    probe = [sys.executable, "-c", "import gpdmp_cli; print(gpdmp_cli.__file__)"]
    code = subprocess.run(probe, env=env, check=True, capture_output=True, text=True).stdout
    if not Path(code.strip()).resolve().is_relative_to(root.resolve()):
        raise RuntimeError(f"PYTHONPATH={root} imports gpdmp_cli from {code.strip()}")
    replay_args = ("replay", d / "model.h5", "-o", d / "replay.h5", "--rerun", "none", "--force")
    for args in (
        ("record", root / "configs" / "exp2.toml", "-o", d / "demos.h5"),
        ("train", d / "demos.h5", "-o", d / "model.h5"),
        replay_args,
    ):
        cmd, env = gpdmp_cmd(root, *args)
        subprocess.run(cmd, env=env, check=True, capture_output=True, timeout=900)
    return gpdmp_cmd(root, *replay_args)


def run_once(cmd: list[str], env: dict[str, str]) -> dict[str, float]:
    """One run of cmd: wall [s]; with GNU time also cpu [s] and peak [MiB]; the simulation
    and IK times [s] that gpdmp replay prints (NaN where not found)."""
    timed_cmd = [str(GNU_TIME), "-f", TIME_FORMAT, *cmd] if GNU_TIME.exists() else cmd
    t0 = time.perf_counter()
    done = subprocess.run(
        timed_cmd, env=env, check=True, capture_output=True, text=True, timeout=600
    )
    out = {"wall": time.perf_counter() - t0, "cpu": math.nan, "peak": math.nan}
    for line in done.stderr.splitlines():
        if line.startswith(TIME_FORMAT.split()[0]):
            wall, user, system, kib = map(float, line.split()[1:])
            out.update(wall=wall, cpu=user + system, peak=kib / 1024)
    split = SPLIT.search(done.stdout)
    out["simulation"], out["ik"] = map(float, split.groups()) if split else (math.nan, math.nan)
    return out


def same_replays(a: Path, b: Path) -> str:
    """How the two replay.h5 files compare: their datasets' names and values."""
    import h5py

    def datasets(path: Path) -> dict[str, np.ndarray]:
        out: dict[str, np.ndarray] = {}
        with h5py.File(path, "r") as f:
            f.visititems(
                lambda n, o: out.update({n: o[()]}) if isinstance(o, h5py.Dataset) else None
            )
        return out

    da, db = datasets(a), datasets(b)
    if set(da) != set(db):
        only_a, only_b = sorted(set(da) - set(db)), sorted(set(db) - set(da))
        return f"different datasets: only now {only_a}, only before {only_b}"
    differ = [n for n in da if not np.array_equal(da[n], db[n], equal_nan=da[n].dtype.kind == "f")]
    return f"{len(da)} datasets, {len(differ)} differ" + (f": {differ}" if differ else "")


def part_whole_replay(base: Path | None, d: Path, pairs: int) -> list[Check]:
    load_line("4. Exp 2's whole `gpdmp replay MODEL --rerun none`, now vs before issue 20")
    if base is None:
        print("  skipped: give --base CHECKOUT (e.g. git worktree add ../gpdmp_base 45cebcc)")
        return []
    runs = {"now": prepare_exp2(REPO, d / "now"), "before": prepare_exp2(base, d / "before")}
    got: dict[str, list[dict[str, float]]] = {"now": [], "before": []}
    for k in range(pairs):  # interleaved, the order alternating
        for label in ("now", "before") if k % 2 == 0 else ("before", "now"):
            got[label].append(run_once(*runs[label]))
    print(
        f"  now: {REPO}; before: {base}; {pairs} interleaved pairs, fresh processes, warm "
        "numba caches; simulation and IK as the command prints them"
    )
    keys = (
        ("wall", "wall [s]"),
        ("cpu", "cpu [s]"),
        ("peak", "peak [MiB]"),
        ("simulation", "simulation [s]"),
        ("ik", "IK [s]"),
    )
    print(f"  {'':<8}" + "".join(f"{label:>24}" for _, label in keys))
    for label, rows in got.items():
        cells = "".join(f"{spread([r[k] for r in rows], fmt='.3g'):>24}" for k, _ in keys)
        print(f"  {label:<8}{cells}")
    ratio = {
        k: [a[k] / b[k] for a, b in zip(got["now"], got["before"], strict=True)] for k, _ in keys
    }
    print(f"  {'now/bef.':<8}" + "".join(f"{spread(ratio[k], fmt='.3f'):>24}" for k, _ in keys))
    files = (d / "now" / "replay.h5", d / "before" / "replay.h5")
    print(f"  replay.h5 now vs before: {same_replays(*files)}")
    wall = statistics.median(ratio["wall"])
    return [
        Check(
            "Exp 2 whole gpdmp replay, now / before (median of paired wall ratios)", wall, 1.10, "x"
        )
    ]


def main() -> None:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5, help="timed runs of each replay / IK")
    ap.add_argument("--fit-repeats", type=int, default=3, help="timed gpdmp fits")
    ap.add_argument("--base", type=Path, help="a checkout of the code before issue 20")
    ap.add_argument("--pairs", type=int, default=5, help="interleaved pairs of part 4")
    args = ap.parse_args()
    code = Path(gpdmp_cli.__file__).resolve().parent
    other = "" if code.is_relative_to(REPO) else f" (not {REPO}'s: set PYTHONPATH={REPO})"
    print(f"gpdmp_cli from {code}{other}; BLAS threads 1; {os.cpu_count()} cores")
    checks: list[Check] = []
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        (d / "tool").mkdir()
        checks += part_free_tool(d / "tool", args.fit_repeats, args.repeats)
        load_line("training Exp 3 and Exp 2 for parts 2 and 3")
        teams = train_scenarios(d)
        step_checks, exp3 = part_replay_step(teams, args.repeats)
        checks += step_checks
        checks += part_ik(teams["exp3"], exp3, args.repeats)
        checks += part_whole_replay(args.base, d / "ab", args.pairs)
    print("\n== targets")
    for c in checks:
        print(f"  {c.line()}")


if __name__ == "__main__":
    main()
