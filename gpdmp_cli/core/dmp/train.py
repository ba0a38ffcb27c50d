"""Training: demonstrations of one agent -> an AgentModel (forcing term + real-time predictor).

One GP per output dimension on the pooled training samples (``core.dmp.dmp.training_set``), with
hyperparameters fixed or fitted by maximum log marginal likelihood (``core.gp.gp.fit_gp``, or the
reduced-rank ``core.gp.hilbert.fit_hilbert`` for long recordings); or the LWR baseline. Every value
not given in the settings is derived from the data; the model's fit record says which
(``core.dmp.forcing.DimFit``, rendered by ``core.dmp.fit_notes``).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import os
import warnings
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ThreadPoolExecutor, as_completed
from dataclasses import dataclass
from typing import Any

import numpy as np

from gpdmp_cli.core.demos.demo import Demonstration
from gpdmp_cli.core.demos.quality import NOISE_ONLY_RANGE
from gpdmp_cli.core.dmp.diagnostics import diagnose_demos, diagnose_fit, diagnose_overshoot
from gpdmp_cli.core.dmp.dmp import (
    REST_FRACTION,
    REST_LENGTHSCALES,
    DmpParams,
    TrainingSet,
    training_set,
)
from gpdmp_cli.core.dmp.fit_notes import TABLE_TOL, TABLE_TOL_MAX
from gpdmp_cli.core.dmp.forcing import Diagnostic, DimFit, GpForcing, LwrForcing
from gpdmp_cli.core.dmp.model import AgentModel
from gpdmp_cli.core.dmp.orientation import (
    N_ROT,
    Orientation,
    mean_quaternion,
    quaternions,
    rotation_demo,
    with_rotation,
)
from gpdmp_cli.core.dmp.train_settings import TrainSettings
from gpdmp_cli.core.gp.gp import (
    HYPER_NAMES,
    GPPosterior,
    Hyper,
    default_bounds,
    default_start,
    fit_gp,
    posterior,
    posteriors,
)
from gpdmp_cli.core.gp.hilbert import (
    GramCache,
    HilbertPosterior,
    fit_hilbert,
    hilbert_posterior,
    make_basis,
)
from gpdmp_cli.core.gp.lwr import fit_lwr
from gpdmp_cli.core.gp.noise import spread_noise
from gpdmp_cli.core.gp.phase_table import PhaseTable
from gpdmp_cli.core.gp.predictor import table_from_function, table_from_gp
from gpdmp_cli.errors import FitError, GpdmpWarning

#: The exact GP is O(m^3); beyond this many training samples per dimension it is refused.
MAX_EXACT_SAMPLES = 8_000
#: The lengthscale's lower bound as a fraction of the smoother's time scale (its half-power
#: period): below it the fit would follow the smoother's own correlated error.
RESOLUTION = 0.5
#: The seed of each dimension's deterministic restarts (the same model on every run).
RESTART_SEED = 0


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
    settings: TrainSettings | None = None,
    **changes: Any,
) -> AgentModel:
    """Train one agent with ``settings`` (default: TrainSettings()), the fields named in
    ``changes`` replaced (e.g. ``train_agent(name, demos, params, restarts=0)``).

    method "exact": exact GP (``core.gp.gp``) for the hyperparameter search and the posterior,
    refused beyond MAX_EXACT_SAMPLES; "hilbert": the reduced-rank GP (``core.gp.hilbert``, at most
    max_basis sine features) for both; "auto": hyperparameters searched on the reduced-rank
    likelihood, posterior exact when m <= exact_max, else reduced-rank.
    """
    s = dataclasses.replace(settings or TrainSettings(), **changes)
    ts = training_set(demos, params, rest=s.rest_after_end)
    if s.regressor == "lwr":
        return _train_lwr(name, ts, demos, params, s)
    model = _train_gp(name, ts, demos, params, s, warn=False)
    if s.rest_after_end:
        # the rest must reach REST_LENGTHSCALES fitted length-scales past the end; if the fit
        # chose longer ones, extend it and fit again from the hyperparameters found
        need = REST_LENGTHSCALES * float(np.max(model.lengthscale)) * params.tau / params.gamma
        have = REST_FRACTION * max(d.duration for d in demos)
        if s.input_kind == "log_phase" and need > have * 1.001:
            found = {k: tuple(getattr(model, k)) for k in HYPER_NAMES}
            ts = training_set(demos, params, rest=True, rest_span=need)
            refit = _train_gp(name, ts, demos, params,
                              dataclasses.replace(s, hyper=found, restarts=0))  # fmt: skip
            return _first_provenance(refit, model)
    _diagnose(name, model.diagnostics)
    return model


def _first_provenance(refit: AgentModel, first: AgentModel) -> AgentModel:
    """The refit of a longer rest starts from the first fit's hyperparameters; its fit records
    keep the first fit's starts and what the user gave (the refit's "given" are not the
    config's)."""
    f, g = refit.forcing, first.forcing
    if not isinstance(f, GpForcing) or not isinstance(g, GpForcing):
        return refit
    dims = tuple(
        dataclasses.replace(a, given=b.given, start=b.start)
        for a, b in zip(f.dims, g.dims, strict=True)
    )
    return dataclasses.replace(refit, forcing=dataclasses.replace(f, dims=dims))


def train_agent_with_orientation(
    name: str,
    demos: Sequence[Demonstration],
    params: DmpParams,
    settings: TrainSettings | None = None,
) -> AgentModel:
    """``train_agent`` on positions and rotation coordinates (``core.dmp.orientation``) when
    every demonstration carries an orientation; else ``train_agent`` on positions alone.

    The n + 3 dimensions share the agent's phase and are fitted one by one as any position
    dimension. Hyperparameters given per position dimension ([gp] signal_std, noise_std, in
    the position unit) do not apply to the rotation coordinates [rad], which derive theirs from
    their own data; a single given lengthscale (in log-phase, unitless) applies to all."""
    if not demos or any(d.quat is None for d in demos):
        return train_agent(name, demos, params, settings)
    s = settings or TrainSettings()
    n = demos[0].n_dims
    rot = [rotation_demo(d) for d in demos]
    both = [with_rotation(d, r) for d, r in zip(demos, rot, strict=True)]
    hyper: dict[str, tuple[float, ...] | None] = {}
    for key, value in s.hyper.items():
        if value is None:
            hyper[key] = None
            continue
        pos = _per_dim(key, value, n)
        same = key == "lengthscale" and len(value) == 1
        hyper[key] = tuple(pos + (pos[:1] * N_ROT if same else [None] * N_ROT))  # type: ignore[arg-type]
    model = train_agent(name, both, params, dataclasses.replace(s, hyper=hyper))
    q = [d.quat_recorded if d.quat_recorded is not None else d.quat for d in demos]
    frame = mean_quaternion([qk[-1] for qk in q if qk is not None])
    e_goal, e_start = model.goal[n:], model.start[n:]  # the trained (smoothed) ends
    orientation = Orientation(
        goal=quaternions(e_goal, frame), start=quaternions(e_start, frame),
        rate0=np.mean([r.xd[0] for r in rot], axis=0), start_coordinates=e_start,
        frame=frame, goal_coordinates=e_goal,
    )  # fmt: skip
    # the demonstrations keep the orientation that trained: the smoothed coordinates' rotations
    kept = tuple(
        dataclasses.replace(d, quat=quaternions(r.x, qk[-1]))
        for d, r, qk in zip(demos, rot, q, strict=True)
        if qk is not None
    )
    return dataclasses.replace(
        model, demos=kept, start=model.start[:n], goal=model.goal[:n],
        v0=model.v0[:n], orientation=orientation,
    )  # fmt: skip


def _train_lwr(
    name: str, ts: TrainingSet, demos: Sequence[Demonstration], params: DmpParams,
    s: TrainSettings,
) -> AgentModel:  # fmt: skip
    lwr = fit_lwr(ts.X, ts.Y, s.n_basis)
    pred = lwr.evaluate(ts.X)[0]
    scale = max(float(np.max(np.abs(ts.Y))), 1e-300)
    wmax = max(float(np.max(np.abs(lwr.weights))), 1e-300)
    lo = min(float(ts.X.min()) - 1.0, float(np.log(1e-9 * scale / wmax)))
    hi = float(ts.X.max()) + 1.0
    h0 = float(np.min(np.abs(np.diff(np.log(lwr.centres))))) / 24.0
    table = table_from_function(lwr.evaluate, lo, hi, h0, scale)
    forcing = LwrForcing(
        lwr=lwr,
        fit_rmse=np.sqrt(np.mean((pred - ts.Y) ** 2, axis=0)),
        n_basis_derived=s.n_basis is None,
    )
    forcing = dataclasses.replace(forcing, diagnostics=_diagnoses(demos, (), None, ts))
    _diagnose(name, forcing.diagnostics)
    return AgentModel(
        name=name, params=params, start=ts.start, goal=ts.goal, v0=ts.v0, X=ts.X, Y=ts.Y,
        forcing=forcing, table=table, demos=tuple(demos), virtual=ts.virtual,
    )  # fmt: skip


def _diagnoses(
    demos: Sequence[Demonstration], fits: Sequence[DimFit], table: PhaseTable | None,
    ts: TrainingSet,
) -> tuple[Diagnostic, ...]:  # fmt: skip
    """Every diagnosis of ``core.dmp.diagnostics`` for one agent."""
    found = diagnose_demos(demos)
    for d, fit in enumerate(fits):
        found += diagnose_fit(d, fit)
    if table is not None:
        recorded = ts.Y if ts.virtual is None else ts.Y[~ts.virtual]
        rest = ts.virtual is not None and bool(ts.virtual.any())
        found += diagnose_overshoot(table, recorded, rest)
    return tuple(found)


def _diagnose(name: str, found: Sequence[Diagnostic]) -> None:
    """Raise each diagnosis as a GpdmpWarning."""
    for dg in found:
        warnings.warn(f"agent {name!r}: {dg.message}; {dg.fix}", GpdmpWarning, stacklevel=4)


def rest_gate_span(X: np.ndarray, virtual: np.ndarray | None) -> tuple[float, float] | None:
    """(zero, one) [log-phase] of the forcing term's rest gate (``core.gp.predictor.rest_gate``)
    for training log-phases X (m,) of which ``virtual`` (m,) are the virtual rest: over the
    middle half of the rest beyond the last recorded sample, so f is the fitted mean on the
    data and the first quarter of the rest and exactly 0 from three quarters of the rest on;
    None without virtual rest beyond the data."""
    if virtual is None or not virtual.any() or virtual.all():
        return None
    data_end = float(np.min(X[~virtual]))
    rest_end = float(np.min(X[virtual]))
    span = data_end - rest_end
    if not span > 0:
        return None
    return rest_end + 0.25 * span, data_end - 0.25 * span


def _resolution(demos: Sequence[Demonstration], p: DmpParams) -> np.ndarray | None:
    """(n,) the finest detail the demonstrations resolve, in log-phase units: the smoother's
    time scale (``core.demos.smoothing``) of the sharpest demonstration, times gamma / tau; None
    when a demonstration was not differentiated by the smoother."""
    scales = [d.time_scale for d in demos if d.time_scale is not None]
    if len(scales) < len(demos):
        return None
    return RESOLUTION * p.gamma / p.tau * np.min(np.stack(scales), axis=0)


@dataclass(frozen=True, eq=False)
class _Job:
    """What every dimension's fit shares."""

    Xin: np.ndarray
    Y: np.ndarray
    extra: np.ndarray | None
    given: dict[str, list[float | None]]
    settings: TrainSettings
    post_hilbert: bool
    search_hilbert: bool
    grams: GramCache
    noise_floor: np.ndarray | None = None
    lengthscale_floor: np.ndarray | None = None


def _train_gp(
    name: str, ts: TrainingSet, demos: Sequence[Demonstration], params: DmpParams,
    s: TrainSettings, warn: bool = True,
) -> AgentModel:  # fmt: skip
    m, n = ts.Y.shape
    post_hilbert = s.method == "hilbert" or (s.method == "auto" and m > s.exact_max)
    if not post_hilbert and m > MAX_EXACT_SAMPLES:
        raise FitError(
            f"agent {name!r} has {m} training samples; the exact GP handles up to "
            f'{MAX_EXACT_SAMPLES} — use [gp] method = "auto" or "hilbert", or lower [record] '
            "rate (Hz) to downsample"
        )
    Xin = ts.X if s.input_kind == "log_phase" else np.exp(ts.X)
    spread = spread_noise(ts.per_demo)
    extra = spread.evaluate(ts.X)[0] if spread is not None else None
    job = _Job(
        Xin=Xin, Y=ts.Y, extra=extra,
        given={k: _per_dim(k, s.hyper.get(k), n) for k in HYPER_NAMES}, settings=s,
        post_hilbert=post_hilbert, search_hilbert=s.method != "exact",
        grams=GramCache(Xin),  # shared by the dimensions' searches
        noise_floor=None if ts.target_var is None
        else np.sqrt(np.mean(ts.target_var[~ts.virtual] if ts.virtual is not None
                             else ts.target_var, axis=0)),
        lengthscale_floor=_resolution(demos, params) if s.input_kind == "log_phase" else None,
    )  # fmt: skip
    still, ranges = still_dims(demos)
    posts, fits = _fit_moving(job, still, ranges)
    # The table need not be more exact than what it tabulates: up to TABLE_TOL_MAX, the
    # reduced-rank posterior's own error estimate (refining below it chases its rounding).
    sf_min = float(np.min([p.hyper.signal_std for p in posts]))
    err = max(max(f.error_mean, f.error_std) * f.hyper.signal_std for f in fits)
    tol = max(TABLE_TOL, min(TABLE_TOL_MAX, err / sf_min))
    table = table_from_gp(
        posts,
        s.input_kind,
        tol=tol,
        extra_var=spread.evaluate if spread is not None else None,
        rest_gate=rest_gate_span(ts.X, ts.virtual) if s.input_kind == "log_phase" else None,
    )
    why = {"auto": f"auto: m {'>' if post_hilbert else '<='} exact_max = {s.exact_max}"}.get(
        s.method, f"method = {s.method}"
    )
    forcing = GpForcing(
        input_kind=s.input_kind, dims=fits, method="hilbert" if post_hilbert else "exact",
        why=why, searched_reduced_rank=not post_hilbert and job.search_hilbert,
        extra_noise=extra, spread_rho=spread.rho if spread is not None else None, table_tol=tol,
        diagnostics=_diagnoses(demos, fits, table, ts),
    )  # fmt: skip
    if warn:
        _diagnose(name, forcing.diagnostics)
    return AgentModel(
        name=name, params=params, start=ts.start, goal=ts.goal, v0=ts.v0, X=ts.X, Y=ts.Y,
        forcing=forcing, table=table, demos=tuple(demos), virtual=ts.virtual,
    )  # fmt: skip


_Check = Callable[[], tuple[float, float]]


def _fit_dims(
    job: _Job, dims: Sequence[int]
) -> tuple[list[GPPosterior | HilbertPosterior], tuple[DimFit, ...]]:
    """The posterior and fit record of each dimension in ``dims``, in that order. The
    dimensions are independent: they are fitted on all cores (numba and LAPACK release the
    GIL; one BLAS thread each), and each error estimate is queued as soon as its fit is done,
    so that 3 dimensions on 2 cores do not leave one core idle for a whole dimension."""
    if not job.post_hilbert and not job.settings.optimize:
        return _fixed_exact(job, dims)
    workers = min(len(dims), os.cpu_count() or 1)
    if workers <= 1:
        done = [_fit_dim(job, d) for d in dims]
        return [p for p, _, _ in done], tuple(_checked(r, c() if c else None) for _, r, c in done)
    with ThreadPoolExecutor(max_workers=workers) as pool:
        futures = {pool.submit(_fit_dim, job, d): d for d in dims}
        results: dict[int, tuple[GPPosterior | HilbertPosterior, DimFit]] = {}
        checks: dict[int, Future[tuple[float, float]]] = {}
        for fut in as_completed(futures):
            d = futures[fut]
            post, record, check = fut.result()
            results[d] = (post, record)
            if check is not None:
                checks[d] = pool.submit(check)
        records = tuple(
            _checked(results[d][1], checks[d].result() if d in checks else None) for d in dims
        )
    return [results[d][0] for d in dims], records


def _fixed_exact(
    job: _Job, dims: Sequence[int]
) -> tuple[list[GPPosterior | HilbertPosterior], tuple[DimFit, ...]]:
    """``_fit_dims`` of exact posteriors at fixed hyperparameters: one ``posteriors`` call,
    in which dimensions with the same kernel up to sigma_f (the data-derived defaults: l from
    the inputs, sigma_n = sigma_f / 100) share one factorisation. In this thread: the O(m^3)
    work left is one factorisation per distinct kernel (two threads in scipy's LAPACK
    wrappers, which hold the GIL, ran slower than one)."""
    starts = {d: _start(job, d) for d in dims}
    posts = posteriors(job.Xin, [job.Y[:, d] for d in dims],
                       [starts[d].start for d in dims], [starts[d].ex for d in dims])  # fmt: skip
    done = [_fit_dim(job, d, starts[d], p) for d, p in zip(dims, posts, strict=True)]
    return [p for p, _, _ in done], tuple(r for _, r, _ in done)


#: A dimension "does not move" when the range of its positions over every demonstration is
#: within this many of its noise std (the rule of ``core.demos.quality``'s "mostly noise" warning,
#: per dimension): the white noise of T samples alone spans ~2 sqrt(2 ln T) std (7.4 for
#: T = 1 000, 9.4 for T = 60 000) ...
STILL_NOISE_RANGE = NOISE_ONLY_RANGE
#: ... or within this fraction of the largest range over dimensions (a noise-free recording
#: whose still axis varies only by rounding).
STILL_RELATIVE = 1e-9


def still_dims(demos: Sequence[Demonstration]) -> tuple[np.ndarray, np.ndarray]:
    """(still (n,) bool, range (n,) [unit]) of the dimensions of one agent's demonstrations:
    still where the range of x over all of them is at most STILL_NOISE_RANGE times the
    largest noise std of that dimension (``Demonstration.noise_std``; unknown: 0), or at most
    STILL_RELATIVE times the largest range of any dimension."""
    x = np.concatenate([d.x for d in demos], axis=0)
    rng = np.ptp(x, axis=0)
    noises = [d.noise_std for d in demos if d.noise_std is not None]
    noise = np.max(np.stack(noises), axis=0) if noises else np.zeros(x.shape[1])
    still = (rng <= STILL_NOISE_RANGE * noise) | (rng <= STILL_RELATIVE * float(np.max(rng)))
    return still, rng


def _still_fit(
    ref_post: GPPosterior | HilbertPosterior, ref: DimFit, y: np.ndarray, rng: float
) -> tuple[GPPosterior | HilbertPosterior, DimFit]:
    """A dimension that does not move: f = 0. Its posterior is the reference dimension's with
    a zero mean (the same variance, so its sigma_hat in eq. (16) is the reference's: the agent
    knows where it was taught whatever the axis), with no fit of its own: its targets are
    noise, and a fit of them (a length-scale of its own) stretches every dimension's predictor
    table. y (m,): its forcing targets (only their RMS is recorded, as the fit error)."""
    if isinstance(ref_post, HilbertPosterior):
        post: GPPosterior | HilbertPosterior = dataclasses.replace(
            ref_post, weights=np.zeros_like(ref_post.weights)
        )
    else:
        post = dataclasses.replace(
            ref_post, y=np.zeros_like(ref_post.y), alpha=np.zeros_like(ref_post.alpha)
        )
    fit = DimFit(
        hyper=ref.hyper, log_marginal_likelihood=float("nan"),
        fit_rmse=float(np.sqrt(np.mean(y**2))), method=ref.method, basis=ref.basis,
        basis_weights=None if ref.basis_weights is None else np.zeros_like(ref.basis_weights),
        cutoff=ref.cutoff, still_range=rng,
    )  # fmt: skip
    return post, fit


def _fit_moving(
    job: _Job, still: np.ndarray, rng: np.ndarray
) -> tuple[list[Any], tuple[DimFit, ...]]:
    """Fit the dimensions that move; give the still ones :func:`_still_fit` of the moving
    dimension with the median length-scale (so the table's range and spacing stay theirs)."""
    n = still.shape[0]
    moving = [d for d in range(n) if not still[d]]
    if len(moving) in (0, n):
        return _fit_dims(job, range(n))
    posts, fits = _fit_dims(job, moving)
    order = np.argsort([f.hyper.lengthscale for f in fits])
    k = int(order[len(order) // 2])
    by_dim: dict[int, tuple[Any, DimFit]] = dict(
        zip(moving, zip(posts, fits, strict=True), strict=True)
    )
    for d in range(n):
        if still[d]:
            by_dim[d] = _still_fit(posts[k], fits[k], job.Y[:, d], float(rng[d]))
    return [by_dim[d][0] for d in range(n)], tuple(by_dim[d][1] for d in range(n))


def _checked(record: DimFit, errors: tuple[float, float] | None) -> DimFit:
    """The record with its error estimate (mean, std) [signal_std] filled in, if it has one."""
    if errors is None:
        return record
    return dataclasses.replace(record, error_mean=errors[0], error_std=errors[1])


def _fit_rmse(post: GPPosterior | HilbertPosterior, X: np.ndarray, y: np.ndarray) -> float:
    """RMSE [target units] of the posterior mean at the training inputs X against y. For an
    exact posterior from its weights alone: (K_f + (sigma_n^2 + jitter) I + diag(extra)) alpha
    = y, so y - K_f alpha = (sigma_n^2 + jitter + extra) alpha, without forming K_f again
    (an m x m kernel and its product: 3-4 ms per dimension at m = 1 000)."""
    if isinstance(post, GPPosterior):
        noise = post.hyper.noise_std**2 + post.jitter
        if post.extra is not None:
            noise = noise + post.extra
        return float(np.sqrt(np.mean((noise * post.alpha) ** 2)))
    return float(np.sqrt(np.mean((post.predict(X, return_var=False)[0] - y) ** 2)))


@dataclass(frozen=True)
class _Start:
    """Dimension d's search space: its start (or fixed) hyperparameters, bounds b of every
    name, the smoother floors raised into b, its extra noise variances ex (m,) or None."""

    start: Hyper
    b: dict[str, tuple[float, float]]
    floors: tuple[str, ...]
    ex: np.ndarray | None


def _start(job: _Job, d: int) -> _Start:
    """Dimension d's :class:`_Start`: data-derived bounds, raised to the smoother's floors,
    replaced by the configured ones; the start from them unless given."""
    s = job.settings
    y = job.Y[:, d]
    derived = default_bounds(job.Xin, y)
    floors = []
    if job.noise_floor is not None:  # the targets are no more exact than the smoother says
        lo, hi = derived["noise_std"]
        floor = min(float(job.noise_floor[d]), 0.5 * hi)
        if floor > lo:
            derived = {**derived, "noise_std": (floor, hi)}
            floors.append("noise_std")
    if job.lengthscale_floor is not None:  # nor finer than the smoother resolves
        lo, hi = derived["lengthscale"]
        floor = min(float(job.lengthscale_floor[d]), 0.5 * hi)
        if floor > lo:
            derived = {**derived, "lengthscale": (floor, hi)}
            floors.append("lengthscale")
    b = {k: (s.bounds.get(k) or derived[k]) for k in HYPER_NAMES}
    start_default = default_start(job.Xin, y, b)
    start = Hyper(**{k: (job.given[k][d] or getattr(start_default, k)) for k in HYPER_NAMES})
    ex = None if job.extra is None else job.extra[:, d]
    return _Start(start, b, tuple(floors), ex)


def _fit_dim(
    job: _Job, d: int, st: _Start | None = None, fixed: GPPosterior | None = None
) -> tuple[GPPosterior | HilbertPosterior, DimFit, _Check | None]:
    """Fit dimension d: its posterior, its fit record and, for a reduced-rank posterior, the
    error estimate still to run (``_self_consistency``: its fields are NaN until then).
    st: its :class:`_Start` if made already; fixed: its exact posterior at st.start when
    nothing is optimised (made with the other dimensions', ``_fixed_exact``)."""
    s = job.settings
    y = job.Y[:, d]
    st = st or _start(job, d)
    start, b, floors, ex = st.start, st.b, st.floors, st.ex
    rng = np.random.default_rng(RESTART_SEED)
    rec: dict[str, Any] = {}
    check: _Check | None = None
    if job.search_hilbert and (s.optimize or job.post_hilbert):
        res = fit_hilbert(
            job.Xin, y, start, s.optimize, {k: b[k] for k in s.optimize}, s.restarts, ex,
            max_basis=s.max_basis, grams=job.grams, rng=rng,
        )  # fmt: skip
        hp = res.posterior
        if "lengthscale" in s.optimize and res.lengthscale_floor > b["lengthscale"][0]:
            rec |= {"lengthscale_floor": res.lengthscale_floor, "max_basis": s.max_basis}
        post: GPPosterior | HilbertPosterior
        if job.post_hilbert:
            post = hp
            cutoff = res.cutoff
            check = functools.partial(_self_consistency, hp, job.Xin, y, ex, cutoff)
            rec |= {
                "method": "hilbert", "basis": (hp.basis.centre, hp.basis.half_width, hp.M),
                "basis_weights": hp.weights, "cutoff": cutoff, "error_mean": math.nan,
                "error_std": math.nan, "lift": hp.lift, "solver": hp.solver,
                "rounding_bound": hp.rounding_bound, "refinement": hp.refinement,
                "log_marginal_likelihood": hp.log_marginal_likelihood,
            }  # fmt: skip
        else:
            post = posterior(job.Xin, y, hp.hyper, ex)
            rec |= {
                "log_marginal_likelihood": post.log_marginal_likelihood,
                "search_lml": hp.log_marginal_likelihood,
                "search_basis_size": hp.M,
            }
        converged, message = res.converged, res.message
    elif fixed is not None:
        post = fixed
        rec["log_marginal_likelihood"] = post.log_marginal_likelihood
        converged, message = True, "no optimisation"
    else:  # method "exact": the search of the exact likelihood
        fit = fit_gp(job.Xin, y, start, s.optimize, {k: b[k] for k in s.optimize}, s.restarts,
                     extra=ex, rng=rng)  # fmt: skip
        post = fit.posterior
        rec["log_marginal_likelihood"] = fit.log_marginal_likelihood
        converged, message = fit.converged, fit.message
    rmse = _fit_rmse(post, job.Xin, y)
    record = DimFit(
        hyper=post.hyper, fit_rmse=rmse, start=start,
        bounds={k: b[k] for k in s.optimize}, optimized=tuple(k for k in HYPER_NAMES
                                                              if k in s.optimize),
        given=tuple(k for k in HYPER_NAMES if job.given[k][d] is not None),
        bounds_given=tuple(k for k in HYPER_NAMES if s.bounds.get(k)),
        converged=converged, message=message,
        jitter=post.jitter if isinstance(post, GPPosterior) else 0.0,
        smoother_floors=tuple(k for k in floors if k in s.optimize and not s.bounds.get(k)),
        **rec,
    )  # fmt: skip
    return post, record, check
