"""The orientation in the Rerun scene: a tool frame per agent with orientation, and the object of
a pose link as a box that turns with the grasp.

Entity paths (``<a>`` an agent, ``<a>-<b>`` a link; both at the display rate):

    /<a>/tool_frame       Arrows3D: the tool frame's x, y, z axes (red, green, blue) at the
                          drawn tool position, AXIS_FRACTION of the scene's diagonal long
    /object/<a>-<b>       Boxes3D (instead of the bar of a position-only link): the carried
                          object, coloured as the bar (green at zero error, red at
                          ERROR_RED_FRACTION of max(d) of relative position error or at
                          TILT_RED_DEG of relative rotation error, the worse)

The box (``object_box``) is centred between the two tool points; its frame is the first
tool's rotation times a fixed grasp rotation: R_box(t) = R_a(t) R_grasp with R_grasp =
R_a(0)ᵀ R_box(0), and R_box(0) has its x axis (the long one) along x_b - x_a at the first
sample, its z axis the world's z made orthogonal to it (the world's y when the link is
vertical). Its length is the tools' distance at the first sample (a rigid object: when the
formation is off, the tool points leave the box's ends), width and thickness fixed fractions of
it. Quaternions (w, x, y, z) as everywhere in gpdmp; rerun's are (x, y, z, w).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import rerun as rr

from gpdmp_cli.core.demos.quaternion import matrix_from_quat, quat_from_matrix
from gpdmp_cli.viz.rerun.robot import entity_part
from gpdmp_cli.viz.rerun.style import RADIUS_FRACTION, error_colors

#: The tool frame's axes are this fraction of the scene's diagonal D long: 0.16 m for two
#: arms (D ~ 2 m; Exp 3: 0.157 m), of which the wrist's geometry hides the first ~7 cm (at
#: 0.05 D only the arrow heads showed), short beside the arm's links.
AXIS_FRACTION = 0.08
#: The axes' colours: x red, y green, z blue (the convention of every 3-D viewer).
AXIS_COLORS = np.array([[220, 40, 40], [40, 170, 40], [40, 80, 230]], dtype=np.uint8)
#: The box's width and thickness as fractions of its length: a tray of 0.4 m is 0.1 m wide
#: and 16 mm thick, wide enough to show its roll, thin enough not to hide the tool frames.
BOX_WIDTH = 0.25
BOX_THICKNESS = 0.04
#: The box's opacity (of 255): the tool frames and markers at its ends show through it.
BOX_ALPHA = 160


@dataclass(frozen=True, eq=False)
class ObjectBox:
    """The carried object over K frames: centers (K, 3) [position unit], rotations (K, 3, 3)
    (box frame -> world), half_sizes (3,) [position unit] (length, width, thickness halves)."""

    centers: np.ndarray
    rotations: np.ndarray
    half_sizes: np.ndarray


def box_start_frame(link: np.ndarray) -> np.ndarray:
    """(3, 3) the box's frame at the first sample: x along ``link`` (3,), z the world's z made
    orthogonal to x (the world's y when the link is within 1e-6 of vertical), y = z × x."""
    x = link / (np.linalg.norm(link) or 1.0)
    up = np.array([0.0, 0.0, 1.0])
    if np.linalg.norm(np.cross(x, up)) < 1e-6:
        up = np.array([0.0, 1.0, 0.0])
    z = up - (up @ x) * x
    z /= np.linalg.norm(z)
    return np.column_stack([x, np.cross(z, x), z])


def object_box(xa: np.ndarray, qa: np.ndarray, xb: np.ndarray) -> ObjectBox:
    """The box between tool positions xa, xb (K, 3) that turns with the first tool's
    orientation qa (K, 4) (module docstring)."""
    Ra = matrix_from_quat(qa)
    link = xb[0] - xa[0]
    grasp = Ra[0].T @ box_start_frame(link)
    length = float(np.linalg.norm(link))
    half = 0.5 * length * np.array([1.0, BOX_WIDTH, BOX_THICKNESS])
    return ObjectBox(0.5 * (xa + xb), Ra @ grasp, half)


def _xyzw(q: np.ndarray) -> np.ndarray:
    """(K, 4) quaternions (w, x, y, z) -> rerun's (x, y, z, w)."""
    return np.ascontiguousarray(q[:, [1, 2, 3, 0]])


def log_tool_frame(
    rec: rr.RecordingStream, name: str, x: np.ndarray, quat: np.ndarray,
    t_scene: rr.TimeColumn, idx: np.ndarray, diagonal: float,
) -> None:  # fmt: skip
    """The tool frame of agent ``name`` at positions x (T, 3) with orientations quat (T, 4),
    drawn at the scene frames idx (K,); axes AXIS_FRACTION of ``diagonal`` long."""
    R = matrix_from_quat(quat[idx])  # (K, 3, 3): column k is axis k in the world
    length = AXIS_FRACTION * diagonal
    vectors = length * np.swapaxes(R, 1, 2).reshape(-1, 3)  # per frame: x, y, z axis
    origins = np.repeat(x[idx], 3, axis=0)
    entity = f"{entity_part(name)}/tool_frame"
    style = rr.Arrows3D.from_fields(colors=AXIS_COLORS, radii=RADIUS_FRACTION["axis"] * diagonal)
    rec.log(entity, style, static=True)
    columns = rr.Arrows3D.columns(origins=origins, vectors=vectors).partition([3] * idx.size)
    rec.send_columns(entity, indexes=[t_scene], columns=columns)


def log_object_box(
    rec: rr.RecordingStream, entity: str, box: ObjectBox, badness: np.ndarray,
    t_scene: rr.TimeColumn,
) -> None:  # fmt: skip
    """The object ``box`` over the scene frames, coloured by ``badness`` (K,) (1: red)."""
    rec.log(entity, rr.Boxes3D.from_fields(half_sizes=box.half_sizes, fill_mode="solid"),
            static=True)  # fmt: skip
    columns = rr.Boxes3D.columns(
        centers=box.centers,
        quaternions=_xyzw(quat_from_matrix(box.rotations)),
        colors=np.column_stack([error_colors(badness, 1.0), np.full(badness.shape, BOX_ALPHA)]),
    )
    rec.send_columns(entity, indexes=[t_scene], columns=columns)
