"""The console script ends its process itself once the command is done (``cli.app._exit``):
with the command's status as ``sys.exit`` gives it, after the exit handlers, with its output
flushed, and without the interpreter's teardown."""

from __future__ import annotations

import subprocess
import sys

import pytest

_CODE = (
    "import atexit, sys\n"
    "from gpdmp_cli.cli.app import _exit\n"
    "atexit.register(lambda: print('handler ran'))\n"
    "print('buffered', end=' ')\n"
    "_exit({code})\n"
)


@pytest.mark.parametrize(
    ("code", "status", "stderr"),
    [("0", 0, ""), ("None", 0, ""), ("3", 3, ""), ("258", 2, ""), ("'no model'", 1, "no model")],
)
def test_the_status_is_sys_exits_after_the_handlers(code: str, status: int, stderr: str) -> None:
    p = subprocess.run([sys.executable, "-c", _CODE.format(code=code)], capture_output=True,
                       text=True, timeout=120)  # fmt: skip
    assert p.returncode == status
    assert p.stdout == "buffered handler ran\n"  # the handler ran, the buffer was flushed
    assert p.stderr.strip() == stderr
