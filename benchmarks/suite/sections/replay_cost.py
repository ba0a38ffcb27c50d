"""Section [5], replay cost: the per agent-step time [us] of the compiled cooperative replay
(N agents, 3-D, dynamic cooperation, ring links, RK4 at 1 kHz) with the tables of trained
models, for the paper's model and gpdmp's, vs one scikit-learn ``predict(return_std=True)``
query at m = 1 000, 5 000. Runs in this process (numba compile excluded, measured apart)."""

from __future__ import annotations

import statistics
import time
from pathlib import Path

import numpy as np

from suite.data import DURATION, N_SCALES, NOISE_REL, SIGNAL_STD, span_of, synthetic_demo
from suite.measure import median_time
from suite.replay_setup import MODELS, load_table, ring

DT = 1e-3  # [s]


def _sklearn_predict(cfg: dict) -> list[dict]:
    """Rows {m, sklearn_us}: one predict(return_std=True) query [us], at the generating
    hyperparameters (no fit)."""
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import RBF, ConstantKernel

    from gpdmp_cli.core.dmp.dmp import DmpParams, training_set
    from gpdmp_cli.core.gp.gp import Hyper

    sk_rows = []
    hyper = Hyper(lengthscale=span_of(DURATION) / N_SCALES, signal_std=SIGNAL_STD,
                  noise_std=NOISE_REL * SIGNAL_STD)  # fmt: skip
    for m in cfg["sk_predict_ms"]:
        ts = training_set([synthetic_demo(m, N_SCALES)], DmpParams())
        gpr = GaussianProcessRegressor(
            ConstantKernel(hyper.signal_std**2, "fixed") * RBF(hyper.lengthscale, "fixed"),
            alpha=hyper.noise_std**2,
            optimizer=None,
        ).fit(ts.X[:, None], ts.Y[:, 0])
        q = np.array([[-2.345]])
        gpr.predict(q, return_std=True)
        us = 1e6 * median_time(lambda gpr=gpr, q=q: gpr.predict(q, return_std=True), cfg["sk_q"])
        sk_rows.append({"m": m, "sklearn_us": us})
        del gpr
    return sk_rows


def _table_for(tmp: Path, m: int, headline_m: int) -> tuple[Path, str] | None:
    """(path, source) of the table to replay at m: a real 3-D model where there is one (the
    headline's), else a 1-D model tiled to 3-D (the per-step cost depends on the table's size,
    not on its values); None if neither was trained."""
    cands = [(tmp / "table_headline.pkl", "3-D headline model")] if m == headline_m else []
    cands.append((tmp / f"table_{m}.pkl", "1-D model of [1] tiled to 3 dims"))
    return next(((p, src) for p, src in cands if p.exists()), None)


def _gpdmp_steps(cfg: dict, tmp: Path, headline_m: int) -> list[dict]:
    """Rows {m, N, model, gpdmp_us, spread_us, ...}: the median per agent-step time [us] of
    rollout_packed, and the range of its repeats. The repeats go round the rows (row 1, row 2,
    ..., row 1, row 2, ...), so that each row's median is taken over the whole section's
    time: this machine's speed has two levels 1.7x apart that last seconds, and one row's
    repeats in a row (0.1-0.3 s) landed in one level or the other (a full run gave 0.24 and
    0.45 us for rows of the same kernel and table a second apart)."""
    from gpdmp_cli.core.dmp.dmp import DmpParams
    from gpdmp_cli.core.team.rollout import AgentDynamics, pack_team, rollout_packed

    rng = np.random.default_rng(0)
    rows, cases = [], []
    steps = round(cfg["replay_s"] / DT)
    for m in cfg["replay_ms"]:
        found = _table_for(tmp, m, headline_m)
        if found is None:
            rows.append({"m": m, "status": "not available: no trained model at this m"})
            continue
        path, source = found
        table = load_table(path)
        for N, model in ((N, model) for N in cfg["teams"] for model in MODELS):
            agents = [AgentDynamics(DmpParams(), table) for _ in range(N)]
            coop = ring(N, 1.0, model)
            goal = rng.standard_normal((N, 3))
            packed = pack_team(agents, coop, goal)
            x0 = rng.standard_normal((N, 3))
            z0, lns0 = np.zeros((N, 3)), np.zeros(N)

            def run(packed=packed, x0=x0, z0=z0, lns0=lns0) -> None:
                rollout_packed(packed, x0, z0, lns0, cfg["replay_s"], DT)

            run()
            row = {"m": m, "N": N, "model": model, "status": "ok", "table_nodes": table.n_nodes,
                   "source": source}  # fmt: skip
            rows.append(row)
            cases.append((row, run, []))
    for _ in range(cfg["replay_repeats"]):
        for _row, run, times in cases:
            t0 = time.perf_counter()
            run()
            times.append(time.perf_counter() - t0)
    for row, _run, times in cases:
        per = [1e6 * t / (steps * row["N"]) for t in times]
        row["gpdmp_us"] = statistics.median(per)
        row["spread_us"] = [min(per), max(per)]
    return rows


def _print_rows(cfg: dict, compile_s: float, rows: list[dict], sk_rows: list[dict]) -> None:
    """Print both tables; add each sklearn row's speedup_vs_slowest (vs the slowest gpdmp row)."""
    print(
        f"\n[5] replay: per agent-step cost (3 dims, dynamic cooperation, ring links for N >= 3,"
        f" RK4 at 1 kHz, {cfg['replay_s']:g} s, median of {cfg['replay_repeats']} repeats taken"
        " round the rows) vs one "
        "scikit-learn predict(return_std=True)"
    )
    print(f"  numba compile/cache load of the replay kernel: {compile_s:.2f} s (excluded)")
    print(
        f"  {'m':>6} {'N':>3} {'model':>6} {'gpdmp [us]':>11} {'table nodes':>12} "
        f"{'repeats [us]':>13} {'target <=1us':>13}  table"
    )
    for r in rows:
        if r["status"] != "ok":
            print(f"  {r['m']:>6}   - {r['status']}")
            continue
        lo, hi = r["spread_us"]
        print(
            f"  {r['m']:>6} {r['N']:>3} {r['model']:>6} {r['gpdmp_us']:>11.3f} "
            f"{r['table_nodes']:>12} {f'{lo:.3f}-{hi:.3f}':>13} "
            f"{'met' if r['gpdmp_us'] <= 1.0 else 'NOT met':>13}  "
            f"{r['source']}"
        )
    print(f"  {'m':>6} {'sklearn [us]':>13} {'vs slowest gpdmp row':>21}")
    ok_rows = [r for r in rows if r["status"] == "ok"]
    worst = max((r["gpdmp_us"] for r in ok_rows), default=float("nan"))
    for r in sk_rows:
        r["speedup_vs_slowest"] = r["sklearn_us"] / worst
        print(f"  {r['m']:>6} {r['sklearn_us']:>13.1f} {r['speedup_vs_slowest']:>20.0f}x")
    gb = 8 * 60000**2 / 1e9
    print(f"  {60000:>6}  sklearn: not run (its exact predictor holds a 60 000^2 K: {gb:.0f} GB)")


def bench_replay(cfg: dict, tmp: Path, compile_s: float, headline_m: int) -> dict:
    """Section [5]: {"gpdmp": rows, "sklearn": rows, "compile_s" [s], "sklearn_at": {m: us}}."""
    sk_rows = _sklearn_predict(cfg)
    sk = {r["m"]: r["sklearn_us"] for r in sk_rows}
    rows = _gpdmp_steps(cfg, tmp, headline_m)
    _print_rows(cfg, compile_s, rows, sk_rows)
    return {"gpdmp": rows, "sklearn": sk_rows, "compile_s": compile_s, "sklearn_at": sk}
