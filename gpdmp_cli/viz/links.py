"""Figures of the team's links over time: the formation error (Fig. 8 of [Fanger2016]) and the
tilt of a carried object, one panel per link and one line per replay.

Each builder takes ``fig``: None for a new figure, or a ``SubFigure`` to draw into; the lines
carry the gid ``formation:<replay>:<link>``. Times in [s], errors in ``unit``, tilt in [deg].
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any, cast

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from gpdmp_cli.errors import ConfigError
from gpdmp_cli.viz import style
from gpdmp_cli.viz.plotdata import error_unit, thin_indices

if TYPE_CHECKING:  # the figures read these plain-array containers; no file access here
    from gpdmp_cli.io.replay_file import ReplayData

RUN_COLORS = ("0.15", "C3", "C2", "C4", "C5", "C6")


@style.styled
def formation_figure(
    runs: Sequence[ReplayData],
    labels: Sequence[str],
    unit: str,
    yscale: str = "auto",
    fig: style.Canvas | None = None,
    title: str = "Formation error",
) -> Figure:
    """Fig. 8: each link's formation error in its own kind (|‖x_i - x_j‖ - d_ij| for a
    distance link, ‖(x_j - x_i) - offset‖ for a displacement link) over time, one panel per
    link, one line per replay, in mm for positions in metres (``plotdata.error_unit``).
    yscale: "linear", "log", or "auto" (log when the replays' largest errors differ by more
    than a factor 100)."""
    L = runs[0].links.shape[0]
    if L == 0:
        raise ConfigError(f"{runs[0].path} has no links ([[link]]): there is no formation error")
    unit, scale = error_unit(unit)

    def label(_run: ReplayData, li: int) -> str:
        kinds = {r.formation[li] if r.formation else "distance" for r in runs}
        if kinds == {"distance"}:
            return rf"$|\,\|x_i - x_j\| - d_{{ij}}|$ [{unit}]"
        if kinds == {"displacement"}:
            return rf"$\|(x_j - x_i) - r_{{ij}}\|$ [{unit}]"
        return f"error in each replay's kind [{unit}]"

    return _link_series_figure(
        runs, labels, [scale * r.formation_error for r in runs], label, yscale, fig, title,
        lambda d: f"d = {scale * d:.4g} {unit}",
    )  # fmt: skip


@style.styled
def tilt_figure(
    runs: Sequence[ReplayData],
    labels: Sequence[str],
    fig: style.Canvas | None = None,
    title: str = "Tilt of the carried object",
) -> Figure:
    """The angle between x_j - x_i and the link's offset (the orientation the object was
    taught with) over time [deg], one panel per link, one line per replay with a tilt."""
    use = [k for k, r in enumerate(runs) if r.tilt is not None]
    if not use or runs[0].links.shape[0] == 0:
        raise ConfigError(f"{runs[0].path} has no tilt (no links with an offset, or 1-D)")
    sel = [runs[k] for k in use]
    tilts = [cast(np.ndarray, r.tilt) for r in sel]
    return _link_series_figure(
        sel, [labels[k] for k in use], tilts, lambda _r, _li: "tilt [deg]", "linear", fig,
        title, lambda _d: "angle to the offset",
    )  # fmt: skip


def run_line(k: int, n: int) -> dict[str, Any]:
    """Colour and width of the line of replay k of n: earlier replays wider, so that equal
    curves stay visible."""
    return {"color": RUN_COLORS[k % len(RUN_COLORS)], "lw": 1.2 + 0.8 * (n - 1 - k)}


def run_line_handles(labels: Sequence[str], styles: Sequence[str]) -> list[Any]:
    """One legend entry per replay, in its line style and its ``run_line`` colour and width
    (labels, styles: one per replay, in order)."""
    return [
        Line2D([], [], ls=ls, label=f"replay: {lab}", **run_line(k, len(styles)))
        for k, (lab, ls) in enumerate(zip(labels, styles, strict=True))
    ]


def set_yscale(ax: Any, yscale: str, values: Sequence[np.ndarray]) -> None:
    """``yscale`` ("linear" or "log") on ``ax`` showing the series ``values``; on a log scale
    zeros (the start) are not drawn, and six decades below the peak are kept."""
    ax.set_yscale(yscale)
    if yscale == "log":
        peak = max(float(np.nanmax(v, initial=0.0)) for v in values)
        if peak > 0:
            ax.set_ylim(bottom=max(ax.get_ylim()[0], peak * 1e-6))


def resolve_yscale(yscale: str, values: Sequence[np.ndarray]) -> str:
    """ "linear" or "log"; "auto" is log when the replays' peaks differ by more than 100x."""
    if yscale not in ("linear", "log", "auto"):
        raise ConfigError(f"--yscale must be linear, log or auto, got {yscale!r}")
    if yscale != "auto":
        return yscale
    peaks = [float(np.nanmax(v, initial=0.0)) for v in values]
    pos = [p for p in peaks if p > 0]
    return "log" if pos and max(pos) > 100 * min(pos) else "linear"


def _link_series_figure(
    runs: Sequence[ReplayData],
    labels: Sequence[str],
    values: Sequence[np.ndarray],
    ylabel: Callable[[ReplayData, int], str],
    yscale: str,
    fig: style.Canvas | None,
    title: str,
    about: Callable[[float], str],
) -> Figure:
    """One panel per link of a (T, L) series per replay (``values``), one line per replay.
    ylabel(run, link) and about(d_ij): the panel's y label and the note in its title."""
    yscale = resolve_yscale(yscale, values)
    L = runs[0].links.shape[0]
    styles = style.run_styles([r.cooperation for r in runs])
    names = runs[0].names
    canvas, root = style.open_canvas(fig, (9.0, 2.2 * L + 1.2))
    axs = canvas.subplots(L, 1, sharex=True, squeeze=False)[:, 0]
    for li, ax in enumerate(axs):
        a, b = runs[0].links[li]
        for k, (run, v) in enumerate(zip(runs, values, strict=True)):
            y = v[:, li]
            idx = thin_indices(np.nan_to_num(y))
            ax.plot(
                run.t[idx], y[idx], ls=styles[k], gid=f"formation:{k}:{li}",
                **run_line(k, len(runs)),
            )  # fmt: skip
        set_yscale(ax, yscale, [v[:, li] for v in values])
        d = runs[0].distance[li]
        ax.set_title(f"link {names[a]} – {names[b]} ({about(d)})", loc="left")
        ax.set_ylabel(ylabel(runs[0], li))
    axs[-1].set_xlabel("time [s]")
    style.add_legend(canvas, run_line_handles(labels, styles))
    canvas.suptitle(title)
    return root
