"""The team of a config: its [[agent]] and [[link]] tables and the whole ``Config`` that holds
every section, with the cross-checks between them (unique names, links between known agents,
each link's keys agreeing with its formation kind)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from gpdmp_cli.config import sections
from gpdmp_cli.config.sections import FORMATIONS, RECORDING_FORMATS, _one_of, _positive
from gpdmp_cli.core.dmp.dmp import DmpParams, gains_for_duration
from gpdmp_cli.core.dmp.train_settings import TrainSettings
from gpdmp_cli.core.gp.hyper import HYPER_NAMES
from gpdmp_cli.core.team.cooperation import default_kappa_max
from gpdmp_cli.errors import ConfigError

#: The most agents a team may have.
MAX_AGENTS = 10
#: Characters an agent name may not hold: it names files (``<export>_<name>.csv``), ROS
#: topics, Rerun entity paths and HDF5 groups, and a ``NAME=...`` option.
NAME_FORBIDDEN = frozenset("/\\=, \t\n\r")


def check_agent_name(name: object) -> None:
    """The rule of an [[agent]] name (also for the names a model file stores): a non-empty
    string without ``NAME_FORBIDDEN`` characters or control characters, not "." or ".."."""
    if not isinstance(name, str) or not name:
        raise ConfigError("[[agent]] name must be a non-empty string")
    bad = set(name) & NAME_FORBIDDEN | {c for c in name if not c.isprintable()}
    if bad:
        raise ConfigError(
            f"[[agent]] name {name!r} may not contain {sorted(bad)}; use letters, digits, _ or -"
        )
    if name in (".", ".."):
        raise ConfigError(f"[[agent]] name {name!r} is not a name; use letters, digits, _ or -")


def check_agent_names(names: Sequence[object]) -> None:
    """The rules of a team's agent names: 1..MAX_AGENTS names, each valid, all different."""
    if not names:
        raise ConfigError("the config has no [[agent]]; add at least one [[agent]] with a name")
    if len(names) > MAX_AGENTS:
        raise ConfigError(f"at most {MAX_AGENTS} agents are supported, the config has {len(names)}")
    for name in names:
        check_agent_name(name)
    dupes = sorted({str(n) for n in names if names.count(n) > 1})
    if dupes:
        raise ConfigError(f"[[agent]] names must be unique; repeated: {dupes}")


@dataclass(frozen=True)
class AgentConfig:
    """[[agent]]: name and recording (one path or several, relative to the config file).

    robot: None (a Cartesian agent) or a robot name (see ``gpdmp_cli.robot.ROBOT_NAMES``);
    base: [x, y, z, roll, pitch, yaw] of the robot base in the world [m, rad]; q_init: start
    configuration [rad] (None: the robot's default); tool: tool-point offset from the flange,
    in the flange frame [m]. Demonstrated positions are the tool point's, in the world frame.

    format: "auto" (from the file and its header), "cartesian_csv", "joint_csv", "fri_csv",
    "rosbag" (ROS 1 .bag, ROS 2 sqlite3 or MCAP) or "hdf5". joint_topic, wrench_topic: the
    sensor_msgs/JointState and optional geometry_msgs/WrenchStamped topics of a bag; joints:
    the joint names to take from it, in the robot's order (None: all, in message order).
    datasets: for "hdf5", dataset paths by role ({t = "...", q = "..." or x = "...",
    tau_ext = "..." or force = "...", quat = "..."}).
    """

    name: str
    recording: tuple[Path, ...] = ()
    robot: str | None = None
    base: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    q_init: tuple[float, ...] | None = None
    tool: tuple[float, ...] = (0.0, 0.0, 0.0)
    format: str = "auto"
    joint_topic: str = "/joint_states"
    wrench_topic: str | None = None
    joints: tuple[str, ...] | None = None
    datasets: tuple[tuple[str, str], ...] = ()

    def __post_init__(self) -> None:
        check_agent_name(self.name)
        if self.robot is not None and (not isinstance(self.robot, str) or not self.robot):
            raise ConfigError(
                f"[[agent]] {self.name}: robot must be a robot name, got {self.robot!r}"
            )
        if len(self.base) != 6:
            raise ConfigError(
                f"[[agent]] {self.name}: base must be [x, y, z, roll, pitch, yaw] (6 numbers), "
                f"got {len(self.base)}"
            )
        if len(self.tool) != 3:
            raise ConfigError(
                f"[[agent]] {self.name}: tool must be [x, y, z] (3 numbers), got {len(self.tool)}"
            )
        if self.robot is None and (self.q_init is not None or any(self.tool) or any(self.base)):
            raise ConfigError(
                f'[[agent]] {self.name}: base, q_init and tool need robot = "..." as well'
            )
        if not isinstance(self.joint_topic, str) or not self.joint_topic:
            raise ConfigError(
                f"[[agent]] {self.name}: joint_topic must be a topic name such as "
                f'"/joint_states", got {self.joint_topic!r}'
            )
        if self.wrench_topic is not None and (
            not isinstance(self.wrench_topic, str) or not self.wrench_topic
        ):
            raise ConfigError(
                f"[[agent]] {self.name}: wrench_topic must be a topic name such as "
                f'"/wrench" (or left out), got {self.wrench_topic!r}'
            )
        _one_of(f"[[agent]] {self.name}:", "format", self.format, RECORDING_FORMATS)
        roles = {k for k, _ in self.datasets}
        if roles - {"t", "q", "x", "tau_ext", "force", "quat"}:
            raise ConfigError(
                f"[[agent]] {self.name}: datasets roles are t, q, x, tau_ext, force, quat; got "
                f"{sorted(roles)}"
            )


@dataclass(frozen=True)
class LinkConfig:
    """[[link]]: between two agents (first, second); formation: "distance" | "displacement"
    (None: [cooperation] formation); distance d [position units] of a distance link (None: the
    distance at the start of the demonstrations); offset = desired x_second - x_first
    [position units] of a displacement link (None: the demonstrated starts' difference); for a
    pose link offset is the second tool's position in the first tool's frame [position units]
    and rotation (qw, qx, qy, qz) the second tool's rotation in the first's (None: both from
    the demonstrations' first samples); weight delta_ij [1]."""

    between: tuple[str, str]
    distance: float | None = None
    weight: float = 1.0
    formation: str | None = None
    offset: tuple[float, ...] | None = None
    rotation: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        label = f"[[link]] {list(self.between)}:"
        if self.rotation is not None and (
            len(self.rotation) != 4 or not sum(v * v for v in self.rotation) > 1e-12
        ):
            raise ConfigError(
                f"{label} rotation must be a quaternion [qw, qx, qy, qz] (not all zero), got "
                f"{list(self.rotation)}"
            )
        _positive(label, "distance", self.distance)
        _positive(label, "weight", self.weight)
        if self.between[0] == self.between[1]:
            raise ConfigError(
                f"[[link]] between must name two different agents, got {list(self.between)}"
            )
        if self.formation is not None:
            _one_of(label, "formation", self.formation, FORMATIONS)
        if self.offset is not None and (not self.offset or not any(self.offset)):
            raise ConfigError(
                f"[[link]] {list(self.between)}: offset must be [x, y, z] (one value per "
                f"position dimension, not all zero), got {list(self.offset)}"
            )

    def kind(self, team_default: str | None, oriented: bool = False) -> str:
        """This link's formation kind, given the [cooperation] default (None: "pose" when
        ``oriented``, both agents learnt an orientation, else "displacement"); ConfigError when
        the link sets the key of another kind (distance on a displacement or pose link, offset
        on a distance link, rotation on a link that is not a pose link)."""
        kind = self.formation or team_default or ("pose" if oriented else "displacement")
        where = f"[[link]] {list(self.between)}"
        if self.rotation is not None and kind != "pose" and (self.formation or team_default):
            raise ConfigError(
                f"{where}: rotation is for a pose link, this one is a {kind} link; give "
                'formation = "pose"'
            )
        if kind == "pose" and self.distance is not None:
            raise ConfigError(
                f"{where}: distance is for a distance link, this one is a pose link; give "
                "offset = [dx, dy, dz] (the second tool in the first tool's frame) or "
                'formation = "distance"'
            )
        if kind == "displacement" and self.distance is not None:
            raise ConfigError(
                f"{where}: distance is for a distance link, this one is a displacement link; "
                'give offset = [dx, dy, dz] (desired x_second - x_first) or formation = "distance"'
            )
        if kind == "distance" and self.offset is not None:
            raise ConfigError(
                f"{where}: offset is for a displacement link, this one is a distance link; "
                'give distance = ... or formation = "displacement"'
            )
        return kind


@dataclass(frozen=True)
class Config:
    """A whole gpdmp configuration. ``text`` is the TOML source (kept as provenance)."""

    agents: tuple[AgentConfig, ...]
    links: tuple[LinkConfig, ...] = ()
    dmp: sections.DmpConfig = field(default_factory=sections.DmpConfig)
    gp: sections.GpConfig = field(default_factory=sections.GpConfig)
    lwr: sections.LwrConfig = field(default_factory=sections.LwrConfig)
    cooperation: sections.CooperationConfig = field(default_factory=sections.CooperationConfig)
    record: sections.RecordConfig = field(default_factory=sections.RecordConfig)
    replay: sections.ReplayConfig = field(default_factory=sections.ReplayConfig)
    ik: sections.IkConfig = field(default_factory=sections.IkConfig)
    scene: sections.SceneConfig = field(default_factory=sections.SceneConfig)
    path: Path | None = None
    text: str = ""

    def __post_init__(self) -> None:
        names = [a.name for a in self.agents]
        check_agent_names(names)
        seen = set()
        for link in self.links:
            for end in link.between:
                if end not in names:
                    raise ConfigError(f"[[link]] names unknown agent {end!r}; agents are {names}")
            key = frozenset(link.between)
            if key in seen:
                raise ConfigError(f"[[link]] between {list(link.between)} is given twice")
            seen.add(key)
            link.kind(self.cooperation.formation)

    @property
    def agent_names(self) -> tuple[str, ...]:
        return tuple(a.name for a in self.agents)

    def dmp_params(self, duration: float) -> DmpParams:
        """The core's DMP gains (eqs. (1)-(2)) from [dmp], those not given derived for the
        team's longest demonstration of ``duration`` [s] (``core.dmp.dmp.gains_for_duration``)."""
        d = self.dmp
        return gains_for_duration(
            duration, alpha=d.alpha, beta=d.beta, gamma=d.gamma, tau=d.tau, s0=d.s0
        )

    def train_settings(self) -> TrainSettings:
        """The core's training settings from [gp] and [lwr]."""
        gp = self.gp
        return TrainSettings(
            regressor=gp.regressor,
            input_kind=gp.input,
            hyper={k: getattr(gp, k) for k in HYPER_NAMES},
            bounds={k: getattr(gp, f"{k}_bounds") for k in HYPER_NAMES},
            optimize=gp.optimize,
            restarts=gp.restarts,
            method=gp.method,
            exact_max=gp.exact_max,
            max_basis=gp.max_basis,
            n_basis=self.lwr.n_basis,
            rest_after_end=gp.rest_after_end,
        )

    @property
    def kappa_max(self) -> float:
        """kappa_max as configured, or Table I's 5N."""
        k = self.cooperation.kappa_max
        return default_kappa_max(len(self.agents)) if k is None else float(k)
