"""Shared test set-up: one BLAS thread (as the CLI uses; see docs/model.md, 'The replay loop'),
no second compiling process, and a temp HOME."""

import os
import warnings

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
# The arms' kernels compile in the test process, not in the second process that a replay with
# robots starts on a cold numba cache (pipeline.precompile): on a fresh clone that would add a
# progress line to whichever test comes first. tests/robot/test_precompile.py tests it.
os.environ.setdefault("GPDMP_NO_PRECOMPILE", "1")
# No background build of the native library after a replay (pipeline.native_build): the tests
# run numba's dispatchers (the temp cache below has no library); tests/native builds one.
os.environ.setdefault("GPDMP_NO_NATIVE_BUILD", "1")

from collections.abc import Callable
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def pytest_configure(config: pytest.Config) -> None:
    """The fast tier (-m "not slow") draws fewer Hypothesis examples (tests/examples.py)."""
    if "not slow" in (config.getoption("markexpr") or ""):
        os.environ["GPDMP_FAST_TESTS"] = "1"


@pytest.fixture(autouse=True)
def _isolated_cache(
    tmp_path_factory: pytest.TempPathFactory, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Keep gpdmp's cache (bundled scenario models) out of the real home directory."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path_factory.getbasetemp() / "cache"))


DT_PLOT = 0.01  # [s] replay step of the plot fixtures: 15 001 samples over the default 150 s


def _quiet(_line: str) -> None:
    pass


def _plot_scenario(base: Path, name: str, schemes: tuple[str, ...]) -> dict[str, Path]:
    """record -> train -> replay (each scheme at DT_PLOT) of a bundled config, once per
    session: the folder under ``base`` is shared by every test module that asks."""
    from gpdmp_cli.config import load_config
    from gpdmp_cli.errors import GpdmpWarning
    from gpdmp_cli.pipeline.record import record_files
    from gpdmp_cli.pipeline.replay import ReplayOptions, replay_files
    from gpdmp_cli.pipeline.train import train_files

    d = base / f"plot-{name}"
    out = {"dir": d, "model": d / "model.h5"} | {s: d / f"{s}.h5" for s in schemes}
    if (d / "done").is_file():
        return out
    d.mkdir(parents=True, exist_ok=True)
    cfg = load_config(REPO / "configs" / f"{name}.toml")
    record_files(cfg, d / "demos.h5", echo=_quiet)
    train_files(d / "demos.h5", cfg, out["model"], echo=_quiet)
    for s in schemes:
        with warnings.catch_warnings():
            # the paper's Sims miss goals on purpose (Sim 2's "none": an agent untaught at its
            # end; Table I's gains settle in ~185 s): replays warn of that, the plots need not
            warnings.filterwarnings("ignore", "agent .* ends .* from its goal", GpdmpWarning)
            replay_files(
                out["model"],
                ReplayOptions(cooperation=s, dt=DT_PLOT, output=out[s], rerun="none"),
            )
    (d / "done").write_text("ok")
    return out


@pytest.fixture(scope="session")
def plot_scenario() -> Callable[..., dict[str, Path]]:
    """The shared record/train/replay helper of the plot tests."""
    return _plot_scenario
