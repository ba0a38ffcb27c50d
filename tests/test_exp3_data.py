"""The pose scenes of issue 20 (gpdmp_cli.testing.pose_scenes, .free_tool): the bundled Exp 3
recordings are what data/generate_exp3.py writes, the two tools hold the tray rigidly, the arms'
joint angles meet the tray pose (checked by Pinocchio here, not by the simulation's own FK),
configs/exp3.toml's force filter finds the guided intervals in the bundled files, and the free
tool's sign-flipped CSV holds the same rotations as the plain one."""

from __future__ import annotations

import gzip
import importlib.util
import io
import math
import sys
import tomllib
from pathlib import Path
from types import ModuleType

import numpy as np
import pinocchio as pin
import pytest
from numpy.testing import assert_allclose

from gpdmp_cli.config import RecordConfig, load_config
from gpdmp_cli.core.demos.quaternion import matrix_from_quat
from gpdmp_cli.errors import IKError
from gpdmp_cli.io.recording import read_cartesian_csv
from gpdmp_cli.robot import RobotModel, load_robot
from gpdmp_cli.testing import free_tool, pose_scenes
from gpdmp_cli.testing.pose_scenes import SIDES, TrayMotion, TrayScene, exp3, tray_task
from gpdmp_cli.testing.rotations import axis_rotations, rotation_angles, rotvec_rotations

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "data"
CONFIG = ROOT / "configs" / "exp3.toml"
N = 10_001  # 20 s at 500 Hz
ROWS = N - 10 + 3  # dropped, duplicated


def _load_generator() -> ModuleType:
    name = "gpdmp_data_generate_exp3"
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, DATA / "generate_exp3.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


gen = _load_generator()


@pytest.fixture(scope="module")
def arms() -> dict[str, pose_scenes.ArmTeaching]:
    return pose_scenes.teach(exp3())


def _read_csv_gz(path: Path) -> tuple[list[str], np.ndarray]:
    text = gzip.decompress(path.read_bytes()).decode("ascii")
    header, body = text.split("\n", 1)
    return header.split(","), np.loadtxt(io.StringIO(body), delimiter=",", ndmin=2)


def _rotation_angle(Ra: np.ndarray, Rb: np.ndarray) -> np.ndarray:
    """Angles (T,) [rad] of Ra^T Rb, by Pinocchio's log3 (independent of the simulation's)."""
    return np.array([np.linalg.norm(pin.log3(a.T @ b)) for a, b in zip(Ra, Rb, strict=True)])


# --- the bundled files --------------------------------------------------------------------


@pytest.fixture(scope="module")
def regenerated(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder holding what ``python data/generate_exp3.py --out FOLDER`` writes."""
    out = tmp_path_factory.mktemp("exp3")
    assert gen.main(["--out", str(out)]) == 0
    return out


@pytest.mark.parametrize("side", SIDES)
def test_bundled_file_equals_a_fresh_regeneration(side: str, regenerated: Path) -> None:
    """Not byte for byte: the IK (an iterative solve) and numpy's SIMD sin/cos may differ in
    the last bits on another processor, so a value within rounding of a half-unit of its
    format may round the other way; every value must agree to one unit of its last digit."""
    path = DATA / gen.file_name(side)
    raw = path.read_bytes()
    assert raw[:2] == b"\x1f\x8b" and raw[4:8] == b"\0\0\0\0"  # gzip, mtime 0
    assert len(raw) <= 2_000_000  # the brief's bound per file
    kept_text = gzip.decompress(raw).decode("ascii")
    fresh_text = gzip.decompress((regenerated / gen.file_name(side)).read_bytes()).decode()
    header = ["t", *(f"q{i}" for i in range(1, 8)), *(f"tau_ext{i}" for i in range(1, 8))]
    assert kept_text.split("\n", 1)[0] == fresh_text.split("\n", 1)[0] == ",".join(header)
    kept = np.loadtxt(io.StringIO(kept_text), delimiter=",", skiprows=1)
    fresh = np.loadtxt(io.StringIO(fresh_text), delimiter=",", skiprows=1)
    assert kept.shape == fresh.shape == (ROWS, 15)
    d_t, d_q, d_tau = pose_scenes.DECIMALS
    unit = 10.0 ** -np.array([d_t] + [d_q] * 7 + [d_tau] * 7)
    assert np.all(np.abs(fresh - kept) <= 1.01 * unit)
    assert np.mean(fresh != kept) <= 1e-3  # nearly every value exactly
    steps = np.diff(kept[:, 0])
    assert np.sum(steps < 0) == 2 and np.sum(steps == 0) == 3  # swapped, duplicated


def test_simulation_is_deterministic(arms: dict) -> None:
    again = pose_scenes.teach(exp3())
    for side in SIDES:
        for key in ("q", "tau_ext", "stamp", "order", "force_true"):
            assert np.array_equal(getattr(arms[side], key), getattr(again[side], key)), key
    other = pose_scenes.teach(exp3(), np.random.default_rng(7))["left"]
    assert np.array_equal(other.pose.q_true, arms["left"].pose.q_true)  # the IK has no noise
    assert not np.array_equal(other.q, arms["left"].q)


# --- the tray: rigid, and the arms meet it -----------------------------------------------


@pytest.mark.parametrize("scene", [exp3(), tray_task()], ids=["exp3", "tray_task"])
def test_the_tools_hold_the_tray_rigidly(scene: TrayScene) -> None:
    left, right = (pose_scenes.hold_tray(scene, side) for side in SIDES)
    fk = {}
    for side, pose in (("left", left), ("right", right)):
        robot = load_robot("kuka_lwr4", pose_scenes.BASES[side])
        frames = []
        for q in pose.q_true:
            pin.framesForwardKinematics(robot.model, robot.data, q)
            frames.append(robot.data.oMf[robot.tool_frame].copy())
        p = np.array([f.translation for f in frames])
        R = np.array([f.rotation for f in frames])
        fk[side] = (p, R)
        # the IK meets the tray pose within its tolerances (achieved: ~1e-14 m, ~1e-13 rad)
        assert np.max(np.linalg.norm(p - pose.p, axis=1)) <= 1e-5
        assert np.max(_rotation_angle(R, pose.R)) <= 1e-4
        # the tool starts as at q_neutral (pointing down): the grip is that rotation
        pin.framesForwardKinematics(robot.model, robot.data, robot.q_neutral)
        R_neutral = robot.data.oMf[robot.tool_frame].rotation
        assert _rotation_angle(R_neutral[None], R[:1])[0] <= 1e-4
    for what, (pl, Rl), (pr, Rr) in (
        ("targets", (left.p, left.R), (right.p, right.R)),
        ("forward kinematics", fk["left"], fk["right"]),
    ):
        # T_left^-1 T_right = (Rl^T Rr, Rl^T (pr - pl)): constant to 1e-9 m / rad (rounding:
        # ~1e-16 for the targets, ~1e-13 through the IK's two Gauss-Newton steps)
        R_rel = np.einsum("kji,kjl->kil", Rl, Rr)
        p_rel = np.einsum("kji,kj->ki", Rl, pr - pl)
        assert np.max(np.abs(p_rel - p_rel[0])) <= 1e-9, what
        assert np.max(_rotation_angle(R_rel, np.repeat(R_rel[:1], len(R_rel), 0))) <= 1e-9, what
        assert_allclose(np.linalg.norm(pr - pl, axis=1), pose_scenes.TRAY_LENGTH, atol=1e-9)


@pytest.mark.parametrize("scene", [exp3(), tray_task()], ids=["exp3", "tray_task"])
def test_the_tray_moves_as_specified(scene: TrayScene) -> None:
    m = scene.motion
    t = scene.times()
    tray = pose_scenes.tray_path(t, m)
    assert t[-1] == m.duration and t.size == round(m.duration * scene.rate) + 1
    assert_allclose(tray.c[-1] - tray.c[0], [0.0, m.shift, m.lift], atol=1e-15)
    assert np.all(np.diff(tray.c[:, 1]) >= 0) and np.all(np.diff(tray.c[:, 2]) >= 0)
    axis = np.eye(3)[0 if m.tilt_axis == "x" else 1]
    # R_tray = Rz(turn sigma) R_axis(tilt sin(pi sigma)): the tray's axis stays the turned
    # axis, its vertical plane turns monotonically by `turn`, the tilt peaks halfway
    turned = tray.R @ axis  # the tilt axis, turned by the yaw only
    heading = np.arctan2(turned[:, 1], turned[:, 0]) - math.atan2(axis[1], axis[0])
    assert_allclose(heading[[0, -1]], [0.0, m.turn], atol=1e-12)
    assert np.all(np.diff(heading) >= -1e-15)
    tilt = np.array([np.linalg.norm(pin.log3(pin.exp3(-h * np.array([0, 0, 1.0])) @ R))
                     for h, R in zip(heading, tray.R, strict=True)])  # fmt: skip
    assert_allclose(tilt.max(), m.tilt, rtol=1e-6)
    assert tilt[0] < 1e-12 and tilt[-1] < 1e-12
    assert abs(t[np.argmax(tilt)] - m.duration / 2) <= 1.0 / scene.rate
    # the velocities are the derivatives of the poses (central differences, O(dt^2))
    dt = 1.0 / scene.rate
    for side in SIDES:
        pose = pose_scenes.hold_tray(scene, side)
        fd = (pose.p[2:] - pose.p[:-2]) / (2 * dt)
        assert_allclose(pose.v[1:-1], fd, atol=1e-6)
        assert np.all(pose.v[[0, -1]] == 0.0)  # at rest at both ends


# --- the force filter of configs/exp3.toml finds the guidance -----------------------------


def _damped_pinv_force(robot: RobotModel, q: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """F = (J_p J_p^T + lambda I)^-1 J_p tau, lambda = 1e-4 m^2 (gpdmp's default), J_p from
    Pinocchio row by row."""
    out = np.empty((q.shape[0], 3))
    for k in range(q.shape[0]):
        J = pin.computeFrameJacobian(robot.model, robot.data, q[k], robot.tool_frame,
                                     pin.LOCAL_WORLD_ALIGNED)[:3]  # fmt: skip
        out[k] = np.linalg.solve(J @ J.T + 1e-4 * np.eye(3), J @ tau[k])
    return out


def _hysteresis(norm: np.ndarray, threshold: float, hysteresis: float) -> np.ndarray:
    on = np.zeros(norm.shape, dtype=bool)
    state = False
    for k, f in enumerate(norm.tolist()):
        state = f > threshold if not state else f > threshold - hysteresis
        on[k] = state
    return on


@pytest.mark.parametrize("side", SIDES)
def test_the_config_threshold_finds_the_guided_intervals(side: str) -> None:
    cfg = load_config(CONFIG)
    rec = cfg.record
    agent = next(a for a in cfg.agents if a.name == side)
    assert agent.recording == (DATA / gen.file_name(side),)
    robot = load_robot(agent.robot, agent.base)
    _, rows = _read_csv_gz(DATA / gen.file_name(side))
    rows = rows[np.argsort(rows[:, 0], kind="stable")]
    t, q, tau = rows[:, 0], rows[:, 1:8], rows[:, 8:]
    norm = np.linalg.norm(_damped_pinv_force(robot, q, tau), axis=1)
    on = _hysteresis(norm, rec.force_threshold, rec.hysteresis)
    a, b = exp3().interval(side)
    ramp = pose_scenes.PUSH.ramp
    slack = 1e-4  # [s] a stamp is off its nominal time by <= 50 us jitter + 50 us rounding
    guided = (t >= a - slack) & (t <= b + slack)
    inner = (t >= a + ramp) & (t <= b - ramp)
    assert not np.any(on & ~guided)
    assert np.all(on[inner])
    # the margins configs/exp3.toml states: free <= 4 - 1.4 N, guided >= 5.5 + 2.3 N
    assert norm[~guided].max() <= rec.force_threshold - rec.hysteresis - 1.4
    assert norm[inner].min() >= rec.force_threshold + 2.3


def test_config_leaves_the_pose_defaults_open() -> None:
    """No link formation or offset, no [ik] orientation, no [dmp] / [gp]: the lead's defaults
    for agents with orientation apply."""
    raw = tomllib.loads(CONFIG.read_text(encoding="utf-8"))
    assert "dmp" not in raw and "gp" not in raw
    assert "orientation" not in raw.get("ik", {})
    (link,) = raw["link"]
    assert link == {"between": ["left", "right"]}
    assert raw["cooperation"]["scheme"] == "dynamic"
    cfg = load_config(CONFIG)
    assert [(a.name, a.robot, a.base) for a in cfg.agents] == [
        ("left", "kuka_lwr4", tuple(pose_scenes.BASES["left"])),
        ("right", "kuka_lwr4", tuple(pose_scenes.BASES["right"])),
    ]


# --- the free tool --------------------------------------------------------------------------


def test_free_tool_flipped_file_holds_the_same_rotations(tmp_path: Path) -> None:
    tool = free_tool.simulate_free_tool()
    plain_path, flipped_path = tmp_path / "free_tool.csv", tmp_path / "flipped.csv"
    plain_path.write_text(free_tool.csv_text_of(tool))
    flipped_path.write_text(free_tool.csv_text_of(tool, flipped=True))
    plain = np.loadtxt(plain_path, delimiter=",", skiprows=1)
    flipped = np.loadtxt(flipped_path, delimiter=",", skiprows=1)
    q_plain, q_flipped = plain[:, 4:8], flipped[:, 4:8]
    negated = np.all(q_flipped == -q_plain, axis=1) & np.any(q_plain != 0, axis=1)
    assert np.array_equal(negated, tool.flip) and tool.flip.sum() == tool.t.size // 2
    assert np.array_equal(np.delete(plain, np.s_[4:8], 1), np.delete(flipped, np.s_[4:8], 1))
    # q and -q are one rotation; the written plain series is sign-continuous, the flipped not
    assert_allclose(matrix_from_quat(q_plain), matrix_from_quat(q_flipped), rtol=0, atol=1e-15)
    assert np.all(np.sum(q_plain[1:] * q_plain[:-1], axis=1) > 0.99)
    assert np.any(np.sum(q_flipped[1:] * q_flipped[:-1], axis=1) < 0)
    # gpdmp's reader gives the same orientation series for both
    a, b = read_cartesian_csv(plain_path), read_cartesian_csv(flipped_path)
    assert a.quat is not None and b.quat is not None
    assert_allclose(matrix_from_quat(a.quat), matrix_from_quat(b.quat), rtol=0, atol=1e-12)


def test_free_tool_moves_and_is_guided_as_specified() -> None:
    tool = free_tool.simulate_free_tool()
    assert tool.t.size == 801 and tool.t[-1] == 4.0
    assert_allclose(np.linalg.norm(tool.p[-1] - tool.p[0]), free_tool.REACH, atol=1e-12)
    turn = np.linalg.norm(pin.log3(tool.R[0].T @ tool.R[-1]))
    assert_allclose(turn, math.radians(120.0), atol=1e-12)
    # noise: 0.1 mm per component; rotation RMS angle 0.05 deg (0.05 / sqrt 3 per axis)
    assert np.std(tool.p_rec - tool.p) == pytest.approx(free_tool.P_NOISE, rel=0.1)
    angle = _rotation_angle(matrix_from_quat(tool.quat), tool.R)
    assert np.sqrt(np.mean(angle**2)) == pytest.approx(free_tool.ANGLE_NOISE, rel=0.1)
    # the push is on over the whole movement, far above the default threshold (1 N)
    assert np.linalg.norm(tool.force, axis=1).min() > 8.0 > RecordConfig().force_threshold


# --- the pieces and their errors ------------------------------------------------------------


def test_rotations_match_pinocchio() -> None:
    rng = np.random.default_rng(0)
    r = rng.normal(0.0, 1.0, (50, 3))
    R = rotvec_rotations(r)
    assert_allclose(R, [pin.exp3(v) for v in r], rtol=0, atol=1e-14)
    axis = r[0] / np.linalg.norm(r[0])
    angles = rng.uniform(-3.0, 3.0, 50)
    assert_allclose(axis_rotations(r[0], angles), [pin.exp3(a * axis) for a in angles], atol=1e-14)
    # the angle between two rotations, exact near 0 (arccos would give ~1e-8 for 1e-12)
    small = rotvec_rotations(np.array([[1e-12, 0.0, 0.0], [0.0, 2.0, 0.0]]))
    assert_allclose(rotation_angles(np.repeat(np.eye(3)[None], 2, 0), small), [1e-12, 2.0],
                    rtol=1e-9)  # fmt: skip


def test_an_unreachable_tray_is_an_ik_error() -> None:
    far = TrayMotion(2.0, (0.0, 0.0, 2.0), 0.1, 0.1, 0.1, 0.1, "x")  # 2 m up: out of reach
    scene = TrayScene("far", far, 50.0, ((0.0, 1.0), (1.0, 2.0)), 0, (0, 0, 0))
    with pytest.raises(IKError, match=r"far left: the start \[-0.2, 0.0, 2.0\] m is out of reach"):
        pose_scenes.hold_tray(scene, "left")
    with pytest.raises(ValueError, match="tilt_axis 'x' or 'y'"):
        TrayMotion(2.0, (0.0, 0.0, 0.5), 0.1, 0.1, 0.1, 0.1, "z")
