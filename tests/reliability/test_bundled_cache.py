"""Issue 12, item 12 (and item 6's XDG_CACHE_HOME): the bundled scenario's cache.

Two first runs at once build it once (the second waits for the first's lock, says so, and uses
its model), in threads and in two processes; a truncated or edited cached model is removed and
built again with a note; an XDG_CACHE_HOME that is a file is one error naming it and the fix.
The build is injected (``prepare_bundled(echo, build)``): a copy of a small trained model after
a pause; one slow test runs the real record and train.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import h5py
import pytest
from typer.testing import CliRunner, Result

from gpdmp_cli.cli.app import app
from gpdmp_cli.errors import ConfigError
from gpdmp_cli.io.model import read_model
from gpdmp_cli.pipeline.bundled import (
    DEFAULT_SCENARIO,
    LOCK_NAME,
    bundled_config,
    cache_dir,
    prepare_bundled,
    scenario_key,
)

REPO = Path(__file__).resolve().parents[2]
WAIT_S = 60.0  # [s] bound on any wait in these tests (a build here takes ~1 s)
runner = CliRunner()


def run(*args: str | Path) -> Result:
    return runner.invoke(app, [str(a) for a in args])


@pytest.fixture(scope="module")
def small_model(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A Sim 2 model (trained in ~3 s): what the fake build puts into the cache."""
    d = tmp_path_factory.mktemp("small")
    assert run("record", REPO / "configs" / "sim2.toml", "-o", d / "demos.h5").exit_code == 0
    assert run("train", d / "demos.h5", "-o", d / "model.h5").exit_code == 0
    return d / "model.h5"


class FakeBuild:
    """Counts its calls; each pauses ``delay`` [s] (a build in progress), then copies
    ``model`` into the cache folder."""

    def __init__(self, model: Path, delay: float = 0.0) -> None:
        self.model, self.delay, self.calls = model, delay, 0

    def __call__(self, cfg_path: Path, folder: Path, echo: object) -> None:
        self.calls += 1
        time.sleep(self.delay)
        shutil.copyfile(self.model, folder / "model.h5")


@pytest.fixture
def cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    return tmp_path / "cache"


def _wait_for(condition, what: str) -> None:
    deadline = time.monotonic() + WAIT_S
    while not condition():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.02)


def test_two_first_runs_in_threads_build_once(cache: Path, small_model: Path) -> None:
    build = FakeBuild(small_model, delay=1.0)
    lines: list[list[str]] = [[], []]
    paths: list[Path | None] = [None, None]

    def first_run(k: int) -> None:
        paths[k] = prepare_bundled(lines[k].append, build)

    first = threading.Thread(target=first_run, args=(0,))
    first.start()
    _wait_for(lambda: build.calls == 1, "the first build to start")
    second = threading.Thread(target=first_run, args=(1,))
    second.start()
    first.join(WAIT_S)
    second.join(WAIT_S)
    assert not first.is_alive() and not second.is_alive()
    assert build.calls == 1
    assert (
        paths[0] == paths[1] and paths[0] is not None and paths[0].parent.parent == cache / "gpdmp"
    )
    assert any("recording and training into" in line for line in lines[0]), lines[0]
    assert any("another gpdmp is preparing" in line and "waiting" in line for line in lines[1])
    assert any("using the cached model" in line for line in lines[1]), lines[1]
    read_model(paths[0])


_CHILD = """
import shutil, sys, time
from pathlib import Path
from gpdmp_cli.pipeline.bundled import prepare_bundled

def build(cfg_path, folder, echo):
    with open(sys.argv[2], "a") as log:
        log.write("built\\n")
    release = Path(sys.argv[3])
    deadline = time.monotonic() + 60.0
    while not release.exists() and time.monotonic() < deadline:  # the test lets it finish
        time.sleep(0.02)
    shutil.copyfile(sys.argv[1], folder / "model.h5")

print("model:", prepare_bundled(lambda line: print(line, flush=True), build), flush=True)
"""


def test_two_first_runs_in_processes_build_once(
    cache: Path, small_model: Path, tmp_path: Path
) -> None:
    """The first process builds until the second has said that it waits (its first line), then
    finishes: the second must wait for the lock and use the first one's model."""
    log, release = tmp_path / "builds.log", tmp_path / "release"
    env = os.environ | {"XDG_CACHE_HOME": str(cache)}
    args = [sys.executable, "-c", _CHILD, str(small_model), str(log), str(release)]

    def start() -> subprocess.Popen[str]:
        return subprocess.Popen(args, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                text=True)  # fmt: skip

    a = start()
    _wait_for(lambda: log.is_file() or a.poll() is not None, "the first build to start")
    b = start()
    assert b.stdout is not None
    first_b = b.stdout.readline()  # blocks until b has decided what to do
    release.touch()
    out_a, err_a = a.communicate(timeout=WAIT_S)
    out_b, err_b = b.communicate(timeout=WAIT_S)
    out_b = first_b + out_b
    assert a.returncode == 0 and b.returncode == 0, err_a + err_b
    assert log.read_text() == "built\n"  # once
    assert "recording and training" in out_a and "waiting for it" in first_b, out_b
    assert "using the cached model" in out_b
    assert out_a.splitlines()[-1] == out_b.splitlines()[-1]  # the same model
    assert (cache / "gpdmp").is_dir()
    assert all((f / LOCK_NAME).is_file() for f in (cache / "gpdmp").iterdir())


@pytest.mark.parametrize("damage", ["truncated", "edited", "empty"])
def test_a_damaged_cached_model_is_rebuilt_with_a_note(
    cache: Path, small_model: Path, damage: str
) -> None:
    build = FakeBuild(small_model)
    model = prepare_bundled(lambda _line: None, build)
    if damage == "truncated":
        data = model.read_bytes()
        model.write_bytes(data[: len(data) // 3])
    elif damage == "edited":
        with h5py.File(model, "r+") as f:
            f["agents/agent1/goal"][...] = 1.0 + f["agents/agent1/goal"][()]
    else:
        model.write_bytes(b"")
    lines: list[str] = []
    assert prepare_bundled(lines.append, build) == model
    assert build.calls == 2
    note = [line for line in lines if line.startswith("note: the cached model is damaged")]
    assert len(note) == 1 and str(model) in note[0], lines
    read_model(model)  # a good model again
    lines.clear()
    prepare_bundled(lines.append, build)
    assert build.calls == 2 and any("using the cached model" in line for line in lines)


def test_an_xdg_cache_home_that_is_a_file_is_one_error(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    home = tmp_path / "not_a_folder"
    home.write_text("x")
    monkeypatch.setenv("XDG_CACHE_HOME", str(home))
    with pytest.raises(ConfigError, match=rf"XDG_CACHE_HOME={home} is a file, not a folder; "
                       r"point XDG_CACHE_HOME at a folder"):  # fmt: skip
        prepare_bundled(lambda _line: None, FakeBuild(Path("unused")))
    monkeypatch.chdir(tmp_path)
    res = run("replay", "--no-robots", "-o", tmp_path / "r.h5")
    assert res.exit_code == 1 and "Traceback" not in res.output, res.output
    (line,) = res.stderr.strip().splitlines()
    assert line.startswith("error: the gpdmp cache cannot be made: XDG_CACHE_HOME=")
    assert not (tmp_path / "r.h5").exists() and home.read_text() == "x"
    # a file where the cache's own folder goes is named as such
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "c"))
    (tmp_path / "c").mkdir()
    (tmp_path / "c" / "gpdmp").write_text("x")
    with pytest.raises(ConfigError, match=r"c/gpdmp is a file, not a folder"):
        prepare_bundled(lambda _line: None, FakeBuild(Path("unused")))


@pytest.mark.slow
def test_replay_heals_a_truncated_cache_with_the_real_build(
    cache: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The one real record and train (~15 s): a cached model cut short is built again."""
    folder = cache_dir() / f"{DEFAULT_SCENARIO}-{scenario_key(bundled_config())}"
    folder.mkdir(parents=True)
    cut = b"\x89HDF\r\n\x1a\n" + bytes(1000)  # the start of an HDF5 file, and no more
    (folder / "model.h5").write_bytes(cut)
    monkeypatch.chdir(tmp_path)
    res = run("replay", "--no-robots", "--dt", "0.01", "-o", tmp_path / "r.h5")
    assert res.exit_code == 0, res.output
    assert "note: the cached model is damaged and is built again" in res.output
    assert "recording and training" in res.output and (tmp_path / "r.h5").is_file()
    read_model(folder / "model.h5")
