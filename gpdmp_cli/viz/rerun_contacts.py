"""The colliding links of a robot replay in the Rerun scene: per colliding pair
(``robot.clearance.ContactShapes``) its two capsules drawn red, as thick as they are, at every
scene sample whose display period holds a collision of that pair, and nothing otherwise.

Entity ``/collisions/<pair>``: a LineStrips3D of two strips (the pair's link axes; a floor's
member is a point at the link's lowest end) with the capsules' radii.
"""

from __future__ import annotations

import numpy as np
import rerun as rr

from gpdmp_cli.viz.rerun_robot import entity_part
from gpdmp_cli.viz.rerun_style import TIMELINE
from gpdmp_cli.viz.scene_events import Contacts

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
