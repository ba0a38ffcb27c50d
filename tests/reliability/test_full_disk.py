"""A full disk through the real ``gpdmp`` command (issue 24): ``gpdmp replay`` with a robot
onto a small tmpfs that cannot hold its outputs is one ``error:`` line naming the file and the
OS's reason, exit 1 — no segfault (HDF5 used to crash closing a file whose writes had failed:
exit 139), no "Exception ignored" from h5py's deallocators, no traceback from rerun's writer
thread — no temp or lock file left, and the previous set of outputs byte for byte as it was.

Mounting needs root (CAP_SYS_ADMIN); elsewhere the tests are skipped with the reason.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

SIZE = "4m"  # the model (~0.2 MB) and the earlier set (~0.5 MB) fit
ROOM = 256 * 1024  # [bytes] left free by a filler file: 100 s at 1 kHz needs 1-6 MB
EARLIER = ("--duration", "5", "--dt", "0.01")
TOO_BIG = ("--duration", "100", "--dt", "0.001")


def _gpdmp() -> list[str]:
    script = Path(sys.executable).with_name("gpdmp")
    if script.is_file():
        return [str(script)]
    return [sys.executable, "-c", "from gpdmp_cli.cli.app import main; main()"]


@pytest.fixture
def small_disk(tmp_path: Path, robot_model: Path) -> Iterator[Path]:
    mnt = tmp_path / "disk"
    mnt.mkdir()
    res = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={SIZE}", "tmpfs", str(mnt)],
                         capture_output=True, text=True, check=False)  # fmt: skip
    if res.returncode != 0:
        pytest.skip(f"cannot mount a {SIZE} tmpfs (needs root): {res.stderr.strip()}")
    try:
        shutil.copy(robot_model, mnt / "model.h5")
        yield mnt
    finally:
        subprocess.run(["umount", "-l", str(mnt)], check=False)


def _replay(folder: Path, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [*_gpdmp(), "replay", "model.h5", "-o", "r.h5", "--metrics", "r.json", *args],
        cwd=folder, capture_output=True, text=True, timeout=120, check=False,
    )  # fmt: skip


@pytest.mark.parametrize(("rerun", "fails"), [("none", "r.h5"), ("save", "r.rrd")])
def test_a_full_disk_is_one_line_and_keeps_the_earlier_set(
    small_disk: Path, rerun: str, fails: str
) -> None:
    names = ["r.h5", "r.json"] + (["r.rrd"] if rerun == "save" else [])
    first = _replay(small_disk, *EARLIER, "--rerun", rerun)
    assert first.returncode == 0, first.stderr
    earlier = {n: (small_disk / n).read_bytes() for n in names}
    st = os.statvfs(small_disk)
    (small_disk / "filler").write_bytes(bytes(st.f_bavail * st.f_frsize - ROOM))

    res = _replay(small_disk, *TOO_BIG, "--rerun", rerun)

    assert res.returncode == 1, (res.returncode, res.stderr[-2000:])
    for noise in ("Traceback", "Exception ignored", "Segmentation", "re_log", "ERROR"):
        assert noise not in res.stderr, res.stderr[-2000:]
    errors = [ln for ln in res.stderr.splitlines() if ln.startswith("error:")]
    assert errors == [
        f"error: cannot write {fails}: No space left on device (free space on that disk or "
        "write elsewhere)"
    ], res.stderr
    assert res.stderr.strip().splitlines()[-1] == errors[0]
    assert {n: (small_disk / n).read_bytes() for n in names} == earlier
    assert sorted(p.name for p in small_disk.iterdir()) == sorted(["filler", "model.h5", *names])
