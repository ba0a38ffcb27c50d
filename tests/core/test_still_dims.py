"""A dimension that does not move trains as f = 0 without a GP fit (``core.dmp.train.still_dims``):
its range is within a few noise std; its table column is 0; the other dimensions' fits and
the table's range are what they would be without it."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from gpdmp_cli.config import config_from_text
from gpdmp_cli.core.demos.demo import Demonstration
from gpdmp_cli.core.demos.preprocess import process_recording
from gpdmp_cli.core.dmp.fit_notes import render_notes
from gpdmp_cli.core.dmp.train import STILL_NOISE_RANGE, still_dims
from gpdmp_cli.io.model import read_model, write_model
from gpdmp_cli.pipeline.train import train_team
from gpdmp_cli.testing.motion import reach_path


def _demo(x: np.ndarray, noise: np.ndarray | None) -> Demonstration:
    T = x.shape[0]
    t = np.arange(T) * 0.01
    z = np.zeros_like(x)
    return Demonstration(t=t, x=x, xd=z, xdd=z, mask=np.ones(T, bool), noise_std=noise)


def test_the_rule_by_hand() -> None:
    x = np.zeros((5, 3))
    x[:, 0] = [0.0, 1.0, 2.0, 3.0, 4.0]  # range 4: moves
    x[:, 1] = [0.0, 0.1, -0.1, 0.05, 0.0]  # range 0.2 <= 10 x 0.03: still
    x[:, 2] = [0.0, 0.2, -0.2, 0.1, 0.0]  # range 0.4 > 10 x 0.03: moves
    still, rng = still_dims([_demo(x, np.array([0.01, 0.03, 0.03]))])
    assert_array_equal(still, [False, True, False])
    assert_allclose(rng, [4.0, 0.2, 0.4], rtol=0, atol=1e-15)
    assert STILL_NOISE_RANGE == 10.0
    # no noise estimate: only an axis constant to rounding (1e-9 of the largest range) is still
    x[:, 1] = 1e-10 * np.array([0, 1, 2, 1, 0])
    still, _ = still_dims([_demo(x, None)])
    assert_array_equal(still, [False, True, False])
    # the largest noise over the demonstrations counts; the range is over all of them
    a, b = x.copy(), x.copy()
    b[:, 2] += 1.0  # the second demonstration is 1 unit off on dim 2: it moves between them
    a[:, 1] = b[:, 1] = 0.0
    still, rng = still_dims([_demo(a, np.full(3, 0.1)), _demo(b, np.full(3, 0.01))])
    assert_array_equal(still, [False, True, False])
    assert rng[2] == pytest.approx(1.4)


def _team(x: np.ndarray, t: np.ndarray):
    cfg = config_from_text('[[agent]]\nname = "a"\n', Path("."))
    return train_team(cfg, {"a": [process_recording(t, x, None, cfg.record, "reach")]})


def test_a_reach_in_the_yz_plane_fits_no_gp_for_x(tmp_path: Path) -> None:
    t = np.arange(0.0, 10.0 + 1e-9, 0.01)
    x = reach_path(t, 10.0)
    x[:, 0] = 0.4  # the x axis does not move
    x = x + 2e-5 * np.random.default_rng(0).normal(size=x.shape)
    team = _team(x, t)
    a = team.agents[0]
    fits = a.forcing.dims
    assert fits[0].still_range is not None and fits[1].still_range is None
    assert fits[0].still_range <= 10 * 2e-5  # the smoothed positions of a noise-only axis
    assert np.all(a.table.mean[:, 0] == 0.0) and np.all(a.table.dmean[:, 0] == 0.0)
    assert np.any(a.table.mean[:, 1] != 0.0)
    assert any("dim 0: does not move" in n for n in render_notes(a))
    # the same table range and spacing as the two moving axes alone give
    yz = _team(x[:, 1:], t).agents[0]
    assert (a.table.lo, a.table.h, a.table.n_nodes) == (yz.table.lo, yz.table.h, yz.table.n_nodes)
    assert_allclose(a.table.mean[:, 1:], yz.table.mean, rtol=0, atol=1e-12 * np.abs(yz.Y).max())
    # its uncertainty is the reference axis's (same hyperparameters, same inputs)
    ref = [d for d in (1, 2) if fits[d].hyper == fits[0].hyper]
    assert ref and a.table.std is not None
    assert_allclose(a.table.std[:, 0], a.table.std[:, ref[0]], rtol=1e-12)
    # the record survives the model file
    write_model(tmp_path / "m.h5", team)
    back = read_model(tmp_path / "m.h5").agents[0]
    assert back.forcing.dims[0].still_range == pytest.approx(fits[0].still_range, rel=1e-15)
    assert back.forcing.dims[1].still_range is None
