"""Issue 12, item 8: "optimiser did not report convergence: ABNORMAL: " with nothing after it.

scipy >= 1.15 reports a failed L-BFGS-B line search as "ABNORMAL: " (the reason is empty);
``core.gp.optimise.describe_report`` says what it means and what to do, and the train notes use it.
"""

from __future__ import annotations

import numpy as np

from gpdmp_cli.core.dmp.fit_notes import _dim_notes
from gpdmp_cli.core.dmp.forcing import DimFit, GpForcing
from gpdmp_cli.core.gp.gp import Hyper
from gpdmp_cli.core.gp.optimise import LINE_SEARCH_FAILED, describe_report, maximise


def test_a_failed_line_search_is_reported_in_full() -> None:
    # the gradient points uphill of -loglik: no step along it decreases the objective, so the
    # line search fails and L-BFGS-B stops "ABNORMAL" (the way a noisy likelihood does)
    def loglik(theta: np.ndarray, free: np.ndarray) -> tuple[float, np.ndarray]:
        x = theta[free]
        return float(-np.sum(x**2)), 2.0 * x

    one = np.array([True])
    search = maximise(loglik, np.ones(1), one, [np.ones(1)], -5 * np.ones(1), 5 * np.ones(1))
    best = search.best
    assert best is not None and not best.converged
    assert best.message.startswith("ABNORMAL")
    text = describe_report(best.message)
    assert text.startswith("ABNORMAL") and text.endswith(LINE_SEARCH_FAILED)
    assert "line search found no step" in text and "[gp] restarts" in text


def test_reports_are_completed_only_where_they_say_nothing() -> None:
    assert describe_report("ABNORMAL: ") == f"ABNORMAL: {LINE_SEARCH_FAILED}"
    assert describe_report("ABNORMAL_TERMINATION_IN_LNSRCH") == (
        f"ABNORMAL_TERMINATION_IN_LNSRCH: {LINE_SEARCH_FAILED}"
    )
    limit = "STOP: TOTAL NO. OF ITERATIONS REACHED LIMIT"
    assert describe_report(limit) == limit
    assert describe_report("") == "(no report)"


def test_the_train_note_is_complete() -> None:
    fit = DimFit(hyper=Hyper(0.5, 1.0, 0.1), log_marginal_likelihood=-3.0, fit_rmse=0.1,
                 converged=False, message="ABNORMAL: ")  # fmt: skip
    notes = _dim_notes(0, fit, GpForcing(input_kind="log_phase", dims=(fit,)))
    (line,) = [n for n in notes if "did not report convergence" in n]
    assert line == f"dim 0: optimiser did not report convergence: ABNORMAL: {LINE_SEARCH_FAILED}"
    assert not line.rstrip().endswith(":")
