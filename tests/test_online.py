"""The online team (``gpdmp_cli.Team``, issue 21): step by step it is the offline replay (to
1e-12, on the Sims, Exps 1-2 and the orientation scenario Exp 3, with the arms' IK); an arm held
back holds the team in formation (phase stopping) and the team completes after release; goals
moved while running are reached without a jump in the commanded velocity; bad calls are
refused with one clear error."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

import gpdmp_cli
from gpdmp_cli.config import load_config
from gpdmp_cli.core.team.replay import replay
from gpdmp_cli.errors import ReplayError
from gpdmp_cli.io.model import write_model
from gpdmp_cli.pipeline.record import ingest
from gpdmp_cli.pipeline.train import train_team
from gpdmp_cli.robot.arms import solve_arms

REPO = Path(__file__).resolve().parents[1]
SCENARIOS = ("sim1", "sim2", "sim3", "exp1", "exp2", "exp3")


def _model(name: str, tmp: Path) -> Path:
    cfg = load_config(REPO / "configs" / f"{name}.toml")
    demos = {a: [item.demo for item in items] for a, items in ingest(cfg).items()}
    path = tmp / f"{name}.h5"
    write_model(path, train_team(cfg, demos))
    return path


class _Models(dict):
    """Trained model files by scenario name, each trained on first use."""

    def __init__(self, tmp: Path) -> None:
        super().__init__()
        self.tmp = tmp

    def __missing__(self, name: str) -> Path:
        self[name] = _model(name, self.tmp)
        return self[name]


@pytest.fixture(scope="module")
def models(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    return _Models(tmp_path_factory.mktemp("online"))


def _online(path: Path, steps: int, robots: bool) -> dict[str, np.ndarray]:
    team = gpdmp_cli.Team.load(path, robots=robots)
    out = team.reset()
    rows: dict[str, list] = {k: [] for k in ("x", "xd", "sigma", "kappa", "phase", "q", "quat")}

    def grab() -> None:
        rows["x"].append(np.stack([out[n].x for n in team.agents]))
        rows["xd"].append(np.stack([out[n].xd for n in team.agents]))
        rows["sigma"].append([out[n].sigma_hat for n in team.agents])
        rows["kappa"].append([out[n].kappa for n in team.agents])
        rows["phase"].append([out[n].phase for n in team.agents])
        if robots:
            rows["q"].append(np.concatenate([out[n].q for n in team.agents]))
        if out[team.agents[0]].quat is not None:
            rows["quat"].append(np.stack([out[n].quat for n in team.agents]))

    grab()
    for _ in range(steps):
        out = team.step()
        grab()
    return {k: np.array(v) for k, v in rows.items() if v}


@pytest.mark.slow
@pytest.mark.parametrize("name", SCENARIOS)
def test_stepping_online_is_the_offline_replay(models: dict[str, Path], name: str) -> None:
    from gpdmp_cli.pipeline.replay import read_checked_model

    model = read_checked_model(models[name])
    result = replay(model)
    ro = result.rollout
    robots = model.has_robots
    on = _online(models[name], ro.t.shape[0] - 1, robots)
    for key, ref in (("x", ro.x), ("xd", ro.xd), ("kappa", ro.kappa), ("phase", ro.phase)):
        assert np.abs(on[key] - ref).max() <= 1e-12, key
    both = np.isfinite(ro.sigma_hat)
    assert np.abs(on["sigma"][both] - ro.sigma_hat[both]).max() <= 1e-12
    if ro.quat is not None:
        assert np.abs(on["quat"] - ro.quat).max() <= 1e-12
    if robots:
        arms = solve_arms(model, result)
        q = np.concatenate([a.q for a in arms], axis=1)
        # the IK's rotation targets come from the compiled quaternion (1e-16 from numpy's),
        # which the DLS carries to ~1e-10 rad, far inside its tolerance of 1e-5 m
        assert np.abs(on["q"] - q).max() <= 1e-9


@pytest.mark.slow
def test_an_arm_held_back_holds_the_team(models: dict[str, Path]) -> None:
    """Exp 2, the right arm held where it is for 5 s at 30 s: the team slows to <= 10 % of
    its speed, the left arm stays within 5 mm of its formation position next to the held
    arm, and after the release both arms reach their goals within 2 mm."""
    team = gpdmp_cli.Team.load(models["exp2"], robots=False)
    out = team.reset()
    offset = team.model.cooperation.offset[0]
    held = None
    rates, gaps = [], []
    for k in range(150_000):
        t = k * team.dt
        measured = None
        if 30.0 <= t < 35.0:
            held = out["right"].x.copy() if held is None else held
            measured = {"right": held}
        out = team.step(measured=measured)
        if 30.0 <= t < 35.0:
            rates.append(team.rate)
            gaps.append(float(np.linalg.norm(held - out["left"].x - offset)))
    assert np.mean(rates) <= 0.1 and max(gaps) <= 5e-3
    # it stops and resumes smoothly: the rate moves by at most 1 - e^(-dt / rate_time) a step
    assert np.abs(np.diff(rates)).max() <= 1.0 - np.exp(-team.dt / team.rate_time) + 1e-12
    for a in team.model.agents:
        assert np.linalg.norm(out[a.name].x - a.goal) <= 2e-3, a.name


@pytest.mark.slow
def test_goals_moved_while_running(models: dict[str, Path]) -> None:
    """Exp 2, both goals moved by the same 5 cm at 60 s (the tray placed elsewhere): no jump
    in the commanded velocity (its change per step stays within the replay's own largest
    one), the new goals reached within 2 mm (after 120 s more: Table I's alpha = 0.1 settles
    slowly), the object level (<= 1 deg)."""
    team = gpdmp_cli.Team.load(models["exp2"], robots=False)
    out = team.reset()
    shift = np.array([0.0, 0.05, 0.0])
    xd = [np.stack([out[n].xd.copy() for n in team.agents])]
    tilt = 0.0
    offset = team.model.cooperation.offset[0]
    for k in range(180_000):
        if k == 60_000:
            for a in team.model.agents:
                team.set_goal(a.name, a.goal + shift)
        out = team.step()
        xd.append(np.stack([out[n].xd.copy() for n in team.agents]))
        rel = out["right"].x - out["left"].x
        cos = rel @ offset / (np.linalg.norm(rel) * np.linalg.norm(offset))
        tilt = max(tilt, float(np.degrees(np.arccos(min(1.0, cos)))))
    jump = np.abs(np.diff(np.array(xd), axis=0)).max(axis=(1, 2))
    assert jump[59_995:60_005].max() <= jump[:59_990].max()
    for a in team.model.agents:
        assert np.linalg.norm(out[a.name].x - (a.goal + shift)) <= 2e-3, a.name
    assert tilt <= 1.0


def test_bad_calls_are_refused(models: dict[str, Path]) -> None:
    team = gpdmp_cli.Team.load(models["sim2"])
    team.reset()
    for call, match in (
        (lambda: team.step(0.0), "dt must be"),
        (lambda: team.step(float("nan")), "dt must be"),
        (lambda: team.step(10.0), "RK4 step limit"),
        (lambda: team.step(measured={"nobody": [1.0]}), "unknown agent 'nobody'"),
        (lambda: team.step(measured=[1.0]), "measured must be a dict"),  # type: ignore[arg-type]
        (lambda: team.step(measured={"agent1": [1.0, 2.0]}), "must be 1 finite numbers"),
        (lambda: team.step(measured={"agent1": [float("nan")]}), "finite"),
        (lambda: team.set_goal("agent1", [1.0, 2.0]), "needs 1 finite"),
        (lambda: team.set_tau(-1.0), "tau must be > 0"),
        (lambda: gpdmp_cli.Team.load(models["sim2"], dt=-1.0), "dt must be"),
        (lambda: gpdmp_cli.Team.load(models["sim2"], cooperation="best"), "cooperation"),
    ):
        with pytest.raises(ReplayError, match=match):
            call()


def test_set_tau_keeps_the_commanded_velocity(models: dict[str, Path]) -> None:
    team = gpdmp_cli.Team.load(models["sim2"])
    out = team.reset()
    for _ in range(20_000):
        out = team.step()
    before = out["agent1"].xd.copy()
    team.set_tau(2.0)
    assert np.allclose(out["agent1"].xd, before, rtol=1e-12, atol=1e-15)
    out = team.step()
    assert np.abs(out["agent1"].xd - before).max() <= 1e-2 * np.abs(before).max() + 1e-12


def _angle_deg(qa: np.ndarray, qb: np.ndarray) -> float:
    """The angle [deg] between two orientations (w, x, y, z), by scipy (an independent
    reference for the feedback's own quaternion arithmetic)."""
    from scipy.spatial.transform import Rotation

    ra, rb = (Rotation.from_quat(np.roll(q, -1)) for q in (qa, qb))  # scipy: (x, y, z, w)
    return float(np.degrees((ra.inv() * rb).magnitude()))


@pytest.mark.slow
def test_a_held_orientation_holds_the_team(models: dict[str, Path]) -> None:
    """Exp 3, the right tool's orientation held for 5 s at 5 s (it turns at ~3°/s then)
    while its position follows the command: the team waits (<= 10 % of its speed, the
    commanded orientation within hold_angle of the held one) and, once released, ends as
    without the hold. Without the orientation in the feedback nothing would slow down."""
    team = gpdmp_cli.Team.load(models["exp3"], robots=False)
    dt, steps = team.dt, round(40.0 / team.dt)
    free = team.reset()
    for _ in range(steps):
        free = team.step()
    ends = {a: (free[a].x.copy(), free[a].quat.copy()) for a in team.agents}
    out = team.reset()
    held = None
    rates, angles = [], []
    for k in range(steps):
        measured = None
        if 5.0 <= k * dt < 10.0:
            held = out["right"].quat.copy() if held is None else held
            measured = {"right": {"x": out["right"].x, "quat": held}}
        out = team.step(measured=measured)
        if 5.0 <= k * dt < 10.0:
            rates.append(team.rate)
            angles.append(_angle_deg(held, out["right"].quat))
    assert np.mean(rates) <= 0.1
    assert max(angles) <= team.hold_angle
    for a in team.agents:
        # the same ends as without the hold: Table I's slow spring has settled by 40 s to
        # well below the 2 mm / 0.1° the arms are asked to reach
        assert np.linalg.norm(out[a].x - ends[a][0]) <= 2e-3, a
        assert _angle_deg(out[a].quat, ends[a][1]) <= 0.1, a


@pytest.mark.slow
def test_measured_joints_give_the_tool_orientation(models: dict[str, Path]) -> None:
    """Exp 3 with the arms' IK, the measured joint angles fed back: as commanded, the team
    runs at full speed; the right wrist turned 5° about the flange axis (the tool point,
    on that axis, does not move: Pinocchio's FK) stops it, the orientation error being
    above hold_angle (2°)."""
    from gpdmp_cli.robot.models import tool_pose

    team = gpdmp_cli.Team.load(models["exp3"])
    out = team.reset()
    for _ in range(3000):
        out = team.step(measured={a: out[a].q.copy() for a in team.agents})
    assert team.rate == 1.0  # the IK meets 1e-5 m and 1e-4 rad: far below a quarter of both
    robot = team._arms[1].robot
    turned = out["right"].q.copy()
    turned[-1] += np.radians(5.0)
    p0, p1 = tool_pose(robot, out["right"].q), tool_pose(robot, turned)
    np.testing.assert_allclose(p1.translation, p0.translation, rtol=0, atol=1e-12)
    assert np.degrees(np.arccos((np.trace(p0.rotation.T @ p1.rotation) - 1) / 2)) > 4.99
    for _ in range(1000):  # 1 s: ten of the rate's time constants
        turned = out["right"].q.copy()
        turned[-1] += np.radians(5.0)
        out = team.step(measured={"left": out["left"].q.copy(), "right": turned})
    assert team.rate <= 0.01
    for bad, match in (
        ({"x": out["right"].x, "quat": [0.0, 0.0, 0.0, 0.0]}, "zero quaternion"),
        ({"x": out["right"].x, "quat": [1.0, 0.0, float("nan"), 0.0]}, "not finite"),
        ({"x": out["right"].x, "quat": [1.0, 0.0, 0.0]}, "must be 4 numbers"),
        ({"q": out["right"].q, "quat": [1.0, 0.0, 0.0, 0.0]}, "either 'q' or 'x'"),
        (np.full(7, np.nan), "not finite"),
    ):
        with pytest.raises(ReplayError, match=match):
            team.step(measured={"right": bad})


def _nrt_allocations(run: Callable[[], object], cycles: int) -> float:
    """Compiled (numba NRT) allocations per call of ``run``, counted by numba's own
    statistics (switched on for the count; _nrt_python is where numba 0.58+ keeps the
    switch)."""
    from numba.core.runtime import _nrt_python, rtsys

    run()  # compiled and warm
    _nrt_python.memsys_enable_stats()
    try:
        before = rtsys.get_allocation_stats().alloc
        for _ in range(cycles):
            run()
        return (rtsys.get_allocation_stats().alloc - before) / cycles
    finally:
        _nrt_python.memsys_disable_stats()


@pytest.mark.slow
def test_a_cycle_allocates_nothing(models: dict[str, Path]) -> None:
    """Exp 3 (positions and orientations): a step allocates no compiled array, without or
    with measured positions or poses, and with the arms' IK, also with measured joint angles
    (their FK): every buffer of the team, the IK and the feedback is made at reset."""
    for robots in (False, True):
        team = gpdmp_cli.Team.load(models["exp3"], robots=robots)
        out = team.reset()
        cases: list[dict | None] = [
            None,
            {a: out[a].x.copy() for a in team.agents},
            {a: {"x": out[a].x.copy(), "quat": out[a].quat.copy()} for a in team.agents},
        ]
        if robots:
            cases.append({a: out[a].q.copy() for a in team.agents})
        for measured in cases:
            assert _nrt_allocations(lambda t=team, m=measured: t.step(measured=m), 50) == 0.0


def _velocity_steps(
    team: gpdmp_cli.Team, steps: int, at: int, change: Callable[[], None]
) -> tuple[np.ndarray, dict]:
    """Per step the largest change of any commanded velocity component, over ``steps`` steps
    with ``change()`` called before step ``at``; and the last commands."""
    out = team.reset()
    xd = [np.concatenate([out[a].xd for a in team.agents])]
    for k in range(steps):
        if k == at:
            change()
        out = team.step()
        xd.append(np.concatenate([out[a].xd for a in team.agents]))
    return np.abs(np.diff(np.array(xd), axis=0)).max(axis=1), out


@pytest.mark.slow
def test_a_re_grasp_blends_in_without_a_velocity_jump(models: dict[str, Path]) -> None:
    """Exp 2, the link's offset moved 5 cm at 20 s (set_link): the kept offset follows a
    minimum-jerk blend over 2 s, so the commanded velocity changes per step by at most the
    replay's own largest change plus kappa_max delta (15/8) |change| dt / (tau D) (the
    coupling acts on the velocity, the blend's steepest slope is 15/8 per D), not by kappa
    |change| at once (0.5 m/s); the arms then keep the new offset (0.1 mm, 3 s later)."""
    team = gpdmp_cli.Team.load(models["exp2"], robots=False)
    coop, dt = team.model.cooperation, team.dt
    shift = np.array([0.0, 0.05, 0.0])
    new = coop.offset[0] + shift
    at = round(20.0 / dt)
    jump, out = _velocity_steps(team, round(25.0 / dt), at,
                                lambda: team.set_link("left", "right", offset=new))  # fmt: skip
    tau = float(team.model.agents[0].params.tau)
    bound = coop.kappa_max * coop.weight[0] * 15 / 8 * 0.05 * dt / (tau * 2.0)
    assert jump[at:].max() <= jump[:at].max() + bound
    np.testing.assert_allclose(out["right"].x - out["left"].x, new, rtol=0, atol=1e-4)


@pytest.mark.slow
def test_a_pose_link_re_grasp_turns_the_kept_grasp(models: dict[str, Path]) -> None:
    """Exp 3's pose link: the second tool's kept position moved 2 cm and its kept rotation
    turned 5° about the first tool's z at 25 s (the tray at rest): the velocity stays within
    the same bound, and 5 s later the tools' relative pose, read from the commands, is the
    new one (0.1 mm, 0.01°)."""
    from scipy.spatial.transform import Rotation

    team = gpdmp_cli.Team.load(models["exp3"], robots=False)
    coop, dt = team.model.cooperation, team.dt
    rel_pos = coop.relative_position[0] + np.array([0.0, 0.02, 0.0])
    R_new = coop.relative_rotation[0] @ Rotation.from_euler("z", 5.0, degrees=True).as_matrix()
    q_new = np.roll(Rotation.from_matrix(R_new).as_quat(), 1)
    at = round(25.0 / dt)
    jump, out = _velocity_steps(team, round(30.0 / dt), at, lambda: team.set_link(
        "left", "right", offset=rel_pos, rotation=q_new))  # fmt: skip
    tau = float(team.model.agents[0].params.tau)
    turn = 0.02 + np.radians(5.0) * np.linalg.norm(coop.relative_position[0])  # |change| [m]
    bound = coop.kappa_max * coop.weight[0] * 15 / 8 * turn * dt / (tau * 2.0)
    assert jump[at:].max() <= jump[:at].max() + bound
    Ra, Rb = (Rotation.from_quat(np.roll(out[a].quat, -1)) for a in ("left", "right"))
    np.testing.assert_allclose(Ra.inv().apply(out["right"].x - out["left"].x), rel_pos,
                               rtol=0, atol=1e-4)  # fmt: skip
    assert np.degrees(((Ra.inv() * Rb).inv() * Rotation.from_matrix(R_new)).magnitude()) <= 0.01


def test_a_distance_link_takes_the_new_distance(models: dict[str, Path]) -> None:
    """Sim 2's distance link (100 units): set_link with an offset of 120 at 30 s makes the
    kept distance 120 (an offset's norm, as a config's [[link]] offset); 10 s later the
    agents are 120 apart to within the formation's own error (< 1 unit, as around 100
    before). Bad set_link calls are refused."""
    team = gpdmp_cli.Team.load(models["sim2"])
    out = team.reset()
    gaps = []
    for k in range(round(40.0 / team.dt)):
        if k == round(30.0 / team.dt):
            team.set_link("agent1", "agent2", offset=[120.0])
        out = team.step()
        if k == round(29.0 / team.dt):
            gaps.append(float(out["agent2"].x[0] - out["agent1"].x[0]))
    gaps.append(float(out["agent2"].x[0] - out["agent1"].x[0]))
    assert abs(gaps[0] - 100.0) <= 1.0 and abs(gaps[1] - 120.0) <= 1.0
    for call, match in (
        (lambda: team.set_link("agent1", "agent2", [1.0], duration=-1.0), "duration must be"),
        (lambda: team.set_link("agent1", "agent2", rotation=[1, 0, 0, 0]), "for a pose link"),
        (lambda: team.set_link("agent2", "agent1", [1.0]), "no link between"),
        (lambda: team.set_link("agent1", "agent2", [1.0, 2.0]), "needs 1 finite"),
    ):
        with pytest.raises(ReplayError, match=match):
            call()


def test_a_config_file_applies_as_in_the_replay(models: dict[str, Path], tmp_path: Path) -> None:
    """Team.load(config=) reads a replay-time settings file as ``gpdmp replay --config``
    does: Sim 2 with [cooperation] kappa_max = 3 and [replay] dt = 2 ms steps online to
    what the command line writes (1e-12), and a keyword wins over the file."""
    import h5py
    from typer.testing import CliRunner

    from gpdmp_cli.cli import app as app_module

    cfg = tmp_path / "settings.toml"
    cfg.write_text("[cooperation]\nkappa_max = 3.0\n\n[replay]\ndt = 0.002\n")
    out_h5 = tmp_path / "r.h5"
    res = CliRunner().invoke(app_module.app, ["replay", str(models["sim2"]), "-o", str(out_h5),
                                              "--config", str(cfg), "--rerun", "none"])  # fmt: skip
    assert res.exit_code == 0, res.output
    with h5py.File(out_h5) as f:
        ref = np.stack([f[f"agents/{a}/x"][()] for a in ("agent1", "agent2")], axis=1)
    team = gpdmp_cli.Team.load(models["sim2"], config=cfg)
    assert team.dt == 0.002 and team.model.cooperation.kappa_max == 3.0
    out = team.reset()
    x = [np.stack([out[a].x.copy() for a in team.agents])]
    for _ in range(ref.shape[0] - 1):
        out = team.step()
        x.append(np.stack([out[a].x.copy() for a in team.agents]))
    assert np.abs(np.array(x) - ref).max() <= 1e-12
    assert (
        gpdmp_cli.Team.load(models["sim2"], config=cfg, kappa_max=4.0).model.cooperation.kappa_max
        == 4.0
    )


@pytest.mark.slow
def test_the_example_loop_runs(
    models: dict[str, Path], monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """examples/online_loop.py on Exp 2 with the right arm held in [30, 35] s (its joints
    frozen: their FK is the feedback) runs against the API as documented and both arms end
    within 2 mm of their goals."""
    import runpy
    import sys

    args = ["online_loop.py", str(models["exp2"]), "--hold", "right@30-35"]
    monkeypatch.setattr(sys, "argv", args)
    runpy.run_path(str(REPO / "examples" / "online_loop.py"), run_name="__main__")
    lines = capsys.readouterr().out.splitlines()
    ends = [float(line.split(" ends ")[1].split()[0]) for line in lines if " ends " in line]
    assert len(ends) == 2 and max(ends) <= 2.0, lines
