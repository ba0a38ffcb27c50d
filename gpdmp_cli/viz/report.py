"""The report: every figure of :mod:`gpdmp_cli.viz.figures` for one team and its replays with no,
constant and dynamic cooperation, plus the metrics table, as one multi-page PDF or one HTML file
(PNG figures embedded as base64). The same data give the same bytes (no dates in the metadata,
fixed SVG/PNG settings).

Page order: summary with the metrics table, forcing term (Fig. 1 of [Fanger2016]), reproduction
(Figs. 2, 4, 7), orientation (agents with orientation), cooperation gains of the dynamic replay
(Fig. 4, lower), spatial paths (Figs. 5, 9; 2-D and 3-D positions only), formation error (Fig. 8;
teams with links only), the relative pose of the carried object (pose links), tilt of the
carried object (links with an offset that are not pose links: a pose link's object turns as
taught), the paper's model beside gpdmp's (when both were replayed with dynamic cooperation),
kappa of eq. (16) (Fig. 3). Each page has its builder (``_PAGES``).
"""

from __future__ import annotations

import base64
import html
import io
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import matplotlib as mpl
import numpy as np
from matplotlib.backends.backend_pdf import PdfPages
from matplotlib.figure import Figure

from gpdmp_cli.core.demos.demo import Demonstration
from gpdmp_cli.core.team.model import TeamModel
from gpdmp_cli.viz import figures
from gpdmp_cli.viz.plotdata import (
    DIM_NAMES,
    forcing_curves,
    kappa_grid,
    metrics_rows,
    plane_axes,
    pose_link_errors,
)

if TYPE_CHECKING:
    from gpdmp_cli.io.replay_file import ReplayData

#: A4 landscape [in], the size of the summary page.
A4_LANDSCAPE = (11.69, 8.27)
#: The metrics table's font size [pt], and the smaller one of a table of more columns than
#: TABLE_COLUMNS (a team of arms with orientation and a pose link has 17: at 8 pt its headers
#: overlapped and its numbers ran into the next column).
TABLE_FONT, TABLE_FONT_WIDE, TABLE_COLUMNS = 8.0, 6.0, 12


@dataclass(frozen=True, eq=False)
class Page:
    """One figure of the report: a heading, a caption (HTML only) and the figure."""

    heading: str
    caption: str
    figure: Figure


@dataclass(frozen=True, eq=False)
class Report:
    title: str
    intro: tuple[str, ...]
    header: list[str]
    rows: list[list[str]]
    pages: tuple[Page, ...]


@figures.styled
def summary_figure(
    title: str, intro: Sequence[str], header: list[str], rows: list[list[str]]
) -> Figure:
    """The first page: title, the text lines ``intro`` and the metrics table."""
    fig = Figure(figsize=A4_LANDSCAPE)
    fig.text(0.05, 0.94, title, fontsize=15, weight="bold", va="top")
    fig.text(0.05, 0.89, "\n".join(intro), fontsize=8.5, va="top", linespacing=1.5)
    top = 0.89 - 0.025 * (len(intro) + 2)
    ax = fig.add_axes((0.05, 0.05, 0.9, max(top - 0.05, 0.1)))
    ax.axis("off")
    ax.set_title("Metrics of the replays", loc="left", fontsize=10, weight="bold")
    heads = [_two_lines(h) for h in header]
    table = ax.table(cellText=rows, colLabels=heads, loc="upper left", cellLoc="right")
    table.auto_set_font_size(False)
    table.set_fontsize(TABLE_FONT if len(header) <= TABLE_COLUMNS else TABLE_FONT_WIDE)
    # columns as wide as their longest line, scaled together to the page's width
    chars = [
        max([len(line) for line in heads[c].splitlines()] + [len(r[c]) for r in rows]) + 2
        for c in range(len(header))
    ]
    # rows of ~0.044 of the page's height, fewer when many rows must fit
    row_h = min(0.0435 / max(top - 0.05, 0.1), 1.0 / (len(rows) + 2))
    for (r, c), cell in table.get_celld().items():
        cell.set_width(chars[c] / sum(chars))
        cell.set_height(row_h * (2 if r == 0 else 1))
        cell.set_linewidth(0.4)
        if r == 0:
            cell.set_facecolor("0.9")
            cell.set_text_props(weight="bold")
        if c < 2:
            cell.set_text_props(ha="left")
    return fig


def _two_lines(text: str) -> str:
    """A long header on two lines, split at the space nearest its middle."""
    if len(text) <= 14 or " " not in text:
        return text
    spaces = [k for k, ch in enumerate(text) if ch == " "]
    k = min(spaces, key=lambda k: abs(k - len(text) / 2))
    return text[:k] + "\n" + text[k + 1 :]


@dataclass(frozen=True, eq=False)
class _Replays:
    """What the page builders read: a team, its replays (typically none, constant, dynamic) and
    their labels; positions in ``unit``."""

    team: TeamModel
    runs: Sequence[ReplayData]
    labels: Sequence[str]
    unit: str

    @property
    def demos(self) -> dict[str, Sequence[Demonstration]]:
        """agent -> its demonstrations."""
        return {a.name: a.demos for a in self.team.agents}

    @property
    def time_scale(self) -> float:
        """tau_replay / tau_train [1]: the factor on the demonstrations' time."""
        return self.runs[0].tau / self.team.agents[0].params.tau

    @property
    def t_demo(self) -> float:
        """The longest demonstration on the replay's time scale [s]."""
        return max(a.duration for a in self.team.agents) * self.time_scale

    @property
    def plane(self) -> tuple[int, ...]:
        """The two dimensions the agents move the most in (2-D and 3-D positions only)."""
        runs = self.runs
        motion = np.max([np.ptp(a.position, axis=0) for r in runs for a in r.agents], axis=0)
        return plane_axes(None, motion)


#: A page of the report, or a line for the summary on why it is not drawn, or None (not drawn).
_PageOrNote = Page | str | None


def build_report(
    title: str,
    intro: Sequence[str],
    team: TeamModel,
    runs: Sequence[ReplayData],
    labels: Sequence[str],
    unit: str,
) -> Report:
    """All pages for ``team`` and its replays ``runs`` (typically none, constant, dynamic), in
    the order of ``_PAGES``; the summary's text is ``intro`` and a line per page not drawn."""
    header, rows = metrics_rows(labels, [r.metrics for r in runs], unit)
    data = _Replays(team, runs, labels, unit)
    pages: list[Page] = []
    notes = list(intro)
    for build in _PAGES:
        got = build(data)
        if isinstance(got, Page):
            pages.append(got)
        elif got is not None:
            notes.append(got)
    return Report(title, tuple(notes), header, rows, tuple(pages))


def _forcing_page(d: _Replays) -> _PageOrNote:
    return Page(
        "Forcing term",
        "Training targets (eq. (3)), the trained mean with ± 2σ (predictive std, noise "
        "included) over the log-phase and over the phase, and an LWR fit on the same "
        "targets (cf. Fig. 1 of Fanger et al. 2016).",
        figures.forcing_figure([forcing_curves(a, lwr=True) for a in d.team.agents]),
    )


def _reproduction_page(d: _Replays) -> _PageOrNote:
    return Page(
        "Reproduction",
        "Position over time per dimension: demonstrations (filled: training samples, "
        "hollow: filtered out) and one line per replay (cf. Figs. 2, 4 and 7).",
        figures.reproduction_figure(
            d.runs, d.labels, d.demos, d.unit, d.time_scale,
            title="Reproduction (cf. Figs. 2, 4, 7)",
        ),
    )  # fmt: skip


def _orientation_page(d: _Replays) -> _PageOrNote:
    if not any(a.quat is not None for a in d.runs[0].agents):
        return None
    return Page(
        "Orientation",
        "Per agent with orientation: the rotation coordinates e = log(R Gᵀ) (the rotation "
        "from the goal orientation G to the tool's R, in world axes, in degrees) and the "
        "angle to the goal ‖e‖ over time, the demonstrations' (filled: training samples, "
        "hollow: filtered out) and one line per replay; for arms the orientation reached "
        "(forward kinematics of the joints).",
        figures.orientation_figure(
            d.runs, d.labels, d.demos, d.time_scale, title="Orientation of the tools"
        ),
    )


def _cooperation_page(d: _Replays) -> _PageOrNote:
    """The gains of the dynamic replay, else of the last one."""
    runs, labels = d.runs, d.labels
    k = next((k for k, r in enumerate(runs) if r.cooperation == "dynamic"), len(runs) - 1)
    return Page(
        "Cooperation gains",
        f"κ_i, σ̂_i, η_i and the leader over time in the {labels[k]} replay (cf. the "
        "lower part of Fig. 4).",
        figures.cooperation_figure(runs[k], labels[k]),
    )


def _paths_page(d: _Replays) -> _PageOrNote:
    if d.runs[0].n_dims < 2:
        return "Spatial paths: not drawn, the positions are 1-D (see the reproduction)."
    dims = d.plane
    plane = "".join(DIM_NAMES[k] for k in dims)
    return Page(
        "Spatial paths",
        f"Paths in the {plane}-plane (the two dimensions the agents move the most in) "
        "with the demonstrations and the formation at five instants (cf. Figs. 5, 9).",
        figures.paths_figure(
            d.runs, d.labels, d.demos, d.unit, dims, t_end=d.t_demo,
            title=f"Spatial paths in the {plane}-plane (cf. Figs. 5, 9)",
        ),
    )  # fmt: skip


def _formation_page(d: _Replays) -> _PageOrNote:
    if not d.runs[0].links.shape[0]:
        return "Formation error: not drawn, the team has no links."
    return Page(
        "Formation error",
        "Each link's formation error in its own kind over time (|‖x_i − x_j‖ − d_ij| "
        "for a distance link, ‖(x_j − x_i) − r_ij‖ for a displacement link), one line "
        "per replay (cf. Fig. 8).",
        figures.formation_figure(d.runs, d.labels, d.unit, title="Formation error (cf. Fig. 8)"),
    )


def _pose_page(d: _Replays) -> _PageOrNote:
    if "pose" not in d.team.cooperation.kinds:
        return None
    unit = "mm" if d.unit == "m" else d.unit
    return Page(
        "Relative pose of the carried object",
        "Each pose link's relative position error ‖R_aᵀ (x_b − x_a) − r_ab‖ [" + unit + "] "
        "and relative rotation error (the angle of R_abᵀ R_aᵀ R_b) [deg] over time: how far "
        "the second tool is from where the first tool's grasp of a rigid object puts it "
        "(T_aᵀ T_b as taught), one line per replay.",
        figures.pose_figure(
            d.runs, d.labels, [pose_link_errors(r, d.team.cooperation, d.unit) for r in d.runs]
        ),
    )


def _tilt_page(d: _Replays) -> _PageOrNote:
    runs = d.runs
    if not runs[0].links.shape[0] or runs[0].n_dims < 2 or all(r.tilt is None for r in runs):
        return None
    if all(k == "pose" for k in d.team.cooperation.kinds):
        return None  # its object turns as taught: the angle to the start's offset is no error
    return Page(
        "Tilt of the carried object",
        "The angle between x_j − x_i and the link's offset (the relative position "
        "taught at the start) over time: how far an object held between the two agents "
        "is rotated. A distance formation can keep |x_j − x_i| while the object tilts.",
        figures.tilt_figure(runs, d.labels),
    )


def _comparison_page(d: _Replays) -> _PageOrNote:
    """The dynamic replays with the paper's model and with gpdmp's, when there are both."""
    runs, labels = d.runs, d.labels
    dyn = [k for k, r in enumerate(runs) if r.cooperation == "dynamic"]
    paper_k = next((k for k in dyn if runs[k].paper_mode), None)
    own_k = next((k for k in dyn if not runs[k].paper_mode), None)
    if paper_k is None or own_k is None or runs[0].n_dims < 2:
        return None
    return Page(
        "The paper's model and gpdmp's",
        "The same trained model replayed with dynamic cooperation twice: with the "
        "paper's model (distance formation, eq. (7); no velocity hand-over; eq. (16) "
        "without a floor) and with gpdmp's (the config's formation, hand-over and "
        "certainty floor). Paths, demonstrations and the formation at five instants.",
        figures.comparison_figure(
            [runs[paper_k], runs[own_k]], [labels[paper_k], labels[own_k]], d.demos, d.unit,
            d.plane, t_end=d.t_demo, title="The paper's model and gpdmp's (dynamic cooperation)",
        ),
    )  # fmt: skip


def _kappa_page(_d: _Replays) -> _PageOrNote:
    sigma, K = kappa_grid(1.0)
    return Page(
        "The dynamic coupling gain",
        "κ_i of eq. (16) for two agents as a function of σ_i and σ_j, κ_max = 1 (cf. Fig. 3).",
        figures.kappa_figure(sigma, K, 1.0),
    )


#: The report's pages in order (the summary page comes first in the PDF).
_PAGES: tuple[Callable[[_Replays], _PageOrNote], ...] = (
    _forcing_page,
    _reproduction_page,
    _orientation_page,
    _cooperation_page,
    _paths_page,
    _formation_page,
    _pose_page,
    _tilt_page,
    _comparison_page,
    _kappa_page,
)


def pdf_bytes(report: Report) -> bytes:
    """The report as a multi-page PDF: the summary page, then one page per figure."""
    buf = io.BytesIO()
    meta = dict(figures.METADATA["pdf"], Title=report.title)
    with mpl.rc_context(figures.STYLE), PdfPages(buf, metadata=meta) as pdf:
        pdf.savefig(summary_figure(report.title, report.intro, report.header, report.rows))
        for page in report.pages:
            pdf.savefig(page.figure)
    return buf.getvalue()


_CSS = """
body { font-family: sans-serif; max-width: 1100px; margin: 2em auto; color: #222; }
table { border-collapse: collapse; font-size: 0.85em; margin: 1em 0 2em; }
th, td { border: 1px solid #bbb; padding: 0.3em 0.6em; text-align: right; }
th { background: #eee; }
td.name { text-align: left; }
figure { margin: 1.5em 0 2.5em; }
figure img { max-width: 100%; }
figcaption { font-size: 0.9em; color: #444; }
p.intro { white-space: pre-line; font-size: 0.9em; }
"""


def html_text(report: Report, dpi: float = 110.0) -> str:
    """The report as one self-contained HTML page (PNG figures inline, base64)."""
    e = html.escape
    out = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>{e(report.title)}</title><style>{_CSS}</style></head><body>",
        f"<h1>{e(report.title)}</h1>",
        f'<p class="intro">{e(chr(10).join(report.intro))}</p>',
        "<h2>Metrics of the replays</h2>",
        '<table class="metrics"><thead><tr>'
        + "".join(f"<th>{e(h)}</th>" for h in report.header)
        + "</tr></thead><tbody>",
    ]
    for row in report.rows:
        cells = [
            f'<td class="name">{e(v)}</td>' if c < 2 else f"<td>{e(v)}</td>"
            for c, v in enumerate(row)
        ]
        out.append("<tr>" + "".join(cells) + "</tr>")
    out.append("</tbody></table>")
    for page in report.pages:
        png = base64.b64encode(figures.figure_bytes(page.figure, "png", dpi)).decode("ascii")
        out += [
            f"<h2>{e(page.heading)}</h2>",
            f'<figure><img alt="{e(page.heading)}" src="data:image/png;base64,{png}">',
            f"<figcaption>{e(page.caption)}</figcaption></figure>",
        ]
    out.append("</body></html>")
    return "\n".join(out) + "\n"
