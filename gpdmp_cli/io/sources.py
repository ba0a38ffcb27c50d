"""Recording sources: which format a recording is in, and reading it into a RawRecording.

Formats (``[[agent]] format``; see ``configs/example.toml``):

================  ==========================================================================
cartesian_csv     t, x[, y[, z]], optional fx[, fy[, fz]] or f, qw, qx, qy, qz (:mod:`.recording`)
joint_csv         t, q1..qN [rad], optional tau_ext1..N [N m] or fx, fy, fz [N] (:mod:`.joint_csv`)
fri_csv           pyfri's time, mp1..mpN [rad], optional et1..etN [N m] (:mod:`.joint_csv`)
rosbag            ROS 1 .bag or ROS 2 bag folder (sqlite3 or MCAP) (:mod:`.rosbag`)
hdf5              datasets by role: t, q or x, tau_ext or force, quat (:mod:`.hdf5_source`)
================  ==========================================================================

``format = "auto"`` (the default) decides by :func:`detect_format`, in this order:

1. a folder: a ROS 2 bag (it must hold metadata.yaml);
2. the file's first bytes: ``#ROSBAG V2.0`` -> rosbag; the HDF5 signature -> hdf5; SQLite or
   MCAP magic -> rosbag (a ROS 2 bag's storage file);
3. the suffix: .bag, .db3, .mcap -> rosbag; .h5, .hdf5 -> hdf5;
4. text (plain or gzip-compressed CSV): by the header row: a column mp1 -> fri_csv, q1 ->
   joint_csv, x -> cartesian_csv; anything else is an error that says how to set the format.
"""

from __future__ import annotations

import csv
import gzip
import os
import stat
import zlib
from pathlib import Path
from typing import TYPE_CHECKING

from gpdmp_cli.errors import RecordingError
from gpdmp_cli.io.raw import RawRecording, SourceSettings
from gpdmp_cli.io.recording import read_cartesian_csv

if TYPE_CHECKING:
    from gpdmp_cli.robot.models import RobotModel

HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"
_MAGIC = (
    (b"#ROSBAG V2.0", "rosbag"),
    (HDF5_SIGNATURE, "hdf5"),
    (b"SQLite format 3\x00", "rosbag"),
    (b"\x89MCAP", "rosbag"),
)
_SUFFIX = {".bag": "rosbag", ".db3": "rosbag", ".mcap": "rosbag", ".h5": "hdf5", ".hdf5": "hdf5"}
_FORMATS_HINT = '"cartesian_csv", "joint_csv", "fri_csv", "rosbag" or "hdf5"'


def _first_line(p: Path, head: bytes) -> list[str]:
    """The header row of a (possibly gzip-compressed) text file, names lower-cased."""
    try:
        stream = gzip.open(p, "rb") if head[:2] == b"\x1f\x8b" else p.open("rb")
        with stream:
            for _ in range(1000):
                line = stream.readline(1 << 20)
                if not line:
                    break
                text = line.decode("utf-8-sig").strip()
                if text:
                    return [c.strip().lower() for c in next(csv.reader([text]))]
    except (OSError, EOFError, zlib.error, UnicodeDecodeError, csv.Error) as exc:
        raise RecordingError(
            f"{p}: not a CSV text file, a ROS bag or an HDF5 file ({exc}); set format = "
            f"{_FORMATS_HINT} in the [[agent]] table if it is one"
        ) from None
    raise RecordingError(f"recording {p} is empty; expected a header row and data rows")


def detect_format(path: str | Path) -> str:
    """The format of recording ``path`` by the rules of the module docstring."""
    p = Path(path)
    if p.is_dir():
        if (p / "metadata.yaml").is_file():
            return "rosbag"
        raise RecordingError(
            f"recording {p} is a folder without metadata.yaml, so not a ROS 2 bag; give the "
            "bag folder (with metadata.yaml) or a recording file"
        )
    if not p.exists():
        raise RecordingError(f"recording file {p} does not exist")
    check_regular(p)
    try:
        with p.open("rb") as fh:
            head = fh.read(16)
    except OSError as exc:
        raise RecordingError(f"cannot read recording {p}: {exc.strerror}") from None
    for magic, fmt in _MAGIC:
        if head.startswith(magic):
            return fmt
    suffix = p.suffix.lower()
    if suffix in _SUFFIX:
        return _SUFFIX[suffix]
    names = _first_line(p, head)
    if "mp1" in names:
        return "fri_csv"
    if "q1" in names:
        return "joint_csv"
    if "x" in names:
        return "cartesian_csv"
    # the header is not echoed: the file may be anything (/etc/passwd); its shape is enough
    raise RecordingError(
        f"{p}: cannot tell the recording format from its first non-empty line ({len(names)} "
        "comma-separated field(s), none named x, q1 or mp1): a Cartesian CSV has columns t, "
        "x[, y[, z]], a joint CSV t, q1..qN, an FRI CSV time, mp1..mpN; fix the header or set "
        f"format = {_FORMATS_HINT} in the [[agent]] table"
    )


def check_regular(p: Path) -> None:
    """RecordingError unless recording ``p`` is a regular file (a FIFO, device or socket would
    block the reader or never end); checked with os.stat before it is opened."""
    try:
        mode = os.stat(p).st_mode
    except OSError as exc:
        raise RecordingError(f"cannot read recording {p}: {exc.strerror}") from None
    if not stat.S_ISREG(mode):
        kind = "a FIFO" if stat.S_ISFIFO(mode) else "a device or socket"
        raise RecordingError(
            f"recording {p} is {kind}, not a regular file; save the recording to a file first"
        )


def _cartesian(path: Path, detected: bool) -> RawRecording:
    rec = read_cartesian_csv(path)
    return RawRecording(
        t=rec.t,
        x=rec.x,
        force=rec.force,
        path=rec.path,
        format="cartesian_csv",
        streams=(rec.stream,),
        detected=detected,
        force_source="force columns" if rec.force is not None else "",
        quat=rec.quat,
    )


def read_recording(
    path: str | Path, agent: SourceSettings, robot: RobotModel | None = None
) -> RawRecording:
    """Read one recording of ``agent`` in its configured (or detected) format.

    robot: the agent's robot model, needed by joint-space recordings (forward kinematics,
    force from joint torques); None for a Cartesian agent. Raises RecordingError naming the
    file and the fix on any problem.
    """
    p = Path(path)
    detected = agent.format == "auto"
    fmt = detect_format(p) if detected else agent.format
    if fmt == "cartesian_csv":
        return _cartesian(p, detected)
    if fmt in ("joint_csv", "fri_csv"):
        from gpdmp_cli.io.joint_csv import read_joint_csv

        return read_joint_csv(p, robot, fri=fmt == "fri_csv", detected=detected)
    if fmt == "rosbag":
        from gpdmp_cli.io.rosbag import read_rosbag

        return read_rosbag(p, agent, robot, detected=detected)
    if fmt == "hdf5":
        from gpdmp_cli.io.hdf5_source import read_hdf5

        return read_hdf5(p, agent, robot, detected=detected)
    raise RecordingError(f"{p}: unknown format {fmt!r}; use {_FORMATS_HINT}")  # config checks it
