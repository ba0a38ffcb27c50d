"""Regenerate the figures of docs/user-guide.md ('Figures') from the bundled scenarios.

    python docs/make_figures.py [--out docs]

- ``sim2_reproduction.png``: Sim 2 (two 1-D agents, data split between them) replayed with
  constant and dynamic cooperation, with the demonstrations; below, kappa_i(t) and
  sigma_hat_i(t) of the dynamic replay (cf. Fig. 4 of Fanger et al., IROS 2016).
- ``exp2_paths.png``: Exp 2 (two KUKA LWR 4+ arms, an arc in the zy-plane) replayed with
  dynamic cooperation twice from one model, side by side: the paper's model (distance
  formation, no velocity hand-over) and gpdmp's defaults (displacement formation, hand-over,
  certainty floor): tool paths, demonstrations and the held object at five instants (cf. Fig. 9).

Each scenario is recorded, trained and replayed at the config's 1 kHz step in a temporary
folder (about 20 s in all on a 2-core machine). The same inputs give the same PNG bytes.
"""

# ruff: noqa: E402  (BLAS is set to one thread before numpy is imported)
from __future__ import annotations

import os

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse
import contextlib
import io
import tempfile
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from gpdmp_cli.config import load_config
from gpdmp_cli.core.team.model import TeamModel
from gpdmp_cli.io.model import read_model
from gpdmp_cli.io.replay_file import ReplayData, read_replay
from gpdmp_cli.pipeline.record import record_files
from gpdmp_cli.pipeline.replay import CooperationFlags, ReplayOptions, replay_files
from gpdmp_cli.pipeline.train import train_files
from gpdmp_cli.viz import figures
from gpdmp_cli.viz.plotdata import plane_axes

REPO = Path(__file__).resolve().parents[1]
DPI = 110.0


def _quiet(_line: str) -> None:
    pass


PAPER = CooperationFlags("distance", handover_rate=0.0, certainty_floor=0.0)


def replays(
    name: str, runs: dict[str, tuple[str, CooperationFlags]], folder: Path
) -> tuple[TeamModel, list[ReplayData]]:
    """Record, train and replay ``configs/<name>.toml``, one replay per entry of ``runs``
    {label: (scheme, replay-time settings)}; the team and the replays."""
    cfg = load_config(REPO / "configs" / f"{name}.toml")
    d = folder / name
    d.mkdir()
    with contextlib.redirect_stderr(io.StringIO()):
        record_files(cfg, d / "demos.h5", echo=_quiet)
        train_files(d / "demos.h5", cfg, d / "model.h5", echo=_quiet)
        for k, (scheme, flags) in enumerate(runs.values()):
            opts = ReplayOptions(
                cooperation=scheme, output=d / f"run{k}.h5", rerun="none", flags=flags
            )
            replay_files(d / "model.h5", opts)
    return read_model(d / "model.h5"), [read_replay(d / f"run{k}.h5") for k in range(len(runs))]


@figures.styled
def sim2_figure(folder: Path) -> Figure:
    team, runs = replays(
        "sim2", {s: (s, CooperationFlags()) for s in ("constant", "dynamic")}, folder
    )
    demos = {a.name: a.demos for a in team.agents}
    fig = Figure(figsize=(9.0, 6.6), layout="constrained")
    subs = fig.subfigures(2, 1, height_ratios=[1.2, 1.0], squeeze=False)
    top, bottom = subs[0, 0], subs[1, 0]
    figures.reproduction_figure(
        runs, [r"constant $\kappa_i = 5$", r"dynamic $\kappa_i$ (eq. 16)"], demos, "units", fig=top,
        title="Sim 2: two agents, each taught part of the movement",
    )  # fmt: skip
    figures.cooperation_figure(
        runs[1], "dynamic", fig=bottom, rows=("kappa", "sigma"),
        title="dynamic cooperation: the agent that knows less follows",
    )  # fmt: skip
    return fig


def exp2_figure(folder: Path) -> Figure:
    labels = ("the paper's model (distance, no hand-over)", "gpdmp (displacement, hand-over)")
    team, runs = replays(
        "exp2", {labels[0]: ("dynamic", PAPER), labels[1]: ("dynamic", CooperationFlags())}, folder
    )
    demos = {a.name: a.demos for a in team.agents}
    motion = np.max([np.ptp(a.position, axis=0) for r in runs for a in r.agents], axis=0)
    t_end = max(a.duration for a in team.agents)
    return figures.comparison_figure(
        runs, labels, demos, "m", plane_axes(None, motion), t_end=t_end,
        title="Exp 2: two KUKA arms carrying a 0.4 m object, dynamic cooperation",
    )  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=REPO / "docs")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        for name, build in (("sim2_reproduction", sim2_figure), ("exp2_paths", exp2_figure)):
            path = args.out / f"{name}.png"
            path.write_bytes(figures.figure_bytes(build(Path(tmp)), "png", DPI))
            print(f"wrote {path} ({path.stat().st_size / 1e3:.0f} kB)")


if __name__ == "__main__":
    main()
