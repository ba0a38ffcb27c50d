"""Issue 24, items 8 and 9: the exit codes of a signal hold from the entry module's first
instruction (SIGINT 130, SIGTERM 143, one line "interrupted", during the ~0.6 s of imports
too), and a signal that arrives once the outputs are published reports them complete, exit 0.
The real console script runs in a subprocess (its handlers are installed only there)."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from typer.testing import CliRunner

from gpdmp_cli.cli.app import app
from gpdmp_cli.cli.common import AFTER_PUBLISHING
from gpdmp_cli.io import atomic
from gpdmp_cli.io.run_ids import run_id_of

GPDMP = Path(sys.executable).parent / "gpdmp"


@pytest.mark.skipif(not GPDMP.is_file(), reason="the gpdmp console script is not installed")
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
@pytest.mark.parametrize("delay_s", [0.1, 0.3])
def test_a_signal_during_the_imports_is_one_line(
    sig: signal.Signals, delay_s: float, robot_model: Path, tmp_path: Path
) -> None:
    """0.1 s and 0.3 s after the start the process is importing numpy, h5py, typer, ... (the
    interpreter's own start takes ~30 ms; before that a signal is Python's, not gpdmp's)."""
    shutil.copy(robot_model, tmp_path / "model.h5")
    p = subprocess.Popen([str(GPDMP), "replay", "model.h5", "--dt", "0.01", "-o", "r.h5"],
                         cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True)  # fmt: skip
    time.sleep(delay_s)
    p.send_signal(sig)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 128 + sig, (p.returncode, err)
    expected = "interrupted" if sig == signal.SIGINT else "interrupted (SIGTERM)"
    assert err.strip().splitlines() == [expected], err
    assert sorted(x.name for x in tmp_path.iterdir()) == ["model.h5"]


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_right_after_publishing_reports_success(
    sig: signal.Signals, robot_model: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The signal is sent during the last rename (held until the renames are done) and so
    delivered the moment the set is complete."""
    publish_one = atomic._publish_one
    count = [0]

    def publish_then_signal(tmp: str, target: atomic._Target) -> None:
        publish_one(tmp, target)
        count[0] += 1
        if count[0] == 3:  # r.h5, r.json, r.rrd
            os.kill(os.getpid(), sig)

    monkeypatch.setattr(atomic, "_publish_one", publish_then_signal)
    res = CliRunner().invoke(app, ["replay", str(robot_model), "--dt", "0.01", "--rerun", "save",
                                   "-o", str(tmp_path / "r.h5"), "--metrics",
                                   str(tmp_path / "r.json")])  # fmt: skip
    assert count[0] == 3
    assert res.exit_code == 0, res.output
    assert res.stderr.strip().splitlines()[-1] == f"{AFTER_PUBLISHING} ({sig.name})"
    ids = {run_id_of(tmp_path / n) for n in ("r.h5", "r.json", "r.rrd")}
    assert len(ids) == 1 and None not in ids


def test_a_signal_before_publishing_still_interrupts(
    robot_model: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Control: the same signal one step earlier (before the renames) is "interrupted", 143,
    and nothing is published."""
    publish = atomic.OutputRun.publish

    def signal_then_publish(self: atomic.OutputRun) -> None:
        os.kill(os.getpid(), signal.SIGTERM)
        publish(self)

    monkeypatch.setattr(atomic.OutputRun, "publish", signal_then_publish)
    res = CliRunner().invoke(app, ["replay", str(robot_model), "--dt", "0.01",
                                   "-o", str(tmp_path / "r.h5")])  # fmt: skip
    assert res.exit_code == 143, res.output
    assert res.stderr.strip().splitlines()[-1] == "interrupted (SIGTERM)"
    assert list(tmp_path.iterdir()) == []


def _frame_of(module: str):  # type: ignore[no-untyped-def]
    """A live frame of code whose module is ``module`` (as numba's own Python code is)."""
    scope: dict = {"__name__": module}
    exec("import sys\ndef here():\n    return sys._getframe()\n", scope)
    return scope["here"]()


def test_no_interrupt_is_raised_inside_numba_or_llvmlite(monkeypatch: pytest.MonkeyPatch) -> None:
    """A signal that lands while numba compiles or loads a cached kernel (LLVM calls back into
    Python there) is sent again later instead of raised inside the callback: raised there, it
    is swallowed and hands LLVM an invalid buffer (a SIGSEGV, seen in the random-kill test).
    Outside, SIGINT raises KeyboardInterrupt and SIGTERM Terminated."""
    from gpdmp_cli.cli import common

    sent: list[signal.Signals] = []
    monkeypatch.setattr(common, "_resend", sent.append)
    for module in ("numba.core.caching", "llvmlite.binding.executionengine"):
        for sig in (signal.SIGINT, signal.SIGTERM):
            common._on_signal(sig, _frame_of(module))  # returns: no exception
    assert sent == [signal.SIGINT, signal.SIGTERM] * 2
    inner = _frame_of("gpdmp_cli.core.dmp.train")
    with pytest.raises(KeyboardInterrupt):
        common._on_signal(signal.SIGINT, inner)
    with pytest.raises(common.Terminated):
        common._on_signal(signal.SIGTERM, inner)
    assert not common._in_compiler(inner) and common._in_compiler(_frame_of("numba"))
    assert len(sent) == 4


def test_a_deferred_signal_is_sent_again() -> None:
    """``_resend`` delivers the signal to this process after RESEND_DELAY_S."""
    from gpdmp_cli.cli import common

    got: list[int] = []
    old = signal.signal(signal.SIGUSR1, lambda s, _f: got.append(s))
    try:
        common._resend(signal.SIGUSR1)
        deadline = time.monotonic() + 5.0
        while not got and time.monotonic() < deadline:
            time.sleep(0.01)
    finally:
        signal.signal(signal.SIGUSR1, old)
        common._RESENDS.clear()
    assert got == [signal.SIGUSR1]
