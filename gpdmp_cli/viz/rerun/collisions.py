"""What the collision check sees, in the Rerun scene.

- The ``[scene]`` of a robot replay (``core.team.model.Scene``, ``log_scene``): the floor as a
  thin translucent slab under the scene, each obstacle as what it is — a sphere
  (Ellipsoids3D), a capsule (Capsules3D from a to b) or a turned box (Boxes3D) — all static,
  in one muted colour. Entities ``/scene/floor`` and ``/scene/obstacle<k>`` (k from 1, as the
  collision check names them).
- The colliding links (``log_contacts``): per colliding pair (``robot.clearance.ContactShapes``)
  its two capsules drawn red, as thick as they are, at every scene sample whose display period
  holds a collision of that pair, and nothing otherwise. Entity ``/collisions/<pair>``: a
  LineStrips3D of two strips (the pair's link axes; a floor's or a box's member is a point of
  radius 0) with the capsules' radii.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import rerun as rr

from gpdmp_cli.core.demos.quaternion import multiply, quat_from_matrix
from gpdmp_cli.viz.rerun.robot import XYZW, entity_part
from gpdmp_cli.viz.rerun.scene_events import Contacts
from gpdmp_cli.viz.rerun.style import TIMELINE

#: The obstacles' and the floor's colour (RGBA: a muted sand, partly transparent).
SCENE_COLOR = np.array([170, 150, 120, 110], dtype=np.uint8)
#: The floor slab: how far it reaches beyond the scene's box (a fraction of its diagonal), and
#: its thickness [m].
FLOOR_MARGIN = 0.25
FLOOR_THICKNESS = 0.002


def _z_to(axis: np.ndarray) -> np.ndarray:
    """A quaternion (x, y, z, w) that turns +z onto the direction of ``axis`` (a capsule is
    round about its axis, so which of these turns does not matter): for an axis with z >= 0
    the shortest, about z x a, (z x a, 1 + z . a) normalised; else a half turn about x, then
    the shortest turn of -z onto a, so that 1 +- z . a >= 1 and nothing cancels near -z."""
    a = np.asarray(axis, dtype=np.float64)
    a = a / np.linalg.norm(a)
    if a[2] >= 0.0:
        q = np.array([1.0 + a[2], -a[1], a[0], 0.0])  # (w, x, y, z)
    else:
        turn = np.array([1.0 - a[2], a[1], -a[0], 0.0])  # -z onto a
        q = multiply(turn, np.array([0.0, 1.0, 0.0, 0.0]))  # after the half turn about x
    return (q / np.linalg.norm(q))[XYZW]


def log_scene(rec: rr.RecordingStream, scene: Any, lower: np.ndarray, upper: np.ndarray) -> None:
    """Log ``scene``'s floor (under the scene's box lower..upper (3,) [m]) and obstacles."""
    if scene.floor is not None:
        reach = FLOOR_MARGIN * float(np.linalg.norm(upper - lower)) + 0.5 * (upper - lower)
        centre = 0.5 * (lower + upper)
        rec.log("scene/floor", rr.Boxes3D(
            centers=[[centre[0], centre[1], scene.floor - FLOOR_THICKNESS / 2]],
            half_sizes=[[reach[0], reach[1], FLOOR_THICKNESS / 2]],
            colors=SCENE_COLOR, fill_mode="solid", labels="floor", show_labels=False,
        ), static=True)  # fmt: skip
    for k, ob in enumerate(scene.obstacles, start=1):
        entity, label = f"scene/obstacle{k}", f"obstacle{k} ({ob.kind})"
        a, b = np.asarray(ob.a, dtype=float), np.asarray(ob.b, dtype=float)
        if ob.kind == "box":
            quat = quat_from_matrix(ob.rotation())[XYZW]
            shape: Any = rr.Boxes3D(centers=[a], half_sizes=[ob.half], quaternions=[quat],
                                    colors=SCENE_COLOR, fill_mode="solid", labels=label,
                                    show_labels=False)  # fmt: skip
        elif ob.kind == "capsule" and np.linalg.norm(b - a) > 0:
            length = float(np.linalg.norm(b - a))
            shape = rr.Capsules3D(lengths=[length], radii=[ob.radius], translations=[a],
                                  quaternions=[_z_to((b - a) / length)], colors=SCENE_COLOR,
                                  fill_mode="solid", labels=label, show_labels=False)  # fmt: skip
        else:  # a sphere (or a capsule of zero length)
            shape = rr.Ellipsoids3D(centers=[a], half_sizes=[[ob.radius] * 3], colors=SCENE_COLOR,
                                    fill_mode="solid", labels=label, show_labels=False)  # fmt: skip
        rec.log(entity, shape, static=True)


#: The colliding capsules' colour.
COLLISION_RED = np.array([230, 30, 30], dtype=np.uint8)


def shown_at(colliding: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """(S, K) bool: whether a collision falls in the display period of each scene sample idx
    (S,) — from idx[s] up to idx[s + 1] (the last: that sample only) — of colliding (T, K)."""
    hit = np.logical_or.reduceat(colliding, idx, axis=0)
    hit[-1] = colliding[idx[-1]]
    return hit


def log_contacts(rec: rr.RecordingStream, contacts: Contacts, t: np.ndarray,
                 idx: np.ndarray) -> None:  # fmt: skip
    """Log every colliding pair of ``contacts`` at the scene samples idx of the times t (T,)
    [s] (module docstring)."""
    shown = shown_at(contacts.shapes.colliding, idx)
    segments = contacts.shapes.segments(idx)  # (S, K, 2, 2, 3)
    times = rr.TimeColumn(TIMELINE, duration=t[idx])
    for k, name in enumerate(contacts.names):
        entity = f"collisions/{entity_part(name)}"
        radii = contacts.shapes.radii[k]
        rec.log(entity, rr.LineStrips3D.from_fields(colors=COLLISION_RED,
                                                    labels=f"collision {name}"),
                static=True)  # fmt: skip
        rows = np.flatnonzero(shown[:, k])
        # every scene sample gets a row: two strips where the pair collides, none elsewhere
        counts = np.where(shown[:, k], 2, 0)
        strips = segments[rows, k].reshape(-1, 2, 3)
        rec.send_columns(
            entity,
            indexes=[times],
            columns=rr.LineStrips3D.columns(
                strips=list(strips), radii=np.tile(radii, rows.size)
            ).partition(counts),
        )
