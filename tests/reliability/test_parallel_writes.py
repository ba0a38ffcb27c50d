"""The .rrd written in a thread beside replay.h5 (``pipeline.replay.PARALLEL_WRITES``) gives
the files the sequential writes give: replay.h5's datasets and attributes (but the run's own
id and time) and the .rrd's chunks (but the clock times); the False case is the control
that two runs compare equal at all."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest
from rerun.chunk import RrdReader

from gpdmp_cli.pipeline import replay as replay_module
from gpdmp_cli.pipeline.replay import ReplayOptions, replay_files

#: Attributes that differ between any two runs: the run id and the time written.
PER_RUN = {"run_id", "created", "run_outputs"}
#: .rrd columns that differ between any two runs: the clock at logging and at the start.
PER_RUN_COLUMNS = ("log_time", "RowId", "row_id", "start_time")


def _h5(path: Path) -> dict[str, object]:
    out: dict[str, object] = {}
    with h5py.File(path) as f:

        def visit(name: str, obj: object) -> None:
            if isinstance(obj, h5py.Dataset):
                out[name] = (obj.dtype.str, obj.shape, obj.chunks, obj[()].tobytes())
            for k, v in obj.attrs.items():  # type: ignore[attr-defined]
                if k not in PER_RUN:
                    out[f"{name}@{k}"] = np.asarray(v).tobytes()

        visit("/", f)
        f.visititems(visit)
        outputs = json.loads(f.attrs["run_outputs"])
    out["run_outputs"] = [o["path"] for o in outputs]
    return out


def _rrd(path: Path) -> list[tuple[str, bool, list[tuple[str, object]]]]:
    chunks = []
    for chunk in RrdReader(str(path)).stream().to_chunks():
        batch = chunk.to_record_batch()
        cols = [
            (n, batch[n].to_pylist())
            for n in batch.schema.names
            if not any(s in n for s in PER_RUN_COLUMNS)
        ]
        chunks.append((chunk.entity_path, chunk.is_static, cols))
    return sorted(chunks, key=lambda c: (c[0], c[1], repr(c[2])[:200]))


@pytest.mark.parametrize("parallel", [False, True])
def test_parallel_writes_equal_the_sequential_ones(
    robot_model: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, parallel: bool
) -> None:
    model = tmp_path / "model.h5"
    shutil.copy(robot_model, model)
    files = {}
    for mode in (False, parallel):
        monkeypatch.setattr(replay_module, "PARALLEL_WRITES", mode)
        out = tmp_path / f"{mode}" / "replay.h5"
        out.parent.mkdir(exist_ok=True)
        replay_files(model, ReplayOptions(output=out, rerun="save"))
        files[mode] = out
    a, b = files[False], files[parallel]
    assert _h5(a) == _h5(b)
    assert _rrd(a.with_suffix(".rrd")) == _rrd(b.with_suffix(".rrd"))
