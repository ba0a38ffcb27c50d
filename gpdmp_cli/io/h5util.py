"""Shared HDF5 helpers: checked opening of gpdmp files (writing: ``io.atomic``)."""

from __future__ import annotations

from pathlib import Path

import h5py

from gpdmp_cli.errors import ModelFileError
from gpdmp_cli.io.atomic import SCHEMA_MAJOR


def open_gpdmp_h5(path: str | Path, fmt: str | None = None) -> h5py.File:
    """Open a gpdmp HDF5 file for reading and check its ``format`` and major schema version.

    fmt: the expected format ("gpdmp-demos", "gpdmp-model", "gpdmp-replay"), or None for any.
    """
    p = Path(path)
    if not p.is_file():
        raise ModelFileError(f"{p} does not exist")
    try:
        f = h5py.File(p, "r")
    except OSError:
        raise ModelFileError(f"{p} is not an HDF5 file") from None
    got = f.attrs.get("format")
    got = got.decode() if isinstance(got, bytes) else got
    if not isinstance(got, str) or not got.startswith("gpdmp-"):
        f.close()
        raise ModelFileError(
            f"{p} is an HDF5 file but not one gpdmp wrote (no gpdmp 'format' attribute)"
        )
    if fmt is not None and got != fmt:
        f.close()
        raise ModelFileError(f"{p} is a {got} file, expected a {fmt} file")
    version = str(f.attrs.get("schema_version", "0"))
    try:
        major = int(version.split(".")[0])
    except ValueError:
        major = -1
    if major != SCHEMA_MAJOR:
        f.close()
        raise ModelFileError(
            f"{p} has schema version {version}; this gpdmp reads {SCHEMA_MAJOR}.x — "
            "re-create the file with this version of gpdmp"
        )
    return f
