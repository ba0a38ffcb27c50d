"""record -> train -> replay -> inspect through the CLI on the bundled Sim 2, and every user
error of train, replay and inspect (one line on stderr, exit code 1, nothing written)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import h5py
import numpy as np
import pytest
from numpy.testing import assert_allclose
from typer.testing import CliRunner, Result

from gpdmp_cli.cli import app as app_module

app = app_module.app
runner = CliRunner()
REPO = Path(__file__).resolve().parents[2]


def run(*args: str | Path) -> Result:
    return runner.invoke(app, [str(a) for a in args])


def assert_clean_error(res: Result, match: str) -> None:
    assert res.exit_code == 1, res.output
    assert "Traceback" not in res.output
    lines = res.stderr.strip().splitlines()
    errors = [line for line in lines if line.startswith("error: ")]
    assert len(errors) == 1 and lines[-1] == errors[0], lines  # progress lines may come first
    assert match in errors[0], errors[0]


@pytest.fixture(scope="module")
def sim2(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("sim2")
    res = run("record", REPO / "configs" / "sim2.toml", "-o", d / "demos.h5")
    assert res.exit_code == 0, res.output
    res = run("train", d / "demos.h5", "-o", d / "model.h5")  # config stored in demos.h5
    assert res.exit_code == 0, res.output
    assert "agent agent1: GP, 1-D" in res.output and "log marginal likelihood" in res.output
    return {"dir": d, "demos": d / "demos.h5", "model": d / "model.h5"}


def test_model_file_contract(sim2: dict[str, Path]) -> None:
    with h5py.File(sim2["model"]) as f:
        assert f.attrs["format"] == "gpdmp-model"
        gp = f["agents/agent1/gp"]
        assert gp["lengthscale"][()].tolist() == [0.5]  # Table I, Sim 2
        assert gp["X"].ndim == 1 and gp["Y"].shape == (gp["X"].shape[0], 1)
        assert "sim2.toml" in f.attrs["demos_file"] or len(f.attrs["demos_sha256"]) == 64
        assert "[[agent]]" in f.attrs["config"]
        # no m x m matrix anywhere: every dataset is at most (G, n) or (m, n)
        m = gp["X"].shape[0]

        def small(name: str, obj: object) -> None:
            if isinstance(obj, h5py.Dataset) and obj.ndim == 2:
                assert obj.shape[1] <= 3 or obj.shape[0] != m, name

        f.visititems(small)


def test_replay_writes_contract_and_metrics(sim2: dict[str, Path]) -> None:
    d = sim2["dir"]
    res = run(
        "replay",
        sim2["model"],
        "--cooperation",
        "constant",
        "--duration",
        "20",
        "--dt",
        "0.01",
        "-o",
        d / "r.h5",
        "--metrics",
        d / "m.json",
    )
    assert res.exit_code == 0, res.output
    assert "tracking RMSE" in res.output and "formation error" in res.output
    m = json.loads((d / "m.json").read_text())
    assert (
        m["cooperation"] == "constant" and m["dt"] == 0.01 and m["duration"] == pytest.approx(20.0)
    )
    assert set(m["agents"]) == {"agent1", "agent2"}
    a1 = m["agents"]["agent1"]
    assert set(a1) == {"tracking_rmse", "tracking_rmse_all", "goal_error", "goal_missed"}
    # 20 s of a 100 s demonstration: the goal is missed, for want of time (Table I's gains
    # settle in 9.233 / (alpha / 2) = 184.7 s after the demonstration's 100 s)
    assert a1["goal_missed"]["cause"] == "duration"
    assert a1["goal_missed"]["needed_duration"] == pytest.approx(100.0 + 9.233 / 0.05, rel=1e-3)
    assert "warning: agent 'agent1' ends" in res.output and "needs about 284.7 s" in res.output
    with h5py.File(d / "r.h5") as f:
        T = f["agents/agent1/t"].shape[0]
        assert T == 2001 and f["agents/agent1/t"][0] == 0.0
        assert f["agents/agent1/x"].shape == (T, 1)
        for key in ("phase", "sigma", "kappa", "eta"):
            assert f[f"agents/agent2/{key}"].shape == (T,)
        np.testing.assert_allclose(f["agents/agent1/kappa"][()], 5.0)  # constant: kappa_max / N
        assert f["team/leader"].shape == (T,)
        assert f["team/links"][()].tolist() == [[0, 1]]
        assert f["team/distance"][()].tolist() == [100.0]
        fe = f["team/formation_error"][()]
        assert fe.shape == (T, 1)
        assert m["formation_error_max"] == pytest.approx(float(fe.max()))
    res = run("inspect", d / "r.h5")
    assert res.exit_code == 0 and "gpdmp-replay" in res.output and "formation_error" in res.output


def test_strict_replay_that_misses_its_goal_exits_1_and_writes_nothing(
    sim2: dict[str, Path],
) -> None:
    d = sim2["dir"]
    out = d / "strict.h5"
    res = run("replay", sim2["model"], "--duration", "20", "--dt", "0.01", "-o", out, "--strict")
    assert res.exit_code == 1 and not out.exists()
    err = res.stderr.strip().splitlines()[-1]
    assert err.startswith("error: --strict: agent 'agent1' ends ") and "nothing written" in err


def test_replay_goal_and_tau(sim2: dict[str, Path]) -> None:
    d = sim2["dir"]
    res = run(
        "replay",
        sim2["model"],
        "--goal",
        "agent1=250",
        "--goal",
        "agent2=350",
        "--tau",
        "2",
        "--dt",
        "0.02",
        "--duration",
        "1200",
        "-o",
        d / "g.h5",
        "--metrics",
        d / "g.json",
    )
    assert res.exit_code == 0, res.output
    m = json.loads((d / "g.json").read_text())
    with h5py.File(d / "g.h5") as f:
        assert f["agents/agent1/goal"][()].tolist() == [250.0]
        # 1200 s at tau = 2: the demonstration (200 s), then 10 / (sqrt(alpha beta) / tau)
        # = 400 s for the spring to settle, twice over
        assert abs(f["agents/agent1/x"][-1, 0] - 250.0) < 1.0
        assert abs(f["agents/agent2/x"][-1, 0] - 350.0) < 1.0
    assert m["agents"]["agent2"]["goal_error"] < 1.0


def test_inspect_demos_and_model(sim2: dict[str, Path]) -> None:
    for key, kind in (("demos", "gpdmp-demos"), ("model", "gpdmp-model")):
        res = run("inspect", sim2[key])
        assert res.exit_code == 0 and kind in res.output


def test_version_and_help() -> None:
    res = run("--version")
    assert res.exit_code == 0 and res.output.startswith("gpdmp ")
    res = run("--help")
    for cmd in ("record", "train", "replay", "inspect"):
        assert cmd in res.output
    assert "plot" in res.output
    res = run("replay", "--help")
    for opt in ("--cooperation", "--goal", "--start", "--tau", "--duration", "--dt", "--metrics"):
        assert opt in res.output


def _summaries(text: str) -> dict[str, str]:
    """The "Commands:" lines of a --help text: command -> its one-line summary."""
    lines = text.split("Commands:")[1].strip().splitlines()
    return {ln.split()[0]: " ".join(ln.split()[1:]) for ln in lines if ln.strip()}


def test_help_summaries_are_whole_sentences_and_every_writer_has_force() -> None:
    """Click cuts a docstring at its first "." ("Simulate ... (eqs."); the summaries are
    given whole, and each command that writes a file can replace a read-only one."""
    top = _summaries(run("--help").output)
    plots = _summaries(run("plot", "--help").output)
    assert set(top) == {"record", "train", "replay", "inspect", "view", "warm-up", "plot"}
    assert set(plots) == {"forcing", "reproduction", "orientation", "cooperation", "paths",
                          "formation", "pose", "kappa", "report"}  # fmt: skip
    for name, summary in {**top, **plots}.items():
        assert summary.endswith(".") and not summary.endswith("..."), (name, summary)
        assert summary.count("(") == summary.count(")"), (name, summary)
    for cmd in (["record"], ["train"], ["replay"], *(["plot", p] for p in plots)):
        assert "--force" in run(*cmd, "--help").output, cmd


def test_shell_completion_is_offered(monkeypatch: pytest.MonkeyPatch) -> None:
    assert "--install-completion" in run("--help").output
    # --show-completion is a flag: typer detects the shell from the processes above, and a
    # test run whose parent shell has exited has none (exit 1, "Shell  not supported");
    # what is tested here is gpdmp's script, so the detection is given bash
    import typer.completion

    monkeypatch.setattr(typer.completion, "_get_shell_name", lambda: "bash")
    res = run("--show-completion")
    assert res.exit_code == 0 and "_gpdmp_completion" in res.output


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (["--cooperation", "bogus"], "--cooperation must be one of"),
        (["--goal", "agent1"], "expected NAME=v1"),
        (["--goal", "agent1=a,b"], "must be numbers"),
        (["--goal", "nobody=1"], "unknown agent 'nobody'"),
        (["--goal", "agent1=1,2"], "has 2 components"),
        (["--start", "agent1=1", "--start", "agent1=2"], "twice"),
        (["--tau", "0"], "--tau must be a number > 0"),
        (["--dt", "-1"], "--dt must be a number > 0"),
        (["--duration", "1e-9"], "shorter than one step"),
    ],
)
def test_replay_errors(sim2: dict[str, Path], args: list[str], match: str) -> None:
    out = sim2["dir"] / "bad.h5"
    res = run("replay", sim2["model"], *args, "-o", out)
    assert_clean_error(res, match)
    assert not out.exists()


def test_replay_lwr_model_refuses_dynamic(tmp_path: Path, sim2: dict[str, Path]) -> None:
    cfg = (
        (REPO / "configs" / "sim2.toml")
        .read_text()
        .replace("optimize = false", 'optimize = false\nregressor = "lwr"')
    )
    assert 'regressor = "lwr"' in cfg
    (tmp_path / "lwr.toml").write_text(cfg.replace("../data/", str(REPO / "data") + "/"))
    res = run("train", sim2["demos"], "--config", tmp_path / "lwr.toml", "-o", tmp_path / "lwr.h5")
    assert res.exit_code == 0, res.output
    assert "LWR" in res.output
    res = run("replay", tmp_path / "lwr.h5", "--cooperation", "dynamic", "-o", tmp_path / "r.h5")
    assert_clean_error(res, "needs each agent's GP variance")
    assert not (tmp_path / "r.h5").exists()
    res = run(
        "replay",
        tmp_path / "lwr.h5",
        "--cooperation",
        "constant",
        "--dt",
        "0.01",
        "-o",
        tmp_path / "r.h5",
    )
    assert res.exit_code == 0, res.output


def test_file_kind_errors(tmp_path: Path, sim2: dict[str, Path]) -> None:
    junk = tmp_path / "junk.h5"
    junk.write_bytes(b"not hdf5")
    assert_clean_error(run("replay", junk, "-o", tmp_path / "r.h5"), "is not an HDF5 file")
    assert_clean_error(
        run("replay", sim2["demos"], "-o", tmp_path / "r.h5"), "expected a gpdmp-model"
    )
    assert_clean_error(
        run("train", sim2["model"], "-o", tmp_path / "m.h5"), "expected a gpdmp-demos"
    )
    assert_clean_error(run("inspect", tmp_path / "missing.h5"), "does not exist")
    foreign = tmp_path / "foreign.h5"
    with h5py.File(foreign, "w") as f:
        f["x"] = 1
    assert_clean_error(run("inspect", foreign), "not one gpdmp wrote")
    assert not (tmp_path / "r.h5").exists() and not (tmp_path / "m.h5").exists()


def test_schema_version_is_checked(tmp_path: Path, sim2: dict[str, Path]) -> None:
    p = tmp_path / "future.h5"
    p.write_bytes(sim2["model"].read_bytes())
    with h5py.File(p, "a") as f:
        f.attrs["schema_version"] = "2.0"
    assert_clean_error(run("replay", p, "-o", tmp_path / "r.h5"), "schema version 2.0")


def test_train_errors(tmp_path: Path, sim2: dict[str, Path]) -> None:
    cfg = tmp_path / "c.toml"
    cfg.write_text(
        '[gp]\nlengthscale = [0.1, 0.2]\n[[agent]]\nname = "agent1"\n[[agent]]\nname = "agent2"\n'
    )
    res = run("train", sim2["demos"], "--config", cfg, "-o", tmp_path / "m.h5")
    assert_clean_error(res, "lengthscale has 2 values but the agent has 1 dimension(s)")
    cfg.write_text('[[agent]]\nname = "other"\n')
    assert_clean_error(
        run("train", sim2["demos"], "--config", cfg, "-o", tmp_path / "m.h5"),
        "have no agent(s) ['other']",
    )
    cfg.write_text('[gp]\nwhat = 1\n[[agent]]\nname = "agent1"\n')
    assert_clean_error(
        run("train", sim2["demos"], "--config", cfg, "-o", tmp_path / "m.h5"),
        "unknown key 'what' in [gp]",
    )
    assert_clean_error(
        run("train", sim2["demos"], "--config", tmp_path / "none.toml"), "does not exist"
    )
    assert not (tmp_path / "m.h5").exists()


@pytest.mark.slow
def test_bundled_replay_without_model(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """`gpdmp replay` with no argument records and trains the bundled scenario into the cache
    (XDG_CACHE_HOME is a temp folder in the tests) and replays into the current folder."""
    monkeypatch.chdir(tmp_path)
    res = run("replay", "--dt", "0.01")
    assert res.exit_code == 0, res.output
    assert "recording and training" in res.output
    assert (tmp_path / "replay.h5").is_file()
    check_bundled_outputs(tmp_path, res.stdout, 0.01)
    res = run("replay", "--dt", "0.01")
    assert res.exit_code == 0 and "using the cached model" in res.output


#: The bundled Exp 2's dynamic replay, measured on 2026-12-24 on the reached tool points
#: (p_tool): tracking RMSE [m] per arm (the same at dt = 10 ms and 1 ms to 4 digits) and the
#: tilt's max [deg]; the checks allow 10x.
BUNDLED = {"left": 4.19e-4, "right": 3.64e-4, "tilt": 1.87e-3}
TABLE_HEAD = ("agent  tracking RMSE [mm]  RMSE all [mm]  goal error [mm]  IK residual max [mm]  "
              "limit hits  velocity hits")  # fmt: skip


def printed_table(stdout: str) -> dict[str, list[float]]:
    """The agent rows of the metrics table `gpdmp replay` printed: name -> its six numbers
    (tracking RMSE, RMSE all, goal error, IK residual max [m: the table's mm / 1000], limit
    hits, velocity hits)."""
    lines = stdout.splitlines()
    k = next(i for i, ln in enumerate(lines) if ln.split()[:3] == ["agent", "tracking", "RMSE"])
    assert " ".join(lines[k].split()) == " ".join(TABLE_HEAD.split()), lines[k]
    assert set(lines[k + 1].replace(" ", "")) == {"-"}, lines[k + 1]
    rows = {}
    for ln in lines[k + 2 :]:
        cells = ln.split()
        if len(cells) != 7:
            break
        values = [float(c) for c in cells[1:]]
        rows[cells[0]] = [v / 1e3 for v in values[:4]] + values[4:]  # mm -> m
    return rows


def check_bundled_outputs(folder: Path, stdout: str, dt: float) -> None:
    """What the main job (`gpdmp replay` without a model file, dynamic cooperation over the
    default 150 s) printed and wrote in ``folder``: the metrics table against the metrics
    stored in replay.h5 and against the file's own tool points and goals, and the .rrd read
    back (the arms' joints, the object, the signals over the whole replay)."""
    from rerun.chunk import RrdReader

    lines = stdout.splitlines()
    assert f"cooperation: dynamic, duration 150 s, dt {dt:g} s" in lines
    assert "wrote replay.h5, replay.rrd" in lines
    rows = printed_table(stdout)
    assert set(rows) == {"left", "right"}
    # the table prints 4 significant digits: half a unit of the 4th is <= 5e-4 relative
    digits = 5e-4
    with h5py.File(folder / "replay.h5") as f:
        metrics = json.loads(f.attrs["metrics"])
        for name, (track, track_all, goal_error, residual, limits, speeds) in rows.items():
            m = metrics["agents"][name]
            assert_allclose([track, track_all, goal_error, residual],
                            [m["tracking_rmse"], m["tracking_rmse_all"], m["goal_error"],
                             m["ik_residual_max"]], rtol=digits)  # fmt: skip
            # the goal error is the distance of the last reached tool point to the goal
            p_tool, goal = f[f"agents/{name}/p_tool"][()], f[f"agents/{name}/goal"][()]
            assert_allclose(goal_error, np.linalg.norm(p_tool[-1] - goal), rtol=digits)
            assert residual <= 1e-4  # fk(ik(p)) = p to 0.1 mm, as in tests/test_experiments.py
            assert limits == 0 and speeds == 0
            assert track <= 10 * BUNDLED[name]  # measured (BUNDLED); 10x
        fe = f["team/formation_error"][()]  # float32 in the file
        kappa = f["agents/left/kappa"][()]
    found = re.search(
        r"^formation error \(each link in its own kind\) \[mm\]: max (\S+), RMS (\S+)$",
        stdout, re.MULTILINE,
    )  # fmt: skip
    assert found, stdout
    # the file's float32 rounds to 6e-8 relative, below the 4 printed digits; printed in mm
    assert_allclose(float(found[1]) / 1e3, float(fe.max()), rtol=digits + 6e-8)
    assert_allclose(float(found[2]) / 1e3, float(np.sqrt(np.mean(fe.astype(float) ** 2))),
                    rtol=digits + 6e-8)  # fmt: skip
    tilt = re.search(r"^link left-right \(displacement\) \[mm\]: .*; tilt max (\S+) deg$",
                     stdout, re.MULTILINE)  # fmt: skip
    assert tilt and float(tilt[1]) <= 10 * BUNDLED["tilt"]  # measured (BUNDLED); 10x
    assert f"leader switches: {metrics['leader_switches']}" in lines

    rrd = folder / "replay.rrd"
    assert rrd.is_file() and rrd.stat().st_size > 0
    chunks: dict[str, list] = {}
    for chunk in RrdReader(str(rrd)).stream().to_chunks():
        chunks.setdefault(chunk.entity_path, []).append(chunk)
    for name in ("left", "right"):
        for entity in ("path", "marker", "kuka_lwr4", "demos/demo_0/train"):
            assert f"/{name}/{entity}" in chunks, (name, entity)
        joints = [e for e in chunks if e.startswith(f"/{name}/joints/")]
        assert len(joints) == 7, joints  # the KUKA LWR 4+'s seven joints
    assert "/object/left-right" in chunks and "/signals/leader" in chunks
    # a signal spans the whole replay and keeps its extremes (each bin's min and max)
    batches = [c.to_record_batch() for c in chunks["/signals/kappa/left"] if not c.is_static]
    seconds = np.concatenate([b["time"].to_numpy() for b in batches]) / np.timedelta64(1, "s")
    values = np.concatenate([np.asarray(b["Scalars:scalars"].to_pylist(), dtype=float).ravel()
                             for b in batches])  # fmt: skip
    assert seconds.min() == 0.0 and seconds.max() == pytest.approx(150.0, abs=1e-9)  # ns ticks
    # both float32 samples of the same float64 kappa
    assert_allclose([values.min(), values.max()], [kappa.min(), kappa.max()], rtol=1e-7)


@pytest.mark.slow
def test_bundled_replay_at_the_control_rate_solves_the_arms(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The main job as a user runs it: `gpdmp replay` with no option, the IK of both arms at
    the config's 1 kHz. The written joint trajectories reach, through forward kinematics, the
    tool points the file holds and the Cartesian replay they were solved for, within the
    arms' limits."""
    from gpdmp_cli.io.model import read_model
    from gpdmp_cli.pipeline.bundled import cache_dir
    from gpdmp_cli.robot import load_robot, tool_position, tool_positions

    monkeypatch.chdir(tmp_path)
    res = run("replay")
    assert res.exit_code == 0, res.output
    check_bundled_outputs(tmp_path, res.stdout, 0.001)
    (model,) = cache_dir().glob("exp2-*/model.h5")
    team = read_model(model)
    with h5py.File(tmp_path / "replay.h5") as f:
        assert f.attrs["dt"] == 0.001
        for agent in team.agents:
            assert agent.robot is not None
            robot = load_robot(agent.robot.robot, agent.robot.base, agent.robot.tool)
            g = f[f"agents/{agent.name}"]
            t, q, p_tool, x = g["t"][()], g["q"][()], g["p_tool"][()], g["x"][()]
            assert t.shape == (150_001,) and q.shape == (150_001, robot.nq)
            assert_allclose(np.diff(t), 0.001, rtol=0, atol=1e-9)  # t = k dt, to rounding
            # q is float32 in the file (half an ulp: <= 6e-8 rad per joint, 7 joints, the tool
            # < 1.2 m from each axis); p_tool float64. Pinocchio's own FK on every 100th step
            # (the reference), the compiled one on all of them
            every = np.arange(0, t.size, 100)
            fk = np.array([tool_position(robot, q[k]) for k in every])
            assert_allclose(fk, p_tool[every], rtol=0, atol=7 * 6e-8 * 1.2)
            assert_allclose(tool_positions(robot, q), p_tool, rtol=0, atol=7 * 6e-8 * 1.2)
            # the arm reached the replayed path to the IK solver's tolerance, 10 um (measured
            # 5e-13 m on 2026-12-24: Newton's last step lands far inside it)
            assert np.abs(p_tool - x).max() <= 1e-5
            assert np.all(q >= robot.lower - 1e-6) and np.all(q <= robot.upper + 1e-6)  # f32
            speed = np.abs(np.diff(q.astype(float), axis=0)) / 0.001
            assert np.all(speed <= robot.velocity_limit), speed.max(axis=0)
