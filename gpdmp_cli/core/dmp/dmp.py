"""The DMP of one agent: canonical system (2), log-phase (11), forcing targets (3).

    tau z' = alpha (beta (g - x) - z) + f(s~)        eq. (1), z = tau x'
    tau s' = -gamma s,   s(0) = s0                   eq. (2)
    s~ = ln s = ln s0 - gamma t / tau                eq. (11), open loop
    f(k) = tau^2 x''(k) - alpha (beta (g - x(k)) - tau x'(k))    eq. (3)

Units: t [s]; x in the recording's position unit; alpha, beta, gamma [1]; tau [s]/[s] (a time
scale: tau = 2 replays twice as slowly). The integration itself (with cooperation) is in
``core.team.rollout``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from gpdmp_cli.core.demos.demo import Demonstration
from gpdmp_cli.errors import FitError


@dataclass(frozen=True)
class DmpParams:
    """Gains of eqs. (1)-(2) for one agent (Table I defaults)."""

    alpha: float = 0.1
    beta: float = 0.025
    gamma: float = 0.05
    tau: float = 1.0
    s0: float = 1.0

    def __post_init__(self) -> None:
        for name in ("alpha", "beta", "gamma", "tau", "s0"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise FitError(f"DMP parameter {name} must be finite and > 0, got {v}")


#: Data-derived gains (``gains_for_duration``): alpha = ALPHA_TIMES_DURATION tau / D, the
#: spring-damper gain of the DMP literature (alpha_z = 25 with tau = D, Ijspeert et al.,
#: Neural Computation 2013), critically damped (beta = alpha / 4) ...
ALPHA_TIMES_DURATION = 25.0
#: ... and gamma = LOG_PHASE_SPAN tau / D: the log-phase falls by 5 over the demonstration, as
#: Table I's gamma = 0.05 does over the paper's 100 s (a GP input range that does not depend on
#: the duration).
LOG_PHASE_SPAN = 5.0


def gains_for_duration(
    duration: float,
    *,
    alpha: float | None = None,
    beta: float | None = None,
    gamma: float | None = None,
    tau: float = 1.0,
    s0: float = 1.0,
) -> DmpParams:
    """DMP gains for a demonstration of ``duration`` D [s]: each one given is kept, the others
    derived: alpha = 25 tau / D, beta = alpha / 4, gamma = 5 tau / D.

    Why: errors of the learned forcing term (and an arm that ends a little off its goal or
    still moving) decay with the spring-damper alone, at the rate omega = alpha / (2 tau) of
    its critically damped mode. Table I's alpha = 0.1 (tau = 1 s) is 0.05 1/s: an error
    needs ~100 s to settle, right for the paper's 100 s Sims and far too slow for a 3 s
    human demonstration (measured on 26 held-out handwriting motions, 2-5 s each: a replay
    at 1.5 x the duration ends up to 2x the movement's range off its goal with Table I,
    4.4e-3 of it with these gains, 3e-6 for the motions that end at rest). With alpha = 25
    tau / D an error falls to e^-6.25 (1 + 6.25) ~ 1.4 % of itself within D / 2.
    """
    if not (math.isfinite(duration) and duration > 0):
        raise FitError(
            f"the demonstration's duration must be > 0 s to derive DMP gains, got {duration}"
        )
    a = ALPHA_TIMES_DURATION * tau / duration if alpha is None else alpha
    b = a / 4.0 if beta is None else beta
    g = LOG_PHASE_SPAN * tau / duration if gamma is None else gamma
    return DmpParams(alpha=a, beta=b, gamma=g, tau=tau, s0=s0)


def phase(t: np.ndarray, p: DmpParams) -> np.ndarray:
    """Open-loop phase s(t) = s0 exp(-gamma t / tau), eq. (2). t (T,) [s] -> (T,)."""
    return p.s0 * np.exp(-p.gamma * np.asarray(t, dtype=float) / p.tau)


def log_phase(t: np.ndarray, p: DmpParams) -> np.ndarray:
    """Open-loop log-phase s~(t) = ln s0 - gamma t / tau, eq. (11). t (T,) [s] -> (T,)."""
    return np.log(p.s0) - p.gamma * np.asarray(t, dtype=float) / p.tau


def forcing_targets(
    x: np.ndarray, xd: np.ndarray, xdd: np.ndarray, goal: np.ndarray, p: DmpParams
) -> np.ndarray:
    """Forcing-term targets eq. (3). x, xd, xdd: (T, n); goal: (n,) -> (T, n)."""
    return p.tau**2 * xdd - p.alpha * (p.beta * (goal[None, :] - x) - p.tau * xd)


#: The virtual rest after a demonstration's end lasts at least this fraction of its duration
#: (the data-derived length-scale starts at a tenth of the input range), and at least
#: REST_LENGTHSCALES fitted length-scales (``core.dmp.train`` extends it after the fit if needed):
#: beyond it the GP reverts to its prior mean 0 without a swing.
REST_FRACTION = 0.25
REST_LENGTHSCALES = 4.0
#: The virtual rest's samples are no closer in time than this fraction of the duration (a fit
#: spans at most ~200 length-scales of its data, so >= 40 distinct rest inputs per
#: length-scale); recordings at up to ~8 000 samples per duration keep their own spacing.
REST_GRID_FRACTION = 1.0 / 8000.0


def rest_samples(d: Demonstration, p: DmpParams, span: float | None = None) -> np.ndarray:
    """Log-phases (K,) of the virtual rest of demonstration ``d``: after its last sample, at its
    median sample spacing (snapped to the REST_GRID_FRACTION grid, in groups of equal times),
    for ``span`` [s] (None: REST_FRACTION of its duration). A
    demonstration that ends at rest at its goal has x = g and x' = x'' = 0 there, so the
    forcing target (3) is exactly 0."""
    dt = float(np.median(np.diff(d.t)))
    span = REST_FRACTION * d.duration if span is None else max(span, REST_FRACTION * d.duration)
    K = max(1, math.ceil(span / dt - 1e-9))  # 1e-9: a whole ratio in floats stays whole
    # k consecutive samples share one time on a grid of REST_GRID_FRACTION of the duration:
    # the same count (the same weight of the rest), k times fewer distinct inputs for the
    # reduced-rank GP (which merges equal inputs), >= 40 per length-scale the data can fit
    k = max(1, int(REST_GRID_FRACTION * d.duration / dt))
    j = np.arange(1, K + 1)
    t_rest = (d.t[-1] - d.t[0]) + dt * (k * -(-j // k))
    return log_phase(t_rest, p)


@dataclass(frozen=True, eq=False)
class TrainingSet:
    """GP training data of one agent, pooled over its demonstrations.

    X: (m,) log-phase inputs of the training samples; Y: (m, n) forcing targets.
    start, goal, v0: (n,) mean first position, mean last position and mean first velocity of
    the demonstrations. duration [s]: the longest demonstration. per_demo: for each
    demonstration its log-phase (T_d,), forcing targets (T_d, n) and training mask (T_d,) over
    all its samples (for the spread between demonstrations, ``core.gp.noise``). virtual: (m,) bool,
    True for the virtual rest samples (``rest_samples``; all False without them). target_var:
    (m, n) variance of each target from the smoother's posterior std of x, x', x'' (``
    target_variance``), or None when the demonstrations carry none.
    """

    X: np.ndarray
    Y: np.ndarray
    start: np.ndarray
    goal: np.ndarray
    v0: np.ndarray
    duration: float
    per_demo: tuple[tuple[np.ndarray, np.ndarray, np.ndarray], ...] = ()
    virtual: np.ndarray | None = None
    target_var: np.ndarray | None = None


def target_variance(std: np.ndarray, p: DmpParams) -> np.ndarray:
    """Variance (T, n) of the forcing targets (3) from the std (T, n, 3) of x, x', x'' (their
    correlations neglected): (alpha beta s_x)^2 + (alpha tau s_v)^2 + (tau^2 s_a)^2."""
    c = np.array([p.alpha * p.beta, p.alpha * p.tau, p.tau**2])
    return np.sum((std * c) ** 2, axis=2)


def training_set(
    demos: Sequence[Demonstration],
    p: DmpParams,
    rest: bool = False,
    rest_span: float | None = None,
) -> TrainingSet:
    """Pool the training samples (mask) of all demonstrations of one agent.

    Every demonstration is put on one phase axis by its own time from its start: sample k at
    time t_k gets s~_k = ln s0 - gamma t_k / tau. Its forcing targets use its own goal (its last
    sample), so demonstrations that end in different places still train one forcing term.
    rest: add each demonstration's virtual rest (``rest_samples``, targets 0, lasting
    ``rest_span`` [s] or its default) as training data.
    """
    if not demos:
        raise FitError("no demonstrations to train on")
    n = demos[0].n_dims
    xs, ys, per, virt, tvar = [], [], [], [], []
    with_var = all(d.deriv_std is not None for d in demos)
    for d in demos:
        if d.n_dims != n:
            raise FitError(f"{d.source}: {d.n_dims} position dims, the first demonstration has {n}")
        f = forcing_targets(d.x, d.xd, d.xdd, d.x[-1], p)
        u = log_phase(d.t - d.t[0], p)
        xs.append(u[d.mask])
        ys.append(f[d.mask])
        virt.append(np.zeros(int(d.mask.sum()), dtype=np.bool_))
        per.append((u, f, d.mask))
        v = target_variance(d.deriv_std, p) if with_var and d.deriv_std is not None else None
        if v is not None:
            tvar.append(v[d.mask])
        if rest:
            ur = rest_samples(d, p, rest_span)
            xs.append(ur)
            ys.append(np.zeros((ur.shape[0], n)))
            virt.append(np.ones(ur.shape[0], dtype=np.bool_))
            if v is not None:  # the rest is as uncertain as the end
                tvar.append(np.repeat(v[-1:], ur.shape[0], axis=0))
    X = np.concatenate(xs)
    Y = np.concatenate(ys, axis=0)
    virtual = np.concatenate(virt)
    if not np.any(~virtual):
        raise FitError("the demonstrations have no training samples (the force filter kept none)")
    if not (np.all(np.isfinite(X)) and np.all(np.isfinite(Y))):
        raise FitError("forcing targets contain NaN or inf; check the recording for gaps")
    return TrainingSet(
        X=X,
        Y=Y,
        start=np.mean([d.x[0] for d in demos], axis=0),
        goal=np.mean([d.x[-1] for d in demos], axis=0),
        v0=np.mean([d.xd[0] for d in demos], axis=0),
        duration=max(d.duration for d in demos),
        per_demo=tuple(per),
        virtual=virtual,
        target_var=np.concatenate(tvar, axis=0) if tvar else None,
    )
