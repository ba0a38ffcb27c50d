"""The figures of demonstrations draw the positions as recorded (``x_recorded``, before
smoothing) under the ones that trained, with a legend entry; demonstrations without them (files
written before gpdmp kept them) are drawn as before. Sim 2 (two 1-D agents, record -> train ->
replay at dt = 0.01 s) and Sim 3 (three 2-D agents): the model carries x_recorded from
demos.h5."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from numpy.testing import assert_array_equal

from gpdmp_cli.io.model import read_model
from gpdmp_cli.io.replay_file import read_replay
from gpdmp_cli.viz import figures

LEGEND = "recorded (before smoothing)"


@pytest.fixture(scope="module")
def sim2(
    tmp_path_factory: pytest.TempPathFactory, plot_scenario: Callable[..., dict[str, Path]]
) -> dict[str, Any]:
    files = plot_scenario(tmp_path_factory.getbasetemp(), "sim2", ("constant", "dynamic"))
    team = read_model(files["model"])
    return {
        "demos": {a.name: a.demos for a in team.agents},
        "runs": [read_replay(files["dynamic"])],
    }


@pytest.fixture(scope="module")
def sim3(
    tmp_path_factory: pytest.TempPathFactory, plot_scenario: Callable[..., dict[str, Path]]
) -> dict[str, Any]:
    files = plot_scenario(tmp_path_factory.getbasetemp(), "sim3", ("constant", "dynamic"))
    team = read_model(files["model"])
    return {
        "demos": {a.name: a.demos for a in team.agents},
        "runs": [read_replay(files["dynamic"])],
    }


def _lines(fig: Any) -> dict[str, Any]:
    return {ln.get_gid(): ln for ax in fig.axes for ln in ax.get_lines() if ln.get_gid()}


def _legend(fig: Any) -> list[str]:
    return [t.get_text() for t in fig.legends[0].get_texts()]


def _without_recorded(demos: dict[str, Any]) -> dict[str, Any]:
    return {n: [dataclasses.replace(d, x_recorded=None) for d in ds] for n, ds in demos.items()}


def test_reproduction_draws_the_recorded_positions_under_the_trained_ones(
    sim2: dict[str, Any],
) -> None:
    demos, runs = sim2["demos"], sim2["runs"]
    fig = figures.reproduction_figure(runs, ["dynamic"], demos, "units")
    ln = _lines(fig)
    for name, ds in demos.items():
        d = ds[0]
        assert d.x_recorded is not None  # record -> demos.h5 -> model.h5 keeps them
        rec, trained = ln[f"recorded:{name}:0:0"], ln[f"demo:{name}:0:0"]
        assert_array_equal(rec.get_xdata(), d.t)
        assert_array_equal(rec.get_ydata(), d.x_recorded[:, 0])
        assert rec.get_zorder() < trained.get_zorder() and rec.get_linewidth() < 1.0
    assert _legend(fig).count(LEGEND) == 1
    old = figures.reproduction_figure(runs, ["dynamic"], _without_recorded(demos), "units")
    assert not any(g.startswith("recorded:") for g in _lines(old)) and LEGEND not in _legend(old)


def test_paths_draw_the_recorded_positions(sim3: dict[str, Any]) -> None:
    demos, runs = sim3["demos"], sim3["runs"]
    fig = figures.paths_figure(runs, ["dynamic"], demos, "units", (0, 1), n_instants=2)
    ln = _lines(fig)
    for name, ds in demos.items():
        d = ds[0]
        xy = np.column_stack(
            [ln[f"recorded:{name}:0"].get_xdata(), ln[f"recorded:{name}:0"].get_ydata()]
        )
        assert_array_equal(xy, d.x_recorded[:, :2])
    assert LEGEND in _legend(fig)


def test_the_metrics_table_of_arms_is_in_mm_and_deg_with_a_row_per_metric() -> None:
    """A team of arms with orientation and a pose link has 17 metrics: as columns their headers
    overlapped on the page; as rows each carries its unit, lengths in mm, angles in deg."""
    from gpdmp_cli.viz.metrics_table import metrics_table
    from gpdmp_cli.viz.report import A4_LANDSCAPE, metrics_figure

    agent = {"tracking_rmse": 4.189e-4, "tracking_rmse_all": 3.846e-4, "goal_error": 2.628e-4,
             "orientation_tracking_rmse_deg": 0.00353, "orientation_goal_error_deg": 2.6e-4,
             "ik_residual_max": 3.5e-13, "joint_limit_violations": 0,
             "joint_velocity_violations": 0}  # fmt: skip
    link = {"formation": "pose", "between": ["left", "right"], "tilt_max_deg": None,
            "distance_error_max": 4.4e-6, "relative_position_error_max": 8.05e-5,
            "relative_rotation_error_max_deg": 0.0046}  # fmt: skip
    m = {"agents": {"left": agent, "right": agent}, "formation_error_max": 8.05e-5,
         "formation_error_rms": 3.5e-5, "links": [link]}  # fmt: skip
    # the paper's model replays Exp 3's pose link as a distance link: it tilts
    paper = {**m, "links": [{"formation": "distance", "between": ["left", "right"],
                             "tilt_max_deg": 42.9, "distance_error_max": 4.107e-3}]}  # fmt: skip
    labels = ["none", "constant", "dynamic", "dynamic (paper's model)"]
    table = metrics_table(labels, [m, m, m, paper], "m")
    units = {r.name: r.unit for r in table.agent_rows + table.team_rows}
    assert units == {
        "tracking RMSE": "mm", "RMSE all (whole replay)": "mm", "goal error": "mm",
        "orientation RMSE": "deg", "orientation goal error": "deg", "IK residual max": "mm",
        "joint limit hits": "1", "joint velocity hits": "1", "formation error max": "mm",
        "formation error RMS": "mm", "distance error max": "mm",
        "tilt max (not pose links)": "deg", "relative position max (pose links)": "mm",
        "relative rotation max (pose links)": "deg",
    }  # fmt: skip
    assert table.agent_rows[0].values[:2] == ("0.4189", "0.4189")
    assert len(table.columns) == 8 and all(len(r.values) == 8 for r in table.agent_rows)
    team = {r.name: r.values for r in table.team_rows}
    assert team["relative position max (pose links)"] == ("0.0805",) * 3 + ("–",)
    # a pose link's object turns as taught: no tilt; the paper's distance link tilts
    assert team["tilt max (not pose links)"] == ("–",) * 3 + ("42.9",)
    assert team["distance error max"] == ("0.0044",) * 3 + ("4.107",)
    # on the page: every table inside the page's width, at a font no smaller than 6 pt
    fig = metrics_figure(table)
    assert tuple(fig.get_size_inches()) == A4_LANDSCAPE
    for ax in fig.axes:
        box = ax.get_position()
        assert 0 < box.x0 and box.x1 < 1 and 0 < box.y0 and box.y1 < 1
        (tab,) = ax.tables
        sizes = {c.get_text().get_fontsize() for c in tab.get_celld().values()}
        assert min(sizes) >= 6.0


def test_the_reports_introduction_ends_at_a_whole_sentence() -> None:
    from gpdmp_cli.pipeline.report import INTRO_LINES, _whole_sentences

    long = [f"Line {k} says something. And goes on" for k in range(INTRO_LINES + 3)]
    got = _whole_sentences(long)
    assert len(got) == INTRO_LINES and got[-1] == f"Line {INTRO_LINES - 1} says something."
    assert _whole_sentences(["One.", "Two", "", "Next paragraph."]) == ["One.", "Two"]
