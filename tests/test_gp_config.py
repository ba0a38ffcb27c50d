"""[gp] method / exact_max / max_basis: validation, and a reduced-rank model through the CLI
functions and the model file (basis and weights survive the round trip; replay uses the table)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from gpdmp_cli.config import config_from_text
from gpdmp_cli.core.dmp.fit_notes import render_notes
from gpdmp_cli.errors import ConfigError
from gpdmp_cli.io.model import read_model
from gpdmp_cli.pipeline.record import record_files
from gpdmp_cli.pipeline.train import train_files

REPO = Path(__file__).resolve().parents[1]
SIM2 = (REPO / "configs" / "sim2.toml").read_text()


def with_gp(extra: str) -> str:
    return SIM2.replace("optimize = false\n", f"optimize = false\n{extra}\n")


def test_defaults() -> None:
    gp = config_from_text(SIM2, REPO / "configs").gp
    assert (gp.method, gp.exact_max, gp.max_basis) == ("auto", 2_000, 1_024)


@pytest.mark.parametrize(
    ("line", "match"),
    [
        ('method = "vfe"', r'\[gp\] method must be "auto", "exact" or "hilbert"'),
        ("exact_max = 0", r"\[gp\] exact_max must be a whole number in 1..8000"),
        ("exact_max = 9000", r"\[gp\] exact_max must be a whole number in 1..8000"),
        ("max_basis = 8", r"\[gp\] max_basis must be a whole number in 16..8192"),
        ("max_basis = 100.5", r"\[gp\] max_basis must be a whole number"),
        ("inducing_per_lengthscale = 6", r"inducing_per_lengthscale"),
    ],
)
def test_errors(line: str, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        config_from_text(with_gp(line), REPO / "configs")


def test_reduced_rank_model_round_trip(tmp_path: Path) -> None:
    cfg = config_from_text(with_gp('method = "hilbert"'), REPO / "configs", tmp_path / "c.toml")
    record_files(cfg, tmp_path / "demos.h5", echo=lambda _: None)
    team = train_files(tmp_path / "demos.h5", cfg, tmp_path / "model.h5", echo=lambda _: None)
    back = read_model(tmp_path / "model.h5")
    for a, b in zip(team.agents, back.agents, strict=True):
        assert a.gp_method == b.gp_method == "hilbert"
        assert a.basis == b.basis and b.basis is not None
        assert a.basis_weights is not None and b.basis_weights is not None
        for wa, wb in zip(a.basis_weights, b.basis_weights, strict=True):
            assert_allclose(wa, wb, rtol=0, atol=0)
        assert_allclose(a.table.mean, b.table.mean, rtol=0, atol=0)
        assert any("reduced-rank GP" in n for n in render_notes(b))
    # Same fixed hyperparameters (Table I) as the bundled exact Sim 2: same forcing term
    exact = train_files(tmp_path / "demos.h5", config_from_text(SIM2, REPO / "configs"),
                        tmp_path / "exact.h5", echo=lambda _: None)  # fmt: skip
    u = np.linspace(-8.0, 0.5, 500)
    for a, e in zip(back.agents, exact.agents, strict=True):
        assert e.gp_method == "exact"
        ma, sa = a.table.evaluate(u)
        me, se = e.table.evaluate(u)
        assert sa is not None and se is not None
        assert np.max(np.abs(ma - me)) < 1e-5 and np.max(np.abs(sa - se)) < 1e-5  # sigma_f = 1
