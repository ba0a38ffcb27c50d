"""The publishing lock of ``io.atomic`` (issue 24): two runs onto the same outputs never
publish a mixed set. A second run waits while the first holds the lock (it says so in one
"warning:" line), then publishes its own complete set; a lock that stays held beyond
``LOCK_WAIT_S`` is one OutputError naming the lock file and its holder; the lock files are
gone once the runs have ended.

``test_a_run_waits_for_one_that_publishes`` opens a deterministic window: the first run sleeps
after each of its three renames (``slow_publish.py``) and the second starts after its first
rename — without the lock the second run's renames land between them (a mixed set, every
time). The unforced loop with many pairs is ``benchmarks/reliability_trials.py``.
"""

from __future__ import annotations

import fcntl
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from gpdmp_cli.errors import GpdmpWarning, OutputError
from gpdmp_cli.io import atomic
from gpdmp_cli.io.atomic import Output, OutputRun, lock_path, write_bytes_atomic
from gpdmp_cli.io.replay_file import set_problems
from gpdmp_cli.io.run_ids import run_id_of

HERE = Path(__file__).resolve().parent
NAMES = ("r.h5", "r.json", "r.rrd")
ARGS = ("replay", "model.h5", "--duration", "5", "--dt", "0.01", "-o", "r.h5", "--metrics",
        "r.json", "--rerun", "save")  # fmt: skip
DELAY_S = 1.5  # after each rename of the first run: the second one starts in ~1 s


def _locks(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.endswith(atomic.LOCK_SUFFIX))


def test_a_run_waits_for_one_that_publishes(tmp_path: Path, robot_model: Path) -> None:
    shutil.copy(robot_model, tmp_path / "model.h5")
    marker = tmp_path / "first-renamed"
    slow = [sys.executable, str(HERE / "slow_publish.py"), str(DELAY_S), str(marker)]
    first = subprocess.Popen([*slow, *ARGS], cwd=tmp_path, stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)  # fmt: skip
    deadline = time.monotonic() + 60
    while not marker.exists():
        assert first.poll() is None and time.monotonic() < deadline, first.communicate()
        time.sleep(0.01)
    second = subprocess.run([*slow[:2], "0", str(tmp_path / "second-renamed"), *ARGS],
                            cwd=tmp_path, capture_output=True, text=True, timeout=120)  # fmt: skip
    _out, err = first.communicate(timeout=60)
    assert first.returncode == 0 and second.returncode == 0, (err, second.stderr)
    ids = {n: run_id_of(tmp_path / n) for n in NAMES}
    assert len(set(ids.values())) == 1, ids  # one run's set: the second's, published last
    waits = [ln for ln in second.stderr.splitlines() if "waiting" in ln]
    assert len(waits) == 1 and waits[0].startswith("warning: another gpdmp run (PID "), waits
    assert "mixed set" not in second.stderr  # the set it replaced was complete
    assert not set_problems(tmp_path / "r.h5")
    assert not _locks(tmp_path)


def test_a_lock_held_too_long_is_one_line(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(atomic, "LOCK_WAIT_S", 0.3)
    out = tmp_path / "a.txt"
    out.write_text("old")
    fd = os.open(lock_path(out), os.O_RDWR | os.O_CREAT)
    os.write(fd, b"4242\n")
    fcntl.flock(fd, fcntl.LOCK_EX)
    try:
        refused = r"\(PID 4242\) is still writing .*a\.txt after 0\.3 s \(it holds the lock "
        with pytest.warns(GpdmpWarning, match=r"another gpdmp run \(PID 4242\) is writing"):
            with pytest.raises(OutputError, match=refused + r".*\.a\.txt\.gpdmp-lock\)"):
                with OutputRun([Output("-o", out)]):
                    write_bytes_atomic(out, b"new")
    finally:
        os.close(fd)
    assert out.read_text() == "old"
    assert _locks(tmp_path) == [".a.txt.gpdmp-lock"]  # the holder's: not removed by the waiter


def test_locks_are_taken_and_removed(tmp_path: Path) -> None:
    a, b = tmp_path / "a.txt", tmp_path / "b.txt"
    lock_path(b).write_text("999999\n")  # left by a SIGKILLed run: no one holds it
    with OutputRun([Output("-o", b), Output("--metrics", a)]) as run:
        assert _locks(tmp_path) == [".a.txt.gpdmp-lock", ".b.txt.gpdmp-lock"]
        for p in (a, b):
            fd = os.open(lock_path(p), os.O_RDWR)
            with pytest.raises(BlockingIOError):  # held by this run
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            os.close(fd)
            assert lock_path(p).read_text() == f"{os.getpid()}\n"
        write_bytes_atomic(a, b"a")
        write_bytes_atomic(b, b"b")
        assert run.run_id
    assert not _locks(tmp_path) and a.read_text() == "a" and b.read_text() == "b"
    with pytest.raises(RuntimeError), OutputRun([Output("-o", a)]):
        raise RuntimeError("boom")
    assert not _locks(tmp_path) and a.read_text() == "a"
