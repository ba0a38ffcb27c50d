"""The text ``gpdmp replay`` prints: the metrics table, per agent and per link."""

from __future__ import annotations

from typing import Any

import numpy as np


def _num(v: Any, fmt: str = "{:.4g}") -> str:
    return "-" if v is None or (isinstance(v, float) and not np.isfinite(v)) else fmt.format(v)


def metrics_table(metrics: dict[str, Any]) -> str:
    """The metrics as a fixed-width text table (joint-space columns when arms were solved)."""
    robots = any("ik_residual_max" in m for m in metrics["agents"].values())
    head = ["agent", "tracking RMSE", "RMSE all", "goal error"]
    if robots:
        head += ["IK residual max", "limit hits", "velocity hits"]
    rows = [tuple(head)]
    for name, m in metrics["agents"].items():
        row = [name, _num(m["tracking_rmse"]), _num(m["tracking_rmse_all"]), _num(m["goal_error"])]
        if robots:
            row += [
                _num(m.get("ik_residual_max")),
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
    if metrics["formation_error_max"] is not None:
        lines.append(
            f"formation error (each link in its own kind): max "
            f"{_num(metrics['formation_error_max'])}, RMS {_num(metrics['formation_error_rms'])}"
        )
    for link in metrics.get("links", []):
        tilt = link["tilt_max_deg"]
        lines.append(
            f"link {link['between'][0]}-{link['between'][1]} ({link['formation']}): distance "
            f"error max {_num(link['distance_error_max'])} RMS {_num(link['distance_error_rms'])}"
            f"; displacement error max {_num(link['displacement_error_max'])} RMS "
            f"{_num(link['displacement_error_rms'])}"
            + (f"; tilt max {tilt:.3g} deg" if tilt is not None else "")
        )
    if "leader_switches" in metrics:
        lines.append(f"leader switches: {metrics['leader_switches']}")
    for push in metrics.get("pushes", []):
        rec = push["recovery_time"]
        lines.append(
            f"push {push['agent']} at {push['t']:.4g} s by {push['dx']}: formation error peak "
            f"{_num(push['error_peak'])}, "
            + ("not recovered" if rec is None else f"recovered after {rec:.3g} s")
        )
    return "\n".join(lines)
