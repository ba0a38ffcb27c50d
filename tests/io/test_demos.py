"""Tests of gpdmp_cli.io.demos: the demos.h5 round trip and its error cases."""

from __future__ import annotations

import math
from datetime import datetime
from pathlib import Path

import h5py
import numpy as np
import pytest
from numpy.testing import assert_array_equal

from gpdmp_cli import __version__
from gpdmp_cli.config import config_from_text
from gpdmp_cli.core.demos.demo import Demonstration
from gpdmp_cli.errors import ModelFileError
from gpdmp_cli.io.atomic import atomic_h5
from gpdmp_cli.io.demos import read_demos, write_demos
from gpdmp_cli.pipeline.train import stored_config

TOML = """
[record]
rate = 10.0

[[agent]]
name = "right"
recording = "r.csv"

[[agent]]
name = "left"
recording = ["l1.csv", "l2.csv"]
"""


def _demo(T: int, n: int, seed: int, force: bool, source: str) -> Demonstration:
    rng = np.random.default_rng(seed)
    t = np.arange(T) / 10.0
    mask = rng.random(T) > 0.3
    mask[0] = True
    return Demonstration(
        t=t,
        x=rng.normal(size=(T, n)),
        xd=rng.normal(size=(T, n)),
        xdd=rng.normal(size=(T, n)),
        mask=mask,
        force=rng.normal(size=(T, 3)) if force else None,
        source=source,
    )


@pytest.fixture
def demos() -> dict[str, list[Demonstration]]:
    # agent order deliberately not alphabetical; the second agent has two demos, one without force
    return {
        "right": [_demo(30, 2, 0, True, "/data/r.csv")],
        "left": [_demo(25, 2, 1, True, "/data/l1.csv"), _demo(40, 2, 2, False, "/data/l2.csv")],
    }


def test_round_trip(tmp_path: Path, demos: dict[str, list[Demonstration]]) -> None:
    config = config_from_text(TOML, tmp_path, tmp_path / "cfg.toml")
    out = tmp_path / "demos.h5"
    write_demos(out, demos, config)
    back = read_demos(out)
    assert list(back.demos) == ["right", "left"]
    assert back.agent_names == ("right", "left")
    for name, ds in demos.items():
        assert len(back.demos[name]) == len(ds)
        for a, b in zip(ds, back.demos[name], strict=True):
            for key in ("t", "x", "xd", "xdd", "mask"):
                assert_array_equal(getattr(b, key), getattr(a, key))  # stored losslessly
            assert b.mask.dtype == np.bool_
            if a.force is None:
                assert b.force is None
            else:
                assert b.force is not None
                assert_array_equal(b.force, a.force)
            assert b.source == a.source
    assert back.config_text == TOML
    assert back.config_dir == str(tmp_path)
    assert stored_config(back).agent_names == ("right", "left")
    attrs = back.attrs
    assert attrs["format"] == "gpdmp-demos"
    assert attrs["schema_version"] == "1.0"
    assert attrs["gpdmp_version"] == __version__
    assert attrs["agent_order"] == ["right", "left"]
    assert attrs["record_rate"] == 10.0 and attrs["record_force_threshold"] == 1.0
    assert datetime.fromisoformat(attrs["created"]).tzinfo is not None
    with h5py.File(out, "r") as f:
        assert f["agents/left"].attrs["n_dims"] == 2
        assert f["agents/left"].attrs["n_demos"] == 2
        g = f["agents/left/demo_1"]
        assert "force" not in g
        assert g.attrs["n_samples"] == 40
        assert g.attrs["n_training"] == int(demos["left"][1].mask.sum())
        assert math.isclose(g.attrs["rate"], 10.0, rel_tol=1e-12)


def test_write_replaces_an_existing_file(
    tmp_path: Path, demos: dict[str, list[Demonstration]]
) -> None:
    config = config_from_text(TOML, tmp_path)
    out = tmp_path / "demos.h5"
    out.write_bytes(b"old")
    write_demos(out, demos, config)
    assert read_demos(out).demos["right"][0].t.shape == (30,)
    assert read_demos(out).config_dir == ""  # config without a path
    assert [p.name for p in tmp_path.iterdir()] == ["demos.h5"]  # no temp file left


def test_write_refuses_mixed_dimensions_and_leaves_nothing(tmp_path: Path) -> None:
    config = config_from_text(TOML, tmp_path)
    out = tmp_path / "demos.h5"
    bad = {"right": [_demo(10, 2, 0, False, "a")], "left": [_demo(10, 3, 1, False, "b")]}
    with pytest.raises(ValueError, match="different position dims"):
        write_demos(out, bad, config)
    with pytest.raises(ValueError, match="no demonstrations"):
        write_demos(out, {"right": []}, config)
    assert list(tmp_path.iterdir()) == []


def test_read_rejects_other_files(tmp_path: Path) -> None:
    with pytest.raises(ModelFileError, match="does not exist"):
        read_demos(tmp_path / "missing.h5")
    text = tmp_path / "demos.h5"
    text.write_text("t,x\n")
    with pytest.raises(ModelFileError, match="not an HDF5 file"):
        read_demos(text)
    model = tmp_path / "model.h5"
    with atomic_h5(model, "gpdmp-model"):
        pass
    with pytest.raises(ModelFileError, match="is a gpdmp-model file, expected a gpdmp-demos"):
        read_demos(model)


def _damaged(tmp_path: Path, demos: dict[str, list[Demonstration]], edit: str) -> Path:
    out = tmp_path / "demos.h5"
    write_demos(out, demos, config_from_text(TOML, tmp_path))
    with h5py.File(out, "r+") as f:
        if edit == "no order":
            del f.attrs["agent_order"]
        elif edit == "no agents":
            del f["agents"]
        elif edit == "no agent":
            del f["agents/left"]
        elif edit == "no demos":
            del f["agents/right/demo_0"]
        elif edit == "no x":
            del f["agents/left/demo_1/x"]
        elif edit == "short x":
            del f["agents/left/demo_1/x"]
            f["agents/left/demo_1/x"] = np.zeros((3, 2))
        elif edit == "n_demos":
            f["agents/left"].attrs["n_demos"] = 5
    return out


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        ("no order", "no agent_order attribute"),
        ("no agents", "no /agents group"),
        ("no agent", "no group /agents/left"),
        ("no demos", "holds no demo_<k> group"),
        ("no x", r"/agents/left/demo_1 has no dataset 'x'"),
        ("short x", r"/agents/left/demo_1 is damaged: .*xd has shape \(40, 2\), expected \(3, 2\)"),
        ("n_demos", "says n_demos = 5 but holds 2"),
    ],
)
def test_read_reports_missing_parts(
    tmp_path: Path, demos: dict[str, list[Demonstration]], edit: str, match: str
) -> None:
    with pytest.raises(ModelFileError, match=match):
        read_demos(_damaged(tmp_path, demos, edit))
