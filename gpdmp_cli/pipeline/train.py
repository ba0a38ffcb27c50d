"""The train workflow: demos.h5 + config -> model.h5 (``gpdmp train``).

``train_team`` is the step between the config, the demonstrations and the core (config ->
TeamModel): kept out of ``core`` so that the core never sees a config file, out of ``cli`` so
that scripts and tests train without typer. ``train_files`` adds the files around it.
"""

from __future__ import annotations

import dataclasses
import sys
import time
import warnings
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import numpy as np

from gpdmp_cli.config import AgentConfig, Config, config_from_text
from gpdmp_cli.config.sections import HANDOVER_PER_ALPHA, hand_over_rate
from gpdmp_cli.config.team import LinkConfig
from gpdmp_cli.core.demos.demo import Demonstration
from gpdmp_cli.core.demos.quaternion import matrix_from_quat, normalised
from gpdmp_cli.core.dmp.fit_notes import render_notes
from gpdmp_cli.core.dmp.model import AgentModel, RobotSpec
from gpdmp_cli.core.dmp.train import train_agent, train_agent_with_orientation
from gpdmp_cli.core.dmp.train_settings import TrainSettings
from gpdmp_cli.core.team.cooperation import Cooperation, offsets_along
from gpdmp_cli.core.team.model import IkSettings, TeamModel
from gpdmp_cli.errors import ConfigError, FitError, GpdmpError, GpdmpWarning, ModelFileError
from gpdmp_cli.io.atomic import Output, OutputRun
from gpdmp_cli.io.demos import DemoFile, read_demos
from gpdmp_cli.io.model import write_model
from gpdmp_cli.io.run_ids import file_sha256


def cooperation_from_config(config: Config, agents: Sequence[AgentModel]) -> Cooperation:
    """Team graph and gains. A distance link without distance gets the distance of the
    demonstrated starts (the mean first sample of each agent's demonstrations), a displacement
    link without offset their difference; every link keeps both (a distance link's offset is
    its distance along the starts' direction), for the other kind's metrics."""
    names = [a.name for a in agents]
    links, dist, weight, kinds, offsets, rel_pos, rel_rot = [], [], [], [], [], [], []
    oriented = all(a.orientation is not None for a in agents)
    for lk in config.links:
        i, j = names.index(lk.between[0]), names.index(lk.between[1])
        if agents[i].n_dims != agents[j].n_dims:
            raise FitError(f"link {list(lk.between)} joins agents of different dimensions")
        kind = lk.kind(config.cooperation.formation, oriented)
        if kind == "pose" and not oriented:
            raise ConfigError(
                f"[[link]] {list(lk.between)}: a pose link needs both agents' orientations, "
                "but their demonstrations have none (or [dmp] orientation is off); record "
                'the tool orientation, or use formation = "displacement"'
            )
        rel = agents[j].start - agents[i].start
        start_d = float(np.linalg.norm(rel))
        if oriented:
            rp, rr = _grasp(agents[i], agents[j], lk if kind == "pose" else None)
            rel_pos.append(rp)
            rel_rot.append(rr)
        if kind == "pose":
            links.append((i, j))
            dist.append(start_d)
            weight.append(lk.weight)
            kinds.append(kind)
            offsets.append(rel)
            continue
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
        handover_rate=_handover(config, agents, links, weight),
        certainty_floor=c.certainty_floor,
        relative_position=np.array(rel_pos, dtype=float).reshape(-1, 3) if oriented else None,
        relative_rotation=np.array(rel_rot, dtype=float).reshape(-1, 3, 3) if oriented else None,
    )


def _handover(
    config: Config, agents: Sequence[AgentModel], links: Sequence[tuple[int, int]],
    weight: Sequence[float],
) -> float:  # fmt: skip
    """[cooperation] handover_rate, or the derived one (``config.sections.hand_over_rate``) for
    the agents' gains, the control step and the link graph (deg_i + deg_j bounds its largest
    Laplacian eigenvalue, as ``core.team.rollout.fastest_rate``)."""
    given = config.cooperation.handover_rate
    if given is not None:
        return float(given)
    deg = np.zeros(len(agents))
    for (i, j), w in zip(links, weight, strict=True):
        deg[i] += w
        deg[j] += w
    spectral = max((deg[i] + deg[j] for i, j in links), default=0.0)
    p = agents[0].params
    return hand_over_rate(p.alpha, p.tau, config.replay.dt, spectral)


def handover_line(team: TeamModel, config: Config) -> str | None:
    """What train says about a derived velocity hand-over (None: given, or no links)."""
    c = team.cooperation
    if config.cooperation.handover_rate is not None or not c.links.shape[0]:
        return None
    p = team.agents[0].params
    full = HANDOVER_PER_ALPHA * p.alpha
    capped = c.handover_rate < full * (1 - 1e-12)
    why = (f"capped from {full:.4g} so that RK4 stays stable at dt = {team.dt:g} s"
           if capped else "the spring's rate times 200")  # fmt: skip
    return (
        f"velocity hand-over rho = {c.handover_rate:.4g} (derived as {HANDOVER_PER_ALPHA:g} "
        f"alpha: {why}); set [cooperation] handover_rate to choose it"
    )


def _grasp(a: AgentModel, b: AgentModel, lk: LinkConfig | None) -> tuple[np.ndarray, np.ndarray]:
    """The relative pose T_a^T T_b of two agents with orientation: b's position in a's tool
    frame (3,) and b's rotation in a's (3, 3), from their mean first samples, or from the
    link's offset and rotation when it gives them (``lk``, a pose link)."""
    assert a.orientation is not None and b.orientation is not None
    Ra = matrix_from_quat(a.orientation.start)
    rp = Ra.T @ (b.start - a.start)
    rr = Ra.T @ matrix_from_quat(b.orientation.start)
    if lk is not None and lk.offset is not None:
        rp = np.asarray(lk.offset, dtype=float)
        if rp.shape != (3,):
            raise ConfigError(f"[[link]] {list(lk.between)}: offset must be [dx, dy, dz]")
    if lk is not None and lk.rotation is not None:
        rr = matrix_from_quat(normalised(np.asarray(lk.rotation, dtype=float)))
    return rp, rr


def team_duration(config: Config, demos: Mapping[str, Sequence[Demonstration]]) -> float:
    """The longest demonstration of the team [s] (what derived DMP gains are scaled to; one
    duration for all, so the agents' phases run together); 1 s without any."""
    lengths = [d.duration for name in config.agent_names for d in demos.get(name, ())]
    return max(lengths) if lengths else 1.0


def gains_line(team: TeamModel, config: Config) -> str | None:
    """What ``gpdmp train`` says of the DMP gains it derived, or None if all were given."""
    if not config.dmp.derived or not team.agents:
        return None
    p = team.agents[0].params
    given = [k for k in ("alpha", "beta", "gamma") if k not in config.dmp.derived]
    kept = f"; {', '.join(given)} as given" if given else ""
    longest = max(a.duration for a in team.agents)
    return (
        f"DMP gains alpha = {p.alpha:.4g}, beta = {p.beta:.4g}, gamma = {p.gamma:.4g} "
        f"(tau = {p.tau:g} s): derived from the longest demonstration ({longest:.3g} s) as "
        f"alpha = 25 tau / D, beta = alpha / 4, gamma = 5 tau / D{kept}; set [dmp] alpha, beta, "
        "gamma to choose them"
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
    params = config.dmp_params(team_duration(config, demos))
    settings = config.train_settings()
    for ac in config.agents:  # every check that needs no fit, before the first fit
        _check_agent(ac, demos[ac.name][0].n_dims if demos[ac.name] else 0, settings)
    learn_orientation = _learn_orientation(config, demos)
    train = train_agent_with_orientation if learn_orientation else train_agent
    agents = []
    for name in config.agent_names:
        if progress:
            progress(name)
        try:
            agents.append(train(name, demos[name], params, settings))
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
        ik=IkSettings(
            ik.orientation or ("taught" if learn_orientation else "hold"),
            ik.tolerance,
            ik.max_iterations,
            ik.on_unreachable,
            ik.min_distance,
            ik.avoid,
        ),
        scene=config.scene.scene(),
        rerun=config.replay.rerun,
        display_rate=config.replay.display_rate,
        signal_rate=config.replay.signal_rate,
    )


def _learn_orientation(config: Config, demos: Mapping[str, Sequence[Demonstration]]) -> bool:
    """True when the team learns orientations: [dmp] orientation "auto" and every agent's
    demonstrations carry one (with x, y, z positions). A team where only some do learns
    positions only, with a GpdmpWarning that says which agents lack it."""
    if config.dmp.orientation == "off":
        return False
    has = {
        n: bool(demos[n]) and all(d.quat is not None for d in demos[n]) for n in config.agent_names
    }
    if not any(has.values()):
        return False
    without = [n for n, v in has.items() if not v]
    if without:
        warnings.warn(
            f"agents {without} have no tool orientation, so the team learns positions only; "
            "record every agent's orientation (quaternion columns qw, qx, qy, qz or a "
            'joint-space log), or set [dmp] orientation = "off" to silence this',
            GpdmpWarning,
            stacklevel=2,
        )
        return False
    return True


def _check_agent(ac: AgentConfig, n_dims: int, settings: TrainSettings) -> None:
    """What can be checked of an [[agent]] before training it: hyperparameter counts against
    its dimensions, and its robot (Pinocchio model, q_init) against the robot model."""
    for key, value in settings.hyper.items():
        if value is not None and len(value) not in (1, n_dims):
            raise ConfigError(
                f"agent {ac.name!r}: [gp] {key} has {len(value)} values but the agent has "
                f"{n_dims} dimension(s); give one value{'' if n_dims == 1 else f' or {n_dims}'}"
            )
    if ac.robot is None:
        return
    from gpdmp_cli.robot import load_robot  # the robot layer (Pinocchio) only when needed

    try:
        robot = load_robot(ac.robot, ac.base, ac.tool)
    except GpdmpError as exc:  # an unknown robot name: say whose it is
        raise type(exc)(f"agent {ac.name!r}: {exc}") from None
    if n_dims != 3:
        raise ConfigError(
            f"agent {ac.name!r} drives a robot ({ac.robot}) but its recording has "
            f"{n_dims} position dimension(s); a robot agent needs x, y, z columns"
        )
    if ac.q_init is not None:
        q = np.asarray(ac.q_init)
        if q.shape != (robot.nq,):
            raise ConfigError(
                f"agent {ac.name!r}: q_init has {q.size} values, {ac.robot} has {robot.nq} joints"
            )
        if np.any(q < robot.lower) or np.any(q > robot.upper):
            raise ConfigError(
                f"agent {ac.name!r}: q_init is outside the joint limits of {ac.robot}"
            )


def _with_robot(agent: AgentModel, ac: AgentConfig) -> AgentModel:
    """Attach the [[agent]] robot settings (checked by ``_check_agent`` before training)."""
    if ac.robot is None:
        return agent
    spec = RobotSpec(robot=ac.robot, base=ac.base, q_init=ac.q_init, tool=ac.tool)
    return dataclasses.replace(agent, robot=spec)


def _fmt(values: np.ndarray) -> str:
    """The values, 4 digits each; "-" for NaN (a dimension that does not move has no fit)."""
    return ", ".join("-" if np.isnan(v) else f"{v:.4g}" for v in values)


def agent_summary(a: AgentModel) -> list[str]:
    """Printable per-agent summary lines."""
    m = a.X.shape[0]
    lines = [
        f"agent {a.name}: {a.regressor.upper()}, {a.n_dims}-D"
        + (" + orientation (3 rotation coordinates)" if a.orientation is not None else "")
        + f", m = {m} training samples from {len(a.demos)} demonstration(s)"
    ]
    if a.regressor == "gp":
        lines.append(
            f"  lengthscale [{a.input_kind.replace('_', '-')}] = {_fmt(a.lengthscale)}; "
            f"signal_std = {_fmt(a.signal_std)}; noise_std = {_fmt(a.noise_std)}"
        )
        lines.append(f"  log marginal likelihood = {_fmt(a.log_marginal_likelihood)}")
    lines.append(
        f"  fit RMSE of the forcing targets = {_fmt(a.fit_rmse)} "
        f"(targets RMS {_fmt(np.sqrt(np.mean(a.Y**2, axis=0)))})"
    )
    tb = a.table
    lines.append(
        f"  predictor: {tb.n_nodes} log-phase nodes in [{tb.lo:.3f}, {tb.hi:.3f}], "
        f"max interpolation error mean {tb.error_mean:.2g}, std {tb.error_std:.2g}"
    )
    lines.extend(f"  {note}" for note in render_notes(a))
    lines.extend(f"  diagnostic {dg.code}: {dg.message}; {dg.fix}" for dg in a.diagnostics)
    return lines


def stored_config(df: DemoFile, path: str | Path = "the demonstration file") -> Config:
    """The config a demos file (read from ``path``) was recorded with, parsed again (paths
    relative to the folder of the config file it came from)."""
    if not df.config_text.strip():
        raise ModelFileError(
            f"{path} does not hold the config it was recorded with (attribute 'config'); "
            "pass the config: gpdmp train DEMOS.h5 --config CONFIG.toml"
        )
    return config_from_text(df.config_text, Path(df.config_dir or "."))


def _quiet(_line: str) -> None:
    """An echo that drops every line."""


def train_files(
    demos_path: Path,
    config: Config | None,
    output: Path,
    echo: Callable[[str], None] = _quiet,
    strict: bool = False,
    force: bool = False,
) -> TeamModel:
    """Read demos, train, write the model; returns the team. ``config`` None: the stored one.
    Progress ("training agent ...") goes to stderr, the summary to ``echo``. strict: a
    diagnosis (``core.dmp.diagnostics``) is a FitError, and nothing is written. The output is
    checked before training (``io.atomic.OutputRun``); force: replace a read-only one."""
    inputs: dict[str, Path] = {"demonstration file": demos_path}
    if config is not None and config.path is not None:
        inputs["config"] = config.path
    run = OutputRun([Output("--output", output)], inputs, force)
    df = read_demos(demos_path)
    cfg = config if config is not None else stored_config(df, demos_path)
    t0 = time.perf_counter()

    def progress(name: str) -> None:
        print(f"training agent {name} ...", file=sys.stderr, flush=True)

    team = train_team(
        cfg,
        df.demos,
        provenance={
            "config": cfg.text,
            "demos_sha256": file_sha256(demos_path).removeprefix("sha256:"),
            "demos_file": str(demos_path.resolve()),
        },
        progress=progress,
    )
    found = [(a.name, dg) for a in team.agents for dg in a.diagnostics]
    if strict and found:
        name, dg = found[0]
        more = f" (and {len(found) - 1} more)" if len(found) > 1 else ""
        raise FitError(
            f"--strict: agent {name!r}: {dg.code}: {dg.message}{more}; {dg.fix} — nothing written"
        )
    with run:
        write_model(output, team)
    for line in (gains_line(team, cfg), handover_line(team, cfg)):
        if line:
            echo(line)
    for a in team.agents:
        for line in agent_summary(a):
            echo(line)
    echo(f"wrote {output} ({time.perf_counter() - t0:.1f} s)")
    return team
