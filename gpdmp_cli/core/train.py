"""Training: demonstrations of one agent -> an AgentModel (forcing term + real-time predictor).

One GP per output dimension on the pooled training samples (``core.dmp.training_set``), with
hyperparameters fixed or fitted by maximum log marginal likelihood (``core.gp.fit_gp``); or the
LWR baseline. Every value not given in the config is derived from the data, and said so in the
model's ``notes``.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from gpdmp_cli.core.demo import Demonstration
from gpdmp_cli.core.dmp import DmpParams, training_set
from gpdmp_cli.core.gp import (
    HYPER_NAMES,
    FitResult,
    GPPosterior,
    Hyper,
    default_bounds,
    default_start,
    fit_gp,
    posterior,
)
from gpdmp_cli.core.hilbert import (
    MAX_BASIS,
    GramCache,
    HilbertFitResult,
    HilbertPosterior,
    fit_hilbert,
    hilbert_posterior,
    make_basis,
)
from gpdmp_cli.core.lwr import fit_lwr
from gpdmp_cli.core.model import AgentModel
from gpdmp_cli.core.noise import spread_noise
from gpdmp_cli.core.predictor import table_from_function, table_from_gp
from gpdmp_cli.errors import FitError

#: The exact GP is O(m^3); beyond this many training samples per dimension it is refused.
MAX_EXACT_SAMPLES = 8_000
#: Default of ``[gp] exact_max``: with method "auto", larger m per dimension gets the
#: reduced-rank posterior (an exact posterior at m = 2 000 costs ~1 s per dimension).
EXACT_MAX = 2_000
#: The predictor table's interpolation error bound relative to min sigma_f (see
#: ``core.predictor``), unless the posterior's own error estimate is larger.
TABLE_TOL = 1e-7
TABLE_TOL_MAX = 1e-6
GP_METHODS = ("auto", "exact", "hilbert")


def _per_dim(name: str, value: tuple[float, ...] | None, n: int) -> list[float | None]:
    if value is None:
        return [None] * n
    if len(value) == 1:
        return [value[0]] * n
    if len(value) != n:
        raise FitError(
            f"[gp] {name} has {len(value)} values but the agent has {n} dimension(s); give one "
            f"value{'' if n == 1 else f' or {n}'}"
        )
    return list(value)


def _self_consistency(post: HilbertPosterior, X: np.ndarray, y: np.ndarray,
                      extra: np.ndarray | None, cutoff: float) -> tuple[float, float]:  # fmt: skip
    """Max |difference| of mean and std between ``post`` and the same GP on a second basis
    (interval 10 length-scales beyond the data instead of 15, 25 % more frequencies), at 2 000
    points over the data and 5 length-scales either side, relative to sigma_f: an estimate of
    the approximation error (truncation, interval and rounding)."""
    h = post.hyper
    l = h.lengthscale
    b2 = make_basis(post.x_min, post.x_max, l, 10.0 * l, 1.25 * cutoff)
    other = hilbert_posterior(X, y, h, extra, basis=b2, max_basis=max(b2.n, 1))
    u = np.linspace(post.x_min - 5.0 * l, post.x_max + 5.0 * l, 2_000)
    m1, v1 = post.predict(u)
    m2, v2 = other.predict(u)
    assert v1 is not None and v2 is not None
    sf = h.signal_std
    return (
        float(np.max(np.abs(m1 - m2))) / sf,
        float(np.max(np.abs(np.sqrt(v1 + h.noise_std**2) - np.sqrt(v2 + h.noise_std**2)))) / sf,
    )


def train_agent(
    name: str,
    demos: Sequence[Demonstration],
    params: DmpParams,
    *,
    regressor: str = "gp",
    input_kind: str = "log_phase",
    hyper: dict[str, tuple[float, ...] | None] | None = None,
    bounds: dict[str, tuple[float, float] | None] | None = None,
    optimize: frozenset[str] = frozenset(HYPER_NAMES),
    restarts: int = 2,
    n_basis: int | None = None,
    method: str = "auto",
    exact_max: int = EXACT_MAX,
    max_basis: int = MAX_BASIS,
) -> AgentModel:
    """Train one agent. hyper/bounds: per hyperparameter name, config values or None (derive).

    method: "exact": exact GP (``core.gp``) for the hyperparameter search and the posterior,
    refused beyond MAX_EXACT_SAMPLES; "hilbert": the reduced-rank GP (``core.hilbert``, at
    most max_basis sine features) for both; "auto": hyperparameters searched on the
    reduced-rank likelihood, posterior exact when m <= exact_max, else reduced-rank. The notes
    say which ran, the basis size and the error estimates.
    """
    ts = training_set(demos, params)
    m, n = ts.Y.shape
    notes: list[str] = []
    if regressor == "lwr":
        lwr = fit_lwr(ts.X, ts.Y, n_basis)
        B = lwr.centres.shape[0]
        notes.append(
            f"LWR with {B} basis functions" + (" (derived: m // 5)" if n_basis is None else "")
        )
        pred = lwr.evaluate(ts.X)[0]
        scale = max(float(np.max(np.abs(ts.Y))), 1e-300)
        wmax = max(float(np.max(np.abs(lwr.weights))), 1e-300)
        lo = min(float(ts.X.min()) - 1.0, float(np.log(1e-9 * scale / wmax)))
        hi = float(ts.X.max()) + 1.0
        h0 = float(np.min(np.abs(np.diff(np.log(lwr.centres))))) / 24.0
        table = table_from_function(lwr.evaluate, lo, hi, h0, scale)
        nan = np.full(n, np.nan)
        return AgentModel(
            name=name,
            regressor="lwr",
            input_kind="log_phase",
            params=params,
            start=ts.start,
            goal=ts.goal,
            v0=ts.v0,
            X=ts.X,
            Y=ts.Y,
            lengthscale=nan,
            signal_std=nan.copy(),
            noise_std=nan.copy(),
            log_marginal_likelihood=nan.copy(),
            fit_rmse=np.sqrt(np.mean((pred - ts.Y) ** 2, axis=0)),
            table=table,
            demos=tuple(demos),
            lwr=lwr,
            notes=tuple(notes),
        )
    if regressor != "gp":
        raise FitError(f'unknown regressor {regressor!r}; use "gp" or "lwr"')
    if method not in GP_METHODS:
        raise FitError(f"[gp] method must be one of {list(GP_METHODS)}, got {method!r}")
    post_hilbert = method == "hilbert" or (method == "auto" and m > exact_max)
    search_hilbert = method != "exact"
    if not post_hilbert and m > MAX_EXACT_SAMPLES:
        raise FitError(
            f"agent {name!r} has {m} training samples; the exact GP handles up to "
            f'{MAX_EXACT_SAMPLES} — use [gp] method = "auto" or "hilbert", or lower [record] '
            "rate (Hz) to downsample"
        )
    hyper = hyper or {}
    bounds = bounds or {}
    given = {k: _per_dim(k, hyper.get(k), n) for k in HYPER_NAMES}
    Xin = ts.X if input_kind == "log_phase" else np.exp(ts.X)
    spread = spread_noise(ts.per_demo)
    extra = spread.evaluate(ts.X)[0] if spread is not None else None
    if spread is not None and extra is not None:
        notes.append(
            f"{len(demos)} demonstrations: phase-dependent noise from their spread "
            f"(smoothing {spread.rho:.3g} log-phase; max extra noise std "
            f"{', '.join(f'{v:.3g}' for v in np.sqrt(extra.max(axis=0)))})"
        )
    grams = GramCache(Xin)  # shared by the dimensions' searches
    why = {"auto": f"auto: m {'>' if post_hilbert else '<='} exact_max = {exact_max}"}.get(
        method, f"method = {method}"
    )
    notes.append(
        f"{'reduced-rank' if post_hilbert else 'exact'} GP posterior for m = {m} samples ({why})"
        + ("" if post_hilbert else "; hyperparameters searched on the reduced-rank likelihood"
           if search_hilbert and optimize else "")
    )  # fmt: skip

    def fit_dim(d: int) -> tuple[GPPosterior | HilbertPosterior, float, float, list[str], float]:
        """Fit dimension d: (posterior, LML [nats], fit RMSE, its notes, the reduced-rank
        posterior's error estimate [target units], 0 for an exact one)."""
        dn: list[str] = []
        err = 0.0
        y = ts.Y[:, d]
        derived = default_bounds(Xin, y)
        b = {k: (bounds.get(k) or derived[k]) for k in HYPER_NAMES}
        start_default = default_start(Xin, y, b)
        start = Hyper(**{k: (given[k][d] or getattr(start_default, k)) for k in HYPER_NAMES})
        ex = None if extra is None else extra[:, d]
        post: GPPosterior | HilbertPosterior
        res: FitResult | HilbertFitResult
        if search_hilbert and (optimize or post_hilbert):
            res = fit_hilbert(
                Xin, y, start, optimize, {k: b[k] for k in optimize}, restarts, ex,
                max_basis=max_basis, grams=grams,
            )  # fmt: skip
            hp = res.posterior
            if "lengthscale" in optimize and res.lengthscale_floor > b["lengthscale"][0]:
                dn.append(
                    f"dim {d}: lengthscale searched from {res.lengthscale_floor:.3g} up (asked "
                    f"{b['lengthscale'][0]:.3g}): the smallest {max_basis} sine features "
                    "resolve ([gp] max_basis)"
                )  # fmt: skip
                if hp.hyper.lengthscale <= res.lengthscale_floor * (1 + 1e-6):
                    dn.append(
                        f"warning: dim {d}: fitted lengthscale at that floor; raise [gp] max_basis"
                    )
            if post_hilbert:
                post = hp
                lml_d = hp.log_marginal_likelihood
                e_mean, e_std = _self_consistency(hp, Xin, y, ex, res.cutoff)
                err = max(e_mean, e_std) * hp.hyper.signal_std
                dn.append(
                    f"dim {d}: reduced-rank GP (Hilbert-space basis, Solin & Sarkka 2020): "
                    f"M = {hp.M} sine features on [{hp.basis.centre - hp.basis.half_width:.4g}, "
                    f"{hp.basis.centre + hp.basis.half_width:.4g}], frequencies up to "
                    f"{res.cutoff:.3g} / lengthscale; error estimate (against a second basis): "
                    f"mean {e_mean:.2g}, std {e_std:.2g} signal_std"
                )  # fmt: skip
                if hp.lift > 0:
                    dn.append(f"dim {d}: rounding lifted Z's spectrum by {hp.lift:.3g}")
            else:
                post = posterior(Xin, y, hp.hyper, ex)
                lml_d = post.log_marginal_likelihood
                if optimize:
                    dn.append(
                        f"dim {d}: log marginal likelihood at the fitted hyperparameters: exact "
                        f"{lml_d:.8g}, reduced-rank {hp.log_marginal_likelihood:.8g} "
                        f"(M = {hp.M})"
                    )
        else:  # method "exact", or a fixed-hyperparameter exact posterior
            res = fit_gp(Xin, y, start, optimize, {k: b[k] for k in optimize}, restarts, extra=ex)
            post = res.posterior
            lml_d = res.log_marginal_likelihood
        rmse_d = float(np.sqrt(np.mean((post.predict(Xin, return_var=False)[0] - y) ** 2)))
        for k in HYPER_NAMES:
            val = getattr(post.hyper, k)
            if k in optimize:
                src = "config" if given[k][d] is not None else "data-derived"
                bsrc = "config" if bounds.get(k) else "data-derived"
                dn.append(
                    f"dim {d}: {k} fitted = {val:.4g} (start {getattr(start, k):.4g} {src}, "
                    f"bounds [{b[k][0]:.3g}, {b[k][1]:.3g}] {bsrc})"
                )
            elif given[k][d] is None:
                dn.append(f"dim {d}: {k} = {val:.4g} (fixed, derived from the data)")
        if not res.converged:
            dn.append(f"dim {d}: optimiser did not report convergence: {res.message}")
        if isinstance(post, GPPosterior) and post.jitter > 0:
            dn.append(f"dim {d}: added jitter {post.jitter:.3g} to the diagonal")
        return post, lml_d, rmse_d, dn, err

    # The dimensions are independent: fit them on all cores (numba and LAPACK release the GIL;
    # one BLAS thread each). Results and notes come back in dimension order.
    workers = min(n, os.cpu_count() or 1)
    if workers > 1:
        with ThreadPoolExecutor(max_workers=workers) as pool:
            results = list(pool.map(fit_dim, range(n)))
    else:
        results = [fit_dim(d) for d in range(n)]
    posts = [r[0] for r in results]
    lml = np.array([r[1] for r in results])
    rmse = np.array([r[2] for r in results])
    for r in results:
        notes.extend(r[3])
    # The table need not be more exact than what it tabulates: up to TABLE_TOL_MAX, the
    # reduced-rank posterior's own error estimate (refining below it chases its rounding).
    sf_min = float(np.min([p.hyper.signal_std for p in posts]))
    tol = max(TABLE_TOL, min(TABLE_TOL_MAX, max(r[4] for r in results) / sf_min))
    if tol > TABLE_TOL:
        notes.append(
            f"predictor table to within {tol:.2g} signal_std (the reduced-rank posterior's "
            f"error estimate, at most {TABLE_TOL_MAX:g}; {TABLE_TOL:g} otherwise)"
        )
    table = table_from_gp(
        posts, input_kind, tol=tol, extra_var=spread.evaluate if spread is not None else None
    )
    if max(table.error_mean, table.error_std) > 10.0 * tol * sf_min:
        notes.append(
            f"warning: the predictor table's interpolation error ({table.error_mean:.2g} mean, "
            f"{table.error_std:.2g} std) exceeds {10.0 * tol:.2g} signal_std even after "
            "refinement"
        )
    return AgentModel(
        name=name,
        regressor="gp",
        input_kind=input_kind,
        params=params,
        start=ts.start,
        goal=ts.goal,
        v0=ts.v0,
        X=ts.X,
        Y=ts.Y,
        lengthscale=np.array([p.hyper.lengthscale for p in posts]),
        signal_std=np.array([p.hyper.signal_std for p in posts]),
        noise_std=np.array([p.hyper.noise_std for p in posts]),
        log_marginal_likelihood=lml,
        fit_rmse=rmse,
        table=table,
        demos=tuple(demos),
        lwr=None,
        notes=tuple(notes),
        extra_noise=extra,
        gp_method="hilbert" if post_hilbert else "exact",
        basis=tuple(
            (p.basis.centre, p.basis.half_width, p.basis.n)
            for p in posts
            if isinstance(p, HilbertPosterior)
        )
        or None,
        basis_weights=tuple(p.weights for p in posts if isinstance(p, HilbertPosterior)) or None,
    )
