"""The block-wise Cartesian CSV reader (``io.recording``, issue 24): the same arrays and the
same errors as reading the whole file at once, whatever block a row falls in — a bad cell, a
NaN, a short row, a repeated stamp in a late block name their own line — and no message
quotes the file's text. Blocks of 7 lines here, so that every case crosses block borders.
(Peak memory and time of a 5 M-row file: ``benchmarks/large_csv.py``.)"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_array_equal

from gpdmp_cli.errors import RecordingError
from gpdmp_cli.io import recording
from gpdmp_cli.io.recording import read_cartesian_csv

ROWS = 100


@pytest.fixture(autouse=True)
def small_blocks(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(recording, "BLOCK_LINES", 7)
    monkeypatch.setattr(recording, "FIRST_ROWS", 3)  # growth is exercised (gzip)


def _lines() -> list[str]:
    return ["t,x,y,fx"] + [f"{i / 100:.6f},{np.sin(i):.6f},{i},{0.5 * i:.3f}" for i in
                           range(ROWS)]  # fmt: skip


def _write(tmp_path: Path, lines: list[str], name: str = "rec.csv") -> Path:
    p = tmp_path / name
    p.write_text("\n".join(lines) + "\n")
    return p


@pytest.mark.parametrize("variant", ["plain", "blank lines", "crlf", "quotes", "gzip"])
def test_blocks_read_what_the_whole_file_holds(tmp_path: Path, variant: str) -> None:
    lines = _lines()
    ref = np.array([[float(v) for v in ln.split(",")] for ln in lines[1:]])
    if variant == "blank lines":
        lines = [*lines[:20], "", "   ", *lines[20:50], "", *lines[50:]]
    if variant == "quotes":
        lines[60] = ",".join(f'"{v}"' for v in lines[60].split(","))
    p = _write(tmp_path, lines)
    if variant == "crlf":
        p.write_bytes(p.read_bytes().replace(b"\n", b"\r\n"))
    if variant == "gzip":
        import gzip

        p = tmp_path / "rec.csv.gz"
        p.write_bytes(gzip.compress(("\n".join(lines) + "\n").encode()))
    rec = read_cartesian_csv(p)
    assert_array_equal(rec.t, ref[:, 0])
    assert_array_equal(rec.x, ref[:, 1:3])
    assert rec.force is not None
    assert_array_equal(rec.force, ref[:, 3:])
    assert rec.t.flags.c_contiguous and rec.x.flags.c_contiguous


SECRET = "s3cr3t-passw0rd"


@pytest.mark.parametrize(
    ("row", "cell", "match"),
    [
        (57, f"0.1,{SECRET},1,1", r"line 58, column 'x' \(field 2\): 15 character\(s\), not a "),
        (83, "0.8,nan,1,1", r"line 84, column 'x' \(field 2\): nan \(NaN"),
        (41, "0.4,1,1", r"line 42: 3 field\(s\), but the header has 4"),
    ],
)
def test_an_error_in_a_late_block_names_its_line(
    tmp_path: Path, row: int, cell: str, match: str
) -> None:
    lines = _lines()
    lines[row] = cell
    with pytest.raises(RecordingError, match=match) as info:
        read_cartesian_csv(_write(tmp_path, lines))
    assert SECRET not in str(info.value)


def test_the_header_is_described_not_quoted(tmp_path: Path) -> None:
    p = _write(tmp_path, [f"time,{SECRET}", "0,1", "1,2"])
    with pytest.raises(RecordingError, match=r"line 1: no column 't' among the header's 2 "
                       r"field\(s\)") as info:  # fmt: skip
        read_cartesian_csv(p)
    assert SECRET not in str(info.value)


def test_refused_stamps_in_a_late_block_name_their_lines(tmp_path: Path) -> None:
    lines = _lines()
    lines[52:] = [f"0.5,1,{i},1" for i in range(52, len(lines))]  # 48 % repeats: refused
    with pytest.raises(RecordingError, match=r"line 53: time t = 0\.5 s is not after t = "
                       r"0\.5 s on line 52"):  # fmt: skip
        read_cartesian_csv(_write(tmp_path, lines))
