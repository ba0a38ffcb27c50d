"""The text ``gpdmp replay`` prints: the metrics table, per agent and per link."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np


def _num(v: Any, fmt: str = "{:.4g}") -> str:
    return "-" if v is None or (isinstance(v, float) and not np.isfinite(v)) else fmt.format(v)


def metrics_table(metrics: dict[str, Any], metres: bool = False) -> str:
    """The metrics as a fixed-width text table (joint-space columns when arms were solved),
    every length with its unit: mm when the positions are in metres (``metres``: a team with
    robots), else the recordings' own unit ("units")."""
    robots = any("ik_residual_max" in m for m in metrics["agents"].values())
    scale, unit = (1e3, "mm") if metres else (1.0, "units")

    def length(v: Any) -> str:
        return _num(None if v is None else scale * v)

    head = [
        "agent", f"tracking RMSE [{unit}]", f"RMSE all [{unit}]", f"goal error [{unit}]"
    ]  # fmt: skip
    oriented = any("orientation_tracking_rmse_deg" in m for m in metrics["agents"].values())
    if oriented:
        head += ["orientation RMSE [deg]", "orientation goal error [deg]"]
    if robots:
        head += [f"IK residual max [{unit}]", "limit hits", "velocity hits"]
    rows = [tuple(head)]
    for name, m in metrics["agents"].items():
        row = [
            name, length(m["tracking_rmse"]), length(m["tracking_rmse_all"]),
            length(m["goal_error"]),
        ]  # fmt: skip
        if oriented:
            row += [
                _num(m.get("orientation_tracking_rmse_deg")),
                _num(m.get("orientation_goal_error_deg")),
            ]
        if robots:
            row += [
                length(m.get("ik_residual_max")),
                _num(m.get("joint_limit_violations"), "{}"),
                _num(m.get("joint_velocity_violations"), "{}"),
            ]
        rows.append(tuple(row))
    widths = [max(len(r[i]) for r in rows) for i in range(len(head))]
    lines = [
        f"cooperation: {metrics['cooperation']}, duration {metrics['duration']:.4g} s, "
        f"dt {metrics['dt']:.4g} s"
    ]
    for k, r in enumerate(rows):
        lines.append(
            "  ".join(
                c.ljust(w) if i == 0 else c.rjust(w)
                for i, (c, w) in enumerate(zip(r, widths, strict=True))
            )
        )
        if k == 0:
            lines.append("  ".join("-" * w for w in widths))
    lines += _team_lines(metrics, length, unit, metres)
    return "\n".join(lines)


def _team_lines(
    metrics: dict[str, Any], length: Callable[[Any], str], unit: str, metres: bool
) -> list[str]:
    """The team's lines of ``metrics_table``: the formation error, each link, the leader
    switches and the pushes (``length`` writes a length in ``unit``)."""
    lines: list[str] = []
    if metrics["formation_error_max"] is not None:
        lines.append(
            f"formation error (each link in its own kind) [{unit}]: max "
            f"{length(metrics['formation_error_max'])}, RMS "
            f"{length(metrics['formation_error_rms'])}"
        )
    for link in metrics.get("links", []):
        tilt = link["tilt_max_deg"]
        if link["formation"] == "pose" and "relative_position_error_max" in link:
            lines.append(
                f"link {link['between'][0]}-{link['between'][1]} (pose): relative position "
                f"error max {length(link['relative_position_error_max'])} {unit}, RMS "
                f"{length(link['relative_position_error_rms'])} {unit}; relative rotation "
                f"error max {link['relative_rotation_error_max_deg']:.3g} deg"
            )
            continue
        lines.append(
            f"link {link['between'][0]}-{link['between'][1]} ({link['formation']}) [{unit}]: "
            f"distance error max {length(link['distance_error_max'])} RMS "
            f"{length(link['distance_error_rms'])}; displacement error max "
            f"{length(link['displacement_error_max'])} RMS "
            f"{length(link['displacement_error_rms'])}"
            + (f"; tilt max {tilt:.3g} deg" if tilt is not None else "")
        )
    if "leader_switches" in metrics:
        lines.append(f"leader switches: {metrics['leader_switches']}")
    for push in metrics.get("pushes", []):
        rec = push["recovery_time"]
        lines.append(
            f"push {push['agent']} at {push['t']:.4g} s by {push['dx']} "
            f"{'m' if metres else 'units'}: formation error peak {length(push['error_peak'])} "
            f"{unit}, " + ("not recovered" if rec is None else f"recovered after {rec:.3g} s")
        )
    return lines
