"""The measurements that run in a fresh interpreter, and how they are run.

Protocol: ``run_worker(kind, spec, timeout)`` starts ``python bench_suite.py --worker '<json>'``
(the entry script by its absolute path, so from any working directory; it puts this package
on sys.path and sets the BLAS threads before numpy is imported), the JSON being the spec with
``"kind"``; the worker (``serve``) prints its result as the last line of stdout. A timeout, a
crash or an empty output becomes a ``{"status": ...}`` row instead of ending the run. Every
result gets the subprocess's wall time ``wall_s`` [s] and the 1-minute load average ``load1``
before it.

Kinds: "fit" (train_agent; the fit record, times [s], peak RSS [MB], optionally the exact LML
and the direct error check), "sklearn_fit" (GaussianProcessRegressor per output dim) and
"replay_mem" (peak memory of a replay with a pickled table).
"""

from __future__ import annotations

import json
import math
import os
import pickle
import statistics
import subprocess
import sys
import time
import tracemalloc
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from gpdmp_cli.core.dmp.fit_notes import render_notes
from suite.data import case_data, synthetic_demo
from suite.fit_record import error_estimates, search_likelihoods
from suite.measure import exact_lml, exact_lml_rounding, peak_rss_mb, reset_peak, rss_now_mb
from suite.replay_setup import load_table, ring

#: The script a worker runs: the suite's entry point, beside this package.
ENTRY = Path(__file__).resolve().parent.parent / "bench_suite.py"
ERROR_REACH = 3.0  # the direct error check: over the data range and this many length-scales beyond
ERROR_POINTS_PER_L = 16  # ... with this many query points per length-scale


def direct_error(model) -> dict:
    """Approximation error of a reduced-rank model vs the exact GP at the same hyperparameters.

    Per dimension, max over u in [min X - 3 l, max X + 3 l] (16 points per length-scale) of
    |mean - exact mean| and |std - exact std| / sigma_f, std = sqrt(V + sigma_n^2) (predictive,
    as in the table), for (a) the reduced-rank posterior rebuilt on the model's own basis and
    (b) the model's predictor table. Also the gap between the rebuilt and the model's stored
    weights (a check that (a) is the model's posterior).
    """
    from gpdmp_cli.core.gp.gp import Hyper, posterior
    from gpdmp_cli.core.gp.hilbert import Basis, hilbert_posterior

    X = model.X
    out: dict[str, list] = {k: [] for k in ("post_mean", "post_std", "table_mean", "table_std",
                                            "weights_gap", "points")}  # fmt: skip
    for d in range(model.Y.shape[1]):
        y = model.Y[:, d]
        h = Hyper(float(model.lengthscale[d]), float(model.signal_std[d]),
                  float(model.noise_std[d]))  # fmt: skip
        ex = None if model.extra_noise is None else model.extra_noise[:, d]
        l, sf, sn2 = h.lengthscale, h.signal_std, h.noise_std**2
        lo, hi = float(X.min()) - ERROR_REACH * l, float(X.max()) + ERROR_REACH * l
        u = np.linspace(lo, hi, max(200, math.ceil(ERROR_POINTS_PER_L * (hi - lo) / l)))
        gp = posterior(X, y, h, ex)
        me, ve = gp.predict(u)
        assert ve is not None
        del gp
        se = np.sqrt(ve + sn2)
        tm, ts = model.table.evaluate(u)
        out["table_mean"].append(float(np.max(np.abs(tm[:, d] - me))) / sf)
        out["table_std"].append(float(np.max(np.abs(ts[:, d] - se))) / sf)
        if model.gp_method == "hilbert" and model.basis is not None:
            c, half, n = model.basis[d]
            hp = hilbert_posterior(X, y, h, ex, basis=Basis(c, half, n), max_basis=n)
            mh, vh = hp.predict(u)
            assert vh is not None
            out["post_mean"].append(float(np.max(np.abs(mh - me))) / sf)
            out["post_std"].append(float(np.max(np.abs(np.sqrt(vh + sn2) - se))) / sf)
            w = np.asarray(model.basis_weights[d])
            out["weights_gap"].append(float(np.max(np.abs(hp.weights - w)) / np.max(np.abs(w))))
        out["points"].append(int(u.size))
    return out


def _warm_up_fits(kw: dict) -> float:
    """numba cache load / compile of the kernels of both posteriors: small fits [s]."""
    from gpdmp_cli.core.dmp.dmp import DmpParams
    from gpdmp_cli.core.dmp.train import train_agent
    from gpdmp_cli.errors import GpdmpError

    t0 = time.perf_counter()
    for warm_kw in ({**kw, "method": "hilbert"}, kw):
        try:
            train_agent("warm", [synthetic_demo(300, 10)], DmpParams(), **warm_kw)
        except GpdmpError:
            pass
    return time.perf_counter() - t0


def _fit_summary(model) -> dict[str, Any]:
    """What a fit row reports of a trained model: its fit record, table and notes."""
    span = float(np.ptp(model.X))
    return {
        "method": model.gp_method,
        "M": None if model.basis is None else [int(b[2]) for b in model.basis],
        "search": search_likelihoods(model),
        "lml": model.log_marginal_likelihood.tolist(),
        "lengthscale": model.lengthscale.tolist(),
        "signal_std": model.signal_std.tolist(),
        "noise_std": model.noise_std.tolist(),
        "spanned_lengthscales": (span / model.lengthscale).tolist(),
        "fit_rmse": model.fit_rmse.tolist(),
        "table_nodes": model.table.n_nodes,
        "table_error_mean": model.table.error_mean,
        "table_error_std": model.table.error_std,
        "table_error_rel": max(model.table.error_mean, model.table.error_std)
        / float(np.min(model.signal_std)),
        "notes_error": error_estimates(model),
        "notes": list(render_notes(model)),
    }


def _exact_lmls(model) -> dict[str, list[float]]:
    """The exact LML [nats] at the model's hyperparameters and its rounding, per dim."""
    hyp = [(model.lengthscale[d], model.signal_std[d], model.noise_std[d])
           for d in range(model.Y.shape[1])]  # fmt: skip
    return {
        "lml_exact": [exact_lml(model.X, model.Y[:, d], *h) for d, h in enumerate(hyp)],
        "lml_rounding": [exact_lml_rounding(model.X, model.Y[:, d], *h) for d, h in enumerate(hyp)],
    }


def _error_check(model, demos, params, kw: dict) -> dict[str, Any]:
    """direct_error of the timed model if reduced-rank, else of a method "hilbert" refit (and
    of the timed model's table)."""
    from gpdmp_cli.core.dmp.train import train_agent
    from gpdmp_cli.errors import GpdmpError

    em = model
    if model.gp_method != "hilbert":
        try:
            em = train_agent("e", demos, params, **{**kw, "method": "hilbert"})
        except GpdmpError as e:
            return {"status": f"not available: {e}"}
    out = {"status": "ok", "model": "timed" if em is model else "hilbert refit",
           "method": em.gp_method, **direct_error(em)}  # fmt: skip
    if em is not model:  # the timed (exact-posterior) model: its table vs the exact GP
        own = direct_error(model)
        out["timed_table_mean"] = own["table_mean"]
        out["timed_table_std"] = own["table_std"]
    return out


def worker_fit(spec: dict) -> dict:
    """train_agent on a synthetic demo (default arguments unless the spec names them)."""
    from gpdmp_cli.core.dmp.train import train_agent
    from gpdmp_cli.errors import GpdmpError

    kw = {k: spec[k] for k in ("method", "restarts", "rest_after_end") if spec.get(k) is not None}
    warm = _warm_up_fits(kw)
    demos, params = case_data(spec)
    base = rss_now_mb()
    reset_peak()
    times, cpu, model = [], [], None
    for _ in range(spec["repeats"]):
        t0, c0 = time.perf_counter(), time.process_time()
        try:
            model = train_agent("a", demos, params, **kw)
        except GpdmpError as e:
            return {"status": f"not available: {e}"}
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    assert model is not None
    peak = peak_rss_mb()  # before the error check below (which holds exact (m, m) matrices)
    if spec.get("table_path"):
        with open(spec["table_path"], "wb") as fh:
            pickle.dump(model.table, fh)
    out: dict[str, Any] = {
        "status": "ok",
        "kwargs": kw,
        "time_s": statistics.median(times),
        "times_s": times,
        "cpu_s": statistics.median(cpu),
        "warmup_s": warm,
        **_fit_summary(model),
        "rss_before_fit_mb": base,
        "peak_rss_fit_mb": peak,
    }
    if spec.get("exact_lml"):
        out.update(_exact_lmls(model))
    if spec.get("error_check"):
        out["error"] = _error_check(model, demos, params, kw)
    return out


def sk_kernel(start, b):
    """scikit-learn's ConstantKernel * RBF + WhiteKernel at gpdmp's start and bounds b."""
    from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel

    return ConstantKernel(start.signal_std**2, tuple(v**2 for v in b["signal_std"])) * RBF(
        start.lengthscale, b["lengthscale"]
    ) + WhiteKernel(start.noise_std**2, tuple(v**2 for v in b["noise_std"]))


def _sklearn_dim(X: np.ndarray, y: np.ndarray, restarts: int) -> tuple[float, Any]:
    """(fit time [s], fitted GaussianProcessRegressor) of one output dim y (m,) at X (m,)."""
    from sklearn.gaussian_process import GaussianProcessRegressor

    from gpdmp_cli.core.gp.gp import default_bounds, default_start

    b = default_bounds(X, y)
    kernel = sk_kernel(default_start(X, y, b), b)
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        gpr = GaussianProcessRegressor(
            kernel, alpha=0.0, n_restarts_optimizer=restarts, random_state=0
        ).fit(X[:, None], y)
    return time.perf_counter() - t0, gpr


def worker_sklearn_fit(spec: dict) -> dict:
    """scikit-learn's GaussianProcessRegressor on each output dim of the case (one GP per dim,
    as train_agent does); time_s is the median over repeats of the summed fit times."""
    from gpdmp_cli.core.dmp.dmp import training_set

    demos, params = case_data(spec)
    ts = training_set(demos, params)
    X = ts.X
    base = rss_now_mb()
    reset_peak()
    totals = []
    out: dict[str, list] = {k: [] for k in ("lengthscale", "signal_std", "noise_std",
                                            "lml_sklearn", "lml_exact",
                                            "lml_rounding")}  # fmt: skip
    for rep in range(spec["repeats"]):
        total = 0.0
        for d in range(ts.Y.shape[1]):
            y = ts.Y[:, d]
            dt, gpr = _sklearn_dim(X, y, spec["restarts"])
            total += dt
            if rep == 0:
                k = gpr.kernel_
                l = float(k.k1.k2.length_scale)
                sf = float(np.sqrt(k.k1.k1.constant_value))
                sn = float(np.sqrt(k.k2.noise_level))
                out["lengthscale"].append(l)
                out["signal_std"].append(sf)
                out["noise_std"].append(sn)
                out["lml_sklearn"].append(float(gpr.log_marginal_likelihood_value_))
                if spec.get("exact_lml"):
                    out["lml_exact"].append(exact_lml(X, y, l, sf, sn))
                    out["lml_rounding"].append(exact_lml_rounding(X, y, l, sf, sn))
            del gpr
        totals.append(total)
    return {
        "status": "ok",
        "time_s": statistics.median(totals),
        "times_s": totals,
        **out,
        "lml_exact": out["lml_exact"] or None,
        "lml_rounding": out["lml_rounding"] or None,
        "rss_before_fit_mb": base,
        "peak_rss_fit_mb": peak_rss_mb(),
    }


def worker_replay_mem(spec: dict) -> dict:
    """Peak memory of a replay with a pickled table: VmHWM during the replay, and tracemalloc."""
    from gpdmp_cli.core.dmp.dmp import DmpParams
    from gpdmp_cli.core.team.rollout import AgentDynamics, rollout, warm_up

    warm_up()
    table = load_table(spec["table_path"])
    N = spec["N"]
    rng = np.random.default_rng(3)
    agents = [AgentDynamics(DmpParams(), table) for _ in range(N)]
    coop = ring(N, 1.0)
    x0, goal = rng.standard_normal((N, 3)), rng.standard_normal((N, 3))
    peak_before = peak_rss_mb()  # imports, numba kernel, table
    now_before = rss_now_mb()
    reset = reset_peak()
    tracemalloc.start()
    ro = rollout(agents, coop, x0, np.zeros((N, 3)), goal, spec["seconds"], 1e-3)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return {
        "status": "ok",
        "peak_rss_before_replay_mb": peak_before,
        "peak_rss_replay_mb": peak_rss_mb() if reset else None,
        "rss_now_before_mb": now_before,
        "rss_now_after_mb": rss_now_mb(),
        "tracemalloc_peak_mb": peak / 2**20,
        "result_mb": sum(a.nbytes for a in (ro.t, ro.x, ro.kappa)) / 2**20,
        "table_nodes": table.n_nodes,
        "table_dims": table.n_dims,
        "table_mb": 4 * table.mean.nbytes / 2**20,
    }


def _raw_recording(folder: Path, seconds: float, rate: float, noise: float) -> Path:
    """A Cartesian CSV of ``reach_path`` over ``seconds`` [s] at ``rate`` [Hz] with white
    position noise of std ``noise`` [m] (seed 11), as a tracker would log it."""
    from gpdmp_cli.testing.motion import reach_path

    t = np.arange(0.0, seconds + 1e-9, 1.0 / rate)
    x = reach_path(t, seconds) + noise * np.random.default_rng(11).standard_normal((t.size, 3))
    path = folder / f"reach_{rate:g}hz.csv"
    np.savetxt(path, np.column_stack([t, x]), delimiter=",", header="t,x,y,z", comments="",
               fmt="%.9f")  # fmt: skip
    return path


def worker_raw(spec: dict) -> dict:
    """`gpdmp record` + `gpdmp train` with every setting at its default (derivative "auto",
    hyperparameters optimised, rest_after_end) on a raw recording (``_raw_recording``), each
    timed (median of spec["repeats"]; a 10 Hz run first compiles and is excluded), then a
    replay at dt = 0.01 s for the tracking and goal errors [m]."""
    import warnings

    from gpdmp_cli.config import config_from_text
    from gpdmp_cli.core.team.replay import replay
    from gpdmp_cli.errors import GpdmpWarning
    from gpdmp_cli.pipeline.record import ingest
    from gpdmp_cli.pipeline.train import train_team

    folder = Path(spec["folder"])

    def config(rate: float):
        csv = _raw_recording(folder, spec["seconds"], rate, spec["noise"])
        return config_from_text(f'[[agent]]\nname = "a"\nrecording = "{csv}"\n', folder)

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", GpdmpWarning)
        t0 = time.perf_counter()
        small = config(10.0)
        train_team(small, {k: [i.demo for i in v] for k, v in ingest(small).items()})
        warm = time.perf_counter() - t0
        cfg = config(spec["rate"])
        record_s, train_s = [], []
        for _ in range(spec["repeats"]):
            t0 = time.perf_counter()
            demos = {k: [i.demo for i in v] for k, v in ingest(cfg).items()}
            t1 = time.perf_counter()
            team = train_team(cfg, demos)
            record_s.append(t1 - t0)
            train_s.append(time.perf_counter() - t1)
        result = replay(team, dt=0.01)
    agent = team.agents[0]
    m = result.metrics["agents"]["a"]
    forcing = agent.forcing
    basis = [d.basis[2] for d in getattr(forcing, "dims", ()) if d.basis is not None]
    return {
        "status": "ok",
        "n_samples": int(demos["a"][0].t.shape[0]),
        "record_s": statistics.median(record_s),
        "train_s": statistics.median(train_s),
        "total_s": statistics.median(r + t for r, t in zip(record_s, train_s, strict=True)),
        "warmup_s": warm,
        "tracking_rmse": m["tracking_rmse"],
        "goal_error": m["goal_error"],
        "method": getattr(forcing, "method", "n/a"),
        "M": int(max(basis, default=0)),
        "lengthscale": [float(d.hyper.lengthscale) for d in getattr(forcing, "dims", ())],
        "diagnostics": [str(d) for d in agent.diagnostics],
        "warnings": sorted({str(w.message)[:120] for w in caught}),
    }


WORKERS = {
    "fit": worker_fit,
    "sklearn_fit": worker_sklearn_fit,
    "replay_mem": worker_replay_mem,
    "raw": worker_raw,
}


def run_worker(kind: str, spec: dict, timeout: float) -> dict:
    """Run one worker in a fresh interpreter; its last stdout line is the JSON result."""
    payload = json.dumps({"kind": kind, **spec})
    cmd = [sys.executable, str(ENTRY), "--worker", payload]
    load = os.getloadavg()[0]  # other work on the machine slows the measurement
    t0 = time.perf_counter()
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return {"status": f"timed out after {timeout:.0f} s", "wall_s": timeout, "load1": load}
    wall = time.perf_counter() - t0
    lines = proc.stdout.strip().splitlines()
    if proc.returncode != 0 or not lines:
        err = proc.stderr.strip().splitlines()
        return {
            "status": f"error: {err[-1] if err else proc.returncode}",
            "wall_s": wall,
            "load1": load,
        }
    out = json.loads(lines[-1])
    out["wall_s"] = wall
    out["load1"] = load
    return out


def serve(payload: str) -> None:
    """The worker side: run the measurement the JSON payload names, print its JSON result."""
    spec = json.loads(payload)
    print(json.dumps(WORKERS[spec.pop("kind")](spec)))
