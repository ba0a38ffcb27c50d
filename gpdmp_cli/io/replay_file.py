"""The replay file ``replay.h5`` (written by ``write_replay``, read back into plain arrays by
``read_replay`` for plots and scripts) and ``metrics.json``.

Layout (schema 1.x; root attrs ``format = "gpdmp-replay"``, ``schema_version``, ``cooperation``,
``dt`` [s], ``duration`` [s], ``tau``, ``model_file``, ``metrics`` (the metrics as JSON),
``agent_order``, ``gpdmp_version``, ``created``, ``run_id``, ``run_outputs``: JSON list of the
run's other files, each {"path" relative to replay.h5's folder, and "run_id", "sha256" or both}).
Time series are chunked and gzip-compressed (level 1, byte shuffle: 64 MB -> 14 MB for the
150 s Exp 2 replay, +0.3 s to write); t, x and p_tool are float64, the other float series
float32 (7 significant digits: q to 2e-7 rad, plenty for a plot or a robot) — ``read_replay``
returns float64 throughout:

    /agents/<name>/t        (T,) time from 0 [s]
    /agents/<name>/x        (T, n) reproduced position
    /agents/<name>/xd       (T, n) velocity [unit/s]
    /agents/<name>/phase    (T,) phase s (not ln s)
    /agents/<name>/sigma    (T,) normalised sigma_hat in [0, 1] (NaN without variance)
    /agents/<name>/kappa    (T,) coupling gain
    /agents/<name>/eta      (T,) phase-slowing gain
    /agents/<name>/c        (T, n) coupling term eq. (7)
    /agents/<name>/goal, start  (n,)
    /agents/<name>/q        (T, nq) joint trajectory [rad] (robot agents; attrs robot,
                            joint_names)
    /agents/<name>/ik_residual  (T,) tool-position error of the IK [m]
    /agents/<name>/p_tool   (T, 3) tool position from forward kinematics of q [m]
    /agents/<name>/ik_converged, at_limit, velocity_exceeded  (T,) bool flags per step
    /agents/<name>/x_measured  (T, n) what the simulated arm measured (closed-loop replays:
                            --plant, --hold; the metrics' closed_loop entry says how)
    /agents/<name>/quat     (T, 4) reproduced tool orientation, unit quaternions (w, x, y, z)
                            (agents with orientation); goal_quat, start_quat (4,)
    /agents/<name>/quat_tool  (T, 4) tool orientation from forward kinematics of q (robot
                            agents with orientation); ik_orientation_error (T,) [rad]
    /team/leader            (T,) index (in agent_order) of the agent with the lowest sigma_hat
    /team/links             (L, 2) agent indices; /team/distance (L,) d_ij; attrs formation
                            (JSON list, one kind per link), handover_rate, certainty_floor
    /team/offset            (L, n) desired x_second - x_first of each link (when known)
    /team/formation_error   (T, L) each link's error in its own kind: |‖x_j - x_i‖ - d_ij|
                            (distance) or ‖(x_j - x_i) - offset‖ (displacement)
    /team/tilt              (T, L) angle between x_j - x_i and the offset [deg] (NaN in 1-D)
"""

from __future__ import annotations

import datetime as _dt
import json
import math
import warnings
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from gpdmp_cli._version import __version__
from gpdmp_cli.core.team.model import TeamModel
from gpdmp_cli.core.team.replay import ReplayResult
from gpdmp_cli.core.team.team_metrics import link_errors
from gpdmp_cli.errors import GpdmpError, GpdmpWarning, ModelFileError
from gpdmp_cli.io.atomic import atomic_h5, write_bytes_atomic
from gpdmp_cli.io.hdf5.deflated import DeflatedSeries, SeriesPacker
from gpdmp_cli.io.hdf5.files import open_gpdmp_h5
from gpdmp_cli.io.run_ids import set_problems

FORMAT = "gpdmp-replay"
#: Arrays of at least this many values are compressed (``write_replay``).
COMPRESS_MIN = 1024


def _s(value: object) -> str:
    return value.decode() if isinstance(value, bytes) else str(value)


def _clean(value: Any) -> Any:
    """NaN and +-inf -> None (in dicts, lists and tuples, numpy scalars too) so that
    metrics.json is valid JSON."""
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_clean(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def metrics_json(metrics: dict[str, Any]) -> str:
    return json.dumps(_clean(metrics), indent=2, allow_nan=False)


def write_replay(
    path: str | Path,
    team: TeamModel,
    result: ReplayResult,
    model_file: str = "",
    arms: Sequence[Any] | None = None,
    outputs: Sequence[Mapping[str, str]] = (),
    packer: SeriesPacker | None = None,
) -> None:
    """Write a replay atomically. arms: per agent None or an object with q (T, nq),
    residual (T,), p_tool (T, 3), converged, at_limit, velocity_exceeded (T,) (robot replay);
    outputs: the run's other files (``run_outputs``, checked by ``set_problems``); packer: the
    series already deflated for it (``prepack``; the others are deflated here)."""
    ro = result.rollout
    st = result.settings
    with atomic_h5(path, FORMAT) as f, DeflatedSeries() as series:
        f.attrs["cooperation"] = st.cooperation.scheme
        f.attrs["dt"] = st.dt
        f.attrs["duration"] = st.duration
        f.attrs["tau"] = st.tau
        f.attrs["model_file"] = model_file
        f.attrs["metrics"] = metrics_json(result.metrics)
        f.attrs["agent_order"] = json.dumps(list(team.names))
        f.attrs["gpdmp_version"] = __version__
        f.attrs["created"] = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
        f.attrs["run_outputs"] = json.dumps([dict(o) for o in outputs])
        for key, a, exact in replay_series(team, result, arms):
            packed = packer.take(key, a) if packer is not None else None
            group, name = key.rsplit("/", 1)
            g = f.require_group(group)
            if packed is not None:
                series.put_packed(g, name, packed)
            elif a.size < COMPRESS_MIN:
                g[name] = a
            else:
                series.put(g, name, _stored(a, exact))
        for i, name in enumerate(team.names):
            g = f[f"agents/{name}"]
            g["goal"] = st.goal[i]
            g["start"] = st.start[i]
            if ro.quat is not None and st.goal_quat is not None and st.start_quat is not None:
                g["goal_quat"] = st.goal_quat[i]
                g["start_quat"] = st.start_quat[i]
            arm = arms[i] if arms is not None else None
            if arm is not None:
                g.attrs["robot"] = arm.robot.name
                g.attrs["joint_names"] = json.dumps(list(arm.robot.joint_names))
        tg = f.require_group("team")
        coop = st.cooperation
        tg.attrs["formation"] = json.dumps(list(coop.kinds))
        tg.attrs["handover_rate"] = coop.handover_rate
        tg.attrs["certainty_floor"] = coop.certainty_floor
        tg["links"] = coop.links.astype(np.int64).reshape(-1, 2)
        tg["distance"] = coop.distance
        if coop.offset is not None:
            tg["offset"] = coop.offset
        if coop.relative_position is not None and coop.relative_rotation is not None:
            tg["relative_position"] = coop.relative_position
            tg["relative_rotation"] = coop.relative_rotation


def replay_series(
    team: TeamModel, result: ReplayResult, arms: Sequence[Any] | None
) -> Iterator[tuple[str, np.ndarray, bool]]:
    """(path in replay.h5, array, exact) of every time series of the replay (the layout
    above): the rollout's and the team's, and each arm's where ``arms`` has one. exact: kept
    in float64 (``_stored``)."""
    ro = result.rollout
    coop = result.settings.cooperation
    for i, name in enumerate(team.names):
        g = f"agents/{name}/"
        yield g + "t", ro.t, True
        yield g + "x", ro.x[:, i], True
        yield g + "xd", ro.xd[:, i], False
        yield g + "phase", ro.phase[:, i], False
        yield g + "sigma", ro.sigma_hat[:, i], False
        yield g + "kappa", ro.kappa[:, i], False
        yield g + "eta", ro.eta[:, i], False
        yield g + "c", ro.c[:, i], False
        if result.measured is not None:
            yield g + "x_measured", result.measured[:, i], True
        st = result.settings
        if ro.quat is not None and st.goal_quat is not None and st.start_quat is not None:
            yield g + "quat", ro.quat[:, i], True
        arm = arms[i] if arms is not None else None
        if arm is not None:
            yield g + "q", arm.q, False
            yield g + "ik_residual", arm.residual, False
            yield g + "p_tool", arm.p_tool, True
            yield g + "ik_converged", arm.converged, False
            yield g + "at_limit", arm.at_limit, False
            yield g + "velocity_exceeded", arm.velocity_exceeded, False
            if ro.quat is not None and arm.quat_tool is not None:
                yield g + "quat_tool", arm.quat_tool, True
                if arm.orientation_error is not None:
                    yield g + "ik_orientation_error", arm.orientation_error, False
    yield "team/leader", ro.leader, False
    yield "team/formation_error", result.formation_error, False
    if coop.offset is not None:
        yield "team/tilt", _tilt(result, arms), False


def prepack(
    packer: SeriesPacker,
    team: TeamModel,
    result: ReplayResult,
    arms: Sequence[Any] | None,
    team_series: bool = True,
) -> None:
    """Start deflating the replay's series (``replay_series``) before replay.h5 is written:
    what ``write_replay`` of the same arrays then takes from ``packer``. Call it again once
    the arms are solved: a series packed from the same array is not packed twice, one of a
    changed array is packed anew. team_series False: not the team's (``team/``), which a
    robot team computes again on the reached positions."""
    for key, a, exact in replay_series(team, result, arms):
        if a.size >= COMPRESS_MIN and (team_series or not key.startswith("team/")):
            packer.pack(key, a, _stored_dtype(a, exact))


def _tilt(result: ReplayResult, arms: Sequence[Any] | None) -> np.ndarray:
    """(T, L) [deg] each link's tilt, of the positions the arms reached (their ``p_tool``; the
    reproduced ones for Cartesian agents): the result's own (``ReplayResult.tilt``, computed
    with its metrics on those positions) where it has one."""
    if result.tilt is not None:
        return result.tilt
    reached = result.rollout.x.copy()
    for i, arm in enumerate(arms or ()):
        if arm is not None:
            reached[:, i] = arm.p_tool
    return link_errors(reached, result.settings.cooperation).tilt_deg


def _stored_dtype(a: np.ndarray, exact: bool) -> np.dtype:
    """The type replay.h5 stores a time series as: float64 as float32 unless ``exact`` (time
    and the positions the metrics are computed on stay float64), the others as they are."""
    return np.dtype(np.float32) if not exact and a.dtype == np.float64 else a.dtype


def _stored(a: np.ndarray, exact: bool) -> np.ndarray:
    """A time series as replay.h5 stores it (``_stored_dtype``): chunked and compressed (gzip
    level 1 with byte shuffle: standard HDF5, readable by every tool; the chunks deflated in
    threads by ``io.hdf5.deflated.DeflatedSeries``)."""
    a = np.asarray(a)
    return a.astype(_stored_dtype(a, exact), copy=False)


def _get(g: h5py.Group, name: str) -> np.ndarray:
    """A dataset as written by ``write_replay``, float32 widened back to float64."""
    a = g[name][()]
    return a.astype(np.float64) if a.dtype == np.float32 else a


def warn_mixed(path: str | Path) -> None:
    """A GpdmpWarning if the replay ``path`` (about to be replaced) and its co-outputs come
    from different runs: a run was killed between its renames."""
    if not Path(path).is_file():
        return
    problems = set_problems(path)
    if problems:
        warnings.warn(
            f"{path} and the files of its run are a mixed set ({'; '.join(problems)}): an "
            "earlier run was killed while it published them; this run replaces them",
            GpdmpWarning,
            stacklevel=2,
        )


def write_text_atomic(path: str | Path, text: str) -> None:
    """Write a small text file (metrics.json) atomically."""
    write_bytes_atomic(path, text.encode("utf-8"))


@dataclass(frozen=True, eq=False)
class AgentTrack:
    """One agent of a replay.

    x, xd, c: (T, n) reproduced position [unit], velocity [unit/s], coupling term eq. (7).
    phase, sigma, kappa, eta: (T,) phase s, normalised sigma_hat in [0, 1] (NaN without
        variance), coupling gain kappa and phase-slowing gain eta.
    goal, start: (n,) [unit].
    p_tool: (T, 3) tool position from the forward kinematics of q [m], or None (Cartesian).
    q: (T, nq) joint trajectory [rad] or None; robot: the robot's name or None.
    quat: (T, 4) reproduced orientation (w, x, y, z), quat_tool (T, 4) FK's, goal_quat (4,):
        for agents with orientation, else None.
    """

    name: str
    x: np.ndarray
    xd: np.ndarray
    phase: np.ndarray
    sigma: np.ndarray
    kappa: np.ndarray
    eta: np.ndarray
    c: np.ndarray
    goal: np.ndarray
    start: np.ndarray
    p_tool: np.ndarray | None = None
    q: np.ndarray | None = None
    robot: str | None = None
    quat: np.ndarray | None = None
    quat_tool: np.ndarray | None = None
    goal_quat: np.ndarray | None = None

    @property
    def position(self) -> np.ndarray:
        """(T, n): the tool position when the arm was solved, else the reproduced x."""
        return self.p_tool if self.p_tool is not None else self.x


@dataclass(frozen=True, eq=False)
class ReplayData:
    """A whole replay file.

    t: (T,) time from 0 [s]; leader: (T,) index (in ``agents``) of the most certain agent;
    links: (L, 2) agent indices; distance: (L,) d_ij [unit]; formation_error: (T, L) [unit],
    each link in its own kind. cooperation: the scheme name; dt, duration [s]; tau [1];
    model_file: the model it was replayed from (absolute path as written, may be "");
    metrics: the metrics dict. formation: (L,) link kinds; handover_rate, certainty_floor [1];
    offset (L, n) and tilt (T, L) [deg], or None (files written before formation kinds, which
    are in paper mode).
    """

    path: Path
    cooperation: str
    dt: float
    duration: float
    tau: float
    model_file: str
    metrics: dict[str, Any]
    t: np.ndarray
    agents: tuple[AgentTrack, ...]
    leader: np.ndarray
    links: np.ndarray
    distance: np.ndarray
    formation_error: np.ndarray
    formation: tuple[str, ...] = ()
    handover_rate: float = 0.0
    certainty_floor: float = 0.0
    offset: np.ndarray | None = None
    tilt: np.ndarray | None = None

    @property
    def paper_mode(self) -> bool:
        """The paper's model: distance links, no hand-over, no certainty floor."""
        return (
            all(k == "distance" for k in self.formation)
            and self.handover_rate == 0.0
            and self.certainty_floor == 0.0
        )

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(a.name for a in self.agents)

    @property
    def n_dims(self) -> int:
        """Dimensions of the plotted positions (3 for solved arms)."""
        return int(self.agents[0].position.shape[1])

    @property
    def has_robots(self) -> bool:
        return any(a.p_tool is not None for a in self.agents)


def read_replay(path: str | Path) -> ReplayData:
    """Read a replay file; ModelFileError if it is missing, not a replay, or incomplete."""
    p = Path(path)
    with open_gpdmp_h5(p, FORMAT) as f:
        try:
            names = json.loads(_s(f.attrs["agent_order"]))
            agents = []
            t = None
            for name in names:
                g = f[f"agents/{name}"]
                ta = _get(g, "t")
                if t is None:
                    t = ta
                elif ta.shape != t.shape or not np.array_equal(ta, t):
                    raise ModelFileError(f"{p}: agent {name!r} has a different time axis")
                opt = {k: _get(g, k) for k in ("p_tool", "q", "quat", "quat_tool") if k in g}
                agents.append(
                    AgentTrack(
                        name=name,
                        **{k: _get(g, k) for k in ("x", "xd", "phase", "sigma", "kappa", "eta")},
                        c=_get(g, "c"),
                        goal=g["goal"][()],
                        start=g["start"][()],
                        p_tool=opt.get("p_tool"),
                        q=opt.get("q"),
                        robot=_s(g.attrs["robot"]) if "robot" in g.attrs else None,
                        quat=opt.get("quat"),
                        quat_tool=opt.get("quat_tool"),
                        goal_quat=g["goal_quat"][()] if "goal_quat" in g else None,
                    )
                )
            if t is None:
                raise ModelFileError(f"{p} is a replay file without agents")
            tg = f["team"]
            data = ReplayData(
                path=p,
                cooperation=_s(f.attrs["cooperation"]),
                dt=float(f.attrs["dt"]),
                duration=float(f.attrs["duration"]),
                tau=float(f.attrs["tau"]),
                model_file=_s(f.attrs.get("model_file", "")),
                metrics=json.loads(_s(f.attrs["metrics"])),
                t=t,
                agents=tuple(agents),
                leader=tg["leader"][()],
                links=tg["links"][()].reshape(-1, 2),
                distance=tg["distance"][()],
                formation_error=_get(tg, "formation_error"),
                formation=tuple(json.loads(_s(tg.attrs["formation"])))
                if "formation" in tg.attrs
                else ("distance",) * tg["links"].shape[0],
                handover_rate=float(tg.attrs.get("handover_rate", 0.0)),
                certainty_floor=float(tg.attrs.get("certainty_floor", 0.0)),
                offset=tg["offset"][()] if "offset" in tg else None,
                tilt=_get(tg, "tilt") if "tilt" in tg else None,
            )
        except GpdmpError:
            raise
        except (KeyError, ValueError, TypeError, json.JSONDecodeError) as exc:
            raise ModelFileError(f"{p} is an incomplete or corrupt replay file ({exc})") from None
    _check_shapes(data)
    return data


def _check_shapes(d: ReplayData) -> None:
    T = d.t.shape[0]
    L = d.links.shape[0]
    bad = []
    for a in d.agents:
        n = a.x.shape[1] if a.x.ndim == 2 else -1
        for key in ("x", "xd", "c"):
            if getattr(a, key).shape != (T, n):
                bad.append(f"agents/{a.name}/{key} {getattr(a, key).shape}")
        for key in ("phase", "sigma", "kappa", "eta"):
            if getattr(a, key).shape != (T,):
                bad.append(f"agents/{a.name}/{key} {getattr(a, key).shape}")
        if a.p_tool is not None and a.p_tool.shape != (T, 3):
            bad.append(f"agents/{a.name}/p_tool {a.p_tool.shape}")
    if d.leader.shape != (T,):
        bad.append(f"team/leader {d.leader.shape}")
    if d.distance.shape != (L,) or d.formation_error.shape != (T, L):
        bad.append(f"team/formation_error {d.formation_error.shape} with {L} link(s)")
    if len(d.formation) != L:
        bad.append(f"team formation names {len(d.formation)} link(s), there are {L}")
    if d.tilt is not None and d.tilt.shape != (T, L):
        bad.append(f"team/tilt {d.tilt.shape}")
    if len({a.position.shape[1] for a in d.agents}) != 1:
        bad.append("agents of different dimensions")
    if bad:
        raise ModelFileError(
            f"{d.path} is a corrupt replay file: unexpected shapes ({'; '.join(bad)}) for "
            f"T = {T} samples; re-run gpdmp replay"
        )
