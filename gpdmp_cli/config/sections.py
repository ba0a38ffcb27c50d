"""The config's section tables, each a frozen dataclass that validates itself: [dmp], [gp],
[lwr], [cooperation], [record], [replay], [ik], [scene]. Names and defaults the core defines
are taken from the core; a message names the section and key and says what is expected."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, fields
from typing import Any

from gpdmp_cli.core.demos.preprocess import DERIVATIVES, RecordSettings
from gpdmp_cli.core.dmp.dmp import DmpParams
from gpdmp_cli.core.dmp.train_settings import EXACT_MAX, GP_METHODS
from gpdmp_cli.core.gp.hyper import HYPER_NAMES
from gpdmp_cli.core.gp.limits import MAX_BASIS
from gpdmp_cli.core.team.cooperation import ETA, ETA_SCHEMES, FORMATIONS, NORMALIZES, SCHEMES
from gpdmp_cli.core.team.model import (
    CONTROL_DT,
    DISPLAY_RATE,
    OBSTACLE_KINDS,
    SIGNAL_RATE,
    IkSettings,
    Obstacle,
    Scene,
)
from gpdmp_cli.errors import ConfigError

# The core's vocabulary (every name and default the core defines is taken from it)
_GAINS = DmpParams()  # Table I
_IK = IkSettings()
#: [cooperation] handover_rate unset: rho = HANDOVER_PER_ALPHA alpha (both per unit of tau),
#: the hand-over that much faster than the DMP's spring. A follower's velocity then differs
#: from the one its neighbour hands over by ~alpha / rho = 0.5 % of what its own spring asks,
#: and its formation error falls as 1 / rho (measured: Exp 2, right arm 59 / 3.0 / 1.05 / 0.37
#: / 0.34 mm at rho = 0 / 2 / 5 / 20 / 50 with Table I's alpha = 0.1, which this gives 20; a
#: held-out 12 s tray task with derived alpha = 2.08: relative position error 2.05 / 0.73 /
#: 0.23 mm at rho = 20 / 60 / 200). Capped so that the RK4 step stays well inside its limit
#: (``hand_over_rate``).
HANDOVER_PER_ALPHA = 200.0
#: The old fixed default, kept for the names that import it: Table I's alpha times the above.
HANDOVER_RATE = HANDOVER_PER_ALPHA * _GAINS.alpha
#: Default of [cooperation] certainty_floor [1] (sigma_hat units), chosen by measurement
#: (docs/model.md, "Carrying an object"): 0.01 removes the leader chatter where both agents are
#: certain (Exp 2: 163 switches in 45-55 s at 0, 1 at 0.01) at the least cost in tracking
#: (Sim 3 without hand-over: 0.44 / 0.68 / 1.32 at 0 / 0.01 / 0.05).
CERTAINTY_FLOOR = 0.01
RERUN_MODES = ("auto", "none", "save", "spawn", "connect", "serve")
RECORDING_FORMATS = ("auto", "cartesian_csv", "joint_csv", "fri_csv", "rosbag", "hdf5")


def hand_over_rate(alpha: float, tau: float, dt: float, spectral: float) -> float:
    """The derived velocity hand-over rho [1, per unit of tau]: HANDOVER_PER_ALPHA alpha, at
    most tau / (spectral dt), so that its mode (rate rho spectral / tau, ``spectral`` the
    bound on the link graph's largest Laplacian eigenvalue) takes at most 40 % of RK4's step
    limit at the control step dt [s]."""
    return min(HANDOVER_PER_ALPHA * alpha, tau / (max(spectral, 1.0) * dt))


def where(section: str) -> str:
    """How a message names a section: "dmp" -> "[dmp]"; a label such as "[[agent]] a:" as is."""
    return section if section.startswith("[") else f"[{section}]"


def as_float(v: int | float) -> float:
    """float(v), with an integer beyond float range as +-inf (so that it is refused as not
    finite rather than crashing)."""
    try:
        return float(v)
    except OverflowError:
        return math.inf if v > 0 else -math.inf


def _positive(section: str, key: str, value: float | None, *, allow_zero: bool = False) -> None:
    if value is None:
        return
    ok = value >= 0 if allow_zero else value > 0
    if not (isinstance(value, int | float) and math.isfinite(value) and ok):
        bound = ">= 0" if allow_zero else "> 0"
        raise ConfigError(f"{where(section)} {key} must be a finite number {bound}, got {value!r}")


def _whole(value: Any) -> bool:
    """Whether value is a whole number (an int, not a bool)."""
    return isinstance(value, int) and not isinstance(value, bool)


def _one_of(section: str, key: str, value: Any, allowed: Sequence[str]) -> None:
    """ConfigError unless value is one of allowed; the message lists them ('"a" or "b"', or
    'one of [...]' for more than three)."""
    if value in allowed:
        return
    if len(allowed) > 3:
        names = f"one of {list(allowed)}"
    else:
        quoted = [f'"{a}"' for a in allowed]
        names = ", ".join(quoted[:-1]) + f" or {quoted[-1]}"
    raise ConfigError(f"{where(section)} {key} must be {names}, got {value!r}")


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
            or not (v > 0 and math.isfinite(as_float(v)))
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


#: [ik] orientation choices.
IK_ORIENTATIONS = ("taught", "hold", "free")
#: [dmp] orientation choices.
DMP_ORIENTATIONS = ("auto", "off")


@dataclass(frozen=True)
class DmpConfig:
    """[dmp]: gains of eqs. (1)-(2). alpha, beta, gamma [1]; tau [s] (time scaling); s0 [1].
    alpha, beta, gamma None: derived from the team's longest demonstration at training
    (``core.dmp.dmp.gains_for_duration``; ``gpdmp train`` prints them). orientation: "auto"
    (learn the tool's orientation when every agent's demonstrations carry one,
    ``core.dmp.orientation``) or "off" (positions only, as the paper)."""

    alpha: float | None = None
    beta: float | None = None
    gamma: float | None = None
    tau: float = _GAINS.tau
    s0: float = _GAINS.s0
    orientation: str = "auto"

    def __post_init__(self) -> None:
        for f in fields(self):
            if f.name != "orientation" and getattr(self, f.name) is not None:
                _positive("dmp", f.name, getattr(self, f.name))
        _one_of("dmp", "orientation", self.orientation, DMP_ORIENTATIONS)

    @property
    def derived(self) -> tuple[str, ...]:
        """The gains to derive from the demonstrations (those not given)."""
        return tuple(k for k in ("alpha", "beta", "gamma") if getattr(self, k) is None)


@dataclass(frozen=True)
class GpConfig:
    """[gp]: the forcing-term regressor.

    Hyperparameters are in the units of the forcing targets (signal_std, noise_std) and of the
    GP input (lengthscale: log-phase units, or phase units with ``input = "phase"``). None means
    "derive from the data" (the chosen values are printed by ``gpdmp train``). rest_after_end:
    the forcing term rests (f = 0) after each demonstration's end, as if the arm had been held
    at its goal for REST_FRACTION of the demonstration's duration longer (``core.dmp.dmp``);
    false: only the recorded samples are fitted.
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
    rest_after_end: bool = True

    def __post_init__(self) -> None:
        if not isinstance(self.rest_after_end, bool):
            raise ConfigError(
                f"[gp] rest_after_end must be true or false, got {self.rest_after_end!r}"
            )
        _one_of("gp", "method", self.method, GP_METHODS)
        if not (_whole(self.exact_max) and 1 <= self.exact_max <= 8_000):
            raise ConfigError(
                f"[gp] exact_max must be a whole number in 1..8000 (the exact GP is O(m^3)), "
                f"got {self.exact_max!r}"
            )
        mb = self.max_basis
        if not (_whole(mb) and 16 <= mb <= 8_192):
            raise ConfigError(
                f"[gp] max_basis must be a whole number in 16..8192 (the reduced-rank GP costs "
                f"O(max_basis^3) per likelihood evaluation), got {mb!r}"
            )
        _one_of("gp", "regressor", self.regressor, ("gp", "lwr"))
        _one_of("gp", "input", self.input, ("log_phase", "phase"))
        unknown = set(self.optimize) - set(HYPER_NAMES)
        if unknown:
            raise ConfigError(
                f"[gp] optimize names unknown hyperparameter(s) {sorted(unknown)}; "
                f"use true, false or a list of {list(HYPER_NAMES)}"
            )
        if not _whole(self.restarts):
            raise ConfigError(f"[gp] restarts must be a whole number >= 0, got {self.restarts!r}")
        if not 0 <= self.restarts <= 50:
            raise ConfigError(f"[gp] restarts must be between 0 and 50, got {self.restarts}")


@dataclass(frozen=True)
class LwrConfig:
    """[lwr]: the locally weighted regression baseline (normalised Gaussian basis functions).

    n_basis: number of basis functions; None derives it from the data (see ``core.gp.lwr``).
    """

    n_basis: int | None = None

    def __post_init__(self) -> None:
        if self.n_basis is not None and not (_whole(self.n_basis) and self.n_basis >= 2):
            raise ConfigError(f"[lwr] n_basis must be a whole number >= 2, got {self.n_basis!r}")


@dataclass(frozen=True)
class CooperationConfig:
    """[cooperation]: eqs. (5)-(7) and (12)-(16).

    kappa_max [1]: team total for "constant" and "dynamic", each follower's gain for "leader";
    None means Table I's 5N. eta [1]: the constant phase-slowing gain of eq. (6); eta_max [1]: its
    bound for ``eta_scheme = "dynamic"`` (None: eta). formation: every link's kind unless the
    link sets its own ("distance": eq. (7); "displacement": the whole relative position;
    "pose": the relative pose of two tool frames; None: "pose" between agents whose
    demonstrations carry an orientation, else "displacement").
    handover_rate [1/s at tau = 1 s]: the velocity hand-over rho (0: the paper's model; None:
    HANDOVER_PER_ALPHA x the DMP's alpha, capped for the control step, ``hand_over_rate``);
    certainty_floor [1]: eps added to every sigma_hat in eq. (16) and the margin by which a new
    leader must be more certain (0: the paper's model). Paper mode: formation = "distance",
    handover_rate = 0, certainty_floor = 0 (see ``core.team.cooperation``).
    """

    scheme: str = "dynamic"
    kappa_max: float | None = None
    normalize: str = "team"
    eta: float = ETA
    eta_scheme: str = "constant"
    eta_max: float | None = None
    formation: str | None = None
    handover_rate: float | None = None
    certainty_floor: float = CERTAINTY_FLOOR

    def __post_init__(self) -> None:
        _one_of("cooperation", "scheme", self.scheme, SCHEMES)
        _one_of("cooperation", "normalize", self.normalize, NORMALIZES)
        _one_of("cooperation", "eta_scheme", self.eta_scheme, ETA_SCHEMES)
        if self.formation is not None:
            _one_of("cooperation", "formation", self.formation, FORMATIONS)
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
class RecordConfig(RecordSettings):
    """[record]: turning recordings into demonstrations.

    force_threshold [N]: a sample becomes training data while the external force norm is above
    it; hysteresis [N] (>= 0, < force_threshold): once on, it stays on until the force drops
    below force_threshold - hysteresis; min_segment [s]: training segments shorter than this
    are dropped (sensor noise must not chop the data into slivers); rate [Hz] (None: keep the
    recorded rate); derivative: "auto" (a smoother fitted to the recording's own noise and
    rate, ``core.demos.smoothing``), "central" (moving average of smooth_window [s], 0: none, +
    central differences) or "savgol" (Savitzky-Golay) with savgol_window [s] (None: 0.2 s)
    and savgol_order; trim_idle: drop the idle start and end (tool speed below idle_speed
    [unit/s]; None: 2 % of the peak speed). The fields and their defaults are the core's
    (``core.demos.preprocess.RecordSettings``); this class checks them.
    """

    def __post_init__(self) -> None:
        _positive("record", "force_threshold", self.force_threshold, allow_zero=True)
        _positive("record", "hysteresis", self.hysteresis, allow_zero=True)
        _positive("record", "min_segment", self.min_segment, allow_zero=True)
        _positive("record", "rate", self.rate)
        _positive("record", "smooth_window", self.smooth_window, allow_zero=True)
        _positive("record", "savgol_window", self.savgol_window)
        _positive("record", "idle_speed", self.idle_speed)
        if self.hysteresis > 0 and self.hysteresis >= self.force_threshold:
            raise ConfigError(
                f"[record] hysteresis ({self.hysteresis} N) must be below force_threshold "
                f"({self.force_threshold} N)"
            )
        _one_of("record", "derivative", self.derivative, DERIVATIVES)
        if not (_whole(self.savgol_order) and 2 <= self.savgol_order <= 7):
            raise ConfigError(f"[record] savgol_order must be 2..7, got {self.savgol_order!r}")
        if not isinstance(self.trim_idle, bool):
            raise ConfigError(f"[record] trim_idle must be true or false, got {self.trim_idle!r}")


@dataclass(frozen=True)
class ReplayConfig:
    """[replay]: dt [s] control step; duration [s] (None: 1.5 x the demonstration, scaled by
    tau); rerun: "auto" (save an .rrd when the agents have robots, else none), "none", "save",
    "spawn", "connect", "serve"; display_rate [Hz] of the 3-D scene in Rerun; signal_rate [Hz]
    of the signals in Rerun, each logged as per-bin min/max (every spike kept)."""

    dt: float = CONTROL_DT
    duration: float | None = None
    rerun: str = "auto"
    display_rate: float = DISPLAY_RATE
    signal_rate: float = SIGNAL_RATE

    def __post_init__(self) -> None:
        _positive("replay", "dt", self.dt)
        _positive("replay", "duration", self.duration)
        _positive("replay", "display_rate", self.display_rate)
        _positive("replay", "signal_rate", self.signal_rate)
        _one_of("replay", "rerun", self.rerun, RERUN_MODES)


@dataclass(frozen=True)
class IkConfig:
    """[ik]: inverse kinematics of the robot replay.

    orientation: "taught" (track the reproduced orientation, a 6-D IK), "hold" (keep the tool
    orientation of the start, as the paper locked rotations) or "free" (position only); None:
    "taught" for a model that learnt orientations, else "hold"; tolerance [m] on the tool
    position; max_iterations per control
    step; on_unreachable: "stop" (report and exit non-zero, nothing written) or "continue"
    (report, write the replay with the flagged steps); min_distance [m]: a replay whose
    collision capsules come closer than this warns (``robot.collision``); avoid (default
    true): then the arms are solved again, kept min_distance apart through the IK's null space
    (``robot.avoid``), the tools still on their targets.
    """

    orientation: str | None = None
    tolerance: float = _IK.tolerance
    max_iterations: int = _IK.max_iterations
    on_unreachable: str = _IK.on_unreachable
    min_distance: float = _IK.min_distance
    avoid: bool = _IK.avoid

    def __post_init__(self) -> None:
        _positive("ik", "min_distance", self.min_distance, allow_zero=True)
        if not isinstance(self.avoid, bool):
            raise ConfigError(f"[ik] avoid must be true or false, got {self.avoid!r}")
        if self.orientation is not None:
            _one_of("ik", "orientation", self.orientation, IK_ORIENTATIONS)
        _positive("ik", "tolerance", self.tolerance)
        if not (_whole(self.max_iterations) and 1 <= self.max_iterations <= 10_000):
            raise ConfigError(
                f"[ik] max_iterations must be a whole number in 1..10000, "
                f"got {self.max_iterations!r}"
            )
        _one_of("ik", "on_unreachable", self.on_unreachable, ("stop", "continue"))


def _point(section: str, key: str, value: Any) -> tuple[float, float, float]:
    """[x, y, z] of finite numbers [m], or ConfigError naming the key."""
    if not (
        isinstance(value, list | tuple)
        and len(value) == 3
        and all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)
        and all(math.isfinite(as_float(v)) for v in value)
    ):
        raise ConfigError(f"{where(section)} {key} must be [x, y, z] in metres, got {value!r}")
    return (float(value[0]), float(value[1]), float(value[2]))


@dataclass(frozen=True)
class ObstacleConfig:
    """[[scene.obstacle]]: kind "sphere" (center, radius), "capsule" (a, b: the ends of its
    axis, radius) or "box" (center, size: its edge lengths along its own x, y, z, rpy: its
    roll, pitch, yaw [rad] in the world, default [0, 0, 0]), in the world frame [m]."""

    kind: str
    radius: float | None = None
    center: Any = None
    a: Any = None
    b: Any = None
    size: Any = None
    rpy: Any = None

    def __post_init__(self) -> None:
        sec = "[[scene.obstacle]]"
        _one_of(sec, "kind", self.kind, OBSTACLE_KINDS)
        need = {"sphere": ("center", "radius"), "capsule": ("a", "b", "radius"),
                "box": ("center", "size")}[self.kind]  # fmt: skip
        allowed = need + (("rpy",) if self.kind == "box" else ())
        for key in ("center", "a", "b", "radius", "size", "rpy"):
            given = getattr(self, key) is not None
            if given and key not in allowed:
                takes = ", ".join(need[:-1]) + " and " + need[-1]
                extra = " (and rpy)" if self.kind == "box" else ""
                raise ConfigError(f"{sec} a {self.kind} takes {takes}{extra}, not {key}")
            if not given and key in need:
                raise ConfigError(f"{sec} a {self.kind} needs {key}")
        if self.radius is not None:
            _positive(sec, "radius", self.radius)
        for key in ("center", "a", "b", "rpy"):
            if getattr(self, key) is not None:
                _point(sec, key, getattr(self, key))
        if self.size is not None and not all(v > 0 for v in _point(sec, "size", self.size)):
            raise ConfigError(f"{sec} size must be three edge lengths > 0 m, got {self.size!r}")

    def obstacle(self) -> Obstacle:
        """The core's Obstacle (a sphere's and a box's a = b = the centre)."""
        sec = "[[scene.obstacle]]"
        a = _point(sec, "a", self.center if self.kind in ("sphere", "box") else self.a)
        b = a if self.kind in ("sphere", "box") else _point(sec, "b", self.b)
        if self.kind == "box":
            half = tuple(0.5 * v for v in _point(sec, "size", self.size))
            rpy = (0.0, 0.0, 0.0) if self.rpy is None else _point(sec, "rpy", self.rpy)
            return Obstacle("box", a, b, 0.0, half, rpy)  # type: ignore[arg-type]
        return Obstacle(self.kind, a, b, float(self.radius or 0.0))


@dataclass(frozen=True)
class SceneConfig:
    """[scene]: what the arms must not touch besides each other (``robot.collision``). floor
    [m]: the plane z = floor (None: no floor); object_radius [m]: the carried object of each
    link between two arms, a capsule between the tools (None: 0.1 x the link's distance);
    obstacle: the [[scene.obstacle]] tables."""

    floor: float | None = None
    object_radius: float | None = None
    obstacle: tuple[ObstacleConfig, ...] = ()

    def __post_init__(self) -> None:
        if self.floor is not None and not (
            isinstance(self.floor, int | float) and math.isfinite(self.floor)
        ):
            raise ConfigError(f"[scene] floor must be a finite number [m], got {self.floor!r}")
        _positive("scene", "object_radius", self.object_radius)

    def scene(self) -> Scene:
        """The core's Scene."""
        floor = None if self.floor is None else float(self.floor)
        return Scene(floor, tuple(o.obstacle() for o in self.obstacle), self.object_radius)
