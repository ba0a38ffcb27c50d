"""Stream a cooperative replay to Rerun: arms, paths, demonstrations, the held object, signals.

One timeline ``time`` (a duration, seconds since ``t[0]``). What is logged at which rate:

- the 3-D scene at the display rate (every ``stride``-th control sample, stride = round(control
  rate / display rate), plus always the last sample): joints, tool markers (and tool frames),
  the object's bar (or box);
- the continuous signals at ``signal_rate`` as per-bin min/max (``viz.rerun.signals``: every
  spike kept at its true time and height), discrete events (leader, IK flags, pushes) at their
  exact control step;
- static, once: the URDF geometry, the paths (at the display stride) and the demonstrations.

Entity paths, with ``<a>`` an agent name, ``<robot>`` the robot name in its URDF and ``<a>-<b>``
a link:

    /                                 ViewCoordinates RIGHT_HAND_Z_UP (static)
    /<a>/<robot>/...                  URDF geometry (rerun's URDF loader), frames "<a>/<link>",
                                      tinted in the agent's colour (``viz.rerun.robot``)
    /<a>/tf_static                    the URDF's joint origins (static Transform3D)
    /<a>/base                         static Transform3D "tf#/" -> "<a>/<root link>" = T_world_base
    /<a>/joints/<joint>               Transform3D of each actuated joint (display rate)
    /<a>/path, /<a>/marker            static LineStrips3D of x; Points3D of the current x
                                      (display rate), labelled with the agent's name when it
                                      has no arm
    /<a>/label                        static Points3D at an arm's base, labelled with the name
    /<a>/measured_path, /<a>/measured_marker
                                      a closed-loop replay's measured tool path: the same,
                                      thinner and in the agent's muted colour (only then)
    /<a>/goal_changes                 Points3D of a closed-loop replay's new goals, each from
                                      the step it is set on (only with --goal-at)
    /<a>/demos/demo_<k>/{path,train,filtered}
                                      demonstration k: static LineStrips3D; Points3D of the
                                      training samples (mask True) and of the filtered-out ones
    /<a>/tool_frame                   Arrows3D of the tool frame's axes (display rate; agents
                                      with orientation, ``viz.rerun.pose``)
    /object/<a>-<b>                   LineStrips3D bar between a and b (display rate), green at
                                      zero error, red at ERROR_RED_FRACTION * max(d) of
                                      formation error or at TILT_RED_DEG of tilt (the worse);
                                      a pose link's: a Boxes3D that turns with the grasp
                                      (``viz.rerun.pose``)
    /signals/{sigma,kappa,eta,phase}/<a>, /signals/{formation_error,tilt}/<a>-<b>
                                      Scalars (min/max per bin at signal_rate), styled by
                                      static SeriesLines; tilt [deg] only when the signals
                                      have it
    /signals/{orientation_error,ik_orientation_error}/<a>,
    /signals/{relative_position_error,relative_rotation_error}/<a>-<b>
                                      the same, with orientation (``Signals.pose``): each
                                      agent's angle to its demonstrations and an arm's to the
                                      reproduced orientation [deg]; a pose link's errors
                                      [length unit, deg]
    /signals/measured_error/<a>       a closed-loop replay's ‖x - measured‖ [mm for arms,
                                      position unit else] (only then)
    /signals/leader, /signals/ik/<a>  StateChange at every change (exact step)
    /signals/hold/<a>                 StateChange "held" / "free" of an agent with a --hold
    /signals/push/<a>                 Scalars ‖dx‖ at each push's step (SeriesPoints)

Positions are in the world frame, in the position unit of the model (metres for arms); radii
are fractions of the scene's bounding-box diagonal (``viz.rerun.style.RADIUS_FRACTION``).
Demonstrations are drawn with the scene's stride. Joint values are not clamped to the URDF
limits: the robot shows what was commanded. The default blueprint (``viz.rerun.blueprint``)
frames the scene's points and shows the whole replay in every plot.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from gpdmp_cli.core.team.model import OBJECT_RADIUS_FRACTION
from gpdmp_cli.errors import ReplayError
from gpdmp_cli.viz.rerun.blueprint import SceneLayout, fit_camera, scene_box, scene_layout
from gpdmp_cli.viz.rerun.blueprint import default_blueprint as _blueprint
from gpdmp_cli.viz.rerun.collisions import log_contacts, log_scene
from gpdmp_cli.viz.rerun.pose import log_object_box, log_tool_frame, object_box
from gpdmp_cli.viz.rerun.robot import (
    LoadedRobot,
    entity_part,
    link_part,
    link_positions,
    load_robot,
    log_robot,
)
from gpdmp_cli.viz.rerun.scene import PoseSignals, SceneAgent, SceneArm, Signals
from gpdmp_cli.viz.rerun.scene_events import Events
from gpdmp_cli.viz.rerun.signals import SIGNAL_RATE, log_events, log_signals
from gpdmp_cli.viz.rerun.sinks import RrdFile, check_sink, open_sink, serve_until_interrupted
from gpdmp_cli.viz.rerun.style import (
    FILTERED_GREY,
    PALETTE,
    RADIUS_FRACTION,
    TIMELINE,
    agent_color,
    error_colors,
    muted,
    pale,
)

__all__ = [
    "PALETTE",
    "SIGNAL_RATE",
    "Events",
    "PoseSignals",
    "SceneAgent",
    "SceneArm",
    "Signals",
    "default_blueprint",
    "error_colors",
    "stream_replay",
]

#: The bar is fully red when the formation error reaches this fraction of the largest d_ij ...
ERROR_RED_FRACTION = 0.05
#: ... or when the object tilts by this angle [deg], whichever comes first.
TILT_RED_DEG = 10.0
#: Arm poses sampled over the replay for the scene's box and camera.
BOX_SAMPLES = 40


def stream_replay(
    agents: Sequence[SceneAgent],
    signals: Signals,
    *,
    mode: str = "save",
    path: Path | None = None,
    url: str | None = None,
    display_rate: float = 50.0,
    app_id: str = "gpdmp",
    on_serve: Callable[[str], None] | None = None,
    recording_id: str | None = None,
    signal_rate: float | None = None,
    events: Events | None = None,
    scene: Any = None,
) -> dict[str, float]:
    """Log the replay of ``agents`` with ``signals`` to Rerun and return timings [s].

    mode: "save" (write ``path``, an .rrd with the default blueprint), "spawn" (start a viewer),
    "connect" (to the gRPC ``url``, default rerun+http://127.0.0.1:9876/proxy) or "serve" (a
    gRPC server on the port of ``url`` and a web viewer on port 9090; blocks until Ctrl-C, after
    calling ``on_serve(web_viewer_address)`` if given). display_rate: scene rate [Hz].
    recording_id: the recording's id (gpdmp passes the run id of its outputs; None: random).
    signal_rate: rate [Hz] of the min/max bins of the signals (None: ``SIGNAL_RATE``; at or
    above the control rate: every sample). events: pushes and IK flags (None: none). scene:
    the robot replay's ``core.team.model.Scene`` (its floor and obstacles; None: none).
    Returns {"total_s", "arms_s", "scene_s", "signals_s"}. Raises ReplayError on bad input or
    when the viewer cannot be reached.
    """
    tic = time.perf_counter()
    check_sink(mode, path, url)
    rate = SIGNAL_RATE if signal_rate is None else signal_rate
    for name, value in (("display_rate", display_rate), ("signal_rate", rate)):
        if not (np.isfinite(value) and value > 0):
            raise ReplayError(f"{name} must be a positive number of Hz, got {value!r}")
    events = events or Events()
    _check_team(agents, signals)
    events.check(signals.t.shape[0], len(agents))
    stride = display_stride(signals.t, display_rate)
    idx = every(signals.t.shape[0], stride)
    robots = [(i, load_robot(a.name, a.arm)) for i, a in enumerate(agents) if a.arm is not None]
    points = _scene_points(agents, [r for _, r in robots], idx)
    lower, upper = scene_box(points)
    layout = scene_layout(signals, fit_camera(points), bool(events.pushes), bool(events.holds))
    timings: dict[str, float] = {}
    with rr.RecordingStream(app_id, recording_id=recording_id) as rec:
        address = open_sink(rec, mode, path, url, _blueprint(layout))
        rec.log("/", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        t_all = signals.t - signals.t[0]
        lap = time.perf_counter()
        for i, robot in robots:
            log_robot(rec, robot, t_all, idx, agent_color(i))
        timings["arms_s"] = time.perf_counter() - lap
        lap = time.perf_counter()
        _log_scene(rec, agents, signals, events, scene, t_all, idx, stride, (lower, upper))
        timings["scene_s"] = time.perf_counter() - lap
        lap = time.perf_counter()
        log_signals(rec, agents, signals, t_all, display_stride(signals.t, rate))
        log_events(rec, agents, signals, events, t_all)
        timings["signals_s"] = time.perf_counter() - lap
        if isinstance(address, RrdFile):
            address.write()  # a full disk: OSError naming the file
        if mode in ("spawn", "connect"):
            try:
                rec.flush(timeout_sec=10.0)
            except RuntimeError as exc:
                raise ReplayError(f"the Rerun viewer did not take the data ({exc})") from None
        if mode == "serve":
            timings["total_s"] = time.perf_counter() - tic
            if on_serve is not None:
                on_serve(str(address))
            serve_until_interrupted()
    timings.setdefault("total_s", time.perf_counter() - tic)
    return timings


def _log_scene(
    rec: rr.RecordingStream,
    agents: Sequence[SceneAgent],
    signals: Signals,
    events: Events,
    scene: Any,
    t_all: np.ndarray,
    idx: np.ndarray,
    stride: int,
    box: tuple[np.ndarray, np.ndarray],
) -> None:
    """The 3-D scene but the arms: each agent's paths (commanded, measured, tool frame), the
    held objects, the goal changes, the colliding links and the [scene]'s floor and obstacles,
    at the scene samples idx of the times t_all (T,) [s]; box: the scene's (lower, upper)."""
    diagonal = float(np.linalg.norm(box[1] - box[0]))
    t_scene = rr.TimeColumn(TIMELINE, duration=t_all[idx])
    for i, agent in enumerate(agents):
        _log_agent(rec, agent, agent_color(i), t_scene, idx, stride, diagonal)
        if agent.measured is not None:
            _log_measured(rec, agent.name, agent.measured, agent_color(i), t_scene, idx,
                          diagonal)  # fmt: skip
        if agent.quat is not None:
            log_tool_frame(rec, agent.name, agent.x, agent.quat, t_scene, idx, diagonal)
    _log_object(rec, agents, signals, t_scene, idx, diagonal, scene)
    _log_goal_changes(rec, agents, events, t_all, diagonal)
    if events.contacts is not None:
        log_contacts(rec, events.contacts, t_all, idx)
    if scene is not None:
        log_scene(rec, scene, *box)


def default_blueprint(layout: SceneLayout | None = None) -> rrb.Blueprint:
    """The default layout (``viz.rerun.blueprint``); without ``layout``, rerun's camera and
    every plot over all its data."""
    return _blueprint(layout)


def display_stride(t: np.ndarray, display_rate: float) -> int:
    """Samples of t (T,) [s] per scene frame at display_rate [Hz]: round(1 / (rate dt)), >= 1."""
    dt = float(np.median(np.diff(t))) if t.shape[0] > 1 else 1.0
    return max(1, round(1.0 / (display_rate * dt)))


def every(n: int, stride: int) -> np.ndarray:
    """Indices 0, stride, 2 stride, ... of n samples, plus always the last one n - 1."""
    idx = np.arange(0, n, stride)
    return idx if idx[-1] == n - 1 else np.append(idx, n - 1)


def _pad3(x: np.ndarray) -> np.ndarray:
    """(T, n) positions, n in 1..3, as (T, 3) with zeros in the missing coordinates."""
    out = np.zeros((x.shape[0], 3))
    out[:, : x.shape[1]] = x
    return out


def _check_team(agents: Sequence[SceneAgent], signals: Signals) -> None:
    n_t, n_agents = signals.sigma.shape
    if len(agents) != n_agents:
        raise ReplayError(f"signals are for {n_agents} agents, got {len(agents)} scene agents")
    names = [a.name for a in agents]
    if len(set(names)) != len(names):
        raise ReplayError(f"agent names must be unique, got {names}")
    for a in agents:
        if a.x.shape[0] != n_t:
            raise ReplayError(
                f"agent {a.name!r} has {a.x.shape[0]} samples, the signals have {n_t}; "
                "pass the scene and the signals of the same replay"
            )


def _scene_points(
    agents: Sequence[SceneAgent], robots: Sequence[LoadedRobot], idx: np.ndarray
) -> np.ndarray:
    """(K, 3) points the camera must see: every link frame of every arm at BOX_SAMPLES poses
    over the replay, the paths and the demonstrations."""
    rows = idx[np.unique(np.linspace(0, idx.size - 1, BOX_SAMPLES).round().astype(int))]
    points = [_pad3(a.x)[idx] for a in agents]
    points += [_pad3(a.measured)[idx] for a in agents if a.measured is not None]
    points += [_pad3(pos) for a in agents for pos, _ in a.demos]
    points += [link_positions(r, rows).reshape(-1, 3) for r in robots]
    return np.concatenate(points)


def _log_agent(
    rec: rr.RecordingStream,
    agent: SceneAgent,
    color: np.ndarray,
    t_scene: rr.TimeColumn,
    idx: np.ndarray,
    stride: int,
    diagonal: float,
) -> None:
    """Reproduced path (static), moving labelled marker and the demonstrations of one agent;
    radii are RADIUS_FRACTION of the scene's diagonal [position unit]."""
    r = {key: f * diagonal for key, f in RADIUS_FRACTION.items()}
    part = entity_part(agent.name)
    x = _pad3(agent.x)
    rec.log(f"{part}/path", rr.LineStrips3D([x[idx]], colors=color, radii=r["path"]), static=True)
    named = agent.arm is None  # an arm's name stands at its base, out of the way of the tool
    marker = rr.Points3D.from_fields(
        colors=color, radii=r["marker"], labels=agent.name if named else None, show_labels=named
    )
    rec.log(f"{part}/marker", marker, static=True)
    if agent.arm is not None:
        base = rr.Points3D(agent.arm.T_world_base[:3, 3], colors=color, radii=r["marker"],
                           labels=agent.name, show_labels=True)  # fmt: skip
        rec.log(f"{part}/label", base, static=True)
    rec.send_columns(
        f"{part}/marker", indexes=[t_scene], columns=rr.Points3D.columns(positions=x[idx])
    )
    light = pale(color)
    for k, (pos, mask) in enumerate(agent.demos):
        sel = every(pos.shape[0], stride)
        p, m = _pad3(pos)[sel], mask[sel]
        demo = f"{part}/demos/demo_{k}"
        rec.log(f"{demo}/path", rr.LineStrips3D([p], colors=light, radii=r["demo"]), static=True)
        rec.log(f"{demo}/train", rr.Points3D(p[m], colors=color, radii=r["train"]), static=True)
        filtered = rr.Points3D(p[~m], colors=FILTERED_GREY, radii=r["filtered"])
        rec.log(f"{demo}/filtered", filtered, static=True)


def _log_measured(
    rec: rr.RecordingStream,
    name: str,
    measured: np.ndarray,
    color: np.ndarray,
    t_scene: rr.TimeColumn,
    idx: np.ndarray,
    diagonal: float,
) -> None:
    """A closed-loop replay's measured tool path (T, n) of agent ``name`` (static) and its
    current measured point (display rate), thinner than the commanded ones, muted colour."""
    part = entity_part(name)
    y = _pad3(measured)
    dim = muted(color)
    r = {key: RADIUS_FRACTION[f"measured_{key}"] * diagonal for key in ("path", "marker")}
    path = rr.LineStrips3D([y[idx]], colors=dim, radii=r["path"])
    rec.log(f"{part}/measured_path", path, static=True)
    marker = rr.Points3D.from_fields(colors=dim, radii=r["marker"])
    rec.log(f"{part}/measured_marker", marker, static=True)
    rec.send_columns(
        f"{part}/measured_marker", indexes=[t_scene], columns=rr.Points3D.columns(positions=y[idx])
    )


def _log_goal_changes(
    rec: rr.RecordingStream,
    agents: Sequence[SceneAgent],
    events: Events,
    t: np.ndarray,
    diagonal: float,
) -> None:
    """Per agent whose goal a closed-loop replay moves, a point at each new goal from the
    control step it is set on (at its exact time t (T,) [s]); its label "<agent> goal" shows on
    hover only (near the agent's marker it would cover the agent's name)."""
    for i, agent in enumerate(agents):
        mine = sorted((g for g in events.goals if g.agent == i), key=lambda g: g.step)
        if not mine:
            continue
        entity = f"{entity_part(agent.name)}/goal_changes"
        style = rr.Points3D.from_fields(
            colors=agent_color(i), radii=RADIUS_FRACTION["goal"] * diagonal,
            labels=f"{agent.name} goal", show_labels=False,
        )  # fmt: skip
        rec.log(entity, style, static=True)
        goals = np.stack([_pad3(g.position[None])[0] for g in mine])
        # row k holds goals 0..k: each new goal stays from its step on
        so_far = np.concatenate([goals[: k + 1] for k in range(len(mine))])
        rec.send_columns(
            entity,
            indexes=[rr.TimeColumn(TIMELINE, duration=t[[g.step for g in mine]])],
            columns=rr.Points3D.columns(positions=so_far).partition(np.arange(1, len(mine) + 1)),
        )


def _object_red_at(signals: Signals) -> float:
    """The formation error at which the bar is fully red [position unit]."""
    red_at = ERROR_RED_FRACTION * float(np.max(signals.distance, initial=0.0))
    if red_at <= 0.0:  # all d_ij = 0: fall back on the largest error seen
        red_at = float(np.nanmax(signals.formation_error, initial=0.0)) or 1.0
    return red_at


def _log_object(
    rec: rr.RecordingStream,
    agents: Sequence[SceneAgent],
    signals: Signals,
    t_scene: rr.TimeColumn,
    idx: np.ndarray,
    diagonal: float,
    scene: Any = None,
) -> None:
    """The held object: one bar per link between the two agents, coloured by the worse of its
    formation error (red at ``_object_red_at``) and its tilt (red at TILT_RED_DEG) — for arms
    (``scene`` given) as thick as the collision check's object (``[scene] object_radius``,
    default OBJECT_RADIUS_FRACTION of the link's distance), else a thin line; a pose
    link's object is a box (``viz.rerun.pose``), coloured by the worse of its relative
    position error (its formation error) and its relative rotation error."""
    red_at = _object_red_at(signals)
    pose = signals.pose
    for link, (a, b) in enumerate(signals.links):
        ea = f"object/{link_part(agents[a].name, agents[b].name)}"
        qa = agents[a].quat
        if pose is not None and pose.pose_link[link] and qa is not None:
            badness = np.fmax(
                signals.formation_error[idx, link] / red_at,
                pose.relative_rotation_error[idx, link] / TILT_RED_DEG,
            )
            box = object_box(agents[a].x[idx], qa[idx], _pad3(agents[b].x)[idx])
            log_object_box(rec, ea, box, badness, t_scene)
            continue
        strips = np.stack([_pad3(agents[a].x)[idx], _pad3(agents[b].x)[idx]], axis=1)
        badness = signals.formation_error[idx, link] / red_at
        if signals.tilt is not None:
            tilt = signals.tilt[idx, link] / TILT_RED_DEG
            badness = np.where(np.isnan(tilt), badness, np.fmax(badness, tilt))
        colors = error_colors(badness, 1.0)
        radius = RADIUS_FRACTION["object"] * diagonal
        if scene is not None and signals.distance[link] > 0:  # arms: the check's body
            radius = scene.object_radius or OBJECT_RADIUS_FRACTION * float(signals.distance[link])
        rec.log(ea, rr.LineStrips3D.from_fields(radii=radius), static=True)
        rec.send_columns(
            ea, indexes=[t_scene], columns=rr.LineStrips3D.columns(strips=strips, colors=colors)
        )
