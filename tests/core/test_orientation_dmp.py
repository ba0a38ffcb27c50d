"""The rotation coordinates of the orientation DMP (``core.dmp.orientation``) against scipy's
rotations: e = log(R G^T) and back, the unwrap across the 180° cut and its warning, sign
invariance, the mean goal, and derivatives by the positions' route."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.spatial.transform import Rotation

from gpdmp_cli.core.demos.demo import Demonstration
from gpdmp_cli.core.dmp.orientation import (
    coordinates,
    mean_quaternion,
    quaternions,
    rotation_demo,
)
from gpdmp_cli.errors import GpdmpWarning


def wxyz(r: Rotation) -> np.ndarray:
    q = r.as_quat()
    return np.concatenate([q[..., 3:], q[..., :3]], axis=-1)


def test_coordinates_are_the_world_frame_log_about_the_goal() -> None:
    rng = np.random.default_rng(0)
    G = Rotation.random(random_state=2)
    # a smooth turn within 150° of the goal: the principal logs are the coordinates
    steps = np.cumsum(0.05 * rng.standard_normal((50, 3)), axis=0)
    R = Rotation.from_rotvec(steps) * G
    assert np.degrees((R * G.inv()).magnitude()).max() < 150
    e = coordinates(wxyz(R), wxyz(G))
    assert_allclose(e, (R * G.inv()).as_rotvec(), atol=1e-12)
    back = quaternions(e, wxyz(G))
    assert np.degrees((Rotation.from_quat(np.c_[back[:, 1:], back[:, :1]]).inv() * R)
                      .magnitude()).max() < 1e-10  # fmt: skip
    # either sign of each quaternion: the same coordinates
    flip = np.where(rng.random(50) < 0.5, -1.0, 1.0)[:, None]
    assert_allclose(coordinates(flip * wxyz(R), -wxyz(G)), e, atol=1e-12)


def test_a_turn_through_the_cut_is_unwrapped_and_warned_about() -> None:
    """A turn about z from 0 to 200° about a goal at 200°: e runs from -200° to 0 without the
    jump of the principal log at 180°, and the demonstration is warned about."""
    t = np.linspace(0.0, 2.0, 201)
    angle = np.radians(200.0) * (t / 2.0)
    R = Rotation.from_rotvec(angle[:, None] * [0.0, 0.0, 1.0])
    q = wxyz(R)
    e = coordinates(q, q[-1])
    assert_allclose(e[:, 2], angle - angle[-1], atol=1e-9)
    d = Demonstration(t=t, x=np.zeros((201, 3)), xd=np.zeros((201, 3)),
                      xdd=np.zeros((201, 3)), mask=np.ones(201, bool), source="turn.csv",
                      quat=q, quat_recorded=q)  # fmt: skip
    with pytest.warns(GpdmpWarning, match="turns 200° away from its goal"):
        r = rotation_demo(d)
    assert_allclose(r.xd[:, 2], np.radians(100.0), rtol=1e-6)  # central differences: exact


def test_derivatives_follow_the_positions_route() -> None:
    """With the smoother's std on the positions, the rotation coordinates are smoothed too
    (and get their own std); their rate is the turn's rate (here 40°/s about a slanted axis)."""
    rng = np.random.default_rng(3)
    t = np.linspace(0.0, 3.0, 601)
    axis = np.array([1.0, 2.0, 2.0]) / 3.0
    e_true = np.radians(40.0) * (t - 3.0)[:, None] * axis
    R = Rotation.from_rotvec(e_true + np.radians(0.02) * rng.standard_normal((601, 3)))
    q = wxyz(R)
    std = np.ones((601, 3, 3))
    d = Demonstration(t=t, x=np.zeros((601, 3)), xd=np.zeros((601, 3)), xdd=np.zeros((601, 3)),
                      mask=np.ones(601, bool), quat=q, quat_recorded=q, deriv_std=std)  # fmt: skip
    r = rotation_demo(d)
    assert r.deriv_std is not None and r.deriv_std.shape == (601, 3, 3)
    inner = slice(50, -50)
    assert_allclose(r.xd[inner], np.radians(40.0) * axis[None].repeat(501, 0), atol=2e-3)


def test_mean_quaternion_ignores_signs() -> None:
    R = Rotation.from_rotvec([[0.0, 0.0, 0.1], [0.0, 0.0, 0.3]])
    q = wxyz(R)
    m = mean_quaternion([q[0], -q[1]])
    assert_allclose(abs(m @ wxyz(Rotation.from_rotvec([0.0, 0.0, 0.2]))), 1.0, atol=1e-4)
    assert m[0] >= 0 and math.isclose(float(np.linalg.norm(m)), 1.0)
