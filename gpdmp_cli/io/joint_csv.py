"""Joint-space CSV recordings: gpdmp's joint CSV and the FRI CSV that pyfri writes.

Both are UTF-8 text (``.csv``, or gzip-compressed ``.csv.gz``, detected by content), comma-
separated, with a header row (names case-insensitive, surrounding spaces ignored); other
columns are ignored (their cells are not read), empty lines skipped.

- joint CSV (``format = "joint_csv"``): ``t`` [s]; ``q1..qN`` [rad], N the robot's joint count,
  in the robot's joint order; optionally the external joint torques ``tau_ext1..tau_extN``
  [N m], or the external tool force ``fx, fy, fz`` [N] in the world frame (used if both are
  given).
- FRI CSV (``format = "fri_csv"``, pyfri's ``collect_data``): ``time`` [s]; ``mp1..mpN``
  measured joint positions [rad]; optionally ``et1..etN`` external torques [N m]; ``index``,
  ``mt1..mtN`` (measured torque), ``dt`` and the rest are ignored.

The tool frame's orientation (unit quaternions) comes from the forward kinematics, like the
positions (``io.raw.tool_quaternions``). Repeated and out-of-order stamps are repaired
(:func:`gpdmp_cli.core.demos.streams.repair_stamps`).
A file is parsed by numpy's C reader; if that fails, by the csv module, row by row, to name
the line and column of the problem, never the file's text: ``arm.csv line 7, column 'q3'
(field 4): 3 character(s), not a number``
"""

from __future__ import annotations

import csv
import io
import re
import warnings
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from gpdmp_cli.errors import RecordingError
from gpdmp_cli.io.raw import (
    RawRecording,
    from_joint_angles,
    repaired_stream,
    require_robot,
    tool_quaternions,
)
from gpdmp_cli.io.recording import read_text

if TYPE_CHECKING:
    from gpdmp_cli.robot.models import RobotModel

_FORCE = ("fx", "fy", "fz")


def _header(p: Path, text: str) -> tuple[list[str], int]:
    """(header names, lower-cased and stripped; the header's line number, 1-based)."""
    start, number = 0, 1
    while start < len(text):
        end = text.find("\n", start)
        end = len(text) if end < 0 else end
        line = text[start:end]
        if line.strip():
            try:
                row = next(csv.reader([line]))
            except (csv.Error, StopIteration) as exc:
                raise RecordingError(f"{p} line {number}: not a valid CSV header: {exc}") from None
            return [h.strip().lower() for h in row], number
        start, number = end + 1, number + 1
    raise RecordingError(f"recording {p} is empty; expected a header row and data rows")


def _numbered(names: list[str], prefix: str) -> list[int]:
    """Column indices of prefix1..prefixN in order; [] if there is none. Raises on gaps."""
    pattern = re.compile(rf"{re.escape(prefix)}(\d+)")
    found = {int(m.group(1)): i for i, n in enumerate(names) if (m := pattern.fullmatch(n))}
    if not found:
        return []
    expected = list(range(1, len(found) + 1))
    if sorted(found) != expected:
        missing = sorted(set(range(1, max(found) + 1)) - set(found))
        raise RecordingError(
            f"columns {prefix}1..{prefix}{max(found)} are incomplete (no "
            f"{', '.join(f'{prefix}{k}' for k in missing[:3])}); number them {prefix}1, "
            f"{prefix}2, ... without gaps"
        )
    return [found[k] for k in expected]


def _slow_numbers(
    p: Path, text: str, header_line: int, cols: list[int], names: list[str]
) -> np.ndarray:
    """Row-by-row parse that names the line and column of the first problem."""
    rows: list[list[str]] = []
    lines: list[int] = []
    reader = csv.reader(io.StringIO(text, newline=""), strict=True)
    try:
        for row in reader:
            if reader.line_num <= header_line or not row or (len(row) == 1 and not row[0].strip()):
                continue
            rows.append(row)
            lines.append(reader.line_num)
    except csv.Error as exc:
        raise RecordingError(f"{p} line {reader.line_num}: not valid CSV: {exc}") from None
    if len(rows) < 2:
        raise RecordingError(
            f"{p}: {len(rows)} data row(s); a recording needs at least 2 rows below the header"
        )
    data = np.empty((len(rows), len(cols)))
    for r, row in enumerate(rows):
        if len(row) != len(names):
            raise RecordingError(
                f"{p} line {lines[r]}: {len(row)} field(s), but the header has {len(names)}; "
                "every row needs one value per header column"
            )
        for c, col in enumerate(cols):
            cell = row[col]
            try:
                data[r, c] = float(cell)
            except ValueError:
                what = "an empty cell is" if not cell.strip() else f"{len(cell)} character(s),"
                raise RecordingError(  # the cell's length, never its text (issue 24)
                    f"{p} line {lines[r]}, column {names[col]!r} (field {col + 1}): {what} not "
                    "a number"
                ) from None
            if not np.isfinite(data[r, c]):
                raise RecordingError(
                    f"{p} line {lines[r]}, column {names[col]!r} (field {col + 1}): "
                    f"{data[r, c]} (NaN and infinite values are not allowed); remove or fill "
                    "the missing samples"
                )
    return data


def read_columns(
    p: Path, text: str, header_line: int, names: list[str], cols: list[int]
) -> np.ndarray:
    """The numeric columns ``cols`` of a CSV text below its header -> (T, len(cols)) float64.

    Fast path: numpy's C reader over the whole table; anything unusual (a text column, a ragged
    row, a NaN, a blank line with spaces) falls back to :func:`_slow_numbers`, which either
    reads the table or raises the RecordingError naming line and column.
    """
    try:
        with warnings.catch_warnings():  # "input contained no data": the slow path says more
            warnings.simplefilter("ignore", UserWarning)
            data = np.loadtxt(
                io.StringIO(text, newline=""),
                delimiter=",",
                skiprows=header_line,
                comments=None,
                quotechar='"',
                ndmin=2,
                dtype=np.float64,
            )
    except (ValueError, TypeError, OverflowError):
        data = None
    if data is not None and data.shape[0] >= 2 and data.shape[1] == len(names):
        out = np.ascontiguousarray(data[:, cols])
        if np.all(np.isfinite(out)):
            return out
    return _slow_numbers(p, text, header_line, cols, names)


def read_joint_csv(
    path: str | Path, robot: RobotModel | None, *, fri: bool = False, detected: bool = False
) -> RawRecording:
    """Read a joint CSV (or, with ``fri``, an FRI CSV) recording; see the module docstring.

    robot: the agent's robot model (forward kinematics, Jacobians); None raises a
    RecordingError saying to add one. Returns a :class:`RawRecording` with t (T,) [s], tool
    positions x (T, 3) [m, world], force (T, 3) [N] or None, q (T, nq) [rad] and the tool
    frame's orientation quat (T, 4) (w, x, y, z; ``io.raw.tool_quaternions``).
    """
    p = Path(path)
    fmt = "fri_csv" if fri else "joint_csv"
    text = read_text(p)
    names, header_line = _header(p, text)
    time_col, q_prefix, tau_prefix = ("time", "mp", "et") if fri else ("t", "q", "tau_ext")
    try:
        qc, tc = _numbered(names, q_prefix), _numbered(names, tau_prefix)
    except RecordingError as exc:
        raise RecordingError(f"{p}: {exc}") from None
    expected = "time, mp1..mpN[, et1..etN]" if fri else "t, q1..qN[, tau_ext1..N | fx, fy, fz]"
    if time_col not in names or not qc:
        missing = time_col if time_col not in names else f"{q_prefix}1"
        raise RecordingError(
            f"{p} line {header_line}: no column {missing!r} among the header's {len(names)} "
            f"field(s); a {fmt} recording has columns {expected}"
        )
    rob = require_robot(robot, p, fmt)
    if len(qc) != rob.nq:
        raise RecordingError(
            f"{p}: {len(qc)} joint column(s) {q_prefix}1..{q_prefix}{len(qc)}, but robot "
            f"{rob.name} has {rob.nq} joints; record every joint or choose the right robot"
        )
    if tc and len(tc) != len(qc):
        raise RecordingError(
            f"{p}: {len(tc)} torque column(s) {tau_prefix}1..{tau_prefix}{len(tc)} for "
            f"{len(qc)} joints; give one external torque per joint"
        )
    fc = [names.index(c) for c in _FORCE if c in names] if not fri else []
    if fc and len(fc) != 3:
        raise RecordingError(f"{p}: force columns need all of fx, fy, fz (world frame, N)")
    notes = []
    if fc and tc:
        notes.append(f"force from columns fx, fy, fz; {tau_prefix}1..{len(tc)} not used")
        tc = []
    cols = [names.index(time_col), *qc, *tc, *fc]
    for n in [names[c] for c in cols if names.count(names[c]) > 1][:1]:
        raise RecordingError(f"{p} line {header_line}: column {n!r} appears twice in the header")
    data = read_columns(p, text, header_line, names, cols)
    keep, stream = repaired_stream(data[:, 0], "joint samples", str(p))
    data = data[keep]
    nq = rob.nq
    q = np.ascontiguousarray(data[:, 1 : 1 + nq])
    tau = np.ascontiguousarray(data[:, 1 + nq : 1 + 2 * nq]) if tc else None
    x, force = from_joint_angles(rob, q, p, [names[c] for c in qc], tau)
    source = ""
    if fc:
        force = np.ascontiguousarray(data[:, 1 + nq :])
        source = "columns fx, fy, fz"
    elif tc:
        source = (
            f"external joint torques {tau_prefix}1..{tau_prefix}{nq} through the Jacobian of "
            f"{rob.name}"
        )
    return RawRecording(
        t=np.ascontiguousarray(data[:, 0]),
        x=x,
        force=force,
        path=p,
        format=fmt,
        streams=(stream,),
        detected=detected,
        force_source=source,
        notes=tuple(notes),
        q=q,
        quat=tool_quaternions(rob, q),
    )
