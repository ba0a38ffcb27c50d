"""What a replay visualisation shows: the agents (with their arms) and the cooperation signals.

Plain validated containers, numpy only, so that building a scene does not import rerun.
Shapes: T control samples, N agents, n in 1..3 position dims, nq joints, L links; quaternions
(w, x, y, z) of the tool frame in the world (``core.demos.quaternion``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gpdmp_cli.errors import ReplayError

#: Top-level entity paths of the stream, which an agent name may not take.
RESERVED_NAMES = frozenset({"signals", "object"})


def _array(value: object, what: str, ndim: int, *, finite: bool = True) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim != ndim:
        raise ReplayError(f"{what} must be a {ndim}-D array, got shape {arr.shape}")
    if finite and not np.all(np.isfinite(arr)):
        raise ReplayError(f"{what} must be finite (no NaN or inf)")
    return arr


#: Metres shown in millimetres in the plots of a team of arms.
MM_PER_M = 1e3


@dataclass(frozen=True, eq=False)
class SceneArm:
    """A robot arm drawn from its URDF.

    urdf_path: URDF on disk (package:// meshes are resolved through the enclosing ROS package).
    T_world_base: (4, 4) homogeneous base pose in the world [m].
    joint_names: the nq actuated joints, in the order of q's columns.
    q: (T, nq) joint trajectory [rad or m] at the control rate.
    """

    urdf_path: Path
    T_world_base: np.ndarray
    joint_names: tuple[str, ...]
    q: np.ndarray

    def __post_init__(self) -> None:
        path = Path(self.urdf_path)
        if not path.is_file():
            raise ReplayError(f"URDF {path} not found; pass the path of an existing .urdf file")
        T = _array(self.T_world_base, "T_world_base", 2)
        if T.shape != (4, 4) or not np.allclose(T[3], [0.0, 0.0, 0.0, 1.0]):
            raise ReplayError(f"T_world_base must be a (4, 4) homogeneous pose, got {T.shape}")
        names = tuple(self.joint_names)
        q = _array(self.q, "q", 2)
        if not names or q.shape[1] != len(names):
            raise ReplayError(
                f"q has {q.shape[1]} columns but {len(names)} joint names {list(names)} were given"
            )
        object.__setattr__(self, "urdf_path", path)
        object.__setattr__(self, "T_world_base", T)
        object.__setattr__(self, "joint_names", names)
        object.__setattr__(self, "q", q)


@dataclass(frozen=True, eq=False)
class SceneAgent:
    """One agent: its reproduced path, its demonstrations and optionally its arm.

    name: a single entity-path segment (no "/" or whitespace; not "signals" or "object").
    x: (T, n) reproduced tool/agent position, n in 1..3 (drawn padded with zeros to 3-D).
    demos: per demonstration (positions (T_d, n), training mask (T_d,) bool).
    arm: the robot carrying the tool, or None for a Cartesian agent.
    quat: (T, 4) the tool's orientation drawn with x (an arm's from its forward kinematics),
        unit quaternions; None for an agent without orientation (needs n = 3).
    measured: (T, n) what a closed-loop replay's simulated arm measured (its tool position),
        drawn beside x; None for an open-loop replay.
    """

    name: str
    x: np.ndarray
    demos: tuple[tuple[np.ndarray, np.ndarray], ...] = ()
    arm: SceneArm | None = None
    quat: np.ndarray | None = None
    measured: np.ndarray | None = None

    def __post_init__(self) -> None:
        name = self.name
        if not isinstance(name, str) or not name or any(c == "/" or c.isspace() for c in name):
            raise ReplayError(f"agent name {name!r} must be a non-empty word without '/' or spaces")
        if name in RESERVED_NAMES or name.startswith("__"):
            raise ReplayError(f"agent name {name!r} is reserved; rename the agent")
        x = _array(self.x, f"x of agent {name!r}", 2)
        n = x.shape[1]
        if not 1 <= n <= 3 or x.shape[0] == 0:
            raise ReplayError(f"x of agent {name!r} must be (T, n) with T >= 1, n in 1..3")
        demos = []
        for k, (pos, mask) in enumerate(self.demos):
            p = _array(pos, f"demo {k} of agent {name!r}", 2)
            m = np.asarray(mask)
            if p.shape[0] == 0 or p.shape[1] != n or m.dtype != np.bool_ or m.shape != p.shape[:1]:
                raise ReplayError(
                    f"demo {k} of agent {name!r}: positions must be (T_d, {n}) with T_d >= 1 and "
                    f"the mask ({p.shape[0]},) bool; got {p.shape} and {m.shape} {m.dtype}"
                )
            demos.append((p, m))
        if self.arm is not None and self.arm.q.shape[0] != x.shape[0]:
            raise ReplayError(
                f"agent {name!r}: q has {self.arm.q.shape[0]} samples, x has {x.shape[0]}"
            )
        if self.quat is not None:
            q = _array(self.quat, f"quat of agent {name!r}", 2)
            norm = np.linalg.norm(q, axis=1) if q.ndim == 2 and q.shape[1] == 4 else None
            if q.shape != (x.shape[0], 4) or n != 3 or norm is None or np.any(norm < 0.5):
                raise ReplayError(
                    f"quat of agent {name!r} must be ({x.shape[0]}, 4) unit quaternions "
                    f"(w, x, y, z) of a 3-D agent; got {q.shape} for {n}-D positions"
                )
            object.__setattr__(self, "quat", q / norm[:, None])
        if self.measured is not None:
            y = _array(self.measured, f"measured of agent {name!r}", 2)
            if y.shape != x.shape:
                raise ReplayError(
                    f"measured of agent {name!r} must be {x.shape} like its x, got {y.shape}"
                )
            object.__setattr__(self, "measured", y)
        object.__setattr__(self, "x", x)
        object.__setattr__(self, "demos", tuple(demos))


@dataclass(frozen=True, eq=False)
class PoseSignals:
    """The orientation signals of a replay whose agents have an orientation, at the control
    rate (NaN allowed: an agent without orientation, a link that is not a pose link).

    orientation_error: (T, N) angle between each agent's drawn orientation (an arm's from its
        forward kinematics) and its demonstrations' at the same time [deg] (RMS over them).
    ik_orientation_error: (T, N) angle between the reproduced orientation and the arm's
        reached one [deg] (NaN for Cartesian agents), or None (no arms).
    pose_link: (L,) bool, the links that keep a relative pose. relative_position_error,
        relative_rotation_error: (T, L) a pose link's errors, in ``length_unit`` and [deg].
    """

    orientation_error: np.ndarray
    pose_link: np.ndarray
    relative_position_error: np.ndarray
    relative_rotation_error: np.ndarray
    ik_orientation_error: np.ndarray | None = None
    length_unit: str = "mm"

    def __post_init__(self) -> None:
        for key in ("orientation_error", "ik_orientation_error", "relative_position_error",
                    "relative_rotation_error"):  # fmt: skip
            if getattr(self, key) is not None:
                object.__setattr__(self, key, _array(getattr(self, key), key, 2, finite=False))
        object.__setattr__(self, "pose_link", np.asarray(self.pose_link))

    def check(self, n_t: int, n_agents: int, n_links: int) -> None:
        """Raise ReplayError unless the arrays fit T = n_t samples, N agents and L links."""
        shapes = {
            "orientation_error": (n_t, n_agents),
            "ik_orientation_error": (n_t, n_agents),
            "relative_position_error": (n_t, n_links),
            "relative_rotation_error": (n_t, n_links),
        }
        for key, shape in shapes.items():
            value = getattr(self, key)
            if value is not None and value.shape != shape:
                raise ReplayError(f"{key} must be {shape}, got {value.shape}")
        if self.pose_link.shape != (n_links,) or self.pose_link.dtype != np.bool_:
            raise ReplayError(
                f"pose_link must be ({n_links},) bool, got {self.pose_link.shape} "
                f"{self.pose_link.dtype}"
            )


@dataclass(frozen=True, eq=False)
class ClearanceSignals:
    """The least distance per pair kind of a robot replay's collision capsules
    (``robot.clearance``): t (S,) [s], increasing; distance {kind: (S,) [m]}."""

    t: np.ndarray
    distance: dict[str, np.ndarray]

    def __post_init__(self) -> None:
        t = _array(self.t, "clearance t", 1)
        for kind, d in self.distance.items():
            if np.shape(d) != t.shape:
                raise ReplayError(f"clearance {kind} must be ({t.shape[0]},), got {np.shape(d)}")
        object.__setattr__(self, "t", t)


@dataclass(frozen=True, eq=False)
class Signals:
    """The cooperation signals of a replay, all at the control rate (clearance: at its own).

    t: (T,) [s], increasing. sigma: (T, N) normalised uncertainty σ̂ in [0, 1] (NaN allowed);
    kappa, eta, phase: (T, N) [1]. leader: (T,) agent index. formation_error: (T, L) in the
    position unit (each link in its own kind); links: (L, 2) agent indices; distance: (L,)
    desired distances d_ij; tilt: (T, L) angle of each link against its offset [deg] (NaN
    allowed), or None (not drawn); pose: the orientation signals, or None (a position-only
    replay). measured_error: (T, N) a closed-loop replay's commanded-vs-measured distance
    ‖x - measured‖ in the position unit, or None (open loop); clearance: the arms' least
    distance per pair kind, or None (no arms). length_unit: the unit the plots show the
    formation error, the pushes and measured_error in: "mm" for arms (positions in metres,
    plotted times ``length_scale``), else the positions' own ("units").
    """

    t: np.ndarray
    sigma: np.ndarray
    kappa: np.ndarray
    eta: np.ndarray
    phase: np.ndarray
    leader: np.ndarray
    formation_error: np.ndarray
    links: np.ndarray
    distance: np.ndarray
    tilt: np.ndarray | None = None
    pose: PoseSignals | None = None
    measured_error: np.ndarray | None = None
    length_unit: str = "units"
    clearance: ClearanceSignals | None = None

    @property
    def length_scale(self) -> float:
        """Plotted length per position unit: MM_PER_M for "mm" (arms), else 1."""
        return MM_PER_M if self.length_unit == "mm" else 1.0

    def __post_init__(self) -> None:
        t = _array(self.t, "t", 1)
        if t.size == 0 or np.any(np.diff(t) <= 0):
            raise ReplayError("t must be a non-empty, strictly increasing time vector [s]")
        n_t = t.shape[0]
        per_agent = {k: _array(getattr(self, k), k, 2, finite=False) for k in ("sigma", "kappa")}
        per_agent |= {k: _array(getattr(self, k), k, 2, finite=False) for k in ("eta", "phase")}
        n_agents = per_agent["sigma"].shape[1]
        for key, arr in per_agent.items():
            if arr.shape != (n_t, n_agents):
                raise ReplayError(f"{key} must be (T, N) = ({n_t}, {n_agents}), got {arr.shape}")
        leader = np.asarray(self.leader)
        if leader.shape != (n_t,) or leader.dtype.kind not in "iu":
            raise ReplayError(
                f"leader must be ({n_t},) integers, got {leader.shape} {leader.dtype}"
            )
        links = np.asarray(self.links).reshape(-1, 2) if np.size(self.links) else np.zeros((0, 2))
        links = links.astype(np.int64)
        n_links = links.shape[0]
        distance = _array(self.distance, "distance", 1).reshape(-1)
        error = _array(self.formation_error, "formation_error", 2, finite=False)
        if distance.shape != (n_links,) or error.shape != (n_t, n_links):
            raise ReplayError(
                f"with {n_links} links, distance must be ({n_links},) and formation_error "
                f"({n_t}, {n_links}); got {distance.shape} and {error.shape}"
            )
        if n_links and (links.min() < 0 or links.max() >= n_agents):
            raise ReplayError(f"links must be agent indices in 0..{n_agents - 1}")
        if self.tilt is not None:
            tilt = _array(self.tilt, "tilt", 2, finite=False)
            if tilt.shape != (n_t, n_links):
                raise ReplayError(f"tilt must be ({n_t}, {n_links}), got {tilt.shape}")
            object.__setattr__(self, "tilt", tilt)
        if self.pose is not None:
            self.pose.check(n_t, n_agents, n_links)
        if self.measured_error is not None:
            measured = _array(self.measured_error, "measured_error", 2, finite=False)
            if measured.shape != (n_t, n_agents):
                raise ReplayError(
                    f"measured_error must be ({n_t}, {n_agents}), got {measured.shape}"
                )
            object.__setattr__(self, "measured_error", measured)
        if self.length_unit not in ("mm", "units"):
            raise ReplayError(
                f'length_unit must be "mm" (arms) or "units", got {self.length_unit!r}'
            )
        if self.pose is not None and self.pose.length_unit != self.length_unit:
            raise ReplayError(
                f"the pose links' errors are in {self.pose.length_unit!r}, the other lengths in "
                f"{self.length_unit!r}; pass one unit (Signals(length_unit=...))"
            )
        for key, arr in per_agent.items():
            object.__setattr__(self, key, arr)
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "links", links)
        object.__setattr__(self, "distance", distance)
        object.__setattr__(self, "formation_error", error)
