"""Rotation matrices of the simulated poses: axis-angle (Rodrigues) and the angle between two.

Rodrigues' formula, for a unit axis n (3,) and its cross-product matrix K = [n]_x::

    R(n, theta) = I + sin(theta) K + (1 - cos(theta)) K^2

and for a rotation vector r (3,) (axis r / |r|, angle |r|) the same with n = r / |r|. The
angle between R_a and R_b is that of R_a^T R_b, taken by atan2 of the sine (half the norm of
the skew part) and the cosine ((trace - 1) / 2), exact near 0 where arccos of the cosine alone
loses half the digits.

Pure numpy; arrays in, arrays out.
"""

from __future__ import annotations

import numpy as np


def _skew(n: np.ndarray) -> np.ndarray:
    """[n]_x (..., 3, 3) of vectors n (..., 3)."""
    K = np.zeros((*n.shape[:-1], 3, 3))
    K[..., 0, 1], K[..., 0, 2], K[..., 1, 2] = -n[..., 2], n[..., 1], -n[..., 0]
    K[..., 1, 0], K[..., 2, 0], K[..., 2, 1] = n[..., 2], -n[..., 1], n[..., 0]
    return K


def axis_rotations(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """R(n, theta) (T, 3, 3) about the axis (3,) (normalised here) by the angles (T,) [rad]."""
    n = np.asarray(axis, dtype=np.float64)
    n = n / np.linalg.norm(n)
    theta = np.asarray(angle, dtype=np.float64).reshape(-1)
    K = _skew(n)
    s, c = np.sin(theta)[:, None, None], np.cos(theta)[:, None, None]
    out: np.ndarray = np.eye(3) + s * K + (1.0 - c) * (K @ K)
    return out


def rotvec_rotations(r: np.ndarray) -> np.ndarray:
    """R (T, 3, 3) of rotation vectors r (T, 3) [rad] (axis r / |r|, angle |r|; I for 0)."""
    r = np.asarray(r, dtype=np.float64)
    theta = np.linalg.norm(r, axis=1)
    n = r / np.where(theta > 0, theta, 1.0)[:, None]
    K = _skew(n)
    s, c = np.sin(theta)[:, None, None], np.cos(theta)[:, None, None]
    out: np.ndarray = np.eye(3) + s * K + (1.0 - c) * (K @ K)
    return out


def rotation_angles(Ra: np.ndarray, Rb: np.ndarray) -> np.ndarray:
    """The angles (T,) [rad], in [0, pi], of R_a^T R_b for rotations Ra, Rb (T, 3, 3)."""
    M = np.einsum("kji,kjl->kil", Ra, Rb)
    sin = 0.5 * np.linalg.norm(
        np.stack([M[:, 2, 1] - M[:, 1, 2], M[:, 0, 2] - M[:, 2, 0], M[:, 1, 0] - M[:, 0, 1]], 1),
        axis=1,
    )
    out: np.ndarray = np.arctan2(sin, 0.5 * (np.trace(M, axis1=1, axis2=2) - 1.0))
    return out
