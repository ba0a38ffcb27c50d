"""What the team's formation looks like to its user: per-link errors, the tilt of the carried
object, leader switches and the recovery from pushes.

For a link (i, j) = (first, second) with distance d and offset r (desired x_j - x_i):
    distance error      | ‖x_j - x_i‖ - d |
    displacement error  ‖ (x_j - x_i) - r ‖
    tilt                angle between x_j - x_i and r [deg] (n >= 2 only; an object held
                        between the two agents is rotated by this much)
A link's formation error is its error in its own kind. Recovery from a push: with e(t) the
largest own-kind error over the links of the pushed agent, e0 its value just before the push and
e_peak its peak after it, the recovery time is the first time after the peak from which
e(t) - e0 stays below 5 % of e_peak - e0 (until the next push or the end), in seconds after
the push; None if it never does.

Shapes: T samples, N agents, n dims, L links.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from gpdmp_cli.core.demos.quaternion import matrix_from_quat, quat_from_matrix, rotation_angle
from gpdmp_cli.core.team.cooperation import Cooperation
from gpdmp_cli.core.team.rollout import Push

#: A push has recovered once its excess error stays below this fraction of its peak excess.
RECOVERED = 0.05


@dataclass(frozen=True, eq=False)
class LinkErrors:
    """distance, displacement, tilt_deg, own: (T, L); displacement and tilt NaN where the link
    has no offset (tilt also for 1-D teams)."""

    distance: np.ndarray
    displacement: np.ndarray
    tilt_deg: np.ndarray
    own: np.ndarray


def _norm(a: np.ndarray) -> np.ndarray:
    """‖a‖ over the last axis of a (..., n): ``np.linalg.norm(a, axis=-1)`` with the squares
    added column by column (numpy may add them in another order: the same up to rounding),
    5-8 times faster on (T, 3), since numpy reduces a short last axis slowly."""
    s = a[..., 0] * a[..., 0]
    for k in range(1, a.shape[-1]):
        s += a[..., k] * a[..., k]
    return np.sqrt(s)


def _angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle between vectors a (..., n) and b (n,) [deg], accurate at small angles:
    2 atan2(‖u - v‖, ‖u + v‖) of the unit vectors."""
    u = a / np.maximum(_norm(a), 1e-300)[..., None]
    v = b / max(float(np.linalg.norm(b)), 1e-300)
    return np.degrees(2.0 * np.arctan2(_norm(u - v), _norm(u + v)))


def pose_errors(
    x: np.ndarray, quat: np.ndarray, coop: Cooperation
) -> tuple[np.ndarray, np.ndarray]:
    """Per pose link (T, L) the relative position error ‖R_a^T (x_b - x_a) - r_ab‖ [position
    unit] and the relative rotation error [deg], the angle of R_ab^T R_a^T R_b, for positions
    x (T, N, 3) and orientations quat (T, N, 4) (NaN for the other links)."""
    T, L = x.shape[0], coop.links.shape[0]
    pos = np.full((T, L), np.nan)
    rot = np.full((T, L), np.nan)
    for e, (i, j) in enumerate(coop.links):
        if coop.kinds[e] != "pose":
            continue
        assert coop.relative_position is not None and coop.relative_rotation is not None
        Ra = matrix_from_quat(quat[:, i])
        rel = np.einsum("tji,tj->ti", Ra, x[:, j] - x[:, i])
        pos[:, e] = np.linalg.norm(rel - coop.relative_position[e][None], axis=1)
        want = quat_from_matrix(Ra @ coop.relative_rotation[e])
        rot[:, e] = np.degrees(rotation_angle(want, quat[:, j]))
    return pos, rot


def link_errors(
    x: np.ndarray,
    coop: Cooperation,
    quat: np.ndarray | None = None,
    pose_pos: np.ndarray | None = None,
) -> LinkErrors:
    """The errors of every link for team positions x (T, N, n) (and orientations quat
    (T, N, 4), which a pose link's own error needs; pose_pos (T, L): its relative position
    error when already computed, ``pose_errors``)."""
    T, _, n = x.shape
    L = coop.links.shape[0]
    dist = np.zeros((T, L))
    disp = np.full((T, L), np.nan)
    tilt = np.full((T, L), np.nan)
    own = np.zeros((T, L))
    for e, (i, j) in enumerate(coop.links):
        rel = x[:, j] - x[:, i]
        dist[:, e] = np.abs(_norm(rel) - coop.distance[e])
        if coop.offset is not None:
            r = coop.offset[e]
            disp[:, e] = _norm(rel - r[None, :])
            if n >= 2:
                tilt[:, e] = _angle_deg(rel, r)
        own[:, e] = disp[:, e] if coop.kinds[e] == "displacement" else dist[:, e]
    if quat is not None and "pose" in coop.kinds:
        if pose_pos is None:
            pose_pos, _ = pose_errors(x, quat, coop)
        for e in range(L):
            if coop.kinds[e] == "pose":
                own[:, e] = pose_pos[:, e]
    return LinkErrors(dist, disp, tilt, own)


def goal_mismatch(goal: np.ndarray, coop: Cooperation) -> np.ndarray:
    """(L,) ‖(g_second - g_first) - offset‖ per link for goals (N, n) (NaN without offset)."""
    out = np.full(coop.links.shape[0], np.nan)
    if coop.offset is not None:
        for e, (i, j) in enumerate(coop.links):
            out[e] = float(np.linalg.norm(goal[j] - goal[i] - coop.offset[e]))
    return out


def leader_switches(leader: np.ndarray) -> int:
    """How often the leader (T,) changes (to or from -1 included)."""
    return int(np.count_nonzero(np.diff(leader) != 0)) if leader.size > 1 else 0


def _finite(v: float) -> float | None:
    return float(v) if np.isfinite(v) else None


def push_recovery(
    t: np.ndarray, error: np.ndarray, k0: int, k_end: int
) -> tuple[float, float | None]:
    """(peak error, recovery time [s after t[k0]] or None) of one push at sample k0, for the
    error (T,) and the push's window [k0, k_end) (see the module docstring)."""
    e0 = float(error[k0 - 1]) if k0 > 0 else float(error[0])
    window = error[k0:k_end] - e0
    peak_k = int(np.argmax(window))
    excess = float(window[peak_k])
    if excess <= 0.0:
        return float(error[k0]), 0.0
    above = np.nonzero(window[peak_k:] >= RECOVERED * excess)[0]
    last = peak_k + int(above[-1])  # the last sample still outside the band
    if last + 1 >= window.shape[0]:
        return e0 + excess, None
    return e0 + excess, float(t[k0 + last + 1] - t[k0])


def team_metrics(
    t: np.ndarray,
    x: np.ndarray,
    coop: Cooperation,
    pushes: Sequence[Push],
    names: Sequence[str],
    mismatch: np.ndarray,
    quat: np.ndarray | None = None,
) -> tuple[dict[str, Any], LinkErrors]:
    """Link and push metrics of positions x (T, N, n) (and orientations quat (T, N, 4)) at
    times t (T,): the metrics dict (formation_error_max/_rms, links, tilt_max_deg, pushes; per
    pose link relative_position_error_max [unit] and relative_rotation_error_max_deg) and the
    link errors they come from (``link_errors``; own: the own-kind error (T, L))."""
    pose_pos, pose_rot = (
        pose_errors(x, quat, coop) if quat is not None and "pose" in coop.kinds else (None, None)
    )
    le = link_errors(x, coop, quat, pose_pos)
    fe = le.own
    links = []
    for e, (i, j) in enumerate(coop.links):
        extra: dict[str, Any] = {}
        if pose_pos is not None and pose_rot is not None and coop.kinds[e] == "pose":
            extra = {
                "relative_position_error_max": float(np.max(pose_pos[:, e])),
                "relative_position_error_rms": float(np.sqrt(np.mean(pose_pos[:, e] ** 2))),
                "relative_rotation_error_max_deg": float(np.max(pose_rot[:, e])),
                # a world-fixed offset and its tilt do not apply to a grasp that turns
                "displacement_error_max": None,
                "displacement_error_rms": None,
                "tilt_max_deg": None,
            }
        links.append(
            {
                "between": [names[int(i)], names[int(j)]],
                "formation": coop.kinds[e],
                "distance": float(coop.distance[e]),
                "offset": None if coop.offset is None else coop.offset[e].tolist(),
                "distance_error_max": float(le.distance[:, e].max()),
                "distance_error_rms": float(np.sqrt(np.mean(le.distance[:, e] ** 2))),
                "displacement_error_max": _finite(np.max(le.displacement[:, e])),
                "displacement_error_rms": _finite(np.sqrt(np.mean(le.displacement[:, e] ** 2))),
                "tilt_max_deg": _finite(np.max(le.tilt_deg[:, e])),
                "goal_mismatch": _finite(mismatch[e]),
                **extra,
            }
        )
    tilts = [lk["tilt_max_deg"] for lk in links if lk["tilt_max_deg"] is not None]
    steps = [int(np.rint(p.t / (t[1] - t[0]))) if t.shape[0] > 1 else 0 for p in pushes]
    push_out = []
    for k, (p, k0) in enumerate(zip(pushes, steps, strict=True)):
        k_end = steps[k + 1] if k + 1 < len(steps) and steps[k + 1] > k0 else t.shape[0]
        mine = [e for e, (i, j) in enumerate(coop.links) if p.agent in (int(i), int(j))]
        entry: dict[str, Any] = {
            "agent": names[p.agent],
            "t": float(t[k0]),
            "dx": [float(v) for v in p.dx],
        }
        if mine:
            peak, rec = push_recovery(t, fe[:, mine].max(axis=1), k0, k_end)
            entry |= {"error_peak": peak, "recovery_time": rec}
        else:
            entry |= {"error_peak": None, "recovery_time": None}
        push_out.append(entry)
    out = {
        "formation_error_max": float(fe.max()) if fe.size else None,
        "formation_error_rms": float(np.sqrt(np.mean(fe**2))) if fe.size else None,
        "tilt_max_deg": max(tilts) if tilts else None,
        "links": links,
        "pushes": push_out,
    }
    return out, le
