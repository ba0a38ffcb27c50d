"""Compiled forward kinematics and tool Jacobian of a serial chain of revolute joints.

Every arm gpdmp loads is one (``models.load_robot`` refuses others): joints 1..n, each the
child of the one before, each a rotation about a fixed unit axis of its own frame (Pinocchio's
RX, RY, RZ and RevoluteUnaligned), the tool frame fixed to the last. ``chain_of`` reads that
structure out of the Pinocchio model once — the placement M_j (4, 4) of joint j in its parent's
frame (the base pose already baked into joint 1's), its axis a_j (3,), the tool placement
M_tool (4, 4) in joint n's frame — or returns None for any other model, and the callers keep
Pinocchio's own functions.

    T_0 = I,  T_j = T_{j-1} M_j Rot(a_j, q_j),   H = T_n M_tool                    (FK)
    J[:3, j] = w_j x (p - o_j),  J[3:, j] = w_j,  w_j = R(T_j) a_j,  o_j = p(T_j)   (Jacobian)

with p the tool position: the LOCAL_WORLD_ALIGNED frame Jacobian of Pinocchio
(``computeFrameJacobian``). The functions are numba-compiled and release the GIL, so that a
whole IK trajectory runs in one compiled loop (``ik``): Pinocchio's calls cost ~2 us each, but
the Python around them 5-7 us per sample. The tests compare both with Pinocchio's.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pinocchio as pin

from gpdmp_cli.native.jit import njit

#: Pinocchio joint models that are a rotation about a fixed axis: name -> axis (None: the
#: joint model's own ``axis``).
_REVOLUTE = {
    "JointModelRX": (1.0, 0.0, 0.0),
    "JointModelRY": (0.0, 1.0, 0.0),
    "JointModelRZ": (0.0, 0.0, 1.0),
    "JointModelRevoluteUnaligned": None,
}


class Chain(NamedTuple):
    """placements (n, 4, 4): joint j's placement in its parent's frame; axes (n, 3): unit
    rotation axes in the joints' frames; tool (4, 4): the tool frame in joint n's frame."""

    placements: np.ndarray
    axes: np.ndarray
    tool: np.ndarray


def chain_of(model: pin.Model, tool_frame: int) -> Chain | None:
    """The chain of ``model`` up to frame ``tool_frame`` (module docstring), or None when the
    model is not a serial chain of revolute joints with that frame on its last joint."""
    n = model.njoints - 1
    if n < 1 or model.nq != n or model.nv != n:
        return None
    if model.frames[tool_frame].parentJoint != n:
        return None
    placements = np.empty((n, 4, 4))
    axes = np.empty((n, 3))
    for j in range(1, n + 1):
        joint = model.joints[j]
        kind = joint.shortname()
        if kind not in _REVOLUTE or model.parents[j] != j - 1 or joint.idx_q != j - 1:
            return None
        axis = _REVOLUTE[kind]
        a = np.asarray(joint.extract().axis if axis is None else axis, dtype=np.float64)
        axes[j - 1] = a / np.linalg.norm(a)
        placements[j - 1] = model.jointPlacements[j].homogeneous
    tool = np.ascontiguousarray(model.frames[tool_frame].placement.homogeneous)
    return Chain(placements, axes, tool)


@njit(cache=True, nogil=True)
def chain_fk_jacobian(placements, axes, tool, q, H, J):  # pragma: no cover (compiled)
    """H (4, 4) <- the tool pose at q (n,) [rad]; J (6, n) <- its LOCAL_WORLD_ALIGNED Jacobian
    (module docstring). Needs 6 x n scratch for the joints' axes and origins: kept in J; and
    two 4 x 4 (allocated here: ``chain_fk_points`` takes them from a loop's caller)."""
    chain_fk_points(placements, axes, tool, tool, q, H, J, J[:0, :3], np.empty((4, 4)),
                    np.empty((4, 4)))  # fmt: skip


@njit(cache=True, nogil=True, inline="always")
def chain_fk_points(placements, axes, tool, flange, q, H, J, O, T, M):  # pragma: no cover
    """``chain_fk_jacobian``, and O (n + 1, 3) <- the joint origins o_1..o_n and the point of
    ``flange`` (4, 4, in joint n's frame) in the world (O with 0 rows: not asked for); T, M
    (4, 4): scratch (nothing allocated)."""
    n = q.shape[0]
    _identity(T)
    for j in range(n):
        joint_transform(T, placements, axes, j, q[j], M)
        x, y, z = axes[j, 0], axes[j, 1], axes[j, 2]
        for r in range(3):
            J[3 + r, j] = M[r, 0] * x + M[r, 1] * y + M[r, 2] * z  # w_j (R a = a)
            J[r, j] = M[r, 3]  # o_j, replaced by the linear rows below
            if O.shape[0] > 0:
                O[j, r] = M[r, 3]
    _mul(T, tool, H)
    if O.shape[0] > 0:
        for r in range(3):
            O[n, r] = (T[r, 0] * flange[0, 3] + T[r, 1] * flange[1, 3] + T[r, 2] * flange[2, 3]
                       + T[r, 3])  # fmt: skip
    for j in range(n):
        d0, d1, d2 = H[0, 3] - J[0, j], H[1, 3] - J[1, j], H[2, 3] - J[2, j]
        w0, w1, w2 = J[3, j], J[4, j], J[5, j]
        J[0, j] = w1 * d2 - w2 * d1
        J[1, j] = w2 * d0 - w0 * d2
        J[2, j] = w0 * d1 - w1 * d0


@njit(cache=True, nogil=True)
def chain_fk_pose(placements, axes, tool, q, H, T, M):  # pragma: no cover (compiled)
    """H (4, 4) <- the tool pose at q (n,) [rad] ((FK) of the module docstring), without the
    Jacobian and without allocating: T, M (4, 4) are the caller's scratch. The same
    arithmetic as ``chain_fk_jacobian``'s H."""
    _identity(T)
    for j in range(q.shape[0]):
        joint_transform(T, placements, axes, j, q[j], M)
    _mul(T, tool, H)


@njit(cache=True, nogil=True, inline="always")
def _identity(T):  # pragma: no cover (compiled)
    for r in range(4):
        for c in range(4):
            T[r, c] = 1.0 if r == c else 0.0


@njit(cache=True, nogil=True, _nrt=False)
def joint_transform(T, placements, axes, j, qj, M):  # pragma: no cover (compiled)
    """Joint j of (FK) (placements (n, 4, 4), axes (n, 3)): M <- T_{j-1} M_j (its rotation
    block maps a_j to w_j, its last column is o_j), then T <- M Rot(a_j, q_j) (Rodrigues), in
    place; T's last row stays.

    Compiled without numba's reference counting (``_nrt=False``; it allocates nothing), and
    given the tables and the index, not the views placements[j] and axes[j]: numba counts a
    reference up and down for every array argument of a call that has loops or branches, and
    for every view (two calls of an atomic add each), and these took half of the IK's time
    (41 % of a 20 000-sample IK run's samples in NRT_incref and NRT_decref, in the native
    library). The IK's other per-sample kernels (``robot.ik``: track_on, _dls_step,
    _record, _predict_at) and ``_mul``, ``_mul_at`` are compiled the same way.

    Two shortcuts compute the same numbers with fewer operations: a placement without a
    rotation (joints 2..n of the KUKA arms) only moves the origin, and an axis along +-x, +-y
    or +-z (every joint of the six robots gpdmp loads) turns two columns of M and leaves the
    third. The general products' terms they leave out are exact: products with a 0 or 1 of
    the matrix and sums with a 0 (a sum's order does not change it); the axis keeps its
    diagonal entry c + (1 - c), not 1. Not inlined: its callers compile once each, not with
    every branch (the arms' kernels compiled 13.2 s inlined, 8.0 s without shortcuts)."""
    if _is_translation(placements, j):
        _translate(T, placements, j, M)
    else:
        _mul_at(T, placements, j, M)
    c, s = np.cos(qj), np.sin(qj)
    x, y, z = axes[j, 0], axes[j, 1], axes[j, 2]
    v = 1.0 - c  # Rodrigues: R = c I + s [a]x + (1 - c) a a^T
    k, sg = -1, 0.0  # the axis index and its sign, when the axis is +-e_k
    if x == 0.0 and y == 0.0 and abs(z) == 1.0:
        k, sg = 2, z
    elif x == 0.0 and z == 0.0 and abs(y) == 1.0:
        k, sg = 1, y
    elif y == 0.0 and z == 0.0 and abs(x) == 1.0:
        k, sg = 0, x
    if k >= 0:  # about e_k: columns u, w = the next two axes (cyclic) turn, column k stays
        u, w = (k + 1) % 3, (k + 2) % 3
        ss, d = sg * s, c + v
        for r in range(3):
            au, aw = M[r, u], M[r, w]
            T[r, u] = au * c + aw * ss
            T[r, w] = au * -ss + aw * c
            T[r, k] = M[r, k] * d
            T[r, 3] = M[r, 3]
        return
    R00, R01, R02 = c + x * x * v, x * y * v - z * s, x * z * v + y * s
    R10, R11, R12 = y * x * v + z * s, c + y * y * v, y * z * v - x * s
    R20, R21, R22 = z * x * v - y * s, z * y * v + x * s, c + z * z * v
    for r in range(3):
        a0, a1, a2 = M[r, 0], M[r, 1], M[r, 2]
        T[r, 0] = a0 * R00 + a1 * R10 + a2 * R20
        T[r, 1] = a0 * R01 + a1 * R11 + a2 * R21
        T[r, 2] = a0 * R02 + a1 * R12 + a2 * R22
        T[r, 3] = M[r, 3]


@njit(cache=True, nogil=True, inline="always")
def _is_translation(P, j):  # pragma: no cover (compiled)
    """P[j] (P (n, 4, 4))'s rotation block is the identity."""
    return (P[j, 0, 0] == 1.0 and P[j, 1, 1] == 1.0 and P[j, 2, 2] == 1.0 and P[j, 0, 1] == 0.0
            and P[j, 0, 2] == 0.0 and P[j, 1, 0] == 0.0 and P[j, 1, 2] == 0.0
            and P[j, 2, 0] == 0.0 and P[j, 2, 1] == 0.0)  # fmt: skip


@njit(cache=True, nogil=True, inline="always")
def _translate(A, B, j, out):  # pragma: no cover (compiled)
    """``_mul_at`` for a B[j] without rotation: out <- A B[j], A's rotation block copied
    (``_mul``'s products with B[j]'s 1 and 0 entries, exactly), its origin moved as ``_mul``
    moves it."""
    for r in range(3):
        for k in range(3):
            out[r, k] = A[r, k]
        out[r, 3] = A[r, 0] * B[j, 0, 3] + A[r, 1] * B[j, 1, 3] + A[r, 2] * B[j, 2, 3]
        out[r, 3] += A[r, 3]
    out[3, 0] = 0.0
    out[3, 1] = 0.0
    out[3, 2] = 0.0
    out[3, 3] = 1.0


@njit(cache=True, nogil=True, _nrt=False)
def _mul(A, B, out):  # pragma: no cover (compiled)
    """out (4, 4) <- A B for homogeneous transforms (last rows [0, 0, 0, 1]); B C-contiguous
    (``_mul_at`` of B as a table of one)."""
    _mul_at(A, B.reshape((1, 4, 4)), 0, out)


@njit(cache=True, nogil=True, _nrt=False)
def _mul_at(A, B, j, out):  # pragma: no cover (compiled)
    """out (4, 4) <- A B[j] (B (n, 4, 4)) for homogeneous transforms (last rows [0, 0, 0,
    1]), without the view B[j]."""
    for r in range(3):
        for k in range(4):
            out[r, k] = A[r, 0] * B[j, 0, k] + A[r, 1] * B[j, 1, k] + A[r, 2] * B[j, 2, k]
        out[r, 3] += A[r, 3]
    out[3, 0] = 0.0
    out[3, 1] = 0.0
    out[3, 2] = 0.0
    out[3, 3] = 1.0


@njit(cache=True, nogil=True)
def chain_tool_sweep(placements, axes, tool, Q, pos, jac, rot):  # pragma: no cover (compiled)
    """Along Q (T, n) [rad]: pos (T, 3) <- the tool positions, jac (T, 3, n) <- the position
    rows of the tool Jacobian, rot (T, 3, 3) <- the tool frame's rotation in the world (the
    rotation block of H in (FK)); any of them may have 0 rows to skip it."""
    n = Q.shape[1]
    H = np.empty((4, 4))
    J = np.empty((6, n))
    for k in range(Q.shape[0]):
        chain_fk_jacobian(placements, axes, tool, Q[k], H, J)
        for r in range(3):
            if pos.shape[0] > 0:
                pos[k, r] = H[r, 3]
            if jac.shape[0] > 0:
                for j in range(n):
                    jac[k, r, j] = J[r, j]
            if rot.shape[0] > 0:
                for c in range(3):
                    rot[k, r, c] = H[r, c]
