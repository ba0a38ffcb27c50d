"""Tests of gpdmp_cli.viz.rerun.blueprint: the fitted camera (checked by projecting the points
through a pinhole built here from the eye and target, not by the fitting formula), the y ranges,
the scene's box."""

from __future__ import annotations

import numpy as np
import pytest
from examples import examples
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from numpy.testing import assert_allclose

from gpdmp_cli.viz.rerun.blueprint import (
    BOX_MARGIN,
    CAMERA_AZIMUTH_DEG,
    CAMERA_ELEVATION_DEG,
    FILL,
    PANEL_ASPECT,
    VIEWER_FOV_Y_DEG,
    Camera,
    fit_camera,
    scene_box,
    value_range,
)

TAN_UP = np.tan(np.radians(VIEWER_FOV_Y_DEG) / 2.0)


def screen(camera: Camera, points: np.ndarray, grow: float = 0.0) -> np.ndarray:
    """(K, 4) where each point (K, 3), grown by ``grow`` on the screen's axes, reaches on the
    panel: its right, left, top and bottom edges as fractions of the half-width and half-height
    from the centre (1: the panel's edge), through a pinhole at the eye looking at the target
    (z up, VIEWER_FOV_Y_DEG high, PANEL_ASPECT wide)."""
    eye, target = np.array(camera.position), np.array(camera.look_target)
    forward = (target - eye) / np.linalg.norm(target - eye)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    ray = points - eye
    depth = ray @ forward
    x, y = ray @ right, ray @ up
    wx, wy = depth * TAN_UP * PANEL_ASPECT, depth * TAN_UP
    return np.c_[(x + grow) / wx, (x - grow) / wx, (y + grow) / wy, (y - grow) / wy]


def _corners(lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    return np.array([[x, y, z] for x in (lower[0], upper[0]) for y in (lower[1], upper[1])
                     for z in (lower[2], upper[2])])  # fmt: skip


def _check_framed(camera: Camera, points: np.ndarray) -> np.ndarray:
    """Every point with its margin within FILL of the panel, the binding ones at FILL on both
    sides of the binding axis (the eye looks at the scene's centre on the panel and is as close
    as that allows); returns the points' extent (right, left, top, bottom) without margin."""
    lo, hi = points.min(axis=0), points.max(axis=0)
    margin = BOX_MARGIN * max(float(np.linalg.norm(hi - lo)), 1e-3)
    edges = screen(camera, points, margin)
    eye, target = np.array(camera.position), np.array(camera.look_target)
    assert np.all((points - eye) @ (target - eye) > 0)  # every point in front of the eye
    reach = np.array([edges[:, 0].max(), -edges[:, 1].min(), edges[:, 2].max(),
                      -edges[:, 3].min()])  # fmt: skip
    # float64 geometry: 1e-9 of the panel
    assert np.all(reach <= FILL + 1e-9), reach
    binding = 0 if max(reach[:2]) >= max(reach[2:]) else 2
    assert_allclose(reach[binding : binding + 2], FILL, rtol=0, atol=1e-9)
    return reach


def test_the_camera_frames_two_arms_to_fill_the_panel() -> None:
    """Two arms' worth of box (1.2 m apart, 1 m tall), given by its corners: they reach FILL of
    the panel's width on both sides, and more than half of its height."""
    lower, upper = np.array([-1.2, -0.4, -0.05]), np.array([1.2, 0.5, 1.0])
    corners = _corners(lower, upper)
    camera = fit_camera(corners)
    reach = _check_framed(camera, corners)
    assert min(reach[2:]) > 0.5, reach  # the target: at least half of the panel
    # the look target is the box's centre moved across the line of sight only (to centre the
    # projection): it lies on the line from the eye through a point of the box's centre line
    eye, target = np.array(camera.position), np.array(camera.look_target)
    centre = (lower + upper) / 2
    d = (eye - target) / np.linalg.norm(eye - target)
    assert abs((target - centre) @ d) < 1e-12 * np.linalg.norm(eye - target)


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
def test_every_point_and_its_margin_is_inside_the_panel_as_close_as_allowed(
    points: np.ndarray,
) -> None:
    camera = fit_camera(points)
    eye = np.array(camera.position)
    lo, hi = points.min(axis=0), points.max(axis=0)
    margin = BOX_MARGIN * max(float(np.linalg.norm(hi - lo)), 1e-3)
    assert np.all(np.linalg.norm(points - eye, axis=1) > margin)  # the eye is outside the scene
    _check_framed(camera, points)


def test_nan_points_are_ignored_and_no_points_give_a_default() -> None:
    points = np.array([[0.0, 0.0, 0.0], [1.0, 2.0, 3.0], [np.nan, 0.0, 0.0]])
    assert fit_camera(points) == fit_camera(points[:2])
    empty = fit_camera(np.full((2, 3), np.nan))  # frames the cube [-1, 1]^3
    assert empty == fit_camera(_corners(-np.ones(3), np.ones(3)))
    _check_framed(empty, _corners(-np.ones(3), np.ones(3)))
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
