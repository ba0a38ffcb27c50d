"""Orchestration between the config, the demonstrations and the core: config -> TeamModel.

Kept out of ``core`` so that the core never sees a config file; kept out of ``cli`` so that
scripts and tests can train without typer.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping, Sequence

import numpy as np

from gpdmp_cli.config import AgentConfig, Config
from gpdmp_cli.core.cooperation import Cooperation
from gpdmp_cli.core.demo import Demonstration
from gpdmp_cli.core.dmp import DmpParams
from gpdmp_cli.core.model import AgentModel, IkSettings, RobotSpec, TeamModel
from gpdmp_cli.core.train import train_agent
from gpdmp_cli.errors import ConfigError, FitError


def cooperation_from_config(config: Config, agents: Sequence[AgentModel]) -> Cooperation:
    """Team graph and gains; a link without distance gets the distance of the demonstrated
    starts (the mean first sample of each agent's demonstrations)."""
    names = [a.name for a in agents]
    links, dist, weight = [], [], []
    for lk in config.links:
        i, j = names.index(lk.between[0]), names.index(lk.between[1])
        if agents[i].n_dims != agents[j].n_dims:
            raise FitError(f"link {list(lk.between)} joins agents of different dimensions")
        d = lk.distance
        if d is None:
            d = float(np.linalg.norm(agents[i].start - agents[j].start))
            if d <= 0:
                raise ConfigError(
                    f"link {list(lk.between)}: the agents start at the same point, so the "
                    "distance cannot be taken from the start; give distance = ..."
                )
        links.append((i, j))
        dist.append(d)
        weight.append(lk.weight)
    c = config.cooperation
    return Cooperation(
        n_agents=len(agents),
        links=np.array(links, dtype=np.int64).reshape(-1, 2),
        distance=np.array(dist, dtype=float),
        weight=np.array(weight, dtype=float),
        scheme=c.scheme,
        kappa_max=config.kappa_max,
        normalize=c.normalize,
        eta=c.eta,
        eta_scheme=c.eta_scheme,
        eta_max=c.eta if c.eta_max is None else c.eta_max,
    )


def train_team(
    config: Config,
    demos: Mapping[str, Sequence[Demonstration]],
    provenance: Mapping[str, str] | None = None,
    progress: Callable[[str], None] | None = None,
) -> TeamModel:
    """Train one model per [[agent]] of ``config`` on ``demos`` {agent name: demonstrations}."""
    missing = [a for a in config.agent_names if a not in demos]
    if missing:
        raise ConfigError(
            f"the demonstrations have no agent(s) {missing} (they have {sorted(demos)}); "
            "record them with this config"
        )
    dmp = config.dmp
    params = DmpParams(alpha=dmp.alpha, beta=dmp.beta, gamma=dmp.gamma, tau=dmp.tau, s0=dmp.s0)
    gp = config.gp
    agents = []
    for name in config.agent_names:
        if progress:
            progress(name)
        try:
            agents.append(
                train_agent(
                    name,
                    demos[name],
                    params,
                    regressor=gp.regressor,
                    input_kind=gp.input,
                    hyper={
                        "lengthscale": gp.lengthscale,
                        "signal_std": gp.signal_std,
                        "noise_std": gp.noise_std,
                    },
                    bounds={
                        "lengthscale": gp.lengthscale_bounds,
                        "signal_std": gp.signal_std_bounds,
                        "noise_std": gp.noise_std_bounds,
                    },
                    optimize=gp.optimize,
                    restarts=gp.restarts,
                    n_basis=config.lwr.n_basis,
                    method=gp.method,
                    exact_max=gp.exact_max,
                    max_basis=gp.max_basis,
                )
            )
        except FitError as exc:
            raise FitError(f"agent {name!r}: {exc}") from None
    dims = {a.name: a.n_dims for a in agents}
    if len(set(dims.values())) > 1:
        raise FitError(
            f"all agents of a team must have the same number of position dimensions, got {dims}; "
            "record every agent with the same position columns"
        )
    agents = [_with_robot(a, ac) for a, ac in zip(agents, config.agents, strict=True)]
    coop = cooperation_from_config(config, agents)
    ik = config.ik
    return TeamModel(
        agents=tuple(agents),
        cooperation=coop,
        dt=config.replay.dt,
        duration=config.replay.duration,
        provenance=dict(provenance or {}),
        ik=IkSettings(ik.orientation, ik.tolerance, ik.max_iterations, ik.on_unreachable),
        rerun=config.replay.rerun,
        display_rate=config.replay.display_rate,
    )


def _with_robot(agent: AgentModel, ac: AgentConfig) -> AgentModel:
    """Attach the [[agent]] robot settings, checked against the robot model now (not at replay)."""
    if ac.robot is None:
        return agent
    from gpdmp_cli.robot import load_robot  # the robot layer (Pinocchio) only when needed

    robot = load_robot(ac.robot, ac.base, ac.tool)
    if agent.n_dims != 3:
        raise ConfigError(
            f"agent {agent.name!r} drives a robot ({ac.robot}) but its recording has "
            f"{agent.n_dims} position dimension(s); a robot agent needs x, y, z columns"
        )
    if ac.q_init is not None:
        q = np.asarray(ac.q_init)
        if q.shape != (robot.nq,):
            raise ConfigError(
                f"agent {agent.name!r}: q_init has {q.size} values, "
                f"{ac.robot} has {robot.nq} joints"
            )
        if np.any(q < robot.lower) or np.any(q > robot.upper):
            raise ConfigError(
                f"agent {agent.name!r}: q_init is outside the joint limits of {ac.robot}"
            )
    spec = RobotSpec(robot=ac.robot, base=ac.base, q_init=ac.q_init, tool=ac.tool)
    return dataclasses.replace(agent, robot=spec)
