"""Checks of a model file's contents on read: every array the replay, the metrics or the plots
use is finite where it must be and of the shape the layout of :mod:`gpdmp_cli.io.model`
documents, the GP's hyperparameters are > 0, and links name two different agents.

A file gpdmp wrote passes them all; a file that fails one was damaged or edited after it was
written (the content digest then usually does not match either, but a file of before the
digest, or one edited together with its digest, is caught here). Each check raises
:class:`ModelDamage` with what is wrong and where (the HDF5 path); ``io.model.read_model``
turns it into the ModelFileError "<file> is corrupt or was edited: <what>".

Shapes: n position dims, m training samples, G table nodes, L links, B LWR basis functions.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from gpdmp_cli.core.dmp.forcing import GpForcing
from gpdmp_cli.core.dmp.model import AgentModel
from gpdmp_cli.core.team.model import TeamModel

#: The GP hyperparameters stored per dimension in /agents/<name>/gp, each finite and > 0.
HYPER_DATASETS = ("lengthscale", "signal_std", "noise_std")
#: Arrays of at most this many values are shown in full in a message.
SHOW_VALUES = 6


class ModelDamage(Exception):
    """One thing found wrong in a model file (the message: what, where)."""


def _shown(a: np.ndarray, bad: np.ndarray, what: str) -> str:
    """The values of a small array, or how many rows (values) of a large one are ``bad``
    (a bool mask like ``a``; ``what`` names them, e.g. "NaN")."""
    if a.size <= SHOW_VALUES:
        return "= [" + ", ".join(f"{v:.6g}" for v in a.ravel().tolist()) + "]"
    if a.ndim >= 2:
        rows = int(bad.reshape(a.shape[0], -1).any(axis=1).sum())
        return f"has {what} in {rows} of {a.shape[0]} rows"
    return f"has {what} in {int(bad.sum())} of {a.size} values"


def _non_finite(a: np.ndarray) -> str:
    """ "NaN", "inf" or "NaN and inf": what the non-finite values of ``a`` are."""
    return " and ".join(k for k, v in (("NaN", np.isnan(a)), ("inf", np.isinf(a))) if v.any())


def check_array(
    where: str,
    a: np.ndarray,
    shape: Sequence[int | None],
    *,
    positive: bool = False,
    like: str = "",
) -> None:
    """``a`` (stored at HDF5 path ``where``) has ``shape`` (None: any length; ``like``: the
    dataset that sets it, for the message), is finite, and > 0 if ``positive``; else
    ModelDamage."""
    a = np.asarray(a)
    ok = a.ndim == len(shape) and all(
        e is None or g == e for g, e in zip(a.shape, shape, strict=True)
    )
    if not ok:
        want = "(" + ", ".join("any" if e is None else str(e) for e in shape)
        want += ",)" if len(shape) == 1 else ")"
        raise ModelDamage(
            f"{where} has shape {a.shape}, expected {want}" + (f" like {like}" if like else "")
        )
    if a.dtype.kind not in "biuf":
        raise ModelDamage(f"{where} holds {a.dtype} values, expected numbers")
    finite = np.isfinite(a)
    if not finite.all():
        raise ModelDamage(f"{where} {_shown(a, ~finite, _non_finite(a))} (expected finite numbers)")
    if positive and not np.all(a > 0):
        raise ModelDamage(f"{where} {_shown(a, a <= 0, 'values <= 0')} (expected numbers > 0)")


def check_scalar(where: str, value: float, *, positive: bool = False) -> None:
    """A stored number (an attribute) is finite (and > 0 if ``positive``); else ModelDamage."""
    check_array(where, np.asarray(value, dtype=float), (), positive=positive)


def check_hyper(where: str, arrays: Mapping[str, np.ndarray], n: int) -> None:
    """The GP's lengthscale, signal_std and noise_std (n,) at ``where`` (/agents/<name>/gp)
    are finite and > 0 (a noise or signal std <= 0 is no GP: sigma = sqrt(V + sigma_n^2))."""
    for k in HYPER_DATASETS:
        check_array(f"{where}/{k}", arrays[k], (n,), positive=True)


def check_links(
    links: np.ndarray,
    distance: np.ndarray,
    weight: np.ndarray,
    offset: np.ndarray | None,
    n_agents: int,
    n: int,
) -> None:
    """/team as stored: links (L, 2) of agent indices in 0..n_agents-1, each link between two
    different agents; distance, weight (L,) finite and >= 0; offset (L, n) finite (or None:
    not stored)."""
    if links.ndim != 2 or links.shape[1] != 2 or links.dtype.kind not in "iu":
        raise ModelDamage(f"/team/links has shape {links.shape} of {links.dtype}, expected "
                          "(L, 2) agent indices")  # fmt: skip
    L = links.shape[0]
    for i, (a, b) in enumerate(links.tolist()):
        if not (0 <= a < n_agents and 0 <= b < n_agents) or a == b:
            raise ModelDamage(
                f"/team/links row {i} = [{a}, {b}] (expected two different agent indices in "
                f"0..{n_agents - 1})"
            )
    for name, arr in (("distance", distance), ("weight", weight)):
        check_array(f"/team/{name}", arr, (L,))
        if np.any(arr < 0):
            raise ModelDamage(f"/team/{name} {_shown(arr, arr < 0, 'values < 0')} (expected "
                              "numbers >= 0)")  # fmt: skip
    if offset is not None:
        check_array("/team/offset", offset, (L, n))


def _check_table(where: str, a: AgentModel) -> None:
    """The predictor table: mean, dmean (and std, dstd for a GP) of one shape (G, n), G >= 2,
    finite; lo, h finite (h > 0); for a GP its tails and sigma_n, sigma_f finite, the stds > 0."""
    tb, n = a.table, a.n_state
    check_array(f"{where}/mean", tb.mean, (None, n))
    G = tb.mean.shape[0]
    if G < 2:
        raise ModelDamage(f"{where}/mean has {G} row(s), expected a table of >= 2 nodes")
    check_array(f"{where}/dmean", tb.dmean, (G, n), like=f"{where}/mean")
    check_scalar(f"{where} attribute lo", tb.lo)
    check_scalar(f"{where} attribute h", tb.h, positive=True)
    check_array(f"{where}/tail_lo_mean", tb.tail_lo_mean, (n,))
    check_array(f"{where}/tail_hi_mean", tb.tail_hi_mean, (n,))
    if not isinstance(a.forcing, GpForcing):
        return
    if tb.std is None or tb.dstd is None:
        raise ModelDamage(f"{where} has no std / dstd, which a GP agent's table holds")
    check_array(f"{where}/std", tb.std, (G, n), positive=True, like=f"{where}/mean")
    check_array(f"{where}/dstd", tb.dstd, (G, n), like=f"{where}/mean")
    for k in ("tail_lo_std", "tail_hi_std", "noise_std", "signal_std"):
        check_array(f"{where}/{k}", getattr(tb, k), (n,), positive=True)


def _check_forcing(where: str, a: AgentModel) -> None:
    """The training data X (m,), Y (m, n), virtual (m,), extra_noise (m, n) >= 0, and the
    LWR baseline's centres, widths (B,) (widths > 0) and weights (B, n)."""
    n, m = a.n_state, a.X.shape[0]
    check_array(f"{where}/gp/X", a.X, (None,))  # X as the log-phase: a raw phase must be > 0
    check_array(f"{where}/gp/Y", a.Y, (m, n), like=f"{where}/gp/X and start")
    if a.virtual is not None and a.virtual.shape != (m,):
        raise ModelDamage(f"{where}/gp/virtual has shape {a.virtual.shape}, expected ({m},)")
    f = a.forcing
    if isinstance(f, GpForcing):
        if f.extra_noise is not None:
            check_array(f"{where}/gp/extra_noise", f.extra_noise, (m, n))
            if np.any(f.extra_noise < 0):
                raise ModelDamage(f"{where}/gp/extra_noise holds variances < 0")
        for d, fit in enumerate(f.dims):
            if fit.basis is not None and fit.basis_weights is not None:
                M = fit.basis[2]
                check_array(f"{where}/gp/basis_weights row {d}", fit.basis_weights, (M,))
        return
    lw = f.lwr
    check_array(f"{where}/lwr/centres", lw.centres, (None,))
    B = lw.centres.shape[0]
    check_array(f"{where}/lwr/widths", lw.widths, (B,), positive=True)
    check_array(f"{where}/lwr/weights", lw.weights, (B, n))


def _check_agent(a: AgentModel, n: int) -> None:
    where = f"/agents/{a.name}"
    for k in ("start", "goal", "v0"):
        check_array(f"{where}/{k}", getattr(a, k), (n,))
    _check_forcing(where, a)
    _check_table(f"{where}/predictor", a)
    if not a.demos:
        raise ModelDamage(f"{where}/demos holds no demonstration")
    for i, d in enumerate(a.demos):
        dg, T = f"{where}/demos/demo_{i}", d.t.shape[0]
        check_array(f"{dg}/t", d.t, (T,))
        for key in ("x", "xd", "xdd"):
            check_array(f"{dg}/{key}", getattr(d, key), (T, n), like=f"{dg}/t and start")
    if a.robot is not None:
        check_array(f"{where}/robot attribute base", np.asarray(a.robot.base), (6,))
        check_array(f"{where}/robot attribute tool", np.asarray(a.robot.tool), (3,))
        if a.robot.q_init is not None:
            check_array(f"{where}/robot attribute q_init", np.asarray(a.robot.q_init), (None,))


def check_model(team: TeamModel) -> None:
    """Every check of the module docstring on a model as read; ModelDamage at the first
    problem. The agents share their number of position dimensions n (the first agent's)."""
    if not team.agents:
        raise ModelDamage("/agents holds no agent")
    n = team.agents[0].n_dims
    if not 1 <= n <= 3:
        raise ModelDamage(f"/agents/{team.agents[0].name}/start has {n} values, expected 1..3")
    for a in team.agents:
        _check_agent(a, n)
    check_scalar("/team attribute dt", team.dt, positive=True)
    if team.duration is not None:
        check_scalar("/team attribute duration", team.duration, positive=True)
    check_scalar("/team attribute display_rate", team.display_rate, positive=True)
    check_scalar("/team attribute signal_rate", team.signal_rate, positive=True)
    check_scalar("/ik attribute tolerance", team.ik.tolerance, positive=True)
