"""The suite's run: the sizes, repeats and limits of a full run and of --quick, and ``main``
(options, the sections in order, the targets, the JSON file; ``--worker`` hands one
measurement to ``suite.workers.serve``)."""

from __future__ import annotations

import argparse
import json
import os
import platform
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from suite.measure import code_version
from suite.sections.exact_size import bench_exact_size
from suite.sections.fit_vs_m import bench_fit
from suite.sections.growth import bench_growth
from suite.sections.headline import bench_headline
from suite.sections.memory import bench_memory
from suite.sections.peer import bench_peer
from suite.sections.replay_cost import bench_replay
from suite.sections.startup import bench_startup
from suite.sections.team import bench_team
from suite.targets import targets
from suite.workers import serve

#: Sizes, repeats and limits of a full run (~5 min on 2 cores) and of --quick (~1 min).
FULL: dict[str, Any] = {
    "fit_ms": [1000, 5000, 20000, 60000],  # [1]
    "restarts": 2,  # sklearn's n_restarts_optimizer (train_agent: its default, also 2)
    "fit_repeats": 3,  # median of this many for fits at m <= 1000
    "sk_repeats": 1,
    "timeout": 240.0,  # per subprocess [s]
    "headline_repeats": 3,  # [2]
    "scales_m": 20000,  # [3]
    "scales_list": [10, 25, 50, 100, 200],
    "demos_list": [1, 2, 4],
    "exact_m": 1000,  # [4]
    "exact_curve": True,
    "exact_repeats": 1,
    "sk_predict_ms": [1000, 5000],  # [5]
    "sk_q": 200,
    "replay_ms": [1000, 60000],
    "teams": [2, 3, 10],
    "replay_s": 20.0,
    "replay_repeats": 15,  # taken round the rows (section [5])
    "peer_repeats": 5,  # [6]
    "peer_opt_repeats": 3,
    "peer_pairs": 15,  # interleaved rounds of gpdmp fixed (both posteriors) and the peer
    "mem_m": 60000,  # [7]
    "mem_replay_s": 100.0,
    "team_s": 100.0,  # [8]
    "team_repeats": 3,
    "startup_repeats": 5,  # [9]
}
QUICK: dict[str, Any] = {
    **FULL,
    "fit_ms": [1000, 5000],
    "fit_repeats": 1,
    "timeout": 60.0,
    "headline_repeats": 1,
    "scales_m": 5000,
    "scales_list": [10, 50, 200],
    "demos_list": [1, 2],
    "exact_curve": False,
    "sk_q": 30,
    "replay_s": 2.0,
    "replay_repeats": 3,
    "peer_repeats": 3,
    "peer_opt_repeats": 1,
    "peer_pairs": 5,
    "mem_replay_s": 10.0,
    "team_repeats": 1,
    "startup_repeats": 3,
}


def _environment(quick: bool, cfg: dict) -> dict[str, Any]:
    """Print the run's header; return the "env" block of the JSON."""
    env = {
        "OPENBLAS_NUM_THREADS": os.environ["OPENBLAS_NUM_THREADS"],
        "OMP_NUM_THREADS": os.environ["OMP_NUM_THREADS"],
        "python": platform.python_version(),
        "numpy": np.__version__,
        "cpus": os.cpu_count(),
        "code": code_version(),
    }
    print(
        f"gpdmp benchmark suite ({'quick' if quick else 'full'}); BLAS threads: "
        f"OPENBLAS_NUM_THREADS={env['OPENBLAS_NUM_THREADS']} "
        f"OMP_NUM_THREADS={env['OMP_NUM_THREADS']} (set before numpy is imported); "
        f"{env['python']}, numpy {env['numpy']}, {env['cpus']} CPUs; "
        f"per-measurement timeout {cfg['timeout']:g} s; code {env['code']}"
    )
    return env


#: The sections in order; --sections picks some (those that need another's results: with it).
SECTIONS = ("fit", "headline", "growth", "exact_size", "replay", "peer", "memory", "team",
            "startup")  # fmt: skip


def _sections(cfg: dict, res: dict[str, Any], compile_s: float, only: set[str]) -> None:
    """Run sections [1]-[9] in order (those in ``only``), each result under its key of res."""
    with tempfile.TemporaryDirectory() as tmp_s:
        tmp = Path(tmp_s)
        if "fit" in only:
            res["fit"] = bench_fit(cfg, tmp)
        if "headline" in only:
            res["headline"] = bench_headline(cfg, tmp)
        if "growth" in only:
            res["growth"] = bench_growth(cfg, res["fit"], res["headline"])
        if "exact_size" in only:
            res["exact_size"] = bench_exact_size(cfg, res["fit"])
        if "replay" in only:
            res["replay"] = bench_replay(cfg, tmp, compile_s, res["headline"]["spec"]["m"])
        if "peer" in only:
            res["peer"] = bench_peer(cfg)
        if "memory" in only:
            res["memory"] = bench_memory(cfg, tmp, res["fit"], res["headline"])
        if "team" in only:
            res["team"] = bench_team(cfg, tmp)
        if "startup" in only:
            res["startup"] = bench_startup(cfg, tmp)


def main(description: str = "gpdmp benchmark suite") -> None:
    """The command line of ``benchmarks/bench_suite.py``."""
    ap = argparse.ArgumentParser(description=description)
    ap.add_argument("--quick", action="store_true", help="fewer repeats and sizes (~1 min)")
    ap.add_argument("--json", default="bench_suite.json", help="output JSON path")
    ap.add_argument("--sections", default=",".join(SECTIONS),
                    help=f"comma-separated, of {', '.join(SECTIONS)} (default: all); growth, "
                    "exact_size and memory need fit and headline, replay headline")  # fmt: skip
    ap.add_argument("--worker", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        serve(args.worker)
        return
    from gpdmp_cli.core.team.rollout import warm_up

    only = set(args.sections.split(","))
    if only - set(SECTIONS):
        ap.error(f"unknown sections {sorted(only - set(SECTIONS))}; choose from {SECTIONS}")
    cfg = QUICK if args.quick else FULL
    env = _environment(args.quick, cfg)
    t_start = time.perf_counter()
    load0 = os.getloadavg()
    print(f"load average at start (1, 5, 15 min): {', '.join(f'{v:.2f}' for v in load0)}"
          " -- other processes on the machine distort the timings")  # fmt: skip
    compile_s = warm_up()
    res: dict[str, Any] = {"quick": args.quick, "config": cfg, "env": env}
    _sections(cfg, res, compile_s, only)
    res["targets"] = targets(res)
    res["total_wall_s"] = time.perf_counter() - t_start
    res["env"]["loadavg_start"] = load0
    res["env"]["loadavg_end"] = os.getloadavg()
    print("\ntargets (computed from the measurements above)")
    for t in res["targets"]:
        mark = "met" if t["met"] else ("NOT met" if t["met"] is False else "n/a")
        print(f"  [{mark:>7}] {t['target']}: {t['value']}")
    print(
        f"\ntotal wall time {res['total_wall_s']:.0f} s; load average at the end: "
        f"{', '.join(f'{v:.2f}' for v in res['env']['loadavg_end'])}; JSON: {args.json}"
    )
    Path(args.json).write_text(json.dumps(res, indent=1, default=float))
