"""How to train one agent (``TrainSettings``) and the choices its fields take: what the config
reads and ``core.dmp.train`` uses, kept apart from the training code so that reading a config
(``gpdmp replay --config``) imports neither it nor scipy."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

from gpdmp_cli.core.choices import check_choice
from gpdmp_cli.core.gp.hyper import HYPER_NAMES
from gpdmp_cli.core.gp.limits import MAX_BASIS
from gpdmp_cli.errors import FitError

__all__ = ["EXACT_MAX", "GP_METHODS", "INPUTS", "REGRESSORS", "TrainSettings"]

#: Default of ``[gp] exact_max``: with method "auto", larger m per dimension gets the
#: reduced-rank posterior (an exact posterior at m = 2 000 costs ~1 s per dimension).
EXACT_MAX = 2_000
GP_METHODS = ("auto", "exact", "hilbert")
REGRESSORS = ("gp", "lwr")
INPUTS = ("log_phase", "phase")


@dataclass(frozen=True)
class TrainSettings:
    """How to train one agent (``config`` builds it from ``[gp]`` and ``[lwr]``).

    regressor: "gp" | "lwr"; input_kind: "log_phase" | "phase" (the GP's input); hyper: per
    hyperparameter name one value or one per dimension (None: derived from the data); bounds:
    per name (low, high) (None: derived); optimize: the names fitted by maximum likelihood;
    restarts: extra random starts; method: "auto" | "exact" | "hilbert"; exact_max: the
    largest m of an exact posterior under "auto"; max_basis: the most sine features of the
    reduced-rank GP; n_basis: LWR basis functions (None: derived); rest_after_end: train on
    virtual rest samples after each demonstration's end as well (``core.dmp.dmp.training_set``)."""

    regressor: str = "gp"
    input_kind: str = "log_phase"
    hyper: Mapping[str, tuple[float, ...] | None] = field(default_factory=dict)
    bounds: Mapping[str, tuple[float, float] | None] = field(default_factory=dict)
    optimize: frozenset[str] = frozenset(HYPER_NAMES)
    restarts: int = 2
    method: str = "auto"
    exact_max: int = EXACT_MAX
    max_basis: int = MAX_BASIS
    n_basis: int | None = None
    rest_after_end: bool = False

    def __post_init__(self) -> None:
        check_choice(self.regressor, REGRESSORS, "regressor", FitError)
        check_choice(self.input_kind, INPUTS, "input", FitError)
        check_choice(self.method, GP_METHODS, "method", FitError)
