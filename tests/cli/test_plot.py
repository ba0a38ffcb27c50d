"""`gpdmp plot` through the CLI on the bundled Sim 2 and Sim 3 (replays at dt = 0.01 s): every
subcommand writes its format, the report writes one PDF / HTML document from a config, and
every user error is one `error:` line with exit code 1, no traceback and no output file."""

from __future__ import annotations

import json
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import pytest
from numpy.testing import assert_allclose
from rerun.chunk import RrdReader
from scipy.spatial.transform import Rotation
from typer.testing import CliRunner, Result

from gpdmp_cli.cli import app as app_module
from gpdmp_cli.io.model import read_model
from gpdmp_cli.io.replay_file import read_replay
from gpdmp_cli.viz.figures import orientation_figure, pose_figure
from gpdmp_cli.viz.plotdata import pose_link_errors

app = app_module.app
runner = CliRunner()
REPO = Path(__file__).resolve().parents[2]
DT = 0.01  # [s]
MAGIC = {"png": b"\x89PNG\r\n\x1a\n", "pdf": b"%PDF-", "svg": b"<?xml"}


@pytest.fixture(scope="module")
def sim2(
    tmp_path_factory: pytest.TempPathFactory, plot_scenario: Callable[..., dict[str, Path]]
) -> dict[str, Path]:
    return plot_scenario(tmp_path_factory.getbasetemp(), "sim2", ("constant", "dynamic"))


@pytest.fixture(scope="module")
def sim3(
    tmp_path_factory: pytest.TempPathFactory, plot_scenario: Callable[..., dict[str, Path]]
) -> dict[str, Path]:
    return plot_scenario(tmp_path_factory.getbasetemp(), "sim3", ("constant", "dynamic"))


#: The pose pair: two hand-held tools ("a", "b"; Cartesian CSV with quaternions) carry a rigid
#: 0.3 m object for 2 s at 250 Hz while it turns 40 deg about z and tilts up to 15 deg about y;
#: b holds it at a + R_a (0.3, 0, 0) with R_b = R_a R_z(180 deg); one link (a pose link, the
#: default between agents with orientation).
PAIR_RATE, PAIR_DURATION, PAIR_LENGTH = 250.0, 2.0, 0.3  # [Hz], [s], [m]
PAIR_CONFIG = """[[agent]]
name = "a"
recording = "a.csv"

[[agent]]
name = "b"
recording = "b.csv"

[[link]]
between = ["a", "b"]
"""


def _pair_rotations(t: np.ndarray) -> Rotation:
    s = t / PAIR_DURATION
    mj = 10 * s**3 - 15 * s**4 + 6 * s**5
    turn = Rotation.from_rotvec(np.radians(40.0) * mj[:, None] * [0.0, 0.0, 1.0])
    tilt = Rotation.from_rotvec(np.radians(15.0) * np.sin(np.pi * mj)[:, None] * [0.0, 1.0, 0.0])
    return turn * tilt


def write_pair(folder: Path) -> Path:
    """The pose pair's two CSVs (positions with 0.1 mm noise) and config; the config's path."""
    t = np.arange(round(PAIR_DURATION * PAIR_RATE) + 1) / PAIR_RATE
    s = t / PAIR_DURATION
    mj = 10 * s**3 - 15 * s**4 + 6 * s**5
    Ra = _pair_rotations(t)
    xa = np.stack([0.25 * mj, -0.1 * mj, 0.05 * np.sin(np.pi * mj)], axis=1)
    xb = xa + Ra.apply([PAIR_LENGTH, 0.0, 0.0])
    rng = np.random.default_rng(1)
    for name, x, R in (("a", xa, Ra), ("b", xb, Ra * Rotation.from_euler("z", np.pi))):
        xyzw = R.as_quat()
        table = np.column_stack([t, x + 1e-4 * rng.standard_normal(x.shape), xyzw[:, 3],
                                 xyzw[:, :3]])  # fmt: skip
        np.savetxt(folder / f"{name}.csv", table, delimiter=",", header="t,x,y,z,qw,qx,qy,qz",
                   comments="", fmt="%.12g")  # fmt: skip
    (folder / "pair.toml").write_text(PAIR_CONFIG)
    return folder / "pair.toml"


@pytest.fixture(scope="module")
def pair(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The pose pair recorded, trained and replayed (dynamic cooperation; with its .rrd)."""
    d = tmp_path_factory.mktemp("pair")
    config = write_pair(d)
    for args in (("record", config, "-o", d / "demos.h5"),
                 ("train", d / "demos.h5", "-o", d / "model.h5"),
                 ("replay", d / "model.h5", "-o", d / "replay.h5", "--rerun", "save")):  # fmt: skip
        res = run(*args)
        assert res.exit_code == 0, res.output
    return {"config": config, "model": d / "model.h5", "replay": d / "replay.h5",
            "rrd": d / "replay.rrd"}  # fmt: skip


def run(*args: str | Path) -> Result:
    return runner.invoke(app, [str(a) for a in args])


def assert_clean_error(res: Result, match: str) -> None:
    assert res.exit_code == 1, res.output
    assert "Traceback" not in res.output
    lines = res.stderr.strip().splitlines()
    errors = [line for line in lines if line.startswith("error: ")]
    assert len(errors) == 1 and lines[-1] == errors[0], lines
    assert match in errors[0], errors[0]


def pdf_pages(data: bytes) -> int:
    return len(re.findall(rb"/Type\s*/Page[^s]", data))


@pytest.mark.parametrize(
    ("command", "inputs", "fmt"),
    [
        ("forcing", ("sim2:model", "--lwr"), "png"),
        ("reproduction", ("sim2:constant", "sim2:dynamic"), "svg"),
        ("cooperation", ("sim2:dynamic",), "pdf"),
        ("paths", ("sim3:constant", "sim3:dynamic", "--plane", "yx"), "png"),
        ("formation", ("sim3:constant", "sim3:dynamic", "--yscale", "log"), "pdf"),
        ("kappa", ("--kappa-max", "10"), "png"),
        ("forcing", ("pair:model",), "png"),  # 6 dims: positions and rotation coordinates
        ("orientation", ("pair:replay",), "png"),
        ("pose", ("pair:replay", "--yscale", "log"), "svg"),
    ],
)
def test_each_command_writes_its_format(
    command: str,
    inputs: tuple[str, ...],
    fmt: str,
    request: pytest.FixtureRequest,
    tmp_path: Path,
) -> None:
    def resolve(a: str) -> str | Path:
        if ":" not in a:
            return a
        fixture, key = a.split(":")
        return request.getfixturevalue(fixture)[key]  # only the scenarios the case needs

    args = [resolve(a) for a in inputs]
    out = tmp_path / f"{command}.{fmt}"
    res = run("plot", command, *args, "-o", out)
    assert res.exit_code == 0, res.output
    assert res.stdout.strip() == f"wrote {out}"
    data = out.read_bytes()
    assert data.startswith(MAGIC[fmt]) and len(data) > 10_000
    assert sorted(p.name for p in tmp_path.iterdir()) == [out.name]  # no temp file left


def test_default_output_is_in_the_current_folder(
    sim2: dict[str, Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    res = run("plot", "cooperation", sim2["dynamic"])
    assert res.exit_code == 0, res.output
    assert (tmp_path / "cooperation.png").read_bytes().startswith(MAGIC["png"])


@pytest.mark.slow
def test_same_input_same_bytes(sim2: dict[str, Path], tmp_path: Path) -> None:
    for fmt in ("png", "pdf"):
        a, b = tmp_path / f"a.{fmt}", tmp_path / f"b.{fmt}"
        for out in (a, b):
            res = run("plot", "reproduction", sim2["constant"], sim2["dynamic"], "-o", out)
            assert res.exit_code == 0, res.output
        assert a.read_bytes() == b.read_bytes(), fmt


@pytest.mark.slow
def test_report_pdf_and_html_for_sim2(tmp_path: Path) -> None:
    config = REPO / "configs" / "sim2.toml"
    pdf = tmp_path / "sim2.pdf"
    res = run("plot", "report", config, "-o", pdf, "--dt", DT)
    assert res.exit_code == 0, res.output
    cache = tmp_path / "sim2_cache"
    assert f"cache: {cache}" in res.stdout and "recording and training" in res.stdout
    data = pdf.read_bytes()
    # summary, metrics + forcing, reproduction, cooperation, formation, kappa (1-D: no paths)
    assert data.startswith(b"%PDF") and pdf_pages(data) == 7
    assert b"CreationDate" not in data
    (folder,) = cache.iterdir()
    replays = {p.name for p in folder.glob("replay-*.h5")}
    assert replays == {f"replay-{s}-dt0.01.h5" for s in ("none", "constant", "dynamic")}

    # the second run uses the cache and gives the same bytes
    res = run("plot", "report", config, "-o", pdf, "--dt", DT)
    assert res.exit_code == 0 and "recording and training" not in res.stdout
    assert pdf.read_bytes() == data

    html = tmp_path / "sim2.html"
    res = run("plot", "report", config, "-o", html, "--dt", DT, "--cache", cache)
    assert res.exit_code == 0, res.output
    text = html.read_text(encoding="utf-8")
    assert text.count('src="data:image/png;base64,') == 5
    for scheme in ("none", "constant", "dynamic"):
        with h5py.File(folder / f"replay-{scheme}-dt0.01.h5") as f:
            m = json.loads(f.attrs["metrics"])
        assert f'<th colspan="2">{scheme}</th>' in text  # over its agents' columns
        for agent in ("agent1", "agent2"):
            assert f"<td>{m['agents'][agent]['tracking_rmse']:.4g}</td>" in text
        assert f"<td>{m['formation_error_max']:.4g}</td>" in text


@pytest.fixture(scope="module")
def broken(sim2: dict[str, Path], tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """A copy of a Sim 2 replay whose model file is gone, and a non-gpdmp HDF5 file."""
    d = tmp_path_factory.mktemp("broken")
    orphan = d / "orphan.h5"
    orphan.write_bytes(sim2["constant"].read_bytes())
    with h5py.File(orphan, "r+") as f:
        f.attrs["model_file"] = str(d / "gone.h5")
    foreign = d / "foreign.h5"
    with h5py.File(foreign, "w") as f:
        f["x"] = [1.0]
    return {"orphan": orphan, "foreign": foreign}


@pytest.mark.slow
def test_a_replay_whose_model_is_gone_plots_without_demonstrations(
    broken: dict[str, Path], tmp_path: Path
) -> None:
    for command, extra in (
        ("reproduction", ["--no-demos"]),
        ("formation", []),
        ("cooperation", []),
    ):
        out = tmp_path / f"{command}.png"
        res = run("plot", command, broken["orphan"], *extra, "-o", out)
        assert res.exit_code == 0, res.output
        assert out.read_bytes().startswith(MAGIC["png"])


ERRORS = [
    (("reproduction", "sim2:model"), "is a gpdmp-model file, expected a gpdmp-replay file"),
    (("forcing", "sim2:dynamic"), "is a gpdmp-replay file, expected a gpdmp-model file"),
    (("cooperation", "x:missing.h5"), "missing.h5 does not exist"),
    (("formation", "broken:foreign"), "not one gpdmp wrote"),
    (("paths", "sim2:dynamic"), "the positions are 1-D"),
    (
        ("paths", "sim3:dynamic", "--plane", "3d"),
        "--plane 3d needs 3-D positions, the replay has 2-D",
    ),
    (("paths", "sim3:dynamic", "--plane", "xz"), "needs a z coordinate"),
    (("paths", "sim3:dynamic", "--plane", "diagonal"), "--plane must be one of"),
    (("paths", "sim3:dynamic", "--instants", "99"), "--instants must be between 0 and 50"),
    (("reproduction", "broken:orphan"), "which does not exist (moved?); pass --model"),
    (("reproduction", "sim2:dynamic", "--model", "sim3:model"), "pass the model the replay was"),
    (("reproduction", "sim2:constant", "sim3:dynamic"), "are replays of different teams"),
    (("reproduction", "sim2:constant", "--label", "a", "--label", "b"), "--label given 2 time"),
    (("formation", "sim2:dynamic", "--yscale", "cubic"), "--yscale must be linear, log or auto"),
    (("forcing", "sim2:model", "--agent", "nobody"), "--agent 'nobody'"),
    (("forcing", "sim2:model", "--dpi", "0"), "--dpi must be between"),
    (("kappa", "--kappa-max", "-1"), "--kappa-max must be a number > 0"),
    (("orientation", "sim2:dynamic"), "has no orientation (its agents learnt positions only)"),
    (("pose", "sim3:dynamic"), "has no pose links"),
    (("report", "x:nowhere.toml"), "nowhere.toml does not exist"),
    (("report", "x:" + str(REPO / "configs" / "sim2.toml"), "--dt", "-1"), "--dt must be a number"),
]


@pytest.mark.parametrize(("args", "match"), ERRORS, ids=[" ".join(a[:2]) for a, _ in ERRORS])
def test_user_errors_are_one_line_and_write_nothing(
    args: tuple[str, ...],
    match: str,
    sim2: dict[str, Path],
    sim3: dict[str, Path],
    broken: dict[str, Path],
    tmp_path: Path,
) -> None:
    files = {"sim2": sim2, "sim3": sim3, "broken": broken}

    def resolve(a: str) -> str | Path:
        if ":" not in a or a.startswith("-"):
            return a
        kind, _, rest = a.partition(":")
        if kind == "x":  # a path: absolute, or a name in tmp_path
            return Path(rest) if Path(rest).is_absolute() else tmp_path / rest
        return files[kind][rest]

    out = tmp_path / ("out.pdf" if args[0] == "report" else "out.png")
    res = run("plot", *[resolve(a) for a in args], "-o", out)
    assert_clean_error(res, match)
    assert not out.exists()
    assert not any(p.name.startswith(".out") for p in tmp_path.iterdir())  # no temp file either


@pytest.mark.parametrize(
    ("output", "match"),
    [
        ("fig.jpg", "unknown format '.jpg'; give a file name ending in .png, .pdf or .svg"),
        ("fig", "no suffix"),
        ("nofolder/fig.png", "folder nofolder does not exist"),
    ],
)
def test_bad_output_names(output: str, match: str, sim2: dict[str, Path], tmp_path: Path,
                          monkeypatch: pytest.MonkeyPatch) -> None:  # fmt: skip
    monkeypatch.chdir(tmp_path)
    assert_clean_error(run("plot", "cooperation", sim2["dynamic"], "-o", output), match)
    assert list(tmp_path.iterdir()) == []


def test_report_refuses_a_figure_suffix_before_any_work(tmp_path: Path) -> None:
    out = tmp_path / "report.png"
    res = run("plot", "report", REPO / "configs" / "sim2.toml", "-o", out)
    assert_clean_error(res, "give a file name ending in .pdf or .html")
    assert list(tmp_path.iterdir()) == []  # not even the cache folder


# ------------------------------------------------------------------ orientation (issue 20)


def _lines(fig: Any) -> dict[str, Any]:
    return {ln.get_gid(): ln for ax in fig.axes for ln in ax.get_lines() if ln.get_gid()}


def test_the_orientation_figure_shows_the_rotation_coordinates_about_the_goal(
    pair: dict[str, Path],
) -> None:
    """Each agent's lines are e = log(R Gᵀ) [deg] of the replay's orientations about its goal
    G (checked with scipy's rotation vectors) and its angle to the goal ‖e‖; the
    demonstrations are drawn beside them, in fewer dots than samples."""
    run = read_replay(pair["replay"])
    team = read_model(pair["model"])
    fig = orientation_figure([run], ["dynamic"], {a.name: a.demos for a in team.agents})
    lines = _lines(fig)
    for a in run.agents:
        assert a.quat is not None and a.goal_quat is not None
        R = Rotation.from_quat(np.column_stack([a.quat[:, 1:], a.quat[:, 0]]))
        G = Rotation.from_quat([*a.goal_quat[1:], a.goal_quat[0]])
        e = np.degrees((R * G.inv()).as_rotvec())
        for c in range(3):
            # the same rotation vectors by two routes (gpdmp's log map, scipy's): 1e-9 deg
            assert_allclose(lines[f"run:0:{a.name}:e{c}"].get_ydata(), e[:, c], atol=1e-9)
        assert_allclose(lines[f"angle:0:{a.name}"].get_ydata(), np.linalg.norm(e, axis=1),
                        atol=1e-9)  # fmt: skip
        assert np.max(np.linalg.norm(e, axis=1)) > 35.0  # the 40 deg turn is in the figure
        demo = lines[f"demo:{a.name}:0:e2"].get_xdata()
        assert 0 < demo.size < team.agents[0].demos[0].t.size  # thinned to dots
    assert [ax.get_ylabel() for ax in fig.axes[:2]] == ["e [deg]", "‖e‖ [deg]"]


def test_the_pose_figure_is_the_replays_own_relative_pose_error(pair: dict[str, Path]) -> None:
    """The relative position error drawn for the pose link is the replay's formation error of
    that link (the error it was replayed with, in its own kind), and the rotation error's
    peak the one in its metrics."""
    run = read_replay(pair["replay"])
    team = read_model(pair["model"])
    errors = pose_link_errors(run, team.cooperation, "units")
    lines = _lines(pose_figure([run], ["dynamic"], [errors]))
    # two computations of one quantity (the replay's, the figure's); the file keeps the
    # formation error in float32: 1e-6 relative
    assert_allclose(lines["pose:0:0:position"].get_ydata(), run.formation_error[:, 0],
                    rtol=1e-6, atol=1e-12)  # fmt: skip
    peak = run.metrics["links"][0]["relative_rotation_error_max_deg"]
    assert_allclose(np.max(lines["pose:0:0:rotation"].get_ydata()), peak, rtol=1e-9)


def test_the_replay_scene_of_the_pose_pair_draws_its_orientation(pair: dict[str, Path]) -> None:
    """The replay's .rrd has the tool frames, the box and the orientation signals, and no tilt
    plot: the object of a pose link turns as taught (gpdmp_cli.viz.rerun.replay_scene)."""
    entities: dict[str, set[str]] = {}
    for chunk in RrdReader(pair["rrd"]).stream().to_chunks():
        names = set(chunk.to_record_batch().schema.names)
        entities.setdefault(chunk.entity_path, set()).update(names)
    assert "Arrows3D:vectors" in entities["/a/tool_frame"] | entities["/b/tool_frame"]
    assert "Boxes3D:quaternions" in entities["/object/a-b"]
    for key in ("relative_position_error", "relative_rotation_error"):
        assert f"/signals/{key}/a-b" in entities
    assert {"/signals/orientation_error/a", "/signals/orientation_error/b"} <= set(entities)
    assert not [e for e in entities if e.startswith("/signals/tilt")]


def test_the_report_of_a_pose_pair_has_the_orientation_and_pose_pages(
    pair: dict[str, Path], tmp_path: Path
) -> None:
    html = tmp_path / "pair.html"
    res = run("plot", "report", pair["config"], "-o", html)
    assert res.exit_code == 0, res.output
    text = html.read_text(encoding="utf-8")
    headings = re.findall(r"<h2>(.*?)</h2>", text)
    assert "Orientation" in headings and "Relative pose of the carried object" in headings
    assert "Tilt of the carried object" not in headings  # a pose link's turn is no tilt
    # a row per metric, its unit in a cell of its own
    assert '<td class="name">orientation RMSE</td><td class="name">deg</td>' in text
    assert '<td class="name">relative rotation max (pose links)</td><td class="name">deg' in text
