"""Unit quaternions of the tool's orientation: normalising, sign continuity, rotation matrices.

=================  ===========================================================================
symbol             meaning [unit]
=================  ===========================================================================
q (T, 4)           unit quaternions, time axis first, components (w, x, y, z): w the scalar
                   part (the order of the columns qw, qx, qy, qz; Pinocchio's
                   ``Quaternion(w, x, y, z)`` constructor, but not its (x, y, z, w) ``coeffs()``)
R (T, 3, 3)        rotation matrices; q and R map the tool frame into the world frame:
                   p_world = R p_tool (+ the tool position)
=================  ===========================================================================

q and -q are one rotation. A series is *sign-continuous* when q_k . q_{k-1} >= 0 for every k:
then neighbours are the nearer of the two representatives, and logarithms, differences and
interpolation between them take the short way round (the rule of [Ude2014], Sec. II).

[Ude2014] A. Ude, B. Nemec, T. Petric, J. Morimoto, "Orientation in Cartesian space dynamic
movement primitives", ICRA 2014. [Shepperd1978] S. W. Shepperd, "Quaternion from rotation
matrix", J. Guidance and Control 1(3), 1978.

Pure numpy; arrays in, arrays out.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from gpdmp_cli.errors import RecordingError

#: A quaternion whose norm is below this is "zero": it has no direction. A cell written with
#: 6 decimals is rounded by 5e-7, so a norm of 1e-6 is within the rounding of its four cells.
MIN_NORM = 1e-6


def normalised(q: np.ndarray, source: str = "quaternions") -> np.ndarray:
    """q (T, 4) (or (4,)) -> the same rotations with unit norm.

    Raises RecordingError naming ``source`` and the first sample (1-based) whose norm is not
    finite or below MIN_NORM (callers that know the file's line check before)."""
    q = np.asarray(q, dtype=np.float64)
    norm = np.linalg.norm(q, axis=-1, keepdims=True)
    bad = ~(np.isfinite(norm) & (norm >= MIN_NORM))
    if bad.any():
        k = int(np.flatnonzero(bad.reshape(-1))[0])
        raise RecordingError(
            f"{source}: sample {k + 1}: the quaternion has norm {float(norm.reshape(-1)[k]):.3g}"
            f" (zero, NaN or infinite); give a unit quaternion (qw, qx, qy, qz) in every sample"
        )
    return q / norm


def sign_continuous(q: np.ndarray) -> np.ndarray:
    """q (T, 4) -> the same rotations, sign-continuous (module docstring): q_k is flipped when
    its dot product with the (already corrected) q_{k-1} is negative; q_0 is kept.

    With d_k = q_k . q_{k-1} of the input, the correction of sample k is
    s_k = s_{k-1} sign(d_k) (sign(0) = +1), s_0 = 1: a cumulative product."""
    q = np.asarray(q, dtype=np.float64)
    if q.shape[0] < 2:
        return q.copy()
    d = np.einsum("ij,ij->i", q[1:], q[:-1])
    s = np.cumprod(np.where(d < 0.0, -1.0, 1.0))
    out = q.copy()
    out[1:] *= s[:, None]
    return out


def matrix_from_rpy(rpy: Sequence[float]) -> np.ndarray:
    """Roll, pitch, yaw [rad] (URDF's and a config's ``rpy``) -> the rotation matrix (3, 3)
    Rz(yaw) Ry(pitch) Rx(roll): rotations about the fixed x, y, z axes in turn."""
    r, p, y = (float(v) for v in rpy)
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])  # fmt: skip


def matrix_from_quat(q: np.ndarray) -> np.ndarray:
    """Unit quaternions q (..., 4) (w, x, y, z) -> rotation matrices (..., 3, 3)."""
    q = np.asarray(q, dtype=np.float64)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    R = np.empty((*q.shape[:-1], 3, 3))
    R[..., 0, 0] = 1.0 - 2.0 * (y * y + z * z)
    R[..., 0, 1] = 2.0 * (x * y - w * z)
    R[..., 0, 2] = 2.0 * (x * z + w * y)
    R[..., 1, 0] = 2.0 * (x * y + w * z)
    R[..., 1, 1] = 1.0 - 2.0 * (x * x + z * z)
    R[..., 1, 2] = 2.0 * (y * z - w * x)
    R[..., 2, 0] = 2.0 * (x * z - w * y)
    R[..., 2, 1] = 2.0 * (y * z + w * x)
    R[..., 2, 2] = 1.0 - 2.0 * (x * x + y * y)
    return R


def quat_from_matrix(R: np.ndarray) -> np.ndarray:
    """Rotation matrices R (..., 3, 3) -> unit quaternions (..., 4) (w, x, y, z), w >= 0.

    [Shepperd1978]: of 4w², 4x², 4y², 4z² (1 + tr R, 1 + 2 R_ii - tr R), take the largest,
    so the square root and the division by it are never of a small number; the other three
    components come from the off-diagonal sums and differences. Accurate to a few ulps for
    every rotation, 180° turns included (where w = 0 and the trace formula alone fails)."""
    R = np.asarray(R, dtype=np.float64)
    shape = R.shape[:-2]
    M = R.reshape(-1, 3, 3)
    tr = M[:, 0, 0] + M[:, 1, 1] + M[:, 2, 2]
    cand = np.stack(  # 4 w², 4 x², 4 y², 4 z²
        [1.0 + tr, 1.0 + 2.0 * M[:, 0, 0] - tr, 1.0 + 2.0 * M[:, 1, 1] - tr,
         1.0 + 2.0 * M[:, 2, 2] - tr], axis=1,
    )  # fmt: skip
    big = np.argmax(cand, axis=1)
    r = np.sqrt(np.maximum(cand[np.arange(M.shape[0]), big], 0.0))  # 2 |largest component|
    # the sums and differences: 4wx, 4wy, 4wz, 4xy, 4xz, 4yz
    wx, wy, wz = M[:, 2, 1] - M[:, 1, 2], M[:, 0, 2] - M[:, 2, 0], M[:, 1, 0] - M[:, 0, 1]
    xy, xz, yz = M[:, 1, 0] + M[:, 0, 1], M[:, 0, 2] + M[:, 2, 0], M[:, 2, 1] + M[:, 1, 2]
    rows = {
        0: (r, wx / r, wy / r, wz / r),
        1: (wx / r, r, xy / r, xz / r),
        2: (wy / r, xy / r, r, yz / r),
        3: (wz / r, xz / r, yz / r, r),
    }
    q = np.empty((M.shape[0], 4))
    with np.errstate(divide="ignore", invalid="ignore"):  # only the chosen rows are kept
        for k, comps in rows.items():
            sel = big == k
            if sel.any():
                q[sel] = 0.5 * np.stack([c[sel] for c in comps], axis=1)
    q = np.where(q[:, :1] < 0.0, -q, q)  # the representative with w >= 0
    q /= np.linalg.norm(q, axis=1, keepdims=True)  # a rotation matrix off by rounding
    return q.reshape(*shape, 4)


def rotation_angle(qa: np.ndarray, qb: np.ndarray) -> np.ndarray:
    """The angle [rad] of the rotation between unit quaternions qa and qb (..., 4): the angle
    of R_aᵀ R_b, in [0, π], the same for either sign of each: 2 atan2(|v|, |w|) of qa* qb."""
    qa = np.asarray(qa, dtype=np.float64)
    qb = np.asarray(qb, dtype=np.float64)
    w = np.sum(qa * qb, axis=-1)  # scalar part of conj(qa) * qb
    v = qa[..., :1] * qb[..., 1:] - qb[..., :1] * qa[..., 1:] - np.cross(qa[..., 1:], qb[..., 1:])
    return 2.0 * np.arctan2(np.linalg.norm(v, axis=-1), np.abs(w))


def multiply(qa: np.ndarray, qb: np.ndarray) -> np.ndarray:
    """The Hamilton product qa * qb (..., 4) (w, x, y, z): the rotation R_a R_b."""
    qa = np.asarray(qa, dtype=np.float64)
    qb = np.asarray(qb, dtype=np.float64)
    wa, va = qa[..., :1], qa[..., 1:]
    wb, vb = qb[..., :1], qb[..., 1:]
    w = wa * wb - np.sum(va * vb, axis=-1, keepdims=True)
    v = wa * vb + wb * va + np.cross(va, vb)
    return np.concatenate([w, v], axis=-1)


def conjugate(q: np.ndarray) -> np.ndarray:
    """q* (..., 4): the inverse rotation of a unit quaternion."""
    q = np.asarray(q, dtype=np.float64)
    return np.concatenate([q[..., :1], -q[..., 1:]], axis=-1)


def log_map(q: np.ndarray) -> np.ndarray:
    """Unit quaternions (..., 4) -> rotation vectors (..., 3): axis times angle [rad], the
    angle in [0, π] (of the representative with w >= 0); 2 atan2(|v|, w) v / |v|, exact near 0
    (the series 2 v (1 + |v|²/6) there)."""
    q = np.asarray(q, dtype=np.float64)
    q = np.where(q[..., :1] < 0.0, -q, q)
    v = q[..., 1:]
    s = np.linalg.norm(v, axis=-1, keepdims=True)
    with np.errstate(divide="ignore", invalid="ignore"):
        f = np.where(s < 1e-8, 2.0 * (1.0 + s * s / 6.0), 2.0 * np.arctan2(s, q[..., :1]) / s)
    return f * v


def exp_map(e: np.ndarray) -> np.ndarray:
    """Rotation vectors (..., 3) [rad] -> unit quaternions (..., 4), w = cos(|e| / 2)."""
    e = np.asarray(e, dtype=np.float64)
    th = np.linalg.norm(e, axis=-1, keepdims=True)
    with np.errstate(divide="ignore", invalid="ignore"):
        f = np.where(th < 1e-8, 0.5 - th * th / 48.0, np.sin(0.5 * th) / th)
    return np.concatenate([np.cos(0.5 * th), f * e], axis=-1)
