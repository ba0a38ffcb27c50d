"""The model file ``model.h5``: everything ``gpdmp replay`` needs, no m x m matrices.

Layout (schema 1.x; root attrs ``format = "gpdmp-model"``, ``schema_version``, ``config``
(TOML text), ``demos_sha256``, ``demos_file``, ``gpdmp_version``, ``created``, ``agent_order``):

    /dmp                      attrs alpha, beta, gamma, tau, s0
    /team                     attrs scheme, kappa_max, normalize, eta, eta_scheme, eta_max, dt,
                              duration (NaN: default), rerun, display_rate [Hz], formation
                              (JSON list, one kind per link), handover_rate, certainty_floor
                              (absent: the paper's model, "distance" links, 0, 0); datasets
                              links (L, 2) int (agent indices in agent_order), distance (L,),
                              weight (L,), offset (L, n) desired x_second - x_first (absent:
                              along the starts, at the link's distance)
    /agents/<name>            attrs regressor, input, n_dims, notes (JSON list of strings);
                              datasets start, goal, v0 (n,)
    /ik                       attrs orientation, tolerance [m], max_iterations, on_unreachable
    /agents/<name>/robot      attrs robot, base (6,) [m, rad], tool (3,) [m], q_init (nq,)
                              [rad] (absent: the robot's default) — only for robot agents
    /agents/<name>/gp         lengthscale, signal_std, noise_std (n,) — NaN for LWR;
                              X (m,) training inputs as the GP saw them (log-phase, or the
                              phase s with input = "phase"); Y (m, n) forcing targets (eq. (3),
                              unscaled: target_scale = 1); log_marginal_likelihood, fit_rmse (n,);
                              extra_noise (m, n) per-sample noise variances beyond noise_std^2
                              from the spread of several demonstrations (absent for one);
                              attr method "exact" | "hilbert" (absent: "exact"); for
                              "hilbert" basis (n, 3) [centre, half-width, M] and basis_weights
                              (n, M) (rows NaN-padded to the largest M_d) — no m x m or m x M
                              matrices
    /agents/<name>/lwr        centres (B,), widths (B,), weights (B, n) — LWR only
    /agents/<name>/predictor  mean, dmean, std, dstd (G, n) (std/dstd absent for LWR);
                              tail_lo_mean, tail_lo_std, tail_hi_mean, tail_hi_std,
                              noise_std, signal_std (n,); attrs lo, h, error_mean, error_std
    /agents/<name>/demos/demo_<k>   t (T,), x, xd, xdd (T, n), mask (T,) bool; attrs source
"""

from __future__ import annotations

import datetime as _dt
import json
from pathlib import Path

import h5py
import numpy as np

from gpdmp_cli import __version__
from gpdmp_cli.core.cooperation import Cooperation, offsets_along
from gpdmp_cli.core.demo import Demonstration
from gpdmp_cli.core.dmp import DmpParams
from gpdmp_cli.core.lwr import LwrModel
from gpdmp_cli.core.model import AgentModel, IkSettings, RobotSpec, TeamModel
from gpdmp_cli.core.predictor import PhaseTable
from gpdmp_cli.errors import GpdmpError, ModelFileError
from gpdmp_cli.io.h5util import atomic_h5, open_gpdmp_h5

FORMAT = "gpdmp-model"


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
        p = team.agents[0].params
        g = f.create_group("dmp")
        for k in ("alpha", "beta", "gamma", "tau", "s0"):
            g.attrs[k] = getattr(p, k)
        c = team.cooperation
        tg = f.create_group("team")
        for k in ("scheme", "kappa_max", "normalize", "eta", "eta_scheme", "eta_max"):
            tg.attrs[k] = getattr(c, k)
        tg.attrs["dt"] = team.dt
        tg.attrs["rerun"] = team.rerun
        tg.attrs["display_rate"] = team.display_rate
        ik = f.create_group("ik")
        for k in ("orientation", "tolerance", "max_iterations", "on_unreachable"):
            ik.attrs[k] = getattr(team.ik, k)
        tg.attrs["duration"] = np.nan if team.duration is None else team.duration
        tg.attrs["formation"] = json.dumps(list(c.kinds))
        tg.attrs["handover_rate"] = c.handover_rate
        tg.attrs["certainty_floor"] = c.certainty_floor
        tg["links"] = c.links.astype(np.int64).reshape(-1, 2)
        tg["distance"] = c.distance
        tg["weight"] = c.weight
        if c.offset is not None:
            tg["offset"] = c.offset
        for a in team.agents:
            ag = f.create_group(f"agents/{a.name}")
            ag.attrs["regressor"] = a.regressor
            ag.attrs["input"] = a.input_kind
            ag.attrs["n_dims"] = a.n_dims
            ag.attrs["notes"] = json.dumps(list(a.notes))
            for k in ("start", "goal", "v0"):
                ag[k] = getattr(a, k)
            if a.robot is not None:
                rg = ag.create_group("robot")
                rg.attrs["robot"] = a.robot.robot
                rg.attrs["base"] = np.asarray(a.robot.base, dtype=float)
                rg.attrs["tool"] = np.asarray(a.robot.tool, dtype=float)
                if a.robot.q_init is not None:
                    rg.attrs["q_init"] = np.asarray(a.robot.q_init, dtype=float)
            gp = ag.create_group("gp")
            for k in (
                "lengthscale",
                "signal_std",
                "noise_std",
                "log_marginal_likelihood",
                "fit_rmse",
            ):
                gp[k] = getattr(a, k)
            gp["X"] = a.X if a.input_kind == "log_phase" else np.exp(a.X)
            gp["Y"] = a.Y
            if a.extra_noise is not None:
                gp["extra_noise"] = a.extra_noise
            gp.attrs["method"] = a.gp_method
            if a.basis is not None and a.basis_weights is not None:
                gp["basis"] = np.array(a.basis, dtype=float).reshape(-1, 3)
                rows = a.basis_weights
                pad = np.full((len(rows), max(r.shape[0] for r in rows)), np.nan)
                for i, r in enumerate(rows):
                    pad[i, : r.shape[0]] = r
                gp["basis_weights"] = pad
            gp.attrs["target_scale"] = 1.0
            gp.attrs["input"] = a.input_kind
            if a.lwr is not None:
                lw = ag.create_group("lwr")
                lw["centres"] = a.lwr.centres
                lw["widths"] = a.lwr.widths
                lw["weights"] = a.lwr.weights
            tb = a.table
            pr = ag.create_group("predictor")
            pr.attrs["lo"] = tb.lo
            pr.attrs["h"] = tb.h
            pr.attrs["error_mean"] = tb.error_mean
            pr.attrs["error_std"] = tb.error_std
            pr["mean"] = tb.mean
            pr["dmean"] = tb.dmean
            if tb.std is not None and tb.dstd is not None:
                pr["std"] = tb.std
                pr["dstd"] = tb.dstd
            for k in (
                "tail_lo_mean",
                "tail_lo_std",
                "tail_hi_mean",
                "tail_hi_std",
                "noise_std",
                "signal_std",
            ):
                pr[k] = getattr(tb, k)
            for idx, d in enumerate(a.demos):
                dg = ag.create_group(f"demos/demo_{idx}")
                for key in ("t", "x", "xd", "xdd", "mask"):
                    dg[key] = getattr(d, key)
                dg.attrs["source"] = d.source


def _read_table(pr: h5py.Group) -> PhaseTable:
    has_std = "std" in pr
    return PhaseTable(
        lo=float(pr.attrs["lo"]),
        h=float(pr.attrs["h"]),
        mean=pr["mean"][()],
        dmean=pr["dmean"][()],
        std=pr["std"][()] if has_std else None,
        dstd=pr["dstd"][()] if has_std else None,
        tail_lo_mean=pr["tail_lo_mean"][()],
        tail_lo_std=pr["tail_lo_std"][()],
        tail_hi_mean=pr["tail_hi_mean"][()],
        tail_hi_std=pr["tail_hi_std"][()],
        noise_std=pr["noise_std"][()],
        signal_std=pr["signal_std"][()],
        error_mean=float(pr.attrs["error_mean"]),
        error_std=float(pr.attrs["error_std"]),
    )


def _rows(gp: h5py.Group, key: str) -> tuple[np.ndarray, ...] | None:
    """NaN-padded (n, M) dataset -> per-row arrays, or None when absent."""
    if key not in gp:
        return None
    pad = gp[key][()]
    return tuple(r[~np.isnan(r)] for r in pad)


def _basis(gp: h5py.Group) -> tuple[tuple[float, float, int], ...] | None:
    """(n, 3) [centre, half-width, M] -> per-dimension tuples, or None when absent."""
    if "basis" not in gp:
        return None
    return tuple((float(c), float(h), int(n)) for c, h, n in gp["basis"][()].reshape(-1, 3))


def read_model(path: str | Path) -> TeamModel:
    """Read a model file; ModelFileError if it is not one or is incomplete."""
    with open_gpdmp_h5(path, FORMAT) as f:
        try:
            names = json.loads(_s(f.attrs["agent_order"]))
            dg = f["dmp"].attrs
            params = DmpParams(**{k: float(dg[k]) for k in ("alpha", "beta", "gamma", "tau", "s0")})
            agents = []
            for name in names:
                ag = f[f"agents/{name}"]
                gp = ag["gp"]
                input_kind = _s(ag.attrs["input"])
                X = gp["X"][()]
                demos = []
                for k in range(len(ag["demos"])):
                    d = ag[f"demos/demo_{k}"]
                    demos.append(
                        Demonstration(
                            t=d["t"][()],
                            x=d["x"][()],
                            xd=d["xd"][()],
                            xdd=d["xdd"][()],
                            mask=d["mask"][()].astype(bool),
                            source=_s(d.attrs["source"]),
                        )
                    )
                robot = None
                if "robot" in ag:
                    ra = ag["robot"].attrs
                    robot = RobotSpec(
                        robot=_s(ra["robot"]),
                        base=tuple(float(v) for v in ra["base"]),
                        q_init=tuple(float(v) for v in ra["q_init"]) if "q_init" in ra else None,
                        tool=tuple(float(v) for v in ra["tool"]),
                    )
                lwr = None
                if "lwr" in ag:
                    lw = ag["lwr"]
                    lwr = LwrModel(lw["centres"][()], lw["widths"][()], lw["weights"][()])
                agents.append(
                    AgentModel(
                        name=name,
                        regressor=_s(ag.attrs["regressor"]),
                        input_kind=input_kind,
                        params=params,
                        start=ag["start"][()],
                        goal=ag["goal"][()],
                        v0=ag["v0"][()],
                        X=X if input_kind == "log_phase" else np.log(X),
                        Y=gp["Y"][()],
                        lengthscale=gp["lengthscale"][()],
                        signal_std=gp["signal_std"][()],
                        noise_std=gp["noise_std"][()],
                        log_marginal_likelihood=gp["log_marginal_likelihood"][()],
                        fit_rmse=gp["fit_rmse"][()],
                        table=_read_table(ag["predictor"]),
                        demos=tuple(demos),
                        lwr=lwr,
                        notes=tuple(json.loads(_s(ag.attrs["notes"]))),
                        robot=robot,
                        extra_noise=gp["extra_noise"][()] if "extra_noise" in gp else None,
                        gp_method=_s(gp.attrs.get("method", "exact")),
                        basis=_basis(gp),
                        basis_weights=_rows(gp, "basis_weights"),
                    )
                )
            tg = f["team"]
            ta = tg.attrs
            links = tg["links"][()].reshape(-1, 2)
            distance = tg["distance"][()]
            # files written before formation kinds (no "formation" attr) hold the paper's
            # model: distance links, no hand-over, no floor; their offsets (for the
            # displacement and tilt metrics) lie along the demonstrated starts
            offset = (
                tg["offset"][()]
                if "offset" in tg
                else offsets_along(np.stack([a.start for a in agents]), links, distance)
            )
            coop = Cooperation(
                n_agents=len(names),
                links=links,
                distance=distance,
                weight=tg["weight"][()],
                scheme=_s(ta["scheme"]),
                kappa_max=float(ta["kappa_max"]),
                normalize=_s(ta["normalize"]),
                eta=float(ta["eta"]),
                eta_scheme=_s(ta["eta_scheme"]),
                eta_max=float(ta["eta_max"]),
                formation=tuple(json.loads(_s(ta["formation"]))) if "formation" in ta else None,
                offset=offset.reshape(links.shape[0], -1) if links.shape[0] else None,
                handover_rate=float(ta.get("handover_rate", 0.0)),
                certainty_floor=float(ta.get("certainty_floor", 0.0)),
            )
            duration = float(ta["duration"])
            ika = f["ik"].attrs
            ik = IkSettings(
                orientation=_s(ika["orientation"]),
                tolerance=float(ika["tolerance"]),
                max_iterations=int(ika["max_iterations"]),
                on_unreachable=_s(ika["on_unreachable"]),
            )
            provenance = {
                k: _s(f.attrs[k]) for k in ("config", "demos_sha256", "demos_file") if k in f.attrs
            }
            return TeamModel(
                agents=tuple(agents),
                cooperation=coop,
                dt=float(ta["dt"]),
                duration=None if np.isnan(duration) else duration,
                provenance=provenance,
                ik=ik,
                rerun=_s(ta["rerun"]),
                display_rate=float(ta["display_rate"]),
            )
        except GpdmpError:
            raise
        except (KeyError, ValueError, TypeError, json.JSONDecodeError) as exc:
            raise ModelFileError(f"{path} is an incomplete or corrupt model file ({exc})") from None
