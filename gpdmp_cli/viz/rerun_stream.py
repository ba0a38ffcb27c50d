"""Stream a cooperative replay to Rerun: arms, paths, demonstrations, the held object, signals.

One timeline ``time`` (a duration, seconds since ``t[0]``). The 3-D scene is decimated to the
display rate (every ``stride``-th control sample, stride = round(control rate / display rate),
plus always the last sample); the signals keep every control sample. Entity paths, with ``<a>``
an agent name, ``<robot>`` the robot name in its URDF and ``<a>-<b>`` a link:

    /<a>/<robot>/...                  URDF geometry (rerun's URDF loader), frames "<a>/<link>"
    /<a>/tf_static                    the URDF's joint origins (static Transform3D)
    /<a>/base                         static Transform3D "tf#/" -> "<a>/<root link>" = T_world_base
    /<a>/joints/<joint>               Transform3D of each actuated joint (display rate)
    /<a>/path, /<a>/marker            static LineStrips3D of x; Points3D of the current x
    /<a>/demos/demo_<k>/{path,train,filtered}
                                      demonstration k: static LineStrips3D; Points3D of the
                                      training samples (mask True) and of the filtered-out ones
    /object/<a>-<b>                   LineStrips3D bar between a and b (display rate), green at
                                      zero formation error, red at ERROR_RED_FRACTION * max(d)
    /signals/{sigma,kappa,eta,phase}/<a>, /signals/{formation_error,tilt}/<a>-<b>,
    /signals/leader                   Scalars (control rate), styled by static SeriesLines; tilt
                                      [deg] only when the signals have it

Positions are in the world frame, in the position unit of the model (metres for arms); radii
are in UI points, so the drawing does not depend on that unit. Demonstrations are drawn with
the scene's stride. Joint values are not clamped to the URDF limits: the robot shows what was
commanded.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from gpdmp_cli.errors import ReplayError
from gpdmp_cli.viz.rerun_robot import entity_part, load_robot, log_robot
from gpdmp_cli.viz.rerun_sinks import check_sink, open_sink, serve_until_interrupted
from gpdmp_cli.viz.scene import SceneAgent, SceneArm, Signals

__all__ = ["SceneAgent", "SceneArm", "Signals", "default_blueprint", "stream_replay"]

TIMELINE = "time"
#: The bar is fully red when the formation error reaches this fraction of the largest d_ij.
ERROR_RED_FRACTION = 0.05
SERIES = ("sigma", "kappa", "eta", "phase")
SERIES_TITLES = {
    "sigma": "σ̂ normalised uncertainty [1]",
    "kappa": "κ coupling gain [1]",
    "eta": "η [1]",
    "phase": "phase s [1]",
    "formation_error": "formation error (each link's kind)",
    "tilt": "object tilt [deg]",
    "leader": "leader (agent index)",
}
PALETTE = np.array(
    [[31, 119, 180], [255, 127, 14], [44, 160, 44], [214, 39, 40], [148, 103, 189],
     [140, 86, 75], [227, 119, 194], [127, 127, 127], [188, 189, 34], [23, 190, 207]],
    dtype=np.uint8,
)  # fmt: skip
FILTERED_GREY = np.array([150, 150, 150], dtype=np.uint8)
UI = rr.components.Radius.ui_points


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
) -> dict[str, float]:
    """Log the replay of ``agents`` with ``signals`` to Rerun and return timings [s].

    mode: "save" (write ``path``, an .rrd with the default blueprint), "spawn" (start a viewer),
    "connect" (to the gRPC ``url``, default rerun+http://127.0.0.1:9876/proxy) or "serve" (a
    gRPC server on the port of ``url`` and a web viewer on port 9090; blocks until Ctrl-C, after
    calling ``on_serve(web_viewer_address)`` if given). display_rate: scene rate [Hz].
    recording_id: the recording's id (gpdmp passes the run id of its outputs; None: random).
    Returns {"total_s", "arms_s", "scene_s", "signals_s"}. Raises ReplayError on bad input or
    when the viewer cannot be reached.
    """
    tic = time.perf_counter()
    check_sink(mode, path)
    if not (np.isfinite(display_rate) and display_rate > 0):
        raise ReplayError(f"display_rate must be a positive number of Hz, got {display_rate!r}")
    _check_team(agents, signals)
    stride = display_stride(signals.t, display_rate)
    idx = every(signals.t.shape[0], stride)
    robots = [load_robot(a.name, a.arm) for a in agents if a.arm is not None]  # before any I/O
    timings: dict[str, float] = {}
    with rr.RecordingStream(app_id, recording_id=recording_id) as rec:
        address = open_sink(rec, mode, path, url, default_blueprint())
        t_all = signals.t - signals.t[0]
        t_scene = rr.TimeColumn(TIMELINE, duration=t_all[idx])
        lap = time.perf_counter()
        for robot in robots:
            log_robot(rec, robot, t_scene, idx)
        timings["arms_s"] = time.perf_counter() - lap
        lap = time.perf_counter()
        for i, agent in enumerate(agents):
            _log_agent(rec, agent, PALETTE[i % len(PALETTE)], t_scene, idx, stride)
        _log_object(rec, agents, signals, t_scene, idx)
        timings["scene_s"] = time.perf_counter() - lap
        lap = time.perf_counter()
        _log_signals(rec, agents, signals, rr.TimeColumn(TIMELINE, duration=t_all))
        timings["signals_s"] = time.perf_counter() - lap
        if mode in ("spawn", "connect"):
            try:
                rec.flush(timeout_sec=10.0)
            except RuntimeError as exc:
                raise ReplayError(f"the Rerun viewer did not take the data ({exc})") from None
        if mode == "serve":
            timings["total_s"] = time.perf_counter() - tic
            if on_serve is not None:
                on_serve(address)
            serve_until_interrupted()
    timings.setdefault("total_s", time.perf_counter() - tic)
    return timings


def display_stride(t: np.ndarray, display_rate: float) -> int:
    """Samples of t (T,) [s] per scene frame at display_rate [Hz]: round(1 / (rate dt)), >= 1."""
    dt = float(np.median(np.diff(t))) if t.shape[0] > 1 else 1.0
    return max(1, round(1.0 / (display_rate * dt)))


def every(n: int, stride: int) -> np.ndarray:
    """Indices 0, stride, 2 stride, ... of n samples, plus always the last one n - 1."""
    idx = np.arange(0, n, stride)
    return idx if idx[-1] == n - 1 else np.append(idx, n - 1)


def default_blueprint() -> rrb.Blueprint:
    """The 3-D scene beside a grid of the time series (σ̂, κ, η, phase, formation error, leader)."""
    plots = [
        rrb.TimeSeriesView(origin=f"/signals/{key}", name=title)
        for key, title in SERIES_TITLES.items()
    ]
    scene = rrb.Spatial3DView(origin="/", contents=["+ /**", "- /signals/**"], name="scene")
    return rrb.Blueprint(
        rrb.Horizontal(scene, rrb.Grid(*plots, grid_columns=2), column_shares=[3, 2]),
        collapse_panels=False,
    )


def _pad3(x: np.ndarray) -> np.ndarray:
    """(T, n) positions, n in 1..3, as (T, 3) with zeros in the missing coordinates."""
    out = np.zeros((x.shape[0], 3))
    out[:, : x.shape[1]] = x
    return out


def _link_part(agents: Sequence[SceneAgent], a: int, b: int) -> str:
    """The entity-path segment "<a>-<b>" of the link between agents a and b."""
    return f"{entity_part(agents[a].name)}-{entity_part(agents[b].name)}"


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


def _log_agent(
    rec: rr.RecordingStream,
    agent: SceneAgent,
    color: np.ndarray,
    t_scene: rr.TimeColumn,
    idx: np.ndarray,
    stride: int,
) -> None:
    """Reproduced path (static), moving marker and the demonstrations of one agent."""
    part = entity_part(agent.name)
    x = _pad3(agent.x)
    rec.log(f"{part}/path", rr.LineStrips3D([x[idx]], colors=color, radii=UI(1.5)), static=True)
    rec.log(f"{part}/marker", rr.Points3D.from_fields(colors=color, radii=UI(6.0)), static=True)
    rec.send_columns(
        f"{part}/marker", indexes=[t_scene], columns=rr.Points3D.columns(positions=x[idx])
    )
    pale = (0.5 * color + 0.5 * 255).astype(np.uint8)
    for k, (pos, mask) in enumerate(agent.demos):
        sel = every(pos.shape[0], stride)
        p, m = _pad3(pos)[sel], mask[sel]
        demo = f"{part}/demos/demo_{k}"
        rec.log(f"{demo}/path", rr.LineStrips3D([p], colors=pale, radii=UI(0.75)), static=True)
        rec.log(f"{demo}/train", rr.Points3D(p[m], colors=color, radii=UI(2.5)), static=True)
        rec.log(
            f"{demo}/filtered", rr.Points3D(p[~m], colors=FILTERED_GREY, radii=UI(1.5)), static=True
        )


def error_colors(error: np.ndarray, red_at: float) -> np.ndarray:
    """(K, 3) uint8 colours of errors (K,): green at 0, red from ``red_at`` on, grey for NaN."""
    s = np.clip(np.abs(error) / red_at, 0.0, 1.0)
    rgb = np.stack([255.0 * s, 200.0 * (1.0 - s), np.zeros_like(s)], axis=1)
    rgb[~np.isfinite(error)] = FILTERED_GREY
    return rgb.astype(np.uint8)


def _log_object(
    rec: rr.RecordingStream,
    agents: Sequence[SceneAgent],
    signals: Signals,
    t_scene: rr.TimeColumn,
    idx: np.ndarray,
) -> None:
    """The held object: one bar per link between the two agents, coloured by its error."""
    red_at = ERROR_RED_FRACTION * float(np.max(signals.distance, initial=0.0))
    if red_at <= 0.0:  # all d_ij = 0: fall back on the largest error seen
        red_at = float(np.nanmax(signals.formation_error, initial=0.0)) or 1.0
    for link, (a, b) in enumerate(signals.links):
        ea = f"object/{_link_part(agents, a, b)}"
        strips = np.stack([_pad3(agents[a].x)[idx], _pad3(agents[b].x)[idx]], axis=1)
        colors = error_colors(signals.formation_error[idx, link], red_at)
        rec.log(ea, rr.LineStrips3D.from_fields(radii=UI(4.0)), static=True)
        rec.send_columns(
            ea, indexes=[t_scene], columns=rr.LineStrips3D.columns(strips=strips, colors=colors)
        )


def _log_signals(
    rec: rr.RecordingStream, agents: Sequence[SceneAgent], signals: Signals, t_all: rr.TimeColumn
) -> None:
    """Every signal at the control rate, one entity per series."""

    def series(
        entity: str,
        values: np.ndarray,
        name: str,
        color: np.ndarray,
        interpolation: rr.components.InterpolationMode | None = None,
    ) -> None:
        style = rr.SeriesLines(names=name, colors=color, interpolation_mode=interpolation)
        rec.log(entity, style, static=True)
        rec.send_columns(entity, indexes=[t_all], columns=rr.Scalars.columns(scalars=values))

    for key in SERIES:
        values = np.asarray(getattr(signals, key), dtype=np.float64)
        for i, agent in enumerate(agents):
            color = PALETTE[i % len(PALETTE)]
            series(f"signals/{key}/{entity_part(agent.name)}", values[:, i], agent.name, color)
    for link, (a, b) in enumerate(signals.links):
        label = f"{agents[a].name}-{agents[b].name}"
        entity = f"signals/formation_error/{_link_part(agents, a, b)}"
        series(entity, signals.formation_error[:, link], label, PALETTE[(link + 3) % len(PALETTE)])
    if signals.tilt is not None:
        for link, (a, b) in enumerate(signals.links):
            label = f"{agents[a].name}-{agents[b].name}"
            series(f"signals/tilt/{_link_part(agents, a, b)}", signals.tilt[:, link], label,
                   PALETTE[(link + 3) % len(PALETTE)])  # fmt: skip
    series(
        "signals/leader",
        signals.leader.astype(np.float64),
        "leader",
        PALETTE[7],
        rr.components.InterpolationMode.StepAfter,
    )
