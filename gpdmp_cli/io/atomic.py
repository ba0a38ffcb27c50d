"""Atomic outputs: every file gpdmp writes is written to a temp file beside its target, synced,
and moved onto the target only when it is complete, so that an error leaves the target as it
was. Several files of one result are published together (``AtomicFiles``).

Temp names are ``.<target name>.<random>.tmp`` in the target's folder (same file system, so
the final ``os.replace`` is atomic); they get the usual file mode (umask applied) on publish.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

import h5py

from gpdmp_cli.errors import ModelFileError

SCHEMA_MAJOR = 1
SCHEMA_VERSION = "1.0"


def _temp_beside(target: Path) -> str:
    folder = target.resolve().parent
    if not folder.is_dir():
        raise ModelFileError(f"cannot write {target}: folder {target.parent} does not exist")
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=folder)
    os.close(fd)
    return tmp


def _sync(path: str) -> None:
    with open(path, "rb") as fh:
        os.fsync(fh.fileno())


def publish(tmp: str | Path, target: str | Path) -> None:
    """Give a finished temp file the usual mode (mkstemp makes 0600) and move it onto target."""
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)
    os.replace(tmp, target)


class AtomicFiles:
    """A group of output files published together: ``open(target)`` gives a file object on a
    temp file beside ``target``; leaving the ``with`` block normally syncs and publishes every
    one, an exception removes them all and leaves every target as it was."""

    def __init__(self) -> None:
        self._pending: list[tuple[str, Path]] = []

    def __enter__(self) -> AtomicFiles:
        return self

    def temp_for(self, target: str | Path) -> str:
        """A temp file beside ``target`` (registered for publishing); its path."""
        tmp = _temp_beside(Path(target))
        self._pending.append((tmp, Path(target)))
        return tmp

    def open(self, target: str | Path, mode: str = "w", encoding: str | None = None) -> IO[Any]:
        """A file object on the temp file of ``target`` (text mode "w" or binary "wb")."""
        return open(self.temp_for(target), mode, encoding=encoding)

    def __exit__(self, exc_type: object, exc: object, tb: object) -> None:
        try:
            if exc_type is None:
                for tmp, _ in self._pending:
                    _sync(tmp)
                for tmp, target in self._pending:
                    publish(tmp, target)
        finally:
            for tmp, _ in self._pending:
                with contextlib.suppress(OSError):
                    os.unlink(tmp)


def write_bytes_atomic(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (on any exception ``path`` is left as it was)."""
    with AtomicFiles() as out, out.open(path, "wb") as fh:
        fh.write(data)


@contextlib.contextmanager
def atomic_h5(path: str | Path, fmt: str) -> Iterator[h5py.File]:
    """Write an HDF5 file atomically; the root gets the attributes ``format`` (= ``fmt``) and
    ``schema_version``."""
    with AtomicFiles() as out:
        tmp = out.temp_for(path)
        with h5py.File(tmp, "w") as f:
            f.attrs["format"] = fmt
            f.attrs["schema_version"] = SCHEMA_VERSION
            yield f
