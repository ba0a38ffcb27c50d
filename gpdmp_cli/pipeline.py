"""Orchestration between the config, the demonstrations and the core: config -> TeamModel.

Kept out of ``core`` so that the core never sees a config file; kept out of ``cli`` so that
scripts and tests can train without typer.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from gpdmp_cli.config import AgentConfig, Config, LinkConfig, ReplaySettingsFile
from gpdmp_cli.core.cooperation import Cooperation, offsets_along
from gpdmp_cli.core.demo import Demonstration
from gpdmp_cli.core.dmp import DmpParams
from gpdmp_cli.core.model import AgentModel, IkSettings, RobotSpec, TeamModel
from gpdmp_cli.core.train import train_agent
from gpdmp_cli.errors import ConfigError, FitError


def cooperation_from_config(config: Config, agents: Sequence[AgentModel]) -> Cooperation:
    """Team graph and gains. A distance link without distance gets the distance of the
    demonstrated starts (the mean first sample of each agent's demonstrations), a displacement
    link without offset their difference; every link keeps both (a distance link's offset is
    its distance along the starts' direction), for the other kind's metrics."""
    names = [a.name for a in agents]
    links, dist, weight, kinds, offsets = [], [], [], [], []
    for lk in config.links:
        i, j = names.index(lk.between[0]), names.index(lk.between[1])
        if agents[i].n_dims != agents[j].n_dims:
            raise FitError(f"link {list(lk.between)} joins agents of different dimensions")
        kind = lk.kind(config.cooperation.formation)
        rel = agents[j].start - agents[i].start
        start_d = float(np.linalg.norm(rel))
        if lk.offset is not None:
            off = np.asarray(lk.offset, dtype=float)
            if off.shape != rel.shape:
                raise ConfigError(
                    f"[[link]] {list(lk.between)}: offset has {off.size} values, the agents "
                    f"have {rel.size} position dimension(s)"
                )
            d = float(np.linalg.norm(off))
        else:
            d = start_d if lk.distance is None else lk.distance
            key = "distance" if kind == "distance" else "offset"
            if start_d <= 0 and (lk.distance is None or kind == "displacement"):
                raise ConfigError(
                    f"link {list(lk.between)}: the agents start at the same point, so the "
                    f"{key} cannot be taken from the start; give {key} = ..."
                )
            starts = np.stack([agents[i].start, agents[j].start])
            off = offsets_along(starts, np.array([[0, 1]]), np.array([d]))[0]
        links.append((i, j))
        dist.append(d)
        weight.append(lk.weight)
        kinds.append(kind)
        offsets.append(off)
    c = config.cooperation
    n = agents[0].n_dims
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
        formation=tuple(kinds),
        offset=np.array(offsets, dtype=float).reshape(len(links), n),
        handover_rate=c.handover_rate,
        certainty_floor=c.certainty_floor,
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


@dataclass(frozen=True)
class CooperationFlags:
    """Replay-time command-line settings (None: not given). formation applies to every link;
    kappa_max, eta, handover_rate, certainty_floor as in [cooperation]."""

    formation: str | None = None
    kappa_max: float | None = None
    eta: float | None = None
    handover_rate: float | None = None
    certainty_floor: float | None = None


def _file_links(team: TeamModel, coop: Cooperation, settings: ReplaySettingsFile) -> Cooperation:
    """The [[link]] tables of a replay settings file applied to the model's links (matched by
    their two agents, in either order; an unknown link is an error)."""
    names = list(team.names)
    pairs = [(names[int(i)], names[int(j)]) for i, j in coop.links]
    kinds = list(coop.kinds)
    dist = coop.distance.astype(float).copy()
    weight = coop.weight.astype(float).copy()
    offset = None if coop.offset is None else coop.offset.copy()
    team_kind = settings.cooperation.get("formation")
    for entry in settings.links:
        a, b = entry["between"]
        if (a, b) in pairs:
            e, sign = pairs.index((a, b)), 1.0
        elif (b, a) in pairs:
            e, sign = pairs.index((b, a)), -1.0
        else:
            raise ConfigError(
                f"--config: [[link]] between {[a, b]} is not a link of the model; its links "
                f"are {[list(p) for p in pairs]}"
            )
        link = LinkConfig(**entry)
        kind = link.kind(link.formation or team_kind or kinds[e])
        if link.offset is not None:
            off = sign * np.asarray(link.offset, dtype=float)
            if offset is None or off.shape != offset[e].shape:
                raise ConfigError(
                    f"--config: [[link]] {[a, b]}: offset has {off.size} values, the agents "
                    f"have {team.agents[0].n_dims} position dimension(s)"
                )
            offset[e] = off
            dist[e] = float(np.linalg.norm(off))
        if link.distance is not None:
            if offset is not None and dist[e] > 0:
                offset[e] *= link.distance / dist[e]
            dist[e] = link.distance
        if "weight" in entry:
            weight[e] = link.weight
        kinds[e] = kind
    return dataclasses.replace(
        coop, distance=dist, weight=weight, formation=tuple(kinds), offset=offset
    )


def replay_settings(
    team: TeamModel, settings: ReplaySettingsFile | None, flags: CooperationFlags
) -> TeamModel:
    """The team with its replay-time settings replaced: flag > ``settings`` (a config file's
    [cooperation], [replay], [ik], [[link]], key by key) > the model's."""
    coop = team.cooperation
    if settings is not None:
        c = dict(settings.cooperation)
        if "kappa_max" in c and c["kappa_max"] is None:
            c["kappa_max"] = 5.0 * len(team.agents)
        if "eta" in c and c.get("eta_max") is None:
            c["eta_max"] = c["eta"]  # [cooperation] eta_max defaults to eta
        if "formation" in c:
            coop = dataclasses.replace(coop, formation=(c["formation"],) * coop.links.shape[0])
        coop = dataclasses.replace(coop, **{k: v for k, v in c.items() if k != "formation"})
        coop = _file_links(team, coop, settings)
        team = dataclasses.replace(
            team,
            ik=dataclasses.replace(team.ik, **settings.ik),
            **{k: v for k, v in settings.replay.items()},
        )
    given = {k: v for k, v in dataclasses.asdict(flags).items() if v is not None}
    if "formation" in given:
        given["formation"] = (given["formation"],) * coop.links.shape[0]
    if "eta" in given:
        given.setdefault("eta_max", given["eta"])
    coop = dataclasses.replace(coop, **given)
    if "displacement" in coop.kinds and coop.offset is None:
        raise ConfigError("a displacement formation needs the links' offsets; give offset = ...")
    return dataclasses.replace(team, cooperation=coop)
