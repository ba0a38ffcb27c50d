"""Replay-time cooperation settings through the CLI: --config (only [cooperation], [replay],
[ik], [[link]], key by key), --formation, --kappa-max, --handover-rate, --certainty-floor,
--eta, --push; the goal-consistency warning; formation settings in a config; model files
written before formation kinds."""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from typer.testing import CliRunner, Result

from gpdmp_cli.cli import app as app_module
from gpdmp_cli.config import config_from_text
from gpdmp_cli.errors import ConfigError

app = app_module.app
runner = CliRunner()
REPO = Path(__file__).resolve().parents[2]


def run(*args: str | Path) -> Result:
    return runner.invoke(app, [str(a) for a in args])


def assert_clean_error(res: Result, match: str) -> None:
    assert res.exit_code == 1, res.output
    assert "Traceback" not in res.output
    lines = res.stderr.strip().splitlines()
    assert lines[-1].startswith("error: ") and match in lines[-1], lines


@pytest.fixture(scope="module")
def sim2(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Sim 2 (paper mode) recorded and trained once."""
    d = tmp_path_factory.mktemp("sim2-settings")
    assert run("record", REPO / "configs" / "sim2.toml", "-o", d / "demos.h5").exit_code == 0
    assert run("train", d / "demos.h5", "-o", d / "model.h5").exit_code == 0
    return {"dir": d, "model": d / "model.h5"}


def replay_metrics(sim2: dict[str, Path], name: str, *args: str | Path) -> dict:
    d = sim2["dir"]
    res = run(
        "replay", sim2["model"], "--dt", "0.01", "-o", d / f"{name}.h5",
        "--metrics", d / f"{name}.json", *args,
    )  # fmt: skip
    assert res.exit_code == 0, res.output
    return _without_run_id(json.loads((d / f"{name}.json").read_text()))


def _without_run_id(metrics: dict) -> dict:
    """The metrics without the run id (``io.atomic``: every run has its own)."""
    assert len(metrics.pop("run_id")) == 32
    return metrics


def test_config_sets_only_the_keys_it_has_and_flags_win(sim2: dict[str, Path]) -> None:
    d = sim2["dir"]
    base = replay_metrics(sim2, "base")
    assert base["formation"] == ["distance"] and base["handover_rate"] == 0.0  # paper mode
    cfg = d / "settings.toml"
    cfg.write_text(
        "[gp]\nlengthscale = 99.0\n"  # ignored: replay reads no [gp]
        "[cooperation]\nhandover_rate = 20.0\nkappa_max = 4.0\n"
        '[[link]]\nbetween = ["agent2", "agent1"]\nformation = "displacement"\n'
        "offset = [-100.0]\n"
        "[replay]\nduration = 140.0\n"
    )
    m = replay_metrics(sim2, "cfg", "--config", cfg)
    assert m["handover_rate"] == 20.0 and m["kappa_max"] == 4.0
    assert m["certainty_floor"] == 0.0  # not in the file: the model's
    assert m["duration"] == pytest.approx(140.0)
    link = m["links"][0]
    # matched in the other order: offset -100 of agent1 - agent2 is +100 of agent2 - agent1
    assert link["formation"] == "displacement" and link["offset"] == [100.0]
    m2 = replay_metrics(sim2, "flag", "--config", cfg, "--kappa-max", "6", "--formation",
                        "distance")  # fmt: skip
    assert m2["kappa_max"] == 6.0 and m2["links"][0]["formation"] == "distance"
    # the hand-over is what makes Sim 2 track: paper 8.3 / 18.6, with it ~0.5 / 0.9 units
    for a in ("agent1", "agent2"):
        assert m["agents"][a]["tracking_rmse"] < 0.3 * base["agents"][a]["tracking_rmse"]


def test_push_is_applied_and_recovered(sim2: dict[str, Path]) -> None:
    m = replay_metrics(
        sim2, "push", "--handover-rate", "20", "--push", "agent2@40=5", "--push", "agent1@60.004=-3"
    )
    first, second = m["pushes"]
    assert first["agent"] == "agent2" and first["t"] == pytest.approx(40.0)
    assert second["t"] == pytest.approx(60.01)  # the first 10 ms step at or after 60.004 s
    assert first["dx"] == [5.0]
    # kappa1 + kappa2 = 10: the distance error decays at ~10/s, recovered within a second
    assert first["error_peak"] == pytest.approx(5.0, abs=0.3)
    assert first["recovery_time"] is not None and first["recovery_time"] < 1.0


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (
            ["--formation", "rigid"],
            "--formation must be one of ['distance', 'displacement', 'pose']",
        ),
        (["--kappa-max", "-1"], "--kappa-max must be a number >= 0"),
        (["--handover-rate", "nan"], "--handover-rate must be a number >= 0"),
        (["--certainty-floor", "2"], "--certainty-floor must be in [0, 1]"),
        (["--push", "agent1=3"], "expected NAME@T=DX[,DY[,DZ]]"),
        (["--push", "agent1@x=3"], "T [s] and the displacement must be numbers"),
        (["--push", "agent1@-1=3"], "T must be >= 0 s"),
        (["--push", "nobody@1=3"], "--push names unknown agent 'nobody'"),
        (["--push", "agent1@1=3,4"], "a push needs 1 finite components"),
        (["--push", "agent1@1000=3"], "after the end of the replay"),
        (["--config", "missing.toml"], "--config: file missing.toml does not exist"),
    ],
)
def test_replay_setting_errors(sim2: dict[str, Path], args: list[str], match: str) -> None:
    out = sim2["dir"] / "never.h5"
    assert_clean_error(run("replay", sim2["model"], "--dt", "0.01", "-o", out, *args), match)
    assert not out.exists()


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ('[[link]]\nbetween = ["agent1", "nobody"]\n', "is not a link of the model"),
        (
            '[cooperation]\nformation = "displacement"\n[[link]]\nbetween = ["agent1", "agent2"]'
            "\ndistance = 50.0\n",
            "distance is for a distance link, this one is a displacement link",
        ),
        (
            '[[link]]\nbetween = ["agent1", "agent2"]\noffset = [1.0]\n',
            "offset is for a displacement link",
        ),
        ("[cooperation]\nhandover_rate = -1\n", "handover_rate must be a finite number >= 0"),
        ("[cooperation]\nspeed = 1\n", "unknown key 'speed' in [cooperation]"),
        ("[plot]\n", "unknown key or section 'plot'"),
    ],
)
def test_replay_config_errors(sim2: dict[str, Path], text: str, match: str) -> None:
    cfg = sim2["dir"] / "bad.toml"
    cfg.write_text(text)
    assert_clean_error(run("replay", sim2["model"], "--dt", "0.01", "--config", cfg), match)


def test_inconsistent_goals_warn(sim2: dict[str, Path]) -> None:
    d = sim2["dir"]
    res = run("replay", sim2["model"], "--dt", "0.01", "-o", d / "w.h5", "--formation",
              "displacement", "--goal", "agent2=370")  # fmt: skip
    assert res.exit_code == 0, res.output
    warning = [line for line in res.stderr.splitlines() if line.startswith("warning: ")]
    assert len(warning) == 3 and "link [agent1, agent2]" in warning[0], res.stderr
    assert "differ from the link's offset by 30" in warning[0]
    # and each agent's missed goal, with that cause (not the gains' settling time)
    for name, line in zip(("agent1", "agent2"), warning[1:], strict=True):
        assert line.startswith(f"warning: agent {name!r} ends ") and "formation holds it" in line


def test_model_written_before_formation_kinds_replays_in_paper_mode(
    sim2: dict[str, Path],
) -> None:
    """A model.h5 of before this change has no formation, offset, handover_rate or
    certainty_floor: it is the paper's model and replays as such, with identical numbers."""
    d = sim2["dir"]
    new = replay_metrics(sim2, "new", "--handover-rate", "0", "--certainty-floor", "0")
    old = d / "old_model.h5"
    old.write_bytes(sim2["model"].read_bytes())
    with h5py.File(old, "a") as f:
        for key in ("formation", "handover_rate", "certainty_floor"):
            del f["team"].attrs[key]
        del f["team/offset"]
        del f.attrs["digest"]  # nor a content digest: files of then had none
    res = run("replay", old, "--dt", "0.01", "-o", d / "old.h5", "--metrics", d / "old.json")
    assert res.exit_code == 0, res.output
    assert "warning: " in res.stderr and "has no content digest" in res.stderr
    assert _without_run_id(json.loads((d / "old.json").read_text())) == new


def test_config_formation_errors() -> None:
    head = '[[agent]]\nname = "a"\n[[agent]]\nname = "b"\n'
    cases = [
        ('[cooperation]\nformation = "rigid"\n', '[cooperation] formation must be "distance"'),
        ('[[link]]\nbetween = ["a", "b"]\ndistance = 1.0\n', "distance is for a distance link"),
        (
            '[cooperation]\nformation = "distance"\n[[link]]\nbetween = ["a", "b"]\n'
            "offset = [1.0]\n",
            "offset is for a displacement link",
        ),
        ('[[link]]\nbetween = ["a", "b"]\nformation = "line"\n', "formation must be"),
        ('[[link]]\nbetween = ["a", "b"]\noffset = [0.0, 0.0]\n', "not all zero"),
        ("[cooperation]\ncertainty_floor = 1.5\n", "certainty_floor must be in [0, 1]"),
    ]
    for text, match in cases:
        with pytest.raises(ConfigError, match=match.replace("[", r"\[").replace("]", r"\]")):
            config_from_text(head + text, Path("."))
    cfg = config_from_text(head + '[[link]]\nbetween = ["a", "b"]\nformation = "distance"\n'
                           "distance = 2.0\n", Path("."))  # fmt: skip
    assert cfg.links[0].kind(cfg.cooperation.formation) == "distance"
    # unset: "pose" between agents with orientation, else "displacement"
    assert cfg.cooperation.formation is None
    unset = config_from_text(head + '[[link]]\nbetween = ["a", "b"]\n', Path(".")).links[0]
    assert unset.kind(None) == "displacement" and unset.kind(None, oriented=True) == "pose"


# --- a pose link's grasp from --config ---------------------------------------------------------

GRASP = Rotation.from_euler("zx", [170.0, 10.0], degrees=True), np.array([-0.30, 0.05, 0.02])


def _write_pair(d: Path) -> None:
    """Two hand-held tools (Cartesian CSVs with quaternions) holding one rigid object: a turns
    40 deg about a slanted axis while it moves 0.2 m; T_b = T_a T_ab with the grasp GRASP."""
    t = np.arange(0, 201) / 100.0  # [s]
    s = t / 2.0
    mj = 10 * s**3 - 15 * s**4 + 6 * s**5
    R_a = Rotation.from_rotvec(np.radians(40) * mj[:, None] * np.array([0.36, 0.48, 0.8]))
    x_a = np.stack([0.2 * mj, 0.1 * mj, 0.3 + 0.05 * mj], axis=1)
    R_ab, r_ab = GRASP
    poses = {"a": (x_a, R_a), "b": (x_a + R_a.apply(r_ab), R_a * R_ab)}
    for name, (x, R) in poses.items():
        xyzw = R.as_quat()
        table = np.column_stack([t, x, xyzw[:, 3], xyzw[:, :3]])
        np.savetxt(d / f"{name}.csv", table, delimiter=",", header="t,x,y,z,qw,qx,qy,qz",
                   comments="", fmt="%.12g")  # fmt: skip
    (d / "pair.toml").write_text(
        '[[agent]]\nname = "a"\nrecording = "a.csv"\n[[agent]]\nname = "b"\nrecording = "b.csv"\n'
        '[[link]]\nbetween = ["a", "b"]\n'
    )


@pytest.fixture(scope="module")
def pair(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("pose-pair")
    _write_pair(d)
    assert run("record", d / "pair.toml", "-o", d / "demos.h5").exit_code == 0
    res = run("train", d / "demos.h5", "-o", d / "model.h5")
    assert res.exit_code == 0, res.output
    return {"dir": d, "model": d / "model.h5"}


def _quat(R: Rotation) -> list[float]:
    x, y, z, w = R.as_quat()
    return [float(w), float(x), float(y), float(z)]


def _link_file(d: Path, name: str, between: str, R: Rotation | None, r: np.ndarray | None) -> Path:
    lines = ["[[link]]", f"between = {between}"]
    if r is not None:
        lines.append(f"offset = [{', '.join(repr(float(v)) for v in r)}]")
    if R is not None:
        lines.append(f"rotation = [{', '.join(repr(v) for v in _quat(R))}]")
    path = d / f"{name}.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


def _replayed_grasp(path: Path) -> tuple[Rotation, np.ndarray]:
    """The grasp the replay kept (R_ab, r_ab), as its file stores it."""
    with h5py.File(path) as f:
        return Rotation.from_matrix(f["team/relative_rotation"][0]), f["team/relative_position"][0]


def test_a_pose_links_offset_and_rotation_in_config_are_the_kept_grasp(
    pair: dict[str, Path],
) -> None:
    """[[link]] offset and rotation of a --config file replace a pose link's grasp (the second
    tool's position and rotation in the first's frame), not a displacement offset the link does
    not use; named the other way round (between = [b, a]) they are T_ba = T_ab^-1 and give the
    same replay. The reproduced tools then hold the new grasp, checked by scipy at the end."""
    d = pair["dir"]
    R_new = Rotation.from_euler("zx", [160.0, 0.0], degrees=True)
    r_new = np.array([-0.28, 0.0, 0.02])
    forward = _link_file(d, "fwd", '["a", "b"]', R_new, r_new)
    reverse = _link_file(d, "rev", '["b", "a"]', R_new.inv(), -R_new.inv().apply(r_new))
    files = {}
    for name, cfg in (("fwd", forward), ("rev", reverse), ("taught", None)):
        files[name] = d / f"{name}.h5"
        extra = ["--config", cfg] if cfg is not None else []
        res = run("replay", pair["model"], "-o", files[name], "--duration", "12", *extra)
        assert res.exit_code == 0, res.output
    for name in ("fwd", "rev"):
        R_kept, r_kept = _replayed_grasp(files[name])
        assert (R_kept.inv() * R_new).magnitude() < 1e-9  # the file's rotation (scipy's matrix)
        np.testing.assert_allclose(r_kept, r_new, rtol=0, atol=1e-12)
    R_taught, r_taught = _replayed_grasp(files["taught"])
    assert (R_taught.inv() * GRASP[0]).magnitude() < 1e-6  # from the first samples
    np.testing.assert_allclose(r_taught, GRASP[1], rtol=0, atol=1e-6)
    with h5py.File(files["fwd"]) as f, h5py.File(files["rev"]) as g:
        for agent in ("a", "b"):
            np.testing.assert_allclose(f[f"agents/{agent}/x"][()], g[f"agents/{agent}/x"][()],
                                       rtol=0, atol=1e-12)  # fmt: skip
        q_a, q_b = f["agents/a/quat"][-1], f["agents/b/quat"][-1]
        x_a, x_b = f["agents/a/x"][-1], f["agents/b/x"][-1]
    R_a = Rotation.from_quat([*q_a[1:], q_a[0]])
    R_b = Rotation.from_quat([*q_b[1:], q_b[0]])
    # the goals were taught with the old grasp (0.02 m and 10 deg apart): the coupling holds
    # the new one against them to within a tenth of that difference
    assert (R_a.inv() * R_b * R_new.inv()).magnitude() < np.radians(1.0)
    assert np.linalg.norm(R_a.inv().apply(x_b - x_a) - r_new) < 0.002


def test_a_pose_link_in_config_needs_orientation(sim2: dict[str, Path]) -> None:
    cfg = sim2["dir"] / "pose.toml"
    cfg.write_text('[[link]]\nbetween = ["agent1", "agent2"]\nformation = "pose"\n'
                   "offset = [1.0, 0.0, 0.0]\n")  # fmt: skip
    out = sim2["dir"] / "never.h5"
    res = run("replay", sim2["model"], "--dt", "0.01", "-o", out, "--config", cfg)
    assert_clean_error(res, "a pose link needs both agents' orientations")
    assert not out.exists()
