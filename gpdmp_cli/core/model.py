"""Trained models: one GP-DMP (or LWR-DMP) per agent, and the team around them.

Shapes: n position dims, m training samples, L links.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from gpdmp_cli.core.cooperation import Cooperation
from gpdmp_cli.core.demo import Demonstration
from gpdmp_cli.core.dmp import DmpParams
from gpdmp_cli.core.lwr import LwrModel
from gpdmp_cli.core.predictor import PhaseTable


@dataclass(frozen=True)
class RobotSpec:
    """The arm an agent drives: robot name, base [x, y, z, roll, pitch, yaw] in the world
    [m, rad], start configuration q_init [rad] (None: the robot's default), tool offset in the
    flange frame [m]."""

    robot: str
    base: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    q_init: tuple[float, ...] | None = None
    tool: tuple[float, ...] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class IkSettings:
    """orientation "hold" | "free"; tolerance [m]; max_iterations; on_unreachable "stop" |
    "continue"."""

    orientation: str = "hold"
    tolerance: float = 1e-5
    max_iterations: int = 50
    on_unreachable: str = "stop"


@dataclass(frozen=True, eq=False)
class AgentModel:
    """A trained agent.

    regressor: "gp" or "lwr"; input_kind: "log_phase" or "phase" (the GP's input).
    start, goal, v0: (n,) demonstrated start, goal [position unit], initial velocity [unit/s].
    X: (m,) training log-phases; Y: (m, n) forcing targets (eq. (3)), unscaled.
    lengthscale, signal_std, noise_std: (n,) GP hyperparameters (NaN for LWR), in the units of
        the GP input and of the targets.
    log_marginal_likelihood, fit_rmse: (n,) per dimension (LML NaN for LWR).
    table: the real-time predictor; lwr: the LWR weights (None for a GP).
    demos: the processed demonstrations it was trained on (for metrics and plots).
    notes: what was chosen for this agent (hyperparameter starts, bounds), as printable lines.
    extra_noise: (m, n) per-sample noise variances beyond noise_std^2 from the spread between
        several demonstrations (``core.noise``), or None (one demonstration).
    gp_method: "exact" or "hilbert" (``core.hilbert``), the posterior the table was built from.
    basis: per dimension (centre, half-width [GP-input units], M) of the reduced-rank GP's sine
        basis, or None (exact).
    basis_weights: per dimension the (M_d,) posterior mean weights of the sine features
        (mean(x) = sum_j w_j sin(j theta(x)) / sqrt(half-width), ``core.hilbert``), or None.
    """

    name: str
    regressor: str
    input_kind: str
    params: DmpParams
    start: np.ndarray
    goal: np.ndarray
    v0: np.ndarray
    X: np.ndarray
    Y: np.ndarray
    lengthscale: np.ndarray
    signal_std: np.ndarray
    noise_std: np.ndarray
    log_marginal_likelihood: np.ndarray
    fit_rmse: np.ndarray
    table: PhaseTable
    demos: tuple[Demonstration, ...]
    lwr: LwrModel | None = None
    notes: tuple[str, ...] = ()
    robot: RobotSpec | None = None
    extra_noise: np.ndarray | None = None
    gp_method: str = "exact"
    basis: tuple[tuple[float, float, int], ...] | None = None
    basis_weights: tuple[np.ndarray, ...] | None = None

    @property
    def n_dims(self) -> int:
        return int(self.start.shape[0])

    @property
    def duration(self) -> float:
        """Longest demonstration [s]."""
        return max(d.duration for d in self.demos)


@dataclass(frozen=True, eq=False)
class TeamModel:
    """All agents plus the team graph and cooperation settings.

    cooperation: default settings for replay (scheme can be overridden per replay).
    dt, duration: replay defaults from the config [s] (duration None: 1.5 x demonstration).
    ik, rerun, display_rate [Hz]: the robot replay's settings ([ik], [replay]).
    provenance: strings such as the demos file hash and the config text.
    """

    agents: tuple[AgentModel, ...]
    cooperation: Cooperation
    dt: float = 1e-3
    duration: float | None = None
    provenance: dict[str, str] = field(default_factory=dict)
    ik: IkSettings = field(default_factory=IkSettings)
    rerun: str = "auto"
    display_rate: float = 50.0

    @property
    def has_robots(self) -> bool:
        return any(a.robot is not None for a in self.agents)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(a.name for a in self.agents)

    def index(self, name: str) -> int:
        return self.names.index(name)
