"""Section [8], a 10-agent ring: 1 kHz RK4 replay of 100 s (Table I gains, the m = 1 000
forcing term of [1] on every agent and dim, no IK): wall time [s], formation error and goal
error [unit], in this process."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from suite.measure import median_time
from suite.replay_setup import load_table, ring

N_AGENTS = 10
DT = 1e-3  # [s]


def _metrics(ro, x0: np.ndarray, goal: np.ndarray, coop) -> dict[str, float]:
    """Formation error (initial, max, RMS, final) and goal error (initial, final) of a replay."""
    from gpdmp_cli.core.team.replay import formation_error

    fe = formation_error(ro.x, coop)
    fe0 = formation_error(x0[None], coop)
    goal_err = np.linalg.norm(ro.x[-1] - goal, axis=1)
    start_err = np.linalg.norm(x0 - goal, axis=1)
    return {
        "formation_error_initial_max": float(fe0.max()),
        "formation_error_max": float(fe.max()),
        "formation_error_rms": float(np.sqrt(np.mean(fe**2))),
        "formation_error_final_max": float(fe[-1].max()),
        "goal_error_initial_max": float(start_err.max()),
        "goal_error_final_max": float(goal_err.max()),
        "goal_error_final_mean": float(goal_err.mean()),
        "kappa_sum_mean": float(ro.kappa.sum(axis=1).mean()),
    }


def _print_result(cfg: dict, out: dict) -> None:
    wall = out["wall_s"]
    print(
        f"\n[8] 10-agent ring, 3-D, dynamic cooperation, 1 kHz RK4, {out['seconds']:g} s, no IK "
        "(Table I gains, the m = 1000 forcing term on every agent and dim; start on a noisy "
        "unit circle, goals on the circle moved by (2, 1, 0.5), d_ij = goal ring distances)"
    )
    print(f"  wall time          {wall:.3f} s (median of {cfg['team_repeats']}; "
          f"{out['per_agent_step_us']:.3f} us per agent-step)  target < 10 s: "
          f"{'met' if wall < 10 else 'NOT met'}")  # fmt: skip
    print(f"  formation error    initial max {out['formation_error_initial_max']:.3g}, max "
          f"{out['formation_error_max']:.3g}, RMS {out['formation_error_rms']:.3g}, final max "
          f"{out['formation_error_final_max']:.3g}")  # fmt: skip
    print(f"  goal error         initial max {out['goal_error_initial_max']:.3g}, final max "
          f"{out['goal_error_final_max']:.3g}, "
          f"final mean {out['goal_error_final_mean']:.3g} (Table I gains converge slowly: "
          "the 100 s replay ends before the goal)")  # fmt: skip


def bench_team(cfg: dict, tmp: Path) -> dict:
    """Section [8]: wall time, per agent-step time [us] and the errors of the ring replay."""
    from gpdmp_cli.core.dmp.dmp import DmpParams
    from gpdmp_cli.core.team.rollout import AgentDynamics, rollout

    path = tmp / "table_1000.pkl"
    if not path.exists():
        print("\n[8] 10-agent ring: not available (no m = 1000 model)")
        return {"status": "not available"}
    table = load_table(path)
    N, seconds = N_AGENTS, cfg["team_s"]
    ang = 2 * np.pi * np.arange(N) / N
    circle = np.stack([np.cos(ang), np.sin(ang), np.zeros(N)], axis=1)
    rng = np.random.default_rng(5)
    x0 = circle + 0.1 * rng.standard_normal((N, 3))
    goal = circle + np.array([2.0, 1.0, 0.5])
    d = np.linalg.norm(goal - np.roll(goal, -1, axis=0), axis=1)  # ring distances of the goals
    coop = ring(N, d)
    agents = [AgentDynamics(DmpParams(), table) for _ in range(N)]
    box: dict[str, Any] = {}

    def run() -> None:
        box["r"] = rollout(agents, coop, x0, np.zeros((N, 3)), goal, seconds, DT)

    wall = median_time(run, cfg["team_repeats"])
    ro = box["r"]
    steps = ro.t.shape[0] - 1
    out = {
        "status": "ok",
        "N": N,
        "seconds": seconds,
        "steps": steps,
        "wall_s": wall,
        "per_agent_step_us": 1e6 * wall / (steps * N),
        **_metrics(ro, x0, goal, coop),
    }
    _print_result(cfg, out)
    return out
