"""io.hdf5.deflated.DeflatedSeries: the chunks it deflates in threads are the bytes HDF5's own
filter pipeline writes, so the file reads back the same in any HDF5 tool."""

from __future__ import annotations

import threading

import h5py
import numpy as np
import pytest

from gpdmp_cli.io.hdf5.deflated import DeflatedSeries, SeriesPacker


def _series(rng: np.random.Generator) -> dict[str, np.ndarray]:
    t = np.linspace(0.0, 15.0, 15_001)  # not a multiple of any chunk: edge chunks
    return {
        "t": t,
        "x": np.stack([np.sin(t), np.cos(3 * t), t**2], axis=1),
        "f32": rng.standard_normal((15_001, 7)).astype(np.float32),
        "flags": rng.random(15_001) < 0.01,
        "leader": (t > 7.5).astype(np.int64),
        "nan": np.where(t > 3, np.nan, t).astype(np.float32),
    }


@pytest.mark.parametrize("workers", [1, 3])
def test_chunks_equal_hdf5s_own(tmp_path, workers):
    data = _series(np.random.default_rng(0))
    with h5py.File(tmp_path / "hdf5.h5", "w") as f:
        for name, a in data.items():
            f.create_dataset(name, data=a, chunks=True, compression="gzip",
                             compression_opts=1, shuffle=True)  # fmt: skip
    with h5py.File(tmp_path / "ours.h5", "w") as f, DeflatedSeries(workers) as series:
        for name, a in data.items():
            series.put(f, name, a)
    with h5py.File(tmp_path / "hdf5.h5") as ref, h5py.File(tmp_path / "ours.h5") as ours:
        for name, a in data.items():
            r, o = ref[name], ours[name]
            assert (o.chunks, o.compression, o.compression_opts, o.shuffle) == (
                r.chunks, r.compression, r.compression_opts, r.shuffle)  # fmt: skip
            assert o.dtype == r.dtype and o[()].tobytes() == a.tobytes()
            n = r.id.get_num_chunks()
            assert o.id.get_num_chunks() == n > 1
            for i in range(n):
                offset = r.id.get_chunk_info(i).chunk_offset
                assert o.id.read_direct_chunk(offset) == r.id.read_direct_chunk(offset)


def test_an_error_in_the_block_writes_nothing_more(tmp_path):
    with pytest.raises(RuntimeError, match="stop"):
        with h5py.File(tmp_path / "ours.h5", "w") as f, DeflatedSeries() as series:
            series.put(f, "t", np.arange(5_000.0))
            raise RuntimeError("stop")
    with h5py.File(tmp_path / "ours.h5") as f:
        assert f["t"].id.get_num_chunks() == 0  # created, never filled


def _chunk_bytes(path, names):
    """{name: [(offset, stored bytes)] of every chunk} of the datasets ``names`` in ``path``."""
    out = {}
    with h5py.File(path) as f:
        for name in names:
            d = f[name]
            offs = [d.id.get_chunk_info(i).chunk_offset for i in range(d.id.get_num_chunks())]
            out[name] = [(o, d.id.read_direct_chunk(o)) for o in offs]
    return out


@pytest.mark.parametrize("blocked", [False, True])
def test_series_packed_ahead_are_the_same_chunks(tmp_path, blocked):
    """SeriesPacker + put_packed write the chunks put writes. blocked: the packer's thread is
    kept busy until the file is written, so that every part is cancelled and deflated by the
    file's own threads instead (as on a machine with no idle core)."""
    data = _series(np.random.default_rng(1))
    with h5py.File(tmp_path / "plain.h5", "w") as f, DeflatedSeries() as series:
        for name, a in data.items():
            series.put(f, name, a)
    release = threading.Event()
    with SeriesPacker() as packer:
        if blocked:
            packer._pool.submit(release.wait, 30.0)  # the one low-priority thread, occupied
        for name, a in data.items():
            packer.pack(name, a, a.dtype)
        with h5py.File(tmp_path / "packed.h5", "w") as f, DeflatedSeries() as series:
            for name, a in data.items():
                packed = packer.take(name, a)
                assert packed is not None
                series.put_packed(f, name, packed)
                if blocked:  # none of its parts was started: each went to the file's pool
                    assert all(fut.cancelled() for _, fut in packed.parts)
        release.set()
    assert _chunk_bytes(tmp_path / "packed.h5", data) == _chunk_bytes(tmp_path / "plain.h5", data)


def test_a_series_is_taken_only_for_the_array_it_was_packed_from():
    a = np.arange(20_000.0)
    with SeriesPacker() as packer:
        packer.pack("t", a, a.dtype)
        assert packer.take("t", a.copy()) is None  # equal values, other memory: dropped
        assert packer.take("t", a) is None  # dropped above
        packer.pack("t", a, a.dtype)
        assert packer.take("t", a[::2]) is None  # another view of the same memory
        packer.pack("t", a, a.dtype)
        packer.pack("t", a, a.dtype)  # the same array again: kept, not packed twice
        packed = packer.take("t", a)
        assert packed is not None and packed.source is a
        assert packer.take("t", a) is None  # taken once


def test_a_series_packed_as_another_type_is_that_types_chunks(tmp_path):
    """A float64 series packed to be stored as float32 (replay.h5's form of most series):
    converted in the packer's thread, the chunks of the float32 array written directly."""
    x = np.stack([np.sin(np.linspace(0, 9, 12_345)), np.linspace(-1, 1, 12_345)], axis=1)
    with h5py.File(tmp_path / "plain.h5", "w") as f, DeflatedSeries() as series:
        series.put(f, "x", x.astype(np.float32))
    with SeriesPacker() as packer:
        packer.pack("x", x, np.dtype(np.float32))
        with h5py.File(tmp_path / "packed.h5", "w") as f, DeflatedSeries() as series:
            packed = packer.take("x", x)
            assert packed is not None
            series.put_packed(f, "x", packed)
    with h5py.File(tmp_path / "packed.h5") as f:
        assert f["x"].dtype == np.float32
    assert _chunk_bytes(tmp_path / "packed.h5", ["x"]) == _chunk_bytes(tmp_path / "plain.h5", ["x"])
