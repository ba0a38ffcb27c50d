"""The discrete events of a replay that the Rerun stream logs at their exact control step.

Plain validated containers, numpy only (like ``viz.rerun.scene``), so that building them does not
import rerun. The leader changes come from ``Signals.leader``; what is here is what the
signals do not hold: the pushes, each arm's IK flags and, of a closed-loop replay, the holds
and the goal changes. Shapes: T control samples, n
position dims.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from gpdmp_cli.errors import ReplayError

#: The IK flags of an arm, in the order of ``IKFlags.codes`` bits, with the label each shows.
IK_FLAG_LABELS = ("IK not converged", "joint limit", "velocity limit")


@dataclass(frozen=True, eq=False)
class PushEvent:
    """Agent ``agent`` (index) moved by ``dx`` (n,) [position unit] at control step ``step``."""

    agent: int
    step: int
    dx: np.ndarray

    def __post_init__(self) -> None:
        dx = np.asarray(self.dx, dtype=np.float64).reshape(-1)
        if self.agent < 0 or self.step < 0 or not np.all(np.isfinite(dx)):
            raise ReplayError(
                f"a push needs an agent index >= 0, a step >= 0 and finite dx; got agent "
                f"{self.agent}, step {self.step}, dx {dx.tolist()}"
            )
        object.__setattr__(self, "dx", dx)

    @property
    def size(self) -> float:
        """‖dx‖ [position unit]."""
        return float(np.linalg.norm(self.dx))


@dataclass(frozen=True, eq=False)
class IKFlags:
    """The IK flags of agent ``agent``'s arm at each control step: converged, at_limit (a joint
    at its position limit) and velocity_exceeded, each (T,) bool."""

    agent: int
    converged: np.ndarray
    at_limit: np.ndarray
    velocity_exceeded: np.ndarray

    def __post_init__(self) -> None:
        flags = [np.asarray(getattr(self, k)) for k in ("converged", "at_limit")]
        flags.append(np.asarray(self.velocity_exceeded))
        if any(f.dtype != np.bool_ or f.ndim != 1 or f.shape != flags[0].shape for f in flags):
            raise ReplayError(
                f"the IK flags of agent {self.agent} must be three (T,) bool arrays, got "
                + ", ".join(f"{f.shape} {f.dtype}" for f in flags)
            )

    @property
    def codes(self) -> np.ndarray:
        """(T,) int: bit k set when flag k of ``IK_FLAG_LABELS`` is raised (0: all fine)."""
        raised = [~np.asarray(self.converged), self.at_limit, self.velocity_exceeded]
        codes = np.zeros(np.shape(self.converged), dtype=np.int64)
        for k, flag in enumerate(raised):
            codes |= np.asarray(flag, dtype=np.int64) << k
        return codes


@dataclass(frozen=True, eq=False)
class HoldFlags:
    """Agent ``agent``'s arm held (kept where it is, whatever is commanded) at each control
    step: held (T,) bool (a closed-loop replay's ``--hold``)."""

    agent: int
    held: np.ndarray

    def __post_init__(self) -> None:
        held = np.asarray(self.held)
        if self.agent < 0 or held.dtype != np.bool_ or held.ndim != 1:
            raise ReplayError(
                f"the holds of agent {self.agent} must be a (T,) bool array of an agent index "
                f">= 0, got {held.shape} {held.dtype}"
            )


@dataclass(frozen=True, eq=False)
class GoalChange:
    """Agent ``agent``'s goal moved to ``position`` (n,) [position unit] at control step
    ``step`` (a closed-loop replay's ``--goal-at``)."""

    agent: int
    step: int
    position: np.ndarray

    def __post_init__(self) -> None:
        pos = np.asarray(self.position, dtype=np.float64).reshape(-1)
        if (
            self.agent < 0
            or self.step < 0
            or not 1 <= pos.size <= 3
            or not np.all(np.isfinite(pos))
        ):
            raise ReplayError(
                f"a goal change needs an agent index >= 0, a step >= 0 and 1 to 3 finite "
                f"coordinates; got agent {self.agent}, step {self.step}, {pos.tolist()}"
            )
        object.__setattr__(self, "position", pos)


@dataclass(frozen=True, eq=False)
class Contacts:
    """The colliding capsule pairs of a robot replay: names (K,) "<capsule>–<capsule>" and
    shapes, the check's ``robot.clearance.ContactShapes`` (their segments at any samples,
    radii (K, 2) [m], colliding (T, K))."""

    names: tuple[str, ...]
    shapes: Any


@dataclass(frozen=True, eq=False)
class Events:
    """The pushes, the IK flags of the arms (one per agent with an arm, any order), a
    closed-loop replay's holds (one per held agent) and goal changes, and the colliding links
    of a robot replay."""

    pushes: tuple[PushEvent, ...] = ()
    ik: tuple[IKFlags, ...] = ()
    holds: tuple[HoldFlags, ...] = ()
    goals: tuple[GoalChange, ...] = ()
    contacts: Contacts | None = None

    def check(self, n_steps: int, n_agents: int) -> None:
        """Raise ReplayError unless every event fits a replay of n_steps samples, n_agents."""
        for p in self.pushes:
            if p.agent >= n_agents or p.step >= n_steps:
                raise ReplayError(
                    f"a push of agent {p.agent} at step {p.step} does not fit a replay of "
                    f"{n_agents} agents and {n_steps} steps"
                )
        for f in self.ik:
            if f.agent >= n_agents or f.converged.shape != (n_steps,):
                raise ReplayError(
                    f"the IK flags of agent {f.agent} have {f.converged.shape[0]} steps, the "
                    f"replay {n_steps} (and {n_agents} agents)"
                )
        for h in self.holds:
            if h.agent >= n_agents or h.held.shape != (n_steps,):
                raise ReplayError(
                    f"the holds of agent {h.agent} have {h.held.shape[0]} steps, the replay "
                    f"{n_steps} (and {n_agents} agents)"
                )
        for g in self.goals:
            if g.agent >= n_agents or g.step >= n_steps:
                raise ReplayError(
                    f"a goal change of agent {g.agent} at step {g.step} does not fit a replay "
                    f"of {n_agents} agents and {n_steps} steps"
                )
        if self.contacts is not None:
            colliding = np.asarray(self.contacts.shapes.colliding)
            if colliding.shape != (n_steps, len(self.contacts.names)):
                raise ReplayError(
                    f"the collisions have {colliding.shape} samples x pairs, the replay "
                    f"{n_steps} steps and {len(self.contacts.names)} pair names"
                )


def change_steps(codes: np.ndarray) -> np.ndarray:
    """The steps where ``codes`` (T,) takes a new value, with step 0 always first."""
    codes = np.asarray(codes)
    if codes.shape[0] == 0:
        return np.zeros(0, dtype=np.int64)
    return np.concatenate([[0], np.flatnonzero(codes[1:] != codes[:-1]) + 1]).astype(np.int64)


def ik_state_label(code: int) -> str:
    """The lane label of an IK flag code: the raised flags joined by " + ", "" when none."""
    return " + ".join(label for k, label in enumerate(IK_FLAG_LABELS) if code >> k & 1)
