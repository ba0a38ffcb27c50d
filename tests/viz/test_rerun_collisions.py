"""The colliding links and the [scene] in the Rerun scene (issue 22, items 1 and 2): the
floor and obstacles as what they are; the elbow scenario of
``gpdmp_cli.testing.elbow_scene`` without avoidance, its contacts' shapes against the arms'
forward kinematics and the check's first contact times, and the saved entities read back:
two red strips at every scene sample whose display period holds a collision, none before."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import rerun as rr
from numpy.testing import assert_allclose
from rerun.chunk import RrdReader

from gpdmp_cli.robot.clearance import check_collisions
from gpdmp_cli.robot.collision import arm_capsules, arm_points
from gpdmp_cli.testing.elbow_scene import DT, elbow_scene
from gpdmp_cli.viz.rerun.collisions import COLLISION_RED, log_contacts, shown_at
from gpdmp_cli.viz.rerun.scene_events import Contacts


def test_contact_shapes_are_the_colliding_capsules_when_they_collide() -> None:
    team, _, arms, t = elbow_scene()
    check = check_collisions(team, arms, t)  # type: ignore[arg-type]
    shapes = check.shapes
    assert shapes is not None and shapes.colliding.shape == (t.size, len(check.contacts))
    idx = np.arange(0, t.size, 7)
    seg = shapes.segments(idx)
    points = {a.name: arm_points(arm_capsules(a.robot, a.name), a.q[idx]) for a in arms}
    for k, c in enumerate(check.contacts):
        (a, i), (b, j) = (
            (name.split(".link")[0], int(name.split(".link")[1]) - 1) for name in c.pair.split("–")
        )
        assert_allclose(seg[:, k, 0], points[a][:, i : i + 2], atol=1e-12)
        assert_allclose(seg[:, k, 1], points[b][:, j : j + 2], atol=1e-12)
        first = int(np.argmax(shapes.colliding[:, k]))
        assert first * DT == c.first  # the check's first contact
        assert shapes.colliding[first:, k].all()  # the elbows stay in contact to the end
    assert_allclose(shapes.radii, 0.08)  # the LWR's links


def test_shown_at_holds_a_collision_shorter_than_the_display_period() -> None:
    colliding = np.zeros((10, 1), dtype=bool)
    colliding[4, 0] = True  # one sample, between two scene samples
    assert shown_at(colliding, np.array([0, 3, 6, 9]))[:, 0].tolist() == [False, True, False, False]


def test_the_colliding_links_are_drawn_red_while_they_collide(tmp_path: Path) -> None:
    team, _, arms, t = elbow_scene()
    check = check_collisions(team, arms, t)  # type: ignore[arg-type]
    assert check.shapes is not None
    contacts = Contacts(tuple(c.pair for c in check.contacts), check.shapes)
    idx = np.arange(0, t.size, 20)  # 50 Hz
    path = tmp_path / "c.rrd"
    with rr.RecordingStream("test") as rec:
        rec.save(path)
        log_contacts(rec, contacts, t, idx)
    chunks: dict[str, list] = {}
    for chunk in RrdReader(path).stream().to_chunks():
        chunks.setdefault(chunk.entity_path, []).append((chunk.is_static, chunk.to_record_batch()))
    names = {f"/collisions/{rr.escape_entity_path_part(c.pair)}" for c in check.contacts}
    assert names <= set(chunks)
    entity = f"/collisions/{rr.escape_entity_path_part(check.contacts[0].pair)}"
    static = [rb for s, rb in chunks[entity] if s]
    colors = [v for rb in static for v in rb["LineStrips3D:colors"].to_pylist()]
    rgba = int.from_bytes(bytes([*COLLISION_RED.tolist(), 255]), "big")
    assert colors and all(c == [rgba] or c == rgba for c in colors)
    rows = [(rb["time"].to_numpy(), rb["LineStrips3D:strips"].to_pylist())
            for s, rb in chunks[entity] if not s]  # fmt: skip
    times = np.concatenate([r[0] for r in rows]) / np.timedelta64(1, "s")
    strips = [len(x or []) for r in rows for x in r[1]]
    assert times.size == idx.size and set(strips) == {0, 2}
    first_shown = times[strips.index(2)]
    assert check.contacts[0].first - 0.02 < first_shown <= check.contacts[0].first


def test_the_floor_and_obstacles_are_drawn_as_what_they_are(tmp_path: Path) -> None:
    from gpdmp_cli.core.team.model import Obstacle, Scene
    from gpdmp_cli.viz.rerun.collisions import log_scene

    scene = Scene(floor=0.1, obstacles=(
        Obstacle("box", (0, 0.3, 0.6), (0, 0.3, 0.6), 0.0, (0.15, 0.1, 0.2), (0, 0, 0.5)),
        Obstacle("sphere", (0, -0.4, 0.9), (0, -0.4, 0.9), 0.1),
        Obstacle("capsule", (-0.3, -0.5, 0.3), (0.3, -0.5, 0.5), 0.05),
    ))  # fmt: skip
    path = tmp_path / "s.rrd"
    with rr.RecordingStream("test") as rec:
        rec.save(path)
        log_scene(rec, scene, np.array([-1.0, -1.0, 0.0]), np.array([1.0, 1.0, 1.5]))
    fields: dict[str, set[str]] = {}
    batches: dict[str, object] = {}
    for chunk in RrdReader(path).stream().to_chunks():
        rb = chunk.to_record_batch()
        fields.setdefault(chunk.entity_path, set()).update(rb.schema.names)
        batches[chunk.entity_path] = rb
    assert {"Boxes3D:half_sizes", "Boxes3D:centers"} <= fields["/scene/floor"]
    assert "Boxes3D:quaternions" in fields["/scene/obstacle1"]
    assert "Ellipsoids3D:half_sizes" in fields["/scene/obstacle2"]
    assert "Capsules3D:lengths" in fields["/scene/obstacle3"]
    cap = batches["/scene/obstacle3"]
    assert_allclose(cap["Capsules3D:lengths"].to_pylist()[0], [np.hypot(0.6, 0.2)], rtol=1e-6)
    floor = batches["/scene/floor"]
    (centre,) = floor["Boxes3D:centers"].to_pylist()[0]
    assert centre[2] < 0.1  # the slab's top at the floor


def test_the_capsule_turn_and_the_urdf_rotations_are_scipys() -> None:
    """The scene's rotations, computed without scipy (a replay does not import scipy.spatial):
    the turn of a capsule's +z onto its axis maps +z onto it (any axis, -z and nearly -z
    included; a capsule has no roll) and is the rotation scipy reads from that quaternion;
    URDF roll-pitch-yaw is scipy's ``from_euler("xyz")``; to rounding (1e-12, unit entries)."""
    from scipy.spatial.transform import Rotation

    from gpdmp_cli.core.demos.quaternion import matrix_from_quat, matrix_from_rpy
    from gpdmp_cli.viz.rerun.collisions import _z_to
    from gpdmp_cli.viz.rerun.robot import XYZW

    rng = np.random.default_rng(7)
    axes = [*rng.normal(size=(200, 3)), [0, 0, 1.0], [0, 0, -1.0], [1e-9, 0, -1.0], [1, 0, 0.0]]
    for a in axes:
        a = np.asarray(a) / np.linalg.norm(a)
        q = _z_to(a)  # (x, y, z, w)
        assert_allclose(np.linalg.norm(q), 1.0, rtol=0, atol=1e-12)
        R = matrix_from_quat(q[np.argsort(XYZW)])  # back to (w, x, y, z)
        assert_allclose(R @ [0, 0, 1.0], a, rtol=0, atol=1e-12)
        assert_allclose(R, Rotation.from_quat(q).as_matrix(), rtol=0, atol=1e-12)
    for rpy in rng.uniform(-np.pi, np.pi, size=(200, 3)):
        assert_allclose(matrix_from_rpy(rpy), Rotation.from_euler("xyz", rpy).as_matrix(),
                        rtol=0, atol=1e-12)  # fmt: skip
