"""The report's metrics table, without matplotlib: one row per metric with its unit, one column
per replay and agent (the agents' metrics) or per replay (the team's).

Transposed so that the table stays readable however many metrics a team has: a team of arms
with orientation and a pose link has 17 of them, and as columns their headers overlapped on an
A4 page; as rows it is as wide as its replays x agents. Lengths in metres (a team of arms) are
shown in mm, angles in degrees, counts as integers; the other teams' lengths are in their
recordings' own unit.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from gpdmp_cli.viz.plotdata import error_unit, tilt_max

#: What a missing value (a metric a replay does not have, NaN) is printed as.
MISSING = "–"


@dataclass(frozen=True)
class MetricRow:
    """One metric: its name, its unit ("1" for a count) and a printed value per column."""

    name: str
    unit: str
    values: tuple[str, ...]


@dataclass(frozen=True)
class MetricsTable:
    """The metrics of several replays of one team.

    replays: the replays' labels; agents: the team's agents. agent_rows: values per (replay,
    agent), replay-major (len(replays) * len(agents) each); team_rows: values per replay.
    length_unit: the unit the lengths are printed in."""

    replays: tuple[str, ...]
    agents: tuple[str, ...]
    agent_rows: tuple[MetricRow, ...]
    team_rows: tuple[MetricRow, ...]
    length_unit: str

    @property
    def columns(self) -> list[tuple[str, str]]:
        """(replay, agent) of each column of ``agent_rows``."""
        return [(r, a) for r in self.replays for a in self.agents]


def _num(v: Any, fmt: str = "{:.4g}") -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return MISSING
    return fmt.format(v)


def _pose_links(m: dict[str, Any]) -> list[dict[str, Any]]:
    return [lk for lk in m.get("links", []) if "relative_rotation_error_max_deg" in lk]


def _has(metrics: Sequence[dict[str, Any]], key: str) -> bool:
    return any(key in a for m in metrics for a in m["agents"].values())


#: The agents' metrics: (name, key in metrics["agents"][name], kind), kind "length", "deg" or
#: "count"; the rows whose key no replay has are left out.
AGENT_METRICS = (
    ("tracking RMSE", "tracking_rmse", "length"),
    ("RMSE all (whole replay)", "tracking_rmse_all", "length"),
    ("goal error", "goal_error", "length"),
    ("orientation RMSE", "orientation_tracking_rmse_deg", "deg"),
    ("orientation goal error", "orientation_goal_error_deg", "deg"),
    ("IK residual max", "ik_residual_max", "length"),
    ("joint limit hits", "joint_limit_violations", "count"),
    ("joint velocity hits", "joint_velocity_violations", "count"),
)


def _distance_max(m: dict[str, Any]) -> float | None:
    dist = [lk["distance_error_max"] for lk in m.get("links", [])]
    return max(dist) if dist else None


def _relative_position_max(m: dict[str, Any]) -> float | None:
    return max((lk["relative_position_error_max"] for lk in _pose_links(m)), default=None)


def _relative_rotation_max(m: dict[str, Any]) -> float | None:
    return max((lk["relative_rotation_error_max_deg"] for lk in _pose_links(m)), default=None)


#: The team's metrics: (name, value of a replay's metrics or None, kind, shown when).
TEAM_METRICS: tuple[tuple[str, Callable[[dict[str, Any]], Any], str, str], ...] = (
    ("formation error max", lambda m: m.get("formation_error_max"), "length", "links"),
    ("formation error RMS", lambda m: m.get("formation_error_rms"), "length", "links"),
    ("distance error max", _distance_max, "length", "tilt"),
    ("tilt max (not pose links)", tilt_max, "deg", "tilt"),
    ("relative position max (pose links)", _relative_position_max, "length", "pose"),
    ("relative rotation max (pose links)", _relative_rotation_max, "deg", "pose"),
)


def metrics_table(
    labels: Sequence[str], metrics: Sequence[dict[str, Any]], unit: str
) -> MetricsTable:
    """The metrics of the replays ``labels`` (their ``metrics`` dicts, as ``gpdmp replay``
    writes them) with positions in ``unit`` ("m" for a team of arms: lengths shown in mm).

    The agents' rows: tracking RMSE (over the demonstrated time and the whole replay), goal
    error; with orientation its RMSE and goal error; for arms the IK residual and the limit
    hits. The team's rows: the formation error (each link in its own kind) when there are
    links; the largest distance error and tilt when a link has an offset (not a pose link's:
    its object turns as taught); the pose links' largest relative position and rotation
    errors when there are pose links."""
    length_unit, scale = error_unit(unit)
    units = {"length": length_unit, "deg": "deg", "count": "1"}

    def show(v: Any, kind: str) -> str:
        if kind == "length":
            return _num(None if v is None else scale * v)
        return _num(v, "{}" if kind == "count" else "{:.3g}")

    agents = tuple(metrics[0]["agents"]) if metrics else ()
    agent_rows = tuple(
        MetricRow(
            name,
            units[kind],
            tuple(show(m["agents"].get(a, {}).get(key), kind) for m in metrics for a in agents),
        )
        for name, key, kind in AGENT_METRICS
        if _has(metrics, key)
    )
    shown = {
        "links": any(m.get("formation_error_max") is not None for m in metrics),
        "tilt": any(tilt_max(m) is not None for m in metrics),
        "pose": any(_pose_links(m) for m in metrics),
    }
    team_rows = tuple(
        MetricRow(name, units[kind], tuple(show(value(m), kind) for m in metrics))
        for name, value, kind, when in TEAM_METRICS
        if shown[when]
    )
    return MetricsTable(tuple(labels), agents, agent_rows, team_rows, length_unit)
