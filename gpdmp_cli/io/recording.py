"""Reading raw Cartesian recordings: comma-separated text, one file per agent and demonstration.

Format (``.csv``, or the same gzip-compressed, ``.csv.gz``, detected by content):

- UTF-8 text (a byte-order mark is allowed), comma-separated, standard CSV quoting;
- a header row naming the columns (case-insensitive, surrounding spaces ignored);
- ``t``: time [s], increasing; a few repeated or out-of-order stamps (up to 5 % of the rows)
  are repaired as in the joint CSV (:func:`gpdmp_cli.core.demos.streams.repair_stamps`: sorted by
  time, the first row of each repeated stamp kept) and reported by ``gpdmp record``;
- positions ``x``, ``x,y`` or ``x,y,z`` [m, or any length unit used consistently];
- optional external force ``fx``, ``fx,fy`` or ``fx,fy,fz`` [N], or ``f`` for a 1-D force;
- any other column is ignored (its cells are not read); empty lines are skipped.

Every problem raises one :class:`RecordingError` that names the file and the 1-based line of
the file (or the column), e.g. ``left.csv line 7, column 'y': 'abc' is not a number``.
"""

from __future__ import annotations

import csv
import gzip
import io
import itertools
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gpdmp_cli.core.demos.demo import TimedPositions
from gpdmp_cli.errors import RecordingError
from gpdmp_cli.io.raw import StreamInfo, repaired_stream

POSITION_COLUMNS = ("x", "y", "z")
FORCE_COLUMNS = ("fx", "fy", "fz")
_EXPECTED = "expected columns t, x[, y[, z]] and optionally fx[, fy[, fz]] or f"


@dataclass(frozen=True, eq=False)
class CartesianRecording(TimedPositions):
    """One raw recording as read from a file.

    t: (T,) sample times [s], strictly increasing (not shifted to 0), after the stamp repair.
    x: (T, n) positions [m or the recording's unit], n in 1..3 (columns x[, y[, z]]).
    force: (T, k) external force [N] (columns fx[, fy[, fz]] or f), or None.
    path: the file it came from. stream: the rows as read ("samples") and their stamp repair.
    """

    t: np.ndarray
    x: np.ndarray
    force: np.ndarray | None
    path: Path
    stream: StreamInfo

    @property
    def n_samples(self) -> int:
        return int(self.t.shape[0])


def read_text(p: Path) -> str:
    """The text of recording ``p`` (UTF-8, optionally gzip-compressed); RecordingError if it
    is missing, unreadable or not UTF-8."""
    if not p.exists():
        raise RecordingError(f"recording file {p} does not exist")
    if not p.is_file():
        raise RecordingError(f"recording {p} is not a file")
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise RecordingError(f"cannot read recording {p}: {exc.strerror}") from None
    if raw[:2] == b"\x1f\x8b":
        try:
            raw = gzip.decompress(raw)
        except (OSError, EOFError, zlib.error) as exc:
            raise RecordingError(
                f"{p}: looks gzip-compressed but cannot be decompressed: {exc}"
            ) from None
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise RecordingError(
            f"{p}: not UTF-8 text (byte {exc.start}); save the recording as UTF-8 CSV"
        ) from None


def _is_number(cell: str) -> bool:
    try:
        float(cell)
    except ValueError:
        return False
    return True


def _columns(p: Path, header: list[str], line: int) -> tuple[int, list[int], list[int]]:
    """Header -> (index of t, indices of the position columns, indices of the force columns)."""
    names = [h.strip().lower() for h in header]
    if all(n == "" or _is_number(n) for n in names):
        raise RecordingError(
            f"{p} line {line}: no header row (the first line holds numbers); add a header such as "
            "t,x,y,z,fx,fy,fz"
        )
    index: dict[str, int] = {}
    for i, n in enumerate(names):
        if n in ("t", "f", *POSITION_COLUMNS, *FORCE_COLUMNS):
            if n in index:
                raise RecordingError(f"{p} line {line}: column {n!r} appears twice in the header")
            index[n] = i
    found = [n for n in names if n]
    hint = ""
    if len(names) == 1 and any(c in names[0] for c in ";\t|"):
        hint = "; the file must be comma-separated"
    for required in ("t", "x"):
        if required not in index:
            raise RecordingError(
                f"{p}: no column {required!r} in the header {found}; {_EXPECTED}{hint}"
            )

    def chain(cols: tuple[str, ...]) -> list[int]:
        present = [c for c in cols if c in index]
        for a, b in itertools.pairwise(cols):
            if b in index and a not in index:
                raise RecordingError(f"{p}: column {b!r} without column {a!r}; {_EXPECTED}")
        return [index[c] for c in present]

    pos = chain(POSITION_COLUMNS)
    frc = chain(FORCE_COLUMNS)
    if "f" in index:
        if frc:
            raise RecordingError(
                f"{p}: both column 'f' and column 'fx' are present; use 'f' for a 1-D force or "
                "fx[, fy[, fz]], not both"
            )
        frc = [index["f"]]
    return index["t"], pos, frc


def _first_bad_cell(
    p: Path, rows: list[list[str]], lines: list[int], cols: list[int], header: list[str]
) -> RecordingError:
    for r, row in enumerate(rows):
        for c in cols:
            try:
                np.float64(row[c])
            except (ValueError, TypeError, OverflowError):
                what = "an empty cell" if not row[c].strip() else f"{row[c][:40]!r}"
                return RecordingError(
                    f"{p} line {lines[r]}, column {header[c].strip()!r}: {what} is not a number"
                )
    return RecordingError(f"{p}: the columns {[header[c] for c in cols]} are not all numbers")


def read_cartesian_csv(path: str | Path) -> CartesianRecording:
    """Read one Cartesian recording (the format of the module docstring).

    Returns a :class:`CartesianRecording` with t (T,) [s], x (T, n), force (T, k) [N] or None.
    Raises RecordingError (naming the file, line and column) on any problem.
    """
    p = Path(path)
    text = read_text(p)
    if not text.strip():
        raise RecordingError(f"recording {p} is empty; expected a header row and data rows")
    rows: list[list[str]] = []
    lines: list[int] = []
    reader = csv.reader(io.StringIO(text, newline=""), strict=True)
    header: list[str] | None = None
    header_line = 0
    try:
        for row in reader:
            if not row or (len(row) == 1 and not row[0].strip()):
                continue  # an empty line
            if header is None:
                header, header_line = row, reader.line_num
                continue
            rows.append(row)
            lines.append(reader.line_num)
    except csv.Error as exc:
        raise RecordingError(f"{p} line {reader.line_num}: not valid CSV: {exc}") from None
    if header is None:  # not reached: the text has a non-blank line
        raise RecordingError(f"recording {p} is empty; expected a header row and data rows")
    i_t, i_x, i_f = _columns(p, header, header_line)
    if len(rows) < 2:
        raise RecordingError(
            f"{p}: {len(rows)} data row(s); a recording needs at least 2 rows below the header"
        )
    n_cols = len(header)
    lengths = np.fromiter(map(len, rows), dtype=np.int64, count=len(rows))
    bad = np.flatnonzero(lengths != n_cols)
    if bad.size:
        r = int(bad[0])
        raise RecordingError(
            f"{p} line {lines[r]}: {lengths[r]} field(s), but the header has {n_cols}; "
            "every row needs one value per header column"
        )
    cols = [i_t, *i_x, *i_f]
    selected = rows if cols == list(range(n_cols)) else [[row[c] for c in cols] for row in rows]
    try:
        data = np.array(selected, dtype=np.float64)
    except (ValueError, TypeError, OverflowError):
        raise _first_bad_cell(p, rows, lines, cols, header) from None
    finite = np.isfinite(data)
    if not finite.all():
        r, c = (int(v) for v in np.argwhere(~finite)[0])
        raise RecordingError(
            f"{p} line {lines[r]}, column {header[cols[c]].strip()!r}: {data[r, c]} "
            "(NaN and infinite values are not allowed); remove or fill the missing samples"
        )
    keep, stream = _repaired(p, data[:, 0], lines)
    data = data[keep]
    n = len(i_x)
    x = np.ascontiguousarray(data[:, 1 : 1 + n])
    force = np.ascontiguousarray(data[:, 1 + n :]) if i_f else None
    return CartesianRecording(
        t=np.ascontiguousarray(data[:, 0]), x=x, force=force, path=p, stream=stream
    )


def _repaired(p: Path, t: np.ndarray, lines: list[int]) -> tuple[np.ndarray, StreamInfo]:
    """The stamp repair of the joint CSV (``io.raw.repaired_stream``) on the time column t
    (T,) [s] of rows read from ``lines`` (1-based); a refusal names the first bad line."""
    try:
        return repaired_stream(t, "samples", str(p))
    except RecordingError as exc:
        # the first row whose stamp is not after all before it: a repeat or out of order
        r = int(np.argmax(t[1:] <= np.maximum.accumulate(t)[:-1])) + 1
        raise RecordingError(
            f"{exc} — line {lines[r]}: time t = {t[r]:.9g} s is not after t = "
            f"{t[r - 1]:.9g} s on line {lines[r - 1]}"
        ) from None
