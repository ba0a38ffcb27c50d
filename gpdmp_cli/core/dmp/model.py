"""A trained agent: its GP-DMP (or LWR-DMP), the demonstrations it learnt from, and the arm it
drives. The team around the agents is ``core.team.model``.

An agent's forcing term is either a ``GpForcing`` (one GP per output dimension, each with its
``DimFit``: hyperparameters, likelihood, method, basis, error estimate, convergence) or an
``LwrForcing`` (the LWR baseline), both in ``core.dmp.forcing``. What ``gpdmp train`` says about
a fit is rendered from these fields (``core.dmp.fit_notes.render_notes``); nothing is parsed
back from text.

Shapes: n position dims, m training samples, M_d sine features of dimension d.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gpdmp_cli.core.demos.demo import Demonstration
from gpdmp_cli.core.dmp.dmp import DmpParams
from gpdmp_cli.core.dmp.forcing import Diagnostic, GpForcing, LwrForcing
from gpdmp_cli.core.dmp.orientation import N_ROT, Orientation
from gpdmp_cli.core.gp.lwr import LwrModel
from gpdmp_cli.core.gp.phase_table import PhaseTable


@dataclass(frozen=True)
class RobotSpec:
    """The arm an agent drives: robot name, base [x, y, z, roll, pitch, yaw] in the world
    [m, rad], start configuration q_init [rad] (None: the robot's default), tool offset in the
    flange frame [m]."""

    robot: str
    base: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    q_init: tuple[float, ...] | None = None
    tool: tuple[float, ...] = (0.0, 0.0, 0.0)


class _GpValue:
    """A read-only attribute of :class:`AgentModel`: the (n,) per-dimension value ``name`` of
    its GP forcing term (a ``DimFit`` field, e.g. lengthscale [GP-input units]), NaN for an
    LWR agent."""

    def __init__(self, name: str) -> None:
        self.name = name

    def __get__(self, agent: AgentModel, owner: type | None = None) -> np.ndarray:
        return agent._gp(self.name)


@dataclass(frozen=True, eq=False)
class AgentModel:
    """A trained agent.

    start, goal, v0: (n,) demonstrated start, goal [position unit], initial velocity [unit/s].
    X: (m,) training log-phases; Y: (m, n) forcing targets (eq. (3)), unscaled.
    forcing: the trained forcing term (GP or LWR); table: its real-time predictor.
    demos: the processed demonstrations it was trained on (for metrics and plots).
    robot: the arm the agent drives, or None. virtual: (m,) bool, True for the virtual rest
    samples among X, Y (``core.dmp.dmp.rest_samples``), or None (none).
    orientation: the taught orientation's goal, start and initial rate (``core.dmp.orientation``)
    or None (a position-only agent). With it, the forcing term, X, Y and the table have
    n_state = n + 3 dimensions: the n positions, then the 3 rotation coordinates.
    The properties below read the forcing term (NaN for a GP quantity of an LWR agent).
    """

    name: str
    params: DmpParams
    start: np.ndarray
    goal: np.ndarray
    v0: np.ndarray
    X: np.ndarray
    Y: np.ndarray
    forcing: GpForcing | LwrForcing
    table: PhaseTable
    demos: tuple[Demonstration, ...]
    robot: RobotSpec | None = None
    virtual: np.ndarray | None = None
    orientation: Orientation | None = None

    @property
    def n_dims(self) -> int:
        """Position dimensions n."""
        return int(self.start.shape[0])

    @property
    def n_state(self) -> int:
        """Dimensions of the DMP's state: n, plus 3 rotation coordinates with an orientation."""
        return self.n_dims + (N_ROT if self.orientation is not None else 0)

    @property
    def duration(self) -> float:
        """Longest demonstration [s]."""
        return max(d.duration for d in self.demos)

    @property
    def regressor(self) -> str:
        return "gp" if isinstance(self.forcing, GpForcing) else "lwr"

    @property
    def input_kind(self) -> str:
        return self.forcing.input_kind if isinstance(self.forcing, GpForcing) else "log_phase"

    def _gp(self, name: str) -> np.ndarray:
        if isinstance(self.forcing, GpForcing):
            return self.forcing.per_dim(name)
        return np.full(self.n_state, np.nan)

    lengthscale = _GpValue("lengthscale")
    signal_std = _GpValue("signal_std")
    noise_std = _GpValue("noise_std")
    log_marginal_likelihood = _GpValue("log_marginal_likelihood")

    @property
    def fit_rmse(self) -> np.ndarray:
        f = self.forcing
        return f.per_dim("fit_rmse") if isinstance(f, GpForcing) else f.fit_rmse

    @property
    def lwr(self) -> LwrModel | None:
        return self.forcing.lwr if isinstance(self.forcing, LwrForcing) else None

    @property
    def extra_noise(self) -> np.ndarray | None:
        return self.forcing.extra_noise if isinstance(self.forcing, GpForcing) else None

    @property
    def gp_method(self) -> str:
        return self.forcing.method if isinstance(self.forcing, GpForcing) else "exact"

    @property
    def basis(self) -> tuple[tuple[float, float, int], ...] | None:
        """Per dimension (centre, half-width, M) of a reduced-rank posterior, or None."""
        f = self.forcing
        if not isinstance(f, GpForcing) or any(d.basis is None for d in f.dims):
            return None
        return tuple(d.basis for d in f.dims if d.basis is not None)

    @property
    def basis_weights(self) -> tuple[np.ndarray, ...] | None:
        """Per dimension the (M_d,) weights of a reduced-rank posterior's mean, or None."""
        f = self.forcing
        if not isinstance(f, GpForcing) or any(d.basis_weights is None for d in f.dims):
            return None
        return tuple(d.basis_weights for d in f.dims if d.basis_weights is not None)

    @property
    def diagnostics(self) -> tuple[Diagnostic, ...]:
        return self.forcing.diagnostics

    @property
    def recorded(self) -> np.ndarray:
        """(m,) bool: the recorded (not virtual) training samples among X, Y."""
        return np.ones(self.X.shape[0], bool) if self.virtual is None else ~self.virtual
