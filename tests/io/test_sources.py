"""Recording sources: format detection, joint CSV, FRI CSV, HDF5, and the same movement from
every format (ROS bags in detail: test_rosbag.py)."""

from __future__ import annotations

import gzip
import tempfile
from pathlib import Path

import h5py
import numpy as np
import pytest
from examples import examples
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose, assert_array_equal

from gpdmp_cli.config import AgentConfig, RecordConfig, config_from_text
from gpdmp_cli.core.demos.preprocess import mask_segments, process_recording_report
from gpdmp_cli.errors import ConfigError, RecordingError
from gpdmp_cli.io.recording import read_cartesian_csv
from gpdmp_cli.io.sources import detect_format, read_recording
from gpdmp_cli.pipeline.record import record_files
from gpdmp_cli.robot.force import DAMPING, forces_from_joint_torques, tool_jacobians
from gpdmp_cli.robot.models import load_robot, tool_positions
from gpdmp_cli.testing import sim_logs

BASE = (-0.75, 0.1, 0.0, 0.0, 0.0, 0.3)
TOOL = (0.0, 0.0, 0.05)
SIGMA = 0.05  # [N m] simulated torque noise
HDF5_ROLES = (("q", "/log/q"), ("t", "/log/time"), ("tau_ext", "/log/tau_ext"))
FILES = {  # file name -> (format, extra AgentConfig keys)
    "arm.csv": ("joint_csv", {}),
    "arm.csv.gz": ("joint_csv", {}),
    "arm_fri.csv": ("fri_csv", {}),
    "arm.h5": ("hdf5", {"datasets": HDF5_ROLES}),
    "arm.bag": ("rosbag", {"wrench_topic": "/wrench"}),
    "arm_sqlite3": ("rosbag", {"wrench_topic": "/wrench"}),
    "arm_mcap": ("rosbag", {"wrench_topic": "/wrench"}),
}


@pytest.fixture(scope="module")
def robot():
    return load_robot("kuka_lwr4", BASE, TOOL)


@pytest.fixture(scope="module")
def log(robot):
    return sim_logs.simulate_guiding(robot, np.random.default_rng(7), torque_noise=SIGMA)


@pytest.fixture(scope="module")
def logs(tmp_path_factory, robot, log) -> Path:
    """The same movement in every format; the bags carry the force the torques imply."""
    d = tmp_path_factory.mktemp("logs")
    force = forces_from_joint_torques(robot, log.q, log.tau_ext)
    sim_logs.write_joint_csv(d / "arm.csv", log)
    sim_logs.write_joint_csv(d / "arm.csv.gz", log)
    sim_logs.write_fri_csv(d / "arm_fri.csv", log)
    sim_logs.write_hdf5(d / "arm.h5", log)
    sim_logs.write_rosbag1(d / "arm.bag", log, force=force)
    for storage in ("sqlite3", "mcap"):
        sim_logs.write_rosbag2(d / f"arm_{storage}", log, storage=storage, force=force)
    return d


def _agent(**kw) -> AgentConfig:
    return AgentConfig(name="arm", robot="kuka_lwr4", base=BASE, tool=TOOL, **kw)


CFG = RecordConfig(force_threshold=3.0, hysteresis=1.5, derivative="savgol")


# --- detection ----------------------------------------------------------------------------------


@pytest.mark.parametrize("name", list(FILES))
def test_format_detected_from_file_and_header(logs: Path, name: str) -> None:
    assert detect_format(logs / name) == FILES[name][0]


def test_detection_of_cartesian_csv_and_the_storage_file_of_a_ros2_bag(
    logs: Path, tmp_path: Path
) -> None:
    (tmp_path / "c.csv").write_text("t,x,y\n0,1,2\n1,2,3\n")
    assert detect_format(tmp_path / "c.csv") == "cartesian_csv"
    (tmp_path / "c.txt.gz").write_bytes(gzip.compress(b"\n\ntime,mp1,mp2\n"))
    assert detect_format(tmp_path / "c.txt.gz") == "fri_csv"
    mcap = next((logs / "arm_mcap").glob("*.mcap"))
    assert detect_format(mcap) == "rosbag"  # by magic bytes


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (b"time,a,b\n1,2,3\n", r"cannot tell the recording format from its first non-empty "
         r"line \(3 comma-separated field\(s\), none named x, q1 or mp1\): .* set format = "
         r"\"cartesian_csv\", \"joint_csv\""),
        (b"\x00\xff\xfe garbage", r"not a CSV text file, a ROS bag or an HDF5 file"),
        (b"\n \n", r"is empty"),
    ],
)  # fmt: skip
def test_undetectable_files_say_how_to_set_the_format(
    tmp_path: Path, content: bytes, message: str
) -> None:
    (tmp_path / "rec.dat").write_bytes(content)
    with pytest.raises(RecordingError, match=message):
        detect_format(tmp_path / "rec.dat")


def test_a_folder_without_metadata_and_a_missing_file(tmp_path: Path) -> None:
    with pytest.raises(RecordingError, match=r"folder without metadata\.yaml, so not a ROS 2 bag"):
        detect_format(tmp_path)
    with pytest.raises(RecordingError, match=r"recording file .*nope\.csv does not exist"):
        detect_format(tmp_path / "nope.csv")


def test_cartesian_csv_is_read_as_before(tmp_path: Path) -> None:
    (tmp_path / "c.csv").write_text("t,x,y,fx\n0,1,2,0.5\n1,2,3,0.7\n")
    raw = read_recording(tmp_path / "c.csv", AgentConfig(name="c"))
    rec = read_cartesian_csv(tmp_path / "c.csv")
    assert raw.format == "cartesian_csv" and raw.detected and raw.q is None
    assert_array_equal(raw.x, rec.x)
    assert raw.force is not None and rec.force is not None
    assert_array_equal(raw.force, rec.force)


# --- the same movement from every format ----------------------------------------------------------


def test_every_format_yields_the_same_demonstration(logs: Path, robot, log) -> None:
    """Done-when of issue 4: joint CSV(.gz), FRI CSV, HDF5, ROS 1 and ROS 2 bags of one movement
    give the same demonstration. Text holds %.17g (exact float64), bags float64 angles and
    integer-nanosecond stamps whose relative times k * 2 ms round to the same doubles as the
    CSV's k / 500 s: so equal to the last bit."""
    demos = {}
    for name, (fmt, extra) in FILES.items():
        raw = read_recording(logs / name, _agent(**extra), robot)
        assert raw.format == fmt and raw.t.shape == log.t.shape
        demos[name], _ = process_recording_report(raw.t, raw.x, raw.force, CFG, name)
    ref = demos["arm.csv"]
    # the cubic Savitzky-Golay fit over 0.2 s misses the onset of the quintic motion by ~4 um
    assert_allclose(ref.x, tool_positions(robot, log.q), rtol=0, atol=1e-5)
    for name, demo in demos.items():
        for key in ("t", "x", "xd", "xdd", "force"):
            assert_array_equal(getattr(demo, key), getattr(ref, key), err_msg=f"{name}: {key}")
        assert_array_equal(demo.mask, ref.mask, err_msg=name)


def test_force_from_the_torque_columns_matches_the_simulated_force(logs: Path, robot, log) -> None:
    """Done-when: the estimate from the CSV's tau_ext matches the simulated force to within the
    simulated noise: per sample and axis, the error is within 5 standard deviations of the
    noise the torques carry (sigma^2 B B^T, B the damped pseudo-inverse), and its RMS within
    10 % of the predicted RMS."""
    raw = read_recording(logs / "arm.csv", _agent(), robot)
    assert raw.force is not None and raw.q is not None
    J = tool_jacobians(robot, raw.q)
    B = np.linalg.solve(np.einsum("tik,tjk->tij", J, J) + DAMPING * np.eye(3), J)
    std = SIGMA * np.sqrt(np.einsum("tik,tik->ti", B, B))  # (T, 3)
    err = raw.force - log.force
    assert np.all(np.abs(err) < 5.0 * std)
    assert np.sqrt(np.mean(err**2)) == pytest.approx(np.sqrt(np.mean(std**2)), rel=0.1)
    assert "tau_ext1..tau_ext7 through the Jacobian of kuka_lwr4" in raw.force_source


def test_training_mask_matches_the_guiding_intervals_within_the_hysteresis(
    logs: Path, robot, log
) -> None:
    """Done-when: the filter turns on where the true force crosses force_threshold and off where
    it falls to force_threshold - hysteresis, each to within the force noise (k = 5 sigma), so
    every guiding interval gives exactly one training segment."""
    raw = read_recording(logs / "arm_fri.csv", _agent(), robot)
    demo, rep = process_recording_report(raw.t, raw.x, raw.force, CFG, "arm")
    true = np.linalg.norm(log.force, axis=1)
    J = tool_jacobians(robot, log.q)
    B = np.linalg.solve(np.einsum("tik,tjk->tij", J, J) + DAMPING * np.eye(3), J)
    band = 5.0 * SIGMA * np.sqrt(np.einsum("tik,tik->t", B, B)).max()  # bound of | |F^| - |F| |
    thr, off = CFG.force_threshold, CFG.force_threshold - CFG.hysteresis
    assert np.all(demo.mask[true > thr + band])
    assert not np.any(demo.mask[true < off - band])
    seg = mask_segments(demo.mask)
    assert seg.shape[0] == len(log.guiding) == len(rep.segments)
    for (i, j), (a, b) in zip(seg, log.guiding, strict=True):
        assert a < demo.t[i] < b and a < demo.t[j] < b
        assert thr - band < true[i] and true[i - 1] <= thr + band  # switched on at the threshold
        assert off - band < true[j] and true[j + 1] <= off + band  # off at threshold - hysteresis


# --- joint CSV and FRI CSV ------------------------------------------------------------------------


def _lines(path: Path) -> list[str]:
    return path.read_text().splitlines()


def test_duplicate_and_out_of_order_rows_are_repaired_and_reported(
    logs: Path, tmp_path: Path, robot
) -> None:
    lines = _lines(logs / "arm.csv")
    rows = lines[1:]
    rows.insert(100, rows[99])  # a repeated sample
    rows.insert(300, rows[299].replace(rows[299].split(",")[1], "9", 1))  # same stamp, other q
    rows[500], rows[501] = rows[501], rows[500]  # two swapped samples
    (tmp_path / "bad.csv").write_text("\n".join([lines[0], *rows]) + "\n")
    raw = read_recording(tmp_path / "bad.csv", _agent(), robot)
    clean = read_recording(logs / "arm.csv", _agent(), robot)
    assert_array_equal(raw.t, clean.t)
    assert_array_equal(raw.x, clean.x)  # the first of each repeated stamp is kept
    rep = raw.streams[0].repair
    assert (rep.n_in, rep.n_duplicates, rep.n_reordered) == (2003, 2, 1)


def test_fri_csv_with_a_text_column_reads_the_same(logs: Path, tmp_path: Path, robot) -> None:
    lines = _lines(logs / "arm_fri.csv")
    text = [lines[0] + ",session_state"] + [ln + ",COMMANDING_ACTIVE" for ln in lines[1:]]
    (tmp_path / "fri.csv").write_text("\r\n".join(text) + "\r\n")  # and Windows line ends
    a = read_recording(tmp_path / "fri.csv", _agent(), robot)  # the row-by-row parser
    b = read_recording(logs / "arm_fri.csv", _agent(), robot)  # numpy's C reader
    assert_array_equal(a.x, b.x)
    assert a.force is not None and b.force is not None
    assert_array_equal(a.force, b.force)


def test_joint_csv_with_force_columns_uses_them(tmp_path: Path, robot, log) -> None:
    sim_logs.write_joint_csv(tmp_path / "f.csv", log, force=log.force)
    raw = read_recording(tmp_path / "f.csv", _agent(), robot)
    assert raw.force is not None
    assert_array_equal(raw.force, log.force)
    assert raw.force_source == "columns fx, fy, fz"
    lines = _lines(tmp_path / "f.csv")
    both = [lines[0] + ",tau_ext1"] + [ln + ",0" for ln in lines[1:]]
    (tmp_path / "g.csv").write_text("\n".join(both) + "\n")
    with pytest.raises(RecordingError, match=r"1 torque column\(s\) tau_ext1\.\.tau_ext1 for 7"):
        read_recording(tmp_path / "g.csv", _agent(), robot)


def _edit(src: Path, dst: Path, line: int | None = None, text: str = "", header: str = "") -> Path:
    lines = _lines(src)
    if header:
        lines[0] = header
    if line is not None:
        lines[line - 1] = text
    dst.write_text("\n".join(lines) + "\n")
    return dst


Q7 = ",".join(f"q{j}" for j in range(1, 8))
T7 = ",".join(f"tau_ext{j}" for j in range(1, 8))


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        ({"header": f"t,q1,q2,q3,q5,q6,q7,q8,{T7}"},
         r"bad\.csv: columns q1\.\.q8 are incomplete \(no q4\); number them q1, q2, \.\.\."),
        ({"header": f"t,{Q7.replace(',q7', ',x7')},{T7}"},
         r"6 joint column\(s\) q1\.\.q6, but robot kuka_lwr4 has 7 joints"),
        ({"line": 6, "text": "0.01,1,2,3,4,5,abc,7" + ",0" * 7},
         r"bad\.csv line 6, column 'q6' \(field 7\): 3 character\(s\), not a number$"),
        ({"line": 6, "text": "0.01,1,2,3,4,5,nan,7" + ",0" * 7},
         r"bad\.csv line 6, column 'q6' \(field 7\): nan \(NaN and infinite values are not "
         r"allowed\)"),
        ({"line": 9, "text": "0.016,1,2"},
         r"bad\.csv line 9: 3 field\(s\), but the header has 15"),
        ({"line": 4, "text": "0.006,1.5,-0.5,0.1,90,0.1,-1.0,0.1" + ",0" * 7},
         r"q4 reaches 90 rad, outside joint kuka_lwr4_a4's limits \[-2\.094, 2\.094\] rad of "
         r"robot kuka_lwr4: are the angles in degrees"),
        ({"header": f"time,{Q7},{T7}"}, r"line 1: no column 't' among the header's 15 field"),
    ],
)  # fmt: skip
def test_joint_csv_errors_name_file_line_and_fix(
    logs: Path, tmp_path: Path, robot, edit: dict, message: str
) -> None:
    bad = _edit(logs / "arm.csv", tmp_path / "bad.csv", **edit)
    with pytest.raises(RecordingError, match=message):
        read_recording(bad, _agent(format="joint_csv"), robot)


def test_joint_recordings_need_a_robot(logs: Path) -> None:
    for name in ("arm.csv", "arm_fri.csv", "arm.h5"):
        with pytest.raises(RecordingError, match=r"holds joint angles; the tool positions and "
                           r"forces come from the robot model: add robot = \"\.\.\.\" \(one of "
                           r"kuka_lwr4, iiwa14"):  # fmt: skip
            read_recording(logs / name, AgentConfig(name="a", datasets=HDF5_ROLES), None)


def test_more_than_five_percent_repeated_stamps_are_refused(logs: Path, tmp_path: Path, robot):
    lines = _lines(logs / "arm.csv")
    rows = [lines[1]] * 200 + lines[1:]
    (tmp_path / "dup.csv").write_text("\n".join([lines[0], *rows]) + "\n")
    with pytest.raises(RecordingError, match=r"dup\.csv \(joint samples\): 200 of 2201 samples"):
        read_recording(tmp_path / "dup.csv", _agent(), robot)


# --- HDF5 ---------------------------------------------------------------------------------------


def test_hdf5_with_root_names_needs_no_datasets_table(tmp_path: Path, robot, log) -> None:
    with h5py.File(tmp_path / "r.h5", "w") as f:
        f["t"], f["q"], f["tau_ext"] = log.t, log.q, log.tau_ext
    raw = read_recording(tmp_path / "r.h5", _agent(), robot)
    assert raw.force is not None and raw.q is not None
    assert_array_equal(raw.q, log.q)
    with h5py.File(tmp_path / "c.h5", "w") as f:  # Cartesian: no robot needed
        f["time"], f["pos"], f["force"] = log.t, log.q[:, :2], log.force
    raw = read_recording(
        tmp_path / "c.h5",
        AgentConfig(name="c", datasets=(("t", "time"), ("x", "pos"), ("force", "force"))),
    )
    assert raw.x.shape == (log.t.size, 2) and raw.force_source == "dataset force"


@pytest.mark.parametrize(
    ("write", "roles", "message"),
    [
        (lambda f, L: f.create_dataset("t", data=L.t), (),
         r"no positions: set datasets = \{ t = \"\.\.\.\", q = \"\.\.\.\" \}"),
        (lambda f, L: f.update(t=L.t, q=L.q), (("q", "/log/q"),),
         r"the q dataset '/log/q' is missing; the file's datasets are \['q', 't'\]"),
        (lambda f, L: f.update(t=L.t, q=L.q.T), (),
         r"dataset q has shape \(7, 2001\), expected \(2001, 7\) \(transposed\?\)"),
        (lambda f, L: f.update(t=np.array([b"a", b"b"]), q=L.q), (),
         r"dataset 't' \(t\) holds \|S1, not numbers"),
        (lambda f, L: f.update(t=L.t, q=L.q, x=L.q[:, :3]), (),
         r"the file has both /q and /x; say which"),
        (lambda f, L: f.update(t=L.t, x=L.q[:, :3]), (("tau_ext", "x"),),
         r"tau_ext \(external joint torques\) needs joint angles q too"),
        (lambda f, L: f.update(t=L.t * np.nan, q=L.q), (),
         r"dataset 't' \(t\) has NaN or infinite values"),
    ],
)  # fmt: skip
def test_hdf5_errors(tmp_path: Path, robot, log, write, roles, message: str) -> None:
    with h5py.File(tmp_path / "bad.h5", "w") as f:
        write(f, log)
    with pytest.raises(RecordingError, match=message):
        read_recording(tmp_path / "bad.h5", _agent(datasets=roles), robot)


def test_a_damaged_hdf5_file(logs: Path, tmp_path: Path, robot) -> None:
    data = (logs / "arm.h5").read_bytes()
    (tmp_path / "cut.h5").write_bytes(data[: len(data) // 2])
    with pytest.raises(RecordingError, match=r"cut\.h5: (not an HDF5 file, or damaged|cannot "
                       r"read the HDF5 datasets)"):  # fmt: skip
        read_recording(tmp_path / "cut.h5", _agent(datasets=HDF5_ROLES), robot)


# --- fuzz: malformed files give RecordingError or ConfigError, and no output ----------------------

_CELLS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.floats(-3.0, 3.0).map(lambda v: f"{v:.6g}"),
    st.sampled_from(["", " ", "abc", '"1"', "1e400", "--1", "0x1", "1,5", '"', "\t"]),
)
_JOINT_NAMES = ["t", "time", *[f"q{j}" for j in range(1, 9)], "tau_ext1", "tau_ext7", "fx",
                "fy", "fz", "mp1", "mp2", "mp7", "et1", "index", "dt", "", "x"]  # fmt: skip


def _ingest_must_fail_cleanly_or_succeed(
    data: bytes, name: str, extra: str, record: str = ""
) -> bool:
    """record_files on one file: True if it worked; False if it raised RecordingError or
    ConfigError (one line) and wrote nothing; any other exception fails the test."""
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        (d / name).write_bytes(data)
        cfg = config_from_text(
            f'[record]\n{record}\n[[agent]]\nname = "a"\nrecording = "{name}"\n'
            f'robot = "kuka_lwr4"\n{extra}\n',
            d,
        )
        out = d / "demos.h5"
        try:
            record_files(cfg, out, echo=lambda _: None)
        except (RecordingError, ConfigError) as exc:
            assert "\n" not in str(exc).strip()
            assert not out.exists()
            assert sorted(p.name for p in d.iterdir()) == [name]  # no partial output
            return False
        assert out.is_file()
        return True


@settings(max_examples=examples(60), deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    header=st.lists(st.sampled_from(_JOINT_NAMES), min_size=1, max_size=18),
    rows=st.lists(st.lists(_CELLS, min_size=0, max_size=18), min_size=0, max_size=12),
    fmt=st.sampled_from(["auto", "joint_csv", "fri_csv"]),
    gz=st.booleans(),
)
def test_fuzzed_joint_and_fri_csv(header: list[str], rows: list[list[str]], fmt: str, gz: bool):
    text = ",".join(header) + "\n" + "".join(",".join(r) + "\n" for r in rows)
    data = gzip.compress(text.encode()) if gz else text.encode()
    _ingest_must_fail_cleanly_or_succeed(data, "rec.csv.gz" if gz else "rec.csv",
                                         f'format = "{fmt}"')  # fmt: skip


_RECORD = st.sampled_from([
    "", "force_threshold = 0.5\nhysteresis = 0.2\nmin_segment = 0.01", 'derivative = "savgol"',
    'derivative = "savgol"\nsavgol_window = 0.01', "trim_idle = true", "rate = 100.0",
])  # fmt: skip
_MUTATION = st.tuples(
    st.sampled_from(["cell", "drop_cell", "dup_row", "swap_rows", "drop_row", "truncate"]),
    st.integers(0, 40),
    st.integers(0, 20),
    _CELLS,
)


# fuzzed data may well be mostly noise or end moving: those warnings are the point of others
@pytest.mark.filterwarnings("ignore:.*(mostly noise|ends moving):gpdmp_cli.errors.GpdmpWarning")
@settings(max_examples=examples(60), deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    which=st.sampled_from(["arm.csv", "arm_fri.csv"]),
    mutations=st.lists(_MUTATION, max_size=4),
    record=_RECORD,
)
def test_fuzzed_near_valid_joint_and_fri_csv(logs: Path, which, mutations, record) -> None:
    """Mutations of the first 40 rows of a valid recording: deeper paths (repair, kinematics,
    processing) must fail as cleanly as the reader."""
    lines = _lines(logs / which)[:41]
    rows = [ln.split(",") for ln in lines[1:]]
    for kind, r, c, cell in mutations:
        if not rows:
            break
        r %= len(rows)
        if kind == "cell":
            rows[r][c % len(rows[r])] = cell
        elif kind == "drop_cell" and rows[r]:
            del rows[r][c % len(rows[r])]
        elif kind == "dup_row":
            rows.insert(r, list(rows[r]))
        elif kind == "swap_rows":
            j = c % len(rows)
            rows[r], rows[j] = rows[j], rows[r]
        elif kind == "drop_row":
            del rows[r]
        else:
            rows = rows[:r]
    text = lines[0] + "\n" + "".join(",".join(row) + "\n" for row in rows)
    _ingest_must_fail_cleanly_or_succeed(text.encode(), which, "", record)


_ARRAYS = st.one_of(
    st.integers(0, 6).map(lambda n: np.linspace(0, 1, n)),
    st.tuples(st.integers(0, 5), st.integers(0, 9)).map(lambda s: np.ones(s)),
    st.just(np.array([np.nan, 1.0, 2.0])),
    st.just(np.array([b"x", b"y"])),
    st.just(np.array([True, False, True])),
    st.just(np.float64(3.0)),
    st.just(np.zeros((4, 7)) + np.arange(4)[:, None] * 0.01),
)


@settings(max_examples=examples(50), deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    content=st.dictionaries(
        st.sampled_from(["t", "q", "x", "tau_ext", "force", "g/q"]), _ARRAYS, max_size=5
    ),
    roles=st.sampled_from(["", 'datasets = { t = "t", q = "g/q" }', 'datasets = { x = "q" }']),
    cut=st.sampled_from([None, 100, 700]),
)
def test_fuzzed_hdf5(content: dict, roles: str, cut: int | None) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        p = Path(tmp) / "r.h5"
        with h5py.File(p, "w") as f:
            for key, value in content.items():
                f[key] = value
        data = p.read_bytes()
    _ingest_must_fail_cleanly_or_succeed(data if cut is None else data[:cut], "rec.h5",
                                         f'format = "hdf5"\n{roles}')  # fmt: skip


def test_a_valid_file_passes_the_fuzz_harness(logs: Path) -> None:
    """Control: the harness does accept a good recording (so the fuzz tests can fail)."""
    data = "\n".join(_lines(logs / "arm.csv")[:41]).encode() + b"\n"
    assert _ingest_must_fail_cleanly_or_succeed(data, "rec.csv", "", "force_threshold = 0.0")


def test_absurd_torques_are_refused(logs: Path, tmp_path: Path, robot) -> None:
    lines = _lines(logs / "arm.csv")
    lines[3] = ",".join(lines[3].split(",")[:8] + ["1e308"] * 7)
    (tmp_path / "big.csv").write_text("\n".join(lines) + "\n")
    with pytest.raises(RecordingError, match=r"big\.csv: the external joint torques \(up to "
                       r"1e\+308 N m\) give a non-finite tool force"):  # fmt: skip
        read_recording(tmp_path / "big.csv", _agent(), robot)
