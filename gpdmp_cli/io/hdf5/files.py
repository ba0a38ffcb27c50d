"""Shared HDF5 helpers: checked opening of gpdmp files (writing: ``io.atomic``) and their
content digest.

The digest (root attribute ``digest``, ``"sha256:<hex>"``) covers every dataset and every
attribute of a file but itself; the writers of demos.h5 and model.h5 store it as their last
step and the readers compare it, so that a file changed after gpdmp wrote it (by an editor,
a script, a bit flip) is refused by name instead of replayed.
"""

from __future__ import annotations

import hashlib
import warnings
from pathlib import Path

import h5py
import numpy as np

from gpdmp_cli.errors import GpdmpWarning, ModelFileError
from gpdmp_cli.io.atomic import SCHEMA_MAJOR
from gpdmp_cli.io.hdf5.guard import check_contained

#: How to replace a gpdmp file of each format (the end of a refusal's message).
REMEDIES = {
    "gpdmp-demos": "re-create it with gpdmp record",
    "gpdmp-model": "re-create it with gpdmp train",
    "gpdmp-replay": "re-create it with gpdmp replay",
}


def open_gpdmp_h5(path: str | Path, fmt: str | None = None) -> h5py.File:
    """Open a gpdmp HDF5 file for reading and check its ``format`` and major schema version.

    fmt: the expected format ("gpdmp-demos", "gpdmp-model", "gpdmp-replay"), or None for any.
    A file that points outside itself or declares more than gpdmp reads is refused before
    any data is read (``io.hdf5.guard``).
    """
    p = Path(path)
    if p.is_dir():
        raise ModelFileError(f"{p} is a folder; give a gpdmp .h5 file (demos, model or replay)")
    if p.exists() and not p.is_file():
        raise ModelFileError(f"{p} is not a regular file; give a gpdmp .h5 file")
    if not p.is_file():
        raise ModelFileError(f"{p} does not exist")
    try:
        f = h5py.File(p, "r")
    except OSError:
        raise ModelFileError(f"{p} is not an HDF5 file (or it is truncated)") from None
    try:
        check_contained(f, p, ModelFileError, REMEDIES.get(fmt or "", "give a file gpdmp wrote"))
    except BaseException:
        f.close()
        raise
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


#: The root attribute that holds a file's content digest (``content_digest``).
DIGEST_ATTR = "digest"


def _framed(h: hashlib._Hash, data: bytes) -> None:
    """Feed ``data`` to ``h`` with its length in front, so that no two sequences of fields
    hash alike (``"ab", "c"`` vs ``"a", "bc"``)."""
    h.update(len(data).to_bytes(8, "little"))
    h.update(data)


def _value_bytes(value: object) -> bytes:
    """A deterministic encoding of an HDF5 attribute or dataset value: strings as UTF-8,
    numbers and arrays as dtype, shape and raw bytes, object and string arrays element by
    element (their raw bytes would be pointers)."""
    if isinstance(value, str):
        return b"s" + value.encode("utf-8", "surrogatepass")
    if isinstance(value, bytes):
        return b"b" + value
    if isinstance(value, h5py.Empty):
        return b"e" + str(value.dtype).encode()
    arr = np.asarray(value)
    head = f"{arr.dtype.str}{arr.shape}".encode()
    if arr.dtype.kind in "OU":
        h = hashlib.sha256(head)
        for item in arr.ravel():
            _framed(h, _value_bytes(item))
        return b"o" + h.digest()
    return b"a" + head + arr.tobytes()


def content_digest(f: h5py.File) -> str:
    """``"sha256:<hex>"`` over every dataset (sorted by full name: name, dtype, shape, raw
    bytes) and every attribute of every group and dataset (sorted by name), the root's
    ``digest`` attribute excepted. Equal for equal contents, whatever the HDF5 layout."""
    objects: list[tuple[str, h5py.Group | h5py.Dataset]] = [("/", f)]
    f.visititems(lambda name, obj: objects.append((f"/{name}", obj)))
    h = hashlib.sha256(b"gpdmp content digest 1")
    for name, obj in sorted(objects, key=lambda item: item[0]):
        _framed(h, name.encode("utf-8", "surrogatepass"))
        if isinstance(obj, h5py.Dataset):
            _framed(h, b"D" + f"{obj.dtype.str}{obj.shape}".encode())
            _framed(h, _value_bytes(obj[()]))
        else:
            _framed(h, b"G")
        for key in sorted(obj.attrs):
            if obj is f and key == DIGEST_ATTR:
                continue
            _framed(h, key.encode("utf-8", "surrogatepass"))
            _framed(h, _value_bytes(obj.attrs[key]))
    return f"sha256:{h.hexdigest()}"


def store_digest(f: h5py.File) -> None:
    """Store the file's ``content_digest`` as its root attribute ``digest`` (the last step of
    writing it: anything written after would not match)."""
    f.attrs[DIGEST_ATTR] = content_digest(f)


def check_digest(f: h5py.File, path: str | Path, remedy: str) -> None:
    """Compare the stored digest with the contents: a mismatch is a ModelFileError; a file
    without one (written before gpdmp stored them) is read with a GpdmpWarning.

    remedy: how to re-create the file, e.g. "re-create it with gpdmp train".
    """
    stored = f.attrs.get(DIGEST_ATTR)
    if stored is None:
        warnings.warn(
            f"{path} has no content digest (written before gpdmp checked them); it is read "
            f"without that check — {remedy} to add one",
            GpdmpWarning,
            stacklevel=3,
        )
        return
    stored = stored.decode() if isinstance(stored, bytes) else str(stored)
    found = content_digest(f)
    if stored != found:
        raise ModelFileError(
            f"{path} is corrupt or was edited: its content digest does not match (stored "
            f"{stored[:19]}..., contents {found[:19]}...); {remedy}"
        )
