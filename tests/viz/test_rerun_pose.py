"""Tests of the orientation in the Rerun scene (gpdmp_cli.viz.rerun.pose, the pose signals of
viz.rerun.signals and the orientation row of viz.rerun.blueprint): an oriented replay saved as
.rrd and read back has a tool frame per agent, a box for its pose link and the orientation
signals; the same replay without orientation has none of them (its bar and plots as before).

The scene: two Cartesian agents "a" and "b" carry a rigid 0.3 m object for 2 s at 1 kHz
(scene at 50 Hz) while it turns 60 deg about z and tilts by up to 20 deg about its own y; b
holds it at a + R_a (0.3, 0, 0) with R_b = R_a R_z(180 deg). The rotations are built and
checked with scipy (quaternions (x, y, z, w)), independently of gpdmp's quaternion helpers.
"""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from numpy.testing import assert_allclose
from rerun.chunk import RrdReader
from scipy.spatial.transform import Rotation, Slerp

from gpdmp_cli.core.demos.demo import Demonstration
from gpdmp_cli.errors import ReplayError
from gpdmp_cli.viz.rerun.blueprint import TITLES
from gpdmp_cli.viz.rerun.pose import AXIS_FRACTION, BOX_THICKNESS, BOX_WIDTH, object_box
from gpdmp_cli.viz.rerun.replay_scene import demo_angle_deg
from gpdmp_cli.viz.rerun.stream import (
    PoseSignals,
    SceneAgent,
    Signals,
    display_stride,
    every,
    stream_replay,
)

RATE, DISPLAY, DURATION = 1000.0, 50.0, 2.0  # [Hz], [Hz], [s]
LENGTH = 0.3  # [m] between the two tool points
ORIENTATION_ENTITIES = {
    "/a/tool_frame",
    "/b/tool_frame",
    "/signals/orientation_error/a",
    "/signals/orientation_error/b",
    "/signals/relative_position_error/a-b",
    "/signals/relative_rotation_error/a-b",
}


def _rotations(t: np.ndarray) -> Rotation:
    s = t / DURATION
    mj = 10 * s**3 - 15 * s**4 + 6 * s**5
    turn = Rotation.from_rotvec(np.radians(60.0) * mj[:, None] * [0.0, 0.0, 1.0])
    tilt = Rotation.from_rotvec(np.radians(20.0) * np.sin(np.pi * mj)[:, None] * [0.0, 1.0, 0.0])
    return turn * tilt


def _wxyz(R: Rotation) -> np.ndarray:
    xyzw = R.as_quat()
    return np.column_stack([xyzw[:, 3], xyzw[:, :3]])


def _scene(oriented: bool) -> tuple[list[SceneAgent], Signals]:
    T = int(DURATION * RATE) + 1
    t = np.arange(T) / RATE
    Ra = _rotations(t)
    xa = np.stack([0.4 * t / DURATION, 0.1 * np.sin(t), 0.5 + 0.05 * t], axis=1)
    xb = xa + Ra.apply([LENGTH, 0.0, 0.0])
    Rb = Ra * Rotation.from_euler("z", np.pi)
    mask = (t > 0.3) & (t < 1.7)
    agents = [
        SceneAgent("a", xa, ((xa, mask),), quat=_wxyz(Ra) if oriented else None),
        SceneAgent("b", xb, ((xb, mask),), quat=_wxyz(Rb) if oriented else None),
    ]
    error = 1e-3 * np.abs(np.sin(3 * t))[:, None]  # [m]
    pose = None
    if oriented:
        pose = PoseSignals(
            orientation_error=0.01 * np.abs(np.sin(t))[:, None].repeat(2, axis=1),
            pose_link=np.array([True]),
            relative_position_error=1e3 * error,  # [mm]
            relative_rotation_error=0.5 * np.abs(np.cos(t))[:, None],
        )
    signals = Signals(
        t=t, sigma=np.full((T, 2), 0.5), kappa=np.ones((T, 2)), eta=np.full((T, 2), 5e-4),
        phase=np.exp(-t)[:, None].repeat(2, axis=1), leader=np.zeros(T, dtype=np.int64),
        formation_error=error, links=np.array([[0, 1]]), distance=np.array([LENGTH]),
        pose=pose, length_unit="mm",  # positions in metres: lengths plotted in mm
    )  # fmt: skip
    return agents, signals


Chunks = dict[str, list[tuple[bool, Any]]]


def _save(tmp_path: Path, oriented: bool) -> tuple[Path, Chunks]:
    agents, signals = _scene(oriented)
    path = tmp_path / f"{'pose' if oriented else 'plain'}.rrd"
    stream_replay(agents, signals, mode="save", path=path, display_rate=DISPLAY)
    chunks: Chunks = defaultdict(list)
    for chunk in RrdReader(path).stream().to_chunks():
        chunks[chunk.entity_path].append((chunk.is_static, chunk.to_record_batch()))
    return path, chunks


def _column(chunks: Chunks, entity: str, name: str, static: bool | None = None) -> list[Any]:
    return [
        v
        for is_static, rb in chunks[entity]
        if name in rb.schema.names and (static is None or is_static == static)
        for v in rb[name].to_pylist()
    ]


def _titles(path: Path) -> set[str]:
    reader = RrdReader(path)
    (blueprint,) = reader.blueprints()
    names = set()
    for chunk in reader.stream(store=blueprint).to_chunks():
        rb = chunk.to_record_batch()
        if "ViewBlueprint:display_name" in rb.schema.names:
            names |= {n[0] for n in rb["ViewBlueprint:display_name"].to_pylist() if n}
    return names


@pytest.fixture(scope="module")
def saved(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    d = tmp_path_factory.mktemp("pose-rrd")
    pose_path, pose_chunks = _save(d, oriented=True)
    plain_path, plain_chunks = _save(d, oriented=False)
    return {"pose": (pose_path, pose_chunks), "plain": (plain_path, plain_chunks)}


def _diagonal(chunks: Chunks) -> float:
    """The scene's diagonal D from the stored tool frame (its axes are AXIS_FRACTION D)."""
    vectors = np.array(_column(chunks, "/a/tool_frame", "Arrows3D:vectors")[0])
    return float(np.linalg.norm(vectors[0])) / AXIS_FRACTION


def test_an_oriented_replay_has_tool_frames_a_box_and_the_orientation_signals(
    saved: dict[str, Any],
) -> None:
    path, chunks = saved["pose"]
    assert ORIENTATION_ENTITIES <= set(chunks), sorted(ORIENTATION_ENTITIES - set(chunks))
    assert "/signals/ik_orientation_error/a" not in chunks  # no arm, no IK angle
    assert _column(chunks, "/object/a-b", "Boxes3D:centers")  # a box ...
    assert not _column(chunks, "/object/a-b", "LineStrips3D:strips")  # ... instead of the bar
    unit = TITLES["relative_position_error"].format(unit="mm")
    assert {TITLES["orientation_error"], unit, TITLES["relative_rotation_error"]} <= _titles(path)


def test_lengths_of_a_team_in_metres_are_plotted_in_mm(saved: dict[str, Any]) -> None:
    """The scene's positions are in metres (length_unit "mm"): the formation error is logged
    and titled in mm, as the pose links' relative position error is."""
    path, chunks = saved["pose"]
    _, signals = _scene(True)
    logged = np.array(_column(chunks, "/signals/formation_error/a-b", "Scalars:scalars"))
    # the min/max bins keep the peak: exactly 1000 x the error in metres (float64 both)
    assert_allclose(logged.max(), 1e3 * signals.formation_error.max(), rtol=1e-12)
    assert TITLES["formation_error"].format(unit="mm") in _titles(path)
    with pytest.raises(ReplayError, match="the pose links' errors are in 'mm'"):
        Signals(**{**vars(signals), "length_unit": "units"})


def test_a_position_only_replay_has_none_of_them(saved: dict[str, Any]) -> None:
    path, chunks = saved["plain"]
    assert not ORIENTATION_ENTITIES & set(chunks)
    assert not [e for e in chunks if "orientation" in e or "relative_" in e]
    assert _column(chunks, "/object/a-b", "LineStrips3D:strips")  # the bar, as before
    assert not _column(chunks, "/object/a-b", "Boxes3D:centers")
    titles = _titles(path)
    assert not {TITLES["orientation_error"], TITLES["relative_rotation_error"]} & titles


def test_each_tool_frame_is_its_rotation_at_its_position(saved: dict[str, Any]) -> None:
    """Every scene frame's three arrows start at the agent's position and are the columns of
    its rotation matrix (scipy's, from the scene's rotations) times the axis length."""
    _, chunks = saved["pose"]
    agents, signals = _scene(True)
    idx = every(signals.t.shape[0], display_stride(signals.t, DISPLAY))
    length = AXIS_FRACTION * _diagonal(chunks)
    Ra = _rotations(signals.t)
    Rb = Ra * Rotation.from_euler("z", np.pi)
    for name, agent, R in (("a", agents[0], Ra), ("b", agents[1], Rb)):
        vectors = np.array(_column(chunks, f"/{name}/tool_frame", "Arrows3D:vectors"))
        origins = np.array(_column(chunks, f"/{name}/tool_frame", "Arrows3D:origins"))
        assert vectors.shape == (idx.size, 3, 3)  # three arrows per scene frame
        M = R[idx].as_matrix()
        # float32 storage: 1e-6 relative
        assert_allclose(vectors, length * np.swapaxes(M, 1, 2), rtol=0, atol=1e-6 * length)
        assert_allclose(origins, np.repeat(agent.x[idx, None], 3, axis=1), rtol=0, atol=1e-6)
    colors = _column(chunks, "/a/tool_frame", "Arrows3D:colors", static=True)[0]
    rgb = [[(c >> s) & 0xFF for s in (24, 16, 8)] for c in colors]
    assert [int(np.argmax(c)) for c in rgb] == [0, 1, 2]  # x red, y green, z blue


def test_the_box_spans_the_link_and_turns_with_the_grasp(saved: dict[str, Any]) -> None:
    """The object is rigid: the box's long axis stays along x_b - x_a at every frame (it was
    set along it at the first one, then turned with a's rotation), it is centred between the
    tools and as long as they are apart; its short axes are level at the start."""
    _, chunks = saved["pose"]
    agents, signals = _scene(True)
    idx = every(signals.t.shape[0], display_stride(signals.t, DISPLAY))
    xyzw = np.array(_column(chunks, "/object/a-b", "Boxes3D:quaternions")).reshape(-1, 4)
    R = Rotation.from_quat(xyzw).as_matrix()
    link = agents[1].x[idx] - agents[0].x[idx]
    along = link / np.linalg.norm(link, axis=1, keepdims=True)
    # float32 quaternions: 1e-6
    assert_allclose(R[:, :, 0], along, rtol=0, atol=2e-6)
    assert_allclose(R[0, 2], [0.0, 0.0, 1.0], rtol=0, atol=2e-6)  # the start: z up, flat
    centers = np.array(_column(chunks, "/object/a-b", "Boxes3D:centers")).reshape(-1, 3)
    assert_allclose(centers, 0.5 * (agents[0].x[idx] + agents[1].x[idx]), rtol=0, atol=1e-6)
    half = np.array(_column(chunks, "/object/a-b", "Boxes3D:half_sizes", static=True)[0])
    assert_allclose(half, 0.5 * LENGTH * np.array([[1.0, BOX_WIDTH, BOX_THICKNESS]]), rtol=1e-6)
    colors = _column(chunks, "/object/a-b", "Boxes3D:colors")
    assert len({c[0] for c in colors}) > 1  # coloured by its error, which varies


def test_object_box_of_a_vertical_link_is_a_frame() -> None:
    """A vertical link has no level short axis: the box falls back on the world's y."""
    xa = np.zeros((2, 3))
    xb = np.array([[0.0, 0.0, 0.5], [0.0, 0.0, 0.5]])
    box = object_box(xa, np.array([[1.0, 0.0, 0.0, 0.0]] * 2), xb)
    # columns: x along the link (world z), y = z x x (world x), z the world's y
    assert_allclose(box.rotations[0], np.column_stack([[0, 0, 1], [1, 0, 0], [0, 1, 0]]),
                    atol=1e-15)  # fmt: skip
    assert_allclose(box.rotations[0] @ box.rotations[0].T, np.eye(3), atol=1e-15)


def test_demo_angle_is_the_angle_to_the_demonstration_at_the_same_time() -> None:
    """A replay that is the demonstration turned by 5 deg about a fixed axis is 5 deg from it
    at every sample: between the demonstration's samples (interpolated along the shorter
    rotation, as scipy's Slerp), after its end (its last sample held) and with its time
    scaled (tau_replay / tau_train = 2: the demonstration's sample k at 2 t_k)."""
    t_demo = np.linspace(0.0, 1.0, 101)
    R = _rotations(2.0 * t_demo)
    demo = Demonstration(t=t_demo, x=np.zeros((101, 3)), xd=np.zeros((101, 3)),
                         xdd=np.zeros((101, 3)), mask=np.ones(101, dtype=bool),
                         quat=_wxyz(R))  # fmt: skip
    t = np.sort(np.r_[np.linspace(0.0, 3.0, 151), np.random.default_rng(3).uniform(0, 2, 200)])
    offset = Rotation.from_rotvec(np.radians(5.0) * np.array([0.6, 0.0, 0.8]))
    between = Slerp(t_demo, R)(np.minimum(t / 2.0, 1.0))
    got = demo_angle_deg(t, _wxyz(between * offset), (demo,), 2.0)
    # float64 angles of the same rotations, interpolated by two routes: 1e-9 deg
    assert_allclose(got, 5.0, rtol=0, atol=1e-9)
    plain = demo_angle_deg(t, _wxyz(between), (demo,), 2.0)
    assert_allclose(plain, 0.0, rtol=0, atol=1e-9)


def test_pose_signals_of_the_wrong_shape_are_refused() -> None:
    agents, signals = _scene(True)
    assert signals.pose is not None
    pose = signals.pose
    bad = PoseSignals(pose.orientation_error[:, :1], np.array([True]),
                      pose.relative_position_error, pose.relative_rotation_error)  # fmt: skip
    with pytest.raises(ReplayError, match=r"orientation_error must be \(2001, 2\)"):
        Signals(**{**vars(signals), "pose": bad})
    with pytest.raises(ReplayError, match="unit quaternions"):
        SceneAgent("c", agents[0].x, quat=np.zeros((3, 4)))
