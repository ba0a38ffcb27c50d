"""A plain-numpy twin of the compiled rollout (``gpdmp_cli.core.team.rollout_kernel._loop``),
written from the equations in ``gpdmp_cli.core.team.cooperation`` with its numpy functions, for
tests only.

Slow (Python per stage), so only for short runs. Returns the same fields as a Rollout.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from gpdmp_cli.core.team.cooperation import (
    Cooperation,
    coupling,
    gains,
    handover,
    next_leader,
    normalised_sigma,
    rotation_rate,
)
from gpdmp_cli.core.team.rollout import AgentDynamics, Push


def _sigma_hat(agents: Sequence[AgentDynamics], lns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """f (N, n) and sigma_hat (N,) at the log-phases lns (N,)."""
    f, sig = [], []
    for a, u in zip(agents, lns, strict=True):
        mean, std = a.table.evaluate(u)
        f.append(mean[0])
        if std is None:
            sig.append(np.nan)
        else:
            sig.append(float(normalised_sigma(std[0], a.table.noise_std, a.table.signal_std)))
    return np.array(f), np.array(sig)


def reference_rollout(
    agents: Sequence[AgentDynamics],
    coop: Cooperation,
    x0: np.ndarray,
    z0: np.ndarray,
    goal: np.ndarray,
    duration: float,
    dt: float,
    pushes: Sequence[Push] = (),
    goal_rot: np.ndarray | None = None,
) -> dict[str, np.ndarray]:
    """RK4 of eqs. (4)-(6) with the coupling, the hand-over and the certainty floor; with
    goal_rot (N, 3, 3) the states end with 3 rotation coordinates (pose links)."""
    n_pos = x0.shape[1] - (3 if goal_rot is not None else 0)
    alpha = np.array([a.params.alpha for a in agents])[:, None]
    beta = np.array([a.params.beta for a in agents])[:, None]
    gamma = np.array([a.params.gamma for a in agents])
    tau = np.array([a.params.tau for a in agents])
    steps = round(duration / dt)
    push_at = {}
    for p in pushes:
        push_at.setdefault(math.ceil(p.t / dt - 1e-9), []).append(p)
    leader = -1

    def rhs(x, z, lns, stage0):
        nonlocal leader
        f, sig = _sigma_hat(agents, lns)
        if coop.scheme == "leader" and coop.certainty_floor > 0 and stage0:
            leader = next_leader(sig, leader, coop.certainty_floor)
        kappa, eta = gains(sig, coop, leader)
        c = coupling(x, coop, goal_rot, n_pos)
        h = handover(x, z, sig, coop, goal_rot, n_pos)
        dz = (alpha * (beta * (goal - x) - z) + f + h) / tau[:, None]
        dx = (z + kappa[:, None] * rotation_rate(x, c, n_pos)) / tau[:, None]
        dl = -gamma / (tau * (1.0 + np.sum((eta[:, None] * c) ** 2, axis=1)))
        return dx, dz, dl, (sig, kappa, eta, c)

    x, z = x0.astype(float).copy(), z0.astype(float).copy()
    lns = np.array([math.log(a.params.s0) for a in agents])
    out = {k: [] for k in ("x", "xd", "lns", "sigma", "kappa", "eta", "c")}
    for k in range(steps + 1):
        for p in push_at.get(k, []):
            x[p.agent, :n_pos] += np.asarray(p.dx)
        k1 = rhs(x, z, lns, True)
        sig, kappa, eta, c = k1[3]
        for key, v in (("x", x), ("xd", k1[0]), ("lns", lns), ("sigma", sig), ("kappa", kappa),
                       ("eta", eta), ("c", c)):  # fmt: skip
            out[key].append(np.array(v, copy=True))
        if k == steps:
            break
        k2 = rhs(x + 0.5 * dt * k1[0], z + 0.5 * dt * k1[1], lns + 0.5 * dt * k1[2], False)
        k3 = rhs(x + 0.5 * dt * k2[0], z + 0.5 * dt * k2[1], lns + 0.5 * dt * k2[2], False)
        k4 = rhs(x + dt * k3[0], z + dt * k3[1], lns + dt * k3[2], False)
        x = x + dt / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        z = z + dt / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        lns = lns + dt / 6 * (k1[2] + 2 * k2[2] + 2 * k3[2] + k4[2])
    return {k: np.array(v) for k, v in out.items()}
