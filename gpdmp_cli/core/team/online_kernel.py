"""The compiled control cycle of an online team (``gpdmp_cli.pipeline.online``): the replay's
RK4 step (``core.team.rollout_kernel``) and the signals at the new state in one call on a
state object (a numba structref, so a call costs about a microsecond of dispatch instead of
the ~10 µs of passing the team's ~60 arrays one by one).

``OnlineState`` fields: x, z, lns (the state), lead (1,) the leader, ag, lk, gn (``pack_team``'s
tables), pushes (none), wk, kx, kz, kl, xs, zs, ls (scratch), rec (``Outputs`` of two
samples: a step's start and end; row 1 holds the signals at the current state), rec0 (one
sample, for ``evaluate``), need_sigma, n_pos, goal_quat (N, 4) and quat (N, 4), rot (N, 3,
3): the frames the agents' rotation coordinates are about and their current orientations (a
team with orientation; (N, 0)-sized otherwise); meas (N, n_pos + 4), kinds (N,), fb (6,): a
cycle's measurements and the feedback's parameters (``feedback``); pose: None for a team
without pose links (the loop's pose terms are then compiled out, ``rollout_kernel._loop``),
else True. A step is the replay's loop (``rollout_kernel._loop``, on the state's scratch) for
one step: the same arithmetic as ``gpdmp replay``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit
from numba.core import types
from numba.experimental import structref

from gpdmp_cli.core.team.rollout_kernel import _loop
from gpdmp_cli.native.jit import materialise

# A structref is built with numba at import: the deferred compiled functions (native.jit)
# become numba's dispatchers now, so that this module's compiled code finds them.
materialise()

FIELDS = ("x", "z", "lns", "lead", "ag", "lk", "gn", "pushes", "wk", "kx", "kz", "kl", "xs",
          "zs", "ls", "rec", "rec0", "need_sigma", "n_pos", "goal_quat", "quat", "rot", "meas",
          "kinds", "fb", "pose")  # fmt: skip


@structref.register
class OnlineStateType(types.StructRef):
    def preprocess_fields(self, fields: Any) -> Any:
        return tuple((name, types.unliteral(typ)) for name, typ in fields)


class OnlineState(structref.StructRefProxy):
    """The state of an online team (module docstring); build it with ``online_state``."""


structref.define_proxy(OnlineState, OnlineStateType, list(FIELDS))


def online_state(**fields: Any) -> OnlineState:
    """An ``OnlineState`` of the FIELDS given by name."""
    return OnlineState(*(fields[k] for k in FIELDS))


@njit(cache=True)
def _orientations(s):  # pragma: no cover (compiled)
    """quat_i = exp(e_i) * goal_i (w, x, y, z) and rot_i its matrix, for every agent."""
    N = s.x.shape[0]
    p = s.n_pos
    for i in range(N):
        e0, e1, e2 = s.x[i, p], s.x[i, p + 1], s.x[i, p + 2]
        th = np.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
        f = 0.5 - th * th / 48.0 if th < 1e-8 else np.sin(0.5 * th) / th
        aw, ax, ay, az = np.cos(0.5 * th), f * e0, f * e1, f * e2
        bw, bx, by, bz = s.goal_quat[i, 0], s.goal_quat[i, 1], s.goal_quat[i, 2], s.goal_quat[i, 3]
        w = aw * bw - ax * bx - ay * by - az * bz
        x = aw * bx + bw * ax + ay * bz - az * by
        y = aw * by + bw * ay + az * bx - ax * bz
        z = aw * bz + bw * az + ax * by - ay * bx
        s.quat[i, 0], s.quat[i, 1], s.quat[i, 2], s.quat[i, 3] = w, x, y, z
        R = s.rot[i]
        R[0, 0] = 1.0 - 2.0 * (y * y + z * z)
        R[0, 1] = 2.0 * (x * y - w * z)
        R[0, 2] = 2.0 * (x * z + w * y)
        R[1, 0] = 2.0 * (x * y + w * z)
        R[1, 1] = 1.0 - 2.0 * (x * x + z * z)
        R[1, 2] = 2.0 * (y * z - w * x)
        R[2, 0] = 2.0 * (x * z - w * y)
        R[2, 1] = 2.0 * (y * z + w * x)
        R[2, 2] = 1.0 - 2.0 * (x * x + y * y)


@njit(cache=True)
def evaluate(s):  # pragma: no cover (compiled)
    """The signals at the current state into row 1 of s.rec (the replay's stage 0), the
    orientations. The step counts passed to ``_loop`` here and in ``step`` are int64, not
    literal constants: numba would compile the loop once per literal (two compiles of
    several seconds each)."""
    _loop(s.x, s.z, s.lns, s.lead, s.ag, s.lk, s.gn, s.pushes, s.need_sigma, 0.0, np.int64(0),
          s.rec0, s.wk, s.kx, s.kz, s.kl, s.xs, s.zs, s.ls, s.pose)  # fmt: skip
    r, r0 = s.rec, s.rec0
    N, n = s.x.shape
    # element by element: a row assignment (r.x[1] = r0.x[0]) makes numba compile its
    # shape-mismatch message, seconds of string code
    for i in range(N):
        for d in range(n):
            r.x[1, i, d] = r0.x[0, i, d]
            r.xd[1, i, d] = r0.xd[0, i, d]
            r.c[1, i, d] = r0.c[0, i, d]
        r.lns[1, i] = r0.lns[0, i]
        r.sigma[1, i] = r0.sigma[0, i]
        r.kappa[1, i] = r0.kappa[0, i]
        r.eta[1, i] = r0.eta[0, i]
    r.leader[1] = r0.leader[0]
    if s.quat.shape[1] == 4:
        _orientations(s)


@njit(cache=True)
def step(s, dt):  # pragma: no cover (compiled)
    """One RK4 step of dt [s] from the current state; the signals at the new one in row 1."""
    _loop(s.x, s.z, s.lns, s.lead, s.ag, s.lk, s.gn, s.pushes, s.need_sigma, dt, np.int64(1), s.rec,
          s.wk, s.kx, s.kz, s.kl, s.xs, s.zs, s.ls, s.pose)  # fmt: skip
    if s.quat.shape[1] == 4:
        _orientations(s)


@njit(cache=True)
def feedback(s):  # pragma: no cover (compiled)
    """The phase-stopping rate of the measurements (``pipeline.online``'s docstring), after
    pulling the measured positions towards them; nothing allocated. s.meas (N, n_pos + 4):
    per agent the measured position and, where s.kinds[i] == 2, its orientation (w, x, y, z,
    any sign and norm); kinds (N,): 0 not measured, 1 the position, 2 the pose. s.fb: the pull
    1 - e^(-k dt), e_ok, hold_error [position unit], θ_ok, hold_angle [rad], STOP_GAIN.
    Returns r in (0, 1], or -1 - i when agent i's measurement is not finite (or its
    quaternion is zero): nothing is pulled then."""
    N, p = s.x.shape[0], s.n_pos
    meas, kinds, par = s.meas, s.kinds, s.fb
    u = 0.0
    for i in range(N):
        if kinds[i] == 0:
            continue
        e2 = 0.0
        for d in range(p):
            diff = meas[i, d] - s.x[i, d]
            e2 += diff * diff
        if not np.isfinite(e2):
            return -1.0 - i
        u = max(u, (np.sqrt(e2) - par[1]) / (par[2] - par[1]))
        if kinds[i] == 2 and s.quat.shape[1] == 4:
            angle = _angle(s.quat[i], meas[i, p:])
            if not np.isfinite(angle):
                return -1.0 - i
            u = max(u, (angle - par[3]) / (par[4] - par[3]))
    if par[0] > 0.0:
        for i in range(N):
            if kinds[i] != 0:
                for d in range(p):
                    s.x[i, d] += par[0] * (meas[i, d] - s.x[i, d])
    return 1.0 / (1.0 + par[5] * u * u)


@njit(cache=True, inline="always")
def _angle(c, m):  # pragma: no cover (compiled)
    """The angle [rad] in [0, pi] between the unit quaternion c (4,) and m (4,), which may
    have any norm (NaN when it is 0 or not finite): 2 atan2(|v|, |w|) of c* m / |m|, exact
    near 0 (``core.demos.quaternion.rotation_angle``)."""
    nm = np.sqrt(m[0] * m[0] + m[1] * m[1] + m[2] * m[2] + m[3] * m[3])
    if not (nm > 1e-9 and np.isfinite(nm)):
        return np.nan
    w = c[0] * m[0] + c[1] * m[1] + c[2] * m[2] + c[3] * m[3]
    v0 = c[0] * m[1] - m[0] * c[1] - (c[2] * m[3] - c[3] * m[2])
    v1 = c[0] * m[2] - m[0] * c[2] - (c[3] * m[1] - c[1] * m[3])
    v2 = c[0] * m[3] - m[0] * c[3] - (c[1] * m[2] - c[2] * m[1])
    return 2.0 * np.arctan2(np.sqrt(v0 * v0 + v1 * v1 + v2 * v2), abs(w))
