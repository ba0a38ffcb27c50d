"""Configuration: TOML files into frozen, self-validating dataclasses.

Every key has a default except ``[[agent]]``. Unknown keys are an error that names the key.
Paths are relative to the config file. Precedence: CLI option > config file > defaults.
See ``configs/example.toml`` for every key with its unit.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from gpdmp_cli.core.cooperation import (
    ETA,
    ETA_SCHEMES,
    FORMATIONS,
    NORMALIZES,
    SCHEMES,
    default_kappa_max,
)
from gpdmp_cli.core.dmp import DmpParams
from gpdmp_cli.core.gp import HYPER_NAMES
from gpdmp_cli.core.hilbert import MAX_BASIS
from gpdmp_cli.core.model import CONTROL_DT, DISPLAY_RATE, IkSettings
from gpdmp_cli.core.preprocess import DERIVATIVES
from gpdmp_cli.core.train import EXACT_MAX, GP_METHODS, TrainSettings
from gpdmp_cli.errors import ConfigError

# The core's vocabulary (every name and default the core defines is taken from it)
_GAINS = DmpParams()  # Table I
_IK = IkSettings()
#: Default of [cooperation] handover_rate [1/s at tau = 1 s], chosen by measurement (README,
#: "Carrying an object"): the follower's tracking error falls roughly as 1/rho and levels off
#: from about 20 (Exp 2, right arm: 59 / 3.0 / 1.05 / 0.37 / 0.34 mm at rho = 0 / 2 / 5 / 20
#: / 50), while the RK4 step limit (``core.rollout``) tightens as rho grows.
HANDOVER_RATE = 20.0
#: Default of [cooperation] certainty_floor [1] (sigma_hat units), chosen by measurement
#: (README, "Carrying an object"): 0.01 removes the leader chatter where both agents are
#: certain (Exp 2: 163 switches in 45-55 s at 0, 1 at 0.01) at the least cost in tracking
#: (Sim 3 without hand-over: 0.44 / 0.68 / 1.32 at 0 / 0.01 / 0.05).
CERTAINTY_FLOOR = 0.01
RERUN_MODES = ("auto", "none", "save", "spawn", "connect", "serve")
RECORDING_FORMATS = ("auto", "cartesian_csv", "joint_csv", "fri_csv", "rosbag", "hdf5")


def _positive(section: str, key: str, value: float | None, *, allow_zero: bool = False) -> None:
    if value is None:
        return
    ok = value >= 0 if allow_zero else value > 0
    if not (isinstance(value, int | float) and math.isfinite(value) and ok):
        bound = ">= 0" if allow_zero else "> 0"
        raise ConfigError(f"[{section}] {key} must be a finite number {bound}, got {value!r}")


def _hyper_tuple(key: str, value: Any) -> tuple[float, ...] | None:
    """One value or one per output dimension -> tuple of positive floats (or None)."""
    if value is None:
        return None
    values = value if isinstance(value, list) else [value]
    if not values:
        raise ConfigError(f"[gp] {key} must be a number or a non-empty list of numbers")
    out = []
    for v in values:
        if (
            isinstance(v, bool)
            or not isinstance(v, int | float)
            or not (v > 0 and math.isfinite(v))
        ):
            raise ConfigError(f"[gp] {key} must be positive numbers, got {value!r}")
        out.append(float(v))
    return tuple(out)


def _bounds(key: str, value: Any) -> tuple[float, float] | None:
    if value is None:
        return None
    if (
        not isinstance(value, list)
        or len(value) != 2
        or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)
        or not 0 < value[0] < value[1]
        or not math.isfinite(value[1])
    ):
        raise ConfigError(f"[gp] {key} must be [low, high] with 0 < low < high, got {value!r}")
    return (float(value[0]), float(value[1]))


@dataclass(frozen=True)
class DmpConfig:
    """[dmp]: gains of eqs. (1)-(2). alpha, beta, gamma [1]; tau [s] (time scaling); s0 [1]."""

    alpha: float = _GAINS.alpha
    beta: float = _GAINS.beta
    gamma: float = _GAINS.gamma
    tau: float = _GAINS.tau
    s0: float = _GAINS.s0

    def __post_init__(self) -> None:
        for f in fields(self):
            _positive("dmp", f.name, getattr(self, f.name))


@dataclass(frozen=True)
class GpConfig:
    """[gp]: the forcing-term regressor.

    Hyperparameters are in the units of the forcing targets (signal_std, noise_std) and of the
    GP input (lengthscale: log-phase units, or phase units with ``input = "phase"``). None means
    "derive from the data" (the chosen values are printed by ``gpdmp train``).
    """

    regressor: str = "gp"
    input: str = "log_phase"
    lengthscale: tuple[float, ...] | None = None
    signal_std: tuple[float, ...] | None = None
    noise_std: tuple[float, ...] | None = None
    optimize: frozenset[str] = frozenset(HYPER_NAMES)
    restarts: int = 2
    lengthscale_bounds: tuple[float, float] | None = None
    signal_std_bounds: tuple[float, float] | None = None
    noise_std_bounds: tuple[float, float] | None = None
    method: str = "auto"
    exact_max: int = EXACT_MAX
    max_basis: int = MAX_BASIS

    def __post_init__(self) -> None:
        if self.method not in GP_METHODS:
            raise ConfigError(
                f'[gp] method must be "auto", "exact" or "hilbert", got {self.method!r}'
            )
        if (
            isinstance(self.exact_max, bool)
            or not isinstance(self.exact_max, int)
            or not 1 <= self.exact_max <= 8_000
        ):
            raise ConfigError(
                f"[gp] exact_max must be a whole number in 1..8000 (the exact GP is O(m^3)), "
                f"got {self.exact_max!r}"
            )
        mb = self.max_basis
        if isinstance(mb, bool) or not isinstance(mb, int) or not 16 <= mb <= 8_192:
            raise ConfigError(
                f"[gp] max_basis must be a whole number in 16..8192 (the reduced-rank GP costs "
                f"O(max_basis^3) per likelihood evaluation), got {mb!r}"
            )
        if self.regressor not in ("gp", "lwr"):
            raise ConfigError(f'[gp] regressor must be "gp" or "lwr", got {self.regressor!r}')
        if self.input not in ("log_phase", "phase"):
            raise ConfigError(f'[gp] input must be "log_phase" or "phase", got {self.input!r}')
        unknown = set(self.optimize) - set(HYPER_NAMES)
        if unknown:
            raise ConfigError(
                f"[gp] optimize names unknown hyperparameter(s) {sorted(unknown)}; "
                f"use true, false or a list of {list(HYPER_NAMES)}"
            )
        if isinstance(self.restarts, bool) or not isinstance(self.restarts, int):
            raise ConfigError(f"[gp] restarts must be a whole number >= 0, got {self.restarts!r}")
        if not 0 <= self.restarts <= 50:
            raise ConfigError(f"[gp] restarts must be between 0 and 50, got {self.restarts}")


@dataclass(frozen=True)
class LwrConfig:
    """[lwr]: the locally weighted regression baseline (normalised Gaussian basis functions).

    n_basis: number of basis functions; None derives it from the data (see ``core.lwr``).
    """

    n_basis: int | None = None

    def __post_init__(self) -> None:
        if self.n_basis is not None and (
            isinstance(self.n_basis, bool) or not isinstance(self.n_basis, int) or self.n_basis < 2
        ):
            raise ConfigError(f"[lwr] n_basis must be a whole number >= 2, got {self.n_basis!r}")


@dataclass(frozen=True)
class CooperationConfig:
    """[cooperation]: eqs. (5)-(7) and (12)-(16).

    kappa_max [1]: team total for "constant" and "dynamic", each follower's gain for "leader";
    None means Table I's 5N. eta [1]: the constant phase-slowing gain of eq. (6); eta_max [1]: its
    bound for ``eta_scheme = "dynamic"`` (None: eta). formation: every link's kind unless the
    link sets its own ("distance": eq. (7); "displacement": the whole relative position).
    handover_rate [1/s at tau = 1 s]: the velocity hand-over rho (0: the paper's model);
    certainty_floor [1]: eps added to every sigma_hat in eq. (16) and the margin by which a new
    leader must be more certain (0: the paper's model). Paper mode: formation = "distance",
    handover_rate = 0, certainty_floor = 0 (see ``core.cooperation``).
    """

    scheme: str = "dynamic"
    kappa_max: float | None = None
    normalize: str = "team"
    eta: float = ETA
    eta_scheme: str = "constant"
    eta_max: float | None = None
    formation: str = "displacement"
    handover_rate: float = HANDOVER_RATE
    certainty_floor: float = CERTAINTY_FLOOR

    def __post_init__(self) -> None:
        if self.scheme not in SCHEMES:
            raise ConfigError(
                f"[cooperation] scheme must be one of {list(SCHEMES)}, got {self.scheme!r}"
            )
        if self.normalize not in NORMALIZES:
            raise ConfigError(
                f'[cooperation] normalize must be "team" or "neighbours", got {self.normalize!r}'
            )
        if self.eta_scheme not in ETA_SCHEMES:
            raise ConfigError(
                f'[cooperation] eta_scheme must be "constant" or "dynamic", got {self.eta_scheme!r}'
            )
        if self.formation not in FORMATIONS:
            raise ConfigError(
                f'[cooperation] formation must be "distance" or "displacement", '
                f"got {self.formation!r}"
            )
        _positive("cooperation", "kappa_max", self.kappa_max, allow_zero=True)
        _positive("cooperation", "eta", self.eta, allow_zero=True)
        _positive("cooperation", "eta_max", self.eta_max, allow_zero=True)
        _positive("cooperation", "handover_rate", self.handover_rate, allow_zero=True)
        _positive("cooperation", "certainty_floor", self.certainty_floor, allow_zero=True)
        if self.certainty_floor > 1.0:
            raise ConfigError(
                f"[cooperation] certainty_floor must be in [0, 1] (sigma_hat lies in [0, 1]), "
                f"got {self.certainty_floor!r}"
            )


@dataclass(frozen=True)
class RecordConfig:
    """[record]: turning recordings into demonstrations.

    force_threshold [N]: a sample becomes training data while the external force norm is above
    it; hysteresis [N] (>= 0, < force_threshold): once on, it stays on until the force drops
    below force_threshold - hysteresis; min_segment [s]: training segments shorter than this
    are dropped (sensor noise must not chop the data into slivers); rate [Hz] (None: keep the
    recorded rate); smooth_window [s] (0: no smoothing); derivative: "central" (moving average
    + central differences) or "savgol" (Savitzky-Golay, noise-robust) with savgol_window [s]
    (None: 0.2 s) and savgol_order; trim_idle: drop the idle start and end (tool speed below
    idle_speed [unit/s]; None: 2 % of the peak speed).
    """

    force_threshold: float = 1.0
    hysteresis: float = 0.0
    min_segment: float = 0.0
    rate: float | None = None
    smooth_window: float = 0.0
    derivative: str = "central"
    savgol_window: float | None = None
    savgol_order: int = 3
    trim_idle: bool = False
    idle_speed: float | None = None

    def __post_init__(self) -> None:
        _positive("record", "force_threshold", self.force_threshold, allow_zero=True)
        _positive("record", "hysteresis", self.hysteresis, allow_zero=True)
        _positive("record", "min_segment", self.min_segment, allow_zero=True)
        _positive("record", "rate", self.rate)
        _positive("record", "smooth_window", self.smooth_window, allow_zero=True)
        _positive("record", "savgol_window", self.savgol_window)
        _positive("record", "idle_speed", self.idle_speed)
        if self.force_threshold > 0 and self.hysteresis >= self.force_threshold:
            raise ConfigError(
                f"[record] hysteresis ({self.hysteresis} N) must be below force_threshold "
                f"({self.force_threshold} N)"
            )
        if self.derivative not in DERIVATIVES:
            raise ConfigError(
                f'[record] derivative must be "central" or "savgol", got {self.derivative!r}'
            )
        if (
            isinstance(self.savgol_order, bool)
            or not isinstance(self.savgol_order, int)
            or not 2 <= self.savgol_order <= 7
        ):
            raise ConfigError(f"[record] savgol_order must be 2..7, got {self.savgol_order!r}")
        if not isinstance(self.trim_idle, bool):
            raise ConfigError(f"[record] trim_idle must be true or false, got {self.trim_idle!r}")


@dataclass(frozen=True)
class ReplayConfig:
    """[replay]: dt [s] control step; duration [s] (None: 1.5 x the demonstration, scaled by
    tau); rerun: "auto" (save an .rrd when the agents have robots, else none), "none", "save",
    "spawn", "connect", "serve"; display_rate [Hz] of the 3-D scene in Rerun (the signals are
    logged at the control rate)."""

    dt: float = CONTROL_DT
    duration: float | None = None
    rerun: str = "auto"
    display_rate: float = DISPLAY_RATE

    def __post_init__(self) -> None:
        _positive("replay", "dt", self.dt)
        _positive("replay", "duration", self.duration)
        _positive("replay", "display_rate", self.display_rate)
        if self.rerun not in RERUN_MODES:
            raise ConfigError(
                f"[replay] rerun must be one of {list(RERUN_MODES)}, got {self.rerun!r}"
            )


@dataclass(frozen=True)
class IkConfig:
    """[ik]: inverse kinematics of the robot replay.

    orientation: "hold" (keep the tool orientation of the start, as the paper locked rotations)
    or "free" (position only); tolerance [m] on the tool position; max_iterations per control
    step; on_unreachable: "stop" (report and exit non-zero, nothing written) or "continue"
    (report, write the replay with the flagged steps).
    """

    orientation: str = _IK.orientation
    tolerance: float = _IK.tolerance
    max_iterations: int = _IK.max_iterations
    on_unreachable: str = _IK.on_unreachable

    def __post_init__(self) -> None:
        if self.orientation not in ("hold", "free"):
            raise ConfigError(
                f'[ik] orientation must be "hold" or "free", got {self.orientation!r}'
            )
        _positive("ik", "tolerance", self.tolerance)
        if (
            isinstance(self.max_iterations, bool)
            or not isinstance(self.max_iterations, int)
            or not (1 <= self.max_iterations <= 10_000)
        ):
            raise ConfigError(
                f"[ik] max_iterations must be a whole number in 1..10000, "
                f"got {self.max_iterations!r}"
            )
        if self.on_unreachable not in ("stop", "continue"):
            raise ConfigError(
                f'[ik] on_unreachable must be "stop" or "continue", got {self.on_unreachable!r}'
            )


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
    tau_ext = "..." or force = "..."}).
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
        if not isinstance(self.name, str) or not self.name:
            raise ConfigError("[[agent]] name must be a non-empty string")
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
        if self.format not in RECORDING_FORMATS:
            raise ConfigError(
                f"[[agent]] {self.name}: format must be one of {list(RECORDING_FORMATS)}, "
                f"got {self.format!r}"
            )
        roles = {k for k, _ in self.datasets}
        if roles - {"t", "q", "x", "tau_ext", "force"}:
            raise ConfigError(
                f"[[agent]] {self.name}: datasets roles are t, q, x, tau_ext, force; got "
                f"{sorted(roles)}"
            )
        bad = set(self.name) & set("/=, \t\n")
        if bad:
            raise ConfigError(
                f"[[agent]] name {self.name!r} may not contain {sorted(bad)}; "
                "use letters, digits, _ or -"
            )


@dataclass(frozen=True)
class LinkConfig:
    """[[link]]: between two agents (first, second); formation: "distance" | "displacement"
    (None: [cooperation] formation); distance d [position units] of a distance link (None: the
    distance at the start of the demonstrations); offset = desired x_second - x_first
    [position units] of a displacement link (None: the demonstrated starts' difference);
    weight delta_ij [1]."""

    between: tuple[str, str]
    distance: float | None = None
    weight: float = 1.0
    formation: str | None = None
    offset: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        _positive("link", "distance", self.distance)
        _positive("link", "weight", self.weight)
        if self.between[0] == self.between[1]:
            raise ConfigError(
                f"[[link]] between must name two different agents, got {list(self.between)}"
            )
        if self.formation is not None and self.formation not in FORMATIONS:
            raise ConfigError(
                f'[[link]] {list(self.between)}: formation must be "distance" or '
                f'"displacement", got {self.formation!r}'
            )
        if self.offset is not None and (not self.offset or not any(self.offset)):
            raise ConfigError(
                f"[[link]] {list(self.between)}: offset must be [x, y, z] (one value per "
                f"position dimension, not all zero), got {list(self.offset)}"
            )

    def kind(self, team_default: str) -> str:
        """This link's formation kind, given the [cooperation] default; ConfigError when the
        link sets the key of the other kind (distance on a displacement link, or offset on a
        distance link)."""
        kind = self.formation or team_default
        where = f"[[link]] {list(self.between)}"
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
    dmp: DmpConfig = field(default_factory=DmpConfig)
    gp: GpConfig = field(default_factory=GpConfig)
    lwr: LwrConfig = field(default_factory=LwrConfig)
    cooperation: CooperationConfig = field(default_factory=CooperationConfig)
    record: RecordConfig = field(default_factory=RecordConfig)
    replay: ReplayConfig = field(default_factory=ReplayConfig)
    ik: IkConfig = field(default_factory=IkConfig)
    path: Path | None = None
    text: str = ""

    def __post_init__(self) -> None:
        if not self.agents:
            raise ConfigError("the config has no [[agent]]; add at least one [[agent]] with a name")
        if len(self.agents) > 10:
            raise ConfigError(f"at most 10 agents are supported, the config has {len(self.agents)}")
        names = [a.name for a in self.agents]
        dupes = sorted({n for n in names if names.count(n) > 1})
        if dupes:
            raise ConfigError(f"[[agent]] names must be unique; repeated: {dupes}")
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

    def dmp_params(self) -> DmpParams:
        """The core's DMP gains (eqs. (1)-(2)) from [dmp]."""
        d = self.dmp
        return DmpParams(alpha=d.alpha, beta=d.beta, gamma=d.gamma, tau=d.tau, s0=d.s0)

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
        )

    @property
    def kappa_max(self) -> float:
        """kappa_max as configured, or Table I's 5N."""
        k = self.cooperation.kappa_max
        return default_kappa_max(len(self.agents)) if k is None else float(k)


def _take(section: str, table: Any, cls: type, convert: Mapping[str, Any] | None = None) -> Any:
    """Build dataclass ``cls`` from a TOML table, rejecting unknown keys."""
    if not isinstance(table, dict):
        raise ConfigError(f"[{section}] must be a table, got {type(table).__name__}")
    allowed = {f.name for f in fields(cls)}
    for key in table:
        if key not in allowed:
            raise ConfigError(f"unknown key {key!r} in [{section}]; known keys: {sorted(allowed)}")
    kwargs = dict(table)
    for key, fn in (convert or {}).items():
        if key in kwargs:
            kwargs[key] = fn(kwargs[key])
    try:
        return cls(**kwargs)
    except TypeError as exc:  # e.g. a string where a number is expected
        raise ConfigError(f"[{section}] {exc}") from None


def _number(section: str, key: str) -> Any:
    def conv(v: Any) -> float:
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise ConfigError(f"[{section}] {key} must be a number, got {v!r}")
        return float(v)

    return conv


def _numbers(section: str, key: str) -> Any:
    def conv(v: Any) -> tuple[float, ...]:
        if not isinstance(v, list) or not all(
            isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x) for x in v
        ):
            raise ConfigError(f"[{section}] {key} must be a list of numbers, got {v!r}")
        return tuple(float(x) for x in v)

    return conv


def _strings(section: str, key: str) -> Any:
    def conv(v: Any) -> tuple[str, ...]:
        if not isinstance(v, list) or not v or not all(isinstance(x, str) and x for x in v):
            raise ConfigError(f"[{section}] {key} must be a list of names, got {v!r}")
        return tuple(v)

    return conv


def _datasets(v: Any) -> tuple[tuple[str, str], ...]:
    if not isinstance(v, dict) or not all(isinstance(p, str) and p for p in v.values()):
        raise ConfigError(f"[[agent]] datasets must be a table of dataset paths, got {v!r}")
    return tuple(sorted(v.items()))


def _optimize(value: Any) -> frozenset[str]:
    if value is True:
        return frozenset(HYPER_NAMES)
    if value is False:
        return frozenset()
    if isinstance(value, list) and all(isinstance(v, str) for v in value):
        return frozenset(value)
    raise ConfigError(f"[gp] optimize must be true, false or a list of names, got {value!r}")


def _num(section: str, *keys: str) -> dict[str, Any]:
    return {k: _number(section, k) for k in keys}


def _parse_toml(text: str, where: str, top: set[str], ignore: frozenset[str] = frozenset()) -> Any:
    """TOML text -> dict; unknown top-level keys (not in ``top`` or ``ignore``) are an error."""
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{where}: not valid TOML: {exc}") from None
    for key in raw:
        if key not in top | ignore:
            raise ConfigError(
                f"{where}: unknown key or section {key!r}; known: {sorted(top | ignore)}"
            )
    return raw


def _cooperation(raw: dict[str, Any]) -> CooperationConfig:
    return _take(
        "cooperation",
        raw.get("cooperation", {}),
        CooperationConfig,
        _num("cooperation", "kappa_max", "eta", "eta_max", "handover_rate", "certainty_floor"),
    )


def _replay(raw: dict[str, Any]) -> ReplayConfig:
    return _take(
        "replay",
        raw.get("replay", {}),
        ReplayConfig,
        _num("replay", "dt", "duration", "display_rate"),
    )


def _ik(raw: dict[str, Any]) -> IkConfig:
    return _take("ik", raw.get("ik", {}), IkConfig, _num("ik", "tolerance"))


def _links(raw: dict[str, Any], where: str) -> tuple[LinkConfig, ...]:
    links_raw = raw.get("link", [])
    if not isinstance(links_raw, list):
        raise ConfigError(f"{where}: links are given as [[link]] tables (an array), not [link]")

    def between(v: Any) -> tuple[str, str]:
        if not (isinstance(v, list) and len(v) == 2 and all(isinstance(s, str) for s in v)):
            raise ConfigError(f"[[link]] between must be two agent names, got {v!r}")
        return (v[0], v[1])

    links = []
    for i, lk in enumerate(links_raw):
        if "between" not in lk:
            raise ConfigError(f"[[link]] number {i + 1} has no between = [a, b]")
        links.append(
            _take(
                "link",
                lk,
                LinkConfig,
                {
                    "between": between,
                    "offset": _numbers("link", "offset"),
                    **_num("link", "distance", "weight"),
                },
            )
        )
    return tuple(links)


def config_from_text(text: str, base_dir: Path, path: Path | None = None) -> Config:
    """Parse TOML ``text``; relative recording paths are resolved against ``base_dir``."""
    where = str(path) if path else "config"
    top = {"dmp", "gp", "lwr", "cooperation", "record", "replay", "ik", "agent", "link"}
    raw = _parse_toml(text, where, top)
    dmp = _take(
        "dmp", raw.get("dmp", {}), DmpConfig, _num("dmp", "alpha", "beta", "gamma", "tau", "s0")
    )
    gp = _take(
        "gp",
        raw.get("gp", {}),
        GpConfig,
        {
            **{k: (lambda v, k=k: _hyper_tuple(k, v)) for k in HYPER_NAMES},
            **{f"{k}_bounds": (lambda v, k=k: _bounds(f"{k}_bounds", v)) for k in HYPER_NAMES},
            "optimize": _optimize,
        },
    )
    lwr = _take("lwr", raw.get("lwr", {}), LwrConfig)
    record = _take(
        "record",
        raw.get("record", {}),
        RecordConfig,
        _num(
            "record", "force_threshold", "hysteresis", "min_segment", "rate", "smooth_window",
            "savgol_window", "idle_speed",
        ),
    )  # fmt: skip

    def paths(v: Any) -> tuple[Path, ...]:
        items = v if isinstance(v, list) else [v]
        if not items or not all(isinstance(p, str) and p for p in items):
            raise ConfigError(f"[[agent]] recording must be a path or a list of paths, got {v!r}")
        return tuple((base_dir / p).resolve() for p in items)

    agents_raw = raw.get("agent", [])
    if not isinstance(agents_raw, list):
        raise ConfigError(f"{where}: agents are given as [[agent]] tables (an array), not [agent]")
    agents = []
    for i, a in enumerate(agents_raw):
        if "name" not in a:
            raise ConfigError(f"[[agent]] number {i + 1} has no name")
        agents.append(
            _take(
                "agent",
                a,
                AgentConfig,
                {
                    "recording": paths,
                    "base": _numbers("agent", "base"),
                    "tool": _numbers("agent", "tool"),
                    "q_init": _numbers("agent", "q_init"),
                    "joints": _strings("agent", "joints"),
                    "datasets": _datasets,
                },
            )
        )
    return Config(
        agents=tuple(agents),
        links=_links(raw, where),
        dmp=dmp,
        gp=gp,
        lwr=lwr,
        cooperation=_cooperation(raw),
        record=record,
        replay=_replay(raw),
        ik=_ik(raw),
        path=path,
        text=text,
    )


@dataclass(frozen=True)
class ReplaySettingsFile:
    """The replay-time tables of a config file, for ``gpdmp replay --config``: each holds only
    the keys the file sets (validated like a full config). links: per [[link]] its between
    and the keys it sets."""

    cooperation: dict[str, Any]
    replay: dict[str, Any]
    ik: dict[str, Any]
    links: tuple[dict[str, Any], ...]
    path: Path | None = None


def _present(obj: Any, table: Any) -> dict[str, Any]:
    """The fields of dataclass ``obj`` whose keys the TOML table sets."""
    return {k: getattr(obj, k) for k in (table or {})}


def replay_settings_from_text(text: str, path: Path | None = None) -> ReplaySettingsFile:
    """Read [cooperation], [replay], [ik] and [[link]] of a config (other tables are ignored,
    [[agent]] is not required)."""
    where = str(path) if path else "config"
    top = {"cooperation", "replay", "ik", "link"}
    raw = _parse_toml(text, where, top, frozenset({"dmp", "gp", "lwr", "record", "agent"}))
    links = _links(raw, where)
    return ReplaySettingsFile(
        cooperation=_present(_cooperation(raw), raw.get("cooperation")),
        replay=_present(_replay(raw), raw.get("replay")),
        ik=_present(_ik(raw), raw.get("ik")),
        links=tuple(
            {"between": lk.between, **_present(lk, table)}
            for lk, table in zip(links, raw.get("link", []), strict=True)
        ),
        path=path,
    )


def load_replay_settings(path: str | Path) -> ReplaySettingsFile:
    """``replay_settings_from_text`` of a file; ConfigError with the file name on a problem."""
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"--config: file {p} does not exist")
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"cannot read --config file {p}: {exc}") from None
    try:
        return replay_settings_from_text(text, p.resolve())
    except ConfigError as exc:
        msg = str(exc)
        raise ConfigError(msg if msg.startswith(str(p.resolve())) else f"{p}: {msg}") from None


def load_config(path: str | Path) -> Config:
    """Read and validate a config file. Raises ConfigError with the file name on any problem."""
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"config file {p} does not exist")
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"cannot read config file {p}: {exc}") from None
    try:
        return config_from_text(text, p.resolve().parent, p.resolve())
    except ConfigError as exc:
        msg = str(exc)
        raise ConfigError(msg if msg.startswith(str(p.resolve())) else f"{p}: {msg}") from None
