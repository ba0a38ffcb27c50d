"""Unit quaternions (``core.demos.quaternion``) against Pinocchio's ``pin.Quaternion`` and
``pin.SE3`` as the independent reference: matrix <-> quaternion, the (w, x, y, z) order, the
sign continuity and the invariance of every result under q -> -q."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from gpdmp_cli.core.demos.quaternion import (
    MIN_NORM,
    matrix_from_quat,
    normalised,
    quat_from_matrix,
    rotation_angle,
    sign_continuous,
)
from gpdmp_cli.errors import RecordingError

#: A rotation matrix has entries <= 1 computed in a few flops each: some ulps (2.2e-16).
ULPS = 1e-14


def _pin_wxyz(R: np.ndarray) -> np.ndarray:
    """Pinocchio's quaternion of R, reordered from its (x, y, z, w) coeffs() to (w, x, y, z)."""
    c = pin.Quaternion(R).coeffs()
    return np.array([c[3], c[0], c[1], c[2]])


def _rotations(rng: np.random.Generator, n: int) -> np.ndarray:
    """n random rotations from pin.SE3.Random, plus the hard cases of the trace formula: the
    identity and 180° turns about x, y, z and a diagonal (w = 0)."""
    pin.seed(int(rng.integers(1 << 30)))
    Rs = [pin.SE3.Random().rotation for _ in range(n)]
    Rs.append(np.eye(3))
    for axis in (np.eye(3)[0], np.eye(3)[1], np.eye(3)[2], np.ones(3) / np.sqrt(3)):
        Rs.append(pin.AngleAxis(np.pi, axis).matrix())
    Rs.append(pin.AngleAxis(np.pi - 1e-9, np.eye(3)[1]).matrix())
    return np.array(Rs)


def test_matrix_to_quaternion_matches_pinocchio() -> None:
    Rs = _rotations(np.random.default_rng(0), 500)
    q = quat_from_matrix(Rs)
    ref = np.array([_pin_wxyz(R) for R in Rs])
    # one rotation, two quaternions: compare up to sign (ours has w >= 0)
    sign = np.where(np.sum(q * ref, axis=1) < 0, -1.0, 1.0)
    assert_allclose(q, ref * sign[:, None], rtol=0, atol=ULPS)
    assert np.all(q[:, 0] >= 0)
    assert_allclose(np.linalg.norm(q, axis=1), 1.0, rtol=0, atol=ULPS)


def test_quaternion_to_matrix_matches_pinocchio() -> None:
    rng = np.random.default_rng(1)
    q = normalised(rng.normal(size=(300, 4)))
    ref = np.array([pin.Quaternion(*qk).toRotationMatrix() for qk in q])  # ctor (w, x, y, z)
    assert_allclose(matrix_from_quat(q), ref, rtol=0, atol=ULPS)
    # either sign, one matrix; and the round trip gives q back up to its sign
    assert_allclose(matrix_from_quat(-q), ref, rtol=0, atol=ULPS)
    back = quat_from_matrix(matrix_from_quat(q))
    assert_allclose(np.abs(np.sum(back * q, axis=1)), 1.0, rtol=0, atol=ULPS)


def test_sign_continuous_undoes_random_flips() -> None:
    """A smooth rotation series, each sample's sign flipped at random: the sign-continuous
    series is the original (whose first sample kept its sign) or its negative."""
    rng = np.random.default_rng(2)
    t = np.linspace(0, 4, 400)
    axis = np.array([1.0, 2.0, 2.0]) / 3.0
    smooth = np.array([_pin_wxyz(pin.AngleAxis(a, axis).matrix()) for a in 2.5 * np.sin(t)])
    smooth = sign_continuous(smooth)  # Pinocchio's own series may jump at w = 0
    flips = rng.choice([-1.0, 1.0], size=t.size)
    got = sign_continuous(smooth * flips[:, None])
    assert_allclose(got, smooth * flips[0], rtol=0, atol=0)
    assert np.all(np.sum(got[1:] * got[:-1], axis=1) >= 0)
    assert_array_equal(sign_continuous(got), got)  # idempotent


def test_sign_continuous_across_a_full_turn() -> None:
    """A turn by 2π: the continuous series ends at -q_0 (the double cover), not back at q_0."""
    angles = np.linspace(0, 2 * np.pi, 200)
    q = quat_from_matrix(np.array([pin.AngleAxis(a, np.eye(3)[2]).matrix() for a in angles]))
    got = sign_continuous(q)
    assert np.all(np.sum(got[1:] * got[:-1], axis=1) > 0)
    assert_allclose(got[-1], -got[0], rtol=0, atol=ULPS)


def test_rotation_angle_is_pinocchios_and_sign_invariant() -> None:
    rng = np.random.default_rng(3)
    Ra, Rb = _rotations(rng, 100), _rotations(rng, 100)
    qa, qb = quat_from_matrix(Ra), quat_from_matrix(Rb)
    ref = np.array([np.linalg.norm(pin.log3(a.T @ b)) for a, b in zip(Ra, Rb, strict=True)])
    # log3 near π loses digits (its sine is small): 1e-6 rad covers the 180° cases
    for sa in (1.0, -1.0):
        for sb in (1.0, -1.0):
            assert_allclose(rotation_angle(sa * qa, sb * qb), ref, rtol=0, atol=1e-6)


@pytest.mark.parametrize(
    "bad", [np.zeros(4), np.full(4, MIN_NORM / 4), np.array([np.nan, 1.0, 0.0, 0.0])]
)
def test_normalised_refuses_zero_and_nan(bad: np.ndarray) -> None:
    q = np.tile([0.5, 0.5, 0.5, 0.5], (5, 1))
    q[3] = bad
    with pytest.raises(RecordingError, match=r"^log: sample 4: the quaternion has norm"):
        normalised(q, "log")
