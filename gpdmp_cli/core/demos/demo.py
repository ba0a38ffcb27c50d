"""The processed demonstration: what ``gpdmp record`` produces and ``gpdmp train`` consumes.

Shapes: T samples, n position dimensions, k force components.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gpdmp_cli.errors import RecordingError

#: |norm - 1| of a stored unit quaternion: normalised in float64 it is ~1e-16; 1e-9 refuses
#: anything edited or damaged, never rounding.
UNIT = 1e-9


class TimedPositions:
    """What every container of sampled positions has: times t (T,) [s] and positions x (T, n);
    its number of position dimensions and its time span."""

    t: np.ndarray
    x: np.ndarray

    @property
    def n_dims(self) -> int:
        return int(self.x.shape[1])

    @property
    def duration(self) -> float:
        """Time span t[-1] - t[0] [s]."""
        return float(self.t[-1] - self.t[0])


@dataclass(frozen=True, eq=False)
class Demonstration(TimedPositions):
    """One processed demonstration of one agent.

    t: (T,) sample times [s], starting at 0, strictly increasing.
    x, xd, xdd: (T, n) position [m or the recording's unit], velocity [unit/s], acceleration
        [unit/s^2] after downsampling, smoothing and differentiation.
    mask: (T,) bool, True for training samples (the force filter kept them).
    force: (T, k) force [N] as resampled, or None when the recording had no force columns.
    source: where it came from (a file path), for messages and provenance.
    noise_std: (n,) the recording's fitted noise std [unit] (derivative "auto"), or None.
    smoothing_residual: (n,) RMS of the smoothed minus the recorded positions [unit], or None.
    deriv_std: (T, n, 3) posterior std of x, xd, xdd of the "auto" smoother, or None.
    time_scale: (n,) the smoother's resolution [s] (``core.demos.smoothing``), or None.
    x_recorded: (T, n) the positions as recorded [unit] (after the forward kinematics of a
        joint-space log and the resampling, before any smoothing; the same samples as x), or
        None (files written before gpdmp kept them).
    quat: (T, 4) the tool's orientation that trains: unit quaternions (w, x, y, z) of the tool
        frame in the world (``core.demos.quaternion``), sign-continuous, resampled with the
        positions (for now the recorded ones, unsmoothed), or None: a position-only agent.
    quat_recorded: (T, 4) the orientation as recorded (the forward kinematics of a joint-space
        log or the file's quaternions, normalised, sign-continuous and resampled, before any
        smoothing; the same samples as quat), or None.
    """

    t: np.ndarray
    x: np.ndarray
    xd: np.ndarray
    xdd: np.ndarray
    mask: np.ndarray
    force: np.ndarray | None = None
    source: str = ""
    noise_std: np.ndarray | None = None
    smoothing_residual: np.ndarray | None = None
    deriv_std: np.ndarray | None = None
    time_scale: np.ndarray | None = None
    x_recorded: np.ndarray | None = None
    quat: np.ndarray | None = None
    quat_recorded: np.ndarray | None = None

    def __post_init__(self) -> None:
        T = self.t.shape[0]
        if self.t.ndim != 1 or T < 2:
            raise RecordingError(
                f"{self.source}: a demonstration needs at least 2 samples, got {T}"
            )
        # 1..3 positions; up to 6 in training, with the rotation coordinates (core.dmp.orientation)
        if self.x.ndim != 2 or not 1 <= self.x.shape[1] <= 6:
            raise RecordingError(
                f"{self.source}: positions must be (T, n) with n in 1..3, got {self.x.shape}"
            )
        for name in ("x", "xd", "xdd", "x_recorded"):
            value = getattr(self, name)
            if value is not None and value.shape != self.x.shape:
                raise RecordingError(
                    f"{self.source}: {name} has shape {value.shape}, expected {self.x.shape}"
                )
        for name in ("quat", "quat_recorded"):
            value = getattr(self, name)
            if value is not None and value.shape != (T, 4):
                raise RecordingError(
                    f"{self.source}: {name} has shape {value.shape}, expected ({T}, 4) "
                    "(unit quaternions w, x, y, z)"
                )
            if value is not None and not np.all(np.abs(np.linalg.norm(value, axis=1) - 1) < UNIT):
                raise RecordingError(
                    f"{self.source}: {name} holds quaternions that are not of unit norm (or NaN); "
                    "re-create the demonstrations with gpdmp record"
                )
        if self.mask.shape != (T,) or self.mask.dtype != np.bool_:
            raise RecordingError(f"{self.source}: mask must be a bool array of shape ({T},)")
        if self.force is not None and (self.force.ndim != 2 or self.force.shape[0] != T):
            raise RecordingError(f"{self.source}: force must be (T, k), got {self.force.shape}")
        if not np.all(np.diff(self.t) > 0):
            raise RecordingError(f"{self.source}: time must be strictly increasing")
