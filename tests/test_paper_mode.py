"""Paper mode is the paper's model, and it gives the numbers gpdmp gave before it went beyond.

Two claims, tested apart:

1. *The new terms add nothing in paper mode* (the velocity hand-over, the certainty floor, the
   displacement links). Tested exactly, in this process: the numpy twin of the rollout with
   every term (tests/core/reference_rollout.py) against a rollout written here with only the
   paper's equations (eqs. (4)-(7), (12)-(16) as printed) must agree bit for bit on every
   bundled Sim, since in paper mode the new terms are exact zeros; and the compiled replay
   loop must agree with that twin to rounding.
2. *The stored numbers hold* (tests/data/paper_mode_sims.json, computed at commit 905b9c2,
   when gpdmp had only the paper's model). These go through BLAS (the GP's Cholesky solve),
   the predictor table's refinement and 150 000 RK4 steps, so another processor, BLAS kernel
   or library release moves their last digits (measured: up to 8e-10 relative between two
   machines). Each is compared with a tolerance derived from what the computation guarantees
   (:func:`_tolerances`), not with its last bits.
"""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal
from test_scenarios import _load

from gpdmp_cli.core.team.cooperation import CERTAIN_SUM, Cooperation, normalised_sigma
from gpdmp_cli.core.team.model import TeamModel
from gpdmp_cli.core.team.replay import replay
from gpdmp_cli.core.team.rollout import AgentDynamics, fastest_rate, rollout
from gpdmp_cli.core.team.rollout_kernel import RK4_STEP_LIMIT
from gpdmp_cli.pipeline.train import train_team

pytestmark = pytest.mark.slow  # the bundled Sims, trained and replayed at 1 kHz

REFERENCE = json.loads((Path(__file__).parent / "data" / "paper_mode_sims.json").read_text())
RUNS = REFERENCE["runs"]
SIMS = ("sim1", "sim2", "sim3")
SCHEMES = ("none", "constant", "dynamic", "leader")
EPS = float(np.finfo(float).eps)
#: The predictor table is refined until its interpolation error is below this times sigma_f
#: (``core.gp.predictor.table_from_gp``'s default tol); whether a grid is halved once more can
#: flip with the last bits of the GP, so two platforms may differ by up to this.
TABLE_TOL = 1e-7
#: Margin over the first-order bounds below (constants of the RK4 and of the interpolation).
MARGIN = 10.0

_TEAMS: dict[str, TeamModel] = {}


def _team(name: str) -> TeamModel:
    if name not in _TEAMS:
        cfg, demos = _load(name)
        _TEAMS[name] = train_team(cfg, demos)
    return _TEAMS[name]


# --- 1. the new terms add nothing -----------------------------------------------------------


def _paper_rollout(
    agents: list[AgentDynamics],
    coop: Cooperation,
    x0: np.ndarray,
    z0: np.ndarray,
    goal: np.ndarray,
    duration: float,
    dt: float,
) -> dict[str, np.ndarray]:
    """RK4 of the paper's model only: eqs. (4)-(6), the distance coupling (7) and the kappa
    schemes (12)-(16) as printed; no hand-over, no floor, no displacement links. Written with
    the same operations in the same order as the reference twin, so that it is a bitwise
    reference for the twin in paper mode."""
    alpha = np.array([a.params.alpha for a in agents])[:, None]
    beta = np.array([a.params.beta for a in agents])[:, None]
    gamma = np.array([a.params.gamma for a in agents])
    tau = np.array([a.params.tau for a in agents])
    N = coop.n_agents

    def forcing(lns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        f, sig = [], []
        for a, u in zip(agents, lns, strict=True):
            mean, std = a.table.evaluate(u)
            f.append(mean[0])
            sig.append(float(normalised_sigma(std[0], a.table.noise_std, a.table.signal_std)))
        return np.array(f), np.array(sig)

    def eq7(x: np.ndarray) -> np.ndarray:
        c = np.zeros_like(x)
        for (i, j), d, w in zip(coop.links, coop.distance, coop.weight, strict=True):
            diff = x[i] - x[j]
            dist = float(np.linalg.norm(diff))
            term = w * (diff / dist) * (dist - d)
            c[i] -= term
            c[j] += term
        return c

    def kappa_eta(sig: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if coop.scheme == "none":
            return np.zeros(N), np.zeros(N)
        if coop.scheme == "constant":  # eq. (12)
            share = np.full(N, 1.0 / N)
        elif coop.scheme == "leader":  # eq. (14): the most certain agent leads
            share = np.ones(N)
            share[int(np.argmin(sig))] = 0.0
        else:  # eq. (16), N agents
            total = float(sig.sum())
            share = np.full(N, 1.0 / N) if total < CERTAIN_SUM else sig / total
        return coop.kappa_max * share, np.full(N, coop.eta)

    def rhs(x, z, lns):
        f, sig = forcing(lns)
        kappa, eta = kappa_eta(sig)
        c = eq7(x)
        dz = (alpha * (beta * (goal - x) - z) + f) / tau[:, None]  # eq. (4)
        dx = (z + kappa[:, None] * c) / tau[:, None]  # eq. (5)
        dl = -gamma / (tau * (1.0 + np.sum((eta[:, None] * c) ** 2, axis=1)))  # eq. (6)
        return dx, dz, dl

    x, z = x0.astype(float).copy(), z0.astype(float).copy()
    lns = np.array([math.log(a.params.s0) for a in agents])
    xs, ls = [], []
    for k in range(round(duration / dt) + 1):
        xs.append(x.copy())
        ls.append(lns.copy())
        if k == round(duration / dt):
            break
        k1 = rhs(x, z, lns)
        k2 = rhs(x + 0.5 * dt * k1[0], z + 0.5 * dt * k1[1], lns + 0.5 * dt * k1[2])
        k3 = rhs(x + 0.5 * dt * k2[0], z + 0.5 * dt * k2[1], lns + 0.5 * dt * k2[2])
        k4 = rhs(x + dt * k3[0], z + dt * k3[1], lns + dt * k3[2])
        x = x + dt / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        z = z + dt / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        lns = lns + dt / 6 * (k1[2] + 2 * k2[2] + 2 * k3[2] + k4[2])
    return {"x": np.array(xs), "lns": np.array(ls)}


#: The exact check runs over each Sim's demonstrations (every taught part) at this step, or at
#: 0.9 of RK4's stable step where the coupling is faster: the twins are Python per stage.
DT_TWIN = 0.1  # [s]


@pytest.mark.parametrize("name", SIMS)
@pytest.mark.parametrize("scheme", SCHEMES)
def test_paper_mode_adds_nothing_to_the_papers_equations(name: str, scheme: str) -> None:
    from core.reference_rollout import reference_rollout

    team = _team(name)
    coop = replace(team.cooperation, scheme=scheme)
    assert coop.paper_mode  # the config selects it
    agents = [AgentDynamics(a.params, a.table) for a in team.agents]
    x0 = np.stack([a.start for a in team.agents])
    z0 = np.stack([a.params.tau * a.v0 for a in team.agents])
    goal = np.stack([a.goal for a in team.agents])
    duration = max(a.duration for a in team.agents)

    dt = min(DT_TWIN, 0.9 * RK4_STEP_LIMIT / fastest_rate(agents, coop))
    paper = _paper_rollout(agents, coop, x0, z0, goal, duration, dt)
    twin = reference_rollout(agents, coop, x0, z0, goal, duration, dt)
    # bit for bit: the new terms are exact zeros (x + 0.0 == x; (s + 0) / sum(s + 0) == s / sum)
    assert_array_equal(twin["x"], paper["x"])
    assert_array_equal(twin["lns"], paper["lns"])

    # Control: the same twin with the hand-over switched on does move the team, so the check
    # above compares two runs that could differ.
    if scheme == "dynamic" and coop.links.shape[0]:
        moved = reference_rollout(
            agents, replace(coop, handover_rate=1.0), x0, z0, goal, duration, dt
        )
        assert np.max(np.abs(moved["x"] - paper["x"])) > 1e-6 * np.ptp(paper["x"])

    # The compiled loop of the replay against the twin: the same float64 equations in another
    # order of operations; roundings of ~1e-16 of |x| carried through <= 7 500 stable steps.
    ro = rollout(agents, coop, x0, z0, goal, duration, dt)
    scale = float(np.max(np.abs(paper["x"])))
    assert_allclose(ro.x, paper["x"], rtol=0, atol=1e-10 * scale)
    assert_allclose(np.log(ro.phase), paper["lns"], rtol=0, atol=1e-10)


# --- 2. the stored numbers ------------------------------------------------------------------


def _forcing_bound(team: TeamModel) -> list[float]:
    """Per agent, the relative change delta_f / sigma_f of the forcing term that another
    platform may give: the table's refinement bound (TABLE_TOL) plus the Cholesky solve's
    relative error cond(K) eps, with cond(K + sigma_n^2 I) <= 1 + m (sigma_f / sigma_n)^2 for
    m training samples."""
    out = []
    for a in team.agents:
        sf = float(np.max(a.table.signal_std))
        sn = float(np.min(a.table.noise_std))
        out.append(TABLE_TOL + (1.0 + a.X.shape[0] * (sf / sn) ** 2) * EPS)
    return out


def _tolerances(team: TeamModel, steps: int) -> dict[str, float]:
    """Absolute tolerances of the stored numbers of one Sim replay of ``steps`` samples, to
    first order in the forcing term's change delta_f (:func:`_forcing_bound`).

    A constant delta_f moves a DMP's position by delta_f / (alpha beta) (eq. (4) at rest), so a
    position, and every metric in position units, by at most MARGIN times that. sigma_hat (in
    [0, 1]) moves by delta_std / (sigma_f - sigma_n) per sample.
    """
    dx, dsig = 0.0, 0.0
    for a, rel in zip(team.agents, _forcing_bound(team), strict=True):
        sf = float(np.max(a.table.signal_std))
        sn = float(np.min(a.table.noise_std))
        dx = max(dx, MARGIN * rel * sf / (a.params.alpha * a.params.beta))
        dsig = max(dsig, MARGIN * rel * sf / (sf - sn))
    N, n = len(team.agents), team.agents[0].n_dims
    return {
        "position": dx,
        "x_sum": steps * N * n * dx,
        "sigma_step": dsig,
        "sigma_sum": steps * N * dsig,
        # kappa_i = kappa_max sigma_i / sum_j sigma_j: a share moves by at most
        # 2 dsig / sum_j sigma_j; the sums stay above 0.1 wherever shares are not equal
        "kappa_sum": steps * N * team.cooperation.kappa_max * 2 * dsig / 0.1,
        "phase_end": MARGIN * 1e-9,  # ln s: -gamma t / tau slowed by eq. (6), relative rounding
    }


def _numbers(team: TeamModel, scheme: str) -> tuple[dict[str, object], object]:
    r = replay(team, scheme=scheme)
    ro = r.rollout
    got = {
        "metrics": r.metrics,
        "x_sum": float(ro.x.sum()),
        "x_end": ro.x[-1].tolist(),
        "kappa_sum": float(ro.kappa.sum()),
        "sigma_sum": float(np.nansum(ro.sigma_hat)),
        "phase_end": ro.phase[-1].tolist(),
        "leader_sum": int(ro.leader.sum()),
        "x_at": ro.x[::10000].tolist(),
    }
    return got, ro


def _perturbed(team: TeamModel, rng: np.random.Generator) -> TeamModel:
    """The team with every table's mean and std changed by up to the platform bound
    (:func:`_forcing_bound`) times sigma_f, node by node: what another platform could give."""
    agents = []
    for a, rel in zip(team.agents, _forcing_bound(team), strict=True):
        tb = a.table
        sf = tb.signal_std[None, :]
        mean = tb.mean + rel * sf * rng.uniform(-1, 1, tb.mean.shape)
        std = None if tb.std is None else tb.std + rel * sf * rng.uniform(-1, 1, tb.std.shape)
        agents.append(replace(a, table=replace(tb, mean=mean, std=std)))
    return replace(team, agents=tuple(agents))


def _leaves(tree: object, where: str = "") -> dict[str, object]:
    if isinstance(tree, dict):
        return {
            k: v for key, sub in tree.items() for k, v in _leaves(sub, f"{where}/{key}").items()
        }
    if isinstance(tree, list):
        return {
            k: v for i, sub in enumerate(tree) for k, v in _leaves(sub, f"{where}[{i}]").items()
        }
    return {where: tree}


def _kind(path: str) -> str:
    top = path.split("/")[1].split("[")[0]
    return "position" if top in ("metrics", "x_end", "x_at") else top


@pytest.mark.parametrize("name", SIMS)
def test_paper_mode_gives_the_numbers_of_before(name: str) -> None:
    team = _team(name)
    assert team.cooperation.paper_mode  # the config selects it
    rng = np.random.default_rng(0)
    for scheme in SCHEMES:
        got, ro = _numbers(team, scheme)
        tol = _tolerances(team, ro.t.shape[0])
        # The leader (eq. (14): the lowest sigma_hat) may differ at a step where the two lowest
        # sigma_hat are within the tolerance of sigma_hat: its index by at most N - 1 there.
        low = np.sort(ro.sigma_hat, axis=1)
        ties = (
            int(np.sum(low[:, 1] - low[:, 0] <= 2 * tol["sigma_step"])) if low.shape[1] > 1 else 0
        )
        tol["leader_sum"] = float(ties * (low.shape[1] - 1))
        # Where the leader feeds back (the leader scheme), such a tie changes the dynamics, and
        # the first-order bounds do not hold: in paper mode (no certainty floor) the two lowest
        # sigma_hat of Sim 3 are within 1e-12 at 93 % of the steps, so rounding picks the
        # leader there. The spread of the numbers over tables changed by the platform bound,
        # measured here, is then the tolerance (four times the largest of three draws).
        spread: dict[str, float] = {}
        for _ in range(3):
            other, _ro = _numbers(_perturbed(team, rng), scheme)
            flat = _leaves(other)
            for path, value in _leaves(got).items():
                if isinstance(value, float) and isinstance(flat[path], float):
                    spread[path] = max(spread.get(path, 0.0), abs(flat[path] - value))
        ref = _leaves(RUNS[f"{name}/{scheme}"])
        flat = _leaves(got)
        for path, want in ref.items():
            have = flat[path]
            where = f"{name}/{scheme}{path}"
            if isinstance(want, bool | str) or want is None:
                assert have == want, where
            elif path in ("/metrics/dt", "/metrics/duration"):
                assert have == want, where  # settings echoed back: no arithmetic on the way
            else:
                kind = _kind(path)
                allowed = max(tol[kind], 4 * spread.get(path, 0.0))
                assert isinstance(have, int | float), where
                assert abs(have - want) <= allowed, f"{where}: {have!r} vs {want!r} ({allowed:.2g})"
