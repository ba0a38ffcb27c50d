"""Tests of gpdmp_cli.viz.rerun.stream: a replay saved as .rrd and read back, and its errors.

The scene: agent "left" is a UR5 (example-robot-data) driven by a sinusoidal q, agent "right" is
a planar Cartesian agent (n = 2), one link between them; 2 s at 1 kHz, scene at 50 Hz, signals
binned at the default 100 Hz (10 control samples per bin). The signals carry what the binning
must keep: a one-sample spike (κ of "left"), a one-sample dip (the tilt), NaN gaps at the start,
across three bins and inside one bin (σ̂), a constant (η). Events: the leader changes at 1.001 s,
the left arm's IK flags rise for three steps and for one, "right" is pushed once.
"""

from __future__ import annotations

import importlib.metadata
import os
import shutil
import socket
import subprocess
import sys
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
import pytest
import rerun as rr
from numpy.testing import assert_allclose, assert_array_equal
from rerun.chunk import RrdReader

import gpdmp_cli.viz.rerun.sinks as sinks
import gpdmp_cli.viz.rerun.stream as rerun_stream
from gpdmp_cli.errors import ReplayError
from gpdmp_cli.viz.rerun.blueprint import FILL, PANEL_ASPECT, TITLES, VIEWER_FOV_Y_DEG
from gpdmp_cli.viz.rerun.robot import link_positions, load_robot
from gpdmp_cli.viz.rerun.scene_events import Events, IKFlags, PushEvent
from gpdmp_cli.viz.rerun.stream import (
    SIGNAL_RATE,
    SceneAgent,
    SceneArm,
    Signals,
    display_stride,
    error_colors,
    every,
    stream_replay,
)

RATE = 1000.0  # control rate [Hz]
DISPLAY = 50.0  # scene rate [Hz]
DURATION = 2.0  # [s]
K = round(RATE / SIGNAL_RATE)  # control samples per signal bin
N_DEMOS = 2
SHARE = Path(
    importlib.metadata.distribution("example-robot-data").locate_file("cmeel.prefix/share")
)
UR5 = SHARE / "example-robot-data/robots/ur_description/urdf/ur5_robot.urdf"
SERIES = ("sigma", "kappa", "eta", "phase")
SPIKE_STEP, SPIKE = 1237, 25.0  # κ of "left": one sample far above the rest (<= 6.7)
DIP_STEP, DIP = 777, -5.0  # the tilt: one sample below the rest (>= 0)
GAPS = ((500, 530), (1503, 1506))  # NaN runs [start, stop) of σ̂ "left": over 3 bins, in 1
LEAD_GAP = 10  # σ̂ "right" is NaN for its first samples
PUSH_STEP, PUSH_DX = 777, (0.03, -0.04)  # ‖dx‖ = 0.05
LIMIT_STEPS = (1001, 1004)  # the left arm at a joint limit for steps [1001, 1004)
NOT_CONVERGED_STEP = 1500


def _ur5_joints() -> tuple[str, ...]:
    model = pin.buildModelFromUrdf(str(UR5))
    return tuple(model.names[1:])  # names[0] is pinocchio's "universe"


def _scene() -> tuple[list[SceneAgent], Signals]:
    T = int(DURATION * RATE) + 1
    t = np.arange(T) / RATE
    joints = _ur5_joints()
    q = 0.4 * np.sin(2.0 * np.pi * 0.5 * t[:, None] + np.arange(len(joints)))
    T_world_base = np.eye(4)
    T_world_base[:3, 3] = [0.0, -0.5, 0.1]
    x_left = np.stack([0.4 + 0.1 * np.cos(t), -0.5 + 0.1 * np.sin(t), 0.3 + 0 * t], axis=1)
    x_right = np.stack([0.4 + 0.1 * np.cos(t), 0.5 + 0.1 * np.sin(t)], axis=1)
    mask = (t > 0.3) & (t < 1.7)  # the force filter keeps the middle of each demonstration

    def demos(x: np.ndarray) -> tuple[tuple[np.ndarray, np.ndarray], ...]:
        return tuple((x + 0.01 * (k + 1), mask) for k in range(N_DEMOS))

    agents = [
        SceneAgent("left", x_left, demos(x_left), SceneArm(UR5, T_world_base, joints, q)),
        SceneAgent("right", x_right, demos(x_right)),
    ]
    wave = np.abs(np.sin(t))[:, None] * [1.0, 0.5]
    sigma = np.clip(wave, 0.0, 1.0)
    sigma[:LEAD_GAP, 1] = np.nan  # allowed: the series shows a gap
    for start, stop in GAPS:
        sigma[start:stop, 0] = np.nan
    kappa = 10.0 * wave / 1.5
    kappa[SPIKE_STEP, 0] = SPIKE
    tilt = 30.0 * np.abs(np.sin(t))[:, None]
    tilt[DIP_STEP, 0] = DIP
    signals = Signals(
        t=t,
        sigma=sigma,
        kappa=kappa,
        eta=np.full((T, 2), 5e-4),
        phase=np.exp(-t)[:, None].repeat(2, axis=1),
        leader=(t > 1.0).astype(np.int64),
        formation_error=0.02 * np.abs(np.sin(t))[:, None],
        links=np.array([[0, 1]]),
        distance=np.array([1.0]),
        tilt=tilt,
    )
    return agents, signals


def _events(n_steps: int) -> Events:
    at_limit = np.zeros(n_steps, dtype=bool)
    at_limit[slice(*LIMIT_STEPS)] = True
    converged = np.ones(n_steps, dtype=bool)
    converged[NOT_CONVERGED_STEP] = False
    ik = IKFlags(0, converged, at_limit, np.zeros(n_steps, dtype=bool))
    return Events(pushes=(PushEvent(1, PUSH_STEP, np.array(PUSH_DX)),), ik=(ik,))


Chunks = dict[str, list[tuple[bool, int, Any]]]


def _read(path: Path) -> Chunks:
    """The chunks of an .rrd grouped by entity path as (static, rows, record batch)."""
    chunks: Chunks = defaultdict(list)
    for chunk in RrdReader(path).stream().to_chunks():
        chunks[chunk.entity_path].append((chunk.is_static, chunk.num_rows, chunk.to_record_batch()))
    return chunks


@pytest.fixture(scope="module")
def saved(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """The replay saved once with the default signal rate and the events."""
    agents, signals = _scene()
    path = tmp_path_factory.mktemp("rrd") / "replay.rrd"
    events = _events(signals.t.shape[0])
    timings = stream_replay(
        agents, signals, mode="save", path=path, display_rate=DISPLAY, events=events
    )
    return {"path": path, "agents": agents, "signals": signals, "chunks": _read(path), "t": timings}


def _temporal_rows(chunks: Chunks, entity: str) -> int:
    return sum(rows for static, rows, _ in chunks[entity] if not static)


def _seconds(chunks: Chunks, entity: str) -> np.ndarray:
    """The ``time`` column of the temporal chunks of ``entity`` [s] (stored as int64 ns)."""
    ns = [rb["time"].to_numpy() for static, _, rb in chunks[entity] if not static]
    return np.concatenate(ns) / np.timedelta64(1, "s")


def _column(chunks: Chunks, entity: str, name: str) -> list:
    return [
        v for _, _, rb in chunks[entity] if name in rb.schema.names for v in rb[name].to_pylist()
    ]


def _series(chunks: Chunks, entity: str) -> tuple[np.ndarray, np.ndarray]:
    """(steps, values) of a Scalars series, sorted by time; steps are the control steps of the
    stored times, checked to be exactly on a step (a rerun duration is int64 ns: atol 1 ns)."""
    seconds = _seconds(chunks, entity)
    values = np.concatenate(
        [
            np.asarray(rb["Scalars:scalars"].to_pylist(), dtype=np.float64).reshape(-1)
            for static, _, rb in chunks[entity]
            if not static
        ]
    )
    order = np.argsort(seconds, kind="stable")
    steps = np.rint(seconds[order] * RATE).astype(np.int64)
    assert_allclose(seconds[order], steps / RATE, rtol=0, atol=1e-9)
    return steps, values[order]


def _continuous(signals: Signals, agents: list[SceneAgent]) -> dict[str, np.ndarray]:
    """Every continuous signal of the scene by entity path, (T,) at the control rate."""
    out = {
        f"/signals/{key}/{a.name}": getattr(signals, key)[:, i]
        for key in SERIES
        for i, a in enumerate(agents)
    }
    assert signals.tilt is not None
    out["/signals/formation_error/left-right"] = signals.formation_error[:, 0]
    out["/signals/tilt/left-right"] = signals.tilt[:, 0]
    return out


def test_every_entity_of_the_scene_and_the_signals_is_stored(saved: dict[str, Any]) -> None:
    entities = set(saved["chunks"])
    joints = saved["agents"][0].arm.joint_names
    expected = {"/left/ur5", "/left/tf_static", "/left/base", "/left/label"}
    expected |= {"/object/left-right"} | {f"/left/joints/{j}" for j in joints}
    for name in ("left", "right"):
        expected |= {f"/{name}/path", f"/{name}/marker"}
        for k in range(N_DEMOS):
            expected |= {f"/{name}/demos/demo_{k}/{p}" for p in ("path", "train", "filtered")}
    expected |= set(_continuous(saved["signals"], saved["agents"]))
    expected |= {"/signals/leader", "/signals/ik/left", "/signals/push/right"}
    assert expected <= entities, sorted(expected - entities)
    meshes = [
        e
        for e in entities
        if e.startswith("/left/ur5/visual_geometries/")
        and any("Asset3D:blob" in rb.schema.names for _, _, rb in saved["chunks"][e])
    ]
    assert len(meshes) == 7, "the UR5's package:// meshes (7 .dae files) were not all resolved"
    assert not any(e.startswith("/right/ur5") for e in entities)  # the Cartesian agent has no arm
    assert "/signals/ik/right" not in entities and "/signals/push/left" not in entities
    assert set(saved["t"]) == {"total_s", "arms_s", "scene_s", "signals_s"}


def test_scene_runs_at_the_display_rate(saved: dict[str, Any]) -> None:
    chunks, t = saved["chunks"], saved["signals"].t
    idx = every(t.shape[0], display_stride(t, DISPLAY))
    assert idx.size == int(DISPLAY * DURATION) + 1  # 0, 20 ms, ..., 2 s: the last is a frame
    for entity in ["/left/marker", "/right/marker", "/object/left-right"]:
        # a rerun duration is int64 ns (seconds are truncated to it): atol 1 ns
        assert_allclose(_seconds(chunks, entity), t[idx] - t[0], rtol=0, atol=1e-9)
    for j in saved["agents"][0].arm.joint_names:
        # a joint is logged at the scene frames where it moved (deadband), first and last kept
        seconds = _seconds(chunks, f"/left/joints/{j}")
        frames = np.rint(seconds * RATE).astype(int)
        assert np.isin(frames, idx).all() and frames[0] == 0 and frames[-1] == idx[-1], j
        assert frames.size > idx.size // 2, j  # the sinusoid moves: most frames are kept


def test_signals_keep_every_bin_min_and_max_at_its_true_time_and_height(
    saved: dict[str, Any],
) -> None:
    """The per-bin min/max of every continuous signal, read back: each stored point is a
    control sample (its exact step and value), each bin's extremes are among them, at most
    two per bin (plus the first and last samples and a NaN that marks a gap)."""
    chunks = saved["chunks"]
    n_t = saved["signals"].t.shape[0]
    n_bins = -(-n_t // K)
    for entity, values in _continuous(saved["signals"], saved["agents"]).items():
        steps, stored = _series(chunks, entity)
        assert np.all(np.diff(steps) > 0), entity
        assert_array_equal(stored, values[steps], err_msg=entity)  # float64 as is, NaN too
        assert steps[0] == 0 and steps[-1] == n_t - 1, entity
        nan_bins = len({s // K for s in np.flatnonzero(np.isnan(values))})
        assert steps.size <= 2 * n_bins + 2 + nan_bins, entity
        for b in range(n_bins):
            window = values[b * K : (b + 1) * K]
            if np.isnan(window).all():
                continue
            kept = stored[(steps >= b * K) & (steps < (b + 1) * K)]
            kept = kept[np.isfinite(kept)]
            # a constant run keeps only its ends, which may lie in other bins
            if kept.size == 0:
                assert np.nanmin(window) == np.nanmax(window), (entity, b)
                continue
            assert kept.max() == np.nanmax(window) and kept.min() == np.nanmin(window), (entity, b)


def test_a_one_sample_spike_and_dip_stay_at_their_step_and_height(saved: dict[str, Any]) -> None:
    chunks = saved["chunks"]
    steps, kappa = _series(chunks, "/signals/kappa/left")
    assert kappa[steps == SPIKE_STEP].tolist() == [SPIKE]
    assert kappa.max() == SPIKE
    steps, tilt = _series(chunks, "/signals/tilt/left-right")
    assert tilt[steps == DIP_STEP].tolist() == [DIP]
    # the binning thinned the series: ~2 points per 10-sample bin, not all 2001 samples
    assert steps.size < 0.25 * saved["signals"].t.shape[0]


def test_a_nan_gap_stays_a_gap(saved: dict[str, Any]) -> None:
    """Between the last stored sample before a NaN run and the first after it lies a stored
    NaN, so the viewer breaks the line there instead of bridging the gap."""
    steps, sigma = _series(saved["chunks"], "/signals/sigma/left")
    for start, stop in GAPS:
        before = steps < start
        after = steps >= stop
        inside = ~before & ~after
        assert np.isnan(sigma[inside]).any(), (start, stop)
        assert np.isfinite(sigma[before][-1]) and np.isfinite(sigma[after][0])
    nan_steps = steps[np.isnan(sigma)]
    assert all(any(a <= k < b for a, b in GAPS) for k in nan_steps), nan_steps
    steps, sigma = _series(saved["chunks"], "/signals/sigma/right")
    assert steps[0] == 0 and np.isnan(sigma[0])  # the leading gap
    assert np.isfinite(sigma[steps >= LEAD_GAP]).all()


def test_a_constant_signal_keeps_its_two_ends(saved: dict[str, Any]) -> None:
    steps, eta = _series(saved["chunks"], "/signals/eta/left")
    assert steps.tolist() == [0, saved["signals"].t.shape[0] - 1]
    assert eta.tolist() == [5e-4, 5e-4]


def test_events_are_at_their_exact_control_step(saved: dict[str, Any]) -> None:
    chunks = saved["chunks"]

    def lane(entity: str) -> list[tuple[int, str]]:
        seconds = _seconds(chunks, entity)
        states = [s[0] for s in _column(chunks, entity, "StateChange:state")]
        steps = np.rint(seconds * RATE).astype(int)
        assert_allclose(seconds, steps / RATE, rtol=0, atol=1e-9)
        return sorted(zip(steps.tolist(), states, strict=True))

    # leader = (t > 1.0): "right" from step 1001, between two signal bins' min/max points
    assert lane("/signals/leader") == [(0, "left"), (1001, "right")]
    assert lane("/signals/ik/left") == [
        (0, "ok"),
        (LIMIT_STEPS[0], "joint limit"),
        (LIMIT_STEPS[1], "ok"),
        (NOT_CONVERGED_STEP, "IK not converged"),
        (NOT_CONVERGED_STEP + 1, "ok"),
    ]
    steps, size = _series(chunks, "/signals/push/right")
    assert steps.tolist() == [PUSH_STEP]
    assert_allclose(size, [0.05], rtol=1e-12)  # ‖(0.03, -0.04)‖, float64 as is


def test_signal_rate_at_the_control_rate_keeps_every_sample(tmp_path: Path) -> None:
    agents, signals = _scene()
    path = tmp_path / "unbinned.rrd"
    stream_replay(agents, signals, mode="save", path=path, display_rate=DISPLAY, signal_rate=RATE)
    chunks = _read(path)
    for entity, values in _continuous(signals, agents).items():
        steps, stored = _series(chunks, entity)
        assert_array_equal(steps, np.arange(signals.t.shape[0]), err_msg=entity)
        assert_array_equal(stored, values, err_msg=entity)


def test_bad_rates_raise() -> None:
    agents, signals = _scene()
    with pytest.raises(ReplayError, match="signal_rate must be a positive number of Hz"):
        stream_replay(agents, signals, path=Path("unused.rrd"), signal_rate=0.0)
    with pytest.raises(ReplayError, match="display_rate must be a positive number of Hz"):
        stream_replay(agents, signals, path=Path("unused.rrd"), display_rate=float("nan"))


def test_marker_positions_round_trip(saved: dict[str, Any]) -> None:
    chunks, signals = saved["chunks"], saved["signals"]
    marker = np.array(_column(chunks, "/right/marker", "Points3D:positions")).reshape(-1, 3)
    idx = every(signals.t.shape[0], display_stride(signals.t, DISPLAY))
    x = saved["agents"][1].x
    # float32 positions: 1e-6 relative is the float32 resolution; z is the zero padding of n = 2
    assert_allclose(marker, np.c_[x[idx], np.zeros(idx.size)], rtol=1e-6, atol=1e-7)


def test_robot_root_is_attached_at_the_base_pose(saved: dict[str, Any]) -> None:
    chunks = saved["chunks"]
    assert _column(chunks, "/left/base", "Transform3D:parent_frame") == [["tf#/"]]
    assert _column(chunks, "/left/base", "Transform3D:child_frame") == [["left/world"]]
    translation = _column(chunks, "/left/base", "Transform3D:translation")
    assert_allclose(np.ravel(translation), [0.0, -0.5, 0.1], atol=1e-7)  # float32 storage
    children = {c[0] for c in _column(chunks, "/left/tf_static", "Transform3D:child_frame")}
    assert "left/base_link" in children  # the URDF's frames carry the agent's prefix
    parent = _column(chunks, "/left/joints/elbow_joint", "Transform3D:parent_frame")
    assert set(map(tuple, parent)) == {("left/upper_arm_link",)}


def test_demo_training_and_filtered_samples_are_apart(saved: dict[str, Any]) -> None:
    chunks, signals = saved["chunks"], saved["signals"]
    pos, mask = saved["agents"][1].demos[0]
    sel = every(pos.shape[0], display_stride(signals.t, DISPLAY))
    train = np.array(_column(chunks, "/right/demos/demo_0/train", "Points3D:positions"))
    filtered = np.array(_column(chunks, "/right/demos/demo_0/filtered", "Points3D:positions"))
    assert train.reshape(-1, 3).shape[0] == mask[sel].sum()
    assert filtered.reshape(-1, 3).shape[0] == (~mask[sel]).sum()
    train_color = _column(chunks, "/right/demos/demo_0/train", "Points3D:colors")
    filtered_color = _column(chunks, "/right/demos/demo_0/filtered", "Points3D:colors")
    assert train_color != filtered_color


def test_bar_colour_goes_from_green_to_red_with_the_formation_error() -> None:
    rgb = error_colors(np.array([0.0, 0.5, 1.0, 3.0, np.nan]), red_at=1.0)
    assert rgb[0].tolist() == [0, 200, 0]
    assert rgb[1, 0] == 127 and rgb[1, 1] == 100
    assert rgb[2].tolist() == rgb[3].tolist() == [255, 0, 0]  # saturates past red_at
    assert rgb[4].tolist() == [150, 150, 150]  # NaN: grey


def test_bar_is_coloured_by_its_error(saved: dict[str, Any]) -> None:
    colors = _column(saved["chunks"], "/object/left-right", "LineStrips3D:colors")
    assert len({c[0] for c in colors}) > 1  # the error varies, so does the colour


def _blueprint_views(path: Path) -> dict[str, dict[str, Any]]:
    """The views of the .rrd's default blueprint by display name: their ViewBlueprint fields
    and their properties ("<Property>:<field>": value), read back with RrdReader."""
    reader = RrdReader(path)
    (blueprint,) = reader.blueprints()
    fields: dict[str, dict[str, Any]] = defaultdict(dict)
    for chunk in reader.stream(store=blueprint).to_chunks():
        rb = chunk.to_record_batch()
        parts = chunk.entity_path.strip("/").split("/")
        if parts[0] != "view":
            continue
        for name in rb.schema.names:
            if ":" in name:
                fields["/".join(parts[:2])][name] = rb[name].to_pylist()[-1]
    return {f["ViewBlueprint:display_name"][0]: f for f in fields.values()}


def test_blueprint_has_the_scene_and_one_plot_per_signal(saved: dict[str, Any]) -> None:
    views = _blueprint_views(saved["path"])
    kinds = {
        name: (v["ViewBlueprint:class_identifier"][0], v["ViewBlueprint:space_origin"][0])
        for name, v in views.items()
    }
    # the scene has a push; its signals are in the default unit, "units" (not metres)
    error_title = TITLES["formation_error"].format(unit="units") + " and push ‖dx‖"
    plots = {TITLES[k] for k in ("sigma", "kappa", "eta", "tilt", "phase")} | {error_title}
    assert kinds == {"scene": ("3D", "/")} | {n: ("TimeSeries", "/signals") for n in plots} | {
        TITLES["events"]: ("StateTimeline", "/signals")
    }
    contents = {name: v["ViewContents:query"] for name, v in views.items()}
    assert contents["scene"] == ["+ /**", "- /signals/**"]
    assert contents[TITLES["eta"]] == ["$origin/eta/**"]  # η on its own plot
    assert contents[error_title] == ["$origin/formation_error/**", "$origin/push/**"]
    assert contents[TITLES["events"]] == ["$origin/leader", "$origin/ik/**"]
    whole = {"start": 0, "end": int(DURATION * 1e9)}  # [ns]: the whole replay, not a window
    for name in (*plots, TITLES["events"]):
        assert views[name]["TimeAxis:view_range"] == [whole], name
        assert views[name]["VisibleTimeRanges:ranges"] == [{"timeline": "time", "range": whole}]
    for name in plots:
        assert views[name]["PlotLegend:visible"] == [True], name
    # y ranges fitted to the data: η constant 5e-4 -> ±10 %; the tilt [-5, 30] deg padded 5 %
    assert_allclose(views[TITLES["eta"]]["ScalarAxis:range"], [[4.5e-4, 5.5e-4]], rtol=1e-12)
    assert_allclose(views[TITLES["tilt"]]["ScalarAxis:range"], [[-6.75, 31.75]], rtol=1e-6)
    assert views[TITLES["sigma"]]["ScalarAxis:range"] == [[-0.02, 1.02]]


def test_the_camera_sees_the_whole_robot_and_every_path(saved: dict[str, Any]) -> None:
    """Every link frame of the arm (at each scene frame) and every path and demonstration
    sample lies inside the 3-D panel (VIEWER_FOV_Y_DEG high, PANEL_ASPECT wide) seen from the
    stored default camera, and the farthest ones reach FILL of it."""
    eye_controls = _blueprint_views(saved["path"])["scene"]
    eye = np.array(eye_controls["EyeControls3D:position"][0])
    target = np.array(eye_controls["EyeControls3D:look_target"][0])
    assert eye_controls["EyeControls3D:eye_up"] == [[0.0, 0.0, 1.0]]
    agents, t = saved["agents"], saved["signals"].t
    idx = every(t.shape[0], display_stride(t, DISPLAY))
    robot = load_robot("left", agents[0].arm)
    points = [link_positions(robot, idx).reshape(-1, 3)]
    for a in agents:
        pad = np.zeros((a.x.shape[0], 3 - a.x.shape[1]))
        points += [np.c_[a.x, pad]] + [np.c_[p, pad] for p, _ in a.demos]
    p = np.concatenate(points) - eye
    forward = (target - eye) / np.linalg.norm(target - eye)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    tan_up = np.tan(np.radians(VIEWER_FOV_Y_DEG) / 2)
    depth = p @ forward
    reach = np.c_[np.abs(p @ right) / (depth * tan_up * PANEL_ASPECT), np.abs(p @ up) / (
        depth * tan_up)]  # fmt: skip
    assert np.all(depth > 0)
    # inside FILL (the box's margin keeps the points, float32 in the file, well inside it)
    assert reach.max() <= FILL
    # and the camera is not simply far away: beside the margin (5 % of the box's diagonal
    # around each point) the scene reaches 0.68 of the panel here
    assert reach.max() > 0.6


def test_file_passes_rrd_verify(saved: dict[str, Any], tmp_path: Path) -> None:
    exe = Path(sys.executable).with_name("rerun")
    cli = str(exe) if exe.is_file() else shutil.which("rerun")
    assert cli is not None, "the rerun CLI of rerun-sdk is not installed"
    env = {**os.environ, "CI": "true", "HOME": str(tmp_path)}
    out = subprocess.run(
        [cli, "rrd", "verify", str(saved["path"])], env=env, capture_output=True, timeout=60
    )
    assert out.returncode == 0, out.stderr.decode(errors="replace")


def test_display_stride_and_indices_keep_the_last_sample() -> None:
    t = np.arange(1001) / 1000.0
    assert display_stride(t, 50.0) == 20
    assert display_stride(t, 5000.0) == 1  # never more frames than samples
    idx = every(1003, 20)
    assert idx[-1] == 1002 and np.all(np.diff(idx[:-1]) == 20)


def test_bad_mode_and_save_without_path_raise() -> None:
    agents, signals = _scene()
    with pytest.raises(ReplayError, match="unknown Rerun mode 'file'"):
        stream_replay(agents, signals, mode="file")
    with pytest.raises(ReplayError, match="needs a path"):
        stream_replay(agents, signals, mode="save")


def test_unknown_joint_and_missing_folder_raise(tmp_path: Path) -> None:
    agents, signals = _scene()
    arm = agents[0].arm
    assert arm is not None
    bad_arm = SceneArm(arm.urdf_path, arm.T_world_base, ("nope", *arm.joint_names[1:]), arm.q)
    bad = [SceneAgent("left", agents[0].x, arm=bad_arm), agents[1]]
    with pytest.raises(ReplayError, match=r"joints \['nope'\] are not in ur5_robot.urdf"):
        stream_replay(bad, signals, path=tmp_path / "a.rrd")
    with pytest.raises(ReplayError, match="does not exist"):
        stream_replay(agents, signals, path=tmp_path / "missing" / "a.rrd")
    assert not (tmp_path / "a.rrd").exists()


def test_spawn_without_a_viewer_executable_raises(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    agents, signals = _scene()
    monkeypatch.setattr(sys, "executable", str(tmp_path / "python"))
    monkeypatch.setenv("PATH", str(tmp_path))
    with pytest.raises(ReplayError, match="no `rerun` viewer executable"):
        stream_replay(agents, signals, mode="spawn")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_connect_with_nothing_listening_raises() -> None:
    agents, signals = _scene()
    url = f"rerun+http://127.0.0.1:{_free_port()}/proxy"
    with pytest.raises(ReplayError, match="no Rerun viewer is listening"):
        stream_replay(agents, signals, mode="connect", url=url)
    with pytest.raises(ReplayError, match="invalid Rerun URL"):
        stream_replay(agents, signals, mode="connect", url="http://127.0.0.1:9876")


def test_connect_streams_to_a_listening_grpc_server() -> None:
    """A second recording's gRPC server stands in for a viewer: the flush must succeed."""
    agents, signals = _scene()
    with rr.RecordingStream("viewer-stand-in") as server:
        url = server.serve_relay(grpc_port=_free_port())
        timings = stream_replay(agents, signals, mode="connect", url=url)
    assert timings["total_s"] > 0


def test_serve_starts_the_servers_and_reports_the_web_address(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    agents, signals = _scene()
    web_port = _free_port()
    monkeypatch.setattr(sinks, "WEB_PORT", web_port)
    monkeypatch.setattr(rerun_stream, "serve_until_interrupted", lambda: None)  # no Ctrl-C wait
    seen: list[tuple[str, bool]] = []

    def on_serve(address: str) -> None:
        with socket.socket() as probe:
            seen.append((address, probe.connect_ex(("127.0.0.1", web_port)) == 0))

    grpc_port = _free_port()
    url = f"rerun+http://127.0.0.1:{grpc_port}/proxy"
    stream_replay(agents, signals, mode="serve", url=url, on_serve=on_serve)
    ((address, web_up),) = seen
    assert address.startswith(f"http://127.0.0.1:{web_port}/?url=rerun%2Bhttp")
    assert str(grpc_port) in address and web_up


def test_serve_on_a_busy_port_raises() -> None:
    agents, signals = _scene()
    with socket.socket() as busy:
        busy.bind(("0.0.0.0", 0))
        busy.listen()
        url = f"rerun+http://127.0.0.1:{busy.getsockname()[1]}/proxy"
        with pytest.raises(ReplayError, match="already in use"):
            stream_replay(agents, signals, mode="serve", url=url)


def test_scene_containers_reject_bad_input() -> None:
    agents, signals = _scene()
    with pytest.raises(ReplayError, match="without '/'"):
        SceneAgent("a/b", agents[1].x)
    with pytest.raises(ReplayError, match="reserved"):
        SceneAgent("signals", agents[1].x)
    with pytest.raises(ReplayError, match=r"n in 1..3"):
        SceneAgent("c", np.zeros((5, 4)))
    with pytest.raises(ReplayError, match="signals are for 2 agents"):
        stream_replay(agents[:1], signals, path=Path("unused.rrd"))
    with pytest.raises(ReplayError, match="strictly increasing"):
        Signals(**{**vars(signals), "t": signals.t[::-1].copy()})
