"""What a simulated arm's sensors record: external joint torques, encoder angles, forces.

The joint torque sensors of a KUKA LWR 4+ or iiwa report the external torques the tool force
F (T, 3) [N, world] causes, in statics (the model :mod:`gpdmp_cli.robot.force` inverts)::

    tau_ext,k = J_p(q_k)^T F_k + b + n_k     [N m],   n_k,j ~ N(0, sigma_j^2) i.i.d.

J_p (T, 3, nq) [m/rad]: the position rows of the tool-frame Jacobian (LOCAL_WORLD_ALIGNED,
``gpdmp_cli.robot.force.tool_jacobians``); b (nq,) [N m]: a constant sensor bias.

A sensor of resolution delta (an encoder: delta = 2^-24 rad; a force-torque sensor) reads a
value with Gaussian noise of std s, rounded to a multiple of delta::

    x_k = round((x_true,k + n_k) / delta) delta,   n_k ~ N(0, s^2) i.i.d. per component
"""

from __future__ import annotations

import numpy as np


def external_torques(
    jp: np.ndarray,
    force: np.ndarray,
    rng: np.random.Generator,
    sigma: float | np.ndarray,
    bias: float | np.ndarray = 0.0,
) -> np.ndarray:
    """tau_ext (T, nq) [N m] from J_p jp (T, 3, nq) [m/rad] and the tool force (T, 3) [N]:
    noise std sigma [N m] (scalar or (nq,)), bias [N m] (scalar or (nq,)). Draws the noise,
    (T, nq) standard normals, from ``rng``."""
    noise = rng.standard_normal((jp.shape[0], jp.shape[2])) * np.asarray(sigma, dtype=float)
    tau: np.ndarray = np.einsum("kij,ki->kj", jp, force) + np.asarray(bias, dtype=float) + noise
    return tau


def quantise(x: np.ndarray, resolution: float) -> np.ndarray:
    """x rounded to the nearest multiple of resolution (> 0), elementwise."""
    if not resolution > 0:
        raise ValueError(f"resolution must be > 0, got {resolution}")
    out: np.ndarray = np.round(x / resolution) * resolution
    return out


def read_sensor(
    x_true: np.ndarray, rng: np.random.Generator, noise: float, resolution: float
) -> np.ndarray:
    """What a sensor of the given resolution reads of x_true (any shape): noise std ``noise``
    (same unit), i.i.d. per element, drawn from ``rng``; then :func:`quantise`."""
    return quantise(x_true + rng.normal(0.0, noise, x_true.shape), resolution)
