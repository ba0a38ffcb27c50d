"""Compressed HDF5 time series with their chunks deflated in threads, and ahead of their file.

A dataset created with ``compression="gzip", shuffle=True`` runs HDF5's filter pipeline (byte
shuffle, then zlib's deflate) on each chunk inside one ``H5Dwrite`` call, on one core and under
h5py's lock. ``DeflatedSeries`` runs the same two filters itself, on every core (zlib releases
the GIL), and hands HDF5 the finished chunks (``write_direct_chunk``). The file declares the
same filter pipeline and the chunks hold the same bytes as HDF5's (the same zlib stream of the
same shuffled bytes; a test compares them), so any HDF5 reader reads it as before. The Exp 2
replay (31 series, 42 MB before compression): 0.4-0.7 s of one core's deflate, spread over both.

``SeriesPacker`` starts that work before the file exists: a replay packs the rollout's series
as soon as the simulation ends and the arms' once the IK has solved them, on one thread at the
lowest priority (nice 19 on Linux), so the deflating fills the core that imports the robot code
or checks collisions alone and yields to the IK's two threads. ``DeflatedSeries.put_packed``
then writes a packed series; a part its thread has not started yet is deflated by the file's
own threads instead (on a busy machine the low-priority thread may hardly run).

Rules (HDF5's, which the chunks must follow):

- chunk shape: h5py's own choice for the dataset (``chunks=True``); a packed series asks for it
  on an in-memory file (``chunk_shape``), the same call;
- the byte shuffle: a chunk of k elements of s bytes is stored as byte 0 of every element, then
  byte 1, ... (the chunk viewed as (k, s) bytes, transposed);
- an edge chunk is stored whole, its part beyond the dataset the fill value (0);
- deflate: ``zlib.compress(level)``, the zlib stream HDF5's filter writes (``compress2``).
"""

from __future__ import annotations

import os
import sys
import threading
import zlib
from collections.abc import Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from itertools import count, product

import h5py
import numpy as np

#: zlib level of ``DeflatedSeries`` (1: the fastest; 64 MB -> 14 MB for the Exp 2 replay).
DEFLATE_LEVEL = 1

#: The nice value of ``SeriesPacker``'s thread (19: it runs only on a core nothing else wants).
PACKER_NICE = 19

_CREATE = {"shuffle": True, "compression": "gzip", "compression_opts": DEFLATE_LEVEL}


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
    a: np.ndarray, chunks: tuple[int, ...], row: int, dtype: np.dtype | None = None
) -> list[tuple[tuple[int, ...], bytes]]:
    """Every chunk of ``a`` (rows ``row`` on of the dataset), as ``dtype`` (None: its own),
    shuffled and deflated."""
    if dtype is not None:
        a = a.astype(dtype, copy=False)
    return [
        ((row + off[0], *off[1:]), zlib.compress(raw, DEFLATE_LEVEL))
        for off, raw in _chunks(a, chunks)
    ]


def _tasks(n: int, chunks: tuple[int, ...]) -> list[slice]:
    """The rows of each deflating task of a dataset of n rows: about 8 per dataset, enough to
    share out, few enough to stay cheap, each a whole number of chunks."""
    rows = max(chunks[0], -(-n // 8 // chunks[0]) * chunks[0])
    return [slice(r, min(r + rows, n)) for r in range(0, n, rows)]


@dataclass
class Packed:
    """A series deflated ahead of its file (``SeriesPacker.pack``): source (T, ...), the array
    it was packed from (kept, so that its memory is not reused while packed); dtype, the type
    it is stored as (converted in the deflating thread); chunks, its chunk shape; parts: per
    task its rows and the future of their chunks (``_deflate``)."""

    source: np.ndarray
    dtype: np.dtype
    chunks: tuple[int, ...]
    parts: list[tuple[slice, Future]]

    def cancel(self) -> None:
        """Cancel the parts not started yet."""
        for _, future in self.parts:
            future.cancel()


def _lower_priority() -> None:
    """Give the calling thread the nice value PACKER_NICE (Linux: a thread has its own; on
    other systems setpriority would change the whole process, so nothing is done)."""
    if sys.platform.startswith("linux") and hasattr(os, "setpriority"):
        try:
            os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), PACKER_NICE)
        except OSError:  # not allowed here: the thread keeps the process's priority
            pass


class SeriesPacker:
    """Series deflated before their file is open (module docstring), keyed by their path in
    the file. Use as a context manager: leaving it cancels what was not taken."""

    def __init__(self) -> None:
        self._pool = ThreadPoolExecutor(
            max_workers=1, thread_name_prefix="gpdmp-pack", initializer=_lower_priority
        )
        self._packs: dict[str, Packed] = {}
        self._probe = h5py.File(f"gpdmp-chunks-{id(self)}", "w", driver="core",
                                backing_store=False)  # fmt: skip
        self._names = count()
        self._shapes: dict[tuple[tuple[int, ...], str], tuple[int, ...]] = {}

    def chunk_shape(self, shape: tuple[int, ...], dtype: np.dtype) -> tuple[int, ...]:
        """h5py's chunk shape for a dataset of ``shape`` and ``dtype`` (``chunks=True``, the
        filters of ``DeflatedSeries``), asked of an in-memory file once per shape and type."""
        key = (tuple(shape), np.dtype(dtype).str)
        if key not in self._shapes:
            d = self._probe.create_dataset(str(next(self._names)), shape=shape, dtype=dtype,
                                           chunks=True, **_CREATE)  # fmt: skip
            assert d.chunks is not None  # chunks=True
            self._shapes[key] = tuple(d.chunks)
        return self._shapes[key]

    def pack(self, key: str, source: np.ndarray, dtype: np.dtype) -> None:
        """Start deflating ``source`` as ``dtype`` for ``key``, unless it is already packed
        there. The array must not change afterwards."""
        old = self._packs.get(key)
        if old is not None:
            if _same(old.source, source):
                return
            old.cancel()
        dtype = np.dtype(dtype)
        chunks = self.chunk_shape(source.shape, dtype)
        parts = [(rows, self._pool.submit(_deflate, source[rows], chunks, rows.start, dtype))
                 for rows in _tasks(source.shape[0], chunks)]  # fmt: skip
        self._packs[key] = Packed(source, dtype, chunks, parts)

    def take(self, key: str, source: np.ndarray) -> Packed | None:
        """The series packed for ``key`` if it was packed from this very ``source`` (the same
        memory, shape, strides and dtype), else None (a stale one is dropped)."""
        p = self._packs.pop(key, None)
        if p is None:
            return None
        if not _same(p.source, source):
            p.cancel()
            return None
        return p

    def close(self) -> None:
        """Cancel every part not started and wait for the one running."""
        for p in self._packs.values():
            p.cancel()
        self._packs.clear()
        self._pool.shutdown(wait=True, cancel_futures=True)
        self._probe.close()

    def __enter__(self) -> SeriesPacker:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    """a and b view the same memory the same way (data pointer, shape, strides, dtype)."""
    return a.__array_interface__ == b.__array_interface__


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
        d = g.create_dataset(name, shape=a.shape, dtype=a.dtype, chunks=True, **_CREATE)
        chunks = d.chunks
        assert chunks is not None
        parts = [self._pool.submit(_deflate, a[rows], chunks, rows.start)
                 for rows in _tasks(a.shape[0], chunks)]  # fmt: skip
        self._pending.append((d, parts))

    def put_packed(self, g: h5py.Group, name: str, packed: Packed) -> None:
        """Create ``g[name]`` for a series deflated ahead (``SeriesPacker``): the parts its
        thread has not started are deflated here instead."""
        a, chunks = packed.source, packed.chunks
        d = g.create_dataset(name, shape=a.shape, dtype=packed.dtype, chunks=chunks, **_CREATE)
        parts = [self._pool.submit(_deflate, a[rows], chunks, rows.start, packed.dtype)
                 if future.cancel() else future for rows, future in packed.parts]  # fmt: skip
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
