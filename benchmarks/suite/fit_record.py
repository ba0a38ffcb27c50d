"""What a fit worker reads from a trained model's fit record: ``model.forcing``, a
``core.dmp.forcing.GpForcing`` with one ``DimFit`` per output dimension. The fields are read, not
the notes ``core.dmp.fit_notes`` renders from them; each reader takes the dimensions whose notes
carry that quantity (``_dim_notes``), so the JSON lists keep their meaning and length."""

from __future__ import annotations

from typing import Any


def gp_dims(model) -> tuple:
    """The DimFit records of an AgentModel (one per output dim; none for an LWR model)."""
    from gpdmp_cli.core.dmp.forcing import GpForcing

    f = model.forcing
    return f.dims if isinstance(f, GpForcing) else ()


def is_reduced_rank(fit) -> bool:
    """A DimFit whose posterior is the reduced-rank GP on a recorded basis (centre, half-width,
    M): the dimensions with an error estimate."""
    return fit.method == "hilbert" and fit.basis is not None


def error_estimates(model) -> list[tuple[float, float]]:
    """(error_mean, error_std) [signal_std] of each reduced-rank dimension: the posterior
    against a second basis (``DimFit.error_mean`` / ``error_std``); [] for exact posteriors."""
    return [(float(f.error_mean), float(f.error_std)) for f in gp_dims(model)
            if is_reduced_rank(f)]  # fmt: skip


def search_likelihoods(model) -> list[dict[str, Any]]:
    """{"lml_reduced_rank": DimFit.search_lml [nats], "M": DimFit.search_basis_size} of each
    exact-posterior dimension whose optimised hyperparameters were searched on the
    reduced-rank likelihood (method "auto" at m <= exact_max); [] otherwise."""
    return [
        {"lml_reduced_rank": float(f.search_lml), "M": f.search_basis_size}
        for f in gp_dims(model)
        if not is_reduced_rank(f) and f.search_lml is not None and f.optimized
    ]
