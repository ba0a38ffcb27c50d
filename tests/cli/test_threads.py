"""The CLI runs BLAS on one thread unless the user says otherwise (gpdmp_cli/cli/app.py;
docs/model.md, 'The replay loop', gives the reason: two competing BLAS threads on a 2-core
machine made a Cholesky inverse 26x slower).

tests/conftest.py sets the same variables for the test process, which would hide a CLI that
stopped setting them, so each check runs in a fresh interpreter whose environment has none of
them: it imports the CLI the way the ``gpdmp`` entry point does and reports the environment and,
through threadpoolctl, the thread count of every BLAS library loaded."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")

#: Run as ``python -c PROBE env|pools VARIABLE...``: prints the variables and the BLAS pools.
PROBE = """
import json, os, sys
import gpdmp_cli.cli.app  # what `gpdmp` (gpdmp_cli.cli.app:main) imports first
import numpy, scipy.linalg  # the BLAS the fits use, loaded after the CLI's settings
out = {"env": {v: os.environ.get(v) for v in sys.argv[2:]}, "blas": None}
if sys.argv[1] == "pools":
    from threadpoolctl import threadpool_info
    out["blas"] = [(i["internal_api"], i["num_threads"]) for i in threadpool_info()
                   if i["user_api"] == "blas"]
print(json.dumps(out))
"""


def _probe(what: str = "env", **env: str) -> dict:
    clean = {k: v for k, v in os.environ.items() if k not in VARIABLES}
    proc = subprocess.run([sys.executable, "-c", PROBE, what, *VARIABLES], env={**clean, **env},
                          capture_output=True, text=True, timeout=120)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


def test_the_cli_sets_one_blas_thread_when_the_user_sets_none() -> None:
    assert _probe()["env"] == dict.fromkeys(VARIABLES, "1")


def test_the_users_thread_setting_is_kept() -> None:
    env = _probe(OPENBLAS_NUM_THREADS="2")["env"]
    assert env == {"OPENBLAS_NUM_THREADS": "2", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def test_the_blas_libraries_run_one_thread() -> None:
    """What the libraries themselves report: the variables were set before any BLAS loaded
    (numpy read them at its import). A control with OPENBLAS_NUM_THREADS=2 shows that the probe
    sees a setting (threadpoolctl reports the count the library was started with)."""
    pytest.importorskip("threadpoolctl")
    pools = _probe("pools")["blas"]
    assert pools and all(n == 1 for _, n in pools), pools
    two = _probe("pools", OPENBLAS_NUM_THREADS="2")["blas"]
    openblas = [n for api, n in two if api == "openblas"]
    if not openblas:
        pytest.skip(f"numpy's BLAS is not OpenBLAS here: {two}")
    assert all(n == min(2, os.cpu_count() or 1) for n in openblas), two
