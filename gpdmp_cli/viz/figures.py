"""Matplotlib figures of gpdmp, one function per figure of [Fanger2016] (Fanger, Umlauft, Hirche,
IROS 2016): data in, a ``matplotlib.figure.Figure`` out. This module gathers them; each lives
with its kind:

===========================  =========================================================
``forcing_figure``           Fig. 1: training targets, GP mean +- 2 sigma over s~ and s
``reproduction_figure``      Figs. 2, 4, 7: x(t) per dimension, demonstrations, replays
``cooperation_figure``       Fig. 4 (lower): kappa_i(t), sigma_hat_i(t), eta_i(t), leader
``paths_figure``             Figs. 5, 9: spatial paths, formation at a few instants
``comparison_figure``        ``paths_figure`` of several replays side by side
``formation_figure``         Fig. 8: each link's formation error over time
``tilt_figure``              the carried object's tilt over time per link
``orientation_figure``       issue 20: rotation coordinates and angle to the goal over time
``pose_figure``              issue 20: each pose link's relative position and rotation errors
``kappa_figure``             Fig. 3: kappa_i of eq. (16) over sigma_i, sigma_j
===========================  =========================================================

- :mod:`gpdmp_cli.viz.style`: rcParams (``STYLE``), ``styled``, ``figure_bytes`` and
  ``METADATA``, canvases, line styles (``run_styles``), legend handles, demonstration markers;
- :mod:`gpdmp_cli.viz.series`: forcing, reproduction and cooperation (over phase or time);
- :mod:`gpdmp_cli.viz.links`: formation error and tilt (per link, over time);
- :mod:`gpdmp_cli.viz.orientation`: the orientation and the pose links' errors (over time);
- :mod:`gpdmp_cli.viz.spatial`: paths, side-by-side paths and the kappa surface.

No pyplot: figures are ``Figure`` objects (no display, no global state); ``figure_bytes``
renders one with the Agg/PDF/SVG backends and metadata that make the bytes depend on the data
only. Every builder takes ``fig``: None for a new figure, or a ``SubFigure`` to draw into (to
compose several figures on one page). Artists carry a ``gid`` naming what they show (e.g.
``run:<k>:<agent>:<dim>``) so that tests and scripts can find them. Agents have a colour
(C0, C1, ...), replays a line style. Times in [s], positions in ``unit``.
"""

from __future__ import annotations

from gpdmp_cli.viz.links import RUN_COLORS, formation_figure, tilt_figure
from gpdmp_cli.viz.orientation import orientation_figure, pose_figure
from gpdmp_cli.viz.series import (
    COOPERATION_ROWS,
    cooperation_figure,
    forcing_figure,
    reproduction_figure,
)
from gpdmp_cli.viz.spatial import comparison_figure, kappa_figure, paths_figure
from gpdmp_cli.viz.style import (
    FILTERED_KW,
    FORMATS,
    LINESTYLES,
    METADATA,
    SCHEME_STYLE,
    STYLE,
    TRAIN_KW,
    Canvas,
    F,
    figure_bytes,
    run_styles,
    styled,
)

__all__ = [
    "COOPERATION_ROWS",
    "FILTERED_KW",
    "FORMATS",
    "LINESTYLES",
    "METADATA",
    "RUN_COLORS",
    "SCHEME_STYLE",
    "STYLE",
    "TRAIN_KW",
    "Canvas",
    "F",
    "comparison_figure",
    "cooperation_figure",
    "figure_bytes",
    "forcing_figure",
    "formation_figure",
    "kappa_figure",
    "orientation_figure",
    "paths_figure",
    "pose_figure",
    "reproduction_figure",
    "run_styles",
    "styled",
    "tilt_figure",
]
