"""The record workflow: raw recordings -> ``demos.h5`` (``gpdmp record``).

For each ``[[agent]]`` of the config and each of its recordings: read it in its format
(:func:`gpdmp_cli.io.sources.read_recording`: Cartesian CSV, joint CSV, FRI CSV, ROS bags,
HDF5; joint-space logs through the agent's robot model; an agent's robot name is checked for
every format, and tool positions beyond its reach are refused: :func:`check_in_reach`),
resample, smooth, differentiate, force-filter and trim it
(:func:`gpdmp_cli.core.demos.preprocess.process_recording_report`), then write every
demonstration at once (:func:`gpdmp_cli.io.demos.write_demos`, atomic: on any error the output
is not touched). Settings come from ``[record]``; command-line options override them.
``--report`` prints what the ingest did to each recording (:func:`ingest_report`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from gpdmp_cli.config import AgentConfig, Config, RecordConfig
from gpdmp_cli.core.demos.demo import Demonstration
from gpdmp_cli.core.demos.preprocess import ProcessReport, mean_rate, process_recording_report
from gpdmp_cli.errors import ConfigError, RecordingError
from gpdmp_cli.io.atomic import Output, OutputRun
from gpdmp_cli.io.demos import write_demos
from gpdmp_cli.io.raw import RawRecording
from gpdmp_cli.io.sources import read_recording

if TYPE_CHECKING:
    from gpdmp_cli.robot.models import RobotModel


def with_record_overrides(
    cfg: Config, rate: float | None, force_threshold: float | None, smooth_window: float | None
) -> Config:
    """CLI option > config file > defaults, for the [record] settings."""
    changes: dict[str, Any] = {
        k: v
        for k, v in (
            ("rate", rate),
            ("force_threshold", force_threshold),
            ("smooth_window", smooth_window),
        )
        if v is not None
    }
    if not changes:
        return cfg
    try:
        record = dataclasses.replace(cfg.record, **changes)
    except ConfigError as exc:
        raise ConfigError(f"command-line option: {exc}") from None
    return dataclasses.replace(cfg, record=record)


@dataclass(frozen=True, eq=False)
class Ingested:
    """One recording through ``gpdmp record``: as read, as processed, and the report."""

    raw: RawRecording
    demo: Demonstration
    report: ProcessReport


def _robot(agent: AgentConfig) -> RobotModel | None:
    if agent.robot is None:
        return None
    from gpdmp_cli.robot.models import load_robot

    try:
        return load_robot(agent.robot, agent.base, agent.tool)
    except ConfigError as exc:
        raise ConfigError(f"agent {agent.name!r}: {exc}") from None


#: Tool positions are refused farther than REACH_MARGIN x R from the arm's base (R: its reach
#: bound, ``robot.reach``; no tool point is farther than R) or with an extent (the largest
#: range of a coordinate) above REACH_MARGIN x R (no two tool points are 2 R apart). Exp 1, 2:
#: farthest 0.80 / 0.85 m, extent 0.40 m against 2.36 m for the kuka_lwr4; a recording in
#: millimetres is ~1000x too large.
REACH_MARGIN = 2.0


def check_in_reach(x: np.ndarray, robot: RobotModel, source: str) -> None:
    """Refuse tool positions x (T, n) [m, world] that no configuration of ``robot`` reaches
    (see REACH_MARGIN). Raises RecordingError that names ``source``: "look like millimetres"
    when the extent is too large and would fit divided by 1000, else what to check."""
    from gpdmp_cli.robot.reach import tool_reach

    rows = x[np.all(np.isfinite(x), axis=1)]
    if rows.shape[0] == 0:
        return  # nothing to measure; the processing refuses non-finite positions
    reach = tool_reach(robot)
    limit = REACH_MARGIN * reach
    base = robot.T_world_base.translation[: rows.shape[1]]
    far = float(np.max(np.linalg.norm(rows - base, axis=1)))
    extent = float(np.max(np.ptp(rows, axis=0)))
    why = f"{REACH_MARGIN:g} x the {robot.name}'s reach of {reach:.4g} m"
    if extent > limit:
        if extent / 1000.0 <= limit and far / 1000.0 <= limit:
            head, fix = "positions look like millimetres", "convert them to metres"
        else:
            head, fix = "positions are far beyond the arm's reach", "check their unit (metres)"
        raise RecordingError(
            f"{source}: {head} (extent {extent:.4g} > {limit:.4g} m, {why}); {fix}"
        )
    if far > limit:
        where = ", ".join(f"{v:g}" for v in base)
        raise RecordingError(
            f"{source}: positions are beyond the arm's reach (farthest {far:.4g} m from its base "
            f"at [{where}] > {limit:.4g} m, {why}); check the agent's base and that the "
            "positions are world coordinates in metres"
        )


def ingest(cfg: Config) -> dict[str, list[Ingested]]:
    """Read and process every recording of ``cfg`` (agent name -> one Ingested per recording,
    in order); check the position dimensions agree. Raises RecordingError or ConfigError."""
    out: dict[str, list[Ingested]] = {}
    for agent in cfg.agents:
        if not agent.recording:
            raise RecordingError(
                f'agent {agent.name!r} has no recording; add recording = "file.csv" (or a list '
                f"of files) to its [[agent]] table in {cfg.path}"
            )
        # every format, Cartesian CSV too: the name is checked and the reach is the model's
        robot = _robot(agent)
        items: list[Ingested] = []
        for path in agent.recording:
            try:
                raw = read_recording(path, agent, robot)
                if robot is not None:
                    check_in_reach(raw.x, robot, str(path))
                demo, rep = process_recording_report(
                    raw.t, raw.x, raw.force, cfg.record, source=str(path), quat=raw.quat
                )
            except RecordingError as exc:
                raise RecordingError(f"agent {agent.name!r}: {exc}") from None
            if items and demo.n_dims != items[0].demo.n_dims:
                first = items[0].raw.path
                raise RecordingError(
                    f"agent {agent.name!r}: {path.name} has {demo.n_dims} position column(s) "
                    f"but {first.name} has {items[0].demo.n_dims}; all demonstrations of an "
                    "agent need the same columns x[, y[, z]]"
                )
            items.append(Ingested(raw, demo, rep))
        out[agent.name] = items
    names = list(out)
    dims = {name: items[0].demo.n_dims for name, items in out.items()}
    for name in names[1:]:
        if dims[name] != dims[names[0]]:
            raise RecordingError(
                f"agent {name!r} has {dims[name]}-D positions but agent {names[0]!r} has "
                f"{dims[names[0]]}-D; cooperating agents share one position space, so every "
                "recording needs the same columns x[, y[, z]]"
            )
    return out


def _summary(cfg: Config, done: dict[str, list[Ingested]]) -> str:
    header = ("file", "samples", "span [s]", "recorded [Hz]", "resampled [Hz]", "training samples")
    lines = []
    notes = []
    for name, items in done.items():
        n = len(items)
        lines.append(
            f"agent {name}: {n} demonstration{'s' if n != 1 else ''}, {items[0].demo.n_dims}-D"
        )
        table = [header]
        for it in items:
            rec, demo = it.raw, it.demo
            kept = int(demo.mask.sum())
            T = demo.t.shape[0]
            table.append(
                (
                    rec.path.name,
                    f"{rec.n_samples}",
                    f"{rec.duration:.3f}",
                    f"{mean_rate(rec.t):.4g}",
                    f"{mean_rate(demo.t):.4g}" if it.report.rate is not None else "not resampled",
                    f"{kept} of {T} ({100.0 * kept / T:.1f}%)",
                )
            )
            fixes = [f"{s.name}: {s.repair.describe()}" for s in rec.streams if s.repair.repaired]
            if fixes:
                notes.append(f"note: {rec.path.name}: " + "; ".join(fixes) + " (see --report)")
        widths = [max(len(row[j]) for row in table) for j in range(len(header))]
        for row in table:
            cells = [row[0].ljust(widths[0])] + [
                c.rjust(w) for c, w in zip(row[1:], widths[1:], strict=True)
            ]
            lines.append("  " + "  ".join(cells))
    return "\n".join(lines + notes)


def _span(a: float, b: float) -> str:
    return f"[{a:.3f}, {b:.3f}] s"


def _report_rows(rc: RecordConfig, it: Ingested, unit: str = "units") -> list[tuple[str, str]]:
    """The report's rows of one recording; ``unit``: its positions' unit ("m" for an arm)."""
    raw, rep, demo = it.raw, it.report, it.demo
    t0 = float(raw.t[0])
    rows = [
        ("format", f"{raw.format} ({'detected' if raw.detected else 'from the config'})"),
        ("read", f"{raw.n_samples} samples, {_span(t0, float(raw.t[-1]))} ({raw.duration:.3f} s)"),
    ]
    if raw.format == "rosbag":
        rows[-1] = (rows[-1][0], rows[-1][1] + ", times from the first joint stamp")
    for s in raw.streams:
        rows.append(("stream", f"{s.name}: {s.n_samples} samples at {s.rate:.4g} Hz"))
    rows.append(("force", raw.force_source or "none: every sample is a training sample"))
    for s in raw.streams:
        rows.append(("repairs", f"{s.name}: {s.repair.describe()}"))
    if len(raw.streams) > 1:
        outside = ""
        if raw.n_outside:
            outside = f", {raw.n_outside} joint samples outside its span dropped"
        rows.append(
            ("merged", f"{raw.streams[1].name} interpolated onto {raw.t.shape[0]} stamps{outside}")
        )
    if rep.rate is None:
        rows.append(("resampled", f"no, kept as recorded ({rep.rate_in:.4g} Hz)"))
    else:
        rows.append(("resampled", f"to {rep.rate:.4g} Hz (recorded {rep.rate_in:.4g} Hz)"))
    detail = (rep.route_detail or "").replace(" unit/s^2", f" {unit}/s^2")
    if rep.derivative == "auto" and rep.route == "central":
        what = f"{detail}; no smoothing"
    elif rep.derivative == "auto":
        noise = ", ".join(f"{v:.3g}" for v in rep.noise_std or ())
        scale = ", ".join(f"{v:.3g}" for v in rep.time_scale or ())
        what = f"{detail}; noise std {noise} {unit}, time scale {scale} s per dimension"
    elif rep.derivative == "savgol":
        what = f"Savitzky-Golay, window {rep.window} samples, order {rc.savgol_order}"
    else:
        smooth = f"moving average of {rep.window} samples" if rep.window > 1 else "no smoothing"
        what = f"central differences, {smooth}"
    rows.append(("derivative", what))
    if rep.trimmed is None:
        rows.append(("idle trim", "off"))
    else:
        a, b = rep.trimmed
        kept = _span(t0 + rep.t_offset, t0 + rep.t_offset + demo.duration)
        rows.append(("idle trim", f"{a:.3f} s at the start, {b:.3f} s at the end; kept {kept}"))
    if demo.force is None:
        rows.append(("force filter", "none (no force recorded)"))
    else:
        rule = f"threshold {rc.force_threshold:g} N, hysteresis {rc.hysteresis:g} N"
        if rc.min_segment > 0:
            rule += f", min_segment {rc.min_segment:g} s"
        rows.append(("force filter", rule))
        segs = rep.segments
        shown = ", ".join(_span(t0 + a, t0 + b) for a, b in segs[:6])
        more = f", ... ({len(segs) - 6} more)" if len(segs) > 6 else ""
        dropped = f"; {rep.n_short} shorter dropped" if rep.n_short else ""
        rows.append(("segments", f"{len(segs)}: {shown}{more}{dropped}"))
    pct = 100.0 * rep.n_training / rep.n_out
    rows.append(("training", f"{rep.n_training} of {rep.n_out} samples ({pct:.1f}%)"))
    for note in (*raw.notes, *rep.notes):
        rows.append(("note", note))
    return rows


def ingest_report(cfg: Config, done: dict[str, list[Ingested]]) -> str:
    """What the ingest did, per agent and demonstration (``gpdmp record --report``). Times are
    the recording's own (bags: from the first joint stamp)."""
    out = []
    for name, items in done.items():
        for k, it in enumerate(items):
            out.append("")
            out.append(f"agent {name}, demonstration {k + 1} of {len(items)}: {it.raw.path}")
            agent = next(a for a in cfg.agents if a.name == name)
            rows = _report_rows(cfg.record, it, "m" if agent.robot is not None else "units")
            width = max(len(key) for key, _ in rows)
            out.extend(f"  {key.ljust(width)}  {text}" for key, text in rows)
    return "\n".join(out)


def _quiet(_line: str) -> None:
    """An echo that drops every line."""


def record_files(
    cfg: Config,
    output: Path,
    echo: Callable[[str], None] = _quiet,
    *,
    report: bool = False,
    force: bool = False,
) -> dict[str, list[Demonstration]]:
    """Process every recording of ``cfg``, write ``output`` (demos.h5) atomically, and ``echo``
    the per-demonstration summary (and, with ``report``, :func:`ingest_report`). Returns agent
    name -> demonstrations, in agent order.

    Raises RecordingError (bad recording, tool positions out of the arm's reach, e.g. in
    millimetres, nothing left after filtering, mismatched dimensions),
    ConfigError (unknown robot) or OutputError (``io.atomic``: the output cannot be written
    there; checked first) before anything is written. force: replace a read-only output.
    """
    inputs = {f"recording {r}": r for a in cfg.agents for r in a.recording}
    if cfg.path is not None:
        inputs["config"] = cfg.path
    run = OutputRun([Output("--output", output)], inputs, force)
    done = ingest(cfg)
    demos = {name: [it.demo for it in items] for name, items in done.items()}
    with run:
        write_demos(output, demos, cfg)
    echo(_summary(cfg, done))
    if report:
        echo(ingest_report(cfg, done))
    n_demos = sum(len(ds) for ds in demos.values())
    echo(f"wrote {output}: {len(demos)} agent(s), {n_demos} demonstration(s)")
    return demos
