"""``gpdmp warm-up``: its four steps in order, each with a progress line, and a short replay
of the bundled model that writes nothing where the user is (the bundled model is the small
robot scene here: recording and training Exp 2 is the bundled tests' job; the native library's
build is tests/native/test_build.py's, in a process of its own)."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from typer.testing import CliRunner

from gpdmp_cli.cli.app import app
from gpdmp_cli.pipeline import bundled, native_build


def test_warm_up_runs_its_steps_with_a_line_each(
    robot_model: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    model = tmp_path / "model.h5"
    shutil.copy(robot_model, model)
    monkeypatch.setattr(bundled, "prepare_bundled", lambda echo: model)
    built: list[bool] = []
    monkeypatch.setattr(native_build, "build_native", lambda echo: built.append(True) or True)
    monkeypatch.chdir(tmp_path)
    res = CliRunner().invoke(app, ["warm-up"])
    assert res.exit_code == 0, res.output
    starts = [ln for ln in res.stderr.splitlines() if ln.endswith(" ...") and "warm-up" in ln]
    dones = [ln for ln in res.stderr.splitlines() if ": done in " in ln]
    assert [ln.split(":")[0] for ln in starts] == [f"warm-up {k} of 4" for k in (1, 2, 3, 4)]
    assert len(dones) == 4 and built == [True]
    assert "`gpdmp replay` now starts warm" in res.stdout
    assert sorted(p.name for p in tmp_path.iterdir()) == ["model.h5"]  # nothing written here
