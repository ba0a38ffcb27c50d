"""The model file ``model.h5``: everything ``gpdmp replay`` needs, no m x m matrices.

Layout (schema 1.x; root attrs ``format = "gpdmp-model"``, ``schema_version``, ``config``
(TOML text), ``demos_sha256``, ``demos_file``, ``gpdmp_version``, ``created``, ``agent_order``, and
``scene.json`` when the config has a [scene]: floor, obstacles, object_radius [m]):

    /dmp                      attrs alpha, beta, gamma, tau, s0
    /team                     attrs scheme, kappa_max, normalize, eta, eta_scheme, eta_max, dt,
                              duration (NaN: default), rerun, display_rate [Hz],
                              signal_rate [Hz] (absent in older files: 100 Hz), formation
                              (JSON list, one kind per link), handover_rate, certainty_floor
                              (absent: the paper's model, "distance" links, 0, 0); datasets
                              links (L, 2) int (agent indices in agent_order), distance (L,),
                              weight (L,), offset (L, n) desired x_second - x_first (absent:
                              along the starts, at the link's distance)
    /agents/<name>            attrs regressor, input, n_dims, notes (JSON list of strings, as
                              printed by train); datasets start, goal, v0 (n,)
    /agents/<name>/orientation  goal, start (4,) unit quaternions (w, x, y, z), rate0 (3,)
                              [rad/s], start_coordinates, goal_coordinates (3,) [rad], frame
                              (4,) (``core.dmp.orientation``);
                              absent: a position-only agent.
                              With it the gp, lwr and predictor arrays have n + 3 columns
                              (the positions, then the rotation coordinates)
    /team/relative_position (L, 3), relative_rotation (L, 3, 3): the tools' relative pose of
                              each link of a team with orientation (absent: none)
    /ik                       attrs orientation, tolerance [m], max_iterations, on_unreachable,
                              min_distance [m], avoid (absent: the defaults)
    /agents/<name>/robot      attrs robot, base (6,) [m, rad], tool (3,) [m], q_init (nq,)
                              [rad] (absent: the robot's default) — only for robot agents
    /agents/<name>/gp         lengthscale, signal_std, noise_std (n,) — NaN for LWR;
                              X (m,) training inputs as the GP saw them (log-phase, or the
                              phase s with input = "phase"); Y (m, n) forcing targets (eq. (3),
                              unscaled: target_scale = 1); log_marginal_likelihood, fit_rmse (n,);
                              extra_noise (m, n) per-sample noise variances beyond noise_std^2
                              from the spread of several demonstrations (absent for one);
                              attrs method "exact" | "hilbert" (absent: "exact"), why,
                              searched_reduced_rank, spread_rho, table_tol; for "hilbert" basis
                              (n, 3) [centre, half-width, M] and basis_weights (n, M) (rows
                              NaN-padded to the largest M_d) — no m x m or m x M matrices
    /agents/<name>/gp/fits/dim_<d>  attrs: the fit record of dimension d
                              (``core.dmp.forcing.DimFit``: start, bounds, optimized, given,
                              converged, message, jitter, cutoff, error estimates,
                              lengthscale_floor, ...; collections as
                              ``<name>.json``); absent in files written before fit records
    /agents/<name>/lwr        centres (B,), widths (B,), weights (B, n) — LWR only; attr
                              n_basis_derived
    /agents/<name>/predictor  mean, dmean, std, dstd (G, n) (std/dstd absent for LWR);
                              tail_lo_mean, tail_lo_std, tail_hi_mean, tail_hi_std,
                              noise_std, signal_std (n,); attrs lo, h, error_mean, error_std
    /agents/<name>/demos/demo_<k>   t (T,), x, xd, xdd (T, n), mask (T,) bool, and the
                              recording's quality as in demos.h5; attrs source
    /agents/<name>/gp/virtual (m,) bool: the virtual rest samples among X, Y (absent: none)
    /agents/<name>/diagnostics/<k>  attrs code, dim, value, limit, fix, message
                              (``core.dmp.diagnostics``; absent: none)
    digest (root attr)        "sha256:<hex>" of everything else (``io.hdf5.files.content_digest``;
                              absent in files written before it)

On read every array is checked (finite, of the shape above, hyperparameters > 0, links between
two agents: ``io.model_check``) and then the digest; a file that fails is "corrupt or was
edited", one without a digest is read with a warning.
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import json
from pathlib import Path

import h5py
import numpy as np

from gpdmp_cli._version import __version__
from gpdmp_cli.core.demos.demo import Demonstration
from gpdmp_cli.core.dmp.dmp import DmpParams
from gpdmp_cli.core.dmp.fit_notes import render_notes
from gpdmp_cli.core.dmp.forcing import Diagnostic, DimFit, GpForcing, LwrForcing
from gpdmp_cli.core.dmp.model import AgentModel, RobotSpec
from gpdmp_cli.core.dmp.orientation import N_ROT, Orientation
from gpdmp_cli.core.gp.hyper import Hyper
from gpdmp_cli.core.gp.lwr import LwrModel
from gpdmp_cli.core.gp.phase_table import PhaseTable
from gpdmp_cli.core.team.cooperation import Cooperation, offsets_along
from gpdmp_cli.core.team.model import IkSettings, Obstacle, Scene, TeamModel
from gpdmp_cli.errors import GpdmpError, ModelFileError
from gpdmp_cli.io.atomic import atomic_h5
from gpdmp_cli.io.demos import get_quality, put_quality
from gpdmp_cli.io.hdf5.fields import get_fields, put_fields
from gpdmp_cli.io.hdf5.files import check_digest, open_gpdmp_h5, store_digest
from gpdmp_cli.io.model_check import (
    ModelDamage,
    check_array,
    check_hyper,
    check_links,
    check_model,
)

FORMAT = "gpdmp-model"
#: How to replace a damaged model file (the end of its error messages).
REMEDY = "re-create it with gpdmp train"
#: Attribute lists shared by the writer and the reader.
DMP_ATTRS = tuple(f.name for f in dataclasses.fields(DmpParams))
IK_ATTRS = tuple(f.name for f in dataclasses.fields(IkSettings))
COOP_ATTRS = ("scheme", "kappa_max", "normalize", "eta", "eta_scheme", "eta_max",
              "handover_rate", "certainty_floor")  # fmt: skip
TEAM_ATTRS = ("dt", "rerun", "display_rate", "signal_rate")
GP_DATASETS = ("lengthscale", "signal_std", "noise_std", "log_marginal_likelihood", "fit_rmse")
FORCING_ATTRS = ("why", "searched_reduced_rank", "spread_rho", "table_tol")
#: DimFit fields stored in fits/dim_<d> (the rest: hyper and the GP datasets above).
FIT_ATTRS = tuple(
    f.name
    for f in dataclasses.fields(DimFit)
    if f.name not in ("hyper", "log_marginal_likelihood", "fit_rmse", "basis", "basis_weights")
)
TABLE_ATTRS = ("lo", "h", "error_mean", "error_std")
TABLE_ARRAYS = ("tail_lo_mean", "tail_lo_std", "tail_hi_mean", "tail_hi_std", "noise_std",
                "signal_std")  # fmt: skip
DEMO_ARRAYS = ("t", "x", "xd", "xdd", "mask")
DIAGNOSTIC_ATTRS = tuple(f.name for f in dataclasses.fields(Diagnostic))


def _s(value: object) -> str:
    return value.decode() if isinstance(value, bytes) else str(value)


def write_model(path: str | Path, team: TeamModel) -> None:
    """Write ``team`` to ``path`` atomically."""
    with atomic_h5(path, FORMAT) as f:
        for key, val in team.provenance.items():
            f.attrs[key] = val
        f.attrs["gpdmp_version"] = __version__
        f.attrs["created"] = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
        f.attrs["agent_order"] = json.dumps(list(team.names))
        put_fields(f.create_group("dmp"), team.agents[0].params, DMP_ATTRS)
        put_fields(f.create_group("ik"), team.ik, IK_ATTRS)
        if team.scene != Scene():
            f.attrs["scene.json"] = json.dumps(dataclasses.asdict(team.scene))
        _write_team(f.create_group("team"), team)
        for a in team.agents:
            _write_agent(f.create_group(f"agents/{a.name}"), a)
        store_digest(f)  # last: it covers everything written above


def _write_team(tg: h5py.Group, team: TeamModel) -> None:
    c = team.cooperation
    put_fields(tg, c, COOP_ATTRS)
    put_fields(tg, team, TEAM_ATTRS)
    tg.attrs["duration"] = np.nan if team.duration is None else team.duration
    tg.attrs["formation"] = json.dumps(list(c.kinds))
    tg["links"] = c.links.astype(np.int64).reshape(-1, 2)
    tg["distance"] = c.distance
    tg["weight"] = c.weight
    if c.offset is not None:
        tg["offset"] = c.offset
    if c.relative_position is not None and c.relative_rotation is not None:
        tg["relative_position"] = c.relative_position
        tg["relative_rotation"] = c.relative_rotation


def _write_agent(ag: h5py.Group, a: AgentModel) -> None:
    ag.attrs["regressor"] = a.regressor
    ag.attrs["input"] = a.input_kind
    ag.attrs["n_dims"] = a.n_dims
    ag.attrs["notes"] = json.dumps(list(render_notes(a)))
    for k in ("start", "goal", "v0"):
        ag[k] = getattr(a, k)
    if a.orientation is not None:
        og = ag.create_group("orientation")
        for k in ("goal", "start", "rate0"):
            og[k] = getattr(a.orientation, k)
        for key in ("start_coordinates", "frame", "goal_coordinates"):
            if getattr(a.orientation, key) is not None:
                og[key] = getattr(a.orientation, key)
    if a.robot is not None:
        rg = ag.create_group("robot")
        rg.attrs["robot"] = a.robot.robot
        rg.attrs["base"] = np.asarray(a.robot.base, dtype=float)
        rg.attrs["tool"] = np.asarray(a.robot.tool, dtype=float)
        if a.robot.q_init is not None:
            rg.attrs["q_init"] = np.asarray(a.robot.q_init, dtype=float)
    gp = ag.create_group("gp")
    for k in GP_DATASETS:
        gp[k] = getattr(a, k)
    gp["X"] = a.X if a.input_kind == "log_phase" else np.exp(a.X)
    gp["Y"] = a.Y
    gp.attrs["method"] = a.gp_method
    gp.attrs["target_scale"] = 1.0
    gp.attrs["input"] = a.input_kind
    if isinstance(a.forcing, GpForcing):
        _write_gp(gp, a.forcing)
    else:
        lw = ag.create_group("lwr")
        lw["centres"] = a.forcing.lwr.centres
        lw["widths"] = a.forcing.lwr.widths
        lw["weights"] = a.forcing.lwr.weights
        lw.attrs["n_basis_derived"] = a.forcing.n_basis_derived
    tb = a.table
    pr = ag.create_group("predictor")
    put_fields(pr, tb, TABLE_ATTRS)
    pr["mean"] = tb.mean
    pr["dmean"] = tb.dmean
    if tb.std is not None and tb.dstd is not None:
        pr["std"] = tb.std
        pr["dstd"] = tb.dstd
    for k in TABLE_ARRAYS:
        pr[k] = getattr(tb, k)
    for idx, d in enumerate(a.demos):
        dg = ag.create_group(f"demos/demo_{idx}")
        for key in DEMO_ARRAYS:
            dg[key] = getattr(d, key)
        put_quality(dg, d)
        dg.attrs["source"] = d.source
    if a.virtual is not None and a.virtual.any():
        gp["virtual"] = a.virtual
    for n_diag, found in enumerate(a.diagnostics):
        put_fields(ag.create_group(f"diagnostics/{n_diag}"), found, DIAGNOSTIC_ATTRS)


def _write_gp(gp: h5py.Group, forcing: GpForcing) -> None:
    if forcing.extra_noise is not None:
        gp["extra_noise"] = forcing.extra_noise
    put_fields(gp, forcing, FORCING_ATTRS)
    rows = [d.basis_weights for d in forcing.dims if d.basis_weights is not None]
    if rows and len(rows) == len(forcing.dims):
        gp["basis"] = np.array([d.basis for d in forcing.dims], dtype=float).reshape(-1, 3)
        pad = np.full((len(rows), max(r.shape[0] for r in rows)), np.nan)
        for i, r in enumerate(rows):
            pad[i, : r.shape[0]] = r
        gp["basis_weights"] = pad
    for d, fit in enumerate(forcing.dims):
        put_fields(gp.create_group(f"fits/dim_{d}"), fit, FIT_ATTRS)


def _read_table(pr: h5py.Group) -> PhaseTable:
    has_std = "std" in pr
    arrays = {k: pr[k][()] for k in ("mean", "dmean", *TABLE_ARRAYS)}
    scalars = {k: float(v) for k, v in get_fields(pr, TABLE_ATTRS).items()}
    return PhaseTable(
        std=pr["std"][()] if has_std else None,
        dstd=pr["dstd"][()] if has_std else None,
        **arrays,
        **scalars,  # type: ignore[arg-type]
    )


def _read_fit(gp: h5py.Group, d: int, hyper: Hyper, lml: float, rmse: float) -> DimFit:
    """The fit record of dimension d (a bare one for files written before fit records)."""
    basis = None
    weights = None
    if "basis" in gp:
        c, h, n = gp["basis"][()].reshape(-1, 3)[d]
        basis = (float(c), float(h), int(n))
        row = gp["basis_weights"][d]
        weights = row[~np.isnan(row)]
    rec = get_fields(gp[f"fits/dim_{d}"], FIT_ATTRS) if f"fits/dim_{d}" in gp else {}
    if isinstance(rec.get("start"), dict):
        rec["start"] = Hyper(**rec["start"])
    if "bounds" in rec:
        rec["bounds"] = {k: tuple(v) for k, v in rec["bounds"].items()}
    rec.setdefault("method", _s(gp.attrs.get("method", "exact")))
    return DimFit(hyper=hyper, log_marginal_likelihood=lml, fit_rmse=rmse, basis=basis,
                  basis_weights=weights, **rec)  # fmt: skip


def _read_forcing(ag: h5py.Group, n: int) -> GpForcing | LwrForcing:
    gp = ag["gp"]
    arrays = {k: gp[k][()] for k in GP_DATASETS}
    if "lwr" in ag:
        lw = ag["lwr"]
        return LwrForcing(
            lwr=LwrModel(lw["centres"][()], lw["widths"][()], lw["weights"][()]),
            fit_rmse=arrays["fit_rmse"],
            n_basis_derived=bool(lw.attrs.get("n_basis_derived", True)),
        )
    check_hyper(gp.name, arrays, n)  # before Hyper refuses them without saying where
    dims = tuple(
        _read_fit(
            gp, d, Hyper(*(float(arrays[k][d]) for k in ("lengthscale", "signal_std",
                                                         "noise_std"))),
            float(arrays["log_marginal_likelihood"][d]), float(arrays["fit_rmse"][d]),
        )
        for d in range(n)
    )  # fmt: skip
    old = "fits" not in gp  # written before fit records: keep the notes it was written with
    return GpForcing(
        input_kind=_s(ag.attrs["input"]),
        dims=dims,
        method=_s(gp.attrs.get("method", "exact")),
        extra_noise=gp["extra_noise"][()] if "extra_noise" in gp else None,
        stored_notes=tuple(json.loads(_s(ag.attrs["notes"]))) if old else (),
        **get_fields(gp, FORCING_ATTRS),
    )


def _read_agent(ag: h5py.Group, name: str, params: DmpParams) -> AgentModel:
    input_kind = _s(ag.attrs["input"])
    X = ag["gp/X"][()]
    if input_kind != "log_phase":  # the phase s, stored as such: > 0 for its logarithm
        check_array(f"{ag.name}/gp/X", X, (None,), positive=True)
    demos = []
    for k in range(len(ag["demos"])):
        d = ag[f"demos/demo_{k}"]
        arrays = {key: d[key][()] for key in DEMO_ARRAYS}
        arrays["mask"] = arrays["mask"].astype(bool)
        demos.append(Demonstration(**arrays, source=_s(d.attrs["source"]), **get_quality(d)))
    robot = None
    if "robot" in ag:
        ra = ag["robot"].attrs
        robot = RobotSpec(
            robot=_s(ra["robot"]),
            base=tuple(float(v) for v in ra["base"]),
            q_init=tuple(float(v) for v in ra["q_init"]) if "q_init" in ra else None,
            tool=tuple(float(v) for v in ra["tool"]),
        )
    start = ag["start"][()]
    orientation = None
    if "orientation" in ag:
        og = ag["orientation"]
        for key, shape in (("goal", (4,)), ("start", (4,)), ("rate0", (3,))):
            check_array(f"{og.name}/{key}", og[key][()], shape)
        for key in ("goal", "start"):
            if abs(float(np.linalg.norm(og[key][()])) - 1.0) > 1e-9:
                raise ModelDamage(f"{og.name}/{key} is not a unit quaternion")
        extra = {}
        for key, shape in (
            ("start_coordinates", (3,)),
            ("frame", (4,)),
            ("goal_coordinates", (3,)),
        ):
            if key in og:
                extra[key] = og[key][()]
                check_array(f"{og.name}/{key}", extra[key], shape)
        if "frame" in extra and abs(float(np.linalg.norm(extra["frame"])) - 1.0) > 1e-9:
            raise ModelDamage(f"{og.name}/frame is not a unit quaternion")
        orientation = Orientation(goal=og["goal"][()], start=og["start"][()],
                                  rate0=og["rate0"][()], **extra)  # fmt: skip
    n_state = int(start.shape[0]) + (N_ROT if orientation is not None else 0)
    forcing = _read_forcing(ag, n_state)
    if "diagnostics" in ag:
        found = tuple(
            Diagnostic(**get_fields(ag[f"diagnostics/{k}"], DIAGNOSTIC_ATTRS))
            for k in range(len(ag["diagnostics"]))
        )
        forcing = dataclasses.replace(forcing, diagnostics=found)
    return AgentModel(
        name=name, params=params, start=start, goal=ag["goal"][()], v0=ag["v0"][()],
        X=X if input_kind == "log_phase" else np.log(X), Y=ag["gp/Y"][()],
        forcing=forcing, table=_read_table(ag["predictor"]), demos=tuple(demos), robot=robot,
        virtual=ag["gp/virtual"][()].astype(bool) if "virtual" in ag["gp"] else None,
        orientation=orientation,
    )  # fmt: skip


def _read_team(tg: h5py.Group, agents: tuple[AgentModel, ...]) -> Cooperation:
    ta = tg.attrs
    links = tg["links"][()]
    distance = tg["distance"][()]
    stored = tg["offset"][()] if "offset" in tg else None
    check_links(links, distance, tg["weight"][()], stored, len(agents), agents[0].n_dims)
    # files written before formation kinds (no "formation" attr) hold the paper's model:
    # distance links, no hand-over, no floor; their offsets (for the displacement and tilt
    # metrics) lie along the demonstrated starts
    offset = (
        stored
        if stored is not None
        else offsets_along(np.stack([a.start for a in agents]), links, distance)
    )
    rel = {}
    if "relative_position" in tg:
        L = links.shape[0]
        rel["relative_position"] = tg["relative_position"][()]
        rel["relative_rotation"] = tg["relative_rotation"][()]
        check_array("/team/relative_position", rel["relative_position"], (L, 3))
        check_array("/team/relative_rotation", rel["relative_rotation"], (L, 3, 3))
    return Cooperation(
        **rel,
        n_agents=len(agents),
        links=links,
        distance=distance,
        weight=tg["weight"][()],
        formation=tuple(json.loads(_s(ta["formation"]))) if "formation" in ta else None,
        offset=offset.reshape(links.shape[0], -1) if links.shape[0] else None,
        **get_fields(tg, COOP_ATTRS),
    )


def _read_file(f: h5py.File) -> TeamModel:
    """The team as stored in ``f`` (the layout of the module docstring); hyperparameters and
    links are checked on the way (the core's dataclasses would refuse bad ones without saying
    where), the rest by ``check_model`` after."""
    names = json.loads(_s(f.attrs["agent_order"]))
    if not isinstance(names, list) or not names or not all(isinstance(n, str) for n in names):
        raise ModelDamage(f"the root attribute agent_order = {names!r} names no agents")
    params = DmpParams(**{k: float(v) for k, v in get_fields(f["dmp"], DMP_ATTRS).items()})
    agents = tuple(_read_agent(f[f"agents/{name}"], name, params) for name in names)
    tg = f["team"]
    duration = float(tg.attrs["duration"])
    provenance = {
        k: _s(f.attrs[k]) for k in ("config", "demos_sha256", "demos_file") if k in f.attrs
    }
    return TeamModel(
        agents=agents,
        cooperation=_read_team(tg, agents),
        duration=None if np.isnan(duration) else duration,
        provenance=provenance,
        ik=IkSettings(**get_fields(f["ik"], IK_ATTRS)),
        scene=_read_scene(f),
        **get_fields(tg, TEAM_ATTRS),
    )


def _read_scene(f: h5py.File) -> Scene:
    """The [scene] stored as the root attribute scene.json (absent: no floor, no obstacles)."""
    if "scene.json" not in f.attrs:
        return Scene()
    raw = json.loads(_s(f.attrs["scene.json"]))
    obstacles = tuple(
        Obstacle(
            o["kind"],
            tuple(o["a"]),
            tuple(o["b"]),
            float(o["radius"]),
            None if o.get("half") is None else tuple(o["half"]),
            tuple(o.get("rpy", (0.0, 0.0, 0.0))),
        )
        for o in raw.get("obstacles", [])
    )
    return Scene(raw.get("floor"), obstacles, raw.get("object_radius"))


def read_model(path: str | Path) -> TeamModel:
    """Read a model file and check it (``io.model_check``, then its content digest).

    Raises ModelFileError if it is not a model file, is incomplete, or is corrupt or was
    edited; warns (GpdmpWarning) if it has no digest (written before gpdmp stored them).
    """
    with open_gpdmp_h5(path, FORMAT) as f:
        try:
            team = _read_file(f)
            check_model(team)
            check_digest(f, path, REMEDY)
        except ModelFileError:
            raise
        except (ModelDamage, GpdmpError) as exc:  # GpdmpError: a value the core refuses
            raise ModelFileError(f"{path} is corrupt or was edited: {exc}; {REMEDY}") from None
        except (KeyError, ValueError, TypeError, IndexError, OSError, json.JSONDecodeError) as exc:
            raise ModelFileError(
                f"{path} is an incomplete or corrupt model file ({exc}); {REMEDY}"
            ) from None
    return team
