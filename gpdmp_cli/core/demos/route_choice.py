"""How ``derivative = "auto"`` picks its route: the fitted smoother (``core.demos.smoothing``) or
plain central differences, whichever gives the more reproducible accelerations.

Why a choice: the smoother's white-jerk prior makes x'' continuous. A demonstration that
starts or stops abruptly (an acceleration step, common in kinesthetic teaching and in tablet
handwriting) is then fitted with ringing around the step: measured on 26 held-out handwriting
motions (clean, ~190 Hz), x'' off by up to 1 400 unit/s^2 within the first 20 samples, and the
replay tracked 0.7-55x (median 2.4x) worse than with central differences. On a noisy
recording the smoother is what makes x'' usable (central differences, np.gradient twice,
amplify the noise to sqrt(6) / 4 sigma / dt^2: 12 m/s^2 RMS for 2e-5 m at 1 kHz). x'' is
what trains the forcing term (eq. (3)), so the test is on x'':

1. the recording is split into its even and its odd samples (two recordings of the same
   movement at half the rate, with independent noise);
2. each route computes x'' on each half;
3. the odd half's x'' is interpolated (linearly) to the even samples inside its span, and the
   RMS difference of the two halves is each route's disagreement: noise shows in it, and so
   does a misfit at a step, which each half sees at another phase of its samples;
4. the route that disagrees less is used on the whole recording (ties: the smoother).

Measured (``gpdmp record --report`` prints both numbers): the 26 motions choose central
differences (24 of them track better so, the other two within 0.7-0.9x); minimum-jerk reaches
with 1e-6 or 2e-5 m noise at 10 Hz - 1 kHz choose the smoother (by 1.5-250 000x); noise-free
reaches choose central differences (both agree to ~1e-6 of x'').

Pure numpy; no I/O. Shapes: T samples, n dims.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gpdmp_cli.core.demos.filters import differentiate
from gpdmp_cli.core.demos.smoothing import smooth_derivatives

#: Below this many samples the held-back test is not made (each half needs the smoother's
#: minimum of 8) and "auto" keeps the smoother.
MIN_SAMPLES = 16


@dataclass(frozen=True)
class RouteChoice:
    """route: "smoother" or "central"; disagreement: (smoother, central) RMS difference
    [unit/s^2] of x'' between the even and the odd samples by each route, or None when the
    test was not made (too few samples)."""

    route: str
    disagreement: tuple[float, float] | None

    def describe(self) -> str:
        """One line for ``gpdmp record --report``."""
        if self.disagreement is None:
            return f"fitted smoother (fewer than {MIN_SAMPLES} samples: no split test)"
        s, c = self.disagreement
        name = "fitted smoother" if self.route == "smoother" else "central differences"
        return (
            f"{name}, chosen by auto: x'' of the even and the odd samples disagree by "
            f"{s:.3g} (smoother) and {c:.3g} (central differences) unit/s^2 RMS"
        )


def _halves_disagreement(t: np.ndarray, xdd_even: np.ndarray, xdd_odd: np.ndarray) -> float:
    """RMS [unit/s^2] of x'' of the even samples minus x'' of the odd samples interpolated
    linearly to the even samples' times inside the odd samples' span (step 3)."""
    te, to = t[0::2], t[1::2]
    inside = (te > to[0]) & (te < to[-1])
    odd_at_even = np.stack(
        [np.interp(te[inside], to, xdd_odd[:, d]) for d in range(xdd_odd.shape[1])], axis=1
    )
    return float(np.sqrt(np.mean((xdd_even[inside] - odd_at_even) ** 2)))


def choose_route(t: np.ndarray, x: np.ndarray, source: str = "") -> RouteChoice:
    """The derivative route of ``derivative = "auto"`` for x (T, n) at strictly increasing
    t (T,) [s] (module docstring)."""
    if t.shape[0] < MIN_SAMPLES:
        return RouteChoice("smoother", None)
    with np.errstate(all="ignore"):
        halves = [(t[k::2], x[k::2]) for k in (0, 1)]
        smooth = [smooth_derivatives(th, xh, source).xdd for th, xh in halves]
        central = [differentiate(th, xh)[1] for th, xh in halves]
        d_s = _halves_disagreement(t, *smooth)
        d_c = _halves_disagreement(t, *central)
    if not np.isfinite(d_c) or not d_c < d_s:
        return RouteChoice("smoother", (d_s, d_c))
    return RouteChoice("central", (d_s, d_c))
