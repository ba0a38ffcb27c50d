"""Benchmark suite of gpdmp (issue 6): fit, replay, a DMP peer, memory, a 10-agent team.

    pip install -e ".[test,bench]"   # scikit-learn; movement_primitives, the DMP peer
    python benchmarks/bench_suite.py [--quick] [--json out.json] [--sections startup,peer]

One table per comparison on stdout, every number in the JSON file (default
``bench_suite.json`` in the current folder), and a final "targets" list whose met / not met
and values are computed from the measurements of this run (no number is typed in). The code
is the package ``suite`` beside this script (its docstring maps the modules); this file only
sets the BLAS threads and puts that package on ``sys.path``.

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
   beyond: for m <= 5 000 measured directly against the exact GP (``core.gp.gp.posterior``) at
   the SAME hyperparameters, on a model fitted with method "hilbert" (the timed model itself
   when it is reduced-rank, else a refit) so that the reduced-rank posterior is what is
   measured -- both the posterior (rebuilt on the model's basis) and the predictor table the
   replay uses; for m > 5 000 (the exact GP is refused or too slow) the error estimate of
   train_agent's fit record (the posterior against a second basis).
2. Headline: one train_agent call (defaults) on a 3-D demonstration of 60 s at 1 kHz
   (m = 60 000 per dimension, about 50 length-scales): time, method, M, fitted
   hyperparameters, the fit record's error estimate, peak RSS of the subprocess. Its table
   also serves the m = 60 000 rows of 5 and the replay of 7.
3. Fit time vs m (the rows of 1), vs the number of length-scales spanned at fixed m, and vs
   the number of demonstrations (K recordings of the headline's movement: m = K x 60 000).
4. Exact-size fits (m = 1 000): gpdmp "auto" (reduced-rank search, exact posterior), gpdmp
   "exact" and scikit-learn, each with its time and the EXACT log marginal likelihood at its
   optimum (``core.gp.gp.log_marginal_likelihood``, also at scikit-learn's hyperparameters), per
   output dim. Two cases: the synthetic data of 1 (a GP sample, sigma_f / sigma_n = 100), and
   (full run) the 2-D curve of 6, a smooth, nearly noise-free movement whose optimum sits at
   the noise lower bound (sigma_f / sigma_n ~ 1e6), where the search is hardest.
5. Per agent-step cost of the compiled cooperative replay (N = 2, 3, 10 agents, 3-D, dynamic
   cooperation, ring links for N >= 3, RK4 at 1 kHz) with the tables of trained models (the
   median of each row's repeats, which go round the rows), vs one scikit-learn
   ``predict(return_std=True)`` query (m = 1 000, 5 000).
6. A 1 000-sample 2-D demonstration: gpdmp train (fixed data-derived hyperparameters, and
   optimised) + replay vs movement_primitives' DMP.imitate + open_loop, time and RMSE to the
   demonstration, both at movement_primitives' gains, dt = 1 ms; then rounds of gpdmp fixed
   (default and reduced-rank posterior) and the peer in a rotating order, whose median
   per-round ratio is issue 23's target (the peer's own speed moves by 1.6x here).
7. Peak memory at m = 60 000: train (the fit subprocesses of 1 and 2, VmHWM during the fit)
   and replay (3 agents with the headline's table, 100 s; VmHWM reset just before it).
8. A 10-agent ring, 1 kHz, 100 s replay: wall time, formation error, goal convergence.
9. Start-up (issue 23), whole fresh processes beside a reference of the same sitting:
   ``gpdmp --help``, the CLI's import, the warm Exp 2 replay with and without the .rrd (x
   real time) and the cold first replay (empty numba cache). ``--sections startup,peer``
   runs only those.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_v] = "1"

#: This script's folder, which holds the ``suite`` package: first on sys.path whatever the
#: working directory (and under ``python -P`` / PYTHONSAFEPATH, which leave it out).
_HERE = str(Path(__file__).resolve().parent)
if sys.path[:1] != [_HERE]:
    sys.path.insert(0, _HERE)

from suite.run import main  # after the BLAS settings: it imports numpy

if __name__ == "__main__":
    main(description=__doc__.splitlines()[0])
