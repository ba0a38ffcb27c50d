"""The report workflow (``gpdmp plot report``): record, train and replay a scenario with no,
constant and dynamic cooperation (and the paper's model when the config goes beyond it), then
every figure and the metrics table in one PDF or HTML file. Demos, model and replays are
cached beside the output (``<output>_cache``) so that a second run only draws."""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from gpdmp_cli.config import Config, load_config
from gpdmp_cli.core.team.model import TeamModel
from gpdmp_cli.errors import ConfigError
from gpdmp_cli.io.atomic import Output, OutputRun, write_bytes_atomic
from gpdmp_cli.io.model import read_model
from gpdmp_cli.pipeline.bundled import scenario_key
from gpdmp_cli.pipeline.plots import REPORT_SUFFIXES, output_format, position_unit, read_runs
from gpdmp_cli.pipeline.record import record_files
from gpdmp_cli.pipeline.replay import CooperationFlags, ReplayOptions, replay_files
from gpdmp_cli.pipeline.train import agent_summary, train_files

REPORT_SCHEMES = ("none", "constant", "dynamic")


def _quiet(_line: str) -> None:
    """An echo that drops the summaries of record/train/replay inside the report."""


def report_files(
    config: Path,
    output: Path,
    *,
    dt: float | None = None,
    cache: Path | None = None,
    fresh: bool = False,
    echo: Callable[[str], None] = _quiet,
    force: bool = False,
) -> dict[str, float]:
    """The whole `gpdmp plot report`; returns the time spent [s] per stage: "record+train",
    "replays", "figures" (and "write"). force: replace a read-only output."""
    from gpdmp_cli.viz.report import build_report, html_text, pdf_bytes

    fmt = output_format(output, REPORT_SUFFIXES, force, {"config": config})
    if dt is not None and not (np.isfinite(dt) and dt > 0):
        raise ConfigError(f"--dt must be a number > 0, got {dt}")
    cfg = load_config(config)
    key = scenario_key(config)
    root = cache if cache is not None else output.resolve().parent / f"{output.stem}_cache"
    if root.exists() and not root.is_dir():
        raise ConfigError(f"--cache {root} is a file; give a folder")
    folder = root / f"{config.stem}-{key}"
    folder.mkdir(parents=True, exist_ok=True)
    echo(f"cache: {folder} (demos, model and replays; delete it or pass --fresh to recompute)")
    timings = {"record+train": 0.0, "replays": 0.0, "figures": 0.0, "write": 0.0}

    t0 = time.perf_counter()
    model = folder / "model.h5"
    if fresh or not model.is_file():
        echo(f"recording and training {config.name} ...")
        record_files(cfg, folder / "demos.h5")
        train_files(folder / "demos.h5", cfg, model)
    team = read_model(model)
    timings["record+train"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    step = dt if dt is not None else cfg.replay.dt
    paths, labels = _replays(model, team, folder, step, fresh, echo)
    runs = read_runs(paths)
    timings["replays"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    unit = position_unit(team, runs)
    intro = _intro(cfg, config, key, team, labels, unit, step, runs[0].duration)
    report = build_report(f"gpdmp report: {config.stem}", intro, team, runs, labels, unit)
    data = pdf_bytes(report) if fmt == "pdf" else html_text(report).encode("utf-8")
    timings["figures"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    with OutputRun([Output("-o", output)], {"config": config}, force):
        write_bytes_atomic(output, data)
    timings["write"] = time.perf_counter() - t0
    n = len(report.pages) + (2 if fmt == "pdf" else 0)  # + the summary and metrics pages
    echo(f"wrote {output} ({n} {'pages' if fmt == 'pdf' else 'figures'})")
    return timings


#: The paper's model as replay-time settings: distance links, no hand-over, no floor.
PAPER_MODEL = CooperationFlags("distance", handover_rate=0.0, certainty_floor=0.0)


def _replays(
    model: Path, team: TeamModel, folder: Path, step: float, fresh: bool,
    echo: Callable[[str], None],
) -> tuple[list[Path], list[str]]:  # fmt: skip
    """Replay files (cached in ``folder``) and their labels: none, constant, dynamic (when
    every agent has a variance) and, when the model goes beyond the paper, dynamic with the
    paper's model for the side-by-side comparison."""
    schemes = [s for s in REPORT_SCHEMES if s != "dynamic" or team_has_variance(team)]
    runs = [(s, s, CooperationFlags(), f"replay-{s}-dt{step:g}.h5") for s in schemes]
    coop = team.cooperation
    if "dynamic" in schemes and coop.links.shape[0] and not coop.paper_mode:
        runs.append(("dynamic", "dynamic (paper's model)", PAPER_MODEL,
                     f"replay-dynamic-paper-dt{step:g}.h5"))  # fmt: skip
    paths = []
    for scheme, label, flags, name in runs:
        path = folder / name
        if fresh or not path.is_file():
            echo(f"replaying with {label} cooperation (dt = {step:g} s) ...")
            opts = ReplayOptions(cooperation=scheme, dt=step, output=path, rerun="none",
                                 flags=flags)  # fmt: skip
            replay_files(model, opts)
        paths.append(path)
    return paths, [label for _, label, _, _ in runs]


def _intro(
    cfg: Config, config: Path, key: str, team: TeamModel, labels: list[str], unit: str,
    step: float, duration: float,
) -> list[str]:  # fmt: skip
    """The report's first lines: the config's leading comment, the team and the replays."""
    comment = _whole_sentences([ln.lstrip("# ").rstrip() for ln in _leading_comment(cfg.text)])
    intro = [*comment, ""] if comment else []
    intro.append(f"config: {config.name} (scenario key {key}); position unit: {unit}")
    for a in team.agents:
        intro += agent_summary(a)[:2]
    intro.append(
        f"replays (cooperation): {', '.join(labels)}; dt = {step:g} s, duration {duration:g} s"
    )
    if "dynamic" not in labels:
        intro.append("dynamic cooperation: not replayed, an LWR model has no variance")
    c = team.cooperation
    intro.append(
        "model: " + ("the paper's (distance formation, no hand-over, no floor)" if c.paper_mode
                     else f"formation {', '.join(sorted(set(c.kinds)))}, hand-over rate "
                     f"{c.handover_rate:g}, certainty floor {c.certainty_floor:g}")
    )  # fmt: skip
    return intro


def team_has_variance(team: TeamModel) -> bool:
    """Dynamic cooperation needs every agent's predictive variance (a GP, not LWR)."""
    return all(a.table.has_variance for a in team.agents)


#: The most lines of the config's leading comment the report's introduction quotes.
INTRO_LINES = 8


def _whole_sentences(lines: list[str]) -> list[str]:
    """The first INTRO_LINES of ``lines``, ended at the last whole sentence within them (the
    first paragraph only), so that the introduction is never cut mid-sentence."""
    para = []
    for ln in lines:
        if not ln.strip():
            break
        para.append(ln)
    if len(para) <= INTRO_LINES:
        return para
    kept = para[:INTRO_LINES]
    for k in range(len(kept) - 1, -1, -1):
        end = max(kept[k].rfind(". "), kept[k].rfind(".") if kept[k].endswith(".") else -1)
        if end >= 0:
            return [*kept[:k], kept[k][: end + 1]]
    return kept


def _leading_comment(text: str) -> list[str]:
    lines = []
    for line in text.splitlines():
        if not line.startswith("#"):
            break
        lines.append(line)
    return lines
