"""Tests of gpdmp_cli.viz.figures / plotdata / report: every figure is built from the bundled
scenarios (Sim 2: two 1-D agents; Sim 3: three 2-D agents; Exp 1: two KUKA arms, replayed at
dt = 0.01 s), the plotted data are read back from the matplotlib artists and compared with the
files, each rendered image is checked for content, and the bytes are checked for determinism."""

from __future__ import annotations

import io
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from matplotlib.image import imread
from numpy.testing import assert_allclose, assert_array_equal

from gpdmp_cli.core.gp.lwr import fit_lwr
from gpdmp_cli.core.team.model import TeamModel
from gpdmp_cli.errors import ConfigError
from gpdmp_cli.io.model import read_model
from gpdmp_cli.io.replay_file import ReplayData, read_replay
from gpdmp_cli.viz import figures
from gpdmp_cli.viz.metrics_table import metrics_table
from gpdmp_cli.viz.plotdata import (
    ForcingCurves,
    forcing_curves,
    kappa_grid,
    plane_axes,
    run_labels,
    thin_indices,
)
from gpdmp_cli.viz.report import Page, build_report, framed, html_text, pdf_bytes
from gpdmp_cli.viz.spatial import LABEL_HEIGHT, LABEL_WIDTH, label_lifts

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def sim2(
    tmp_path_factory: pytest.TempPathFactory, plot_scenario: Callable[..., dict[str, Path]]
) -> dict[str, Any]:
    files = plot_scenario(tmp_path_factory.getbasetemp(), "sim2", ("constant", "dynamic"))
    runs = [read_replay(files["constant"]), read_replay(files["dynamic"])]
    return {"files": files, "team": read_model(files["model"]), "runs": runs}


@pytest.fixture(scope="module")
def sim3(
    tmp_path_factory: pytest.TempPathFactory, plot_scenario: Callable[..., dict[str, Path]]
) -> dict[str, Any]:
    files = plot_scenario(tmp_path_factory.getbasetemp(), "sim3", ("constant", "dynamic"))
    runs = [read_replay(files["constant"]), read_replay(files["dynamic"])]
    return {"files": files, "team": read_model(files["model"]), "runs": runs}


@pytest.fixture(scope="module")
def exp1(
    tmp_path_factory: pytest.TempPathFactory, plot_scenario: Callable[..., dict[str, Path]]
) -> dict[str, Any]:
    files = plot_scenario(tmp_path_factory.getbasetemp(), "exp1", ("dynamic",))
    return {
        "files": files,
        "team": read_model(files["model"]),
        "runs": [read_replay(files["dynamic"])],
    }


# ------------------------------------------------------------------------------------ helpers


def lines(fig: Any) -> dict[str, Any]:
    return {ln.get_gid(): ln for ax in fig.axes for ln in ax.get_lines() if ln.get_gid()}


def collections(fig: Any) -> dict[str, Any]:
    return {c.get_gid(): c for ax in fig.axes for c in ax.collections if c.get_gid()}


def assert_drawn(fig: Any) -> None:
    """The rendered PNG is not blank: varied pixels, and a share of non-background ones."""
    img = imread(io.BytesIO(figures.figure_bytes(fig, "png", 60)))[..., :3]
    assert img.std() > 0.08, img.std()
    assert np.mean(np.any(img < 0.9, axis=-1)) > 0.02


def assert_samples(line: Any, t: np.ndarray, y: np.ndarray) -> None:
    """Every vertex of ``line`` is a sample (t_k, y_k) of the file; at T <= 20000, all of them."""
    xd, yd = line.get_xdata(), line.get_ydata()
    assert xd.shape == t.shape  # no thinning at this length
    idx = np.searchsorted(t, xd)
    assert_array_equal(t[idx], xd)
    assert_array_equal(yd, y[idx])  # exact: the artist holds the file's float64 values


def demos_of(team: TeamModel) -> dict[str, Any]:
    return {a.name: a.demos for a in team.agents}


# ------------------------------------------------------------------------------- pure helpers


def test_thin_indices_keeps_every_sample_of_short_lines_and_the_peaks_of_long_ones() -> None:
    assert_array_equal(thin_indices(np.zeros(100), max_points=100), np.arange(100))
    rng = np.random.default_rng(0)
    y = rng.normal(size=(150_001, 2))
    y[77_777, 0] = 50.0  # a spike that plain striding would miss
    y[12_345, 1] = -50.0
    idx = thin_indices(y, max_points=2000)
    assert idx.size <= 2000 + 2 and np.all(np.diff(idx) > 0)
    assert idx[0] == 0 and idx[-1] == y.shape[0] - 1
    assert 77_777 in idx and 12_345 in idx


def test_plane_axes_default_and_errors() -> None:
    # per-agent motion: largest in y and z, so the default is (y, z) in index order
    assert plane_axes(None, np.array([0.05, 0.4, 0.2])) == (1, 2)
    assert plane_axes("zy", np.ones(3)) == (2, 1)
    assert plane_axes("3d", np.ones(3)) == (0, 1, 2)
    with pytest.raises(ConfigError, match="--plane 3d needs 3-D positions, the replay has 2-D"):
        plane_axes("3d", np.ones(2))
    with pytest.raises(ConfigError, match="needs a z coordinate"):
        plane_axes("xz", np.ones(2))
    with pytest.raises(ConfigError, match="positions are 1-D"):
        plane_axes(None, np.ones(1))
    with pytest.raises(ConfigError, match="--plane must be one of"):
        plane_axes("ab", np.ones(3))


def test_run_labels_tell_replays_apart() -> None:
    assert run_labels(["constant", "dynamic"], ["a", "b"]) == ["constant", "dynamic"]
    assert run_labels(["none", "none"], ["a", "b"], ["gp", "lwr"]) == ["none, GP", "none, LWR"]
    assert run_labels(["none", "none"], ["a", "b"], ["gp", "gp"]) == ["none (a)", "none (b)"]


# ------------------------------------------------------------------------------------ figures


def test_forcing_figure_shows_the_models_targets_mean_band_and_lwr(sim2: dict[str, Any]) -> None:
    team = sim2["team"]
    curves = [forcing_curves(a, lwr=True) for a in team.agents]
    fig = figures.forcing_figure(curves)
    ln, co = lines(fig), collections(fig)
    for a, c in zip(team.agents, curves, strict=True):
        mean, std = a.table.evaluate(c.log_phase)
        lwr = fit_lwr(a.X, a.Y).evaluate(c.log_phase)[0]
        for col, to_x in ((0, lambda u: u), (1, np.exp)):
            key = f"{a.name}:0:{col}"
            assert_allclose(co[f"targets:{key}"].get_offsets(), np.c_[to_x(a.X), a.Y[:, 0]])
            assert_allclose(ln[f"mean:{key}"].get_xydata(), np.c_[to_x(c.log_phase), mean[:, 0]])
            assert_allclose(ln[f"lwr:{key}"].get_ydata(), lwr[:, 0])
            # the band is mean +- 2 std: its polygon spans exactly that range
            verts = co[f"band:{key}"].get_paths()[0].vertices
            assert_allclose(verts[:, 1].max(), np.max(mean[:, 0] + 2 * std[:, 0]))
            assert_allclose(verts[:, 1].min(), np.min(mean[:, 0] - 2 * std[:, 0]))
    # the grid reaches below the data, where f returns to the zero-mean prior (Proposition 1)
    c, a = curves[0], team.agents[0]
    assert abs(c.mean[0, 0]) < 0.05 * abs(c.mean[:, 0]).max()
    assert c.std is not None and c.std[0, 0] > 0.9 * a.signal_std[0]
    assert fig.axes[-2].get_xlabel().startswith("log-phase")
    # the phase axis stays within (0, s0 = 1]: replays start at s0 and s only decays
    assert fig.axes[-1].get_xlabel() == "phase $s$"
    lo, hi = fig.axes[-1].get_xlim()
    assert 0 < lo and hi == pytest.approx(1.0, abs=1e-12)
    assert_drawn(fig)


def test_a_dimension_that_does_not_move_says_so_on_a_sensible_range() -> None:
    """Exp 2's x: forcing targets of ~1e-9 (noise, not fitted): autoscaled, the panel showed
    them as a movement; now it says "does not move" on the moving dim's scale."""
    X = np.linspace(-6.0, 0.0, 50)
    rng = np.random.default_rng(0)
    Y = np.c_[1e-9 * rng.standard_normal(50), 2e-3 * np.sin(X)]
    mean = np.c_[np.zeros(50), 2e-3 * np.sin(X)]
    c = ForcingCurves("left", "gp", X, mean, None, None, X, Y, still=(2.9e-7, None))
    fig = figures.forcing_figure([c], unit="m")
    texts = {t.get_gid(): t.get_text() for ax in fig.axes for t in ax.texts}
    assert texts["still:left:0"] == "does not move (range 2.9e-07 m): not fitted, f = 0"
    assert "still:left:1" not in texts
    lo, hi = fig.axes[0].get_ylim()  # row 0, log-phase column
    assert hi - lo > 1e-3  # the other dim's scale (2e-3), not the 1e-9 noise
    assert_drawn(fig)


def test_reproduction_figure_shows_each_replay_and_the_demonstrations(
    sim2: dict[str, Any],
) -> None:
    team, runs = sim2["team"], sim2["runs"]
    fig = figures.reproduction_figure(runs, ["constant", "dynamic"], demos_of(team), "units")
    ln, co = lines(fig), collections(fig)
    for k, run in enumerate(runs):
        for a in run.agents:
            assert_samples(ln[f"run:{k}:{a.name}:0"], run.t, a.x[:, 0])
    assert runs[0].agents[0].x[-1, 0] != runs[1].agents[0].x[-1, 0]  # two different lines
    for a in team.agents:
        d = a.demos[0]
        assert_allclose(co[f"train:{a.name}:0:0"].get_offsets(), np.c_[d.t, d.x[:, 0]][d.mask])
        assert_allclose(co[f"filtered:{a.name}:0:0"].get_offsets(), np.c_[d.t, d.x[:, 0]][~d.mask])
        assert 0 < d.mask.sum() < d.mask.size  # Sim 2 has both kinds of samples
    assert fig.axes[0].get_ylabel() == "x [units]" and fig.axes[0].get_xlabel() == "time [s]"
    legend = [t.get_text() for t in fig.legends[0].get_texts()]
    assert {"replay: constant", "replay: dynamic", "agent1", "training sample"} <= set(legend)
    assert_drawn(fig)


@pytest.mark.slow
def test_reproduction_of_a_robot_replay_plots_the_tool_positions(exp1: dict[str, Any]) -> None:
    team, runs = exp1["team"], exp1["runs"]
    fig = figures.reproduction_figure(runs, ["dynamic"], demos_of(team), "m")
    ln = lines(fig)
    for a in runs[0].agents:
        assert a.p_tool is not None and np.any(a.p_tool != a.x)  # FK of the IK, not x itself
        for d in range(3):
            assert_samples(ln[f"run:0:{a.name}:{d}"], runs[0].t, a.p_tool[:, d])
    assert [ax.get_ylabel() for ax in fig.axes] == ["x [m]", "y [m]", "z [m]"]
    assert_drawn(fig)


def test_cooperation_figure_shows_kappa_sigma_eta_and_the_leader(sim2: dict[str, Any]) -> None:
    run = sim2["runs"][1]
    fig = figures.cooperation_figure(run, "dynamic")
    ln = lines(fig)
    for a in run.agents:
        for key in ("kappa", "sigma", "eta"):
            assert_samples(ln[f"{key}:{a.name}"], run.t, getattr(a, key))
    # the leader's step line, held constant after each vertex, is the file's leader
    step = ln["leader"]
    vx, vy = step.get_xdata(), step.get_ydata()
    held = vy[np.searchsorted(vx, run.t, side="right") - 1]
    assert_array_equal(held, run.leader)
    assert set(np.unique(run.leader)) == {0, 1}  # Sim 2: the roles switch
    assert fig.axes[1].get_ylabel() == r"$\hat\sigma_i \in [0, 1]$"
    # equal gains (Sim 2's eta is the same for both) stay apart: a style and width per agent
    one, two = ln["eta:agent1"], ln["eta:agent2"]
    assert_allclose(one.get_ydata(), two.get_ydata())
    assert one.get_linestyle() != two.get_linestyle()
    assert one.get_linewidth() > two.get_linewidth()
    assert_drawn(fig)


def test_paths_figure_2d_shows_paths_and_formations(sim3: dict[str, Any]) -> None:
    team, runs = sim3["team"], sim3["runs"]
    motion = np.max([np.ptp(a.position, axis=0) for r in runs for a in r.agents], axis=0)
    dims = plane_axes(None, motion)
    assert dims == (0, 1)
    fig = figures.paths_figure(runs, ["c", "d"], demos_of(team), "units", dims, n_instants=4)
    ln, co = lines(fig), collections(fig)
    for k, run in enumerate(runs):
        for a in run.agents:
            assert_allclose(ln[f"run:{k}:{a.name}"].get_xydata(), a.x[:, :2])
        # formation at t = 0, 50, 100, 150 s: the link segments join the agents' positions
        for m, tm in enumerate(np.linspace(0.0, run.t[-1], 4)):
            s = min(int(np.searchsorted(run.t, tm)), run.t.size - 1)
            for li, (i, j) in enumerate(run.links):
                seg = ln[f"formation:{k}:{m}:{li}"].get_xydata()
                assert_allclose(seg, np.stack([run.agents[i].x[s], run.agents[j].x[s]]))
    d = team.agents[2].demos[0]
    assert_allclose(co["train:agent3:0"].get_offsets(), d.x[d.mask])
    assert fig.axes[0].get_xlabel() == "x [units]"
    assert_drawn(fig)


@pytest.mark.slow
def test_paths_figure_3d_of_a_robot_replay(exp1: dict[str, Any]) -> None:
    team, runs = exp1["team"], exp1["runs"]
    fig = figures.paths_figure(runs, ["dynamic"], demos_of(team), "m", (0, 1, 2))
    for a in runs[0].agents:
        xs, ys, zs = lines(fig)[f"run:0:{a.name}"].get_data_3d()
        assert_allclose(np.c_[xs, ys, zs], a.p_tool)
    assert fig.axes[0].get_zlabel() == "z [m]"
    assert_drawn(fig)


def test_formation_figure_shows_each_link(sim3: dict[str, Any]) -> None:
    runs = sim3["runs"]
    fig = figures.formation_figure(runs, ["constant", "dynamic"], "units", yscale="linear")
    ln = lines(fig)
    assert runs[0].links.shape[0] == 3 and len(fig.axes) == 3
    for k, run in enumerate(runs):
        for li in range(3):
            assert_samples(ln[f"formation:{k}:{li}"], run.t, run.formation_error[:, li])
    assert fig.axes[0].get_title(loc="left").startswith("link agent1 – agent2")
    assert_drawn(fig)


def test_formation_figure_errors(sim2: dict[str, Any]) -> None:
    run = sim2["runs"][0]
    with pytest.raises(ConfigError, match="--yscale must be"):
        figures.formation_figure([run], ["a"], "units", yscale="cubic")
    lonely = ReplayData(**{**vars(run), "links": np.zeros((0, 2), int),
                           "distance": np.zeros(0),
                           "formation_error": np.zeros((run.t.size, 0))})  # fmt: skip
    with pytest.raises(ConfigError, match="has no links"):
        figures.formation_figure([lonely], ["a"], "units")


def test_kappa_figure_is_eq_16() -> None:
    sigma, K = kappa_grid(1.0, n=51)
    fig = figures.kappa_figure(sigma, K, 1.0)
    img = fig.axes[0].get_images()[0].get_array()
    si, sj = np.meshgrid(sigma, sigma)  # rows: sigma_j, columns: sigma_i
    with np.errstate(invalid="ignore"):
        expected = np.where(si + sj > 0, si / (si + sj), 0.5)  # eq. (16); equal shares at 0, 0
    assert_allclose(img, expected, atol=1e-12)  # the same formula, rounding only
    assert fig.axes[0].collections  # the contour lines
    with pytest.raises(ConfigError, match="--kappa-max must be a number > 0"):
        kappa_grid(0.0)
    assert_drawn(fig)


@pytest.mark.slow
def test_figure_bytes_are_deterministic(sim2: dict[str, Any]) -> None:
    def build() -> Any:
        return figures.reproduction_figure(sim2["runs"], ["c", "d"], demos_of(sim2["team"]), "u")

    for fmt in ("png", "pdf", "svg"):
        a, b = figures.figure_bytes(build(), fmt), figures.figure_bytes(build(), fmt)
        assert a == b, fmt
    pdf, png = figures.figure_bytes(build(), "pdf"), figures.figure_bytes(build(), "png")
    assert b"CreationDate" not in pdf and b"Software" not in png
    with pytest.raises(ConfigError, match="unknown figure format"):
        figures.figure_bytes(build(), "jpg")


def test_the_metrics_table_has_a_row_per_metric_and_a_column_per_agent(
    sim2: dict[str, Any],
) -> None:
    runs = sim2["runs"]
    table = metrics_table(["constant", "dynamic"], [r.metrics for r in runs], "units")
    assert table.columns == [("constant", "agent1"), ("constant", "agent2"),
                             ("dynamic", "agent1"), ("dynamic", "agent2")]  # fmt: skip
    rows = {r.name: r for r in table.agent_rows}
    assert list(rows) == ["tracking RMSE", "RMSE all (whole replay)", "goal error"]
    # a Cartesian team: every length in the recordings' unit, never metres
    assert {r.unit for r in table.agent_rows + table.team_rows} == {"units"}
    assert rows["tracking RMSE"].values[2] == (
        f"{runs[1].metrics['agents']['agent1']['tracking_rmse']:.4g}"
    )
    team = {r.name: r.values for r in table.team_rows}
    assert team["formation error max"] == tuple(
        f"{r.metrics['formation_error_max']:.4g}" for r in runs
    )


def test_instant_labels_that_would_overlap_are_lifted_clear() -> None:
    where = np.array([[0.1, 0.2], [0.12, 0.21], [0.6, 0.2], [0.11, 0.2]])
    lifts = label_lifts(where)
    assert lifts[0] == 0.0 and lifts[2] == 0.0  # alone
    bottoms = where[:, 1] + lifts
    for i in range(4):
        for j in range(i):
            apart = abs(where[i, 0] - where[j, 0]) >= LABEL_WIDTH
            assert apart or abs(bottoms[i] - bottoms[j]) >= LABEL_HEIGHT - 1e-12, (i, j)
    assert lifts[1] > 0 and lifts[3] > lifts[1]
    # labels at one point (a formation that has not moved yet) stack, each exactly one label
    # higher: a lift that rounds to just under LABEL_HEIGHT must not be taken for an overlap
    # (it looped forever)
    same = label_lifts(np.full((4, 2), [0.5, 0.1]))
    assert_allclose(same, LABEL_HEIGHT * np.arange(4), rtol=0, atol=1e-12)


def test_a_framed_page_has_its_title_and_caption_and_is_restored() -> None:
    fig = figures.kappa_figure(*kappa_grid(1.0)[:2], 1.0)
    size, title = tuple(fig.get_size_inches()), fig.get_suptitle()
    page = Page("The dynamic coupling gain", "A caption " * 30, fig)
    with framed(page) as f:
        assert f.get_suptitle() == title
        caption = f.get_supxlabel()
        assert caption.replace("\n", " ").split() == page.caption.split()
        assert max(len(line) for line in caption.splitlines()) < len(page.caption)  # wrapped
        png = imread(io.BytesIO(figures.figure_bytes(f, "png", 60)))
    assert tuple(fig.get_size_inches()) == size and fig.get_suptitle() == title
    plain = imread(io.BytesIO(figures.figure_bytes(fig, "png", 60)))
    assert png.shape == plain.shape and not np.array_equal(png, plain)  # the caption drawn


@pytest.mark.slow
def test_report_pages_and_formats(sim2: dict[str, Any]) -> None:
    team, runs = sim2["team"], sim2["runs"]
    report = build_report("t", ["intro"], team, runs, ["constant", "dynamic"], "units")
    # Sim 2 is 1-D (no paths page): forcing, reproduction, cooperation, formation, kappa
    assert [p.heading for p in report.pages] == [
        "Forcing term",
        "Reproduction",
        "Cooperation gains",
        "Formation error",
        "The dynamic coupling gain",
    ]
    assert any("1-D" in line for line in report.intro)
    pdf = pdf_bytes(report)
    assert pdf.startswith(b"%PDF") and len(re.findall(rb"/Type\s*/Page[^s]", pdf)) == 7
    text = html_text(report, dpi=40)
    assert text.count('src="data:image/png;base64,') == 5 and "<table" in text
