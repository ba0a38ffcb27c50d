"""The human's hand: the guiding force at the tool point, F (T, 3) [N, world frame].

The hand pushes during intervals [a_i, b_i] [s]; the push ramps on over its first R seconds and
off over its last R seconds (raised cosine), so F and dF/dt are continuous::

    r(s)    = (1 - cos(pi clip(s, 0, 1))) / 2                       (0 before, 1 after)
    e(t)    = max_i r((t - a_i) / R) r((b_i - t) / R)               envelope, 0 ... 1

A push that steers the tool along its motion (the bundled recordings, data/generate_robot.py),
u(t) the unit vector of the tool velocity (``REST_DIRECTION`` where the tool is at rest)::

    F(t)    = e(t) (m(t) u(t) + d(t) - (d(t) . u(t)) u(t))
    m(t)    = mean + variation xi_0(t),   d(t) = lateral (xi_1(t), xi_2(t), xi_3(t))
    xi_j(t) = sum_i A_ji sin(2 pi f_ji t + phi_ji) / sum_i A_ji     (smooth, |xi_j| <= 1)
    A_ji ~ U(AMPLITUDES),  f_ji ~ U(freq) [Hz],  phi_ji ~ U(0, 2 pi)

so |m u| lies in mean +- variation and the lateral part is at most sqrt(3) lateral.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

AMPLITUDES = (0.5, 1.0)  # range of A_ji: no sinusoid is negligible, none dominates
REST_DIRECTION = (0.0, 1.0, 0.0)  # u where the tool does not move (speed <= 1e-12 m/s)


def ramp(s: np.ndarray) -> np.ndarray:
    """r(s) = (1 - cos(pi clip(s, 0, 1))) / 2 of s (T,): 0 before 0, 1 after 1."""
    out: np.ndarray = (1.0 - np.cos(math.pi * np.clip(s, 0.0, 1.0))) / 2.0
    return out


def envelope(
    t: np.ndarray, intervals: Sequence[tuple[float, float]], ramp_time: float
) -> np.ndarray:
    """e(t) (T,) of the module docstring: pushes in intervals [(a, b), ...] [s], ramped on and
    off over ramp_time [s] > 0 each."""
    if not ramp_time > 0:
        raise ValueError(f"ramp_time must be > 0 s, got {ramp_time}")
    e = np.zeros(t.shape)
    for a, b in intervals:
        e = np.maximum(e, ramp((t - a) / ramp_time) * ramp((b - t) / ramp_time))
    return e


@dataclass(frozen=True, eq=False)
class SineSignals:
    """Smooth random signals xi_j(t) (module docstring): amp, freq [Hz], phase [rad], each
    (J, I): signal j by sinusoid i."""

    amp: np.ndarray
    freq: np.ndarray
    phase: np.ndarray

    @classmethod
    def draw(
        cls, rng: np.random.Generator, n_signals: int, n_sines: int, freq: tuple[float, float]
    ) -> SineSignals:
        """J = n_signals signals of I = n_sines sinusoids, frequencies in freq [Hz]; draws amp,
        freq, phase from ``rng`` in this order."""
        shape = (n_signals, n_sines)
        return cls(
            amp=rng.uniform(*AMPLITUDES, shape),
            freq=rng.uniform(*freq, shape),
            phase=rng.uniform(0.0, 2.0 * math.pi, shape),
        )

    def values(self, t: np.ndarray) -> np.ndarray:
        """xi_j(t) (T, J) at times t (T,) [s], each within [-1, 1]."""
        arg = 2.0 * math.pi * t[:, None, None] * self.freq + self.phase  # (T, J, I)
        out: np.ndarray = np.sum(self.amp * np.sin(arg), axis=2) / self.amp.sum(axis=1)
        return out


@dataclass(frozen=True)
class PushModel:
    """The push along the motion (module docstring): mean, variation, lateral [N]; ramp [s]
    (R); n_sines sinusoids per signal xi_j with frequencies in freq [Hz]."""

    mean: float
    variation: float
    lateral: float
    ramp: float
    n_sines: int
    freq: tuple[float, float]

    def __post_init__(self) -> None:
        if not (self.mean > self.variation >= 0 and self.lateral >= 0 and self.ramp > 0):
            raise ValueError(
                "need mean > variation >= 0, lateral >= 0 and ramp > 0, got "
                f"{self.mean}, {self.variation}, {self.lateral}, {self.ramp}"
            )
        if not (self.n_sines >= 1 and 0 < self.freq[0] <= self.freq[1]):
            raise ValueError(f"need n_sines >= 1 and 0 < freq[0] <= freq[1], got {self}")

    def draw_signals(self, rng: np.random.Generator) -> SineSignals:
        """The random signals xi_0 ... xi_3 of one push (magnitude, lateral x, y, z)."""
        return SineSignals.draw(rng, 4, self.n_sines, self.freq)


def push_force(
    t: np.ndarray,
    v: np.ndarray,
    intervals: Sequence[tuple[float, float]],
    model: PushModel,
    signals: SineSignals,
) -> np.ndarray:
    """F(t) (T, 3) [N] of the push along the motion: times t (T,) [s], tool velocity v (T, 3)
    [m/s], pushes in intervals [s], 0 outside them."""
    speed = np.linalg.norm(v, axis=1, keepdims=True)
    moving = speed > 1e-12
    u = np.where(moving, v / np.where(moving, speed, 1.0), np.array(REST_DIRECTION))
    xi = signals.values(t)
    m = model.mean + model.variation * xi[:, :1]
    d = model.lateral * xi[:, 1:]
    d_perp = d - np.sum(d * u, axis=1, keepdims=True) * u
    e = envelope(t, intervals, model.ramp)
    out: np.ndarray = e[:, None] * (m * u + d_perp)
    return out
