"""Tests of gpdmp_cli.viz.rerun_blueprint: the fitted camera (checked by the angles a point is
seen under from the eye, not by the fitting formula), the y ranges, the scene's box."""

from __future__ import annotations

import numpy as np
import pytest
from examples import examples
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from numpy.testing import assert_allclose

from gpdmp_cli.viz.rerun_blueprint import (
    BOX_MARGIN,
    CAMERA_AZIMUTH_DEG,
    CAMERA_ELEVATION_DEG,
    CAMERA_FOV_DEG,
    Camera,
    fit_camera,
    scene_box,
    value_range,
)

HALF_FOV = np.radians(CAMERA_FOV_DEG) / 2.0


def _angles(camera: Camera, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The angle [rad] between the line of sight and the ray to each point (K, 3) from the eye,
    and the distance [position unit] from the eye to each point."""
    eye, target = np.array(camera.position), np.array(camera.look_target)
    axis = (target - eye) / np.linalg.norm(target - eye)
    ray = points - eye
    across = np.linalg.norm(np.cross(ray, axis), axis=1)
    return np.arctan2(across, ray @ axis), np.linalg.norm(ray, axis=1)  # atan2: exact near 0


def _corners(lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    return np.array([[x, y, z] for x in (lower[0], upper[0]) for y in (lower[1], upper[1])
                     for z in (lower[2], upper[2])])  # fmt: skip


def test_every_corner_of_a_box_is_inside_the_view_cone() -> None:
    """Two arms' worth of box, given by its corners: each corner is seen under at most half
    the field of view (15 deg) from the eye, the farthest one at exactly that angle minus its
    margin ball."""
    lower, upper = np.array([-1.2, -0.4, -0.05]), np.array([1.2, 0.5, 1.0])
    corners = _corners(lower, upper)
    camera = fit_camera(corners)
    angle, dist = _angles(camera, corners)
    assert np.all(angle <= HALF_FOV)
    margin = BOX_MARGIN * np.linalg.norm(upper - lower)
    # float64 trigonometry: 1e-9 rad
    assert_allclose(np.max(angle + np.arcsin(margin / dist)), HALF_FOV, rtol=0, atol=1e-9)
    assert_allclose(camera.look_target, (lower + upper) / 2, rtol=0, atol=1e-12)


def test_the_eye_is_in_front_above_and_to_the_side() -> None:
    camera = fit_camera(_corners(np.zeros(3), np.ones(3)))
    v = np.array(camera.position) - np.array(camera.look_target)
    azimuth = np.degrees(np.arctan2(v[0], -v[1]))
    elevation = np.degrees(np.arcsin(v[2] / np.linalg.norm(v)))
    assert_allclose([azimuth, elevation], [CAMERA_AZIMUTH_DEG, CAMERA_ELEVATION_DEG], atol=1e-9)


POINTS = arrays(
    np.float64,
    st.tuples(st.integers(1, 40), st.just(3)),
    elements=st.floats(-5.0, 5.0, allow_nan=False, allow_infinity=False),
)


@settings(max_examples=examples(300), deadline=None)
@given(points=POINTS)
def test_every_point_and_its_margin_ball_is_inside_the_view_cone(points: np.ndarray) -> None:
    camera = fit_camera(points)
    lo, hi = points.min(axis=0), points.max(axis=0)
    margin = BOX_MARGIN * max(float(np.linalg.norm(hi - lo)), 1e-3)
    angle, dist = _angles(camera, points)
    assert np.all(dist > margin)  # the eye is outside every ball
    seen = angle + np.arcsin(margin / dist)  # the angle under which each ball's far edge is
    assert np.all(seen <= HALF_FOV + 1e-9)
    # as close as that allows: the worst ball touches the cone (else it is needlessly far)
    assert_allclose(seen.max(), HALF_FOV, rtol=0, atol=1e-9)


def test_nan_points_are_ignored_and_no_points_give_a_default() -> None:
    points = np.array([[0.0, 0.0, 0.0], [1.0, 2.0, 3.0], [np.nan, 0.0, 0.0]])
    assert fit_camera(points) == fit_camera(points[:2])
    empty = fit_camera(np.full((2, 3), np.nan))
    assert_allclose(empty.look_target, [0.0, 0.0, 0.0])
    lower, upper = scene_box(np.full((2, 3), np.nan))
    assert lower.tolist() == [-1.0] * 3 and upper.tolist() == [1.0] * 3


def test_scene_box_is_grown_by_the_margin() -> None:
    lower, upper = scene_box(np.array([[0.0, 0.0, 0.0], [3.0, 4.0, 0.0], [np.nan, 9.0, 9.0]]))
    pad = BOX_MARGIN * 5.0  # of the diagonal |(3, 4, 0)| = 5
    assert_allclose(lower, [-pad, -pad, -pad])
    assert_allclose(upper, [3.0 + pad, 4.0 + pad, pad])


@pytest.mark.parametrize(
    ("values", "floor", "expected"),
    [
        (np.full(7, 5e-4), None, (4.5e-4, 5.5e-4)),  # constant: ±10 % of its value
        (np.full(7, -2.0), None, (-2.2, -1.8)),
        (np.zeros(7), None, (-0.5, 0.5)),  # constant 0: ±0.5
        (np.array([1.0, 3.0, np.nan]), None, (0.9, 3.1)),  # padded by 5 % of the span
        (np.array([1.0, 3.0]), 0.0, (-0.15, 3.15)),  # the floor is included
        (np.array([-3.0, -1.0]), 0.0, (-3.15, 0.15)),
        (np.full(3, 2.0), 2.0, (1.8, 2.2)),  # a floor equal to a constant: still padded
    ],
)
def test_value_range(values: np.ndarray, floor: float | None, expected: tuple) -> None:
    got = value_range(values, floor=floor)
    assert got is not None
    assert_allclose(got, expected, rtol=1e-12, atol=1e-15)
    lo, hi = got
    finite = values[np.isfinite(values)]
    assert lo < finite.min() and hi > finite.max()  # a line is never on the frame's edge


def test_value_range_of_no_finite_value_is_none() -> None:
    assert value_range(np.array([np.nan, np.inf])) is None
    assert value_range(np.zeros(0)) is None
