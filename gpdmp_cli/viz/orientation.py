"""Figures of the tool's orientation (issue 20): the rotation coordinates over time per agent, and
each pose link's relative position and rotation errors over time.

The rotation coordinates are the orientation DMP's state (``core.dmp.orientation``): e(t) =
log(R(t) Gᵀ), the rotation vector [deg here] that turns the goal orientation G into R(t), in
world axes; e = 0 at the goal, ‖e‖ the angle still to turn. Both the reproduction and the
demonstrations are written about the replay's goal G, so that a moved goal shows as an offset
between them, as for the positions. The reproduction is the reached orientation: an arm's from
the forward kinematics of its joints, else the reproduced one. The forcing term's ±2σ is in
forcing units and is not drawn here (``gpdmp plot forcing`` has it).

Each builder takes ``fig``: None for a new figure, or a ``SubFigure`` to draw into; artists
carry a ``gid`` (``run:<k>:<agent>:e<c>``, ``angle:<k>:<agent>``, ``pose:<k>:<link>:<col>``).
Times in [s], angles in [deg].
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from gpdmp_cli.core.demos.demo import Demonstration
from gpdmp_cli.core.dmp.orientation import coordinates
from gpdmp_cli.errors import ConfigError
from gpdmp_cli.viz import style
from gpdmp_cli.viz.links import resolve_yscale, run_line, run_line_handles, set_yscale
from gpdmp_cli.viz.plotdata import DIM_NAMES, PoseErrors, reached_quat, thin_indices

if TYPE_CHECKING:  # the figures read these plain-array containers; no file access here
    from gpdmp_cli.io.replay_file import AgentTrack, ReplayData

#: The colours of the rotation coordinates e_x, e_y, e_z: the tool frame's axes in the Rerun
#: scene (x red, y green, z blue); each row is one agent, named in its titles.
COORD_COLORS = ("tab:red", "tab:green", "tab:blue")
#: The angle to the goal, dark (blue is e_z's).
ANGLE_COLOR = "0.15"
#: At most this many samples of a demonstration are drawn, as dots on its line (every k-th; the
#: line as recorded has them all): 10 000 dots of a 20 s demonstration at 500 Hz form a band
#: that hides the reproduction (300 still did on a 10 in figure), 120 stay dots beside it.
DEMO_DOTS = 120


def oriented_agents(run: ReplayData) -> list[int]:
    """Indices of the agents of ``run`` with an orientation (ConfigError when there are none)."""
    use = [i for i, a in enumerate(run.agents) if a.quat is not None]
    if not use:
        raise ConfigError(
            f"{run.path} has no orientation (its agents learnt positions only); the orientation "
            "figure needs a replay of a model trained on tool poses (quaternion columns or a "
            "robot's joints); use `gpdmp plot reproduction` for the positions"
        )
    return use


def _goal(track: AgentTrack) -> np.ndarray:
    """(4,) the replay's goal orientation of ``track`` (its last sample if not stored)."""
    q = reached_quat(track)
    return track.goal_quat if track.goal_quat is not None else q[-1]


def _degrees(quat: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """(T, 3) rotation coordinates e [deg] of quat (T, 4) about goal (4,)."""
    return np.degrees(coordinates(quat, goal))


@style.styled
def orientation_figure(
    runs: Sequence[ReplayData],
    labels: Sequence[str],
    demos: Mapping[str, Sequence[Demonstration]] | None,
    time_scale: float = 1.0,
    fig: style.Canvas | None = None,
    title: str = "Orientation",
) -> Figure:
    """Per agent with orientation (a row): its rotation coordinates e(t) (left, one colour per
    coordinate, one line style per replay) and its angle to the goal ‖e(t)‖ (right), over the
    demonstrations' (filled: training samples, hollow: filtered out; the thin dark line: as
    recorded). demos: agent -> demonstrations (or None), their time multiplied by
    ``time_scale`` (tau_replay / tau_train)."""
    rows = oriented_agents(runs[0])
    styles = style.run_styles([r.cooperation for r in runs])
    canvas, root = style.open_canvas(fig, (10.0, 2.6 * len(rows) + 1.0))
    axs = canvas.subplots(len(rows), 2, sharex=True, squeeze=False,
                          gridspec_kw={"width_ratios": [3, 2]})  # fmt: skip
    for r, i in enumerate(rows):
        name = runs[0].names[i]
        goal = _goal(runs[0].agents[i])
        ax_e, ax_a = axs[r]
        for j, demo in enumerate(demos.get(name, ()) if demos is not None else ()):
            _demo(ax_e, ax_a, demo, goal, time_scale, f"{name}:{j}")
        for k, run in enumerate(runs):
            track = run.agents[i]
            e = _degrees(reached_quat(track), _goal(track))
            idx = thin_indices(e)
            for c in range(3):
                ax_e.plot(run.t[idx], e[idx, c], color=COORD_COLORS[c], ls=styles[k], zorder=3,
                          gid=f"run:{k}:{name}:e{c}")  # fmt: skip
            angle = np.linalg.norm(e, axis=1)
            idx = thin_indices(angle)
            ax_a.plot(run.t[idx], angle[idx], color=ANGLE_COLOR, ls=styles[k], zorder=3,
                      gid=f"angle:{k}:{name}")  # fmt: skip
        ax_e.set_title(f"{name}: rotation coordinates e = log(R Gᵀ), world axes", loc="left")
        ax_e.set_ylabel("e [deg]")
        ax_a.set_title(f"{name}: angle to the goal orientation G", loc="left")
        ax_a.set_ylabel("‖e‖ [deg]")
        ax_a.set_ylim(bottom=0.0)
    axs[-1, 0].set_xlabel("time [s]")
    axs[-1, 1].set_xlabel("time [s]")
    handles = [
        Line2D([], [], color=c, lw=2.5, label=f"$e_{DIM_NAMES[k]}$")
        for k, c in enumerate(COORD_COLORS)
    ]
    handles.append(Line2D([], [], color=ANGLE_COLOR, lw=2.5, label="‖e‖"))
    handles += style.run_handles(labels, styles)
    if demos is not None:
        handles += style.demo_handles(_has_recorded_quat(demos))
    style.add_legend(canvas, handles)
    canvas.suptitle(title)
    return root


def _demo(
    ax_e: object, ax_a: object, demo: Demonstration, goal: np.ndarray, time_scale: float,
    key: str,
) -> None:  # fmt: skip
    """One demonstration's rotation coordinates (in the coordinates' colours) and its angle to
    the goal, as ``style.plot_demo`` draws a demonstration: DEMO_DOTS of its samples, and
    under them all of its recorded ones (thinned as a replay's line beyond MAX_LINE_POINTS)."""
    if demo.quat is None:
        return
    sel = slice(None, None, -(-demo.t.shape[0] // DEMO_DOTS))
    t = demo.t * time_scale
    e = _degrees(demo.quat, goal)
    rec = None if demo.quat_recorded is None else _degrees(demo.quat_recorded, goal)
    idx = thin_indices(rec) if rec is not None else None
    for c in range(3):
        recorded = None if rec is None else [t[idx], rec[idx, c]]
        style.plot_demo(ax_e, [t[sel], e[sel, c]], demo.mask[sel], COORD_COLORS[c],
                        f"{key}:e{c}", recorded)  # fmt: skip
    angle = np.linalg.norm(e, axis=1)
    recorded = None if rec is None else [t[idx], np.linalg.norm(rec[idx], axis=1)]
    style.plot_demo(ax_a, [t[sel], angle[sel]], demo.mask[sel], ANGLE_COLOR, f"{key}:angle",
                    recorded)  # fmt: skip


def _has_recorded_quat(demos: Mapping[str, Sequence[Demonstration]] | None) -> bool:
    return demos is not None and any(
        d.quat_recorded is not None for ds in demos.values() for d in ds
    )


@style.styled
def pose_figure(
    runs: Sequence[ReplayData],
    labels: Sequence[str],
    errors: Sequence[PoseErrors],
    yscale: str = "auto",
    fig: style.Canvas | None = None,
    title: str = "Relative pose of the carried object",
) -> Figure:
    """Per pose link (a row) its relative position error ‖R_aᵀ (x_b − x_a) − r_ab‖ (left) and
    its relative rotation error, the angle of R_abᵀ R_aᵀ R_b (right), over time, one line per
    replay; errors: per replay (``plotdata.pose_link_errors``). yscale: "linear", "log" or
    "auto" (per panel, log when the replays' largest errors differ by more than 100x: the
    report's replay without cooperation is off by 300 mm, the dynamic one by 0.08)."""
    use = np.flatnonzero(errors[0].pose_link)
    if use.size == 0:
        raise ConfigError(f"{runs[0].path} has no pose links: there is no relative pose error")
    styles = style.run_styles([r.cooperation for r in runs])
    names = runs[0].names
    canvas, root = style.open_canvas(fig, (10.0, 2.4 * use.size + 1.2))
    axs = canvas.subplots(use.size, 2, sharex=True, squeeze=False)
    unit = errors[0].length_unit
    for r, li in enumerate(use):
        a, b = runs[0].links[li]
        for col, what in enumerate(("position", "rotation")):
            ax = axs[r, col]
            ys = [(e.position if what == "position" else e.rotation)[:, li] for e in errors]
            for k, (run, y) in enumerate(zip(runs, ys, strict=True)):
                idx = thin_indices(np.nan_to_num(y))
                ax.plot(run.t[idx], y[idx], ls=styles[k], gid=f"pose:{k}:{li}:{what}",
                        **run_line(k, len(runs)))  # fmt: skip
            scale = resolve_yscale(yscale, ys)
            set_yscale(ax, scale, ys)
            if scale == "linear":
                ax.set_ylim(bottom=0.0)
            ax.set_title(f"link {names[a]} – {names[b]}: relative {what}", loc="left")
        axs[r, 0].set_ylabel(f"position error [{unit}]")
        axs[r, 1].set_ylabel("rotation error [deg]")
    axs[-1, 0].set_xlabel("time [s]")
    axs[-1, 1].set_xlabel("time [s]")
    style.add_legend(canvas, run_line_handles(labels, styles))
    canvas.suptitle(title)
    return root
