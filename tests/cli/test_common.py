"""cli.common.guarded: an interrupt that reaches the command wrapped in another exception (numba's
dispatcher turns an exception raised while it runs Python code, e.g. the SIGTERM handler's
Terminated during the load of a cached kernel, into a SystemError) is still "interrupted"."""

from __future__ import annotations

import pytest
import typer

from gpdmp_cli.cli.common import EXIT_SIGINT, EXIT_SIGTERM, Terminated, guarded


def _wrapped(inner: BaseException) -> None:
    try:
        raise inner
    except BaseException as exc:
        raise SystemError("CPUDispatcher(...) returned a result with an exception set") from exc


@pytest.mark.parametrize(
    ("inner", "code", "line"),
    [(Terminated(), EXIT_SIGTERM, "interrupted (SIGTERM)"),
     (KeyboardInterrupt(), EXIT_SIGINT, "interrupted")],
)  # fmt: skip
def test_a_wrapped_interrupt_is_an_interrupt(
    inner: BaseException, code: int, line: str, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(typer.Exit) as exit_info:
        guarded(lambda: _wrapped(inner))()
    assert exit_info.value.exit_code == code
    assert capsys.readouterr().err.strip() == line


def test_another_system_error_is_not_swallowed() -> None:
    with pytest.raises(SystemError):
        guarded(lambda: _wrapped(ValueError("a real bug")))()


def test_an_interrupt_python_cannot_raise_is_delivered_again(
    capsys: pytest.CaptureFixture[str],
) -> None:
    """A SIGINT that lands in a weakref callback during garbage collection is "ignored" by
    Python (it prints "Exception ignored in ..." and goes on); under ``guarded`` it is sent
    again and the command stops as interrupted, without that message."""
    import gc
    import time
    import weakref

    class Thing:
        pass

    def command() -> None:
        thing = Thing()
        weakref.finalize(thing, _raise_keyboard_interrupt)
        del thing
        gc.collect()  # the finalizer runs here; its KeyboardInterrupt is unraisable
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline:  # the signal sent again arrives in this loop
            time.sleep(0.01)
        raise AssertionError("the interrupt was lost")

    with pytest.raises(typer.Exit) as exit_info:
        guarded(command)()
    assert exit_info.value.exit_code == EXIT_SIGINT
    err = capsys.readouterr().err
    assert err.strip() == "interrupted" and "Exception ignored" not in err


def _raise_keyboard_interrupt() -> None:
    raise KeyboardInterrupt
