"""The look shared by every figure of :mod:`gpdmp_cli.viz.figures`: rcParams, rendering to
bytes, canvases, line styles and colours, legend handles and the demonstration markers.

No pyplot: figures are ``Figure`` objects (no display, no global state); ``figure_bytes``
renders one with the Agg/PDF/SVG backends and metadata that make the bytes depend on the data
only. A builder decorated with ``styled`` runs inside ``rc_context(STYLE)``. Agents have a
colour (C0, C1, ...), replays a line style (``run_styles``).
"""

from __future__ import annotations

import functools
import io
from collections.abc import Callable, Mapping, Sequence
from typing import Any, TypeVar, cast

import matplotlib as mpl
import numpy as np
from matplotlib.figure import Figure, SubFigure
from matplotlib.lines import Line2D

from gpdmp_cli.core.demos.demo import Demonstration
from gpdmp_cli.errors import ConfigError

STYLE: dict[Any, Any] = {
    "font.size": 9,
    "axes.titlesize": 9.5,
    "axes.labelsize": 9,
    "legend.fontsize": 8,
    "xtick.labelsize": 8,
    "ytick.labelsize": 8,
    "figure.titlesize": 11,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "grid.linewidth": 0.6,
    "lines.linewidth": 1.4,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "legend.frameon": False,
    "figure.facecolor": "white",
    "savefig.facecolor": "white",
    "svg.hashsalt": "gpdmp",  # deterministic SVG ids
    "svg.fonttype": "path",
    "path.simplify": True,
}
FORMATS = ("png", "pdf", "svg")
#: Metadata that would vary between runs (dates, version strings) removed, per format.
METADATA: dict[str, dict[str, Any]] = {
    "png": {"Software": None},
    "pdf": {"CreationDate": None, "ModDate": None, "Producer": None, "Creator": "gpdmp"},
    "svg": {"Date": None, "Creator": "gpdmp"},
}
SCHEME_STYLE = {"dynamic": "-", "constant": "--", "none": ":", "leader": "-."}
LINESTYLES = ("-", "--", ":", "-.")
#: Demonstration samples sit under the replay lines (zorder 3), light enough to read through.
TRAIN_KW: dict[str, Any] = {"s": 6, "linewidths": 0, "alpha": 0.5, "zorder": 2}
FILTERED_KW: dict[str, Any] = {
    "s": 6, "facecolors": "none", "edgecolors": "0.6", "linewidths": 0.6, "zorder": 1.5,
}  # fmt: skip
#: The positions as recorded (before smoothing): a thin dark line under the demonstration's
#: samples, so that where the smoother moved them shows as a gap between the two.
RECORDED_KW: dict[str, Any] = {"color": "0.15", "lw": 0.5, "alpha": 0.7, "zorder": 1.2}

F = TypeVar("F", bound=Callable[..., Figure])
Canvas = Figure | SubFigure


def styled(fn: F) -> F:
    """Build the figure inside ``rc_context(STYLE)`` (rcParams are read when artists are made)."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Figure:
        with mpl.rc_context(STYLE):
            return fn(*args, **kwargs)

    return wrapper  # type: ignore[return-value]


def figure_bytes(fig: Figure, fmt: str, dpi: float = 150.0) -> bytes:
    """Render ``fig`` as png, pdf or svg; the same figure gives the same bytes."""
    if fmt not in FORMATS:
        raise ConfigError(f"unknown figure format {fmt!r}; use one of {list(FORMATS)}")
    buf = io.BytesIO()
    with mpl.rc_context(STYLE):
        fig.savefig(buf, format=fmt, dpi=dpi, metadata=METADATA[fmt])
    return buf.getvalue()


def open_canvas(fig: Canvas | None, size: tuple[float, float]) -> tuple[Canvas, Figure]:
    """(where to draw, the figure to return): a new constrained-layout figure of ``size``
    [in] when ``fig`` is None, else ``fig`` and the figure it belongs to."""
    if fig is None:
        new = Figure(figsize=size, layout="constrained")
        return new, new
    root = fig if isinstance(fig, Figure) else cast(Figure, fig.get_figure(root=True))
    return fig, root


def run_styles(schemes: Sequence[str]) -> list[str]:
    """Line style per replay: by cooperation scheme when they differ, else by position."""
    if len(set(schemes)) == len(schemes) and all(s in SCHEME_STYLE for s in schemes):
        return [SCHEME_STYLE[s] for s in schemes]
    return [LINESTYLES[k % len(LINESTYLES)] for k in range(len(schemes))]


def add_legend(fig: Canvas, handles: list[Any], ncols: int = 1) -> None:
    """The legend outside the axes, at the upper right."""
    fig.legend(handles=handles, loc="outside right upper", ncols=ncols)


def agent_width(i: int, n: int) -> float:
    """Line width [pt] of agent i of n: earlier agents wider, so that where two agents share a
    value (Exp 2's tools on one arc in the yz-plane, equal gains) the later line lies inside the
    earlier one instead of hiding it."""
    return 1.2 + 1.0 * (n - 1 - i)


def agent_line(i: int, n: int) -> dict[str, Any]:
    """Colour, line style and width of agent i of n in a figure of one replay (the gains):
    a style per agent as well as a colour, so that equal values stay apart."""
    return {"color": f"C{i}", "ls": LINESTYLES[i % len(LINESTYLES)], "lw": agent_width(i, n)}


def agent_handles(names: Sequence[str], styled_lines: bool = False) -> list[Any]:
    """One legend entry per agent, in its colour (``styled_lines``: and its ``agent_line``)."""
    n = len(names)
    return [
        Line2D([], [], label=name, **(agent_line(i, n) if styled_lines else
                                      {"color": f"C{i}", "lw": 2.5}))
        for i, name in enumerate(names)
    ]  # fmt: skip


def demo_handles(recorded: bool = False) -> list[Any]:
    """Legend entries of the demonstrations drawn by ``plot_demo`` (``recorded``: with their
    positions as recorded)."""
    extra = [Line2D([], [], label="recorded (before smoothing)", **RECORDED_KW)]
    return [
        Line2D([], [], color="0.5", alpha=0.4, lw=1, label="demonstration"),
        Line2D(
            [],
            [],
            ls="",
            marker="o",
            ms=3.5,
            color="0.3",
            alpha=0.5,
            mew=0,
            label="training sample",
        ),
        Line2D([], [], ls="", marker="o", ms=3.5, mfc="none", mec="0.55", label="filtered out"),
    ] + (extra if recorded else [])


def run_handles(labels: Sequence[str], styles: Sequence[str]) -> list[Any]:
    """One legend entry per replay, in its line style."""
    return [
        Line2D([], [], color="k", ls=ls, label=f"replay: {lab}")
        for lab, ls in zip(labels, styles, strict=True)
    ]


def replay_handles(
    names: Sequence[str],
    labels: Sequence[str],
    styles: Sequence[str],
    demos: bool,
    extra: Sequence[Any] = (),
    recorded: bool = False,
) -> list[Any]:
    """The legend of a figure of replays: the agents' colours, the replays' line styles, the
    ``extra`` entries and, when ``demos`` are drawn, the demonstration markers (``recorded``:
    and the recorded positions' line)."""
    handles = agent_handles(names) + run_handles(labels, styles) + list(extra)
    return handles + (demo_handles(recorded) if demos else [])


def has_recorded(demos: Mapping[str, Sequence[Demonstration]] | None) -> bool:
    """Whether any demonstration of ``demos`` carries its positions as recorded."""
    return demos is not None and any(d.x_recorded is not None for ds in demos.values() for d in ds)


def plot_demo(
    ax: Any,
    cols: Sequence[np.ndarray],
    mask: np.ndarray,
    color: str,
    key: str,
    recorded: Sequence[np.ndarray] | None = None,
) -> None:
    """One demonstration: its line and its samples, filled where they were trained on (mask
    (T,) True) and hollow where they were filtered out; under them, when given, the positions
    as recorded (``recorded``: the same coordinates before smoothing, a thin dark line).
    cols: the coordinates to plot, each (T,) (e.g. t and x, or x, y and z); artists get the
    gids ``demo:``, ``train:``, ``filtered:`` and ``recorded:`` + key."""
    if recorded is not None:
        ax.plot(*recorded, gid=f"recorded:{key}", **RECORDED_KW)
    ax.plot(*cols, color=color, alpha=0.35, lw=1.0, gid=f"demo:{key}")
    ax.scatter(*[c[mask] for c in cols], color=color, gid=f"train:{key}", **TRAIN_KW)
    ax.scatter(*[c[~mask] for c in cols], gid=f"filtered:{key}", **FILTERED_KW)
