"""Figures of signals over the phase or over time, from [Fanger2016] (Fanger, Umlauft, Hirche,
IROS 2016): the forcing term (Fig. 1), the reproduction x(t) (Figs. 2, 4, 7) and the
cooperation gains (Fig. 4, lower).

Each builder takes ``fig``: None for a new figure, or a ``SubFigure`` to draw into; artists
carry a ``gid`` (e.g. ``run:<k>:<agent>:<dim>``). Times in [s], positions in ``unit``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from gpdmp_cli.core.demos.demo import Demonstration
from gpdmp_cli.errors import ConfigError
from gpdmp_cli.viz import style
from gpdmp_cli.viz.plotdata import DIM_NAMES, ForcingCurves, thin_indices

if TYPE_CHECKING:  # the figures read these plain-array containers; no file access here
    from gpdmp_cli.io.replay_file import ReplayData

COOPERATION_ROWS = ("kappa", "sigma", "eta", "leader")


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


def _still_panel(ax: Any, c: ForcingCurves, d: int, unit: str) -> None:
    """A dim that does not move: said in the panel, and a y-range as wide as the agent's
    other (moving) dims' targets, so that its targets (noise, ~1e-9) stay a flat line at 0
    instead of being magnified into apparent motion."""
    moving = [k for k in range(c.Y.shape[1]) if c.still_range(k) is None]
    half = max((float(np.max(np.abs(c.Y[:, k]))) for k in moving), default=0.0) or 1.0
    ax.set_ylim(-1.1 * half, 1.1 * half)
    ax.text(
        0.5, 0.5, f"does not move (range {c.still_range(d):.2g} {unit}): not fitted, f = 0",
        transform=ax.transAxes, ha="center", va="center", fontsize=8.5, color="0.25",
        bbox={"fc": "white", "ec": "0.7", "pad": 3.0}, gid=f"still:{c.name}:{d}",
    )  # fmt: skip


@style.styled
def forcing_figure(
    curves: Sequence[ForcingCurves], fig: style.Canvas | None = None, unit: str = "units"
) -> Figure:
    """Fig. 1: per agent and output dimension, the forcing targets (eq. (3)), the trained mean
    f (eq. (9)) with +- 2 sigma (eq. (10), noise included) over the log-phase s~ = ln s (left)
    and over the phase s in (0, s0] (right), and an LWR fit when the curves have one; an
    orientation's rotation coordinates are dims of their own (after the positions). A dim that
    does not move says so (its range of positions in ``unit``) on a fixed y-range."""
    rows = [(c, d) for c in curves for d in range(c.Y.shape[1])]
    canvas, root = style.open_canvas(fig, (10.0, 1.9 * len(rows) + 1.0))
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
            if c.still_range(d) is not None:
                _still_panel(ax, c, d, unit)
            else:
                _focus(ax, c, d)
            ax.set_xlim(xs[0], xs[-1])
        axs[r, 0].set_ylabel(f"{c.name} · {c.dim_name(d)}\nforcing term f")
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
    style.add_legend(canvas, handles + style.agent_handles([c.name for c in curves]))
    canvas.suptitle("Forcing term: trained regressor over the log-phase and the phase")
    return root


@style.styled
def reproduction_figure(
    runs: Sequence[ReplayData],
    labels: Sequence[str],
    demos: Mapping[str, Sequence[Demonstration]] | None,
    unit: str,
    time_scale: float = 1.0,
    fig: style.Canvas | None = None,
    title: str = "Reproduction",
) -> Figure:
    """Figs. 2, 4, 7: x(t) per dimension, every agent (colour) and replay (line style), over the
    demonstrations with the training samples marked apart from the filtered-out ones.

    runs: replays of one team; positions are the tool positions for solved arms, else x.
    demos: agent -> demonstrations (or None); their time is multiplied by ``time_scale``
    (tau_replay / tau_train), as the tracking metrics do."""
    n = runs[0].n_dims
    names = runs[0].names
    styles = style.run_styles([r.cooperation for r in runs])
    canvas, root = style.open_canvas(fig, (9.0, 2.3 * n + 1.0))
    axs = canvas.subplots(n, 1, sharex=True, squeeze=False)[:, 0]
    ranges = []
    for d, ax in enumerate(axs):
        vals = []
        for i, name in enumerate(names):
            color = f"C{i}"
            for j, demo in enumerate(demos.get(name, ()) if demos is not None else ()):
                x = demo.x[:, d]
                t = demo.t * time_scale
                rec = None if demo.x_recorded is None else [t, demo.x_recorded[:, d]]
                style.plot_demo(ax, [t, x], demo.mask, color, f"{name}:{j}:{d}", rec)
                vals.append(x)
            for k, run in enumerate(runs):
                y = run.agents[i].position[:, d]
                idx = thin_indices(y)
                ax.plot(
                    run.t[idx], y[idx], color=color, ls=styles[k], zorder=3,
                    lw=style.agent_width(i, len(names)), gid=f"run:{k}:{name}:{d}",
                )  # fmt: skip
                vals.append(y)
        v = np.concatenate(vals)
        ranges.append((float(np.nanmin(v)), float(np.nanmax(v))))
        ax.set_ylabel(f"{DIM_NAMES[d]} [{unit}]")
    biggest = max(hi - lo for lo, hi in ranges)
    for ax, (lo, hi) in zip(axs, ranges, strict=True):
        _min_span(ax, lo, hi, 0.05 * biggest if biggest > 0 else 1.0)
    axs[-1].set_xlabel("time [s]")
    handles = style.replay_handles(
        names, labels, styles, demos is not None, recorded=style.has_recorded(demos)
    )
    style.add_legend(canvas, handles)
    canvas.suptitle(title)
    return root


@style.styled
def cooperation_figure(
    run: ReplayData,
    label: str,
    fig: style.Canvas | None = None,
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
    canvas, root = style.open_canvas(fig, (9.0, 0.65 * sum(height[r] for r in rows) + 0.9))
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
            ax.plot(run.t[idx], y[idx], gid=f"{key}:{a.name}",
                    **style.agent_line(i, len(names)))  # fmt: skip
        ax.set_ylabel({"kappa": r"$\kappa_i$", "sigma": r"$\hat\sigma_i \in [0, 1]$",
                       "eta": r"$\eta_i$"}[key])  # fmt: skip
        if key == "sigma":
            ax.set_ylim(-0.04, 1.04)
            if all(np.all(np.isnan(a.sigma)) for a in run.agents):
                ax.text(0.5, 0.5, "no variance (LWR model)", transform=ax.transAxes, ha="center")
        if key == "eta":
            ax.ticklabel_format(axis="y", style="sci", scilimits=(-3, 3))
    axs[-1].set_xlabel("time [s]")
    style.add_legend(canvas, style.agent_handles(names, styled_lines=True))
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
