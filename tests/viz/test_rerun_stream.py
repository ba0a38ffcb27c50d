"""Tests of gpdmp_cli.viz.rerun_stream: a replay saved as .rrd and read back, and its errors.

The scene: agent "left" is a UR5 (example-robot-data) driven by a sinusoidal q, agent "right" is
a planar Cartesian agent (n = 2), one link between them; 2 s at 1 kHz, scene at 50 Hz.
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
from numpy.testing import assert_allclose
from rerun.chunk import RrdReader

import gpdmp_cli.viz.rerun_sinks as sinks
import gpdmp_cli.viz.rerun_stream as rerun_stream
from gpdmp_cli.errors import ReplayError
from gpdmp_cli.viz.rerun_stream import (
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
N_DEMOS = 2
SHARE = Path(
    importlib.metadata.distribution("example-robot-data").locate_file("cmeel.prefix/share")
)
UR5 = SHARE / "example-robot-data/robots/ur_description/urdf/ur5_robot.urdf"
SERIES = ("sigma", "kappa", "eta", "phase")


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
    sigma = np.clip(np.abs(np.sin(t))[:, None] * [1.0, 0.5], 0.0, 1.0)
    sigma[:10, 1] = np.nan  # allowed: the series shows a gap
    signals = Signals(
        t=t,
        sigma=sigma,
        kappa=10.0 * sigma / 1.5,
        eta=np.full((T, 2), 5e-4),
        phase=np.exp(-t)[:, None].repeat(2, axis=1),
        leader=(t > 1.0).astype(np.int64),
        formation_error=0.02 * np.abs(np.sin(t))[:, None],
        links=np.array([[0, 1]]),
        distance=np.array([1.0]),
        tilt=30.0 * np.abs(np.sin(t))[:, None],
    )
    return agents, signals


@pytest.fixture(scope="module")
def saved(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """The replay saved once; chunks grouped by entity path as (static, rows, record batch)."""
    agents, signals = _scene()
    path = tmp_path_factory.mktemp("rrd") / "replay.rrd"
    timings = stream_replay(agents, signals, mode="save", path=path, display_rate=DISPLAY)
    chunks: dict[str, list[tuple[bool, int, Any]]] = defaultdict(list)
    for chunk in RrdReader(path).stream().to_chunks():
        chunks[chunk.entity_path].append((chunk.is_static, chunk.num_rows, chunk.to_record_batch()))
    return {"path": path, "agents": agents, "signals": signals, "chunks": chunks, "t": timings}


def _temporal_rows(chunks: dict[str, list[tuple[bool, int, Any]]], entity: str) -> int:
    return sum(rows for static, rows, _ in chunks[entity] if not static)


def _seconds(chunks: dict[str, list[tuple[bool, int, Any]]], entity: str) -> np.ndarray:
    """The ``time`` column of the temporal chunks of ``entity`` [s] (stored as int64 ns)."""
    ns = [rb["time"].to_numpy() for static, _, rb in chunks[entity] if not static]
    return np.concatenate(ns) / np.timedelta64(1, "s")


def _column(chunks: dict[str, list[tuple[bool, int, Any]]], entity: str, name: str) -> list:
    return [
        v for _, _, rb in chunks[entity] if name in rb.schema.names for v in rb[name].to_pylist()
    ]


def test_every_entity_of_the_scene_and_the_signals_is_stored(saved: dict[str, Any]) -> None:
    entities = set(saved["chunks"])
    joints = saved["agents"][0].arm.joint_names
    expected = {"/left/ur5", "/left/tf_static", "/left/base", "/object/left-right"}
    expected |= {f"/left/joints/{j}" for j in joints}
    for name in ("left", "right"):
        expected |= {f"/{name}/path", f"/{name}/marker"}
        for k in range(N_DEMOS):
            expected |= {f"/{name}/demos/demo_{k}/{p}" for p in ("path", "train", "filtered")}
        expected |= {f"/signals/{key}/{name}" for key in SERIES}
    expected |= {"/signals/formation_error/left-right", "/signals/tilt/left-right"}
    expected |= {"/signals/leader"}
    assert expected <= entities, sorted(expected - entities)
    # the tilt at the control rate, as given
    tilt = _column(saved["chunks"], "/signals/tilt/left-right", "Scalars:scalars")
    assert_allclose(np.concatenate(tilt), saved["signals"].tilt[:, 0])
    meshes = [
        e
        for e in entities
        if e.startswith("/left/ur5/visual_geometries/")
        and any("Asset3D:blob" in rb.schema.names for _, _, rb in saved["chunks"][e])
    ]
    assert len(meshes) == 7, "the UR5's package:// meshes (7 .dae files) were not all resolved"
    assert not any(e.startswith("/right/ur5") for e in entities)  # the Cartesian agent has no arm
    assert set(saved["t"]) == {"total_s", "arms_s", "scene_s", "signals_s"}


def test_scene_runs_at_the_display_rate_and_signals_at_the_control_rate(
    saved: dict[str, Any],
) -> None:
    chunks, t = saved["chunks"], saved["signals"].t
    n_frames = int(DISPLAY * DURATION) + 1  # 0, 20 ms, ..., 2 s: the last sample is a frame
    scene = ["/left/marker", "/right/marker", "/object/left-right"]
    scene += [f"/left/joints/{j}" for j in saved["agents"][0].arm.joint_names]
    for entity in scene:
        assert _temporal_rows(chunks, entity) == n_frames, entity
    for entity in [f"/signals/{key}/{n}" for key in SERIES for n in ("left", "right")]:
        assert _temporal_rows(chunks, entity) == t.shape[0], entity
    assert _temporal_rows(chunks, "/signals/leader") == t.shape[0]
    # a rerun duration is int64 ns (seconds are truncated to it): atol 1 ns
    assert_allclose(_seconds(chunks, "/right/marker")[-1], t[-1], rtol=0, atol=1e-9)
    assert_allclose(_seconds(chunks, "/signals/leader"), t - t[0], rtol=0, atol=1e-9)


def test_signal_values_and_marker_positions_round_trip(saved: dict[str, Any]) -> None:
    chunks, signals = saved["chunks"], saved["signals"]
    kappa = np.concatenate(_column(chunks, "/signals/kappa/right", "Scalars:scalars"))
    assert_allclose(kappa, signals.kappa[:, 1], rtol=0, atol=0)  # float64 stored as is
    sigma = np.concatenate(_column(chunks, "/signals/sigma/right", "Scalars:scalars"))
    assert np.isnan(sigma[:10]).all()
    leader = np.concatenate(_column(chunks, "/signals/leader", "Scalars:scalars"))
    assert_allclose(leader, signals.leader)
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


def test_file_has_a_blueprint_and_passes_rrd_verify(saved: dict[str, Any], tmp_path: Path) -> None:
    reader = RrdReader(saved["path"])
    (blueprint,) = reader.blueprints()
    views = set()
    for chunk in reader.stream(store=blueprint).to_chunks():
        rb = chunk.to_record_batch()
        if "ViewBlueprint:class_identifier" in rb.schema.names:
            kind = rb["ViewBlueprint:class_identifier"].to_pylist()[0][0]
            views.add((kind, rb["ViewBlueprint:space_origin"].to_pylist()[0][0]))
    plots = {
        ("TimeSeries", f"/signals/{k}") for k in (*SERIES, "formation_error", "tilt", "leader")
    }
    assert views == {("3D", "/")} | plots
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
        url = server.serve_grpc(grpc_port=_free_port())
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
