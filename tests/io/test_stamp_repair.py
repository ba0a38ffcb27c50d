"""Issue 12, item 10: the Cartesian CSV and the joint CSV treat bad time stamps alike.

One repeated stamp (the first row kept) and one swapped pair (sorted into place) are repaired
and reported by both readers (``core.demos.streams.repair_stamps``); more than 5 % of bad stamps is
refused with one line that names the file and the share; ``gpdmp record`` prints the repair
as a note.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_array_equal
from typer.testing import CliRunner

from gpdmp_cli.cli.app import app
from gpdmp_cli.core.demos.streams import MAX_BAD_FRACTION, StampRepair
from gpdmp_cli.errors import RecordingError
from gpdmp_cli.io.joint_csv import read_joint_csv
from gpdmp_cli.io.recording import read_cartesian_csv
from gpdmp_cli.robot.models import load_robot

T = 200  # rows of a clean recording: 5 % of it is 10 rows
KINDS = ("cartesian", "joint")


@pytest.fixture(scope="module")
def robot():
    return load_robot("kuka_lwr4", (0.0, 0.0, 0.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.05))


def _rows(kind: str) -> tuple[str, list[str]]:
    """Header and T rows at 100 Hz of a slow movement (joint angles well inside the limits)."""
    t = np.arange(T) / 100.0
    if kind == "cartesian":
        cols = np.column_stack([0.1 * t, 0.2 - 0.05 * t])
        header = "t,x,y"
    else:
        cols = np.column_stack([0.3 + 0.1 * np.sin(t + j) for j in range(7)])
        header = "t," + ",".join(f"q{j}" for j in range(1, 8))
    rows = [",".join(f"{v:.17g}" for v in (tk, *c)) for tk, c in zip(t, cols, strict=True)]
    return header, rows


def _read(kind: str, path: Path, robot) -> tuple[np.ndarray, np.ndarray, StampRepair]:
    """(t, x, repair) as the reader of ``kind`` returns them."""
    if kind == "cartesian":
        rec = read_cartesian_csv(path)
        return rec.t, rec.x, rec.stream.repair
    raw = read_joint_csv(path, robot)
    return raw.t, raw.x, raw.streams[0].repair


def _write(path: Path, header: str, rows: list[str]) -> Path:
    path.write_text("\n".join([header, *rows]) + "\n")
    return path


@pytest.mark.parametrize("kind", KINDS)
def test_one_repeated_stamp_is_dropped_keeping_the_first(kind: str, tmp_path: Path, robot):
    header, rows = _rows(kind)
    clean = _read(kind, _write(tmp_path / "clean.csv", header, rows), robot)
    stamp, *values = rows[50].split(",")
    bad = [*rows[:51], ",".join([stamp, *(str(float(v) + 0.01) for v in values)]), *rows[51:]]
    t, x, repair = _read(kind, _write(tmp_path / "rep.csv", header, bad), robot)
    assert_array_equal(t, clean[0])
    assert_array_equal(x, clean[1])  # the first row of the stamp, not the second
    assert (repair.n_in, repair.n_duplicates, repair.n_reordered) == (T + 1, 1, 0)
    assert repair.describe() == "1 duplicate stamp dropped (first kept)"


@pytest.mark.parametrize("kind", KINDS)
def test_one_swapped_pair_is_sorted_into_place(kind: str, tmp_path: Path, robot):
    header, rows = _rows(kind)
    clean = _read(kind, _write(tmp_path / "clean.csv", header, rows), robot)
    rows[80], rows[81] = rows[81], rows[80]
    t, x, repair = _read(kind, _write(tmp_path / "swap.csv", header, rows), robot)
    assert_array_equal(t, clean[0])
    assert_array_equal(x, clean[1])
    assert (repair.n_in, repair.n_duplicates, repair.n_reordered) == (T, 0, 1)
    assert repair.describe() == "1 out-of-order sample reordered"


@pytest.mark.parametrize("kind", KINDS)
def test_up_to_five_percent_is_repaired_more_is_refused_in_one_line(
    kind: str, tmp_path: Path, robot
):
    header, rows = _rows(kind)
    ok = rows[:100] + [rows[99]] * 10 + rows[100:]  # 10 of 210 rows: 4.8 %
    assert 10 <= MAX_BAD_FRACTION * len(ok)
    *_, repair = _read(kind, _write(tmp_path / "ok.csv", header, ok), robot)
    assert repair.n_duplicates == 10
    bad = rows[:100] + [rows[99]] * 20 + rows[100:]  # 20 of 220 rows: 9.1 %
    path = _write(tmp_path / "bad.csv", header, bad)
    with pytest.raises(RecordingError) as info:
        _read(kind, path, robot)
    message = str(info.value)
    assert "\n" not in message and message.startswith(str(path))
    assert "20 of 220 samples (9.1%) have a repeated or out-of-order time stamp" in message
    assert "more than 5% is not repaired" in message
    if kind == "cartesian":  # a CSV's reader names the line as well
        assert "line 102: time t = 0.99 s is not after t = 0.99 s on line 101" in message


def test_record_notes_a_repaired_cartesian_csv(tmp_path: Path) -> None:
    header, rows = _rows("cartesian")
    _write(tmp_path / "a.csv", header, [*rows[:60], rows[59], *rows[60:]])
    (tmp_path / "cfg.toml").write_text('[[agent]]\nname = "a"\nrecording = "a.csv"\n')
    res = CliRunner().invoke(app, ["record", str(tmp_path / "cfg.toml"), "-o",
                                   str(tmp_path / "d.h5")])  # fmt: skip
    assert res.exit_code == 0, res.output
    assert "note: a.csv: samples: 1 duplicate stamp dropped (first kept)" in res.stdout
    res = CliRunner().invoke(app, ["record", str(tmp_path / "cfg.toml"), "-o",
                                   str(tmp_path / "d.h5"), "--report"])  # fmt: skip
    assert res.exit_code == 0, res.output
    assert "samples: 1 duplicate stamp dropped (first kept)" in res.output
