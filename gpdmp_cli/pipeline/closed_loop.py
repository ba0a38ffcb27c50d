"""The closed-loop simulation of ``gpdmp replay --plant / --hold / --goal-at``: the online
team (``pipeline.online``, the same code a robot loop calls) stepped at the control rate
against simulated arms that follow its commands.

Plant (per agent, on the tool position; the measurement it returns is what ``Team.step``
gets as ``measured``):

    lag:T      y' = (x_cmd - y) / T        a first-order lag of time constant T [s]
    delay:T    y(t) = x_cmd(t - T)         a transport delay of T [s] (whole control steps)
    ...,noise:S  plus Gaussian noise of std S [position unit] on every measurement (seeded)

A hold ``NAME@T0-T1`` keeps that agent's arm where it is for T0 <= t < T1 (its measurement
frozen, whatever is commanded); a goal change ``NAME@T=x,y,z`` calls ``Team.set_goal`` at the
first control step at or after T. Tracking is measured on the team's own time (the clock
minus what phase stopping held back). The result is a ``ReplayResult`` of the commands (what the
offline replay would hold) with a ``closed_loop`` entry in its metrics: the plant, per agent
the commanded-vs-measured error (max, RMS) [position unit], the phase delay [s] (how far the
team's own time fell behind the clock: t - sum of r dt, r the phase-stopping rate), the holds
and the goal changes; and the measured positions (T, N, n).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from gpdmp_cli.core.team.model import TeamModel
from gpdmp_cli.core.team.replay import (
    ReplayResult,
    default_duration,
    orientation_tracking_rmse,
    replay_result,
    tracking_rmse,
)
from gpdmp_cli.core.team.rollout import Rollout
from gpdmp_cli.errors import ConfigError
from gpdmp_cli.pipeline.online import Team


@dataclass(frozen=True)
class Plant:
    """kind "lag" | "delay"; time [s]; noise [position unit] (std)."""

    kind: str
    time: float
    noise: float = 0.0

    def describe(self) -> str:
        return f"{self.kind}:{self.time:g}" + (f",noise:{self.noise:g}" if self.noise else "")


@dataclass(frozen=True)
class Hold:
    agent: str
    start: float
    end: float


@dataclass(frozen=True)
class GoalChange:
    agent: str
    t: float
    pose: tuple[float, ...]


def parse_plant(text: str | None) -> Plant | None:
    """ "lag:0.05" | "delay:0.02" (optionally ",noise:1e-4") -> Plant; ConfigError else."""
    if text is None:
        return None
    parts = [p.strip() for p in text.split(",")]
    kind, _, value = parts[0].partition(":")
    noise = 0.0
    for extra in parts[1:]:
        key, _, v = extra.partition(":")
        if key != "noise":
            raise ConfigError(f"--plant {text!r}: unknown part {extra!r}; expected noise:STD")
        noise = _number("--plant noise", v, text)
    if kind not in ("lag", "delay"):
        raise ConfigError(f"--plant {text!r}: expected lag:T or delay:T [s], e.g. lag:0.05")
    t = _number("--plant", value, text)
    if not (t > 0 if kind == "lag" else t >= 0) or not noise >= 0:
        raise ConfigError(f"--plant {text!r}: T must be > 0 s (lag) or >= 0 s (delay), noise >= 0")
    return Plant(kind, t, noise)


def _number(what: str, v: str, text: str) -> float:
    try:
        x = float(v)
    except ValueError:
        raise ConfigError(f"{what} {text!r}: {v!r} is not a number") from None
    if not math.isfinite(x):
        raise ConfigError(f"{what} {text!r}: {v!r} is not a finite number")
    return x


def parse_holds(items: Sequence[str] | None) -> tuple[Hold, ...]:
    """["right@30-35", ...] -> Holds; ConfigError on a bad item."""
    out = []
    for item in items or ():
        name, at, span = item.partition("@")
        t0, dash, t1 = span.partition("-")
        if not at or not dash or not name.strip():
            raise ConfigError(f"--hold {item!r}: expected NAME@T0-T1 [s], e.g. right@30-35")
        a, b = _number("--hold", t0, item), _number("--hold", t1, item)
        if not 0 <= a < b:
            raise ConfigError(f"--hold {item!r}: need 0 <= T0 < T1")
        out.append(Hold(name.strip(), a, b))
    return tuple(out)


def parse_goal_changes(items: Sequence[str] | None) -> tuple[GoalChange, ...]:
    """["left@60=0.1,0,0.5", ...] -> GoalChanges; ConfigError on a bad item."""
    out = []
    for item in items or ():
        head, eq, rest = item.partition("=")
        name, at, when = head.partition("@")
        if not eq or not at or not name.strip() or not rest.strip():
            raise ConfigError(
                f"--goal-at {item!r}: expected NAME@T=X[,Y[,Z]], e.g. left@60=0,0.1,0.5"
            )
        t = _number("--goal-at", when, item)
        if t < 0:
            raise ConfigError(f"--goal-at {item!r}: T must be >= 0 s")
        pose = tuple(_number("--goal-at", v, item) for v in rest.split(","))
        out.append(GoalChange(name.strip(), t, pose))
    return tuple(sorted(out, key=lambda g: g.t))


class _Arms:
    """The plant of a closed-loop replay: the arms' positions y (N, n), which follow the
    commands through a first-order lag or a transport delay (or exactly, without a plant),
    are held where ``--hold`` says, and are measured with the plant's noise."""

    def __init__(self, plant: Plant | None, holds: Sequence[Hold], names: list[str],
                 y0: np.ndarray, h: float, seed: int) -> None:  # fmt: skip
        self.plant, self.holds, self.names = plant, holds, names
        self.y = y0
        self.rng = np.random.default_rng(seed)
        self.delay = 0 if plant is None or plant.kind != "delay" else round(plant.time / h)
        self.history = np.repeat(y0[None], self.delay + 1, axis=0)  # the last commands, a ring
        lagging = plant is not None and plant.kind == "lag"
        self.lag = 1.0 - math.exp(-h / plant.time) if plant is not None and lagging else 1.0
        self.held: dict[str, np.ndarray] = {}

    def measured(self) -> dict[str, np.ndarray] | None:
        """What the arms report this cycle (None without a plant and holds: the commands)."""
        p = self.plant
        noisy = self.y + (self.rng.normal(0.0, p.noise, self.y.shape) if p and p.noise else 0.0)
        return {a: noisy[i] for i, a in enumerate(self.names)} if p or self.holds else None

    def follow(self, k: int, cmd: np.ndarray, t_new: float) -> None:
        """The arms after cycle k, commanded cmd (N, n), at time t_new [s]."""
        d = self.delay
        self.history[k % (d + 1)] = cmd  # a ring: the oldest is the next slot
        target = self.history[(k + 1) % (d + 1)] if d else cmd
        if self.plant is not None:
            self.y = self.y + self.lag * (target - self.y)
        else:
            self.y = cmd.copy()
        for hd in self.holds:
            i = self.names.index(hd.agent)
            if hd.start <= t_new < hd.end:
                self.held.setdefault(hd.agent, self.y[i].copy())
                self.y[i] = self.held[hd.agent]
            else:
                self.held.pop(hd.agent, None)


def _check_agents(team: TeamModel, holds: Sequence[Hold], goals: Sequence[GoalChange]) -> None:
    """ConfigError for a --hold or --goal-at that names an agent the team does not have."""
    names = list(team.names)
    for hd in holds:
        if hd.agent not in names:
            raise ConfigError(f"--hold names unknown agent {hd.agent!r}; agents are {names}")
    for g in goals:
        if g.agent not in names:
            raise ConfigError(f"--goal-at names unknown agent {g.agent!r}; agents are {names}")


def _check_goal_sizes(online: Team, goals: Sequence[GoalChange]) -> None:
    """ConfigError for a --goal-at with the wrong number of values, before anything runs."""
    n = online._n_pos
    sizes = [n] + ([n + 4] if online.goal_quat is not None else [])
    for g in goals:
        if len(g.pose) not in sizes:
            raise ConfigError(
                f"--goal-at {g.agent}@{g.t:g}: needs {' or '.join(map(str, sizes))} numbers "
                f"(the goal position{', then qw, qx, qy, qz' if len(sizes) > 1 else ''}), "
                f"got {len(g.pose)}"
            )


def closed_loop(
    team: TeamModel,
    *,
    plant: Plant | None,
    holds: Sequence[Hold] = (),
    goal_changes: Sequence[GoalChange] = (),
    scheme: str | None = None,
    goals: Mapping[str, np.ndarray] | None = None,
    starts: Mapping[str, np.ndarray] | None = None,
    tau: float | None = None,
    duration: float | None = None,
    dt: float | None = None,
    goal_tolerance: float = 0.0,
    seed: int = 0,
) -> ReplayResult:
    """The closed-loop replay of ``team`` (module docstring); the measurements are the
    result's ``measured`` (T, N, n)."""
    _check_agents(team, holds, goal_changes)
    names = list(team.names)
    if scheme is not None:
        team = dataclasses.replace(
            team, cooperation=dataclasses.replace(team.cooperation, scheme=scheme)
        )
    online = Team(team, tau=tau, dt=dt, robots=False)
    out = online.reset(start=starts, goal=goals)
    _check_goal_sizes(online, goal_changes)
    h = online.dt
    ts = online._ts
    steps = round((default_duration(team, ts.scale) if duration is None else duration) / h)
    if steps < 1:
        raise ConfigError(f"--duration is shorter than one control step of {h:g} s")
    N, n = len(names), ts.n_pos
    T = steps + 1
    rec = {k: np.empty((T, N, n)) for k in ("x", "xd", "c", "y")}
    sig, kap, eta, lns = (np.empty((T, N)) for _ in range(4))
    own = np.empty(T)
    leader = np.empty(T, dtype=np.int64)
    quat = np.empty((T, N, 4)) if online.goal_quat is not None else None
    arms = _Arms(plant, holds, names, np.stack([out[a].x for a in names]).copy(), h, seed)
    pending = list(goal_changes)
    own_time = 0.0

    src = online._rec  # row 1: the signals at the current state

    def log(k: int) -> None:
        rec["x"][k] = src.x[1, :, :n]
        rec["xd"][k] = src.xd[1, :, :n]
        rec["c"][k] = src.c[1, :, :n]
        sig[k], kap[k], eta[k] = src.sigma[1], src.kappa[1], src.eta[1]
        lns[k] = online._lns
        if quat is not None:
            quat[k] = online._quat
        leader[k] = src.leader[1]
        rec["y"][k] = arms.y
        own[k] = own_time

    log(0)
    for k in range(1, T):
        t = (k - 1) * h
        while pending and pending[0].t <= t + 1e-9:
            g = pending.pop(0)
            online.set_goal(g.agent, np.asarray(g.pose))
        online.step(h, arms.measured())
        own_time += h * online.rate
        arms.follow(k, src.x[1, :, :n], k * h)
        log(k)
    t_axis = h * np.arange(T)
    ro = Rollout(t=t_axis, x=rec["x"], xd=rec["xd"], phase=np.exp(lns), sigma_hat=sig, kappa=kap,
                 eta=eta, c=rec["c"], leader=leader, quat=quat)  # fmt: skip
    final_goals = np.array(online._packed.agents.goal[:, :n])
    ts_final = dataclasses.replace(ts, goal=final_goals)
    if online.goal_quat is not None:
        ts_final = dataclasses.replace(ts_final, goal_quat=online.goal_quat.copy())
    result = replay_result(team, team.cooperation, ts_final, ro, h, (), goal_tolerance)
    _own_time_metrics(result, team, own, rec["x"], quat, ts.scale)
    err = np.linalg.norm(rec["x"] - rec["y"], axis=2)
    result.metrics["closed_loop"] = _metrics(plant, holds, goal_changes, names, err,
                                             float(t_axis[-1] - own_time))  # fmt: skip
    return dataclasses.replace(result, measured=rec["y"], own_time=own)


def _metrics(plant: Plant | None, holds: Sequence[Hold], goals: Sequence[GoalChange],
             names: list[str], err: np.ndarray, delay: float) -> dict[str, Any]:  # fmt: skip
    """metrics["closed_loop"]: the plant, the phase delay [s], per agent the measured-vs-
    commanded error (err (T, N)) max and RMS, the holds and the goal changes."""
    return {
        "plant": None if plant is None else plant.describe(),
        "phase_delay": delay,
        "agents": {a: {"measured_error_max": float(err[:, i].max()),
                       "measured_error_rms": float(np.sqrt(np.mean(err[:, i] ** 2)))}
                   for i, a in enumerate(names)},
        "holds": [dataclasses.asdict(hd) for hd in holds],
        "goal_changes": [dataclasses.asdict(g) for g in goals],
    }  # fmt: skip


def _own_time_metrics(result: ReplayResult, team: TeamModel, own: np.ndarray, x: np.ndarray,
                      quat: np.ndarray | None, scale: float) -> None:  # fmt: skip
    """The tracking metrics on the team's own time own (T,) [s] (the clock minus what phase
    stopping held back), in place: a team that waited is compared with its demonstrations
    where it is in them, not late. x (T, N, n), quat (T, N, 4) or None."""
    for i, a in enumerate(team.agents):
        tr, tr_all = tracking_rmse(own, x[:, i], a, scale)
        result.metrics["agents"][a.name].update(tracking_rmse=tr, tracking_rmse_all=tr_all)
        if quat is not None:
            otr, otr_all = orientation_tracking_rmse(own, quat[:, i], a, scale)
            result.metrics["agents"][a.name].update(
                orientation_tracking_rmse_deg=otr, orientation_tracking_rmse_all_deg=otr_all
            )
