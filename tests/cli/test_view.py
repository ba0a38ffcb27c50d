"""``gpdmp inspect FILE.rrd`` says what a Rerun recording holds; ``gpdmp view`` opens one."""

from __future__ import annotations

from pathlib import Path

import pytest
import rerun as rr
from typer.testing import CliRunner

from gpdmp_cli.cli import app as app_module


def run(*args: object):
    return CliRunner().invoke(app_module.app, [str(a) for a in args])


def _rrd(path: Path) -> Path:
    """A small recording laid out as gpdmp's scene: an arm, the object, a signal, 0..2 s."""
    rec = rr.RecordingStream("gpdmp-test", recording_id="0123456789abcdef0123456789abcdef")
    rec.save(str(path))
    for k in range(3):
        rec.set_time("time", duration=float(k))
        rec.log("/left/path", rr.Points3D([[0.0, 0.0, 0.1 * k]]))
        rec.log("/object/left-right", rr.LineStrips3D([[[0, 0, 0], [0.4, 0, 0]]]))
        rec.log("/signals/kappa/left", rr.Scalars(1.0 + k))
    rec.flush()
    del rec
    return path


def test_inspect_says_what_an_rrd_holds_and_how_to_open_it(tmp_path: Path) -> None:
    f = _rrd(tmp_path / "r.rrd")
    res = run("inspect", f)
    assert res.exit_code == 0, res.output
    lines = res.output.splitlines()
    assert lines[0].startswith(f"{f}: Rerun recording, ") and "3 entities" in lines[0]
    assert "  run id: 0123456789abcdef0123456789abcdef" in lines
    assert "  agents: left" in lines
    assert "  time line 'time': 0 .. 2 s" in lines
    assert any(ln.startswith(f"  open it: gpdmp view {f}") for ln in lines)


def test_inspect_of_a_broken_rrd_is_one_line(tmp_path: Path) -> None:
    bad = tmp_path / "bad.rrd"
    bad.write_bytes(b"not a recording")
    res = run("inspect", bad)
    assert res.exit_code == 1 and "Traceback" not in res.output
    err = res.stderr.strip()
    assert err.startswith(f"error: {bad} is not a Rerun recording (.rrd)") and "\n" not in err
    assert err.endswith("write it again with gpdmp replay")


def test_view_runs_the_viewer_on_the_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    f = _rrd(tmp_path / "r.rrd")
    seen = tmp_path / "args.txt"
    fake = tmp_path / "rerun"
    fake.write_text(f'#!/bin/sh\necho "$@" > {seen}\n')
    fake.chmod(0o755)
    import gpdmp_cli.viz.rerun.sinks as sinks

    monkeypatch.setattr(sinks, "viewer_executable", lambda: str(fake))
    res = run("view", f)
    assert res.exit_code == 0, res.output
    assert seen.read_text().strip() == str(f)


def test_view_errors_are_one_line(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    res = run("view", tmp_path / "none.rrd")
    assert res.exit_code == 1 and "no such file" in res.stderr
    f = _rrd(tmp_path / "r.rrd")
    import gpdmp_cli.viz.rerun.sinks as sinks

    monkeypatch.setattr(sinks, "viewer_executable", lambda: None)
    res = run("view", f)
    assert res.exit_code == 1 and "no `rerun` viewer executable" in res.stderr
    failing = tmp_path / "rerun"
    failing.write_text("#!/bin/sh\nexit 3\n")
    failing.chmod(0o755)
    monkeypatch.setattr(sinks, "viewer_executable", lambda: str(failing))
    res = run("view", f)
    assert res.exit_code == 1 and "ended with exit code 3 (no display?)" in res.stderr
