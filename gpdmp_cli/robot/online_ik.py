"""The IK of one arm, one control cycle at a time (``gpdmp_cli.pipeline.online``): the
trajectory loop of ``robot.ik`` (``_track_chain``: the first-order predictor once the two
previous cycles converged, then the damped least squares) for a single target per call, on a
state object (a numba structref: one argument to dispatch). The same arithmetic as the
offline replay's IK, cycle by cycle.

``ArmState`` fields: placements, axes, tool (the ``robot.chain``), q (nq,) the current command
[rad], q1, q2 the previous two, lims (2, nq), par (5,) the DLS parameters (``robot.ik``), P
(1, 3), R (1, 3, 3) the target, Q (1, nq), res (2, 1), conv (1,), its (1,) scratch, k the
cycle count, conv1, conv2 the previous two cycles' convergence, max_iter, taught (track R);
x (3+,), rot (3, 3): the team's commanded position and rotation of this arm (views of its
state: the target of a cycle); qm (nq,) measured joint angles [rad] and meas (7,) their tool
pose (``measured_pose``); H (4, 4), J (6, nq), out (2,), T, M, e, r, A: the DLS iteration's
scratch (``robot.ik.track_on``, ``dls_scratch``), so that a cycle allocates nothing; Ht
(0, 3, 4): no tool pose recorded (a cycle's is H), and, passed as ``track_on``'s Pts (with
J[:0, :3] as its O), no joint points either.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit
from numba.core import types
from numba.experimental import structref

from gpdmp_cli.native.jit import materialise
from gpdmp_cli.robot.chain import chain_fk_pose
from gpdmp_cli.robot.ik import _predict, dls_scratch, track_on

# A structref is built with numba at import: the deferred compiled functions (native.jit)
# become numba's dispatchers now, so that this module's compiled code finds them.
materialise()

FIELDS = ("placements", "axes", "tool", "q", "q1", "q2", "lims", "par", "P", "R", "Q", "res",
          "conv", "its", "k", "conv1", "conv2", "max_iter", "taught", "x", "rot", "qm", "meas",
          "H", "J", "out", "T", "M", "e", "r", "A", "Ht")  # fmt: skip


@structref.register
class ArmStateType(types.StructRef):
    def preprocess_fields(self, fields: Any) -> Any:
        return tuple((name, types.unliteral(typ)) for name, typ in fields)


class ArmState(structref.StructRefProxy):
    """One arm's online IK state (module docstring); build it with ``arm_state``."""


structref.define_proxy(ArmState, ArmStateType, list(FIELDS))


def arm_state(**fields: Any) -> ArmState:
    """An ``ArmState`` of the FIELDS given by name, with its scratch (H .. A) made here."""
    nq = fields["q"].shape[0]
    T, M, e, r, A = dls_scratch()
    fields.update(H=np.empty((4, 4)), J=np.empty((6, nq)), out=np.empty(2), T=T, M=M, e=e, r=r,
                  A=A, Ht=np.empty((0, 3, 4)))  # fmt: skip
    return ArmState(*(fields[k] for k in FIELDS))


@njit(cache=True)
def solve(a):  # pragma: no cover (compiled)
    """One cycle: the target a.x (its first 3 values) and, when the arm tracks the taught
    orientation, the rotation a.rot; the new command in a.q (nothing allocated)."""
    if a.k >= 2 and a.conv1 and a.conv2:
        _predict(a.q, a.q1, a.q2, a.lims)
    for d in range(3):
        a.P[0, d] = a.x[d]
    if a.taught:
        for i in range(3):
            for j in range(3):
                a.R[0, i, j] = a.rot[i, j]
    n = 4 * a.max_iter if a.k == 0 else a.max_iter
    a.conv[0] = False
    S = (a.T, a.M, a.e, a.r, a.A)
    track_on(a.placements, a.axes, a.tool, a.P, a.q, a.R, a.par, a.lims, n, a.max_iter, 1,
             False, a.Q, a.res, a.conv, a.its, a.Ht, a.H, a.J, a.out, S, a.tool, a.J[:0, :3],
             a.Ht, 0)  # fmt: skip
    nq = a.q.shape[0]
    for j in range(nq):
        a.q2[j] = a.q1[j]
        a.q1[j] = a.Q[0, j]
        a.q[j] = a.Q[0, j]
    a.conv2 = a.conv1
    a.conv1 = a.conv[0]
    a.k += 1


@njit(cache=True)
def measured_pose(a):  # pragma: no cover (compiled)
    """The tool pose at the measured joint angles a.qm (nq,) [rad] (the chain's FK, on the
    IK's scratch: nothing allocated): a.meas[:3] <- its position [m], a.meas[3:7] <- its
    orientation (w, x, y, z)."""
    H, out = a.H, a.meas
    chain_fk_pose(a.placements, a.axes, a.tool, a.qm, H, a.T, a.M)
    for d in range(3):
        out[d] = H[d, 3]
    quat_of_rotation(H, out[3:7])


@njit(cache=True, inline="always")
def quat_of_rotation(R, out):  # pragma: no cover (compiled)
    """out (4,) <- the unit quaternion (w, x, y, z), w >= 0, of the rotation block of R (3+,
    3+): [Shepperd1978], as ``core.demos.quaternion.quat_from_matrix`` (its numpy twin): of 4w²,
    4x², 4y², 4z² the largest gives one component, the off-diagonal sums the other three."""
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    c0 = 1.0 + tr  # 4w², then 4x², 4y², 4z²
    c1, c2, c3 = 1.0 + 2.0 * R[0, 0] - tr, 1.0 + 2.0 * R[1, 1] - tr, 1.0 + 2.0 * R[2, 2] - tr
    wx, wy, wz = R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]  # 4wx, 4wy, 4wz
    xy, xz, yz = R[1, 0] + R[0, 1], R[0, 2] + R[2, 0], R[2, 1] + R[1, 2]  # 4xy, 4xz, 4yz
    # with the largest, say 4w², the quaternion is (4w², 4wx, 4wy, 4wz) / (4w): normalised
    if c0 >= c1 and c0 >= c2 and c0 >= c3:
        w, x, y, z = c0, wx, wy, wz
    elif c1 >= c2 and c1 >= c3:
        w, x, y, z = wx, c1, xy, xz
    elif c2 >= c3:
        w, x, y, z = wy, xy, c2, yz
    else:
        w, x, y, z = wz, xz, yz, c3
    sign = -1.0 if w < 0.0 else 1.0
    nrm = sign / np.sqrt(w * w + x * x + y * y + z * z)
    out[0], out[1], out[2], out[3] = w * nrm, x * nrm, y * nrm, z * nrm
