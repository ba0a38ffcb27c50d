"""A trained team: its agents (``core.dmp.model.AgentModel``), the team graph and cooperation
settings, and the replay's defaults (control step, IK, Rerun rates).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from gpdmp_cli.core.dmp.model import AgentModel
from gpdmp_cli.core.team.cooperation import Cooperation

#: The control step of the robots [s] (1 kHz) and the rate of the Rerun scene [Hz].
CONTROL_DT = 1e-3
DISPLAY_RATE = 50.0
#: Default rate [Hz] of the signals' min/max bins in Rerun (measured in ``viz.rerun_signals``).
SIGNAL_RATE = 100.0


@dataclass(frozen=True)
class IkSettings:
    """orientation "taught" (track the reproduced orientation) | "hold" | "free"; tolerance
    [m]; max_iterations; on_unreachable "stop" |
    "continue"."""

    orientation: str = "hold"
    tolerance: float = 1e-5
    max_iterations: int = 50
    on_unreachable: str = "stop"


@dataclass(frozen=True, eq=False)
class TeamModel:
    """All agents plus the team graph and cooperation settings.

    cooperation: default settings for replay (scheme can be overridden per replay).
    dt, duration: replay defaults from the config [s] (duration None: 1.5 x demonstration).
    ik, rerun, display_rate [Hz] (3-D scene), signal_rate [Hz] (the signals' min/max bins): the
    robot replay's settings ([ik], [replay]).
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

    @property
    def has_robots(self) -> bool:
        return any(a.robot is not None for a in self.agents)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(a.name for a in self.agents)

    def index(self, name: str) -> int:
        return self.names.index(name)
