"""What every section measures with: wall time (medians), peak and current memory of this
process (Linux /proc, [MB]), the exact GP log marginal likelihood [nats] and its rounding, the
code version and train_agent's defaults (printed with the tables, stored in the JSON)."""

from __future__ import annotations

import math
import statistics
import subprocess
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

#: The repository this suite belongs to (benchmarks/suite/measure.py -> the repository root).
REPO_ROOT = Path(__file__).resolve().parents[2]


def median_time(fn, repeats: int) -> float:
    """Median wall time [s] of ``repeats`` calls of fn()."""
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
    """Current resident set size of this process [MB]."""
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
    try:

        def git(*a: str) -> str:
            return subprocess.run(
                ["git", *a], cwd=REPO_ROOT, text=True, capture_output=True, timeout=10
            ).stdout.strip()

        head, dirty = git("rev-parse", "--short", "HEAD"), git("status", "--porcelain", "gpdmp_cli")
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return (head or "unknown") + (" + modified gpdmp_cli" if dirty else "")


def train_defaults() -> dict[str, Any]:
    """The defaults of train_agent: the fields of a default TrainSettings."""
    from gpdmp_cli.core.dmp.train_settings import TrainSettings

    return {k: sorted(v) if isinstance(v, frozenset) else v
            for k, v in asdict(TrainSettings()).items()}  # fmt: skip


def exact_lml(X: np.ndarray, y: np.ndarray, l: float, sf: float, sn: float) -> float:
    """The exact GP log marginal likelihood [nats] at these hyperparameters (O(m^3)); X, y (m,)."""
    from gpdmp_cli.core.gp.gp import log_marginal_likelihood

    return float(log_marginal_likelihood(X, y, np.log([l, sf, sn]), np.zeros(3, bool))[0])


def exact_lml_rounding(X: np.ndarray, y: np.ndarray, l: float, sf: float, sn: float) -> float:
    """|exact_lml - the same LML by core.gp.gp.posterior| [nats]: two float64 computations of one
    number, so a lower bound of its rounding error. At sigma_f / sigma_n ~ 1e6 (K_y's condition
    ~ 1e15) it reaches 0.01-0.1 nats: optima closer than that cannot be ranked."""
    from gpdmp_cli.core.gp.gp import Hyper, posterior

    alt = posterior(X, y, Hyper(l, sf, sn)).log_marginal_likelihood
    return abs(exact_lml(X, y, l, sf, sn) - float(alt))
