"""Trials of issue 24: random signals and concurrent runs onto one set of outputs.

    python benchmarks/reliability_trials.py [--signals N] [--pairs M] [--seed S]

On the bundled Sim 2 (recorded and trained into a temp folder), ``gpdmp replay`` writes
r.h5, r.json and r.rrd (``--rerun save``). Children fork from a forkserver that imported
gpdmp once (``tests/reliability/reliability_worker.py``).

- N signal trials: a run is sent SIGKILL, SIGTERM or SIGINT (chosen at random) at a random
  moment within 1.1 x the length of a full run. Afterwards the outputs are the old set, or a
  complete new set of one run id; a set mixed by SIGKILL between two renames is counted
  apart (the one documented window; ``set_problems`` must report it).
- M concurrent pairs: two runs start onto the same outputs, the second 0-0.3 s after the
  first; both must exit 0 and leave one complete set of one run id, and no temp or lock file.

Every exit code must be a documented one: 0, 1 (only a SIGINT inside click: "Aborted!", or a
child killed before gpdmp ran), 130 / 143 (SIGINT / SIGTERM) or -9 (SIGKILL). Prints the
counts; exit status 1 if any set is mixed by anything but SIGKILL, broken, or any exit code
undocumented.

Measured 2026-12-24 (2 shared cores): see the closing note of issue 24.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import signal
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests" / "reliability"))

NAMES = ("r.h5", "r.json", "r.rrd")
ARGS = ["replay", "model.h5", "--dt", "0.005", "--duration", "30", "-o", "r.h5",
        "--metrics", "r.json", "--rerun", "save"]  # fmt: skip
SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGKILL)
TIMEOUT_S = 120.0


def scene() -> Path:
    from gpdmp_cli.config import load_config
    from gpdmp_cli.pipeline.record import record_files
    from gpdmp_cli.pipeline.train import train_files

    d = Path(tempfile.mkdtemp(prefix="gpdmp-trials-"))
    cfg = load_config(REPO / "configs" / "sim2.toml")
    record_files(cfg, d / "demos.h5")
    train_files(d / "demos.h5", cfg, d / "model.h5")
    return d


def start(ctx, folder: Path, log: str):  # type: ignore[no-untyped-def]
    import reliability_worker

    (folder / log).unlink(missing_ok=True)
    p = ctx.Process(target=reliability_worker.run_cli,
                    args=(list(ARGS), str(folder / log), 0, str(folder)))  # fmt: skip
    p.start()
    return p


def finish(p) -> int:  # type: ignore[no-untyped-def]
    p.join(TIMEOUT_S)
    if p.exitcode is None:
        p.kill()
        p.join()
        return -999
    return int(p.exitcode)


def state(folder: Path, old: dict[str, bytes]) -> str:
    """ "old", "new" (one complete set of one run id), "mixed" (detected) or "broken: ..."."""
    from gpdmp_cli.io.replay_file import read_replay, set_problems
    from gpdmp_cli.io.run_ids import run_id_of

    now = {n: (folder / n).read_bytes() for n in NAMES}
    same = [n for n in NAMES if now[n] == old[n]]
    if len(same) == len(NAMES):
        return "old"
    try:
        read_replay(folder / "r.h5")
        assert "agents" in json.loads((folder / "r.json").read_text())
        ids = {n: run_id_of(folder / n) for n in NAMES}
    except Exception as exc:  # a file that does not read back
        return f"broken: {type(exc).__name__}: {exc}"
    if any(not i for i in ids.values()):
        return f"broken: no run id {ids}"
    if len(set(ids.values())) == 1:
        return "new"
    return "mixed" if set_problems(folder / "r.h5") else f"broken: undetected mix {ids}"


def leftovers(folder: Path, killed: set[int]) -> list[str]:
    """Temp files of live or finished-normally processes, and lock files (none may remain:
    only a SIGKILLed child's temps are left, and the next run removes them)."""
    out = []
    for p in folder.iterdir():
        if p.name.endswith(".gpdmp-lock") and not p.stat().st_size == 0:
            pid = int(p.read_text().strip() or 0)
            if pid not in killed:
                out.append(p.name)
        elif p.name.endswith(".tmp") and int(p.name.split(".")[-3]) not in killed:
            out.append(p.name)
    return out


def documented(code: int, sig: int | None, log: str, started: bool) -> bool:
    if code == 0:
        return True
    if sig is None:
        return False
    return code in (128 + sig, -sig) or (code == 1 and (not started or "Aborted!" in log))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--signals", type=int, default=40)
    ap.add_argument("--pairs", type=int, default=40)
    ap.add_argument("--seed", type=int, default=20261224)
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload(["reliability_worker"])
    folder = scene()
    t0 = time.perf_counter()
    assert finish(start(ctx, folder, "a.log")) == 0, (folder / "a.log").read_text()
    full = time.perf_counter() - t0
    print(f"scene {folder}; a full replay takes {full:.2f} s")
    bad: list[str] = []
    seen: Counter[str] = Counter()
    codes: Counter[str] = Counter()
    killed: set[int] = set()
    for trial in range(args.signals):
        sig = SIGNALS[int(rng.integers(len(SIGNALS)))]
        old = {n: (folder / n).read_bytes() for n in NAMES}
        p = start(ctx, folder, "a.log")
        time.sleep(float(rng.uniform(0.0, 1.1 * full)))
        if p.exitcode is None:
            os.kill(p.pid, sig)
        code = finish(p)
        started = (folder / "a.log").is_file()
        log = (folder / "a.log").read_text(errors="replace") if started else ""
        codes[f"{sig.name}:{code}"] += 1
        if sig == signal.SIGKILL:
            killed.add(p.pid)
        outcome = state(folder, old)
        seen[f"signal {outcome if not outcome.startswith('broken') else 'broken'}"] += 1
        where = f"signal trial {trial} {sig.name} exit {code}"
        if not documented(code, sig, log, started) or "Traceback" in log:
            bad.append(f"{where}: undocumented exit or traceback: {log[-300:]}")
        if outcome.startswith("broken") or (outcome == "mixed" and sig != signal.SIGKILL):
            bad.append(f"{where}: {outcome}")
        if left := leftovers(folder, killed):
            bad.append(f"{where}: left {left}")
    for pair in range(args.pairs):
        old = {n: (folder / n).read_bytes() for n in NAMES}
        first = start(ctx, folder, "a.log")
        time.sleep(float(rng.uniform(0.0, 0.3)))
        second = start(ctx, folder, "b.log")
        c1, c2 = finish(first), finish(second)
        codes[f"pair:{c1}"] += 1
        codes[f"pair:{c2}"] += 1
        logs = [(folder / n).read_text(errors="replace") for n in ("a.log", "b.log")]
        waited = sum("waiting up to" in lg for lg in logs)
        seen[f"pairs in which one run waited: {waited > 0}"] += 1
        outcome = state(folder, old)
        seen[f"pair {outcome if not outcome.startswith('broken') else 'broken'}"] += 1
        if (c1, c2) != (0, 0) or any("Traceback" in lg for lg in logs):
            bad.append(f"pair {pair}: exits {c1}, {c2}: {logs[0][-200:]} | {logs[1][-200:]}")
        if outcome != "new":
            bad.append(f"pair {pair}: {outcome}")
        if left := leftovers(folder, killed):
            bad.append(f"pair {pair}: left {left}")
    print(f"{args.signals} signal trials and {args.pairs} concurrent pairs in "
          f"{time.perf_counter() - t0:.0f} s")  # fmt: skip
    for k, v in sorted(seen.items()):
        print(f"  {k}: {v}")
    print("  exit codes: " + ", ".join(f"{k} x{v}" for k, v in sorted(codes.items())))
    for b in bad:
        print("PROBLEM", b)
    print("OK: 0 mixed-by-concurrency or broken sets, every exit code documented" if not bad
          else f"{len(bad)} problem(s)")  # fmt: skip
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
