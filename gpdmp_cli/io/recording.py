"""Reading raw Cartesian recordings: comma-separated text, one file per agent and demonstration.

Format (``.csv``, or the same gzip-compressed, ``.csv.gz``, detected by content):

- UTF-8 text (a byte-order mark is allowed), comma-separated, standard CSV quoting;
- a header row naming the columns (case-insensitive, surrounding spaces ignored);
- ``t``: time [s], increasing; a few repeated or out-of-order stamps (up to 5 % of the rows)
  are repaired as in the joint CSV (:func:`gpdmp_cli.core.demos.streams.repair_stamps`: sorted by
  time, the first row of each repeated stamp kept) and reported by ``gpdmp record``;
- positions ``x``, ``x,y`` or ``x,y,z`` [m, or any length unit used consistently];
- optional external force ``fx``, ``fx,fy`` or ``fx,fy,fz`` [N], or ``f`` for a 1-D force;
- optional orientation ``qw,qx,qy,qz``: all four or none, a quaternion of the tool in the world
  frame (w the scalar part), any sign and norm (normalised on reading; the series is made
  sign-continuous, ``core.demos.quaternion``); a zero one (norm below ``MIN_NORM``) is an
  error, as is a NaN or non-numeric cell;
- any other column is ignored (its cells are not read); empty lines are skipped.

Every problem raises one :class:`RecordingError` that names the file and the 1-based line of
the file (or the column), e.g. ``left.csv line 7, column 'y' (field 3): not a number``; it
never quotes the file's text (a header or a cell), only gpdmp's own column names and counts.

The file is read in blocks of ``BLOCK_LINES`` lines into arrays allocated for the whole file
(estimated from its size, grown by half when short): the memory is that of the arrays kept,
32 bytes a row for t,x,y,z — 1.6x the text of a ``%.6f`` file — plus one block. A block
without quotes or blank lines is parsed by ``np.loadtxt``; any other block, and any block in
which something is wrong, by the csv module, row by row, for the exact line of the problem.
"""

from __future__ import annotations

import contextlib
import csv
import gzip
import io
import itertools
import os
import zlib
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import IO, cast

import numpy as np

from gpdmp_cli.core.demos.demo import TimedPositions
from gpdmp_cli.core.demos.quaternion import MIN_NORM, normalised, sign_continuous
from gpdmp_cli.errors import RecordingError
from gpdmp_cli.io.raw import StreamInfo, repaired_stream

POSITION_COLUMNS = ("x", "y", "z")
FORCE_COLUMNS = ("fx", "fy", "fz")
QUAT_COLUMNS = ("qw", "qx", "qy", "qz")
_EXPECTED = "expected columns t, x[, y[, z]] and optionally fx[, fy[, fz]] or f"
#: Lines parsed at a time (~2-4 MB of text; the block is the reader's only temporary).
BLOCK_LINES = 65536
#: Rows allocated before the size of a compressed file is known (grown by half when short).
FIRST_ROWS = 1 << 20
_BOM = b"\xef\xbb\xbf"


@dataclass(frozen=True, eq=False)
class CartesianRecording(TimedPositions):
    """One raw recording as read from a file.

    t: (T,) sample times [s], strictly increasing (not shifted to 0), after the stamp repair.
    x: (T, n) positions [m or the recording's unit], n in 1..3 (columns x[, y[, z]]).
    force: (T, k) external force [N] (columns fx[, fy[, fz]] or f), or None.
    quat: (T, 4) unit quaternions (w, x, y, z) of the tool in the world, sign-continuous
    (columns qw, qx, qy, qz), or None. path: the file it came from. stream: the rows as read
    ("samples") and their stamp repair.
    """

    t: np.ndarray
    x: np.ndarray
    force: np.ndarray | None
    path: Path
    stream: StreamInfo
    quat: np.ndarray | None = None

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


def _columns(p: Path, header: list[str], line: int) -> tuple[int, list[int], list[int], list[int]]:
    """Header -> (index of t, indices of the position columns, of the force columns, of the
    quaternion columns qw, qx, qy, qz: all four or [])."""
    names = [h.strip().lower() for h in header]
    if all(n == "" or _is_number(n) for n in names):
        raise RecordingError(
            f"{p} line {line}: no header row (the first line holds numbers); add a header such as "
            "t,x,y,z,fx,fy,fz"
        )
    index: dict[str, int] = {}
    for i, n in enumerate(names):
        if n in ("t", "f", *POSITION_COLUMNS, *FORCE_COLUMNS, *QUAT_COLUMNS):
            if n in index:
                raise RecordingError(f"{p} line {line}: column {n!r} appears twice in the header")
            index[n] = i
    hint = ""
    if len(names) == 1 and any(c in names[0] for c in ";\t|"):
        hint = "; the file must be comma-separated"
    for required in ("t", "x"):
        if required not in index:
            raise RecordingError(
                f"{p} line {line}: no column {required!r} among the header's {len(names)} "
                f"field(s); {_EXPECTED}{hint}"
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
    quat = [index[c] for c in QUAT_COLUMNS if c in index]
    if quat and len(quat) != len(QUAT_COLUMNS):
        missing = [c for c in QUAT_COLUMNS if c not in index]
        raise RecordingError(
            f"{p} line {line}: orientation column(s) {', '.join(missing)} missing (the header "
            f"has {4 - len(missing)} of qw, qx, qy, qz); give all four (a unit quaternion of the "
            "tool in the world frame) or none"
        )
    return index["t"], pos, frc, quat


def _name(header: list[str], c: int) -> str:
    """Column ``c`` as gpdmp names it (one of its own column names, and the field number)."""
    return f"column {header[c].strip().lower()!r} (field {c + 1})"


def _first_bad_cell(
    p: Path, rows: list[list[str]], lines: list[int], cols: list[int], header: list[str]
) -> RecordingError:
    for r, row in enumerate(rows):
        for c in cols:
            try:
                np.float64(row[c])
            except (ValueError, TypeError, OverflowError):
                what = "an empty cell is" if not row[c].strip() else f"{len(row[c])} character(s),"
                return RecordingError(
                    f"{p} line {lines[r]}, {_name(header, c)}: {what} not a number"
                )
    return RecordingError(f"{p}: the columns {[_name(header, c) for c in cols]} are not all "
                          "numbers")  # fmt: skip


class _Columns:
    """The arrays a recording is read into: t (cap,), x (cap, n), force (cap, k) or None,
    quat (cap, 4) or None, ``size`` rows filled; grown by half when a block does not fit."""

    def __init__(self, cap: int, n: int, k: int, quat: bool = False) -> None:
        self.size = 0
        self.t = np.empty(cap)
        self.x = np.empty((cap, n))
        self.force = np.empty((cap, k)) if k else None
        self.quat = np.empty((cap, 4)) if quat else None

    def append(self, block: np.ndarray) -> None:
        """Rows (B, 1 + n + k [+ 4]): t, the positions, the force, the quaternion."""
        end = self.size + block.shape[0]
        if end > self.t.shape[0]:
            cap = max(end, self.t.shape[0] + self.t.shape[0] // 2)
            self.t = np.resize(self.t, cap)  # a copy: the old arrays are freed at once
            self.x = np.resize(self.x, (cap, self.x.shape[1]))
            if self.force is not None:
                self.force = np.resize(self.force, (cap, self.force.shape[1]))
            if self.quat is not None:
                self.quat = np.resize(self.quat, (cap, 4))
        n = self.x.shape[1]
        k = 0 if self.force is None else self.force.shape[1]
        self.t[self.size : end] = block[:, 0]
        self.x[self.size : end] = block[:, 1 : 1 + n]
        if self.force is not None:
            self.force[self.size : end] = block[:, 1 + n : 1 + n + k]
        if self.quat is not None:
            self.quat[self.size : end] = block[:, 1 + n + k :]
        self.size = end

    def trimmed(
        self,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None]:
        """(t, x, force, quat) of the rows filled (copies only if more than 10 % is spare)."""
        n, spare = self.size, self.t.shape[0] > 1.1 * self.size

        def cut(a: np.ndarray) -> np.ndarray:
            return a[:n].copy() if spare else a[:n]

        return (
            cut(self.t),
            cut(self.x),
            None if self.force is None else cut(self.force),
            None if self.quat is None else cut(self.quat),
        )


def _open(p: Path) -> IO[bytes]:
    """The bytes of recording ``p`` (gzip-compressed ones decompressed as they are read);
    RecordingError if it is missing or unreadable."""
    if not p.exists():
        raise RecordingError(f"recording file {p} does not exist")
    if not p.is_file():
        raise RecordingError(f"recording {p} is not a file")
    try:
        with open(p, "rb") as head:
            gz = head.read(2) == b"\x1f\x8b"
        return cast(IO[bytes], gzip.open(p, "rb") if gz else open(p, "rb"))  # caller closes
    except OSError as exc:
        raise RecordingError(f"cannot read recording {p}: {exc.strerror}") from None


def _blocks(p: Path, fh: IO[bytes]) -> Iterator[tuple[int, list[str]]]:
    """(1-based number of the first line, up to BLOCK_LINES lines of text) of ``fh``."""
    first, offset = 1, 0
    while True:
        try:
            raw = list(itertools.islice(fh, BLOCK_LINES))
        except (OSError, EOFError, zlib.error) as exc:
            if isinstance(fh, gzip.GzipFile):
                raise RecordingError(
                    f"{p}: looks gzip-compressed but cannot be decompressed: {exc}"
                ) from None
            raise RecordingError(f"cannot read recording {p}: {exc}") from None
        if not raw:
            return
        if first == 1 and raw[0].startswith(_BOM):
            raw[0] = raw[0][len(_BOM) :]
            offset += len(_BOM)
        try:
            lines = [ln.decode("utf-8") for ln in raw]
        except UnicodeDecodeError:
            at = offset
            for ln in raw:
                try:
                    ln.decode("utf-8")
                except UnicodeDecodeError as exc:
                    at += exc.start
                    break
                at += len(ln)
            raise RecordingError(
                f"{p}: not UTF-8 text (byte {at}); save the recording as UTF-8 CSV"
            ) from None
        yield first, lines
        first += len(lines)
        offset += sum(map(len, raw))


def _rows(p: Path, text: str, first: int) -> tuple[list[list[str]], list[int]]:
    """The non-empty CSV rows of ``text`` (starting at line ``first``) and their lines."""
    rows: list[list[str]] = []
    lines: list[int] = []
    reader = csv.reader(io.StringIO(text, newline=""), strict=True)
    try:
        for row in reader:
            if not row or (len(row) == 1 and not row[0].strip()):
                continue  # an empty line
            rows.append(row)
            lines.append(first - 1 + reader.line_num)
    except csv.Error as exc:
        raise RecordingError(
            f"{p} line {first - 1 + reader.line_num}: not valid CSV: {exc}"
        ) from None
    return rows, lines


def _parse(p: Path, text: str, first: int, header: list[str], cols: list[int]) -> np.ndarray:
    """Rows of ``text`` (from line ``first``) -> (B, len(cols)) float64, every value finite;
    RecordingError naming the line and column of the first problem."""
    return _parse_rows(p, *_rows(p, text, first), header, cols)


def _parse_rows(
    p: Path, rows: list[list[str]], lines: list[int], header: list[str], cols: list[int]
) -> np.ndarray:
    """``_parse`` of rows already split (``_rows``)."""
    n_cols = len(header)
    for r, row in enumerate(rows):
        if len(row) != n_cols:
            raise RecordingError(
                f"{p} line {lines[r]}: {len(row)} field(s), but the header has {n_cols}; "
                "every row needs one value per header column"
            )
    try:
        data = np.array([[row[c] for c in cols] for row in rows], dtype=np.float64)
    except (ValueError, TypeError, OverflowError):
        raise _first_bad_cell(p, rows, lines, cols, header) from None
    data = data.reshape(len(rows), len(cols))
    finite = np.isfinite(data)
    if not finite.all():
        r, c = (int(v) for v in np.argwhere(~finite)[0])
        raise RecordingError(
            f"{p} line {lines[r]}, {_name(header, cols[c])}: {data[r, c]} "
            "(NaN and infinite values are not allowed); remove or fill the missing samples"
        )
    return data


def _fast(lines: list[str], n_cols: int, cols: list[int]) -> np.ndarray | None:
    """``lines`` (no quotes, no blank line) parsed by numpy, or None if anything is unusual
    (then ``_parse`` reads them and finds the problem)."""
    try:
        data = np.loadtxt(lines, delimiter=",", comments=None, usecols=cols, ndmin=2,
                          dtype=np.float64, quotechar=None)  # fmt: skip
        if lines[0].count(",") + 1 != n_cols or lines[-1].count(",") + 1 != n_cols:
            return None  # numpy checks that rows agree with each other, not with the header
    except ValueError:
        return None
    return data if np.isfinite(data).all() else None


def _row_line(p: Path, row: int, header_line: int) -> int:
    """The line of data row ``row`` (0-based, in file order): the file read once more."""
    with contextlib.closing(_open(p)) as fh:
        seen = 0
        for first, lines in _blocks(p, fh):
            _, numbers = _rows(p, "".join(lines), first)
            numbers = [n for n in numbers if n > header_line]
            if seen + len(numbers) > row:
                return numbers[row - seen]
            seen += len(numbers)
    return header_line + 1 + row  # not reached


def read_cartesian_csv(path: str | Path) -> CartesianRecording:
    """Read one Cartesian recording (the format of the module docstring).

    Returns a :class:`CartesianRecording` with t (T,) [s], x (T, n), force (T, k) [N] or None.
    Raises RecordingError (naming the file, line and column) on any problem.
    """
    p = Path(path)
    with contextlib.closing(_open(p)) as fh:
        blocks = _blocks(p, fh)
        header: list[str] | None = None
        header_line = 0
        rest: tuple[int, list[str]] | None = None
        whole: list[list[str]] | None = None  # a file whose lines end in "\r" only: its rows
        for first, lines in blocks:
            for k, line in enumerate(lines):
                if line.strip():
                    rows, numbers = _rows(p, line, first + k)
                    if len(rows) > 1:  # "\r" line ends: the csv module reads it all at once
                        text = "".join(lines[k:]) + "".join("".join(m) for _f, m in blocks)
                        whole, numbers = _rows(p, text, first + k)
                    header, header_line = whole[0] if whole else rows[0], numbers[0]
                    rest = (first + k + 1, lines[k + 1 :])
                    break
            if header is not None:
                break
        if header is None or rest is None:
            raise RecordingError(f"recording {p} is empty; expected a header row and data rows")
        i_t, i_x, i_f, i_q = _columns(p, header, header_line)
        cols = [i_t, *i_x, *i_f, *i_q]
        if whole is not None:
            rest = (0, [])
            data = _parse_rows(p, whole[1:], numbers[1:], header, cols) if len(whole) > 1 else None
        size = os.fstat(fh.fileno()).st_size if not isinstance(fh, gzip.GzipFile) else 0
        per_row = max(sum(map(len, rest[1][:1000])) / max(len(rest[1][:1000]), 1), 1.0)
        cap = int(size / per_row * 1.02) + 16 if size else FIRST_ROWS
        out = _Columns(cap, len(i_x), len(i_f), bool(i_q))

        def add(block: np.ndarray) -> None:
            if i_q:
                _check_quaternions(p, block[:, -4:], out.size, header, i_q, header_line)
            out.append(block)

        if whole is not None and data is not None:
            add(data)
        for first, lines in itertools.chain([rest], blocks):
            if not lines:
                continue
            text = "".join(lines)
            if '"' in text:  # quoted cells may span lines (and blocks): the csv module, at once
                tail = text + "".join("".join(more) for _f, more in blocks)
                add(_parse(p, tail, first, header, cols))
                break
            kept = [ln for ln in lines if ln.strip()]
            data = _fast(kept, len(header), cols) if kept else None
            if data is None:
                data = _parse(p, text, first, header, cols)
            add(data)
    if out.size < 2:
        raise RecordingError(
            f"{p}: {out.size} data row(s); a recording needs at least 2 rows below the header"
        )
    t, x, force, quat = out.trimmed()
    keep, stream = _repaired(p, t, header_line)
    if keep.shape[0] != t.shape[0] or not np.all(keep[1:] > keep[:-1]):  # else: all, in order
        t, x = t[keep], x[keep]
        force = force[keep] if force is not None else None
        quat = quat[keep] if quat is not None else None
    if quat is not None:  # every norm checked >= MIN_NORM: normalised cannot fail
        quat = sign_continuous(normalised(quat, str(p)))
    return CartesianRecording(t=t, x=x, force=force, path=p, stream=stream, quat=quat)


def _check_quaternions(
    p: Path, q: np.ndarray, before: int, header: list[str], cols: list[int], header_line: int
) -> None:
    """RecordingError naming the line of the first zero quaternion among the rows q (B, 4)
    (finite, as parsed) of one block, ``before`` data rows after the header."""
    norm = np.sqrt(np.einsum("ij,ij->i", q, q))
    bad = np.flatnonzero(norm < MIN_NORM)
    if bad.size:
        r = int(bad[0])
        names = ", ".join(repr(header[c].strip().lower()) for c in cols)
        fields = ", ".join(str(c + 1) for c in cols)
        raise RecordingError(
            f"{p} line {_row_line(p, before + r, header_line)}, columns {names} (fields "
            f"{fields}): a zero quaternion (norm {norm[r]:.3g} < {MIN_NORM:g}) has no "
            "orientation; give a unit quaternion (qw, qx, qy, qz) of the tool in every row"
        )


def _repaired(p: Path, t: np.ndarray, header_line: int) -> tuple[np.ndarray, StreamInfo]:
    """The stamp repair of the joint CSV (``io.raw.repaired_stream``) on the time column t
    (T,) [s] of the data rows below ``header_line``; a refusal names the first bad line."""
    try:
        return repaired_stream(t, "samples", str(p))
    except RecordingError as exc:
        # the first row whose stamp is not after all before it: a repeat or out of order
        r = int(np.argmax(t[1:] <= np.maximum.accumulate(t)[:-1])) + 1
        raise RecordingError(
            f"{exc} — line {_row_line(p, r, header_line)}: time t = {t[r]:.9g} s is not after "
            f"t = {t[r - 1]:.9g} s on line {_row_line(p, r - 1, header_line)}"
        ) from None
