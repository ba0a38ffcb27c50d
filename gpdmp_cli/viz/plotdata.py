"""The numbers behind the figures of :mod:`gpdmp_cli.viz.figures`, without matplotlib.

Forcing-term curves over the log-phase (Fig. 1 of [Fanger2016]), the kappa surface of eq. (16)
(Fig. 3), the plane of a spatial plot (Figs. 5, 9), the pose links' errors, legend labels of
replays, and the thinning of long signals for drawing (the metrics table is
``viz.metrics_table``'s). Shapes: q query points, n output dims, T samples, m training samples,
N agents, L links.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from gpdmp_cli.core.dmp.forcing import GpForcing
from gpdmp_cli.core.dmp.model import AgentModel
from gpdmp_cli.core.dmp.train import still_dims
from gpdmp_cli.core.gp.lwr import fit_lwr
from gpdmp_cli.core.team.cooperation import Cooperation, gains, normalised_sigma
from gpdmp_cli.core.team.team_metrics import pose_errors
from gpdmp_cli.errors import ConfigError, ModelFileError

if TYPE_CHECKING:  # plain-array containers; no file access here
    from gpdmp_cli.io.replay_file import AgentTrack, ReplayData

DIM_NAMES = "xyz"
PLANES = ("xy", "yx", "xz", "zx", "yz", "zy", "3d")
#: Lines longer than this are thinned for drawing (min/max per bucket; see thin_indices).
MAX_LINE_POINTS = 20_000


def thin_indices(y: np.ndarray, max_points: int = MAX_LINE_POINTS) -> np.ndarray:
    """Indices of the samples of y (T,) or (T, k) to draw: all of them when T <= max_points,
    else first, last and the min and max of every column in each of ~max_points/2 buckets, so
    that peaks survive (an envelope-preserving decimation). Sorted, unique."""
    y = np.asarray(y, dtype=float)
    T = y.shape[0]
    if T <= max_points:
        return np.arange(T)
    cols = y.reshape(T, -1)
    b = math.ceil(T / max(max_points // (2 * cols.shape[1]), 1))
    n_b = math.ceil(T / b)
    pad = n_b * b - T
    keep = [np.array([0, T - 1])]
    for col in cols.T:
        v = np.concatenate([col, np.full(pad, col[-1])]).reshape(n_b, b)
        v = np.where(np.isnan(v), 0.0, v)
        base = np.arange(n_b) * b
        keep += [base + np.argmin(v, axis=1), base + np.argmax(v, axis=1)]
    return np.unique(np.clip(np.concatenate(keep), 0, T - 1))


@dataclass(frozen=True, eq=False)
class ForcingCurves:
    """One agent's forcing term over the log-phase s~ = ln s.

    log_phase: (q,) grid; mean, std: (q, n) predictor mean f(s~) (eq. (9)) and predictive std
    sqrt(V + sigma_n^2) (eq. (10) plus noise; None for LWR); lwr: (q, n) an LWR fit on the same
    targets, or None. X: (m,) training log-phases; Y: (m, n) forcing targets (eq. (3)).
    n_position: how many of the n dims are positions (the rest: an orientation's rotation
    coordinates e_x, e_y, e_z, ``core.dmp.orientation``); None: all of them. still: (n,) per
    dim the range of its demonstrated positions [position unit] when it does not move
    (``core.dmp.train.still_dims``: not fitted, f = 0, its targets are noise), else None;
    () when unknown.
    """

    name: str
    regressor: str
    log_phase: np.ndarray
    mean: np.ndarray
    std: np.ndarray | None
    lwr: np.ndarray | None
    X: np.ndarray
    Y: np.ndarray
    n_position: int | None = None
    still: tuple[float | None, ...] = ()

    def still_range(self, d: int) -> float | None:
        """The range of dim d's positions when it does not move, else None."""
        return self.still[d] if d < len(self.still) else None

    def dim_name(self, d: int) -> str:
        """The name of output dim d: x, y, z for a position, e_x, e_y, e_z for a rotation."""
        n = self.Y.shape[1] if self.n_position is None else self.n_position
        return DIM_NAMES[d] if d < n else f"e_{DIM_NAMES[d - n]} (rotation)"


def forcing_curves(agent: AgentModel, lwr: bool = False, n_points: int = 2000) -> ForcingCurves:
    """The agent's trained forcing term on a log-phase grid covering its data.

    The grid reaches a quarter of the data span below the data (where f returns to the zero
    prior, Proposition 1) and ends at ln s0 (replays start at s0 and s only decays, so the
    phase axis ends at s0 = 1). The curve is the predictor table the replay evaluates
    (``PhaseTable.evaluate``); with ``lwr`` an LWR baseline is fitted (``core.gp.lwr.fit_lwr``)
    on the model's X, Y. The dims that do not move are those the training left unfitted (a
    GP's ``DimFit.still_range``), for LWR those of ``core.dmp.train.still_dims``.
    """
    X = agent.X
    top = max(float(X.max()), math.log(agent.params.s0))
    span = max(top - float(X.min()), 1e-6)
    grid = np.linspace(float(X.min()) - 0.25 * span, top, n_points)
    mean, std = agent.table.evaluate(grid)
    baseline = fit_lwr(X, agent.Y).evaluate(grid)[0] if lwr else None
    if isinstance(agent.forcing, GpForcing):
        still = tuple(d.still_range for d in agent.forcing.dims)
    else:
        moves, ranges = still_dims(agent.demos)
        still = tuple(float(r) if s else None for s, r in zip(moves, ranges, strict=True))
    return ForcingCurves(
        agent.name, agent.regressor, grid, mean, std, baseline, X, agent.Y, agent.n_dims,
        still,
    )  # fmt: skip


def kappa_grid(kappa_max: float = 1.0, n: int = 201) -> tuple[np.ndarray, np.ndarray]:
    """kappa_i of eq. (16) for two agents over sigma_i, sigma_j in [0, 1].

    The stds are normalised with sigma_n = 0 and sigma_f = 1 (so sigma_hat = sigma), then the
    gains come from ``core.team.cooperation.gains`` with the dynamic scheme (equal shares where both
    are ~0). Returns sigma (n,) and K (n, n) with K[j, i] = kappa_i(sigma_i = sigma[i],
    sigma_j = sigma[j]) (rows: sigma_j, as an image with sigma_i on the horizontal axis).
    """
    if not (math.isfinite(kappa_max) and kappa_max > 0):
        raise ConfigError(f"--kappa-max must be a number > 0, got {kappa_max}")
    coop = Cooperation(
        n_agents=2,
        links=np.array([[0, 1]]),
        distance=np.array([1.0]),
        weight=np.array([1.0]),
        scheme="dynamic",
        kappa_max=kappa_max,
    )
    sigma = np.linspace(0.0, 1.0, n)
    zero, one = np.zeros(1), np.ones(1)
    K = np.empty((n, n))
    for j, s_j in enumerate(sigma):
        for i, s_i in enumerate(sigma):
            s_hat = normalised_sigma(np.array([[s_i], [s_j]]), zero, one)
            K[j, i] = gains(s_hat, coop)[0][0]
    return sigma, K


def plane_axes(plane: str | None, motion: np.ndarray) -> tuple[int, ...]:
    """Dimension indices of a spatial plot: (horizontal, vertical) or (0, 1, 2) for "3d".

    plane: one of PLANES or None for the two dimensions the agents move the most in (largest
    per-agent range ``motion`` (n,), in index order). ConfigError for 1-D data or a plane the
    data do not have.
    """
    n = motion.shape[0]
    if n < 2:
        raise ConfigError(
            "the positions are 1-D: a spatial path plot needs 2-D or 3-D positions; "
            "use `gpdmp plot reproduction` for x over time"
        )
    if plane is None:
        return tuple(sorted(int(k) for k in np.argsort(-motion, kind="stable")[:2]))
    if plane not in PLANES:
        raise ConfigError(f"--plane must be one of {list(PLANES)}, got {plane!r}")
    if plane == "3d":
        if n != 3:
            raise ConfigError(f"--plane 3d needs 3-D positions, the replay has {n}-D; use xy")
        return (0, 1, 2)
    axes = tuple(DIM_NAMES.index(c) for c in plane)
    if max(axes) >= n:
        raise ConfigError(
            f"--plane {plane} needs a {DIM_NAMES[max(axes)]} coordinate, the replay has {n}-D "
            f"positions ({', '.join(DIM_NAMES[:n])}); use xy"
        )
    return axes


def error_unit(unit: str) -> tuple[str, float]:
    """(unit, factor): errors of positions in ``unit`` are shown in mm (factor 1000) when it
    is "m" (a team of arms: sub-millimetre errors in metres need seven digits), else in it."""
    return ("mm", 1e3) if unit == "m" else (unit, 1.0)


def reached_quat(track: AgentTrack) -> np.ndarray:
    """(T, 4) the orientation an agent reached: an arm's from the forward kinematics of its
    joints (quat_tool), else the reproduced one; ConfigError without orientation."""
    q = track.quat_tool if track.quat_tool is not None else track.quat
    if q is None:
        raise ConfigError(f"agent {track.name!r} has no orientation")
    return q


@dataclass(frozen=True, eq=False)
class PoseErrors:
    """A replay's pose links' errors over time: position (T, L) in ``length_unit`` and
    rotation (T, L) [deg] (NaN for the links that are not pose links, pose_link (L,) False)."""

    pose_link: np.ndarray
    position: np.ndarray
    rotation: np.ndarray
    length_unit: str


def pose_link_errors(run: ReplayData, coop: Cooperation, unit: str) -> PoseErrors:
    """The relative position and rotation errors of the pose links of ``run`` on its reached
    poses (``AgentTrack.position``, ``reached_quat``), the relative poses taken from the model's
    cooperation ``coop`` (the replay file has its links, not the poses); positions in ``unit``,
    shown in mm when it is "m"."""
    L = run.links.shape[0]
    if coop.links.shape != run.links.shape or not np.array_equal(coop.links, run.links):
        raise ModelFileError(
            f"{run.path} has links {run.links.tolist()}, its model {coop.links.tolist()}; pass "
            "the model the replay was made from (--model)"
        )
    pose_link = np.array([k == "pose" for k in coop.kinds], dtype=bool)
    T = run.t.shape[0]
    position, rotation = np.full((T, L), np.nan), np.full((T, L), np.nan)
    if pose_link.any():
        x = np.stack([a.position for a in run.agents], axis=1)
        quat = np.stack([reached_quat(a) for a in run.agents], axis=1)
        position, rotation = pose_errors(x, quat, coop)
    shown, scale = error_unit(unit)
    return PoseErrors(pose_link, scale * position, rotation, shown)


def run_labels(
    schemes: Sequence[str], stems: Sequence[str], regressors: Sequence[str | None] | None = None
) -> list[str]:
    """Legend labels of replays: the cooperation scheme; where two replays share it, the
    regressor (GP / LWR) of their models if that tells them apart, else the file name."""
    labels = list(schemes)
    if len(set(labels)) == len(labels):
        return labels
    if regressors is not None and all(r is not None for r in regressors):
        with_reg = [f"{s}, {str(r).upper()}" for s, r in zip(schemes, regressors, strict=True)]
        if len(set(with_reg)) == len(with_reg):
            return with_reg
    return [f"{s} ({stem})" for s, stem in zip(schemes, stems, strict=True)]


def tilt_max(m: dict[str, Any]) -> float | None:
    """The largest tilt [deg] of the links that are not pose links (a pose link's object turns
    as taught: its angle to the start's offset is no error); the team's for older files."""
    links = m.get("links")
    if links is None:
        return m.get("tilt_max_deg")
    tilts = [lk["tilt_max_deg"] for lk in links
             if lk.get("formation") != "pose" and lk.get("tilt_max_deg") is not None]  # fmt: skip
    return max(tilts) if tilts else None
