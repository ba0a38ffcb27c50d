"""Figures over space, from [Fanger2016] (Fanger, Umlauft, Hirche, IROS 2016): the team's paths
with the formation at a few instants (Figs. 5, 9), two replays side by side, and the coupling
gain kappa_i of eq. (16) over sigma_i, sigma_j (Fig. 3).

Each builder takes ``fig``: None for a new figure, or a ``SubFigure`` to draw into; artists
carry a ``gid`` (e.g. ``run:<k>:<agent>``, ``formation:<k>:<instant>:<link>``). Positions in
``unit``, times in [s].
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from gpdmp_cli.core.demos.demo import Demonstration
from gpdmp_cli.viz import style
from gpdmp_cli.viz.plotdata import DIM_NAMES, thin_indices, tilt_max

if TYPE_CHECKING:  # the figures read these plain-array containers; no file access here
    from gpdmp_cli.io.replay_file import ReplayData

#: The time label of a formation instant: small, over a white box, above the drawn links.
_INSTANT_TEXT: dict[str, Any] = {
    "fontsize": 7, "color": "0.2", "ha": "center", "va": "bottom", "zorder": 5,
    "bbox": {"fc": "white", "ec": "none", "alpha": 0.8, "pad": 0.6},
}  # fmt: skip


@style.styled
def paths_figure(
    runs: Sequence[ReplayData],
    labels: Sequence[str],
    demos: Mapping[str, Sequence[Demonstration]] | None,
    unit: str,
    dims: tuple[int, ...],
    n_instants: int = 5,
    t_end: float | None = None,
    fig: style.Canvas | None = None,
    title: str = "Spatial paths",
    legend: bool = True,
) -> Figure:
    """Figs. 5, 9: the team's paths in the plane ``dims`` = (horizontal, vertical) or in 3-D
    (0, 1, 2), the demonstrations, and the formation (links) at ``n_instants`` times evenly
    spaced in [0, t_end] (default: the replay's end) for every replay."""
    three_d = len(dims) == 3
    names = runs[0].names
    styles = style.run_styles([r.cooperation for r in runs])
    canvas, root = style.open_canvas(fig, (8.5, 6.0) if three_d else (8.5, 5.6))
    ax: Any = canvas.add_subplot(projection="3d") if three_d else canvas.add_subplot()
    for i, name in enumerate(names):
        color = f"C{i}"
        for j, demo in enumerate(demos.get(name, ()) if demos is not None else ()):
            rec = None if demo.x_recorded is None else [demo.x_recorded[:, d] for d in dims]
            cols = [demo.x[:, d] for d in dims]
            style.plot_demo(ax, cols, demo.mask, color, f"{name}:{j}", rec)
        for k, run in enumerate(runs):
            p = run.agents[i].position
            idx = thin_indices(p[:, list(dims)])
            ax.plot(
                *[p[idx, d] for d in dims], color=color, ls=styles[k], zorder=3,
                lw=style.agent_width(i, len(names)), gid=f"run:{k}:{name}",
            )  # fmt: skip
    for k, run in enumerate(runs):
        end = run.t[-1] if t_end is None else min(t_end, run.t[-1])
        _formation_instants(ax, run, k, styles[k], dims, np.linspace(0.0, end, n_instants))
    axis_names = [f"{DIM_NAMES[d]} [{unit}]" for d in dims]
    ax.set_xlabel(axis_names[0])
    ax.set_ylabel(axis_names[1])
    if three_d:
        ax.set_zlabel(axis_names[2])
    ax.set_aspect("equal", **({} if three_d else {"adjustable": "datalim"}))
    if legend:
        style.add_legend(canvas, _paths_handles(names, labels, styles, demos))
    canvas.suptitle(title)
    return root


def _formation_instants(
    ax: Any, run: ReplayData, k: int, ls: str, dims: tuple[int, ...], times: np.ndarray
) -> None:
    """The links of replay k (line style ls) at the samples nearest after ``times`` [s]; for
    the first replay (k = 0) each instant is labelled just above the middle of the first link,
    a label that would overlap an earlier one a line higher (``label_levels``)."""
    anchors = []
    for m_, tm in enumerate(times):
        s = min(int(np.searchsorted(run.t, tm)), run.t.size - 1)
        P = np.stack([a.position[s, list(dims)] for a in run.agents])
        for li, (a, b) in enumerate(run.links):
            seg = [P[[a, b], c] for c in range(len(dims))]
            ax.plot(
                *seg, color="0.25", ls=ls, lw=0.9, marker="o", ms=3,
                gid=f"formation:{k}:{m_}:{li}",
            )  # fmt: skip
        at = P[run.links[0]].mean(axis=0) if run.links.shape[0] else P[0]
        anchors.append((at, f"t = {run.t[s]:.3g} s"))
    if k != 0:
        return
    if len(dims) == 3:
        for at, text in anchors:
            ax.text(*at, text, **_INSTANT_TEXT)
        return
    box = ax.dataLim
    span = np.array([max(box.width, 1e-12), max(box.height, 1e-12)])
    where = np.array([(at - (box.x0, box.y0)) / span for at, _ in anchors])
    height_pt = ax.bbox.height * 72.0 / ax.get_figure(root=True).dpi
    lifts = label_lifts(where)
    for (at, text), lift in zip(anchors, lifts, strict=True):
        ax.annotate(text, at, xytext=(0, 5 + lift * height_pt), textcoords="offset points",
                    gid=f"instant:{text}", **_INSTANT_TEXT)  # fmt: skip


#: A label of an instant covers LABEL_WIDTH x LABEL_HEIGHT of the axes (7 pt text, "t = 100 s",
#: on a ~6 x 4 in panel: ~0.45 x 0.12 in, with room).
LABEL_WIDTH, LABEL_HEIGHT = 0.11, 0.055


def label_lifts(where: np.ndarray) -> list[float]:
    """How far to raise each label at ``where`` (K, 2), its anchor in fractions of the axes,
    also in fractions of the axes' height: 0, or just enough to clear every earlier label
    that its box (LABEL_WIDTH x LABEL_HEIGHT above its anchor) would overlap. At "t = 0 s" and
    "t = 25 s" of Exp 2's paths, a formation still near its start, the labels overlapped."""
    bottoms: list[float] = []
    clear = LABEL_HEIGHT * (1 - 1e-9)  # a label lifted by exactly LABEL_HEIGHT is clear
    for k, (x, y) in enumerate(where):
        bottom = float(y)
        for _ in range(k):  # each lift clears one more label: at most k of them
            hit = [bottoms[j] for j in range(k) if abs(x - where[j, 0]) < LABEL_WIDTH
                   and abs(bottom - bottoms[j]) < clear]  # fmt: skip
            if not hit:
                break
            bottom = max(hit) + LABEL_HEIGHT
        bottoms.append(bottom)
    return [b - float(y) for b, (_, y) in zip(bottoms, where, strict=True)]


def _paths_handles(
    names: Sequence[str],
    labels: Sequence[str],
    styles: Sequence[str],
    demos: Mapping[str, Sequence[Demonstration]] | None,
) -> list[Any]:
    formation = Line2D([], [], color="0.25", lw=0.9, marker="o", ms=3, label="formation")
    return style.replay_handles(
        names, labels, styles, demos is not None, [formation], style.has_recorded(demos)
    )


@style.styled
def comparison_figure(
    runs: Sequence[ReplayData], labels: Sequence[str],
    demos: Mapping[str, Sequence[Demonstration]] | None, unit: str, dims: tuple[int, ...],
    t_end: float | None = None, title: str = "Spatial paths, side by side",
) -> Figure:  # fmt: skip
    """``paths_figure`` of each replay in its own panel, side by side (e.g. the paper's model
    and gpdmp's on the same model), with each panel titled by its label; the arguments are
    ``paths_figure``'s."""
    root = Figure(figsize=(6.0 * len(runs), 5.4), layout="constrained")
    subs = np.atleast_1d(root.subfigures(1, len(runs), squeeze=False)).ravel()
    for sub, run, label in zip(subs, runs, labels, strict=True):
        tilt = tilt_max(run.metrics)
        paths_figure(
            [run], [label], demos, unit, dims, t_end=t_end, fig=sub, legend=False,
            title=label + (f" (tilt max {tilt:.2g}°)" if tilt is not None else ""),
        )  # fmt: skip
    handles = _paths_handles(runs[0].names, ["as each panel is titled"], ["-"], demos)
    style.add_legend(root, handles)
    root.suptitle(title)
    return root


@style.styled
def kappa_figure(
    sigma: np.ndarray, K: np.ndarray, kappa_max: float, fig: style.Canvas | None = None
) -> Figure:
    """Fig. 3: kappa_i of eq. (16) for two agents as a heat map with contours over sigma_i
    (horizontal) and sigma_j (vertical); sigma (n,), K (n, n) from ``plotdata.kappa_grid``."""
    canvas, root = style.open_canvas(fig, (5.6, 4.6))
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
    bar = canvas.colorbar(im, ax=ax)
    bar.ax.set_title(r"$\kappa_i$", fontsize=9)  # above the bar: a label beside it was cut
    canvas.suptitle(rf"$\kappa_i$ of eq. (16), $\kappa_{{\max}} = {kappa_max:g}$")
    return root
