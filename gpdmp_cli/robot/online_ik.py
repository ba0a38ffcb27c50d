"""The IK of one arm, one control cycle at a time (``gpdmp_cli.pipeline.online``): the
trajectory loop of ``robot.ik`` (``_track_chain``: the first-order predictor once the two
previous cycles converged, then the damped least squares) for a single target per call, on a
state object (a numba structref: one argument to dispatch). The same arithmetic as the
offline replay's IK, cycle by cycle.

``ArmState`` fields: placements, axes, tool (the ``robot.chain``), q (nq,) the current command
[rad], q1, q2 the previous two, lims (2, nq), par (5,) the DLS parameters (``robot.ik``), P
(1, 3), R (1, 3, 3) the target, Q (1, nq), res (2, 1), conv (1,), its (1,) scratch, k the
cycle count, conv1, conv2 the previous two cycles' convergence, max_iter, taught (track R).
"""

from __future__ import annotations

from typing import Any

from numba import njit
from numba.core import types
from numba.experimental import structref

from gpdmp_cli.robot.ik import _predict, _track_chain

FIELDS = ("placements", "axes", "tool", "q", "q1", "q2", "lims", "par", "P", "R", "Q", "res",
          "conv", "its", "k", "conv1", "conv2", "max_iter", "taught")  # fmt: skip


@structref.register
class ArmStateType(types.StructRef):
    def preprocess_fields(self, fields: Any) -> Any:
        return tuple((name, types.unliteral(typ)) for name, typ in fields)


class ArmState(structref.StructRefProxy):
    """One arm's online IK state (module docstring); build it with ``arm_state``."""


structref.define_proxy(ArmState, ArmStateType, list(FIELDS))


def arm_state(**fields: Any) -> ArmState:
    """An ``ArmState`` of the FIELDS given by name."""
    return ArmState(*(fields[k] for k in FIELDS))


@njit(cache=True)
def solve(a, x, R):  # pragma: no cover (compiled)
    """One cycle: the target x (3+,) (its first 3 values) and, when the arm tracks the taught
    orientation, the rotation R (3, 3); the new command in a.q."""
    if a.k >= 2 and a.conv1 and a.conv2:
        _predict(a.q, a.q1, a.q2, a.lims)
    for d in range(3):
        a.P[0, d] = x[d]
    if a.taught:
        for i in range(3):
            for j in range(3):
                a.R[0, i, j] = R[i, j]
    n = 4 * a.max_iter if a.k == 0 else a.max_iter
    a.conv[0] = False
    _track_chain(a.placements, a.axes, a.tool, a.P, a.q, a.R, a.par, a.lims, n, a.max_iter, 1,
                 False, a.Q, a.res, a.conv, a.its)  # fmt: skip
    nq = a.q.shape[0]
    for j in range(nq):
        a.q2[j] = a.q1[j]
        a.q1[j] = a.Q[0, j]
        a.q[j] = a.Q[0, j]
    a.conv2 = a.conv1
    a.conv1 = a.conv[0]
    a.k += 1
