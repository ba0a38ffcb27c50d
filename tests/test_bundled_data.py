"""The bundled scenarios: data/*.csv are what data/generate.py writes, configs/*.toml load, and
the recordings have the properties the scenarios promise (see data/generate.py)."""

from __future__ import annotations

import dataclasses
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

from gpdmp_cli import config as config_module
from gpdmp_cli.config import load_config

ROOT = Path(__file__).resolve().parent.parent
DATA = ROOT / "data"
CONFIGS = ROOT / "configs"
CONFIG_FILES = sorted(CONFIGS.glob("*.toml"))


def load(name: str) -> dict[str, np.ndarray]:
    """A bundled recording as {column name: values}."""
    path = DATA / name
    header = path.read_text(encoding="ascii").split("\n", 1)[0].split(",")
    values = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    assert values.shape[1] == len(header)
    return {name: values[:, i] for i, name in enumerate(header)}


def force_norm(rec: dict[str, np.ndarray]) -> np.ndarray:
    if "f" in rec:
        return np.abs(rec["f"])
    return np.hypot(rec["fx"], rec["fy"])


def largest_gap(t: np.ndarray, taught: np.ndarray) -> float:
    """Longest time span [s] without a taught sample, the start and end of the motion included."""
    edges = np.concatenate([[t[0]], t[taught], [t[-1]]])
    return float(np.max(np.diff(edges)))


def test_generator_reproduces_the_committed_files(tmp_path: Path) -> None:
    subprocess.run(
        [sys.executable, str(DATA / "generate.py"), "--out", str(tmp_path)],
        check=True,
        capture_output=True,
    )
    generated = sorted(p.name for p in tmp_path.glob("*.csv"))
    committed = sorted(p.name for p in DATA.glob("*.csv"))
    assert generated == committed
    assert sorted(generated) == sorted(
        [
            "sim1.csv",
            "sim2_agent1.csv",
            "sim2_agent2.csv",
            "sim3_agent1.csv",
            "sim3_agent2.csv",
            "sim3_agent3.csv",
        ]
    )
    # Not byte for byte: numpy's tanh, exp and sin take other SIMD paths on other processors
    # (a few ulp), so a value within that of a rounding boundary of its written format may
    # round the other way. Each column must agree to one unit of its last written digit, and
    # nearly every value exactly.
    for name in generated:
        fresh_text = (tmp_path / name).read_text(encoding="ascii")
        kept_text = (DATA / name).read_text(encoding="ascii")
        assert fresh_text.split("\n", 1)[0] == kept_text.split("\n", 1)[0], name  # header
        fresh, kept = load_text(fresh_text), load_text(kept_text)
        assert fresh.shape == kept.shape, name
        unit = 10.0 ** -np.array([_decimals(kept_text, k) for k in range(kept.shape[1])])
        assert np.all(np.abs(fresh - kept) <= 1.01 * unit), name
        assert np.mean(fresh != kept) <= 1e-3, name


def load_text(text: str) -> np.ndarray:
    """The numbers of a bundled CSV's text (header skipped) as (rows, columns)."""
    return np.loadtxt(text.splitlines()[1:], delimiter=",", ndmin=2)


def _decimals(text: str, column: int) -> int:
    """Digits after the point in ``column`` of the first data row (its fixed format)."""
    field = text.split("\n")[1].split(",")[column]
    return len(field.split(".")[1]) if "." in field else 0


def test_data_is_small() -> None:
    total = sum(p.stat().st_size for p in DATA.glob("*.csv"))
    assert total < 30_000_000  # the bound the project keeps data/ under (issue 4)


@pytest.mark.parametrize("path", CONFIG_FILES, ids=[p.name for p in CONFIG_FILES])
def test_config_loads_and_its_recordings_exist(path: Path) -> None:
    cfg = load_config(path)
    for agent in cfg.agents:
        assert agent.recording, f"{path.name}: agent {agent.name} has no recording"
        for rec in agent.recording:
            is_bag = rec.is_dir() and (rec / "metadata.yaml").is_file()  # a ROS 2 bag folder
            assert rec.is_file() or is_bag, f"{path.name}: {rec} does not exist"


def test_all_configs_are_bundled() -> None:
    assert {p.name for p in CONFIG_FILES} >= {"example.toml", "sim1.toml", "sim2.toml", "sim3.toml"}


def test_scenario_configs_use_table_one() -> None:
    for name, n_agents, ls, sf in (
        ("sim1", 1, None, None),
        ("sim2", 2, (0.5,), (1.0,)),
        ("sim3", 3, (0.1,), (1.0,)),
    ):
        cfg = load_config(CONFIGS / f"{name}.toml")
        assert len(cfg.agents) == n_agents
        assert (cfg.dmp.alpha, cfg.dmp.beta, cfg.dmp.gamma, cfg.dmp.tau) == (0.1, 0.025, 0.05, 1.0)
        assert cfg.kappa_max == 5.0 * n_agents
        assert cfg.cooperation.eta == 0.0005
        assert cfg.gp.lengthscale == ls and cfg.gp.signal_std == sf
        assert cfg.gp.noise_std == (0.01,)
        assert cfg.record.force_threshold == 1.0
    assert load_config(CONFIGS / "sim1.toml").gp.optimize == {"lengthscale", "signal_std"}
    assert load_config(CONFIGS / "sim2.toml").links[0].distance == 100.0
    assert len(load_config(CONFIGS / "sim3.toml").links) == 3


def test_example_documents_every_key() -> None:
    text = (CONFIGS / "example.toml").read_text(encoding="utf-8")
    sections = {
        "dmp": config_module.DmpConfig,
        "gp": config_module.GpConfig,
        "lwr": config_module.LwrConfig,
        "cooperation": config_module.CooperationConfig,
        "record": config_module.RecordConfig,
        "replay": config_module.ReplayConfig,
        "ik": config_module.IkConfig,
        "agent": config_module.AgentConfig,
        "link": config_module.LinkConfig,
    }
    raw = tomllib.loads(text)
    for section, cls in sections.items():
        assert section in raw, f"example.toml has no [{section}]"
        for f in dataclasses.fields(cls):
            # active ("key = ...") or commented out ("# key = ..."), or named in a comment
            pattern = rf"^\s*(#\s*)?{f.name}\s*=|^#\s+{f.name}\s"
            assert re.search(pattern, text, re.MULTILINE), f"[{section}] {f.name} undocumented"


def test_sim1_is_a_goal_directed_movement_from_rest_to_rest() -> None:
    rec = load("sim1.csv")
    t, x = rec["t"], rec["x"]
    assert set(rec) == {"t", "x"}
    assert np.allclose(np.diff(t), 0.01) and t[0] == 0.0 and t[-1] == 100.0
    xd = np.gradient(x, t)
    xdd = np.gradient(xd, t)
    assert abs(xd[0]) < 1e-2 and abs(xd[-1]) < 1e-2
    g = x[-1]
    f = xdd - 0.1 * (0.025 * (g - x) - xd)  # forcing targets with Table I gains
    assert 0.5 < np.max(np.abs(f)) < 10.0
    assert x.max() > g + 10.0  # the overshoot: not a plain spring response


def test_sim2_training_data_is_split_with_gaps_and_overlaps() -> None:
    a1, a2 = load("sim2_agent1.csv"), load("sim2_agent2.csv")
    t = a1["t"]
    assert np.array_equal(t, a2["t"])
    assert np.allclose(a1["x"], 200 + 100 * np.tanh((t - 50) / 10), atol=1e-6)
    assert np.allclose(a2["x"] - a1["x"], 100.0, atol=1e-5)
    taught1, taught2 = force_norm(a1) > 1.0, force_norm(a2) > 1.0
    assert np.all(taught1 | taught2), "some sample has no training data in either agent"
    assert np.any(taught1 & taught2)
    assert largest_gap(t, taught1) >= 25.0
    assert largest_gap(t, taught2) >= 25.0
    for f in (force_norm(a1), force_norm(a2)):
        assert np.all((f < 0.3) | ((f > 4.7) & (f < 5.3)))


def test_sim3_agent3_is_taught_only_at_start_and_goal() -> None:
    a3 = load("sim3_agent3.csv")
    t, taught = a3["t"], force_norm(a3) > 1.0
    assert np.all((t[taught] <= 5.0) | (t[taught] >= 95.0))
    assert taught[0] and taught[-1]
    for i in (1, 2):
        assert np.all(force_norm(load(f"sim3_agent{i}.csv")) > 1.0)


def test_sim3_triangle_keeps_its_shape_and_moves_as_specified() -> None:
    recs = [load(f"sim3_agent{i}.csv") for i in (1, 2, 3)]
    p = [np.column_stack([r["x"], r["y"]]) for r in recs]
    sides = np.array([np.linalg.norm(p[i] - p[j], axis=1) for i, j in ((0, 1), (1, 2), (0, 2))])
    side = 100.0 * np.sqrt(3.0)
    assert np.max(np.abs(sides / side - 1.0)) < 1e-6
    centre = (p[0] + p[1] + p[2]) / 3.0
    assert np.allclose(centre[0], [0.0, 0.0], atol=1e-6)
    assert np.allclose(centre[-1], [500.0, 0.0], atol=1e-6)
    assert np.allclose(p[0][-1] - centre[-1], p[1][0] - centre[0], atol=1e-6)  # 120 degrees
    t = recs[0]["t"]
    for q in p:
        v = np.gradient(q, t, axis=0)
        assert np.all(np.linalg.norm(v[[0, -1]], axis=1) < 1e-3)  # starts and ends at rest
    mid = (t >= 10.0) & (t <= 90.0)
    assert np.allclose(np.gradient(centre[:, 0], t)[mid], 500.0 / 90.0, atol=1e-3)
