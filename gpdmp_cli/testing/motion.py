"""How a simulated arm moves: joint trajectories q (T, nq) [rad] of a guided arm.

Three movements, each a pure function of its arguments:

- :func:`joint_sweep`: every joint moves from ``q_neutral`` by a fixed offset along the
  minimum-jerk profile [Flash1985] (T. Flash, N. Hogan, "The coordination of arm movements: an
  experimentally confirmed mathematical model", J. Neurosci. 5(7), 1985)

      sigma(s) = 10 s^3 - 15 s^4 + 6 s^5,   s = clip((t - t_a) / (t_b - t_a), 0, 1),
      q(t)     = q_neutral + sigma dq + sin(pi sigma) b,

  with dq_j = 0.4 cos(1.3 j) rad and a bump b_j = 0.15 sin(0.7 j + 0.5) rad on the way (a
  movement of every joint, idle before t_a and after t_b; any robot, no IK);
- :func:`follow_tool_path`: the tool point follows a given path p (T, 3) [m, world] by
  damped-least-squares IK (``gpdmp_cli.robot.solve_trajectory``), holding the orientation of
  the start configuration, which is solved from ``q_neutral`` (tool pointing as there);
- :func:`follow_tool_pose`: the tool frame follows given poses (p (T, 3) [m], R (T, 3, 3)),
  position and rotation per sample, by the same IK (``R_world``), from a given start.
"""

from __future__ import annotations

import numpy as np

from gpdmp_cli.errors import IKError
from gpdmp_cli.robot import IKResult, RobotModel, solve_point, solve_trajectory

SWEEP = 0.4  # [rad] amplitude of the joint offsets dq_j = SWEEP cos(1.3 j)
BUMP = 0.15  # [rad] amplitude of the bump b_j = BUMP sin(0.7 j + 0.5)


def min_jerk(s: np.ndarray) -> np.ndarray:
    """sigma(s) = 10 s^3 - 15 s^4 + 6 s^5 of s (T,) clipped to [0, 1]: 0 -> 1 with zero
    velocity and acceleration at both ends."""
    s = np.clip(s, 0.0, 1.0)
    out: np.ndarray = s**3 * (10.0 - 15.0 * s + 6.0 * s**2)
    return out


def reach_path(t: np.ndarray, duration: float) -> np.ndarray:
    """(T, 3) [m] a point-to-point reach over ``duration`` [s] at times t (T,) [s]: 0.3 m
    forward along x, a 0.1 m swing sideways (y) and a 0.15 m lift (z), each along the
    minimum-jerk profile, at rest at both ends (and constant outside [0, duration])."""
    s = min_jerk(np.asarray(t, dtype=np.float64) / duration)
    return np.stack([0.3 * s, 0.1 * np.sin(np.pi * s) ** 2, 0.15 * np.sin(np.pi * s)], axis=1)


def joint_sweep(robot: RobotModel, t: np.ndarray, move: tuple[float, float]) -> np.ndarray:
    """q (T, nq) [rad] at times t (T,) [s]: the minimum-jerk sweep of the module docstring,
    moving in move = (t_a, t_b) [s], t_a < t_b."""
    t_a, t_b = move
    if not t_b > t_a:
        raise ValueError(f"move must be (start, end) with end > start, got {move}")
    sigma = min_jerk((t - t_a) / (t_b - t_a))
    j = np.arange(robot.nq)
    dq = SWEEP * np.cos(j * 1.3)
    bump = BUMP * np.sin(j * 0.7 + 0.5)
    q: np.ndarray = robot.q_neutral + sigma[:, None] * dq + np.sin(np.pi * sigma)[:, None] * bump
    return q


def follow_tool_path(robot: RobotModel, p_world: np.ndarray, dt: float, what: str) -> np.ndarray:
    """q (T, nq) [rad] whose tool point follows p_world (T, 3) [m, world] sampled every dt [s].

    The start configuration is solved from ``robot.q_neutral``; the trajectory holds its tool
    orientation (IK tolerance 1e-5 m). what: the path's name for the error message. Raises
    IKError when the start or any sample is not reached.
    """
    q0, residual, ok = solve_point(robot, p_world[0], robot.q_neutral)
    if not ok:
        raise IKError(
            f"{what}: the start point {np.round(p_world[0], 4).tolist()} m is out of reach of "
            f"{robot.name} (residual {residual:.3g} m); move the path or the robot's base"
        )
    ik = solve_trajectory(robot, p_world, q0, dt=dt)
    _require_converged(ik, what)
    return ik.q


def follow_tool_pose(
    robot: RobotModel,
    p_world: np.ndarray,
    R_world: np.ndarray,
    q_start: np.ndarray,
    dt: float,
    what: str,
) -> np.ndarray:
    """q (T, nq) [rad] whose tool frame follows the poses (p_world (T, 3) [m], R_world (T, 3, 3)
    [world]) sampled every dt [s], from q_start (nq,) [rad] (a configuration at or near the
    first pose). IK tolerances 1e-5 m and 1e-4 rad (``solve_trajectory``'s defaults), with
    two Gauss-Newton steps at every sample (min_iter = 2): the second squares the first's
    error, so the tool meets its poses to ~1e-14 m and ~1e-13 rad, a ground truth that holds
    rigid relations (two tools on one object) to rounding. what: the path's name for the error
    message. Raises IKError when a sample is not reached."""
    ik = solve_trajectory(robot, p_world, q_start, dt=dt, R_world=R_world, min_iter=2)
    _require_converged(ik, what, rotations=True)
    return ik.q


def _require_converged(ik: IKResult, what: str, rotations: bool = False) -> None:
    """IKError naming the path, the missed samples and the worst one (with ``rotations`` also
    the worst angle from the target rotation), unless every sample converged."""
    if ik.converged.all():
        return
    k = int(np.argmax(ik.residual))
    worst = f"worst {ik.residual[k]:.3g} m at sample {k}"
    if rotations:
        j = int(np.argmax(np.nan_to_num(ik.orientation_error)))
        worst += f", {ik.orientation_error[j]:.3g} rad at sample {j}"
    raise IKError(
        f"{what}: the IK misses {int((~ik.converged).sum())} of {ik.converged.size} "
        f"samples ({worst}); move the path or the base"
    )
