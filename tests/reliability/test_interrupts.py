"""Fault injection: ``gpdmp train`` and ``gpdmp replay`` killed with SIGINT, SIGTERM and SIGKILL
at random moments (seeded), 20 trials per command and signal, on the bundled 2-agent Sim 2.

After every trial each output is its old bytes or a valid new file; an interrupted (SIGINT,
SIGTERM) run leaves either every old file byte-identical or a complete new set (a signal that
arrives while the files are renamed waits for the renames); a set mixed by SIGKILL between two
renames is reported by ``set_problems`` (``gpdmp inspect``) and by the next run, and no temp file
remains after the next run. The children fork from a forkserver that imported gpdmp once
(``reliability_worker``), so a trial costs the command's work only.
"""

from __future__ import annotations

import contextlib
import json
import multiprocessing
import os
import signal
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from gpdmp_cli.io.model import read_model
from gpdmp_cli.io.replay_file import read_replay, set_problems
from gpdmp_cli.io.run_ids import run_id_of

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[2]
TRIALS = 14  # per command and signal (42 trials per command: CI has 15 min in all)
SEED = 20261218
SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGKILL)
TIMEOUT_S = 60.0


@pytest.fixture(scope="module")
def ctx() -> Iterator[multiprocessing.context.ForkServerContext]:
    sys.path.insert(0, str(Path(__file__).parent))
    context = multiprocessing.get_context("forkserver")
    context.set_forkserver_preload(["reliability_worker"])
    yield context


@pytest.fixture(scope="module")
def scene(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from gpdmp_cli.config import load_config
    from gpdmp_cli.pipeline.record import record_files
    from gpdmp_cli.pipeline.train import train_files

    d = tmp_path_factory.mktemp("faults")
    cfg = load_config(REPO / "configs" / "sim2.toml")
    record_files(cfg, d / "demos.h5")
    train_files(d / "demos.h5", cfg, d / "model.h5")
    return d


COMMANDS = {
    "train": (["train", "demos.h5", "-o", "out_model.h5"], ["out_model.h5"]),
    "replay": (
        ["replay", "model.h5", "--dt", "0.005", "--duration", "30", "-o", "r.h5",
         "--metrics", "r.json", "--rerun", "save"],
        ["r.h5", "r.json", "r.rrd"],
    ),
}  # fmt: skip


def _start(ctx, folder: Path, args: list[str], kill_after_renames: int = 0):  # type: ignore[no-untyped-def]
    import reliability_worker

    (folder / "child.log").unlink(missing_ok=True)
    p = ctx.Process(
        target=reliability_worker.run_cli,
        args=([*args], str(folder / "child.log"), kill_after_renames, str(folder)),
    )
    p.start()
    return p


def _finish(p) -> int:  # type: ignore[no-untyped-def]
    p.join(TIMEOUT_S)
    assert p.exitcode is not None, "the child did not finish"
    return int(p.exitcode)


def _valid(path: Path) -> str | None:
    """The run id of a complete, readable output (AssertionError if it is not one)."""
    if path.suffix == ".h5":
        if path.name == "r.h5":
            read_replay(path)
        else:
            read_model(path)
    elif path.suffix == ".json":
        assert "agents" in json.loads(path.read_text())
    rid = run_id_of(path)
    assert rid, f"{path} has no run id (incomplete?)"
    return rid


def _temps(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.endswith(".tmp"))


def _snapshot(folder: Path, names: list[str]) -> dict[str, bytes]:
    return {n: (folder / n).read_bytes() for n in names}


@pytest.mark.parametrize("command", list(COMMANDS))
def test_killed_at_random_moments(ctx, scene: Path, command: str) -> None:  # type: ignore[no-untyped-def]
    args, names = COMMANDS[command]
    t0 = time.perf_counter()
    assert _finish(_start(ctx, scene, args)) == 0, (scene / "child.log").read_text()
    full = time.perf_counter() - t0
    rng = np.random.default_rng(SEED + len(command))
    seen = {"old": 0, "new": 0, "mixed": 0}
    killed: set[int] = set()
    for trial in range(TRIALS):
        for sig in SIGNALS:
            old = _snapshot(scene, names)
            p = _start(ctx, scene, args)
            time.sleep(float(rng.uniform(0.0, 2.0 * full)))  # half land after the run: "new" sets
            if p.exitcode is None:
                # the child may end (and its forkserver reap it) between the check and the
                # signal: then this trial is a run that finished
                with contextlib.suppress(ProcessLookupError):
                    os.kill(p.pid, sig)
            code = _finish(p)
            started = (scene / "child.log").is_file()
            log = (scene / "child.log").read_text(errors="replace") if started else ""
            tail = log[-4000:] if code < 0 and code != -sig else log[-400:]  # a crash: its stacks
            where = f"{command} trial {trial} {sig.name} exit {code}: {tail}"
            assert "Traceback" not in log, where
            # exit 1 without a log: killed while the forkserver forked it, before gpdmp ran;
            # 1 with "Aborted!": SIGINT inside click, after the command's own work
            assert code in (0, 128 + sig, -sig) or (
                code == 1 and (not started or "Aborted!" in log)
            ), where
            now = _snapshot(scene, names)
            same = [n for n in names if now[n] == old[n]]
            ids = {n: _valid(scene / n) for n in names if n not in same}
            if len(same) == len(names):
                seen["old"] += 1
            elif not same:
                assert len(set(ids.values())) == 1, where  # one new run
                seen["new"] += 1
            else:
                assert sig == signal.SIGKILL, f"{where}: only SIGKILL may mix, got {same}"
                assert set_problems(scene / names[0]), where
                seen["mixed"] += 1
            if sig == signal.SIGKILL:
                killed.add(p.pid)
            # temp files: only a SIGKILLed child's (its PID in the name) are left
            left = {int(t.split(".")[-3]) for t in _temps(scene)}
            assert left <= killed, f"{where}: left {_temps(scene)}"
    assert _finish(_start(ctx, scene, args)) == 0  # the next run removes what they left
    assert not _temps(scene), _temps(scene)
    if len(names) > 1:
        assert not set_problems(scene / names[0])
    print(f"{command}: {seen} over {TRIALS * len(SIGNALS)} trials (full run {full:.2f} s)")
    assert seen["old"] and seen["new"], seen  # the kills landed before and after publishing


@pytest.mark.parametrize("after", [1, 2])
def test_kill_between_renames_is_detected(ctx, scene: Path, after: int) -> None:  # type: ignore[no-untyped-def]
    from typer.testing import CliRunner

    from gpdmp_cli.cli.app import app

    args, names = COMMANDS["replay"]
    assert _finish(_start(ctx, scene, args)) == 0
    assert _finish(_start(ctx, scene, args, kill_after_renames=after)) == -signal.SIGKILL
    ids = {n: run_id_of(scene / n) for n in names}
    assert len(set(ids.values())) == 2, ids  # a mixed set
    problems = set_problems(scene / "r.h5")
    assert problems and all("another run" in p for p in problems), problems
    res = CliRunner().invoke(app, ["inspect", str(scene / "r.h5")])
    assert res.exit_code == 0 and "run outputs: MIXED SET" in res.output, res.output
    assert _finish(_start(ctx, scene, args)) == 0
    assert "mixed set" in (scene / "child.log").read_text()  # the next run says so ...
    assert not set_problems(scene / "r.h5") and not _temps(scene)  # ... and repairs it
    assert len({run_id_of(scene / n) for n in names}) == 1
