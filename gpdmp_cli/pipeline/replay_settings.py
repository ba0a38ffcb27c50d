"""Replay-time settings: the cooperation flags of ``gpdmp replay`` and the tables of a
``--config`` file applied to a trained team, flag > file > model, key by key (links matched by
their two agents, in either order)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from gpdmp_cli.config import FORMATIONS, LinkConfig, ReplaySettingsFile
from gpdmp_cli.core.demos.quaternion import matrix_from_quat, normalised
from gpdmp_cli.core.team.cooperation import Cooperation, default_kappa_max
from gpdmp_cli.core.team.model import TeamModel
from gpdmp_cli.errors import ConfigError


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
    rel_pos = None if coop.relative_position is None else coop.relative_position.copy()
    rel_rot = None if coop.relative_rotation is None else coop.relative_rotation.copy()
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
        if kind == "pose" and (link.offset is not None or link.rotation is not None):
            if rel_pos is None or rel_rot is None:
                raise ConfigError(
                    f"--config: [[link]] {[a, b]}: a pose link needs both agents' orientations; "
                    "this model has none"
                )
            rel_pos[e], rel_rot[e] = _grasp(link, sign > 0, rel_pos[e], rel_rot[e])
            dist[e] = float(np.linalg.norm(rel_pos[e]))
        elif link.offset is not None:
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
        coop, distance=dist, weight=weight, formation=tuple(kinds), offset=offset,
        relative_position=rel_pos, relative_rotation=rel_rot,
    )  # fmt: skip


def _grasp(
    link: LinkConfig, forward: bool, r_ab: np.ndarray, R_ab: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """A pose link's relative pose T_ab (r_ab (3,) [position units]: the second tool in the
    first tool's frame; R_ab (3, 3)) with the file's offset and rotation (qw, qx, qy, qz) put
    in, each where given, the model's otherwise. ``forward``: the file names the link in the
    model's order; else its values are T_ba = T_ab^-1 (the first tool in the second's frame:
    R_ba = R_ab^T, r_ba = -R_ab^T r_ab), and so is what it leaves out."""
    r, R = (r_ab, R_ab) if forward else (-R_ab.T @ r_ab, R_ab.T)
    if link.rotation is not None:
        R = matrix_from_quat(normalised(np.asarray(link.rotation, dtype=float)))
    if link.offset is not None:
        r = np.asarray(link.offset, dtype=float)
        if r.shape != (3,):
            raise ConfigError(
                f"--config: [[link]] {list(link.between)}: a pose link's offset must be "
                f"[dx, dy, dz] (the second tool in the first tool's frame), got {list(r)}"
            )
    return (r, R) if forward else (-R.T @ r, R.T)


def replay_settings(
    team: TeamModel, settings: ReplaySettingsFile | None, flags: CooperationFlags
) -> TeamModel:
    """The team with its replay-time settings replaced: flag > ``settings`` (a config file's
    [cooperation], [replay], [ik], [[link]], key by key) > the model's."""
    coop = team.cooperation
    if settings is not None:
        c = dict(settings.cooperation)
        if "kappa_max" in c and c["kappa_max"] is None:
            c["kappa_max"] = default_kappa_max(len(team.agents))
        if "eta" in c and c.get("eta_max") is None:
            c["eta_max"] = c["eta"]  # [cooperation] eta_max defaults to eta
        if "formation" in c:
            coop = dataclasses.replace(coop, formation=(c["formation"],) * coop.links.shape[0])
        coop = dataclasses.replace(coop, **{k: v for k, v in c.items() if k != "formation"})
        coop = _file_links(team, coop, settings)
        team = dataclasses.replace(
            team,
            ik=dataclasses.replace(team.ik, **settings.ik),
            scene=team.scene if settings.scene is None else settings.scene.scene(),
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


def check_flags(flags: CooperationFlags) -> None:
    """ConfigError for a replay-time cooperation flag out of its range."""
    if flags.formation is not None and flags.formation not in FORMATIONS:
        raise ConfigError(f"--formation must be one of {list(FORMATIONS)}, got {flags.formation!r}")
    for opt, v in (
        ("kappa-max", flags.kappa_max),
        ("eta", flags.eta),
        ("handover-rate", flags.handover_rate),
        ("certainty-floor", flags.certainty_floor),
    ):
        if v is not None and not (np.isfinite(v) and v >= 0):
            raise ConfigError(f"--{opt} must be a number >= 0, got {v}")
    if flags.certainty_floor is not None and flags.certainty_floor > 1:
        raise ConfigError(f"--certainty-floor must be in [0, 1], got {flags.certainty_floor}")
