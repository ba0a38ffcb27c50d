"""The raw robot recordings of Exps 1-2 (data/generate_robot.py): the simulation is deterministic
and physically consistent, and the committed files decode to it (read here with gzip + numpy and
rosbags' AnyReader, independently of gpdmp's readers)."""

from __future__ import annotations

import gzip
import importlib.util
import io
import sys
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
import pytest
from numpy.testing import assert_allclose

from gpdmp_cli.config import load_config
from gpdmp_cli.robot import load_robot, tool_pose, tool_positions

pytestmark = pytest.mark.slow  # regenerates the bundled robot logs (about 25 s)

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "data"
BAG = DATA / "exp2_teaching"
N = 100_001
ROWS = N - 100 + 5  # dropped, duplicated


def _load_generator() -> ModuleType:
    name = "gpdmp_data_generate_robot"
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, DATA / "generate_robot.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # dataclasses look their module up here
    spec.loader.exec_module(module)
    return module


gen = _load_generator()


@pytest.fixture(scope="module")
def exp1() -> dict:
    return gen.simulate_teaching(1, gen.make_rng(1))


@pytest.fixture(scope="module")
def exp2() -> dict:
    return gen.simulate_teaching(2, gen.make_rng(2))


def _arrays(teaching) -> dict[str, np.ndarray]:
    return {k: v for k, v in vars(teaching).items() if isinstance(v, np.ndarray)}


def test_simulation_is_deterministic(exp1: dict) -> None:
    again = gen.simulate_teaching(1, gen.make_rng(1))
    for side in gen.SIDES:
        a, b = _arrays(exp1[side]), _arrays(again[side])
        assert a.keys() == b.keys()
        for key in a:
            assert np.array_equal(a[key], b[key]), (side, key)
    other = gen.simulate_teaching(1, np.random.default_rng(123))["left"]
    assert np.array_equal(other.q_true, exp1["left"].q_true)  # the IK has no randomness
    assert not np.array_equal(other.q, exp1["left"].q)
    assert not np.array_equal(other.tau_ext, exp1["left"].tau_ext)
    assert not np.array_equal(other.dropped, exp1["left"].dropped)


@pytest.mark.parametrize("number", [1, 2])
def test_forward_kinematics_reproduces_the_tool_path(number: int, exp1: dict, exp2: dict) -> None:
    teachings = exp1 if number == 1 else exp2
    for side, tc in teachings.items():
        assert tc.t.shape == (N,) and tc.t[-1] == 100.0
        robot = load_robot("kuka_lwr4", gen.BASES[side])
        p = tool_positions(robot, tc.q_true)
        assert np.max(np.abs(p - tc.p)) <= 1e-4  # 0.1 mm
        assert np.allclose(tc.p[:, 0], -0.2 if side == "left" else 0.2)
        assert np.allclose(tc.p[[0, -1], 1], [-0.2, 0.2], atol=1e-4)
        R0 = tool_pose(robot, tc.q_true[0]).rotation
        R1 = tool_pose(robot, tc.q_true[-1]).rotation
        assert np.allclose(R0, R1, atol=1e-3)  # the orientation is held
        assert np.all(np.abs(np.diff(tc.q_true, axis=0)) * gen.RATE < robot.velocity_limit)
        # encoder noise: std 1e-5 rad, quantised to 2^-24 rad
        err = tc.q - tc.q_true
        assert np.std(err) == pytest.approx(gen.Q_NOISE, rel=0.02)
        assert np.array_equal(tc.q, np.round(tc.q / gen.Q_STEP) * gen.Q_STEP)


def test_guiding_force_follows_the_model(exp2: dict) -> None:
    for side, tc in exp2.items():
        a, b = gen.GUIDED[side]
        norm = np.linalg.norm(tc.force_true, axis=1)
        assert np.all(norm[~tc.guided] == 0.0)
        inner = (tc.t >= a + gen.FORCE_RAMP) & (tc.t <= b - gen.FORCE_RAMP)
        _, v = gen.tool_path(tc.t, 2, side)
        u = v / np.linalg.norm(v, axis=1, keepdims=True)
        along = np.sum(tc.force_true * u, axis=1)
        assert np.all((along[inner] >= 8.5 - 1e-9) & (along[inner] <= 11.5 + 1e-9))
        assert np.all(norm[inner] <= np.hypot(11.5, np.sqrt(3.0)))
        assert np.ptp(along[inner]) > 1.0  # it varies
        ramp = tc.guided & ~inner
        assert np.all(norm[ramp] <= norm[inner].max())
    assert np.array_equal(exp2["left"].guided, exp2["left"].t <= 55.0)
    assert np.array_equal(exp2["right"].guided, exp2["right"].t >= 45.0)


def _damped_pinv(jp: np.ndarray, damping: float = 1e-4) -> np.ndarray:
    """(T, 3, 7): F = P tau for tau = J_p^T F, P = (J_p J_p^T + lambda I)^-1 J_p."""
    jjt = jp @ jp.transpose(0, 2, 1) + damping * np.eye(3)
    return np.linalg.solve(jjt, jp)


@pytest.mark.parametrize("number", [1, 2])
def test_external_torques_map_back_to_the_force(number: int, exp1: dict, exp2: dict) -> None:
    teachings = exp1 if number == 1 else exp2
    for side, tc in teachings.items():
        _, _, _, jp = gen.kinematics(number, side)
        P = _damped_pinv(jp)
        F = np.einsum("kij,kj->ki", P, tc.tau_ext)
        err = F - tc.force_true
        assert np.max(np.linalg.norm(err, axis=1)) < 3.0  # bias and noise
        # the error less the mapped bias is the noise, with the predicted std per component
        noise = err - np.einsum("kij,j->ki", P, tc.tau_bias)
        sigma = np.sqrt(np.einsum("kij,j,kij->ki", P, np.square(gen.TAU_NOISE), P))
        z = noise / sigma
        assert np.abs(np.mean(z, axis=0)).max() < 0.02
        assert np.std(z, axis=0) == pytest.approx(np.ones(3), rel=0.02)
        assert np.all(np.abs(gen.TAU_BIAS) >= np.abs(tc.tau_bias))
        # force_threshold 4 N with hysteresis 2 N (configs/exp*_raw.toml) finds the guidance
        on = _hysteresis(np.linalg.norm(F, axis=1), 4.0, 2.0)
        a, b = gen.GUIDED[side]
        assert not np.any(on & ~tc.guided)
        assert np.all(on[(tc.t >= a + gen.FORCE_RAMP) & (tc.t <= b - gen.FORCE_RAMP)])


def _hysteresis(norm: np.ndarray, threshold: float, hysteresis: float) -> np.ndarray:
    on = np.zeros(norm.shape, dtype=bool)
    state = False
    for k, f in enumerate(norm.tolist()):
        state = f > threshold if not state else f >= threshold - hysteresis
        on[k] = state
    return on


def test_timing_defects(exp1: dict, exp2: dict) -> None:
    for tc in (*exp1.values(), *exp2.values()):
        assert (tc.dropped.size, tc.duplicated.size, tc.swapped.size) == (100, 5, 3)
        defects = np.concatenate([tc.dropped, tc.duplicated, tc.swapped])
        assert np.unique(defects).size == 108 and np.min(np.diff(np.sort(defects))) >= 5
        assert defects.min() >= 10 and defects.max() <= N - 11
        assert tc.order.size == ROWS and tc.order[0] == 0 and tc.order[-1] == N - 1
        assert set(np.setdiff1d(np.arange(N), tc.order)) == set(tc.dropped)
        counts = np.bincount(tc.order, minlength=N)
        assert set(np.flatnonzero(counts == 2)) == set(tc.duplicated)
        steps = np.diff(tc.stamp[tc.order])
        assert np.sum(steps == 0) == 5 and np.sum(steps < 0) == 3
        assert np.all(np.abs(tc.stamp - tc.t) <= gen.JITTER_MAX + 1e-12) and tc.stamp[0] == 0
        assert tc.wrench_t.size == 50_002
        assert np.allclose(np.diff(tc.wrench_t), 1.0 / gen.WRENCH_RATE)
        assert tc.wrench_t[0] < 0.0 and tc.wrench_t[-1] > 100.0  # brackets the joints


# --- the committed files ---------------------------------------------------------------------


def _read_csv_gz(path: Path) -> tuple[list[str], np.ndarray]:
    text = gzip.decompress(path.read_bytes()).decode("ascii")
    header, body = text.split("\n", 1)
    return header.split(","), np.loadtxt(io.StringIO(body), delimiter=",", ndmin=2)


@pytest.mark.parametrize("side", ["left", "right"])
def test_joint_csv_decodes_to_the_simulation(side: str, exp1: dict) -> None:
    path = DATA / f"exp1_{side}_joints.csv.gz"
    raw = path.read_bytes()
    assert raw[:2] == b"\x1f\x8b" and raw[4:8] == b"\0\0\0\0"  # gzip, mtime 0
    header, rows = _read_csv_gz(path)
    assert header == ["t", *(f"q{i}" for i in range(1, 8)), *(f"tau_ext{i}" for i in range(1, 8))]
    assert rows.shape == (ROWS, 15)
    tc = exp1[side]
    o = tc.order
    assert np.allclose(rows[:, 0], tc.stamp[o], atol=0.5e-4 + 1e-12)
    assert np.allclose(rows[:, 1:8], tc.q[o], atol=0.5e-7 + 1e-12)
    assert np.allclose(rows[:, 8:], tc.tau_ext[o], atol=0.5e-4 + 1e-12)
    assert np.sum(np.diff(rows[:, 0]) < 0) == 3


@pytest.mark.parametrize("side", ["left", "right"])
def test_joint_csv_equals_a_fresh_regeneration(side: str, exp1: dict) -> None:
    """The bundled log is what the generator writes. Not byte for byte: the teaching goes
    through the IK (an iterative solve) and numpy's SIMD sin/cos, whose last bits differ
    between processors, so a value within rounding of a half-unit of its written format may
    round the other way; every value must agree to one unit of its last written digit."""
    fresh_text = gen.csv_text(exp1[side])
    kept_text = gzip.decompress((DATA / f"exp1_{side}_joints.csv.gz").read_bytes()).decode()
    assert fresh_text.split("\n", 1)[0] == kept_text.split("\n", 1)[0]  # the columns
    fresh = np.loadtxt(io.StringIO(fresh_text), delimiter=",", skiprows=1)
    kept = np.loadtxt(io.StringIO(kept_text), delimiter=",", skiprows=1)
    assert fresh.shape == kept.shape
    d_t, d_q, d_tau = gen.DECIMALS
    unit = 10.0 ** -np.array([d_t] + [d_q] * 7 + [d_tau] * 7)
    assert np.all(np.abs(fresh - kept) <= 1.01 * unit)
    assert np.mean(fresh != kept) <= 1e-3  # nearly every value exactly


def _bag_messages(topic: str) -> list[tuple[int, Any]]:
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    with AnyReader([BAG], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
        conns = [c for c in reader.connections if c.topic == topic]
        return [(ts, reader.deserialize(raw, c.msgtype)) for c, ts, raw in reader.messages(conns)]


def test_bag_has_the_four_topics() -> None:
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    assert (BAG / "metadata.yaml").is_file() and (BAG / "exp2_teaching.mcap").is_file()
    assert "storage_identifier: mcap" in (BAG / "metadata.yaml").read_text()
    with AnyReader([BAG], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
        found = {c.topic: (c.msgtype, c.msgcount) for c in reader.connections}
    joint, wrench = "sensor_msgs/msg/JointState", "geometry_msgs/msg/WrenchStamped"
    assert found == {
        "/left/joint_states": (joint, ROWS),
        "/right/joint_states": (joint, ROWS),
        "/left/wrench": (wrench, 50_002),
        "/right/wrench": (wrench, 50_002),
    }


def test_bag_joint_states_decode_to_the_simulation(exp2: dict) -> None:
    msgs = _bag_messages("/left/joint_states")
    tc = exp2["left"]
    names = list(load_robot("kuka_lwr4").joint_names)
    assert names == [f"kuka_lwr4_a{i}" for i in range(1, 8)]
    assert len(msgs) == ROWS
    assert all(m.name == names for _, m in msgs[::997])
    first = msgs[0][1]
    assert first.velocity.size == 0 and first.effort.size == 0 and first.header.frame_id == ""
    stamps = np.array([m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for _, m in msgs])
    log = np.array([ts for ts, _ in msgs])
    q = np.array([m.position for _, m in msgs])
    o = tc.order
    expected = gen.T0_NS + np.round(tc.stamp[o] * 1e9).astype(np.int64)
    assert np.array_equal(stamps, expected)
    # The bag holds float64 as simulated here; the simulation's IK and numpy's SIMD sin/cos may
    # differ in the last bits on another processor, which moves an encoder reading (rounded
    # to Q_STEP) by one step where it sat on a boundary: nearly all equal, none by more.
    assert np.all(np.abs(q - tc.q[o]) <= 1.01 * gen.Q_STEP)
    assert np.mean(q != tc.q[o]) <= 1e-3
    assert np.all(np.diff(log) > 0)  # received in order; the stamps show the defects
    assert np.sum(np.diff(stamps) == 0) == 5 and np.sum(np.diff(stamps) < 0) == 3
    assert np.all(log - stamps >= gen.LATENCY_JOINTS_NS)


def test_bag_wrench_decodes_to_the_simulation(exp2: dict) -> None:
    msgs = _bag_messages("/right/wrench")
    tc = exp2["right"]
    assert len(msgs) == 50_002
    f = np.array([[m.wrench.force.x, m.wrench.force.y, m.wrench.force.z] for _, m in msgs])
    tq = np.array([[m.wrench.torque.x, m.wrench.torque.y, m.wrench.torque.z] for _, m in msgs])
    stamps = np.array([m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for _, m in msgs])
    assert {m.header.frame_id for _, m in msgs} == {"world"}
    # as the joints above: the force model's rounding on another processor, ~1e-12 of |f|
    assert_allclose(f, tc.wrench_force, rtol=0, atol=1e-9 * np.abs(f).max())
    assert not tq.any()
    assert np.array_equal(stamps, gen.T0_NS + np.round(tc.wrench_t * 1e9).astype(np.int64))
    err = f - tc.wrench_force_true
    assert np.std(err) == pytest.approx(gen.WRENCH_NOISE, rel=0.02)
    norm = np.linalg.norm(f, axis=1)
    free = tc.wrench_t < 45.0
    assert norm[free].max() < 2.0
    assert norm[(tc.wrench_t > 45.3) & (tc.wrench_t < 99.7)].min() > 6.0


def test_data_directory_is_small() -> None:
    total = sum(
        p.stat().st_size for p in DATA.rglob("*") if p.is_file() and "__pycache__" not in p.parts
    )
    assert total < 30_000_000  # issue 4: data/ under 30 MB in all


@pytest.mark.parametrize("name", ["exp1", "exp2"])
def test_raw_configs_point_at_the_recordings(name: str) -> None:
    cfg = load_config(ROOT / "configs" / f"{name}.toml")
    plain = load_config(ROOT / "configs" / f"{name.removesuffix('_raw')}.toml")
    assert cfg.dmp == plain.dmp and cfg.gp == plain.gp and cfg.cooperation == plain.cooperation
    assert cfg.links == plain.links and cfg.ik == plain.ik
    assert [(a.name, a.robot, a.base) for a in cfg.agents] == [
        (a.name, a.robot, a.base) for a in plain.agents
    ]
    r = cfg.record
    assert (r.force_threshold, r.hysteresis, r.min_segment, r.rate) == (4.0, 2.0, 0.5, 10.0)
    assert r.derivative == "auto" and r.trim_idle is False  # noise-aware, from the data
    for agent in cfg.agents:
        (rec,) = agent.recording
        if name == "exp1":
            assert agent.format == "joint_csv"
            assert rec == DATA / f"exp1_{agent.name}_joints.csv.gz" and rec.is_file()
        else:
            assert agent.format == "rosbag" and rec == BAG
            assert agent.joint_topic == f"/{agent.name}/joint_states"
            assert agent.wrench_topic == f"/{agent.name}/wrench"
