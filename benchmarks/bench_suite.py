"""Benchmark suite of gpdmp (issue 6): fit, replay, a DMP peer, memory, a 10-agent team.

    pip install -e ".[test,bench]"   # scikit-learn; movement_primitives, the DMP peer
    python benchmarks/bench_suite.py [--quick] [--json out.json]

One table per comparison on stdout, every number in the JSON file (default
``bench_suite.json`` in the current folder), and a final "targets" list whose met / not met
and values are computed from the measurements of this run (no number is typed in).

How the timings are taken
=========================

- BLAS runs on one thread (OPENBLAS_NUM_THREADS=1, OMP_NUM_THREADS=1, set before numpy is
  imported): on a 2-core machine competing BLAS threads distort timings by up to 26x, and a
  control loop owns one core anyway. scikit-learn runs under the same setting.
- Every fit and every memory measurement runs in its own subprocess (this script with
  ``--worker``): a slow O(m^3) fit is stopped by a timeout, a refused fit (FitError) is
  reported as "not available: <message>" instead of ending the run, and the peak memory
  belongs to that one measurement. Peak memory is the kernel's high-water mark of the
  process's resident set, ``VmHWM`` in /proc/self/status (reset with /proc/self/clear_refs
  where one phase is measured). ``ru_maxrss`` is *not* used: Linux carries it across execve,
  so a worker spawned from a parent that once held 800 MB reports 800 MB.
- A fit worker first runs small train_agent fits (m = 300; method "hilbert" and the method
  timed), so numba's cache load / compilation of the reduced-rank kernels is excluded from the
  fit time; it is reported as "warm-up". The fit time is the wall time of the whole
  train_agent call (training set, search, posterior, predictor table, notes);
  scikit-learn's is GaussianProcessRegressor.fit only (summed over output dims). Times are
  medians of a few repeats where a fit takes < ~1 s (and for the headline), one call
  otherwise. train_agent may run the dimensions of an agent in threads: the headline also
  reports the process CPU time, and the 1-minute load average before it (the machine's other
  work, e.g. a test run, takes a core and slows every number here).
- scikit-learn is fitted only where its time, extrapolated as t(1 000) (m / 1 000)^3, fits in
  the per-subprocess timeout; elsewhere the extrapolation is shown as "~N est".
- Replay times exclude the numba compilation of the replay kernel (measured apart).

Sections
========

1. Fit with hyperparameter optimisation (l, sigma_f, sigma_n; train_agent defaults: method
   "auto", 2 restarts) at m = 1 000 ... 60 000 samples of one output dimension, vs
   scikit-learn's GaussianProcessRegressor (ConstantKernel * RBF + WhiteKernel, the same
   data-derived bounds, start and number of restarts, L-BFGS-B) where its O(m^3) time,
   extrapolated from m = 1 000, fits in the timeout. Synthetic forcing targets over a fixed
   log-phase span (100 s at Table I gains: s~ in [-5, 0]) holding 50 length-scales.
   Approximation error, relative to sigma_f, max over the data range and 3 length-scales
   beyond: for m <= 5 000 measured directly against the exact GP (``core.gp.posterior``) at
   the SAME hyperparameters, on a model fitted with method "hilbert" (the timed model itself
   when it is reduced-rank, else a refit) so that the reduced-rank posterior is what is
   measured -- both the posterior (rebuilt on the model's basis) and the predictor table the
   replay uses; for m > 5 000 (the exact GP is refused or too slow) the error estimate of
   train_agent's notes (the posterior against a second basis).
2. Headline: one train_agent call (defaults) on a 3-D demonstration of 60 s at 1 kHz
   (m = 60 000 per dimension, about 50 length-scales): time, method, M, fitted
   hyperparameters, the notes' error estimate, peak RSS of the subprocess. Its table also
   serves the m = 60 000 rows of 5 and the replay of 7.
3. Fit time vs m (the rows of 1), vs the number of length-scales spanned at fixed m, and vs
   the number of demonstrations (K recordings of the headline's movement: m = K x 60 000).
4. Exact-size fits (m = 1 000): gpdmp "auto" (reduced-rank search, exact posterior), gpdmp
   "exact" and scikit-learn, each with its time and the EXACT log marginal likelihood at its
   optimum (``core.gp.log_marginal_likelihood``, also at scikit-learn's hyperparameters), per
   output dim. Two cases: the synthetic data of 1 (a GP sample, sigma_f / sigma_n = 100), and
   (full run) the 2-D curve of 6, a smooth, nearly noise-free movement whose optimum sits at
   the noise lower bound (sigma_f / sigma_n ~ 1e6), where the search is hardest.
5. Per agent-step cost of the compiled cooperative replay (N = 2, 3, 10 agents, 3-D, dynamic
   cooperation, ring links for N >= 3, RK4 at 1 kHz) with the tables of trained models, vs
   one scikit-learn ``predict(return_std=True)`` query (m = 1 000, 5 000).
6. A 1 000-sample 2-D demonstration: gpdmp train (fixed data-derived hyperparameters, and
   optimised) + replay vs movement_primitives' DMP.imitate + open_loop, time and RMSE to the
   demonstration, both at movement_primitives' gains, dt = 1 ms.
7. Peak memory at m = 60 000: train (the fit subprocesses of 1 and 2, VmHWM during the fit)
   and replay (3 agents with the headline's table, 100 s; VmHWM reset just before it).
8. A 10-agent ring, 1 kHz, 100 s replay: wall time, formation error, goal convergence.
"""

from __future__ import annotations

import os

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_v] = "1"

import argparse
import inspect
import json
import math
import pickle
import platform
import re
import statistics
import subprocess
import sys
import tempfile
import time
import tracemalloc
import warnings
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

# --------------------------------------------------------------------------------------------
# Synthetic data
# --------------------------------------------------------------------------------------------

#: Synthetic demonstrations of sections 1 and 3: 100 s at the Table I gains (gamma = 0.05,
#: tau = 1), so s~ = -0.05 t runs over [-5, 0].
DURATION = 100.0
SIGNAL_STD = 2.5e-3  # forcing targets [unit/s^2]; x responds with ~f / (alpha beta) = 1 unit
NOISE_REL = 1e-2  # target noise std relative to SIGNAL_STD
N_FEATURES = 400  # random Fourier features of the synthetic GP sample
N_SCALES = 50  # generating length-scales over the span (sections 1, 2, 4)
#: Approximation error is measured directly (against the exact GP) up to this m.
DIRECT_ERROR_MAX_M = 5_000
ERROR_REACH = 3.0  # ... over the data range and this many length-scales beyond
ERROR_POINTS_PER_L = 16  # query points per length-scale of that comparison
ERROR_TARGET = 1e-3  # [signal_std]
#: "Equal" log marginal likelihood: within max(LML_TOL_ABS, LML_TOL_REL |LML|) nats.
LML_TOL_ABS, LML_TOL_REL = 1e-3, 1e-6


def span_of(duration: float) -> float:
    """Log-phase span of a demonstration of this duration at the default DmpParams."""
    from gpdmp_cli.core.dmp import DmpParams

    p = DmpParams()
    return p.gamma * duration / p.tau


def forcing_signal(u: np.ndarray, ell: float, seed: int = 0) -> np.ndarray:
    """A sample of a zero-mean SE GP with length-scale ell at log-phases u (m,).

    Random Fourier features (Rahimi & Recht 2007): f(u) = sigma sqrt(2/R) sum cos(w_r u + b_r),
    w_r ~ N(0, 1/l^2), b_r ~ U(0, 2 pi), the same function for every m (seeded).
    """
    rng = np.random.default_rng(seed)
    w = rng.standard_normal(N_FEATURES) / ell
    b = rng.uniform(0.0, 2.0 * np.pi, N_FEATURES)
    out = np.zeros_like(u)
    for lo in range(0, N_FEATURES, 50):  # chunks keep the (m, 50) block small at m = 60 000
        out += np.cos(np.outer(u, w[lo : lo + 50]) + b[lo : lo + 50]).sum(axis=1)
    return SIGNAL_STD * math.sqrt(2.0 / N_FEATURES) * out


def synthetic_demo(
    m: int,
    n_scales: float,
    n_dims: int = 1,
    duration: float = DURATION,
    seed: int = 0,
    noise_seed: int | None = None,
):
    """A Demonstration of m samples over duration [s] whose eq. (3) forcing targets are GP
    samples (length-scale span / n_scales, one per dimension) plus noise (drawn with
    noise_seed, default seed + 1: demonstrations of one movement differ in it only).

    x: a minimum-jerk move from 0 to 1; xd its derivative; xdd is *set* so that
    forcing_targets(x, xd, xdd, x[-1]) = f(s~) + noise exactly (the demo is not a physical
    trajectory; only its training targets matter for the fit).
    """
    from gpdmp_cli.core.demo import Demonstration
    from gpdmp_cli.core.dmp import DmpParams, log_phase

    p = DmpParams()
    t = np.linspace(0.0, duration, m)
    s = t / duration
    x1 = 10 * s**3 - 15 * s**4 + 6 * s**5
    xd1 = (30 * s**2 - 60 * s**3 + 30 * s**4) / duration
    u = log_phase(t, p)
    ell = span_of(duration) / n_scales
    rng = np.random.default_rng(seed + 1 if noise_seed is None else noise_seed)
    x = np.repeat(x1[:, None], n_dims, axis=1)
    xd = np.repeat(xd1[:, None], n_dims, axis=1)
    f = np.stack([forcing_signal(u, ell, seed + 10 * d) for d in range(n_dims)], axis=1)
    f += NOISE_REL * SIGNAL_STD * rng.standard_normal(f.shape)
    goal = x[-1]
    xdd = (f + p.alpha * (p.beta * (goal[None, :] - x) - p.tau * xd)) / p.tau**2
    return Demonstration(t=t, x=x, xd=xd, xdd=xdd, mask=np.ones(m, dtype=bool), source="synthetic")


def peer_params(duration: float):
    """movement_primitives' DMP gains (alpha_y = 25, beta_y = 6.25 = alpha/4, critically damped;
    tau = execution time; its phase reaches 0.01 at the end: alpha_z = ln 100) as DmpParams."""
    from gpdmp_cli.core.dmp import DmpParams

    return DmpParams(alpha=25.0, beta=6.25, gamma=math.log(100.0), tau=duration)


def case_data(spec: dict):
    """(demonstrations, DmpParams) of a worker spec: data "synthetic" (default; m, n_scales,
    n_dims, duration, n_demos: that many demonstrations of one movement, differing in their
    noise) or "curve" (the 2-D curve of section 6 at movement_primitives' gains)."""
    from gpdmp_cli.core.dmp import DmpParams

    if spec.get("data", "synthetic") == "curve":
        demo = curve_demo()
        return [demo], peer_params(demo.duration)
    demos = [
        synthetic_demo(
            spec["m"],
            spec["n_scales"],
            spec.get("n_dims", 1),
            spec.get("duration", DURATION),
            noise_seed=100 + k,
        )
        for k in range(spec.get("n_demos", 1))
    ]
    return demos, DmpParams()


# --------------------------------------------------------------------------------------------
# Helpers
# --------------------------------------------------------------------------------------------


def median_time(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def _status_mb(field: str) -> float:
    """A memory field of /proc/self/status (VmHWM: peak RSS, VmRSS: current RSS) [MB]."""
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith(field + ":"):
                return int(line.split()[1]) / 1024.0
    return math.nan


def peak_rss_mb() -> float:
    """Peak resident set size of this process since exec or the last reset_peak() [MB]."""
    return _status_mb("VmHWM")


def rss_now_mb() -> float:
    return _status_mb("VmRSS")


def reset_peak() -> bool:
    """Reset VmHWM to the current RSS (Linux >= 4.0: write 5 to /proc/self/clear_refs)."""
    try:
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")
        return True
    except OSError:
        return False


def code_version() -> str:
    """The git commit of the repository, "+ modified" if gpdmp_cli has uncommitted changes."""
    root = Path(__file__).resolve().parent.parent
    try:

        def git(*a: str) -> str:
            return subprocess.run(
                ["git", *a], cwd=root, text=True, capture_output=True, timeout=10
            ).stdout.strip()

        head, dirty = git("rev-parse", "--short", "HEAD"), git("status", "--porcelain", "gpdmp_cli")
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return (head or "unknown") + (" + modified gpdmp_cli" if dirty else "")


def train_defaults() -> dict[str, Any]:
    """The defaults of train_agent's keyword arguments, read from its signature."""
    from gpdmp_cli.core.train import train_agent

    out = {}
    for k, v in inspect.signature(train_agent).parameters.items():
        if v.default is not inspect.Parameter.empty:
            d = v.default
            out[k] = sorted(d) if isinstance(d, frozenset) else d
    return out


_ERR_NOTE = re.compile(r"error estimate \(against a second basis\): mean (\S+), std (\S+) signal")
_SEARCH_M = re.compile(r"reduced-rank (\S+) \(M = (\d+)\)")


def notes_error_estimates(notes: list[str]) -> list[tuple[float, float]]:
    """(mean, std) error estimates [signal_std] of the reduced-rank posterior, one per dim."""
    found = (_ERR_NOTE.search(n) for n in notes)
    return [(float(mo.group(1)), float(mo.group(2))) for mo in found if mo]


def notes_search_lml(notes: list[str]) -> list[tuple[float, int]]:
    """(reduced-rank LML, M of the search) per dim, from the notes of an exact-posterior fit."""
    found = (_SEARCH_M.search(n) for n in notes)
    return [(float(mo.group(1)), int(mo.group(2))) for mo in found if mo]


def exact_lml(X: np.ndarray, y: np.ndarray, l: float, sf: float, sn: float) -> float:
    """The exact GP log marginal likelihood [nats] at these hyperparameters (O(m^3))."""
    from gpdmp_cli.core.gp import log_marginal_likelihood

    return float(log_marginal_likelihood(X, y, np.log([l, sf, sn]), np.zeros(3, bool))[0])


def exact_lml_rounding(X: np.ndarray, y: np.ndarray, l: float, sf: float, sn: float) -> float:
    """|exact_lml - the same LML by core.gp.posterior| [nats]: two float64 computations of one
    number, so a lower bound of its rounding error. At sigma_f / sigma_n ~ 1e6 (K_y's condition
    ~ 1e15) it reaches 0.01-0.1 nats: optima closer than that cannot be ranked."""
    from gpdmp_cli.core.gp import Hyper, posterior

    alt = posterior(X, y, Hyper(l, sf, sn)).log_marginal_likelihood
    return abs(exact_lml(X, y, l, sf, sn) - float(alt))


def tile_table(table, n: int):
    """A 1-D table (G, 1) repeated over n dimensions (each dimension the same forcing term)."""
    if table.n_dims == n:
        return table
    rep = {
        k: np.repeat(getattr(table, k), n, axis=-1)
        for k in (
            "mean",
            "dmean",
            "std",
            "dstd",
            "tail_lo_mean",
            "tail_lo_std",
            "tail_hi_mean",
            "tail_hi_std",
            "noise_std",
            "signal_std",
        )
    }
    return replace(table, **rep)


#: The two models a replay can run: the paper's (distance links, eq. (7); no hand-over; eq. (16)
#: as printed) and gpdmp's defaults (displacement links, velocity hand-over, certainty floor).
MODELS = ("paper", "gpdmp")


def ring(N: int, d: float | np.ndarray, model: str = "paper"):
    from gpdmp_cli.config import CERTAINTY_FLOOR, HANDOVER_RATE
    from gpdmp_cli.core.cooperation import Cooperation

    links = np.array([(i, (i + 1) % N) for i in range(N)] if N > 2 else [(0, 1)])
    dist = np.broadcast_to(np.asarray(d, dtype=float), (len(links),)).copy()
    extra = {}
    if model == "gpdmp":  # offsets of length d, in the xy-plane around the ring
        ang = 2 * np.pi * np.arange(len(links)) / len(links)
        offset = dist[:, None] * np.stack([np.cos(ang), np.sin(ang), 0 * ang], axis=1)
        extra = {
            "formation": ("displacement",) * len(links),
            "offset": offset,
            "handover_rate": HANDOVER_RATE,
            "certainty_floor": CERTAINTY_FLOOR,
        }
    return Cooperation(
        n_agents=N,
        links=links,
        distance=dist,
        weight=np.ones(len(links)),
        scheme="dynamic",
        kappa_max=5.0 * N,
        **extra,
    )


def sk_kernel(start, b):
    from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel

    return ConstantKernel(start.signal_std**2, tuple(v**2 for v in b["signal_std"])) * RBF(
        start.lengthscale, b["lengthscale"]
    ) + WhiteKernel(start.noise_std**2, tuple(v**2 for v in b["noise_std"]))


def fmt(r: dict, key: str, spec: str = ".2f", idx: int | None = None) -> str:
    """r[key] (or r[key][idx]) formatted, "n/a" for a failed measurement or a missing value."""
    if r.get("status") != "ok" or r.get(key) is None:
        return "n/a"
    v = r[key] if idx is None else r[key][idx]
    return "n/a" if v is None else format(v, spec)


def status_lines(label: str, r: dict) -> None:
    if r.get("status") != "ok":
        print(f"  {label}: {r.get('status')}")


# --------------------------------------------------------------------------------------------
# Workers (run in a subprocess: python bench_suite.py --worker '<json>')
# --------------------------------------------------------------------------------------------


def direct_error(model) -> dict:
    """Approximation error of a reduced-rank model vs the exact GP at the same hyperparameters.

    Per dimension, max over u in [min X - 3 l, max X + 3 l] (16 points per length-scale) of
    |mean - exact mean| and |std - exact std| / sigma_f, std = sqrt(V + sigma_n^2) (predictive,
    as in the table), for (a) the reduced-rank posterior rebuilt on the model's own basis and
    (b) the model's predictor table. Also the gap between the rebuilt and the model's stored
    weights (a check that (a) is the model's posterior).
    """
    from gpdmp_cli.core.gp import Hyper, posterior
    from gpdmp_cli.core.hilbert import Basis, hilbert_posterior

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


def worker_fit(spec: dict) -> dict:
    """train_agent on a synthetic demo (default arguments unless the spec names them)."""
    from gpdmp_cli.core.dmp import DmpParams
    from gpdmp_cli.core.train import train_agent
    from gpdmp_cli.errors import GpdmpError

    kw = {k: spec[k] for k in ("method", "restarts") if spec.get(k) is not None}
    t0 = time.perf_counter()
    # numba cache load / compile of the kernels, excluded from the timing: both posteriors
    for warm_kw in ({**kw, "method": "hilbert"}, kw):
        try:
            train_agent("warm", [synthetic_demo(300, 10)], DmpParams(), **warm_kw)
        except GpdmpError:
            pass
    warm = time.perf_counter() - t0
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
    notes = list(model.notes)
    span = float(np.ptp(model.X))
    out: dict[str, Any] = {
        "status": "ok",
        "kwargs": kw,
        "time_s": statistics.median(times),
        "times_s": times,
        "cpu_s": statistics.median(cpu),
        "warmup_s": warm,
        "method": model.gp_method,
        "M": None if model.basis is None else [int(b[2]) for b in model.basis],
        "search": [{"lml_reduced_rank": a, "M": b} for a, b in notes_search_lml(notes)],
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
        "notes_error": notes_error_estimates(notes),
        "notes": notes,
        "rss_before_fit_mb": base,
        "peak_rss_fit_mb": peak,
    }
    if spec.get("exact_lml"):
        hyp = [(model.lengthscale[d], model.signal_std[d], model.noise_std[d])
               for d in range(model.Y.shape[1])]  # fmt: skip
        out["lml_exact"] = [exact_lml(model.X, model.Y[:, d], *h) for d, h in enumerate(hyp)]
        out["lml_rounding"] = [
            exact_lml_rounding(model.X, model.Y[:, d], *h) for d, h in enumerate(hyp)
        ]
    if spec.get("error_check"):
        em: Any = model
        if model.gp_method != "hilbert":
            try:
                em = train_agent("e", demos, params, **{**kw, "method": "hilbert"})
            except GpdmpError as e:
                out["error"] = {"status": f"not available: {e}"}
                em = None
        if em is not None:
            out["error"] = {"status": "ok", "model": "timed" if em is model else "hilbert refit",
                            "method": em.gp_method, **direct_error(em)}  # fmt: skip
            if em is not model:  # the timed (exact-posterior) model: its table vs the exact GP
                own = direct_error(model)
                out["error"]["timed_table_mean"] = own["table_mean"]
                out["error"]["timed_table_std"] = own["table_std"]
    return out


def worker_sklearn_fit(spec: dict) -> dict:
    """scikit-learn's GaussianProcessRegressor on each output dim of the case (one GP per dim,
    as train_agent does); time_s is the median over repeats of the summed fit times."""
    from sklearn.gaussian_process import GaussianProcessRegressor

    from gpdmp_cli.core.dmp import training_set
    from gpdmp_cli.core.gp import default_bounds, default_start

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
            b = default_bounds(X, y)
            kernel = sk_kernel(default_start(X, y, b), b)
            t0 = time.perf_counter()
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                gpr = GaussianProcessRegressor(
                    kernel, alpha=0.0, n_restarts_optimizer=spec["restarts"], random_state=0
                ).fit(X[:, None], y)
            total += time.perf_counter() - t0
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
    from gpdmp_cli.core.dmp import DmpParams
    from gpdmp_cli.core.rollout import AgentDynamics, rollout, warm_up

    warm_up()
    with open(spec["table_path"], "rb") as fh:
        table = tile_table(pickle.load(fh), 3)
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


WORKERS = {"fit": worker_fit, "sklearn_fit": worker_sklearn_fit, "replay_mem": worker_replay_mem}


def run_worker(kind: str, spec: dict, timeout: float) -> dict:
    """Run one worker in a fresh interpreter; its last stdout line is the JSON result."""
    payload = json.dumps({"kind": kind, **spec})
    cmd = [sys.executable, os.path.abspath(__file__), "--worker", payload]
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


# --------------------------------------------------------------------------------------------
# 1. Fit vs m, with the approximation error; vs scikit-learn
# --------------------------------------------------------------------------------------------


def error_summary(r: dict) -> tuple[str, float | None, float | None]:
    """(source, max mean error, max std error) [signal_std] of a fit row, over its dims."""
    if r.get("status") != "ok":
        return "-", None, None
    e = r.get("error")
    if e and e.get("status") == "ok" and e["post_mean"]:
        src = "direct" if e["model"] == "timed" else "refit"
        return src, max(e["post_mean"]), max(e["post_std"])
    if r.get("notes_error"):
        return "estimate", max(a for a, _ in r["notes_error"]), max(b for _, b in r["notes_error"])
    return "-", None, None


def m_label(o: dict) -> str:
    """The basis size of a fit row: posterior M, or (search M) for an exact posterior."""
    if o.get("status") != "ok":
        return "-"
    if o["M"] is not None:
        return ",".join(str(v) for v in o["M"])
    return f"({','.join(str(s['M']) for s in o['search'])})" if o["search"] else "-"


def bench_fit(cfg: dict, tmp: Path) -> dict:
    rows = []
    sk_1k = None
    for m in cfg["fit_ms"]:
        spec = {
            "m": m,
            "n_scales": N_SCALES,
            "repeats": cfg["fit_repeats"] if m <= 1000 else 1,
            "table_path": str(tmp / f"table_{m}.pkl"),
            "error_check": m <= DIRECT_ERROR_MAX_M,
            "exact_lml": m <= cfg["exact_m"],
        }
        ours = run_worker("fit", spec, cfg["timeout"])
        sk: dict[str, Any]
        est = None
        if sk_1k is not None:
            est = sk_1k["time_s"] * (m / sk_1k["m"]) ** 3
        if sk_1k is not None and est is not None and est > cfg["timeout"]:
            sk = {"status": f"skipped: O(m^3), ~{est:.0f} s estimated from m = {sk_1k['m']}",
                  "estimate_s": est}  # fmt: skip
        else:
            sk = run_worker(
                "sklearn_fit",
                {"m": m, "n_scales": N_SCALES, "restarts": cfg["restarts"],
                 "repeats": cfg["sk_repeats"] if m <= 1000 else 1, "exact_lml": m <= 5000},
                cfg["timeout"],
            )  # fmt: skip
            if sk.get("status") == "ok" and sk_1k is None:
                sk_1k = {**sk, "m": m}
        rows.append({"m": m, "gpdmp": ours, "sklearn": sk})

    d = train_defaults()
    print(
        f"\n[1] fit with hyperparameter optimisation vs m: one output dim, 100 s at Table I "
        f"gains (s~ in [-5, 0]) holding {N_SCALES} generating length-scales; train_agent "
        f"defaults (method {d['method']!r}, restarts {d['restarts']}, optimize "
        f"{'/'.join(d['optimize'])}, exact_max {d['exact_max']}, max_basis {d['max_basis']}); "
        f"scikit-learn with the same bounds, start and {cfg['restarts']} restarts"
    )
    print(
        "  err: max |mean diff| and max |std diff| / sigma_f over the data and "
        f"{ERROR_REACH:g} length-scales beyond, of the reduced-rank posterior; direct = the timed "
        "model vs the exact GP at the same hyperparameters; refit = the same on a "
        f'method "hilbert" refit (the timed posterior is exact; m <= {DIRECT_ERROR_MAX_M}); '
        "estimate = train_agent's note (vs a second basis). M: sine features of the posterior, "
        "(M) those of the search when the posterior is exact"
    )
    print(
        f"{'m':>6} {'method':>7} {'M':>5} {'gpdmp [s]':>10} {'l fit':>8} {'span/l':>7} "
        f"{'err mean':>9} {'err std':>9} {'err src':>8} {'sklearn [s]':>12} {'speed-up':>9}"
    )
    for r in rows:
        o, s = r["gpdmp"], r["sklearn"]
        ok_o, ok_s = o.get("status") == "ok", s.get("status") == "ok"
        sp = f"{s['time_s'] / o['time_s']:.1f}x" if ok_o and ok_s else "-"
        src, em, es = error_summary(o)
        M = m_label(o)
        sk_t = "n/a"
        if ok_s:
            sk_t = fmt(s, "time_s")
        elif "estimate_s" in s:
            sk_t = f"~{s['estimate_s']:.{'0f' if s['estimate_s'] < 1e5 else '1e'}} est"
        print(
            f"{r['m']:>6} {o.get('method', '-'):>7} {M:>5} {fmt(o, 'time_s'):>10} "
            f"{fmt(o, 'lengthscale', '.4f', 0):>8} {fmt(o, 'spanned_lengthscales', '.1f', 0):>7} "
            f"{'n/a' if em is None else format(em, '.1e'):>9} "
            f"{'n/a' if es is None else format(es, '.1e'):>9} {src:>8} {sk_t:>12} {sp:>9}"
        )
    for r in rows:
        status_lines(f"m = {r['m']} gpdmp", r["gpdmp"])
        status_lines(f"m = {r['m']} sklearn", r["sklearn"])
        o = r["gpdmp"]
        e = o.get("error") if o.get("status") == "ok" else None
        if e and e.get("status") == "ok":
            line = (
                f"  m = {r['m']}: direct check on the {e['model']} model ({e['method']}, "
                f"{e['points'][0]} points): posterior mean {max(e['post_mean']):.2e}, std "
                f"{max(e['post_std']):.2e}; its table mean {max(e['table_mean']):.2e}, std "
                f"{max(e['table_std']):.2e} signal_std (rebuilt vs stored weights: "
                f"{max(e['weights_gap']):.1e} rel.)"
            )
            if "timed_table_mean" in e:
                line += (
                    f"; the timed {o['method']}-posterior model's table: mean "
                    f"{max(e['timed_table_mean']):.2e}, std {max(e['timed_table_std']):.2e}"
                )
            print(line)
        elif e:
            print(f"  m = {r['m']}: direct error check {e.get('status')}")
        if o.get("status") == "ok" and o["notes_error"] and (not e or e.get("status") != "ok"):
            a, b = o["notes_error"][0]
            print(f"  m = {r['m']}: notes' error estimate (vs a second basis): mean {a:.2g}, "
                  f"std {b:.2g} signal_std")  # fmt: skip
    for r in rows:
        o, s = r["gpdmp"], r["sklearn"]
        if o.get("status") == "ok" and s.get("status") == "ok":
            print(
                f"  m = {r['m']}: sklearn l = {s['lengthscale'][0]:.4f}, sigma_f = "
                f"{s['signal_std'][0]:.4g}, sigma_n = {s['noise_std'][0]:.4g}; gpdmp l = "
                f"{o['lengthscale'][0]:.4f}, sigma_f = {o['signal_std'][0]:.4g}, sigma_n = "
                f"{o['noise_std'][0]:.4g}"
            )
    ok = [r["gpdmp"] for r in rows if r["gpdmp"].get("status") == "ok"]
    if ok:
        print(
            f"  warm-up excluded (numba cache load + a 300-sample fit): "
            f"{min(o['warmup_s'] for o in ok):.2f}-{max(o['warmup_s'] for o in ok):.2f} s"
        )
    return {"rows": rows, "train_defaults": d}


# --------------------------------------------------------------------------------------------
# 2. Headline: 60 s at 1 kHz, 3 dimensions
# --------------------------------------------------------------------------------------------


def bench_headline(cfg: dict, tmp: Path) -> dict:
    rate, secs, n_dims = 1000.0, 60.0, 3
    m = round(secs * rate)
    spec = {
        "m": m,
        "n_scales": N_SCALES,
        "n_dims": n_dims,
        "duration": (m - 1) / rate,  # m samples 1 ms apart
        "repeats": cfg["headline_repeats"],
        "table_path": str(tmp / "table_headline.pkl"),
    }
    r = run_worker("fit", spec, cfg["timeout"])
    d = train_defaults()
    print(
        f"\n[2] HEADLINE: one train_agent call (defaults: method {d['method']!r}, restarts "
        f"{d['restarts']}, optimize {'/'.join(d['optimize'])}) on a {secs:g} s, "
        f"{rate / 1e3:g} kHz, {n_dims}-D recording: m = {m} per dimension, "
        f"{N_SCALES} generating length-scales per dimension"
    )
    if r.get("status") != "ok":
        print(f"  {r.get('status')}")
        return {"spec": spec, "result": r}
    times = ", ".join(f"{t:.2f}" for t in r["times_s"])
    print(f"  fit time      {r['time_s']:.2f} s wall (median of {len(r['times_s'])}: {times} s; "
          f"warm-up {r['warmup_s']:.2f} s excluded)   target <= 10 s: "
          f"{'met' if r['time_s'] <= 10 else 'NOT met'}")  # fmt: skip
    print(f"                process CPU {r['cpu_s']:.2f} s (all threads; CPU / wall "
          f"{r['cpu_s'] / r['time_s']:.2f}); load average before the subprocess "
          f"{r['load1']:.2f} on {os.cpu_count()} CPUs")  # fmt: skip
    print(f"  method        {r['method']} posterior; M = {r['M']}")
    print(f"  {'dim':>3} {'l':>9} {'sigma_f':>10} {'sigma_n':>10} {'span/l':>7} "
          f"{'LML':>12} {'err mean':>9} {'err std':>9}")  # fmt: skip
    for k in range(n_dims):
        e = r["notes_error"][k] if k < len(r["notes_error"]) else (math.nan, math.nan)
        print(
            f"  {k:>3} {r['lengthscale'][k]:>9.4g} {r['signal_std'][k]:>10.4g} "
            f"{r['noise_std'][k]:>10.4g} {r['spanned_lengthscales'][k]:>7.1f} "
            f"{r['lml'][k]:>12.2f} {e[0]:>9.1e} {e[1]:>9.1e}"
        )
    print("      (err: the notes' estimate, posterior vs a second basis, [signal_std])")
    print(
        f"  peak RSS      {r['peak_rss_fit_mb']:.0f} MB (VmHWM of the subprocess during the "
        f"fit; {r['rss_before_fit_mb']:.0f} MB before it: interpreter, imports, data)"
    )
    print(
        f"  table         {r['table_nodes']} nodes; interpolation error "
        f"{r['table_error_mean']:.1e} (mean), {r['table_error_std']:.1e} (std) [target units]: "
        f"{r['table_error_rel']:.1e} min sigma_f"
    )
    return {"spec": spec, "result": r}


# --------------------------------------------------------------------------------------------
# 3. Fit time vs m and vs spanned length-scales
# --------------------------------------------------------------------------------------------


def bench_growth(cfg: dict, fit: dict, head: dict) -> dict:
    m_s = cfg["scales_m"]
    rows = []
    for k in cfg["scales_list"]:
        same = [r["gpdmp"] for r in fit["rows"] if r["m"] == m_s and k == N_SCALES]
        res = same[0] if same else run_worker(
            "fit", {"m": m_s, "n_scales": k, "repeats": 1}, cfg["timeout"]
        )  # fmt: skip
        rows.append({"m": m_s, "n_scales": k, "gpdmp": res})
    print("\n[3] fit time growth (train_agent defaults, one output dim)")
    print(f"  vs m ({N_SCALES} length-scales; rows of [1]):")
    print(f"  {'m':>6} {'method':>7} {'M':>5} {'fit [s]':>8} {'us/sample':>10} {'x time':>7} "
          f"{'x m':>5}   (x: vs the previous row)")  # fmt: skip
    prev = None
    for r in fit["rows"]:
        o = r["gpdmp"]
        if o.get("status") != "ok":
            print(f"  {r['m']:>6} {o.get('status')}")
            continue
        grow = "-" if prev is None else f"{o['time_s'] / prev[1]:.2f}"
        gm = "-" if prev is None else f"{r['m'] / prev[0]:.0f}"
        M = m_label(o)
        print(f"  {r['m']:>6} {o['method']:>7} {M:>5} {o['time_s']:>8.2f} "
              f"{1e6 * o['time_s'] / r['m']:>10.1f} {grow:>7} {gm:>5}")  # fmt: skip
        prev = (r["m"], o["time_s"])
    print(f"  vs spanned length-scales (m = {m_s}):")
    print(f"  {'generating':>10} {'method':>7} {'M':>5} {'fit [s]':>8} {'l fit':>8} "
          f"{'span/l':>7} {'err mean':>9} {'err std':>9}")  # fmt: skip
    for r in rows:
        o = r["gpdmp"]
        if o.get("status") != "ok":
            print(f"  {r['n_scales']:>10} {o.get('status')}")
            continue
        M = m_label(o)
        src, em, es = error_summary(o)
        print(
            f"  {r['n_scales']:>10} {o['method']:>7} {M:>5} {o['time_s']:>8.2f} "
            f"{o['lengthscale'][0]:>8.4f} {o['spanned_lengthscales'][0]:>7.1f} "
            f"{'n/a' if em is None else format(em, '.1e'):>9} "
            f"{'n/a' if es is None else format(es, '.1e'):>9}  ({src})"
        )
    # vs demonstrations: K recordings of the headline's movement (60 s, 1 kHz, 3-D), differing
    # in their noise; K >= 2 adds the spread noise (heteroscedastic fit)
    base = {k: v for k, v in head["spec"].items() if k not in ("table_path", "repeats")}
    demo_rows = []
    for K in cfg["demos_list"]:
        if K == 1 and head["result"].get("status") == "ok":
            res = head["result"]
        else:
            res = run_worker("fit", {**base, "n_demos": K, "repeats": 1}, cfg["timeout"])
        demo_rows.append({"n_demos": K, "m": K * base["m"], "gpdmp": res})
    print(f"  vs demonstrations (each {base['m']} samples, 3-D, as in [2]):")
    print(f"  {'demos':>5} {'m':>7} {'method':>7} {'M':>15} {'fit [s]':>8} {'peak RSS [MB]':>14} "
          f"{'table nodes':>11}  noise")  # fmt: skip
    for r in demo_rows:
        o = r["gpdmp"]
        if o.get("status") != "ok":
            print(f"  {r['n_demos']:>5} {r['m']:>7} {o.get('status')}")
            continue
        hetero = any("phase-dependent noise" in n for n in o["notes"])
        print(f"  {r['n_demos']:>5} {r['m']:>7} {o['method']:>7} {o['M']!s:>15} "
              f"{o['time_s']:>8.2f} {o['peak_rss_fit_mb']:>14.0f} {o['table_nodes']:>11}  "
              f"{'+ spread (heteroscedastic)' if hetero else 'homoscedastic'}")  # fmt: skip
    return {"m": m_s, "lengthscale_rows": rows, "demo_rows": demo_rows}


# --------------------------------------------------------------------------------------------
# 4. Exact-size fits: optimum quality
# --------------------------------------------------------------------------------------------


def lml_tolerance(b: float, rounding: float = 0.0) -> float:
    """What "equal" means for exact LMLs near b: the optimiser tolerance max(LML_TOL_ABS,
    LML_TOL_REL |b|), or the LMLs' own rounding (``exact_lml_rounding``) if larger."""
    return max(LML_TOL_ABS, LML_TOL_REL * abs(b), rounding)


def lml_equal_or_better(a: float, b: float, rounding: float = 0.0) -> bool:
    """a >= b up to lml_tolerance(b, rounding)."""
    return a >= b - lml_tolerance(b, rounding)


AUTO_ROW = 'gpdmp "auto" (reduced-rank search, exact posterior)'
EXACT_ROW = 'gpdmp "exact"'
SK_ROW = "scikit-learn GaussianProcessRegressor"


def bench_exact_size(cfg: dict, fit: dict) -> dict:
    """Per case: the three fits with their times and exact LMLs per output dim."""
    m = cfg["exact_m"]
    cases = [("synthetic", f"synthetic, m = {m}, 1-D ({N_SCALES} length-scales; as in [1])")]
    if cfg["exact_curve"]:
        cases.append(("curve", "the 2-D curve of [6], m = 1000 per dim, its gains"))
    out = {}
    print(
        f"\n[4] exact-size fits, {cfg['restarts']} restarts, the same bounds and start; time = all "
        "dims (train_agent: the whole call; sklearn: the sum of its per-dim fits); LML = exact "
        "log marginal likelihood (core.gp) at each optimum, per dim; - best: vs the best of the "
        f"three per dim; equal optimum = within max({LML_TOL_ABS:g}, {LML_TOL_REL:g} |LML|, "
        "rounding) nats, rounding = |exact LML - the same by core.gp.posterior| (the larger "
        "of the two compared)"
    )
    for data, title in cases:
        base = {"data": data, "m": m, "n_scales": N_SCALES, "exact_lml": True}
        row = next((r for r in fit["rows"] if r["m"] == m), None) if data == "synthetic" else None
        if row is not None:
            auto, sk = row["gpdmp"], row["sklearn"]
        else:
            auto = run_worker("fit", {**base, "repeats": cfg["fit_repeats"]}, cfg["timeout"])
            sk = run_worker(
                "sklearn_fit",
                {**base, "restarts": cfg["restarts"], "repeats": cfg["sk_repeats"]},
                cfg["timeout"],
            )
        exact = run_worker(
            "fit", {**base, "repeats": cfg["exact_repeats"], "method": "exact"}, cfg["timeout"]
        )
        keep = ("status", "time_s", "times_s", "lengthscale", "signal_std", "noise_std",
                "lml_exact", "lml_rounding", "method")  # fmt: skip
        rows = {name: {k: r[k] for k in keep if k in r}
                for name, r in ((AUTO_ROW, auto), (EXACT_ROW, exact), (SK_ROW, sk))}  # fmt: skip
        ok = [r for r in rows.values() if r.get("status") == "ok" and r.get("lml_exact")]
        n_dims = len(ok[0]["lml_exact"]) if ok else 0
        best = [max(r["lml_exact"][d] for r in ok) for d in range(n_dims)]
        print(f"  {title}")
        print(f"  {'fit':<62} {'time [s]':>9} {'dim':>3} {'l':>9} {'sigma_f':>10} "
              f"{'sigma_n':>10} {'exact LML':>13} {'- best':>10} {'rounding':>9}")  # fmt: skip
        for name, r in rows.items():
            if r.get("status") != "ok":
                print(f"  {name:<62} {r.get('status')}")
                continue
            for d in range(n_dims):
                head = f"{name:<62} {r['time_s']:>9.3f}" if d == 0 else " " * 72
                print(
                    f"  {head} {d:>3} {r['lengthscale'][d]:>9.5g} {r['signal_std'][d]:>10.5g} "
                    f"{r['noise_std'][d]:>10.5g} {r['lml_exact'][d]:>13.4f} "
                    f"{r['lml_exact'][d] - best[d]:>10.2e} {r['lml_rounding'][d]:>9.1e}"
                )
        out[data] = {"title": title, "rows": rows, "best": best}
    return {"m": m, "cases": out}


# --------------------------------------------------------------------------------------------
# 5. Replay cost
# --------------------------------------------------------------------------------------------


def bench_replay(cfg: dict, tmp: Path, compile_s: float, headline_m: int) -> dict:
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import RBF, ConstantKernel

    from gpdmp_cli.core.dmp import DmpParams, training_set
    from gpdmp_cli.core.gp import Hyper
    from gpdmp_cli.core.rollout import AgentDynamics, pack_team, rollout_packed

    rng = np.random.default_rng(0)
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
    sk = {r["m"]: r["sklearn_us"] for r in sk_rows}

    rows = []
    for m in cfg["replay_ms"]:
        # A real 3-D model where there is one (the headline's), else a 1-D model tiled to 3-D:
        # the per-step cost depends on the table's size, not on its values.
        cands = [(tmp / "table_headline.pkl", "3-D headline model")] if m == headline_m else []
        cands.append((tmp / f"table_{m}.pkl", "1-D model of [1] tiled to 3 dims"))
        found = [(p, src) for p, src in cands if p.exists()]
        if not found:
            rows.append({"m": m, "status": "not available: no trained model at this m"})
            continue
        path, source = found[0]
        with open(path, "rb") as fh:
            table = tile_table(pickle.load(fh), 3)
        for N, model in ((N, model) for N in cfg["teams"] for model in MODELS):
            agents = [AgentDynamics(DmpParams(), table) for _ in range(N)]
            coop = ring(N, 1.0, model)
            goal = rng.standard_normal((N, 3))
            packed = pack_team(agents, coop, goal)
            x0 = rng.standard_normal((N, 3))
            steps = round(cfg["replay_s"] / 1e-3)
            z0, lns0 = np.zeros((N, 3)), np.zeros(N)

            def run(packed=packed, x0=x0, z0=z0, lns0=lns0) -> None:
                rollout_packed(packed, x0, z0, lns0, cfg["replay_s"], 1e-3)

            run()
            per = 1e6 * median_time(run, cfg["replay_repeats"]) / (steps * N)
            rows.append({"m": m, "N": N, "model": model, "status": "ok", "gpdmp_us": per,
                         "table_nodes": table.n_nodes, "source": source})  # fmt: skip

    print(
        f"\n[5] replay: per agent-step cost (3 dims, dynamic cooperation, ring links for N >= 3,"
        f" RK4 at 1 kHz, {cfg['replay_s']:g} s, median of {cfg['replay_repeats']}) vs one "
        "scikit-learn predict(return_std=True)"
    )
    print(f"  numba compile/cache load of the replay kernel: {compile_s:.2f} s (excluded)")
    print(
        f"  {'m':>6} {'N':>3} {'model':>6} {'gpdmp [us]':>11} {'table nodes':>12} "
        f"{'target <=1us':>13}  table"
    )
    for r in rows:
        if r["status"] != "ok":
            print(f"  {r['m']:>6}   - {r['status']}")
            continue
        print(
            f"  {r['m']:>6} {r['N']:>3} {r['model']:>6} {r['gpdmp_us']:>11.3f} "
            f"{r['table_nodes']:>12} {'met' if r['gpdmp_us'] <= 1.0 else 'NOT met':>13}  "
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
    return {"gpdmp": rows, "sklearn": sk_rows, "compile_s": compile_s, "sklearn_at": sk}


# --------------------------------------------------------------------------------------------
# 6. Single-agent 2-D demo vs movement_primitives
# --------------------------------------------------------------------------------------------


OPT_ROW = "gpdmp optimised (l, sigma_f, sigma_n)"
MP_ROW = "movement_primitives DMP (10 weights/dim)"


def curve_demo(T: int = 1000, dt: float = 1e-3):
    """A unit-scale 2-D curve: minimum-jerk (0, 0) -> (1, 0.5) plus a Gaussian bump in y."""
    from gpdmp_cli.core.demo import Demonstration

    t = dt * np.arange(T)
    D = t[-1]
    s = t / D
    mj = 10 * s**3 - 15 * s**4 + 6 * s**5
    mjd = (30 * s**2 - 60 * s**3 + 30 * s**4) / D
    mjdd = (60 * s - 180 * s**2 + 120 * s**3) / D**2
    c, w, a = 0.5, 0.12, 0.3
    g = a * np.exp(-((s - c) ** 2) / (2 * w**2))
    gd = g * (-(s - c) / w**2) / D
    gdd = g * (((s - c) / w**2) ** 2 - 1 / w**2) / D**2
    end = np.array([1.0, 0.5])
    x = np.stack([end[0] * mj, end[1] * mj + g], axis=1)
    xd = np.stack([end[0] * mjd, end[1] * mjd + gd], axis=1)
    xdd = np.stack([end[0] * mjdd, end[1] * mjdd + gdd], axis=1)
    return Demonstration(t=t, x=x, xd=xd, xdd=xdd, mask=np.ones(T, dtype=bool), source="curve")


def rmse_to_demo(t: np.ndarray, x: np.ndarray, demo) -> float:
    """RMS Euclidean distance, x (T', n) at t (T',) linearly interpolated to the demo times."""
    xr = np.stack([np.interp(demo.t, t, x[:, k]) for k in range(x.shape[1])], axis=1)
    return float(np.sqrt(np.mean(np.sum((xr - demo.x) ** 2, axis=1))))


def bench_peer(cfg: dict) -> dict:
    from gpdmp_cli.core.cooperation import Cooperation
    from gpdmp_cli.core.rollout import AgentDynamics, rollout
    from gpdmp_cli.core.train import train_agent

    demo = curve_demo()
    D, dt = demo.duration, 1e-3
    # movement_primitives' gains, so both integrate the same transformation system over the same
    # duration at the same dt.
    p = peer_params(D)
    coop = Cooperation(n_agents=1, links=np.zeros((0, 2), dtype=np.int64),
                       distance=np.zeros(0), weight=np.zeros(0), scheme="none")  # fmt: skip
    reps = cfg["peer_repeats"]
    train_agent("warm", [demo], p)  # numba cache load of the reduced-rank search, excluded

    def gp_run(optimize: frozenset[str], hyper=None, reps=reps) -> tuple[float, float, float, Any]:
        box: dict[str, Any] = {}

        def train() -> None:
            box["m"] = train_agent("a", [demo], p, hyper=hyper, optimize=optimize)

        t_train = median_time(train, reps)
        model = box["m"]

        def rep() -> None:
            box["r"] = rollout([AgentDynamics(p, model.table)], coop, model.start[None],
                               (p.tau * model.v0)[None], model.goal[None], D, dt)  # fmt: skip

        t_rep = median_time(rep, reps)
        ro = box["r"]
        return t_train, t_rep, rmse_to_demo(ro.t, ro.x[:, 0], demo), model

    def row(t_tr: float, t_rep: float, err: float, mdl: Any) -> dict:
        return {"train_s": t_tr, "replay_s": t_rep, "total_s": t_tr + t_rep, "rmse": err,
                "method": mdl.gp_method, "lengthscale": mdl.lengthscale.tolist(),
                "noise_std": mdl.noise_std.tolist()}  # fmt: skip

    rows: dict[str, Any] = {}
    rows["gpdmp fixed (data-derived)"] = row(*gp_run(frozenset()))
    res = gp_run(frozenset(("lengthscale", "signal_std", "noise_std")),
                 reps=cfg["peer_opt_repeats"])  # fmt: skip
    rows[OPT_ROW] = row(*res)
    mdl = res[3]
    fixed_opt = {k: tuple(getattr(mdl, k).tolist()) for k in ("lengthscale", "signal_std",
                                                              "noise_std")}  # fmt: skip
    rows["gpdmp fixed (= optimised values)"] = row(*gp_run(frozenset(), hyper=fixed_opt))
    mp_status = "ok"
    try:
        from movement_primitives.dmp import DMP

        box: dict[str, Any] = {}
        T, Y = demo.t, demo.x

        def mp_imitate() -> None:
            dmp = DMP(n_dims=2, execution_time=D, dt=dt)
            dmp.imitate(T, Y)
            dmp.configure(start_y=Y[0], goal_y=Y[-1])
            box["dmp"] = dmp

        def mp_open() -> None:
            box["out"] = box["dmp"].open_loop()

        mp_imitate()
        mp_open()  # first call: imports / Cython setup outside the timing
        t_im = median_time(mp_imitate, reps)
        t_ol = median_time(mp_open, reps)
        Tm, Ym = box["out"]
        rows[MP_ROW] = {"train_s": t_im, "replay_s": t_ol, "total_s": t_im + t_ol,
                        "rmse": rmse_to_demo(Tm, Ym, demo)}  # fmt: skip
    except Exception as e:  # a missing or broken peer is reported, not fatal
        mp_status = f"not available: {type(e).__name__}: {e}"

    print(
        f"\n[6] single agent, 1 000-sample 2-D curve (min-jerk + bump, unit scale), "
        f"{D:.3f} s at dt = {dt * 1e3:g} ms; gpdmp gains alpha = 25, beta = 6.25, "
        f"gamma = ln 100, tau = {D:.3f} s (= movement_primitives' defaults); numba compile "
        f"excluded; medians of {reps} ({cfg['peer_opt_repeats']} for the optimised fit)"
    )
    print(f"  {'method':<42} {'posterior':>9} {'train [ms]':>11} {'replay [ms]':>12} "
          f"{'total [ms]':>11} {'RMSE':>10}")  # fmt: skip
    for name, r in rows.items():
        print(
            f"  {name:<42} {r.get('method', '-'):>9} {1e3 * r['train_s']:>11.2f} "
            f"{1e3 * r['replay_s']:>12.2f} {1e3 * r['total_s']:>11.2f} {r['rmse']:>10.2e}"
        )
    if mp_status != "ok":
        print(f"  movement_primitives: {mp_status}")
    return {"rows": rows, "movement_primitives": mp_status, "gains": {
        "alpha": p.alpha, "beta": p.beta, "gamma": p.gamma, "tau": p.tau}}  # fmt: skip


# --------------------------------------------------------------------------------------------
# 7. Memory
# --------------------------------------------------------------------------------------------


def bench_memory(cfg: dict, tmp: Path, fit: dict, head: dict) -> dict:
    m = cfg["mem_m"]
    row = next((r for r in fit["rows"] if r["m"] == m), None)
    trains = []
    if row is not None:
        trains.append(("1-D (row of [1])", row["gpdmp"]))
    if head["spec"]["m"] == m:
        trains.append((f"{head['spec']['n_dims']}-D (headline [2])", head["result"]))
    path = tmp / "table_headline.pkl"
    if not path.exists() or head["spec"]["m"] != m:
        path = tmp / f"table_{m}.pkl"
    if path.exists():
        spec = {"table_path": str(path), "N": 3, "seconds": cfg["mem_replay_s"]}
        rep = run_worker("replay_mem", spec, cfg["timeout"])
    else:
        rep = {"status": f"not available: no trained model at m = {m}"}
    print(
        f"\n[7] peak memory at m = {m} (each in its own subprocess; peak RSS = VmHWM; "
        "tracemalloc = Python/numpy allocations during the replay only)"
    )
    for label, t in trains:
        if t.get("status") == "ok":
            print(
                f"  train {label:<22} ({t['method']}): peak RSS {t['peak_rss_fit_mb']:.0f} MB; "
                f"before the fit {t['rss_before_fit_mb']:.0f} MB (interpreter, imports, data): "
                f"+{t['peak_rss_fit_mb'] - t['rss_before_fit_mb']:.0f} MB for the fit"
            )
        else:
            print(f"  train {label}: {t.get('status')}")
    if not trains:
        print(f"  train: not measured (m = {m} neither in [1] nor the headline)")
    if rep.get("status") == "ok":
        during = rep["peak_rss_replay_mb"]
        print(
            f"  replay (3 agents, {rep['table_dims']}-D table of {rep['table_nodes']} nodes, "
            f"{rep['table_mb']:.1f} MB, {cfg['mem_replay_s']:g} s at 1 kHz): peak RSS during the "
            f"replay {'n/a' if during is None else format(during, '.0f')} MB (before it: peak "
            f"{rep['peak_rss_before_replay_mb']:.0f} MB, current {rep['rss_now_before_mb']:.0f}"
            f" MB; after {rep['rss_now_after_mb']:.0f} MB); tracemalloc peak "
            f"{rep['tracemalloc_peak_mb']:.1f} MB (the result arrays: {rep['result_mb']:.1f} MB)"
        )
    else:
        print(f"  replay: {rep.get('status')}")
    return {"m": m, "train": {lab: {k: v for k, v in t.items() if k != "notes"}
                              for lab, t in trains}, "replay": rep}  # fmt: skip


# --------------------------------------------------------------------------------------------
# 8. Ten-agent ring
# --------------------------------------------------------------------------------------------


def bench_team(cfg: dict, tmp: Path) -> dict:
    from gpdmp_cli.core.dmp import DmpParams
    from gpdmp_cli.core.replay import formation_error
    from gpdmp_cli.core.rollout import AgentDynamics, rollout

    path = tmp / "table_1000.pkl"
    if not path.exists():
        print("\n[8] 10-agent ring: not available (no m = 1000 model)")
        return {"status": "not available"}
    with open(path, "rb") as fh:
        table = tile_table(pickle.load(fh), 3)
    N, seconds = 10, cfg["team_s"]
    ang = 2 * np.pi * np.arange(N) / N
    circle = np.stack([np.cos(ang), np.sin(ang), np.zeros(N)], axis=1)
    rng = np.random.default_rng(5)
    x0 = circle + 0.1 * rng.standard_normal((N, 3))
    goal = circle + np.array([2.0, 1.0, 0.5])
    d = np.linalg.norm(goal - np.roll(goal, -1, axis=0), axis=1)  # ring distances of the goals
    coop = ring(N, d)
    agents = [AgentDynamics(DmpParams(), table) for _ in range(N)]
    box: dict[str, Any] = {}

    def run() -> None:
        box["r"] = rollout(agents, coop, x0, np.zeros((N, 3)), goal, seconds, 1e-3)

    wall = median_time(run, cfg["team_repeats"])
    ro = box["r"]
    fe = formation_error(ro.x, coop)
    fe0 = formation_error(x0[None], coop)
    goal_err = np.linalg.norm(ro.x[-1] - goal, axis=1)
    start_err = np.linalg.norm(x0 - goal, axis=1)
    out = {
        "status": "ok",
        "N": N,
        "seconds": seconds,
        "steps": ro.t.shape[0] - 1,
        "wall_s": wall,
        "per_agent_step_us": 1e6 * wall / ((ro.t.shape[0] - 1) * N),
        "formation_error_initial_max": float(fe0.max()),
        "formation_error_max": float(fe.max()),
        "formation_error_rms": float(np.sqrt(np.mean(fe**2))),
        "formation_error_final_max": float(fe[-1].max()),
        "goal_error_initial_max": float(start_err.max()),
        "goal_error_final_max": float(goal_err.max()),
        "goal_error_final_mean": float(goal_err.mean()),
        "kappa_sum_mean": float(ro.kappa.sum(axis=1).mean()),
    }
    print(
        f"\n[8] 10-agent ring, 3-D, dynamic cooperation, 1 kHz RK4, {seconds:g} s, no IK "
        "(Table I gains, the m = 1000 forcing term on every agent and dim; start on a noisy "
        "unit circle, goals on the circle moved by (2, 1, 0.5), d_ij = goal ring distances)"
    )
    print(f"  wall time          {wall:.3f} s (median of {cfg['team_repeats']}; "
          f"{out['per_agent_step_us']:.3f} us per agent-step)  target < 10 s: "
          f"{'met' if wall < 10 else 'NOT met'}")  # fmt: skip
    print(f"  formation error    initial max {out['formation_error_initial_max']:.3g}, max "
          f"{out['formation_error_max']:.3g}, RMS {out['formation_error_rms']:.3g}, final max "
          f"{out['formation_error_final_max']:.3g}")  # fmt: skip
    print(f"  goal error         initial max {out['goal_error_initial_max']:.3g}, final max "
          f"{out['goal_error_final_max']:.3g}, "
          f"final mean {out['goal_error_final_mean']:.3g} (Table I gains converge slowly: "
          "the 100 s replay ends before the goal)")  # fmt: skip
    return out


# --------------------------------------------------------------------------------------------
# Targets
# --------------------------------------------------------------------------------------------


def targets(res: dict) -> list[dict]:
    out = []

    def add(name: str, ok: bool | None, value: str) -> None:
        out.append({"target": name, "met": ok, "value": value})

    # headline
    h = res["headline"]["result"]
    name = "60 s / 1 kHz / 3-D fit (m = 60 000 per dim, defaults) <= 10 s"
    if h.get("status") == "ok":
        add(name, h["time_s"] <= 10.0,
            f"{h['time_s']:.2f} s ({h['method']}, M = {h['M']}, peak RSS "
            f"{h['peak_rss_fit_mb']:.0f} MB)")  # fmt: skip
    else:
        add(name, False, h.get("status", "not measured"))
    # approximation error
    for r in res["fit"]["rows"]:
        src, em, es = error_summary(r["gpdmp"])
        if r["m"] <= DIRECT_ERROR_MAX_M:
            name = (f"m = {r['m']}: reduced-rank mean and std within {ERROR_TARGET:g} sigma_f "
                    "of the exact GP (direct)")  # fmt: skip
            if src in ("direct", "refit") and em is not None and es is not None:
                add(name, em <= ERROR_TARGET and es <= ERROR_TARGET,
                    f"mean {em:.1e}, std {es:.1e} sigma_f")  # fmt: skip
            else:
                e = r["gpdmp"].get("error", {})
                add(name, False, (e or {}).get("status") or r["gpdmp"].get("status", "n/a"))
        elif src == "estimate" and em is not None and es is not None:
            add(f"m = {r['m']}: error estimate (notes) within {ERROR_TARGET:g} sigma_f",
                em <= ERROR_TARGET and es <= ERROR_TARGET,
                f"mean {em:.1e}, std {es:.1e} sigma_f")  # fmt: skip
    if h.get("status") == "ok" and h["notes_error"]:
        em = max(a for a, _ in h["notes_error"])
        es = max(b for _, b in h["notes_error"])
        add(
            f"headline: error estimate (notes) within {ERROR_TARGET:g} sigma_f, every dim",
            em <= ERROR_TARGET and es <= ERROR_TARGET,
            f"mean {em:.1e}, std {es:.1e} sigma_f",
        )
    # exact-size fits
    for data, case in res["exact_size"]["cases"].items():
        sk = case["rows"][SK_ROW]
        for name in (AUTO_ROW,):  # the default; the "exact" row is in the table of [4]
            r = case["rows"][name]
            label = (f"exact-size ({data}, m = {res['exact_size']['m']}): {name.split(' (')[0]} "
                     "as fast as sklearn at an equal or better exact optimum")  # fmt: skip
            if r.get("status") == "ok" and sk.get("status") == "ok" and sk.get("lml_exact"):
                gaps = [a - b for a, b in zip(r["lml_exact"], sk["lml_exact"], strict=True)]
                rnd = [max(a, b) for a, b in
                       zip(r["lml_rounding"], sk["lml_rounding"], strict=True)]  # fmt: skip
                better = all(lml_equal_or_better(a, b, e) for a, b, e in
                             zip(r["lml_exact"], sk["lml_exact"], rnd, strict=True))  # fmt: skip
                add(label, r["time_s"] <= sk["time_s"] and better,
                    f"{r['time_s']:.2f} s vs {sk['time_s']:.2f} s "
                    f"({sk['time_s'] / r['time_s']:.1f}x); exact LML - sklearn's per dim: "
                    + ", ".join(f"{g:+.2e} (tolerance {lml_tolerance(b, e):.1e})" for g, b, e
                                in zip(gaps, sk["lml_exact"], rnd, strict=True)))  # fmt: skip
            else:
                bad = r if r.get("status") != "ok" else sk
                add(label, False, bad.get("status", "no exact LML"))
    # replay
    rep = [r for r in res["replay"]["gpdmp"] if r["status"] == "ok"]
    if rep:
        worst = max(r["gpdmp_us"] for r in rep)
        ms = sorted({r["m"] for r in rep})
        add("replay <= 1 us per agent-step at any m and N", worst <= 1.0,
            f"worst {worst:.3f} us over m = {ms}")  # fmt: skip
    missing = [r["m"] for r in res["replay"]["gpdmp"] if r["status"] != "ok"]
    if missing:
        add("replay measured at every m", False, f"no model at m = {missing}")
    sk5 = res["replay"]["sklearn_at"].get(5000)
    if rep and sk5:
        worst = max(r["gpdmp_us"] for r in rep)
        add(">= 1000x faster than sklearn predict at m = 5000", sk5 / worst >= 1000,
            f"{sk5 / worst:.0f}x (sklearn {sk5:.0f} us vs worst gpdmp {worst:.3f} us)")  # fmt: skip
    # peer
    peer = res["peer"]["rows"]
    mp = peer.get(MP_ROW)
    fx = peer["gpdmp fixed (data-derived)"]
    op = peer[OPT_ROW]
    if mp:
        add("gpdmp (fixed) within 3x movement_primitives' time", fx["total_s"] <= 3 * mp["total_s"],
            f"{1e3 * fx['total_s']:.1f} ms vs {1e3 * mp['total_s']:.1f} ms "
            f"({fx['total_s'] / mp['total_s']:.2f}x)")  # fmt: skip
        add("gpdmp (fixed) lower RMSE than movement_primitives", fx["rmse"] < mp["rmse"],
            f"{fx['rmse']:.2e} vs {mp['rmse']:.2e}")  # fmt: skip
    else:
        add("movement_primitives comparison", None, res["peer"]["movement_primitives"])
    add("gpdmp optimised train + replay < 1 s", op["total_s"] < 1.0, f"{op['total_s']:.3f} s")
    # team
    t = res["team"]
    if t.get("status") == "ok":
        add("10-agent ring 100 s replay < 10 s", t["wall_s"] < 10.0, f"{t['wall_s']:.2f} s")
    else:
        add("10-agent ring 100 s replay < 10 s", False, t.get("status", "not measured"))
    return out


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
    "replay_repeats": 5,
    "peer_repeats": 5,  # [6]
    "peer_opt_repeats": 3,
    "mem_m": 60000,  # [7]
    "mem_replay_s": 100.0,
    "team_s": 100.0,  # [8]
    "team_repeats": 3,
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
    "mem_replay_s": 10.0,
    "team_repeats": 1,
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repeats and sizes (~1 min)")
    ap.add_argument("--json", default="bench_suite.json", help="output JSON path")
    ap.add_argument("--worker", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        spec = json.loads(args.worker)
        print(json.dumps(WORKERS[spec.pop("kind")](spec)))
        return
    cfg = QUICK if args.quick else FULL
    print(
        f"gpdmp benchmark suite ({'quick' if args.quick else 'full'}); BLAS threads: "
        f"OPENBLAS_NUM_THREADS={os.environ['OPENBLAS_NUM_THREADS']} "
        f"OMP_NUM_THREADS={os.environ['OMP_NUM_THREADS']} (set before numpy is imported); "
        f"{platform.python_version()}, numpy {np.__version__}, {os.cpu_count()} CPUs; "
        f"per-measurement timeout {cfg['timeout']:g} s; code {code_version()}"
    )
    from gpdmp_cli.core.rollout import warm_up

    t_start = time.perf_counter()
    load0 = os.getloadavg()
    print(f"load average at start (1, 5, 15 min): {', '.join(f'{v:.2f}' for v in load0)}"
          " -- other processes on the machine distort the timings")  # fmt: skip
    compile_s = warm_up()
    res: dict[str, Any] = {"quick": args.quick, "config": cfg, "env": {
        "OPENBLAS_NUM_THREADS": os.environ["OPENBLAS_NUM_THREADS"],
        "OMP_NUM_THREADS": os.environ["OMP_NUM_THREADS"], "python": platform.python_version(),
        "numpy": np.__version__, "cpus": os.cpu_count(), "code": code_version()}}  # fmt: skip
    with tempfile.TemporaryDirectory() as tmp_s:
        tmp = Path(tmp_s)
        res["fit"] = bench_fit(cfg, tmp)
        res["headline"] = bench_headline(cfg, tmp)
        res["growth"] = bench_growth(cfg, res["fit"], res["headline"])
        res["exact_size"] = bench_exact_size(cfg, res["fit"])
        res["replay"] = bench_replay(cfg, tmp, compile_s, res["headline"]["spec"]["m"])
        res["peer"] = bench_peer(cfg)
        res["memory"] = bench_memory(cfg, tmp, res["fit"], res["headline"])
        res["team"] = bench_team(cfg, tmp)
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


if __name__ == "__main__":
    main()
