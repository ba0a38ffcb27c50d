"""Paper mode reproduces the numbers gpdmp gave before it went beyond the paper.

tests/data/paper_mode_sims.json holds, for each bundled Sim and each cooperation scheme, the
metrics and samples of the replay as computed at commit 905b9c2, when gpdmp had only the
paper's model (distance formation, eq. (7); no velocity hand-over; eq. (16) without a floor).
The Sim configs select paper mode explicitly; every number must come out the same to 1e-12
relative (the same arithmetic: the new terms add exact zeros in paper mode).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from test_scenarios import _load

from gpdmp_cli.core.replay import replay
from gpdmp_cli.pipeline.train import train_team

pytestmark = pytest.mark.slow  # the bundled Sims, trained and replayed at 1 kHz

REFERENCE = json.loads((Path(__file__).parent / "data" / "paper_mode_sims.json").read_text())
RUNS = REFERENCE["runs"]


def _compare(ref: object, got: object, where: str) -> None:
    if isinstance(ref, dict):
        assert isinstance(got, dict)
        for key, value in ref.items():
            _compare(value, got[key], f"{where}/{key}")
    elif isinstance(ref, list):
        assert isinstance(got, list) and len(got) == len(ref), where
        for k, (r, g) in enumerate(zip(ref, got, strict=True)):
            _compare(r, g, f"{where}[{k}]")
    elif isinstance(ref, float):
        # 1e-12: the same operations in the same order; summation order of numpy reductions
        # may move the last bit (seen: 1.6e-16)
        assert got == pytest.approx(ref, rel=1e-12, abs=1e-300), where
    else:
        assert got == ref, where


@pytest.mark.parametrize("name", ["sim1", "sim2", "sim3"])
def test_paper_mode_gives_the_numbers_of_before(name: str) -> None:
    cfg, demos = _load(name)
    team = train_team(cfg, demos)
    assert team.cooperation.paper_mode  # the config selects it
    for scheme in ("none", "constant", "dynamic", "leader"):
        r = replay(team, scheme=scheme)
        ro = r.rollout
        got = {
            "metrics": r.metrics,
            "x_sum": float(ro.x.sum()),
            "x_end": ro.x[-1].tolist(),
            "kappa_sum": float(ro.kappa.sum()),
            "sigma_sum": float(np.nansum(ro.sigma_hat)),
            "phase_end": ro.phase[-1].tolist(),
            "leader_sum": int(ro.leader.sum()),
            "x_at": ro.x[::10000].tolist(),
        }
        _compare(RUNS[f"{name}/{scheme}"], got, f"{name}/{scheme}")
