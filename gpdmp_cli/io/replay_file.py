"""The replay file ``replay.h5`` and ``metrics.json``.

Layout (schema 1.x; root attrs ``format = "gpdmp-replay"``, ``schema_version``, ``cooperation``,
``dt`` [s], ``duration`` [s], ``tau``, ``model_file``, ``metrics`` (the metrics as JSON),
``agent_order``, ``gpdmp_version``, ``created``):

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
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from gpdmp_cli import __version__
from gpdmp_cli.core.model import TeamModel
from gpdmp_cli.core.replay import ReplayResult
from gpdmp_cli.core.team_metrics import link_errors
from gpdmp_cli.io.h5util import atomic_h5, write_bytes_atomic

FORMAT = "gpdmp-replay"


def _clean(value: Any) -> Any:
    """NaN -> None so that metrics.json is valid JSON."""
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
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
) -> None:
    """Write a replay atomically. arms: per agent None or an object with q (T, nq),
    residual (T,), p_tool (T, 3), converged, at_limit, velocity_exceeded (T,) (robot replay)."""
    ro = result.rollout
    st = result.settings
    with atomic_h5(path, FORMAT) as f:
        f.attrs["cooperation"] = st.cooperation.scheme
        f.attrs["dt"] = st.dt
        f.attrs["duration"] = st.duration
        f.attrs["tau"] = st.tau
        f.attrs["model_file"] = model_file
        f.attrs["metrics"] = metrics_json(result.metrics)
        f.attrs["agent_order"] = json.dumps(list(team.names))
        f.attrs["gpdmp_version"] = __version__
        f.attrs["created"] = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
        for i, name in enumerate(team.names):
            g = f.create_group(f"agents/{name}")
            g["t"] = ro.t
            g["x"] = ro.x[:, i]
            g["xd"] = ro.xd[:, i]
            g["phase"] = ro.phase[:, i]
            g["sigma"] = ro.sigma_hat[:, i]
            g["kappa"] = ro.kappa[:, i]
            g["eta"] = ro.eta[:, i]
            g["c"] = ro.c[:, i]
            g["goal"] = st.goal[i]
            g["start"] = st.start[i]
            arm = arms[i] if arms is not None else None
            if arm is not None:
                g["q"] = arm.q
                g["ik_residual"] = arm.residual
                g["p_tool"] = arm.p_tool
                g["ik_converged"] = arm.converged
                g["at_limit"] = arm.at_limit
                g["velocity_exceeded"] = arm.velocity_exceeded
                g.attrs["robot"] = arm.robot.name
                g.attrs["joint_names"] = json.dumps(list(arm.robot.joint_names))
        tg = f.create_group("team")
        coop = st.cooperation
        tg.attrs["formation"] = json.dumps(list(coop.kinds))
        tg.attrs["handover_rate"] = coop.handover_rate
        tg.attrs["certainty_floor"] = coop.certainty_floor
        tg["leader"] = ro.leader
        tg["links"] = coop.links.astype(np.int64).reshape(-1, 2)
        tg["distance"] = coop.distance
        tg["formation_error"] = result.formation_error
        if coop.offset is not None:
            reached = ro.x.copy()
            for i, arm in enumerate(arms or ()):
                if arm is not None:
                    reached[:, i] = arm.p_tool
            tg["offset"] = coop.offset
            tg["tilt"] = link_errors(reached, coop).tilt_deg


def write_text_atomic(path: str | Path, text: str) -> None:
    """Write a small text file (metrics.json) atomically."""
    write_bytes_atomic(path, text.encode("utf-8"))
