"""Shared HDF5 helpers: checked opening of gpdmp files (writing: ``io.atomic``) and their
content digest.

The digest (root attribute ``digest``, ``"sha256:<hex>"``) covers every dataset and every
attribute of a file but itself; the writers of demos.h5 and model.h5 store it as their last
step and the readers compare it, so that a file changed after gpdmp wrote it (by an editor,
a script, a bit flip) is refused by name instead of replayed.
"""

from __future__ import annotations

import hashlib
import os
import warnings
import zlib
from collections.abc import Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from itertools import product
from pathlib import Path

import h5py
import numpy as np

from gpdmp_cli.errors import GpdmpWarning, ModelFileError
from gpdmp_cli.io.atomic import SCHEMA_MAJOR
from gpdmp_cli.io.h5guard import check_contained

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
    any data is read (``io.h5guard``).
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


# Compressed time series with their chunks deflated in threads (``DeflatedSeries``):
# Compressed HDF5 time series with their chunks deflated in threads.
#
# A dataset created with ``compression="gzip", shuffle=True`` runs HDF5's filter pipeline
# (byte shuffle, then zlib's deflate) on each chunk inside one ``H5Dwrite`` call, on one core
# and under h5py's lock. ``DeflatedSeries`` runs the same two filters itself, on every core
# (zlib releases the GIL), and hands HDF5 the finished chunks (``write_direct_chunk``). The
# file declares the same filter pipeline and the chunks hold the same bytes as HDF5's (the
# same zlib stream of the same shuffled bytes; a test compares them), so any HDF5 reader
# reads it as before. The Exp 2 replay (31 series, 42 MB before compression): 0.4-0.7 s of
# one core's deflate, spread over both.
#
# Rules (HDF5's, which the chunks must follow):
#
# - chunk shape: h5py's own choice for the dataset (``chunks=True``), read back from it;
# - the byte shuffle: a chunk of k elements of s bytes is stored as byte 0 of every element,
#   then byte 1, ... (the chunk viewed as (k, s) bytes, transposed);
# - an edge chunk is stored whole, its part beyond the dataset the fill value (0);
# - deflate: ``zlib.compress(level)``, the zlib stream HDF5's filter writes
#   (``compress2``).

#: zlib level of ``DeflatedSeries`` (1: the fastest; 64 MB -> 14 MB for the Exp 2 replay).
DEFLATE_LEVEL = 1


def _chunks(a: np.ndarray, chunks: tuple[int, ...]) -> Iterator[tuple[tuple[int, ...], bytes]]:
    """(offset, shuffled bytes) of every chunk of ``a`` in HDF5's order (row-major over the
    chunk grid), edge chunks padded with zeros."""
    grid = [range(0, n, c) for n, c in zip(a.shape, chunks, strict=True)]
    for offset in product(*grid):
        block = a[tuple(slice(o, o + c) for o, c in zip(offset, chunks, strict=True))]
        if block.shape != chunks:
            full = np.zeros(chunks, dtype=a.dtype)
            full[tuple(slice(0, n) for n in block.shape)] = block
            block = full
        raw = np.ascontiguousarray(block).reshape(-1).view(np.uint8)
        yield offset, raw.reshape(-1, a.itemsize).T.tobytes()


def _deflate(
    a: np.ndarray, chunks: tuple[int, ...], row: int
) -> list[tuple[tuple[int, ...], bytes]]:
    """Every chunk of ``a`` (rows ``row`` on of the dataset), shuffled and deflated."""
    return [
        ((row + off[0], *off[1:]), zlib.compress(raw, DEFLATE_LEVEL))
        for off, raw in _chunks(a, chunks)
    ]


class DeflatedSeries:
    """Datasets created at once (in the caller's order), their chunks deflated in a thread
    pool and written by ``finish`` (in the order of ``put``). Use as a context manager around
    the writes of one file, inside the file's own ``with``."""

    def __init__(self, workers: int | None = None) -> None:
        self._pool = ThreadPoolExecutor(max_workers=workers or os.cpu_count() or 1)
        self._pending: list[tuple[h5py.Dataset, list[Future]]] = []

    def put(self, g: h5py.Group, name: str, a: np.ndarray) -> None:
        """Create ``g[name]`` like ``a`` (chunked, shuffle + gzip ``DEFLATE_LEVEL``); its data is
        written by ``finish``."""
        d = g.create_dataset(name, shape=a.shape, dtype=a.dtype, chunks=True, shuffle=True,
                             compression="gzip", compression_opts=DEFLATE_LEVEL)  # fmt: skip
        chunks = d.chunks
        assert chunks is not None
        # about 8 tasks per dataset: enough to share out, few enough to stay cheap
        rows = max(chunks[0], -(-a.shape[0] // 8 // chunks[0]) * chunks[0])
        parts = [self._pool.submit(_deflate, a[r : r + rows], chunks, r)
                 for r in range(0, a.shape[0], rows)]  # fmt: skip
        self._pending.append((d, parts))

    def finish(self) -> None:
        """Write every chunk (waits for the deflating)."""
        for d, parts in self._pending:
            for part in parts:
                for offset, data in part.result():
                    d.id.write_direct_chunk(offset, data)
        self._pending.clear()

    def __enter__(self) -> DeflatedSeries:
        return self

    def __exit__(self, *exc: object) -> None:
        try:
            if exc[0] is None:
                self.finish()
        finally:
            self._pool.shutdown(wait=True, cancel_futures=True)
