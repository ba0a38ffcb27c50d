"""io.h5util.DeflatedSeries: the chunks it deflates in threads are the bytes HDF5's own
filter pipeline writes, so the file reads back the same in any HDF5 tool."""

from __future__ import annotations

import h5py
import numpy as np
import pytest

from gpdmp_cli.io.h5util import DeflatedSeries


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
