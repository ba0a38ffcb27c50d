"""Issue 24, item 11 (part): a FIFO as a recording is refused before it is opened (it hung
``gpdmp record``), and the unknown-format error never echoes the file's contents."""

from __future__ import annotations

import os
import signal
from pathlib import Path

import pytest
from typer.testing import CliRunner

from gpdmp_cli.cli.app import app
from gpdmp_cli.errors import RecordingError
from gpdmp_cli.io.sources import detect_format


def _record(tmp_path: Path, recording: str, extra: str = "") -> tuple[int, str]:
    (tmp_path / "c.toml").write_text(f'[[agent]]\nname = "a"\nrecording = "{recording}"\n{extra}')
    old = signal.signal(signal.SIGALRM, lambda s, f: (_ for _ in ()).throw(TimeoutError("hung")))
    signal.alarm(20)
    try:
        res = CliRunner().invoke(app, ["record", str(tmp_path / "c.toml"), "-o",
                                       str(tmp_path / "d.h5")])  # fmt: skip
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)
    assert "Traceback" not in res.output
    assert len(res.stderr.strip().splitlines()) == 1, res.stderr
    return res.exit_code, res.stderr.strip()


@pytest.mark.parametrize("extra", ["", 'format = "cartesian_csv"\n', 'format = "joint_csv"\n'])
def test_a_fifo_is_not_a_recording(tmp_path: Path, extra: str) -> None:
    os.mkfifo(tmp_path / "rec.csv")  # no writer ever comes: opening it would block
    code, err = _record(tmp_path, "rec.csv", extra)
    assert code == 1 and "rec.csv" in err and ("FIFO" in err or "not a file" in err), err
    assert not (tmp_path / "d.h5").exists()


def test_the_format_error_does_not_echo_the_file(tmp_path: Path) -> None:
    secret = tmp_path / "secret.txt"
    secret.write_text("root:x:0:0:hunter2:/root:/bin/bash\nmore\n")
    with pytest.raises(RecordingError, match=r"first non-empty line \(1 comma-separated") as exc:
        detect_format(secret)
    assert "hunter2" not in str(exc.value) and "/bin/bash" not in str(exc.value)
    code, err = _record(tmp_path, "secret.txt")
    assert code == 1 and "hunter2" not in err
