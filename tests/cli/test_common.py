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
