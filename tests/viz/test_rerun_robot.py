"""Tests of gpdmp_cli.viz.rerun.robot: the link frames against Pinocchio's forward kinematics,
the joint deadband against its promise, and the arms' tint read back from a saved .rrd."""

from __future__ import annotations

from collections import defaultdict
from typing import Any

import numpy as np
import pinocchio as pin
import pytest
import rerun as rr
from examples import examples
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose
from rerun.chunk import RrdReader

from gpdmp_cli.robot import ROBOT_NAMES, RobotModel, tool_positions
from gpdmp_cli.robot import load_robot as load_model
from gpdmp_cli.viz.rerun.robot import (
    GREY_SPREAD,
    deadband_rows,
    link_names,
    link_positions,
    load_robot,
)
from gpdmp_cli.viz.rerun.stream import PALETTE, SceneAgent, SceneArm, Signals, stream_replay

#: A base pose with every coordinate non-zero [m, rad], so that a wrong frame order shows.
BASE = (0.3, -0.2, 0.1, 0.1, -0.2, 0.7)


def _scene_arm(robot: RobotModel, q: np.ndarray) -> SceneArm:
    return SceneArm(robot.urdf_path, robot.T_world_base.homogeneous, robot.joint_names, q)


def _random_q(robot: RobotModel, n: int, rng: np.random.Generator) -> np.ndarray:
    """(n, nq) configurations drawn inside the joint limits [rad] (±π where unlimited)."""
    lower = np.maximum(robot.lower, -np.pi)
    upper = np.minimum(robot.upper, np.pi)
    return rng.uniform(lower, upper, size=(n, robot.nq))


@pytest.mark.parametrize("name", ROBOT_NAMES)
def test_link_positions_match_pinocchio_forward_kinematics(name: str) -> None:
    """Every link frame, at random configurations and a rotated, shifted base, where Pinocchio
    puts the body frame of the same name (its model has the base pose baked in)."""
    robot = load_model(name, BASE)
    q = _random_q(robot, 12, np.random.default_rng(7))
    viz = load_robot("left", _scene_arm(robot, q))
    rows = np.arange(q.shape[0])
    got = link_positions(viz, rows)
    names = link_names(viz)
    assert got.shape == (q.shape[0], len(names), 3)
    frames = [robot.model.getFrameId(n, pin.FrameType.BODY) for n in names]
    assert all(f < len(robot.model.frames) for f in frames), "a link has no Pinocchio frame"
    for k in rows:
        pin.forwardKinematics(robot.model, robot.data, q[k])
        pin.updateFramePlacements(robot.model, robot.data)
        want = np.array([robot.data.oMf[f].translation for f in frames])
        # both are float64 products of a dozen rigid transforms: 1e-12 m is rounding only
        assert_allclose(got[k], want, rtol=0, atol=1e-12, err_msg=f"{name}, sample {k}")


def test_link_positions_end_at_the_flange() -> None:
    """The last link of the KUKA chain is its flange: Pinocchio's tool point with no offset."""
    robot = load_model("kuka_lwr4", BASE)
    q = _random_q(robot, 5, np.random.default_rng(3))
    viz = load_robot("left", _scene_arm(robot, q))
    flange = link_names(viz).index(robot.ee_frame)
    assert_allclose(
        link_positions(viz, np.arange(5))[:, flange], tool_positions(robot, q), atol=1e-12
    )


def _hold(q: np.ndarray, kept: np.ndarray) -> np.ndarray:
    """q as a viewer shows it from the kept samples: each held until the next one."""
    last = np.searchsorted(kept, np.arange(q.shape[0]), side="right") - 1
    return q[kept[last]]


@settings(max_examples=examples(200), deadline=None)
@given(
    steps=st.lists(
        st.one_of(st.just(0.0), st.floats(-1e-3, 1e-3, allow_nan=False)), min_size=1, max_size=300
    ),
    tol=st.floats(1e-6, 1e-3),
)
def test_deadband_rows_hold_within_tolerance(steps: list[float], tol: float) -> None:
    q = np.cumsum(steps)
    kept = deadband_rows(q, tol)
    assert kept[0] == 0 and kept[-1] == q.shape[0] - 1
    assert np.all(np.diff(kept) > 0)
    assert np.all(np.abs(_hold(q, kept) - q) <= tol)
    # and it thins: every kept sample but the last moved by more than tol from the one before
    if kept.size > 2:
        assert np.all(np.abs(np.diff(q[kept[:-1]])) > tol)


def test_deadband_rows_keep_every_move_with_zero_tolerance() -> None:
    """The control: with tol = 0 holding is exact, so every sample that changes is kept."""
    q = np.array([0.0, 0.0, 1.0, 1.0, 1.0, 2.0, 2.0])
    assert deadband_rows(q, 0.0).tolist() == [0, 2, 5, 6]
    assert deadband_rows(q, 1.5).tolist() == [0, 5, 6]
    assert deadband_rows(np.array([3.0]), 1e-5).tolist() == [0]


@pytest.fixture(scope="module")
def kuka_pair(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """Two KUKA LWR 4+ facing each other (Exp 2's bases), 0.2 s at 1 kHz, saved as .rrd; the
    final static value of every column of every entity, by entity path."""
    T = 201
    t = np.arange(T) / 1000.0
    agents = []
    for name, base in (("left", (-0.75, 0, 0, 0, 0, 0)), ("right", (0.75, 0, 0, 0, 0, np.pi))):
        robot = load_model("kuka_lwr4", base)
        q = robot.q_neutral + 0.1 * np.sin(2.0 * np.pi * t)[:, None]
        agents.append(SceneAgent(name, tool_positions(robot, q), arm=_scene_arm(robot, q)))
    zeros = np.zeros((T, 2))
    signals = Signals(
        t=t, sigma=zeros, kappa=zeros, eta=zeros, phase=zeros,
        leader=np.zeros(T, dtype=np.int64), formation_error=np.zeros((T, 1)),
        links=np.array([[0, 1]]), distance=np.array([1.5]),
    )  # fmt: skip
    path = tmp_path_factory.mktemp("kuka") / "pair.rrd"
    stream_replay(agents, signals, mode="save", path=path)
    latest: dict[str, dict[str, tuple[bytes, Any]]] = defaultdict(dict)
    for chunk in RrdReader(path).stream().to_chunks():
        if not chunk.is_static:
            continue
        rb = chunk.to_record_batch()
        row_id = max(rb["rerun.controls.RowId"].to_pylist())
        for column in rb.schema.names:
            seen = latest[chunk.entity_path].get(column)
            if ":" in column and (seen is None or row_id > seen[0]):
                latest[chunk.entity_path][column] = (row_id, rb[column].to_pylist()[-1])
    final = {e: {c: v for c, (_, v) in cols.items()} for e, cols in latest.items()}
    return {"path": path, "final": final}


def _rgb(packed: int) -> tuple[int, int, int]:
    """(r, g, b) of a rerun colour packed as 0xRRGGBBAA."""
    return (packed >> 24) & 0xFF, (packed >> 16) & 0xFF, (packed >> 8) & 0xFF


def _arm_colours(final: dict[str, dict[str, Any]], agent: str) -> list[tuple[int, int, int]]:
    """The colours the viewer draws the primitives of an agent's URDF in (last static write)."""
    out = []
    for entity, cols in final.items():
        if entity.startswith(f"/{agent}/kuka_lwr4/visual_geometries/"):
            for column, value in cols.items():
                if column.endswith(":colors"):
                    out += [_rgb(c) for c in value]
    return out


def test_each_arm_is_tinted_in_its_agents_colour(kuka_pair: dict[str, Any]) -> None:
    final = kuka_pair["final"]
    colours = {agent: _arm_colours(final, agent) for agent in ("left", "right")}
    for agent, rgbs in colours.items():
        assert len(rgbs) == 15, agent  # 8 link cylinders and 7 joint spheres of the LWR 4+
        grey = [c for c in rgbs if max(c) - min(c) < GREY_SPREAD]
        assert grey == [(64, 64, 64)] * 7, agent  # the joints keep the URDF's dark grey
    left = {c for c in colours["left"] if max(c) - min(c) >= GREY_SPREAD}
    right = {c for c in colours["right"] if max(c) - min(c) >= GREY_SPREAD}
    assert left == {tuple(PALETTE[0])} and right == {tuple(PALETTE[1])}
    # blue-ish and orange; the URDF's own orange is (255, 107, 10), so the tint is not a no-op
    ((r, g, b),) = left
    assert b > g > r
    ((r, g, b),) = right
    assert r > g > b and (r, g, b) != (255, 107, 10)


def test_tinted_primitives_are_drawn_solid(kuka_pair: dict[str, Any]) -> None:
    final = kuka_pair["final"]
    modes = {
        v[0]
        for e, cols in final.items()
        if "/kuka_lwr4/visual_geometries/" in e
        for c, v in cols.items()
        if c.endswith(":fill_mode")
    }
    assert modes == {rr.components.FillMode.Solid.value}, modes


def test_the_collision_geometry_is_not_drawn(kuka_pair: dict[str, Any]) -> None:
    """The KUKA URDFs carry the check's capsules as <collision> elements; rerun's loader would
    draw them over the visual geometry (grey, hiding the agent's colour): they are left out,
    the visual geometry and its static transforms kept."""
    entities = set(kuka_pair["final"])
    assert not [e for e in entities if "/collision_geometries/" in e]
    visual = [e for e in entities if e.startswith("/left/kuka_lwr4/visual_geometries/")]
    assert len(visual) == 15
    assert "/left/tf_static" in entities or any(e.startswith("/left/tf_static") for e in entities)


def _columns(cols: Any) -> dict[str, list[Any]]:
    """{component: one value per row} of a ComponentColumnList."""
    return {str(c.component_descriptor()): [v[0] for v in c.as_arrow_array().to_pylist()]
            for c in cols}  # fmt: skip


def _assert_same_transforms(ours: Any, rerun_cols: Any, what: str) -> None:
    """Our Transform3D columns against rerun's: the same frames; translations and quaternions
    (up to sign: q and -q are one rotation) to rerun's float32 rounding."""
    a, b = _columns(ours), _columns(rerun_cols)
    assert sorted(a) == sorted(b), what
    for name in ("Transform3D:parent_frame", "Transform3D:child_frame"):
        assert a[name] == b[name], what
    assert_allclose(a["Transform3D:translation"], b["Transform3D:translation"], rtol=0,
                    atol=1e-6, err_msg=what)  # fmt: skip
    qa, qb = np.array(a["Transform3D:quaternion"]), np.array(b["Transform3D:quaternion"])
    sign = np.where(np.sum(qa * qb, axis=1) < 0, -1.0, 1.0)[:, None]
    assert_allclose(qa * sign, qb, rtol=0, atol=1e-6, err_msg=what)


@pytest.mark.parametrize("name", ROBOT_NAMES)
def test_joint_transforms_are_rerun_urdf_joints_own(name: str) -> None:
    """The joint stream's transforms (computed here, vectorised) against rerun's
    ``UrdfJoint.compute_transform_columns``, unclamped, at values inside and beyond the
    limits, on every movable joint of the bundled robots."""
    from gpdmp_cli.viz.rerun.robot import joint_transforms

    robot = load_model(name, BASE)
    viz = load_robot("left", _scene_arm(robot, _random_q(robot, 3, np.random.default_rng(1))))
    q = np.random.default_rng(2).uniform(-4.0, 4.0, 40)
    for joint in viz.joints:
        t, quat = joint_transforms(joint, q)
        ours = rr.Transform3D.columns(
            translation=t, quaternion=quat,
            parent_frame=[viz.frame_prefix + joint.parent_link] * 40,
            child_frame=[viz.frame_prefix + joint.child_link] * 40,
        )  # fmt: skip
        _assert_same_transforms(ours, joint.compute_transform_columns(q.tolist(), clamp=False),
                                f"{name} {joint.name}")  # fmt: skip


def test_joint_transforms_of_a_prismatic_and_a_fixed_joint_with_turned_origins(tmp_path) -> None:
    urdf = tmp_path / "slide.urdf"
    urdf.write_text("""<?xml version="1.0"?>
<robot name="slide">
  <link name="base"/><link name="carriage"/><link name="tool"/>
  <joint name="slide" type="prismatic">
    <parent link="base"/><child link="carriage"/>
    <origin xyz="0.1 -0.2 0.3" rpy="0.3 -0.5 1.1"/><axis xyz="1 2 -0.5"/>
    <limit lower="-0.5" upper="0.5" effort="1" velocity="1"/>
  </joint>
  <joint name="mount" type="fixed">
    <parent link="carriage"/><child link="tool"/><origin xyz="0 0 0.05" rpy="0.2 0 -0.4"/>
  </joint>
</robot>
""")
    from gpdmp_cli.viz.rerun.robot import joint_transforms

    tree = rr.urdf.UrdfTree.from_file_path(urdf, "a", frame_prefix="a/")
    q = np.linspace(-0.9, 0.9, 7)  # beyond the limits too: unclamped
    for joint in tree.joints():
        values = q if joint.joint_type == "prismatic" else np.zeros(7)
        t, quat = joint_transforms(joint, values)
        ours = rr.Transform3D.columns(translation=t, quaternion=quat,
                                      parent_frame=["a/" + joint.parent_link] * 7,
                                      child_frame=["a/" + joint.child_link] * 7)  # fmt: skip
        ref = joint.compute_transform_columns(
            values.tolist() if joint.num_values else np.zeros((7, 0)), clamp=False
        )
        _assert_same_transforms(ours, ref, joint.name)
