"""Tests of gpdmp_cli.io.recording: the CSV reader and every error it reports."""

from __future__ import annotations

import gzip
from pathlib import Path

import numpy as np
import pytest
from examples import examples
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose, assert_array_equal

from gpdmp_cli.config import RecordConfig
from gpdmp_cli.core.demos.preprocess import process_recording
from gpdmp_cli.errors import RecordingError
from gpdmp_cli.io.recording import read_cartesian_csv


def _write(tmp_path: Path, text: str, name: str = "rec.csv") -> Path:
    p = tmp_path / name
    p.write_text(text, encoding="utf-8", newline="")
    return p


def test_reads_three_dimensions_with_force(tmp_path: Path) -> None:
    p = _write(tmp_path, "t,x,y,z,fx,fy,fz\n0,1,2,3,0.1,0.2,0.3\n0.5,1.5,2.5,3.5,1,2,3\n")
    rec = read_cartesian_csv(p)
    assert_array_equal(rec.t, [0.0, 0.5])
    assert_array_equal(rec.x, [[1, 2, 3], [1.5, 2.5, 3.5]])
    assert rec.force is not None
    assert_array_equal(rec.force, [[0.1, 0.2, 0.3], [1, 2, 3]])
    assert rec.path == p and rec.n_samples == 2 and rec.n_dims == 3 and rec.duration == 0.5


def test_reads_columns_in_any_order_ignoring_others(tmp_path: Path) -> None:
    text = "label,Y, X ,time_ns,T,fx\nstart,2,1,100,10,5\nend,4,3,200,11,-5\n"
    rec = read_cartesian_csv(_write(tmp_path, text))
    assert_array_equal(rec.t, [10, 11])
    assert_array_equal(rec.x, [[1, 2], [3, 4]])  # x then y, whatever the file order
    assert rec.force is not None
    assert_array_equal(rec.force, [[5], [-5]])


def test_reads_one_dimension_with_f_and_no_force(tmp_path: Path) -> None:
    rec = read_cartesian_csv(_write(tmp_path, "t,x,f\n0,1,2\n1,2,3\n2,3,4\n"))
    assert rec.x.shape == (3, 1) and rec.force is not None and rec.force.shape == (3, 1)
    rec = read_cartesian_csv(_write(tmp_path, "t,x,y\n0,1,2\n1,2,3\n"))
    assert rec.force is None and rec.x.shape == (2, 2)


def test_reads_quotes_bom_crlf_blank_lines_and_gzip(tmp_path: Path) -> None:
    text = '\ufeff"t","x"\r\n0,1.5e0\r\n\r\n 1 , -2 \r\n'
    rec = read_cartesian_csv(_write(tmp_path, text))
    assert_array_equal(rec.x[:, 0], [1.5, -2.0])
    gz = tmp_path / "rec.csv.gz"
    gz.write_bytes(gzip.compress(b"t,x,y,z\n0,1,2,3\n1,4,5,6\n"))
    rec = read_cartesian_csv(gz)
    assert_array_equal(rec.x, [[1, 2, 3], [4, 5, 6]])


def test_reads_a_large_file_exactly(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    T = 20_000
    data = np.column_stack([np.arange(T) / 1000.0, rng.normal(size=(T, 6))])
    p = tmp_path / "big.csv"
    np.savetxt(p, data, delimiter=",", header="t,x,y,z,fx,fy,fz", comments="", fmt="%.17g")
    rec = read_cartesian_csv(p)
    assert_array_equal(rec.t, data[:, 0])  # %.17g round-trips float64 exactly
    assert_array_equal(rec.x, data[:, 1:4])
    assert rec.force is not None
    assert_allclose(rec.force, data[:, 4:])


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("", "is empty"),
        ("\n  \n", "is empty"),
        ("t,x\n", r"0 data row\(s\); a recording needs at least 2 rows"),
        ("t,x\n0,1\n", r"1 data row\(s\)"),
        ("0,1\n1,2\n2,3\n", "line 1: no header row"),
        ("time,x\n0,1\n1,2\n", r"line 1: no column 't' among the header's 2 field\(s\)"),
        ("t,y,z\n0,1,2\n1,2,3\n", "no column 'x'"),
        ("t;x;y\n0;1;2\n1;2;3\n", "must be comma-separated"),
        ("t,x,z\n0,1,2\n1,2,3\n", "column 'z' without column 'y'"),
        ("t,x,fy\n0,1,2\n1,2,3\n", "column 'fy' without column 'fx'"),
        ("t,x,f,fx\n0,1,2,3\n1,2,3,4\n", "both column 'f' and column 'fx'"),
        ("t,x,X\n0,1,2\n1,2,3\n", "column 'x' appears twice"),
        ("t,x,y\n0,1,2\n1,2,abc\n", r"line 3, column 'y' \(field 3\): 3 character\(s\), not a"),
        ("t,x,y\n0,1,2\n1,,3\n", r"line 3, column 'x' \(field 2\): an empty cell is not a number"),
        (
            "t,x,y\n0,1,2\n1,nan,3\n2,1,1\n",
            r"line 3, column 'x' \(field 2\): nan \(NaN and",
        ),
        ("t,x\n0,1\n1,2\n2,-inf\n", r"line 4, column 'x' \(field 2\): -inf"),
        ("t,x\n0,1\n1,2\n1,3\n", r"line 4: time t = 1 s is not after t = 1 s on line 3"),
        ("t,x\n0,1\n2,2\n\n1,3\n", r"line 5: time t = 1 s is not after t = 2 s on line 3"),
        ("t,x\n0,1\n1,2,3\n", r"line 3: 3 field\(s\), but the header has 2"),
        ("t,x\n0,1\n1\n", r"line 3: 1 field\(s\), but the header has 2"),
        ('t,x\n0,"1\n1,2\n', "not valid CSV"),
    ],
)
def test_errors_name_the_file_and_line(tmp_path: Path, text: str, match: str) -> None:
    p = _write(tmp_path, text)
    with pytest.raises(RecordingError, match=match) as info:
        read_cartesian_csv(p)
    assert str(p) in str(info.value)
    assert "\n" not in str(info.value)


def test_missing_file_and_folder(tmp_path: Path) -> None:
    with pytest.raises(RecordingError, match=r"recording file .*nope\.csv does not exist"):
        read_cartesian_csv(tmp_path / "nope.csv")
    with pytest.raises(RecordingError, match="is not a file"):
        read_cartesian_csv(tmp_path)


def test_bad_bytes_and_broken_gzip(tmp_path: Path) -> None:
    p = tmp_path / "latin.csv"
    p.write_bytes("t,x\n0,1\n1,2 \xb5m\n".encode("latin-1"))
    with pytest.raises(RecordingError, match="not UTF-8"):
        read_cartesian_csv(p)
    p = tmp_path / "cut.csv.gz"
    p.write_bytes(gzip.compress(b"t,x\n0,1\n1,2\n" * 100)[:30])
    with pytest.raises(RecordingError, match="cannot be decompressed"):
        read_cartesian_csv(p)


_NAMES = ["t", "x", "y", "z", "f", "fx", "fy", "fz", "X", "label", ""]
_WEIRD = ["", " ", "abc", '"', '"1"', "1,2", "\x00", "é", "1_0", "0x10", "-0", "1e400", "nan"]
_VALID = [
    ["t", "x"],
    ["t", "x", "f"],
    ["t", "x", "y", "label"],
    ["t", "x", "y", "z"],
    ["t", "x", "y", "fx", "fy"],
    ["t", "x", "y", "z", "fx", "fy", "fz"],
]
_NUMBER = st.floats(-1e3, 1e3).map(repr)
_CELLS = st.one_of(
    _NUMBER,
    _NUMBER,
    _NUMBER,
    st.floats(allow_nan=True, allow_infinity=True, width=64).map(repr),
    st.integers(-(10**20), 10**20).map(str),
    st.sampled_from(_WEIRD),
)


@st.composite
def _csv_text(draw: st.DrawFn) -> str:
    """Mostly well-formed CSV (a header, rows of the header's width, increasing time) with
    random damage, so that every branch of the reader and the preprocessing is reached."""
    cols = draw(
        st.one_of(
            st.sampled_from(_VALID).flatmap(st.permutations),
            st.lists(st.sampled_from(_NAMES), min_size=1, max_size=7),
        )
    )
    step = draw(st.sampled_from([0.1, 1.0, 1e-9, 1e-300, 1e300, -1.0, None]))
    rows = []
    for i in range(draw(st.integers(0, 8))):
        cells = draw(st.lists(_CELLS, min_size=len(cols), max_size=len(cols)))
        if step is not None and "t" in cols:
            cells[cols.index("t")] = repr(i * step)
        damage = draw(st.integers(0, 15))
        if damage == 0:
            cells = cells[:-1]
        elif damage == 1:
            cells.append(draw(_CELLS))
        rows.append(",".join(cells))
    text = draw(st.sampled_from(["\n", "\r\n", "\r"])).join([",".join(cols), *rows])
    if draw(st.integers(0, 3)) == 0:
        text += draw(st.text(max_size=20))
    return text


# fuzzed data may well be mostly noise or end moving: those warnings are the point of others
@pytest.mark.filterwarnings("ignore:.*(mostly noise|ends moving):gpdmp_cli.errors.GpdmpWarning")
@pytest.mark.slow
@settings(
    max_examples=examples(300),
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
@given(text=_csv_text())
def test_fuzz_malformed_csv_gives_a_recording_or_a_recording_error(
    tmp_path: Path, text: str
) -> None:
    p = tmp_path / "fuzz.csv"
    p.write_bytes(text.encode("utf-8", "surrogatepass"))
    try:
        rec = read_cartesian_csv(p)
    except RecordingError as exc:
        assert str(exc) and "\n" not in str(exc)
        return
    assert rec.t.ndim == 1 and rec.t.shape[0] >= 2 and np.all(np.diff(rec.t) > 0)
    assert np.all(np.isfinite(rec.x)) and rec.x.shape[0] == rec.t.shape[0]
    # whatever the reader accepts, the preprocessing either processes or explains
    for cfg in (RecordConfig(), RecordConfig(rate=3.0, smooth_window=1.0, force_threshold=0.5)):
        try:
            demo = process_recording(rec.t, rec.x, rec.force, cfg, source=str(p))
        except RecordingError:
            continue
        assert np.all(np.isfinite(demo.x)) and np.all(np.isfinite(demo.xdd))


_NO_X = bytes.maketrans(b"xX", b"yY")  # no byte of the text can spell column x


@settings(
    max_examples=examples(100),
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
@given(data=st.binary(max_size=200), gz=st.booleans())
def test_fuzz_arbitrary_bytes_give_a_recording_error(tmp_path: Path, data: bytes, gz: bool) -> None:
    """Bytes that cannot be a recording raise a one-line RecordingError, never anything else
    and never nothing. Plain bytes have every "x" / "X" (0x78 / 0x58, the only UTF-8 spellings
    of the required column's name) replaced by "y", so no header can name column x; after the
    gzip magic, random bytes are no gzip stream (its CRC-32 and length must match)."""
    p = tmp_path / "fuzz.bin"
    p.write_bytes(b"\x1f\x8b" + data if gz else data.translate(_NO_X))
    with pytest.raises(RecordingError) as info:
        read_cartesian_csv(p)
    assert str(info.value) and "\n" not in str(info.value)
