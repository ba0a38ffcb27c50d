"""Matplotlib figures of gpdmp, one function per figure of [Fanger2016] (Fanger, Umlauft, Hirche,
IROS 2016): data in, a ``matplotlib.figure.Figure`` out.

===========================  =========================================================
``forcing_figure``           Fig. 1: training targets, GP mean +- 2 sigma over s~ and s
``reproduction_figure``      Figs. 2, 4, 7: x(t) per dimension, demonstrations, replays
``cooperation_figure``       Fig. 4 (lower): kappa_i(t), sigma_hat_i(t), eta_i(t), leader
``paths_figure``             Figs. 5, 9: spatial paths, formation at a few instants
``formation_figure``         Fig. 8: each link's formation error over time
``tilt_figure``              the carried object's tilt over time per link
``kappa_figure``             Fig. 3: kappa_i of eq. (16) over sigma_i, sigma_j
===========================  =========================================================

No pyplot: figures are ``Figure`` objects (no display, no global state); ``figure_bytes``
renders one with the Agg/PDF/SVG backends and metadata that make the bytes depend on the data
only. Every builder takes ``fig``: None for a new figure, or a ``SubFigure`` to draw into (to
compose several figures on one page). Artists carry a ``gid`` naming what they show (e.g.
``run:<k>:<agent>:<dim>``) so that tests and scripts can find them. Agents have a colour
(C0, C1, ...), replays a line style. Times in [s], positions in ``unit``.
"""

from __future__ import annotations

import functools
import io
from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING, Any, TypeVar, cast

import matplotlib as mpl
import numpy as np
from matplotlib.figure import Figure, SubFigure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from gpdmp_cli.core.demo import Demonstration
from gpdmp_cli.errors import ConfigError
from gpdmp_cli.viz.plotdata import DIM_NAMES, ForcingCurves, thin_indices

if TYPE_CHECKING:  # the figures read these plain-array containers; no file access here
    from gpdmp_cli.io.replay_file import ReplayData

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
COOPERATION_ROWS = ("kappa", "sigma", "eta", "leader")
SCHEME_STYLE = {"dynamic": "-", "constant": "--", "none": ":", "leader": "-."}
LINESTYLES = ("-", "--", ":", "-.")
RUN_COLORS = ("0.15", "C3", "C2", "C4", "C5", "C6")
#: Demonstration samples sit under the replay lines (zorder 3), light enough to read through.
TRAIN_KW: dict[str, Any] = {"s": 6, "linewidths": 0, "alpha": 0.5, "zorder": 2}
FILTERED_KW: dict[str, Any] = {
    "s": 6, "facecolors": "none", "edgecolors": "0.6", "linewidths": 0.6, "zorder": 1.5,
}  # fmt: skip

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


def _canvas(fig: Canvas | None, size: tuple[float, float]) -> tuple[Canvas, Figure]:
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


def _legend(fig: Canvas, handles: list[Any], ncols: int = 1) -> None:
    fig.legend(handles=handles, loc="outside right upper", ncols=ncols)


def _agent_handles(names: Sequence[str]) -> list[Any]:
    return [Line2D([], [], color=f"C{i}", lw=2.5, label=n) for i, n in enumerate(names)]


def _demo_handles() -> list[Any]:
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
    ]


def _run_handles(labels: Sequence[str], styles: Sequence[str]) -> list[Any]:
    return [
        Line2D([], [], color="k", ls=ls, label=f"replay: {lab}")
        for lab, ls in zip(labels, styles, strict=True)
    ]


def _min_span(ax: Any, lo: float, hi: float, span: float) -> None:
    """Give a (nearly) still coordinate a y-range of at least ``span`` so that rounding noise is
    not magnified into apparent motion."""
    if hi - lo < span:
        mid = 0.5 * (lo + hi)
        ax.set_ylim(mid - 0.5 * span, mid + 0.5 * span)


def _focus(ax: Any, c: ForcingCurves, d: int) -> None:
    """y-range of a forcing panel: the targets and means with a margin; the +- 2 sigma band may
    reach at most one data range beyond them (far from the data it is the prior's +- 2 sigma_f,
    which can dwarf the signal)."""
    parts = [c.Y[:, d], c.mean[:, d]] + ([c.lwr[:, d]] if c.lwr is not None else [])
    lo, hi = float(min(np.min(v) for v in parts)), float(max(np.max(v) for v in parts))
    r = hi - lo
    if c.std is None or r <= 1e-9 * float(np.max(c.std[:, d])):
        return  # no band, or no signal: autoscale
    band_lo = float(np.min(c.mean[:, d] - 2 * c.std[:, d]))
    band_hi = float(np.max(c.mean[:, d] + 2 * c.std[:, d]))
    ax.set_ylim(max(band_lo, lo - r) - 0.05 * r, min(band_hi, hi + r) + 0.05 * r)


@styled
def forcing_figure(curves: Sequence[ForcingCurves], fig: Canvas | None = None) -> Figure:
    """Fig. 1: per agent and output dimension, the forcing targets (eq. (3)), the trained mean
    f (eq. (9)) with +- 2 sigma (eq. (10), noise included) over the log-phase s~ = ln s (left)
    and over the phase s (right), and an LWR fit when the curves have one."""
    rows = [(c, d) for c in curves for d in range(c.Y.shape[1])]
    canvas, root = _canvas(fig, (10.0, 1.9 * len(rows) + 1.0))
    axs = canvas.subplots(len(rows), 2, sharex="col", squeeze=False)
    for r, (c, d) in enumerate(rows):
        color = f"C{[x.name for x in curves].index(c.name)}"
        for col, (xs, X) in enumerate(((c.log_phase, c.X), (np.exp(c.log_phase), np.exp(c.X)))):
            ax = axs[r, col]
            key = f"{c.name}:{d}:{col}"
            if c.std is not None:
                lo, hi = c.mean[:, d] - 2 * c.std[:, d], c.mean[:, d] + 2 * c.std[:, d]
                ax.fill_between(xs, lo, hi, color=color, alpha=0.22, lw=0, gid=f"band:{key}")
            ax.plot(xs, c.mean[:, d], color=color, gid=f"mean:{key}")
            if c.lwr is not None:
                ax.plot(xs, c.lwr[:, d], color="0.15", ls="--", lw=1.1, gid=f"lwr:{key}")
            ax.scatter(
                X, c.Y[:, d], s=5, color="k", alpha=0.6, lw=0, zorder=3, gid=f"targets:{key}"
            )
            _focus(ax, c, d)
        axs[r, 0].set_ylabel(f"{c.name} · {DIM_NAMES[d]}\nforcing term f")
    axs[0, 0].set_title(r"over the log-phase $\tilde{s} = \ln s$")
    axs[0, 1].set_title("over the phase $s$")
    axs[-1, 0].set_xlabel(r"log-phase $\tilde{s} = \ln s$")
    axs[-1, 1].set_xlabel("phase $s$")
    regs = sorted({c.regressor.upper() for c in curves})
    handles: list[Any] = [
        Line2D([], [], ls="", marker="o", ms=3, color="k", alpha=0.55, mew=0, label="targets"),
        Line2D([], [], color="0.3", label=f"{'/'.join(regs)} mean"),
    ]
    if any(c.std is not None for c in curves):
        handles.append(Patch(color="0.3", alpha=0.22, label="± 2σ"))
    if any(c.lwr is not None for c in curves):
        handles.append(Line2D([], [], color="0.15", ls="--", lw=1.1, label="LWR baseline"))
    _legend(canvas, handles + _agent_handles([c.name for c in curves]))
    canvas.suptitle("Forcing term: trained regressor over the log-phase and the phase")
    return root


@styled
def reproduction_figure(
    runs: Sequence[ReplayData],
    labels: Sequence[str],
    demos: Mapping[str, Sequence[Demonstration]] | None,
    unit: str,
    time_scale: float = 1.0,
    fig: Canvas | None = None,
    title: str = "Reproduction",
) -> Figure:
    """Figs. 2, 4, 7: x(t) per dimension, every agent (colour) and replay (line style), over the
    demonstrations with the training samples marked apart from the filtered-out ones.

    runs: replays of one team; positions are the tool positions for solved arms, else x.
    demos: agent -> demonstrations (or None); their time is multiplied by ``time_scale``
    (tau_replay / tau_train), as the tracking metrics do."""
    n = runs[0].n_dims
    names = runs[0].names
    styles = run_styles([r.cooperation for r in runs])
    canvas, root = _canvas(fig, (9.0, 2.3 * n + 1.0))
    axs = canvas.subplots(n, 1, sharex=True, squeeze=False)[:, 0]
    ranges = []
    for d, ax in enumerate(axs):
        vals = []
        for i, name in enumerate(names):
            color = f"C{i}"
            for j, demo in enumerate(demos.get(name, ()) if demos is not None else ()):
                t, x, m = demo.t * time_scale, demo.x[:, d], demo.mask
                ax.plot(t, x, color=color, alpha=0.35, lw=1.0, gid=f"demo:{name}:{j}:{d}")
                ax.scatter(t[m], x[m], color=color, gid=f"train:{name}:{j}:{d}", **TRAIN_KW)
                ax.scatter(t[~m], x[~m], gid=f"filtered:{name}:{j}:{d}", **FILTERED_KW)
                vals.append(x)
            for k, run in enumerate(runs):
                y = run.agents[i].position[:, d]
                idx = thin_indices(y)
                ax.plot(
                    run.t[idx], y[idx], color=color, ls=styles[k], zorder=3,
                    gid=f"run:{k}:{name}:{d}",
                )  # fmt: skip
                vals.append(y)
        v = np.concatenate(vals)
        ranges.append((float(np.nanmin(v)), float(np.nanmax(v))))
        ax.set_ylabel(f"{DIM_NAMES[d]} [{unit}]")
    biggest = max(hi - lo for lo, hi in ranges)
    for ax, (lo, hi) in zip(axs, ranges, strict=True):
        _min_span(ax, lo, hi, 0.05 * biggest if biggest > 0 else 1.0)
    axs[-1].set_xlabel("time [s]")
    handles = _agent_handles(names) + _run_handles(labels, styles)
    _legend(canvas, handles + (_demo_handles() if demos is not None else []))
    canvas.suptitle(title)
    return root


@styled
def cooperation_figure(
    run: ReplayData,
    label: str,
    fig: Canvas | None = None,
    title: str | None = None,
    rows: Sequence[str] = COOPERATION_ROWS,
) -> Figure:
    """Fig. 4 (lower): per agent kappa_i(t) (eq. (5)), sigma_hat_i(t) in [0, 1] and eta_i(t)
    (eq. (6)), and the leader (the agent with the lowest sigma_hat) over time.

    rows: which panels, in order, out of COOPERATION_ROWS."""
    bad = [r for r in rows if r not in COOPERATION_ROWS]
    if bad or not rows:
        raise ConfigError(f"cooperation rows must be some of {list(COOPERATION_ROWS)}, got {bad}")
    height = {"kappa": 3.0, "sigma": 3.0, "eta": 2.0, "leader": 1.3}
    canvas, root = _canvas(fig, (9.0, 0.65 * sum(height[r] for r in rows) + 0.9))
    axs = canvas.subplots(
        len(rows), 1, sharex=True, squeeze=False,
        gridspec_kw={"height_ratios": [height[r] for r in rows]},
    )[:, 0]  # fmt: skip
    names = run.names
    for ax, key in zip(axs, rows, strict=True):
        if key == "leader":
            _leader_panel(ax, run)
            continue
        for i, a in enumerate(run.agents):
            y = getattr(a, key)
            idx = thin_indices(y)
            ax.plot(run.t[idx], y[idx], color=f"C{i}", gid=f"{key}:{a.name}")
        ax.set_ylabel({"kappa": r"$\kappa_i$", "sigma": r"$\hat\sigma_i \in [0, 1]$",
                       "eta": r"$\eta_i$"}[key])  # fmt: skip
        if key == "sigma":
            ax.set_ylim(-0.04, 1.04)
            if all(np.all(np.isnan(a.sigma)) for a in run.agents):
                ax.text(0.5, 0.5, "no variance (LWR model)", transform=ax.transAxes, ha="center")
        if key == "eta":
            ax.ticklabel_format(axis="y", style="sci", scilimits=(-3, 3))
    axs[-1].set_xlabel("time [s]")
    _legend(canvas, _agent_handles(names))
    canvas.suptitle(title or f"Cooperation gains over time (replay: {label})")
    return root


def _leader_panel(ax: Any, run: ReplayData) -> None:
    """Who leads when: a band per agent and the leader index as a step line. The leader is
    piecewise constant, so its change points reproduce it exactly."""
    names = run.names
    lead = run.leader
    idx = np.unique(np.concatenate([[0], np.flatnonzero(np.diff(lead)) + 1, [lead.size - 1]]))
    for i in range(len(names)):
        ax.fill_between(
            run.t, i - 0.45, i + 0.45, where=lead == i, step="post", color=f"C{i}", alpha=0.25,
            lw=0, gid=f"leads:{names[i]}",
        )  # fmt: skip
    ax.step(run.t[idx], lead[idx], where="post", color="k", lw=1.0, gid="leader")
    ax.set_yticks(range(len(names)), names)
    ax.set_ylim(-0.5, len(names) - 0.5)
    ax.set_ylabel("leader")
    ax.grid(False, axis="y")


@styled
def paths_figure(
    runs: Sequence[ReplayData],
    labels: Sequence[str],
    demos: Mapping[str, Sequence[Demonstration]] | None,
    unit: str,
    dims: tuple[int, ...],
    n_instants: int = 5,
    t_end: float | None = None,
    fig: Canvas | None = None,
    title: str = "Spatial paths",
    legend: bool = True,
) -> Figure:
    """Figs. 5, 9: the team's paths in the plane ``dims`` = (horizontal, vertical) or in 3-D
    (0, 1, 2), the demonstrations, and the formation (links) at ``n_instants`` times evenly
    spaced in [0, t_end] (default: the replay's end) for every replay."""
    three_d = len(dims) == 3
    names = runs[0].names
    styles = run_styles([r.cooperation for r in runs])
    canvas, root = _canvas(fig, (8.5, 6.0) if three_d else (8.5, 5.6))
    ax: Any = canvas.add_subplot(projection="3d") if three_d else canvas.add_subplot()
    for i, name in enumerate(names):
        color = f"C{i}"
        for j, demo in enumerate(demos.get(name, ()) if demos is not None else ()):
            cols = [demo.x[:, d] for d in dims]
            m = demo.mask
            ax.plot(*cols, color=color, alpha=0.35, lw=1.0, gid=f"demo:{name}:{j}")
            ax.scatter(*[c[m] for c in cols], color=color, gid=f"train:{name}:{j}", **TRAIN_KW)
            ax.scatter(*[c[~m] for c in cols], gid=f"filtered:{name}:{j}", **FILTERED_KW)
        for k, run in enumerate(runs):
            p = run.agents[i].position
            idx = thin_indices(p[:, list(dims)])
            ax.plot(
                *[p[idx, d] for d in dims], color=color, ls=styles[k], zorder=3,
                gid=f"run:{k}:{name}",
            )  # fmt: skip
    for k, run in enumerate(runs):
        end = run.t[-1] if t_end is None else min(t_end, run.t[-1])
        for m_, tm in enumerate(np.linspace(0.0, end, n_instants)):
            s = min(int(np.searchsorted(run.t, tm)), run.t.size - 1)
            P = np.stack([a.position[s, list(dims)] for a in run.agents])
            for li, (a, b) in enumerate(run.links):
                seg = [P[[a, b], c] for c in range(len(dims))]
                ax.plot(
                    *seg, color="0.25", ls=styles[k], lw=0.9, marker="o", ms=3,
                    gid=f"formation:{k}:{m_}:{li}",
                )  # fmt: skip
            if k == 0:  # label the instant just above the middle of the first link
                at = P[run.links[0]].mean(axis=0) if run.links.shape[0] else P[0]
                style: dict[str, Any] = {
                    "fontsize": 7, "color": "0.2", "ha": "center", "va": "bottom", "zorder": 5,
                    "bbox": {"fc": "white", "ec": "none", "alpha": 0.8, "pad": 0.6},
                }  # fmt: skip
                text = f"t = {run.t[s]:.3g} s"
                if three_d:
                    ax.text(*at, text, **style)
                else:
                    ax.annotate(text, at, xytext=(0, 5), textcoords="offset points", **style)
    axis_names = [f"{DIM_NAMES[d]} [{unit}]" for d in dims]
    ax.set_xlabel(axis_names[0])
    ax.set_ylabel(axis_names[1])
    if three_d:
        ax.set_zlabel(axis_names[2])
    ax.set_aspect("equal", **({} if three_d else {"adjustable": "datalim"}))
    if legend:
        _legend(canvas, _paths_handles(names, labels, styles, demos is not None))
    canvas.suptitle(title)
    return root


def _paths_handles(
    names: Sequence[str], labels: Sequence[str], styles: Sequence[str], demos: bool
) -> list[Any]:
    handles = _agent_handles(names) + _run_handles(labels, styles)
    handles.append(Line2D([], [], color="0.25", lw=0.9, marker="o", ms=3, label="formation"))
    return handles + (_demo_handles() if demos else [])


@styled
def comparison_figure(
    runs: Sequence[ReplayData],
    labels: Sequence[str],
    demos: Mapping[str, Sequence[Demonstration]] | None,
    unit: str,
    dims: tuple[int, ...],
    t_end: float | None = None,
    title: str = "Spatial paths, side by side",
) -> Figure:
    """``paths_figure`` of each replay in its own panel, side by side (e.g. the paper's model
    and gpdmp's on the same model), with each panel titled by its label."""
    root = Figure(figsize=(6.0 * len(runs), 5.4), layout="constrained")
    subs = np.atleast_1d(root.subfigures(1, len(runs), squeeze=False)).ravel()
    for sub, run, label in zip(subs, runs, labels, strict=True):
        tilt = run.metrics.get("tilt_max_deg")
        paths_figure(
            [run], [label], demos, unit, dims, t_end=t_end, fig=sub, legend=False,
            title=label + (f" (tilt max {tilt:.2g}°)" if tilt is not None else ""),
        )  # fmt: skip
    handles = _paths_handles(runs[0].names, ["as each panel is titled"], ["-"], demos is not None)
    _legend(root, handles)
    root.suptitle(title)
    return root


@styled
def formation_figure(
    runs: Sequence[ReplayData],
    labels: Sequence[str],
    unit: str,
    yscale: str = "auto",
    fig: Canvas | None = None,
    title: str = "Formation error",
) -> Figure:
    """Fig. 8: each link's formation error in its own kind (|‖x_i - x_j‖ - d_ij| for a
    distance link, ‖(x_j - x_i) - offset‖ for a displacement link) over time, one panel per
    link, one line per replay. yscale: "linear", "log", or "auto" (log when the replays'
    largest errors differ by more than a factor 100)."""
    L = runs[0].links.shape[0]
    if L == 0:
        raise ConfigError(f"{runs[0].path} has no links ([[link]]): there is no formation error")

    def label(_run: ReplayData, li: int) -> str:
        kinds = {r.formation[li] if r.formation else "distance" for r in runs}
        if kinds == {"distance"}:
            return rf"$|\,\|x_i - x_j\| - d_{{ij}}|$ [{unit}]"
        if kinds == {"displacement"}:
            return rf"$\|(x_j - x_i) - r_{{ij}}\|$ [{unit}]"
        return f"error in each replay's kind [{unit}]"

    return _link_series_figure(
        runs, labels, [r.formation_error for r in runs], label, yscale, fig, title,
        lambda d: f"d = {d:.4g} {unit}",
    )  # fmt: skip


@styled
def tilt_figure(
    runs: Sequence[ReplayData],
    labels: Sequence[str],
    fig: Canvas | None = None,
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


def _link_series_figure(
    runs: Sequence[ReplayData],
    labels: Sequence[str],
    values: Sequence[np.ndarray],
    ylabel: Callable[[ReplayData, int], str],
    yscale: str,
    fig: Canvas | None,
    title: str,
    about: Callable[[float], str],
) -> Figure:
    """One panel per link of a (T, L) series per replay (``values``), one line per replay."""
    if yscale not in ("linear", "log", "auto"):
        raise ConfigError(f"--yscale must be linear, log or auto, got {yscale!r}")
    L = runs[0].links.shape[0]
    if yscale == "auto":
        peaks = [float(np.nanmax(v, initial=0.0)) for v in values]
        pos = [p for p in peaks if p > 0]
        yscale = "log" if pos and max(pos) > 100 * min(pos) else "linear"
    styles = run_styles([r.cooperation for r in runs])
    names = runs[0].names
    canvas, root = _canvas(fig, (9.0, 2.2 * L + 1.2))
    axs = canvas.subplots(L, 1, sharex=True, squeeze=False)[:, 0]
    for li, ax in enumerate(axs):
        a, b = runs[0].links[li]
        for k, (run, v) in enumerate(zip(runs, values, strict=True)):
            y = v[:, li]
            idx = thin_indices(np.nan_to_num(y))
            color = RUN_COLORS[k % len(RUN_COLORS)]
            lw = 1.2 + 0.8 * (len(runs) - 1 - k)  # earlier runs wider: equal curves stay visible
            ax.plot(run.t[idx], y[idx], color=color, ls=styles[k], lw=lw, gid=f"formation:{k}:{li}")
        ax.set_yscale(yscale)
        if yscale == "log":  # zeros (the start) are not drawn; keep six decades below the peak
            peak = max(float(np.nanmax(v[:, li], initial=0.0)) for v in values)
            if peak > 0:
                ax.set_ylim(bottom=max(ax.get_ylim()[0], peak * 1e-6))
        d = runs[0].distance[li]
        ax.set_title(f"link {names[a]} – {names[b]} ({about(d)})", loc="left")
        ax.set_ylabel(ylabel(runs[0], li))
    axs[-1].set_xlabel("time [s]")
    handles = [
        Line2D(
            [],
            [],
            color=RUN_COLORS[k % len(RUN_COLORS)],
            ls=ls,
            lw=1.2 + 0.8 * (len(runs) - 1 - k),
            label=f"replay: {lab}",
        )
        for k, (lab, ls) in enumerate(zip(labels, styles, strict=True))
    ]
    _legend(canvas, handles)
    canvas.suptitle(title)
    return root


@styled
def kappa_figure(
    sigma: np.ndarray, K: np.ndarray, kappa_max: float, fig: Canvas | None = None
) -> Figure:
    """Fig. 3: kappa_i of eq. (16) for two agents as a heat map with contours over sigma_i
    (horizontal) and sigma_j (vertical); sigma (n,), K (n, n) from ``plotdata.kappa_grid``."""
    canvas, root = _canvas(fig, (5.6, 4.6))
    ax = canvas.add_subplot()
    ext = (float(sigma[0]), float(sigma[-1]), float(sigma[0]), float(sigma[-1]))
    im = ax.imshow(
        K, origin="lower", extent=ext, cmap="viridis", vmin=0.0, vmax=kappa_max,
        interpolation="nearest", aspect="equal", gid="kappa",
    )  # fmt: skip
    levels = kappa_max * np.array([0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9])
    cs = ax.contour(sigma, sigma, K, levels=levels, colors="white", linewidths=0.8)
    ax.clabel(cs, fmt="%.2g", fontsize=7)
    ax.grid(False)
    ax.set_xlabel(r"$\sigma_i$ (normalised: $\sigma_n = 0$, $\sigma_f = 1$)")
    ax.set_ylabel(r"$\sigma_j$")
    canvas.colorbar(im, ax=ax, label=r"$\kappa_i$")
    canvas.suptitle(rf"$\kappa_i$ of eq. (16), $\kappa_{{\max}} = {kappa_max:g}$")
    return root
