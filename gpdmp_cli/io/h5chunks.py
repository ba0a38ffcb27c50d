"""Compressed HDF5 time series with their chunks deflated in threads.

A dataset created with ``compression="gzip", shuffle=True`` runs HDF5's filter pipeline
(byte shuffle, then zlib's deflate) on each chunk inside one ``H5Dwrite`` call, on one core
and under h5py's lock. ``DeflatedSeries`` runs the same two filters itself, on every core
(zlib releases the GIL), and hands HDF5 the finished chunks (``write_direct_chunk``). The
file declares the same filter pipeline and the chunks hold the same bytes as HDF5's (the
same zlib stream of the same shuffled bytes; a test compares them), so any HDF5 reader
reads it as before. The Exp 2 replay (31 series, 42 MB before compression): 0.4-0.7 s of
one core's deflate, spread over both.

Rules (HDF5's, which the chunks must follow):

- chunk shape: h5py's own choice for the dataset (``chunks=True``), read back from it;
- the byte shuffle: a chunk of k elements of s bytes is stored as byte 0 of every element,
  then byte 1, ... (the chunk viewed as (k, s) bytes, transposed);
- an edge chunk is stored whole, its part beyond the dataset the fill value (0);
- deflate: ``zlib.compress(level)``, the zlib stream HDF5's filter writes
  (``compress2``).
"""

from __future__ import annotations

import os
import zlib
from collections.abc import Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from itertools import product
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import h5py

#: zlib level of the series (1: the fastest; 64 MB -> 14 MB for the Exp 2 replay).
LEVEL = 1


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
        ((row + off[0], *off[1:]), zlib.compress(raw, LEVEL)) for off, raw in _chunks(a, chunks)
    ]


class DeflatedSeries:
    """Datasets created at once (in the caller's order), their chunks deflated in a thread
    pool and written by ``finish`` (in the order of ``put``). Use as a context manager around
    the writes of one file, inside the file's own ``with``."""

    def __init__(self, workers: int | None = None) -> None:
        self._pool = ThreadPoolExecutor(max_workers=workers or os.cpu_count() or 1)
        self._pending: list[tuple[h5py.Dataset, list[Future]]] = []

    def put(self, g: h5py.Group, name: str, a: np.ndarray) -> None:
        """Create ``g[name]`` like ``a`` (chunked, shuffle + gzip ``LEVEL``); its data is
        written by ``finish``."""
        d = g.create_dataset(name, shape=a.shape, dtype=a.dtype, chunks=True,
                             compression="gzip", compression_opts=LEVEL, shuffle=True)  # fmt: skip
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
