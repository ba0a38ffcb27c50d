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
import contextlib
import html
import io
import textwrap
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import matplotlib as mpl
import numpy as np
from matplotlib.backends.backend_pdf import PdfPages
from matplotlib.figure import Figure

from gpdmp_cli.core.demos.demo import Demonstration
from gpdmp_cli.core.team.model import TeamModel
from gpdmp_cli.viz import figures
from gpdmp_cli.viz.metrics_table import MetricRow, MetricsTable, metrics_table
from gpdmp_cli.viz.plotdata import (
    DIM_NAMES,
    forcing_curves,
    kappa_grid,
    plane_axes,
    pose_link_errors,
)

if TYPE_CHECKING:
    from gpdmp_cli.io.replay_file import ReplayData

#: A4 landscape [in], the size of the summary and metrics pages.
A4_LANDSCAPE = (11.69, 8.27)
#: Text on the pages [pt] and the characters per inch a line of it is wrapped at: 152
#: characters of the metrics caption took 8.6 in on the page (17.6 a inch), 16 leaves a margin
#: (unwrapped, the introduction's hyperparameter lines ran past the page's right edge).
TEXT_FONT, CHARS_PER_INCH = 8.5, 16.0
#: The page's margin [in], the heading's band [in] and the line height of text [in].
PAGE_MARGIN, HEADING_BAND, LINE_HEIGHT = 0.4, 0.5, 1.45 * TEXT_FONT / 72.0
#: The metrics tables' font [pt] (shrunk to fit the page's width) and the width [in] of one
#: of their characters in it (numbers and bold headers average ~0.6 em).
TABLE_FONT = 8.0
TABLE_CHAR = 0.6 * TABLE_FONT / 72.0


@dataclass(frozen=True, eq=False)
class Page:
    """One page of the report: a heading, a caption and the figure (the PDF draws the heading
    above the figure and the caption below it; the HTML writes them as text)."""

    heading: str
    caption: str
    figure: Figure


@dataclass(frozen=True, eq=False)
class Report:
    title: str
    intro: tuple[str, ...]
    metrics: MetricsTable
    pages: tuple[Page, ...]


def wrap_lines(lines: Sequence[str], width: int) -> list[str]:
    """``lines`` wrapped at ``width`` characters, each continuation indented two spaces more
    than its line (an empty line stays)."""
    out: list[str] = []
    for line in lines:
        indent = " " * (len(line) - len(line.lstrip(" ")))
        out += textwrap.wrap(line, width, subsequent_indent=indent + "  ") or [""]
    return out


@figures.styled
def summary_figure(title: str, intro: Sequence[str]) -> Figure:
    """The first page: the title and the text lines ``intro`` (wrapped to the page)."""
    fig = Figure(figsize=A4_LANDSCAPE)
    w, h = A4_LANDSCAPE
    fig.text(PAGE_MARGIN / w, 1 - PAGE_MARGIN / h, title, fontsize=15, weight="bold", va="top")
    text = wrap_lines(intro, int((w - 2 * PAGE_MARGIN) * CHARS_PER_INCH))
    fig.text(PAGE_MARGIN / w, 1 - (PAGE_MARGIN + HEADING_BAND) / h, "\n".join(text),
             fontsize=TEXT_FONT, va="top", linespacing=1.45, gid="intro")  # fmt: skip
    return fig


#: The metrics page's heading, and what it says under its tables.
METRICS_HEADING = "Metrics of the replays"
METRICS_CAPTION = (
    "One row per metric with its unit, one column per replay and agent (the agents' metrics) "
    "or per replay (the team's). Tracking RMSE: against the demonstrations over their time; "
    "RMSE all: over the whole replay; goal error: at the end; formation error: each link in "
    "its own kind; tilt: of the links that are not pose links; \u2013: not measured."
)


def _table_cells(table: MetricsTable, team: bool) -> tuple[list[str], list[list[str]]]:
    """(header, rows) of the agents' table (team False) or the team's: metric, unit, then a
    column per (replay, agent) headed "replay\nagent", or per replay."""
    if team:
        head = [textwrap.fill(r, 16) for r in table.replays]
        rows = table.team_rows
    else:
        head = [textwrap.fill(r, 16) + "\n" + a for r, a in table.columns]
        rows = table.agent_rows
    return ["metric", "unit", *head], [[r.name, r.unit, *r.values] for r in rows]


@figures.styled
def metrics_figure(table: MetricsTable) -> Figure:
    """The metrics page: the agents' table, then the team's (when it has rows), each a row per
    metric; the font shrinks until the wider table fits the page's width."""
    parts = [_table_cells(table, team=False)]
    if table.team_rows:
        parts.append(_table_cells(table, team=True))
    chars = [
        [max(len(line) for cell in [head[c]] + [r[c] for r in rows] for line in cell.split("\n"))
         + 3 for c in range(len(head))]
        for head, rows in parts
    ]  # fmt: skip
    w = A4_LANDSCAPE[0]
    usable = w - 2 * PAGE_MARGIN
    font = min(TABLE_FONT, TABLE_FONT * usable / (max(sum(c) for c in chars) * TABLE_CHAR))
    char_in, row_in = TABLE_CHAR * font / TABLE_FONT, 1.6 * font / 72.0
    heights = [row_in * (max(h.count("\n") for h in head) + 1 + len(rows)) for head, rows in parts]
    caption = textwrap.wrap(METRICS_CAPTION, int(usable * CHARS_PER_INCH))
    body = HEADING_BAND + sum(heights) + 0.6 * len(parts) + LINE_HEIGHT * (len(caption) + 1)
    h = max(A4_LANDSCAPE[1], 2 * PAGE_MARGIN + body)
    fig = Figure(figsize=(w, h))
    fig.text(PAGE_MARGIN / w, 1 - PAGE_MARGIN / h, METRICS_HEADING, fontsize=13, weight="bold",
             va="top", gid="heading")  # fmt: skip
    top = PAGE_MARGIN + HEADING_BAND
    titles = ["Per agent", "Per team (its links)"]
    for (head, rows), widths, height, name in zip(parts, chars, heights, titles, strict=False):
        fig.text(PAGE_MARGIN / w, 1 - top / h, name, fontsize=9.5, weight="bold", va="top")
        top += 0.3
        box = (PAGE_MARGIN / w, 1 - (top + height) / h, sum(widths) * char_in / w, height / h)
        _draw_table(fig.add_axes(box), head, rows, widths, font)
        top += height + 0.3
    fig.text(PAGE_MARGIN / w, 1 - (top + LINE_HEIGHT) / h, "\n".join(caption),
             fontsize=TEXT_FONT, va="top", linespacing=1.45, gid="caption")  # fmt: skip
    return fig


def _draw_table(
    ax: Any, head: list[str], rows: list[list[str]], widths: list[int], font: float
) -> None:
    """A table filling ``ax``: ``head`` (bold, grey) over ``rows``; columns as wide as
    ``widths`` [characters]; the first two columns (metric, unit) left-aligned."""
    ax.axis("off")
    table = ax.table(cellText=rows or [[""] * len(head)], colLabels=head, cellLoc="right",
                     bbox=(0.0, 0.0, 1.0, 1.0))  # fmt: skip
    table.auto_set_font_size(False)
    table.set_fontsize(font)
    head_lines = max(h.count("\n") for h in head) + 1
    for (r, c), cell in table.get_celld().items():
        cell.set_width(widths[c] / sum(widths))
        cell.set_height(head_lines if r == 0 else 1.0)
        cell.set_linewidth(0.4)
        if r == 0:
            cell.set_facecolor("0.9")
            cell.set_text_props(weight="bold")
        if c < 2:
            cell.set_text_props(ha="left")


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
    table = metrics_table(labels, [r.metrics for r in runs], unit)
    data = _Replays(team, runs, labels, unit)
    pages: list[Page] = []
    notes = list(intro)
    for build in _PAGES:
        got = build(data)
        if isinstance(got, Page):
            pages.append(got)
        elif got is not None:
            notes.append(got)
    return Report(title, tuple(notes), table, tuple(pages))


def _forcing_page(d: _Replays) -> _PageOrNote:
    return Page(
        "Forcing term",
        "Training targets (eq. (3)), the trained mean with ± 2σ (predictive std, noise "
        "included) over the log-phase and over the phase, and an LWR fit on the same "
        "targets (cf. Fig. 1 of Fanger et al. 2016).",
        figures.forcing_figure([forcing_curves(a, lwr=True) for a in d.team.agents], unit=d.unit),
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
    """The report as a multi-page PDF: the summary page, the metrics page, then one page per
    figure with its heading above it and its caption below it (``framed``)."""
    buf = io.BytesIO()
    meta = dict(figures.METADATA["pdf"], Title=report.title)
    with mpl.rc_context(figures.STYLE), PdfPages(buf, metadata=meta) as pdf:
        pdf.savefig(summary_figure(report.title, report.intro))
        pdf.savefig(metrics_figure(report.metrics))
        for page in report.pages:
            with framed(page):
                pdf.savefig(page.figure)
    return buf.getvalue()


@contextlib.contextmanager
def framed(page: Page) -> Iterator[Figure]:
    """``page.figure`` as a PDF page, for as long as the context lasts: its title (the
    figure's suptitle, else the page's heading) bold at the top left, and the page's caption
    under the figure (wrapped to its width), both placed by the constrained layout so that
    nothing overlaps them; afterwards the figure is as it was (the HTML writes the heading
    and the caption as text)."""
    fig = page.figure
    w = float(fig.get_size_inches()[0])
    title = fig.get_suptitle()
    lines = textwrap.wrap(page.caption, int((w - 2 * PAGE_MARGIN) * CHARS_PER_INCH))
    left = PAGE_MARGIN / w
    fig.suptitle(title or page.heading, x=left, ha="left", fontsize=13, fontweight="bold")
    caption = fig.supxlabel("\n".join(lines), x=left, ha="left", ma="left",
                            fontsize=TEXT_FONT, linespacing=1.45)  # fmt: skip
    caption.set_visible(True)
    caption.set_in_layout(True)
    try:
        yield fig
    finally:
        caption.set_visible(False)
        caption.set_in_layout(False)
        rc = mpl.rcParams
        fig.suptitle(title, x=0.5, ha="center", fontsize=rc["figure.titlesize"],
                     fontweight=rc["figure.titleweight"])  # fmt: skip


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
        f"<h2>{e(METRICS_HEADING)}</h2>",
        *_html_tables(report.metrics),
        f"<p>{e(METRICS_CAPTION)}</p>",
    ]
    for page in report.pages:
        png = base64.b64encode(figures.figure_bytes(page.figure, "png", dpi)).decode("ascii")
        out += [
            f"<h2>{e(page.heading)}</h2>",
            f'<figure><img alt="{e(page.heading)}" src="data:image/png;base64,{png}">',
            f"<figcaption>{e(page.caption)}</figcaption></figure>",
        ]
    out.append("</body></html>")
    return "\n".join(out) + "\n"


def _html_tables(table: MetricsTable) -> list[str]:
    """The metrics as HTML tables, a row per metric: the agents' (a header row of replays, each
    over its agents' columns, and one of agents) and the team's (when it has rows)."""
    e = html.escape
    n = len(table.agents)
    out = [
        "<h3>Per agent</h3>",
        '<table class="metrics"><thead><tr><th rowspan="2">metric</th><th rowspan="2">unit</th>'
        + "".join(f'<th colspan="{n}">{e(r)}</th>' for r in table.replays)
        + "</tr><tr>"
        + "".join(f"<th>{e(a)}</th>" for _, a in table.columns)
        + "</tr></thead><tbody>",
        *_html_rows(table.agent_rows),
        "</tbody></table>",
    ]
    if table.team_rows:
        out += [
            "<h3>Per team (its links)</h3>",
            '<table class="metrics"><thead><tr><th>metric</th><th>unit</th>'
            + "".join(f"<th>{e(r)}</th>" for r in table.replays)
            + "</tr></thead><tbody>",
            *_html_rows(table.team_rows),
            "</tbody></table>",
        ]
    return out


def _html_rows(rows: Sequence[MetricRow]) -> list[str]:
    e = html.escape
    return [
        f'<tr><td class="name">{e(r.name)}</td><td class="name">{e(r.unit)}</td>'
        + "".join(f"<td>{e(v)}</td>" for v in r.values)
        + "</tr>"
        for r in rows
    ]
