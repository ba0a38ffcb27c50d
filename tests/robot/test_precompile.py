"""``pipeline.precompile``: the second process compiles exactly the arms' kernels a replay calls,
so that the replay after it loads them all from the cache and compiles none again."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from two_arms import two_arm_model as _two_arm_model

from gpdmp_cli.pipeline import precompile

ROBOT_MODULES = ("ik.", "chain.", "collision.", "avoid.", "linalg.")


def _cold(env: dict[str, str]) -> bool:
    """``precompile.cold()`` in a fresh interpreter with ``env``'s numba cache."""
    code = "from gpdmp_cli.pipeline.precompile import cold; print(cold())"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         check=True, timeout=120).stdout  # fmt: skip
    return out.strip() == "True"


def _robot_cache_files(cache: Path) -> set[str]:
    return {p.name for p in cache.rglob("*.nbc") if p.name.startswith(ROBOT_MODULES)}


@pytest.mark.slow
def test_a_replay_after_the_second_process_compiles_no_arm_kernel(tmp_path: Path) -> None:
    model = _two_arm_model(tmp_path)
    cache = tmp_path / "numba-cache"
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache), "GPDMP_NO_PRECOMPILE": "1"}
    assert _cold(env)  # an empty cache
    subprocess.run([sys.executable, "-m", "gpdmp_cli.pipeline.precompile"], env=env, check=True,
                   timeout=600)  # fmt: skip
    assert not _cold(env)
    compiled = _robot_cache_files(cache)
    assert any(n.startswith("ik._track_chain") for n in compiled), compiled
    assert any(n.startswith("collision.bounded_sweep") for n in compiled), compiled
    done = subprocess.run(
        [sys.executable, "-c", "from gpdmp_cli.cli.app import main; main()", "replay",
         str(model), "-o", str(tmp_path / "r.h5"), "--duration", "3"],
        env=env, capture_output=True, text=True, timeout=600, cwd=tmp_path,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-2000:]
    assert "inverse kinematics" in done.stderr  # the arms were solved (and checked)
    assert _robot_cache_files(cache) == compiled  # nothing compiled again, nothing new


def test_nothing_is_started_when_switched_off(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("GPDMP_NO_PRECOMPILE", "1")
    bg = precompile.Background()
    bg.start()
    assert not bg.running
    bg.wait(lambda line: pytest.fail(f"waited: {line}"))  # returns at once, says nothing
    bg.stop()


def test_the_replay_waits_for_the_second_process(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("GPDMP_NO_PRECOMPILE")
    monkeypatch.setattr(precompile, "cold", lambda part="all": True)
    monkeypatch.setattr(precompile, "_cores", lambda: 2)
    bg = precompile.Background()
    bg.start()
    assert bg.running  # a fresh interpreter takes longer than this to import numba
    lines: list[str] = []
    bg.wait(lines.append)
    assert lines[0].startswith("waiting for the arms' kernels"), lines
    assert bg.returncode == 0  # the synthetic scene ran through the IK (the second's part)
    assert not bg.running


@pytest.mark.slow
@pytest.mark.parametrize(
    ("part", "theirs"), [("own", ("ik.",)), ("arms", ("collision.bounded", "chain.chain_"))]
)
def test_each_part_compiles_none_of_the_others_kernels(
    tmp_path: Path, part: str, theirs: tuple[str, ...]
) -> None:
    """The replay compiles its own part while the second process compiles the IK
    (``precompile``'s docstring): neither compiles the other's main kernels. (The joint-origin
    sweep and the FK step they share, chain._mul, load from the second's cache when that is
    there first, as here not.)"""
    cache = tmp_path / "numba-cache"
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache)}
    code = f"from gpdmp_cli.pipeline.precompile import compile_kernels; compile_kernels({part!r})"
    subprocess.run([sys.executable, "-c", code], env=env, check=True, timeout=600)
    compiled = _robot_cache_files(cache)
    mine = "collision.bounded_sweep" if part == "own" else "ik._track_chain"
    assert any(n.startswith(mine) for n in compiled), compiled
    assert not any(n.startswith(theirs) for n in compiled), compiled
