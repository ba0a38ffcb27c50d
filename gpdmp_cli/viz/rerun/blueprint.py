"""The default layout of the replay in the Rerun viewer, and its 3-D camera.

Left, on SCENE_SHARE of the window's width: the 3-D scene, seen from the front (-y), 25 deg
above and 20 deg to the side, looking at the centre of the scene's box (every arm link over the
replay, the paths and the demonstrations) from the distance at which those points, each with a
margin, fill FILL of the panel's width or height, whichever binds first, through the viewer's
own field of view (``fit_camera``). Right, one column of plots over the whole replay (the x
axis and the data range of each are [0, duration], not a window around the cursor):

    σ̂ normalised uncertainty [1]       | cmd − measured [mm]  (closed loop: each agent's
                                           ‖x - measured‖, mm for arms, position unit else)
    κ coupling gain [1]                  | η gain, eq. (6) [1]
    formation error [mm] (and push ‖dx‖) | object tilt [deg]   (the tilt when there is one)
    orient. [deg] | rel. pos. [mm] | rel. rot. [deg]  (short: the panels are narrow)
                                         (agents with orientation: each one's angle to its
                                         demonstrations, an arm's IK angle; a pose link's
                                         relative position and rotation errors, when there
                                         is one; titles of at most 20 characters, which a
                                         third of the column shows whole)
    leader, IK (state lanes)             | phase s [1] | clearance [mm]
                                           (closed loop with --hold: the holds' lanes too,
                                           "leader, IK, holds"; robots: the clearance,
                                           the least capsule distance per pair kind,
                                           ``robot.clearance``)

Each plot has a legend (the agents' or the links' names) and a y range fitted to its data
(``value_range``: a constant η of 5e-4 gets [4.5e-4, 5.5e-4], not rerun's ±1; σ̂ and s are
in [0, 1] by definition; κ, the formation error and the tilt include 0). The blueprint and
selection side panels start collapsed, so that the views get the window's width, and so does
the time panel (its play controls and time slider stay; the stream tree it would open takes a
quarter of the window's height).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import rerun.blueprint as rrb

from gpdmp_cli.viz.rerun.scene import Signals
from gpdmp_cli.viz.rerun.style import TIMELINE

#: Camera direction: azimuth from -y towards +x, elevation above the xy plane [deg].
CAMERA_AZIMUTH_DEG = 20.0
CAMERA_ELEVATION_DEG = 25.0
#: The viewer's vertical field of view [deg]: Rerun's eye (``DEFAULT_FOV_Y`` = 55 deg in its
#: spatial view; a screenshot of Exp 2 in rerun 0.47's web viewer agreed within the arms' radii).
VIEWER_FOV_Y_DEG = 55.0
#: The 3-D panel's share of the window's width (the plots get the rest): with half of it, as
#: before, the panel was taller than wide and two arms side by side (wider than tall) filled a
#: quarter of its height.
SCENE_SHARE = (3, 2)
#: Width / height of the 3-D panel in the default layout: 960 x 902 px (SCENE_SHARE of a
#: 1600 x 1000 window, without the title and time bars) on the web viewer's screenshot.
PANEL_ASPECT = 960 / 902
#: The fraction of the panel's half-width or half-height, from its centre, that the farthest
#: point with its margin reaches (whichever binds first): room for a label and the time bar.
FILL = 0.85
#: Room around the scene's points, as a fraction of their box's diagonal (link radii, markers):
#: the box is grown by it on each side, and the camera keeps it around each point.
BOX_MARGIN = 0.05
TITLES = {
    "sigma": "σ̂ normalised uncertainty [1]",
    "kappa": "κ coupling gain [1]",
    "eta": "η gain, eq. (6) [1]",
    "formation_error": "formation error [{unit}]",
    "tilt": "object tilt [deg]",
    "events": "leader, IK",
    "events_holds": "leader, IK, holds",
    "measured_error": "cmd − measured [{unit}]",
    "phase": "phase s [1]",
    "orientation_error": "orient. [deg]",
    "relative_position_error": "rel. pos. [{unit}]",
    "relative_rotation_error": "rel. rot. [deg]",
    "clearance": "clearance [mm]",
}


@dataclass(frozen=True)
class Camera:
    """Eye position and look target [position unit] in the world frame, z up."""

    position: tuple[float, float, float]
    look_target: tuple[float, float, float]


@dataclass(frozen=True)
class SceneLayout:
    """What the blueprint depends on: the replay's duration [s], the camera (None: rerun's
    default), the y range of each plot key of ``TITLES``, and which optional plots exist
    (``length_unit``: of the formation error, the pose links' relative position error and a
    closed-loop replay's commanded-vs-measured distance)."""

    duration: float | None = None
    camera: Camera | None = None
    y_ranges: dict[str, tuple[float, float]] = field(default_factory=dict)
    has_tilt: bool = True
    has_pushes: bool = False
    has_orientation: bool = False
    has_pose_links: bool = False
    length_unit: str = "mm"
    has_measured: bool = False
    has_holds: bool = False
    has_clearance: bool = False


def scene_box(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(lower, upper) corners (3,) of the box around the finite points (K, 3), grown by
    BOX_MARGIN of its diagonal on each side; [-1, 1]³ without any."""
    p = _finite_points(points)
    if p.shape[0] == 0:
        return -np.ones(3), np.ones(3)
    lo, hi = p.min(axis=0), p.max(axis=0)
    pad = _margin(lo, hi)
    return lo - pad, hi + pad


def _finite_points(points: np.ndarray) -> np.ndarray:
    """(K, 3) float64 rows of ``points`` without NaN or inf."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    return p[np.all(np.isfinite(p), axis=1)]


def _margin(lo: np.ndarray, hi: np.ndarray) -> float:
    """BOX_MARGIN of the diagonal of the box [lo, hi] (of 1 mm at least) [position unit]."""
    return BOX_MARGIN * max(float(np.linalg.norm(hi - lo)), 1e-3)


def view_axes() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(d, right, up), unit vectors (3,) in the world frame: d from the look target to the eye
    (CAMERA_AZIMUTH_DEG, CAMERA_ELEVATION_DEG), and the screen's right and up axes (z up)."""
    az, el = np.radians(CAMERA_AZIMUTH_DEG), np.radians(CAMERA_ELEVATION_DEG)
    d = np.array([np.sin(az) * np.cos(el), -np.cos(az) * np.cos(el), np.sin(el)])
    right = np.cross(-d, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    return d, right, np.cross(right, -d)


def fit_camera(points: np.ndarray) -> Camera:
    """The camera (module docstring) that frames points (K, 3): from the direction d of
    ``view_axes``, at the smallest distance at which every point, grown by m = BOX_MARGIN x
    its box's diagonal, is within FILL of the panel's half-width and half-height, looking at
    the point that centres them on the panel.

    With c the box's centre, r = p - c, the look target c + alpha right + beta up and the eye
    s d from it, a point's depth is s - r.d and its offset on the screen axis a (right or up)
    is r.a - alpha (resp. beta). A pinhole of half-angle h_a (tan h_up = tan(fov_y / 2),
    tan h_right = PANEL_ASPECT tan h_up) shows it within FILL where
    |r.a - alpha| + m <= k_a (s - r.d), k_a = FILL tan h_a. The smallest s for axis a is
    (A + B + 2 m) / (2 k_a) at alpha = (A - B) / 2, with A = max(k_a r.d + r.a) and
    B = max(k_a r.d - r.a) (the two sides balanced); s is the larger of the two axes'."""
    p = _finite_points(points)
    if p.shape[0] == 0:
        p = np.array(np.meshgrid(*[(-1.0, 1.0)] * 3)).T.reshape(-1, 3)
    lo, hi = p.min(axis=0), p.max(axis=0)
    c = 0.5 * (lo + hi)
    m = _margin(lo, hi)
    d, right, up = view_axes()
    tan_up = np.tan(np.radians(VIEWER_FOV_Y_DEG) / 2.0)
    r = p - c
    along = r @ d
    target, s = c.copy(), 0.0
    for axis, tan_h in ((right, PANEL_ASPECT * tan_up), (up, tan_up)):
        k = FILL * tan_h
        A, B = float(np.max(k * along + r @ axis)), float(np.max(k * along - r @ axis))
        target += 0.5 * (A - B) * axis
        s = max(s, (A + B + 2.0 * m) / (2.0 * k))
    eye = target + s * d
    return Camera(tuple(map(float, eye)), tuple(map(float, target)))  # type: ignore[arg-type]


def value_range(values: np.ndarray, *, floor: float | None = None) -> tuple[float, float] | None:
    """A y range around the finite values (None if there are none): [min, max] padded by 5 %
    of its span, or by 10 % of |value| (0.5 at 0) when constant; ``floor`` is included."""
    v = np.asarray(values, dtype=np.float64)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return None
    lo, hi = float(v.min()), float(v.max())
    if floor is not None:
        lo, hi = min(lo, floor), max(hi, floor)
    span = hi - lo
    if span <= 1e-9 * max(abs(lo), abs(hi)):
        pad = 0.1 * abs(hi) or 0.5
        return lo - pad, hi + pad
    return lo - 0.05 * span, hi + 0.05 * span


def scene_layout(
    signals: Signals, camera: Camera | None, has_pushes: bool, has_holds: bool = False
) -> SceneLayout:
    """The layout of a replay with ``signals``: its duration, the y ranges of its plots."""
    error = signals.length_scale * signals.formation_error
    ranges = {key: value_range(v, floor=0.0) for key, v in
              (("kappa", signals.kappa), ("formation_error", error))}  # fmt: skip
    ranges["eta"] = value_range(signals.eta)  # a constant η of 5e-4 is shown around it, not at 0
    ranges["sigma"] = ranges["phase"] = (-0.02, 1.02)  # both in [0, 1] by definition
    if signals.tilt is not None:
        ranges["tilt"] = value_range(signals.tilt, floor=0.0)
    if signals.measured_error is not None:
        ranges["measured_error"] = value_range(
            signals.length_scale * signals.measured_error, floor=0.0
        )
    pose = signals.pose
    if pose is not None:
        errors = [pose.orientation_error] + (
            [pose.ik_orientation_error] if pose.ik_orientation_error is not None else []
        )
        ranges["orientation_error"] = value_range(np.concatenate(errors, axis=1), floor=0.0)
        ranges["relative_position_error"] = value_range(
            pose.relative_position_error[:, pose.pose_link], floor=0.0
        )
        ranges["relative_rotation_error"] = value_range(
            pose.relative_rotation_error[:, pose.pose_link], floor=0.0
        )
    return SceneLayout(
        duration=float(signals.t[-1] - signals.t[0]),
        camera=camera,
        y_ranges={k: r for k, r in ranges.items() if r is not None},
        has_tilt=signals.tilt is not None,
        has_pushes=has_pushes,
        has_orientation=pose is not None,
        has_pose_links=pose is not None and bool(pose.pose_link.any()),
        length_unit=signals.length_unit,
        has_measured=signals.measured_error is not None,
        has_holds=has_holds,
        has_clearance=signals.clearance is not None,
    )


def _whole_replay(duration: float | None) -> tuple[rrb.TimeAxis, rrb.VisibleTimeRange]:
    """The x axis and the data range of a plot: [0, duration] (everything when unknown)."""
    if duration is None:
        start, end = rrb.TimeRangeBoundary.infinite(), rrb.TimeRangeBoundary.infinite()
    else:
        start = rrb.TimeRangeBoundary.absolute(seconds=0.0)
        end = rrb.TimeRangeBoundary.absolute(seconds=duration)
    axis = rrb.TimeAxis(link="Independent", view_range=rrb.TimeRange(start=start, end=end))
    return axis, rrb.VisibleTimeRange(TIMELINE, start=start, end=end)


def _plot(key: str, contents: list[str], layout: SceneLayout, title: str | None = None) -> rrb.View:
    axis_x, data_range = _whole_replay(layout.duration)
    y = layout.y_ranges.get(key)
    return rrb.TimeSeriesView(
        origin="/signals",
        contents=contents,
        name=title or TITLES[key],
        axis_x=axis_x,
        axis_y=rrb.ScalarAxis(range=y, zoom_lock=False) if y is not None else None,
        plot_legend=rrb.PlotLegend(corner="RightTop", visible=True),
        time_ranges=data_range,
    )


def _orientation_row(layout: SceneLayout) -> list[rrb.Container | rrb.View]:
    """The orientation errors' row (none for a position-only replay): the agents' angles, and
    the pose links' relative position and rotation errors when there are pose links."""
    if not layout.has_orientation:
        return []
    angles = _plot(
        "orientation_error",
        ["$origin/orientation_error/**", "$origin/ik_orientation_error/**"],
        layout,
    )
    if not layout.has_pose_links:
        return [angles]
    title = TITLES["relative_position_error"].format(unit=layout.length_unit)
    contents = {key: [f"$origin/{key}/**"] for key in TITLES if key.startswith("relative_")}
    position = _plot("relative_position_error", contents["relative_position_error"], layout, title)
    rotation = _plot("relative_rotation_error", contents["relative_rotation_error"], layout)
    return [rrb.Horizontal(angles, position, rotation)]


def default_blueprint(layout: SceneLayout | None = None) -> rrb.Blueprint:
    """The 3-D scene beside the plots of the module docstring."""
    layout = layout or SceneLayout()
    eye = None
    if layout.camera is not None:
        eye = rrb.EyeControls3D(
            kind="Orbital",
            position=layout.camera.position,
            look_target=layout.camera.look_target,
            eye_up=(0.0, 0.0, 1.0),
        )
    scene = rrb.Spatial3DView(
        origin="/", contents=["+ /**", "- /signals/**"], name="scene", eye_controls=eye
    )
    error_title = TITLES["formation_error"].format(unit=layout.length_unit) + (
        " and push ‖dx‖" if layout.has_pushes else ""
    )
    error = _plot(
        "formation_error",
        ["$origin/formation_error/**", "$origin/push/**"],
        layout,
        error_title,
    )
    axis_x, data_range = _whole_replay(layout.duration)
    events = rrb.StateTimelineView(
        origin="/signals",
        contents=["$origin/leader", "$origin/ik/**"]
        + (["$origin/hold/**"] if layout.has_holds else []),
        name=TITLES["events_holds" if layout.has_holds else "events"],
        time_view=axis_x,
        time_ranges=data_range,
    )
    sigma: rrb.Container | rrb.View = _plot("sigma", ["$origin/sigma/**"], layout)
    if layout.has_measured:
        title = TITLES["measured_error"].format(unit=layout.length_unit)
        measured = _plot("measured_error", ["$origin/measured_error/**"], layout, title)
        sigma = rrb.Horizontal(sigma, measured, column_shares=[3, 2])
    rows: list[rrb.Container | rrb.View] = [
        sigma,
        rrb.Horizontal(
            _plot("kappa", ["$origin/kappa/**"], layout),
            _plot("eta", ["$origin/eta/**"], layout),
            column_shares=[3, 2],
        ),
        rrb.Horizontal(error, _plot("tilt", ["$origin/tilt/**"], layout))
        if layout.has_tilt
        else error,
        *_orientation_row(layout),
        rrb.Horizontal(
            events,
            _plot("phase", ["$origin/phase/**"], layout),
            *(
                [_plot("clearance", ["$origin/clearance/**"], layout)]
                if layout.has_clearance
                else []
            ),
        ),
    ]
    return rrb.Blueprint(
        rrb.Horizontal(scene, rrb.Vertical(*rows), column_shares=list(SCENE_SHARE)),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="collapsed", timeline=TIMELINE),
    )
