"""The demonstrations the suite trains on: synthetic GP-sample forcing terms (sections 1-5, 7,
8) and the 2-D curve (sections 4 and 6), and ``case_data``, which builds either from a worker
spec. Units: t [s], x [unit], forcing targets [unit/s^2]; shapes: m samples, n dims."""

from __future__ import annotations

import math

import numpy as np

#: Synthetic demonstrations of sections 1 and 3: 100 s at the Table I gains (gamma = 0.05,
#: tau = 1), so s~ = -0.05 t runs over [-5, 0].
DURATION = 100.0
SIGNAL_STD = 2.5e-3  # forcing targets [unit/s^2]; x responds with ~f / (alpha beta) = 1 unit
NOISE_REL = 1e-2  # target noise std relative to SIGNAL_STD
N_FEATURES = 400  # random Fourier features of the synthetic GP sample
N_SCALES = 50  # generating length-scales over the span (sections 1, 2, 4)


def span_of(duration: float) -> float:
    """Log-phase span of a demonstration of this duration [s] at the default DmpParams."""
    from gpdmp_cli.core.dmp.dmp import DmpParams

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
    from gpdmp_cli.core.demos.demo import Demonstration
    from gpdmp_cli.core.dmp.dmp import DmpParams, log_phase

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


def curve_demo(T: int = 1000, dt: float = 1e-3):
    """A unit-scale 2-D curve of T samples dt [s] apart: minimum-jerk (0, 0) -> (1, 0.5) plus a
    Gaussian bump in y."""
    from gpdmp_cli.core.demos.demo import Demonstration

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


def peer_params(duration: float):
    """movement_primitives' DMP gains (alpha_y = 25, beta_y = 6.25 = alpha/4, critically damped;
    tau = execution time [s]; its phase reaches 0.01 at the end: alpha_z = ln 100) as
    DmpParams."""
    from gpdmp_cli.core.dmp.dmp import DmpParams

    return DmpParams(alpha=25.0, beta=6.25, gamma=math.log(100.0), tau=duration)


def case_data(spec: dict):
    """(demonstrations, DmpParams) of a worker spec: data "synthetic" (default; m, n_scales,
    n_dims, duration, n_demos: that many demonstrations of one movement, differing in their
    noise) or "curve" (the 2-D curve of section 6 at movement_primitives' gains)."""
    from gpdmp_cli.core.dmp.dmp import DmpParams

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
