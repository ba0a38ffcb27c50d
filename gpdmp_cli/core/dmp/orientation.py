"""The orientation DMP: a taught rotation as three rotation coordinates on the position DMP.

gpdmp writes the tool's orientation R(t) in coordinates relative to its goal G, in the world
frame ([Koutras2019]: the logarithm of the rotation still to go, as the DMP's state):

    e(t) = log(R(t) G^T)          (3,) [rad], the rotation vector that turns G into R(t)
    R(t) = exp(e(t)) G

and then learns and replays e exactly as a position dimension: eqs. (1)-(3) and the rollout's
eqs. (4)-(6) hold for e with the goal 0 (e = 0 is R = G), one forcing term per coordinate fitted
by the same GP machinery, on the agent's one phase. Proposition 1 of the paper (x -> g once
f -> 0 and s -> 0) therefore holds for e -> 0, that is R -> G: the convergence to the goal
orientation is the position DMP's, from any start, for any new goal (``--goal`` with a
quaternion starts from e(0) = log(R(0) G'^T)). exp is smooth everywhere, so a replay may pass
|e| = π without a jump; only *recorded* rotations are converted with the logarithm, whose
branch is cut at |e| = π (a turn of 180° from the goal). The series is unwrapped across it
from its end, where it reaches its goal (e = 0), backwards (the branch nearest the next
sample: e - 2π e / |e|), and a taught turn that comes within
CUT_WARNING of the cut is warned about: there, the noise of a recording decides which way round
the tool turns.

Knowledge: an agent's sigma_hat (``core.team.cooperation``) is the mean over all its n + 3
dimensions of each one's predictive std normalised by its own sigma_n and sigma_f, so metres
and radians are combined as fractions of what each dimension can know (0: as certain as the
data allow, 1: the prior); an agent taught its path but not its turn is half-uncertain.

Derivatives of e come from the same route as the positions': the fitted smoother (its
posterior std of e, e', e'' weighs the targets) when the positions took it, else central
differences; never the quaternions' own differences.

[Koutras2019] L. Koutras, Z. Doulgeri, "A correct formulation for the orientation dynamic
movement primitives for robot control in the Cartesian space", CoRL 2019.

Shapes: T samples; quaternions (w, x, y, z) (``core.demos.quaternion``).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from gpdmp_cli.core.demos.demo import Demonstration
from gpdmp_cli.core.demos.filters import differentiate
from gpdmp_cli.core.demos.quaternion import (
    conjugate,
    exp_map,
    log_map,
    multiply,
    normalised,
    sign_continuous,
)
from gpdmp_cli.core.demos.smoothing import smooth_derivatives
from gpdmp_cli.errors import GpdmpWarning

#: The number of rotation coordinates an agent with orientation adds to its state.
N_ROT = 3
#: A taught orientation this close to 180° from its goal is warned about (the cut of the log).
CUT_WARNING = math.radians(150.0)


@dataclass(frozen=True, eq=False)
class Orientation:
    """The orientation part of a trained agent. frame (4,): the rotation F the coordinates
    are about (the mean of the demonstrations' last recorded orientations), e = log(R F^T);
    goal_coordinates, start_coordinates (3,) [rad]: the trained e at the end and the start
    (the means of the smoothed coordinates, as unwrapped: the DMP's goal and start, as a
    position agent's goal and start are its smoothed ends); goal, start (4,): those
    orientations, exp(e) F; rate0 (3,) [rad/s]: the mean e' at the first samples (as v0 is
    the positions'). A replay starts on the branch of the log nearest start_coordinates, so a
    taught turn of more than 180° is replayed the way it was taught."""

    goal: np.ndarray
    start: np.ndarray
    rate0: np.ndarray
    start_coordinates: np.ndarray | None = None
    frame: np.ndarray | None = None
    goal_coordinates: np.ndarray | None = None

    @property
    def about(self) -> np.ndarray:
        """The frame F (4,) (the goal for a record without one)."""
        return self.goal if self.frame is None else self.frame

    @property
    def goal_e(self) -> np.ndarray:
        """The goal's coordinates about ``about`` (3,) [rad]."""
        return np.zeros(N_ROT) if self.goal_coordinates is None else self.goal_coordinates


def start_coordinates(start: np.ndarray, goal: np.ndarray, near: np.ndarray | None) -> np.ndarray:
    """e (3,) of the start orientation (4,) about the goal (4,): of the branches e - 2πk e/|e|
    (k = -1, 0, 1) the one nearest ``near`` (3,) (None: the principal one)."""
    e = coordinates(np.asarray(start, dtype=float)[None], goal)[0]
    th = float(np.linalg.norm(e))
    if near is None or th < 1e-12:
        return e
    u = e / th
    options = [u * (th + 2.0 * math.pi * k) for k in (-1, 0, 1)]
    return min(options, key=lambda o: float(np.sum((o - near) ** 2)))


def coordinates(quat: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """Rotation coordinates e (T, 3) [rad] = log(R G^T) of unit quaternions quat (T, 4) about
    the goal (4,), unwrapped across the cut |e| = π from the last sample backwards (module
    docstring): a series that ends at its goal ends at e = 0."""
    e = log_map(multiply(np.asarray(quat, dtype=float), conjugate(goal)[None, :]))
    th = np.linalg.norm(e, axis=1)
    # unwrap from the end backwards (the goal's e = 0 is the anchor the DMP converges to): of
    # e and e - 2π e/|e|, the one nearer the next sample (only far from 0 can the other
    # branch be nearer)
    for k in np.flatnonzero(th > 0.5 * math.pi)[::-1]:
        if k == e.shape[0] - 1:
            continue
        other = e[k] * (1.0 - 2.0 * math.pi / th[k])
        if np.sum((other - e[k + 1]) ** 2) < np.sum((e[k] - e[k + 1]) ** 2):
            e[k] = other
    return e


def quaternions(e: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """Unit quaternions (..., 4) of the rotation coordinates e (..., 3) [rad] about goal (4,):
    exp(e) G, sign-continuous along the first axis when e is a series."""
    q = multiply(exp_map(e), np.broadcast_to(goal, (*np.shape(e)[:-1], 4)))
    return sign_continuous(q) if q.ndim == 2 else q


def mean_quaternion(qs: Sequence[np.ndarray]) -> np.ndarray:
    """The mean rotation (4,) of unit quaternions (each (4,)): the principal eigenvector of
    sum q q^T (Markley et al., J. Guidance 30(4), 2007), which does not depend on their signs."""
    Q = np.stack([np.asarray(q, dtype=float) for q in qs])
    w, v = np.linalg.eigh(Q.T @ Q)
    q = v[:, int(np.argmax(w))]
    return normalised(q if q[0] >= 0 else -q)


def rotation_demo(d: Demonstration, goal: np.ndarray | None = None) -> Demonstration:
    """The demonstration's orientation as a 3-D demonstration of rotation coordinates: x = e
    [rad] about ``goal`` (default its own last recorded orientation), e', e'' [rad/s, rad/s²]
    by the positions' route (module docstring), the same times and training mask."""
    q = d.quat_recorded if d.quat_recorded is not None else d.quat
    if q is None:
        raise ValueError(f"{d.source}: the demonstration has no orientation")
    g = q[-1] if goal is None else goal
    e = coordinates(q, g)
    angle = float(np.max(np.linalg.norm(e, axis=1)))
    if angle > CUT_WARNING:
        warnings.warn(
            f"{d.source}: the taught orientation turns {math.degrees(angle):.0f}° away from "
            f"its goal (more than {math.degrees(CUT_WARNING):.0f}°, near the 180° where the "
            "rotation's way round is ambiguous); the turn is learnt the way it was recorded, "
            "but a new goal orientation may make the tool turn the other way round",
            GpdmpWarning,
            stacklevel=2,
        )
    std = scale = noise = None
    if d.deriv_std is not None and d.t.shape[0] >= 8:
        sm = smooth_derivatives(d.t, e, d.source)
        es, ed, edd, std, scale, noise = sm.x, sm.xd, sm.xdd, sm.std, sm.time_scale, sm.noise_std
    else:
        es = e
        ed, edd = differentiate(d.t, e)
    return Demonstration(
        t=d.t, x=es, xd=ed, xdd=edd, mask=d.mask, force=None, source=d.source,
        noise_std=noise, deriv_std=std, time_scale=scale, x_recorded=e,
    )  # fmt: skip


def with_rotation(d: Demonstration, r: Demonstration) -> Demonstration:
    """One demonstration of position and rotation coordinates: x = [x, e] (T, n + 3), the
    same for x', x'' and the smoother's std (when both have one); for training only."""

    def cat(a: np.ndarray | None, b: np.ndarray | None, axis: int = 1) -> np.ndarray | None:
        return None if a is None or b is None else np.concatenate([a, b], axis=axis)

    return Demonstration(
        t=d.t, x=np.concatenate([d.x, r.x], axis=1), xd=np.concatenate([d.xd, r.xd], axis=1),
        xdd=np.concatenate([d.xdd, r.xdd], axis=1), mask=d.mask, force=d.force,
        source=d.source, noise_std=cat(d.noise_std, r.noise_std, 0),
        deriv_std=cat(d.deriv_std, r.deriv_std), time_scale=cat(d.time_scale, r.time_scale, 0),
    )  # fmt: skip
