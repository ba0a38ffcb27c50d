"""A trained team: its agents (``core.dmp.model.AgentModel``), the team graph and cooperation
settings, and the replay's defaults (control step, IK, Rerun rates).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from gpdmp_cli.core.demos.quaternion import matrix_from_rpy
from gpdmp_cli.core.dmp.model import AgentModel
from gpdmp_cli.core.team.cooperation import Cooperation

#: The control step of the robots [s] (1 kHz) and the rate of the Rerun scene [Hz].
CONTROL_DT = 1e-3
DISPLAY_RATE = 50.0
#: Default rate [Hz] of the signals' min/max bins in Rerun (measured in ``viz.rerun.signals``).
SIGNAL_RATE = 100.0
#: Default [ik] min_distance [m]: the clearance below which a replay warns. 3 cm covers the
#: capsules' own error against the real links (they are drawn ~1-2 cm outside the public link
#: dimensions, ``robot.collision``) plus a few mm of IK and tracking error, and stays well
#: below the arms' distances on the bundled experiments (Exp 1 / 2: > 0.1 m, tests).
MIN_DISTANCE = 0.03
#: A carried object's radius as a fraction of its link's distance, when [scene] gives none:
#: 0.1 makes a 0.4 m object 8 cm across.
OBJECT_RADIUS_FRACTION = 0.1
#: Obstacle kinds of [[scene.obstacle]].
OBSTACLE_KINDS = ("sphere", "capsule", "box")


@dataclass(frozen=True)
class IkSettings:
    """orientation "taught" (track the reproduced orientation) | "hold" | "free"; tolerance
    [m]; max_iterations; on_unreachable "stop" | "continue"; min_distance [m]: the clearance
    between collision capsules below which a replay warns; avoid: where a replay comes closer,
    solve the IK again keeping the arms apart through its null space (``robot.avoid``)."""

    orientation: str = "hold"
    tolerance: float = 1e-5
    max_iterations: int = 50
    on_unreachable: str = "stop"
    min_distance: float = MIN_DISTANCE
    avoid: bool = True


@dataclass(frozen=True)
class Obstacle:
    """One fixed obstacle of the scene, in the world frame: kind "sphere" (a = b = its
    centre), "capsule" (the segment a-b, each (3,) [m]) or "box" (a = b = its centre, half
    (3,) [m] its half sizes along its own axes, rpy (3,) [rad] its roll, pitch, yaw in the
    world: R = Rz(yaw) Ry(pitch) Rx(roll)); radius [m] (a box: 0)."""

    kind: str
    a: tuple[float, float, float]
    b: tuple[float, float, float]
    radius: float
    half: tuple[float, float, float] | None = None
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def rotation(self) -> np.ndarray:
        """(3, 3) the box's rotation in the world, Rz(yaw) Ry(pitch) Rx(roll)."""
        return matrix_from_rpy(self.rpy)


@dataclass(frozen=True)
class Scene:
    """What the arms must not touch besides each other: floor: the plane z = floor [m] (None:
    none); obstacles; object_radius [m] of the carried object of every link between two arms
    (None: OBJECT_RADIUS_FRACTION x the link's distance)."""

    floor: float | None = None
    obstacles: tuple[Obstacle, ...] = ()
    object_radius: float | None = None


@dataclass(frozen=True, eq=False)
class TeamModel:
    """All agents plus the team graph and cooperation settings.

    cooperation: default settings for replay (scheme can be overridden per replay).
    dt, duration: replay defaults from the config [s] (duration None: 1.5 x demonstration).
    ik, rerun, display_rate [Hz] (3-D scene), signal_rate [Hz] (the signals' min/max bins): the
    robot replay's settings ([ik], [replay]); scene: the floor, obstacles and carried objects
    the collision check of a robot replay uses ([scene]).
    provenance: strings such as the demos file hash and the config text.
    """

    agents: tuple[AgentModel, ...]
    cooperation: Cooperation
    dt: float = CONTROL_DT
    duration: float | None = None
    provenance: dict[str, str] = field(default_factory=dict)
    ik: IkSettings = field(default_factory=IkSettings)
    rerun: str = "auto"
    display_rate: float = DISPLAY_RATE
    signal_rate: float = SIGNAL_RATE
    scene: Scene = field(default_factory=Scene)

    @property
    def has_robots(self) -> bool:
        return any(a.robot is not None for a in self.agents)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(a.name for a in self.agents)

    def index(self, name: str) -> int:
        return self.names.index(name)
