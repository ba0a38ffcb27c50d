"""A taught team run online, one control cycle at a time: ``gpdmp_cli.Team``.

    team = Team.load("model.h5", cooperation="dynamic")
    team.reset()                              # start, goal: the model's (or given)
    while running:                            # once per control cycle, e.g. at 1 kHz
        out = team.step(0.001, measured={"left": q_left_measured})
        send(out["left"].q)                   # the joint command (None without a robot)

Each ``step`` advances the cooperative DMP (the compiled RK4 step of ``gpdmp replay``,
``core.team.rollout_kernel``) by dt and solves each arm's IK for the new command, warm-started
from the last cycle with the replay's first-order predictor. Without measurements (or with
``measured`` equal to the commands) it reproduces the offline replay sample by sample.

Feedback (Ijspeert et al., Neural Computation 2013, "phase stopping", extended to the team
and to the pose): over the agents that report a measurement, e = max_i ‖x_meas,i - x_i‖ (the
position error, in the position unit) and, over those that report an orientation (a
quaternion, or joint angles of an arm whose IK tracks the taught orientation), θ = max_i
∠(R_i^T R_meas,i) [deg] (the angle between commanded and measured tool orientation); every
agent's DMP runs at the rate

    r = 1 / (1 + 999 u²),  u = max(u_x, u_θ),
    u_x = max(0, e - e_ok) / (hold_error - e_ok),   e_ok = hold_error / 4,
    u_θ = max(0, θ - θ_ok) / (hold_angle - θ_ok),   θ_ok = hold_angle / 4

(time slows to 0.1 % at a position error of hold_error or an orientation error of
hold_angle, not at all below a quarter of them, the error of a servo that lags a little
behind; hold_error defaults to 1 % of the demonstrations' largest range, hold_angle to 2°),
that is, the step integrates dt r instead of dt: the whole team, its phases and its
couplings included, slows together, so one arm held back holds the others in formation. r
follows that target through a first-order lag of ``rate_time`` (0.1 s), so that stopping and
resuming do not step the commanded velocities.
``pull_rate`` k [1/s] also moves each measured agent's DMP position towards its measurement,
x <- x + (1 - e^(-k dt)) (x_meas - x) (0, the default: the command is not pulled; the
orientation is not pulled). Measurements are read into preallocated buffers and the errors,
the pull and r computed in one compiled call (``online_kernel.feedback``); joint angles go
through the compiled chain FK (``robot.online_ik.measured_pose``): nothing is allocated
per cycle for an array measurement. Both are
inputs that vanish when the robots follow their commands: Proposition 1 (convergence to the
goals) holds for the time-rescaled system as it is (a positive rescaling of time does not move
an equilibrium), and the pull only moves the state, from which the DMP converges as from any
start.

Changes while running: ``set_goal`` (the goal enters the acceleration z', so the commanded
velocity stays continuous; with orientation the rotation coordinates are re-expressed about
the new goal orientation, the tool's rotation and angular velocity unchanged), ``set_tau``
(z <- z + (tau' - tau) x', so that x' = (z + kappa c) / tau is continuous) and ``set_link``
(a re-grasp). The coupling c enters the velocity itself, so a link's kept offset r changed at
once would step every commanded velocity by kappa delta |r' - r| / tau (Exp 2, 5 cm: 0.5
m/s in one step); set_link instead moves it by a minimum-jerk blend r(s) = r + sigma(s)(r' -
r), sigma = 10 s³ - 15 s⁴ + 6 s⁵, s = (own time since the call) / D (D = ``duration``, 2 s;
a pose link's rotation R exp(sigma log(R^T R'))): the velocity then changes per step by at
most kappa_max delta (15/8) |r' - r| dt / (tau D) beyond the DMP's own change.

Shapes: N agents, n positions, n_state = n (+ 3 rotation coordinates), nq joints.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from gpdmp_cli.core.demos.quaternion import (
    exp_map,
    log_map,
    matrix_from_quat,
    normalised,
    quat_from_matrix,
)
from gpdmp_cli.core.dmp.orientation import coordinates, quaternions
from gpdmp_cli.core.team.cooperation import left_jacobian, left_jacobian_inv
from gpdmp_cli.core.team.model import TeamModel
from gpdmp_cli.core.team.online_kernel import evaluate as _evaluate_state
from gpdmp_cli.core.team.online_kernel import feedback as _feedback_rate
from gpdmp_cli.core.team.online_kernel import step as _step
from gpdmp_cli.core.team.replay import team_start
from gpdmp_cli.core.team.rollout import _push_table, pack_team
from gpdmp_cli.core.team.rollout_kernel import RK4_STEP_LIMIT, Outputs, work_arrays
from gpdmp_cli.errors import ReplayError

#: The default hold_error, as a fraction of the demonstrations' largest range: at an error of
#: 1 % of the movement the team all but stops.
HOLD_FRACTION = 0.01
#: The phase-stopping rate r = 1 / (1 + STOP_GAIN u²), u = max(0, e - e_ok) / (hold_error -
#: e_ok), e the largest measured error: 0.1 % of the speed at e = hold_error (an arm held
#: back for 5 s in Exp 2: the team runs at 4.8 % of its speed; with 99, 9.1 %) ...
STOP_GAIN = 999.0
#: The rate follows its target through a first-order lag of this time constant [s] (Team's
#: rate_time): resuming after a hold over ~0.1 s instead of in one control step (Exp 3, an arm
#: released at 10 s: a joint acceleration of 19.6 rad/s^2, 3x the LWR's limit, with a jump).
RATE_TIME = 0.1
#: ... and none below e_ok = OK_FRACTION hold_error, the error a lagging servo makes while it
#: follows (Exp 2 through a 50 ms lag: 0.3 mm of a 4 mm hold_error) and that should not slow
#: the team.
OK_FRACTION = 0.25
#: The orientation error [deg] at which the team all but stops, as hold_error for positions
#: (none below OK_FRACTION of it, 0.5°): Exp 3's tools turn at up to 3.6°/s, 0.18° behind a
#: 50 ms lag; and at the 6-D IK's weight of 0.1 m/rad (tolerance / angle tolerance) 2° counts
#: as 3.5 mm, about Exp 3's hold_error of 4 mm.
HOLD_ANGLE = 2.0


#: The default duration [s] of a set_link blend (of the team's own time): a 5 cm re-grasp
#: then moves the tools apart at up to 15/8 x 5 cm / 2 s = 4.7 cm/s and accelerates them by
#: at most 5.8 x 5 cm / (2 s)² = 0.072 m/s², half of Exp 3's own largest acceleration.
LINK_BLEND = 2.0


@dataclass(eq=False)
class _Blend:
    """A link's kept relative pose on its way to a new one (``Team.set_link``): link e, its
    values at the start (``Team._link_view``) and their change, the pose link's rotation at
    the start (3, 3) and the turn to the new one (a rotation vector [rad], or None), the
    duration [s] and the team's own time elapsed since the start [s]."""

    e: int
    start: np.ndarray
    change: np.ndarray
    rot: np.ndarray | None
    turn: np.ndarray | None
    duration: float
    elapsed: float = 0.0


#: The kind of a measurement of joint angles (``Team._accepts``; 1: a position, 2: a pose).
_JOINTS = 3


def _vector(value: Any) -> np.ndarray:
    """value as a contiguous float64 vector (the array itself when it is one: no copy)."""
    v = np.ascontiguousarray(value, dtype=np.float64)
    return v if v.ndim == 1 else v.reshape(-1)


@dataclass(eq=False)
class AgentCommand:
    """What ``Team.step`` returns per agent; the arrays are views that the next step
    overwrites (copy them to keep them). x, xd (n,): commanded position [unit] and velocity
    [unit/s]; quat (4,): commanded orientation (w, x, y, z), or None without orientation; q
    (nq,): the joint command [rad] from the IK, or None without a robot."""

    name: str
    x: np.ndarray
    xd: np.ndarray
    quat: np.ndarray | None
    q: np.ndarray | None
    _team: Team
    _i: int

    @property
    def sigma_hat(self) -> float:
        """Normalised predictive std in [0, 1] (NaN without a GP variance)."""
        return float(self._team._rec.sigma[1, self._i])

    @property
    def kappa(self) -> float:
        return float(self._team._rec.kappa[1, self._i])

    @property
    def phase(self) -> float:
        """The phase s (not ln s)."""
        return math.exp(float(self._team._lns[self._i]))


class _Arm:
    """One arm's online IK: its robot, its compiled state (``robot.online_ik``)."""

    def __init__(self, team: TeamModel, i: int) -> None:
        from gpdmp_cli.robot.chain import chain_of
        from gpdmp_cli.robot.models import load_robot

        spec = team.agents[i].robot
        assert spec is not None
        self.robot = load_robot(spec.robot, spec.base, spec.tool)
        chain = chain_of(self.robot.model, self.robot.tool_frame)
        if chain is None:
            raise ReplayError(
                f"agent {team.agents[i].name!r}: the online IK needs a serial chain of revolute "
                f"joints; {self.robot.name} is not one"
            )
        self.chain = chain
        ik = team.ik
        self.taught = ik.orientation == "taught"
        self.hold = ik.orientation == "hold"
        self.tol = ik.tolerance
        self.max_iter = ik.max_iterations
        self.q_init = (
            self.robot.q_neutral if spec.q_init is None else np.asarray(spec.q_init, dtype=float)
        )
        self.q = np.zeros(self.robot.nq)
        self.q_measured = np.zeros(self.robot.nq)  # the joints a cycle measured (Team._take)

    def start(self, x_row: np.ndarray, rot: np.ndarray | None, measured: np.ndarray) -> None:
        """The start configuration for the first target, as ``robot.arms`` solves it, and a
        fresh compiled state with the DLS parameters of the trajectory (``robot.ik``). x_row
        (n_state,), rot (3, 3) (None without orientation): the team's rows of this arm, which
        every cycle's IK reads; measured (7,): the team's buffer row for the FK of
        q_measured."""
        from gpdmp_cli.robot.ik import solve_point
        from gpdmp_cli.robot.models import tool_pose
        from gpdmp_cli.robot.online_ik import arm_state

        x, R = x_row[:3].copy(), None if rot is None else rot.copy()
        taught = self.taught and R is not None
        q0, _, _ = solve_point(self.robot, x, self.q_init, hold_orientation=self.hold,
                               tol=self.tol, R_world=R if taught else None)  # fmt: skip
        self.q[:] = q0
        nq = self.robot.nq
        target = np.empty((1, 3, 3))
        target[0] = R if taught else tool_pose(self.robot, q0).rotation
        track = taught or self.hold
        weight = self.tol / 1e-4 if taught else 1.0
        self.state = arm_state(
            placements=self.chain.placements, axes=self.chain.axes, tool=self.chain.tool,
            q=self.q, q1=np.zeros(nq), q2=np.zeros(nq),
            lims=np.ascontiguousarray(np.stack([self.robot.lower, self.robot.upper])),
            par=np.array([self.tol, 1e-4, 1e-6, 1.0 if track else 0.0, weight]),
            P=np.zeros((1, 3)), R=target, Q=np.zeros((1, nq)), res=np.zeros((2, 1)),
            conv=np.zeros(1, dtype=np.bool_), its=np.zeros(1, dtype=np.int64), k=0,
            conv1=False, conv2=False, max_iter=int(self.max_iter), taught=bool(taught),
            x=x_row, rot=np.zeros((3, 3)) if rot is None else rot, qm=self.q_measured,
            meas=measured,
        )  # fmt: skip


class Team:
    """A trained team, stepped once per control cycle (module docstring). Build it with
    :meth:`load`; ``agents`` lists the agent names in order."""

    def __init__(
        self,
        team: TeamModel,
        *,
        tau: float | None = None,
        dt: float | None = None,
        robots: bool = True,
        hold_error: float | None = None,
        hold_angle: float = HOLD_ANGLE,
        pull_rate: float = 0.0,
        rate_time: float = RATE_TIME,
    ) -> None:
        self.model = team
        self.agents: tuple[str, ...] = tuple(team.names)
        self._index = {name: i for i, name in enumerate(self.agents)}
        self.dt = float(team.dt if dt is None else dt)
        self._tau_arg = tau
        self._robots = robots and team.has_robots
        if not (math.isfinite(self.dt) and self.dt > 0):
            raise ReplayError(f"dt must be a finite number > 0 s, got {dt}")
        if not (math.isfinite(pull_rate) and pull_rate >= 0):
            raise ReplayError(f"pull_rate must be a number >= 0 [1/s], got {pull_rate}")
        self.pull_rate = float(pull_rate)
        if not (math.isfinite(rate_time) and rate_time > 0):
            raise ReplayError(f"rate_time must be a number > 0 [s], got {rate_time}")
        self.rate_time = float(rate_time)
        span = max(float(np.max(np.ptp(np.concatenate([d.x for d in a.demos]), axis=0)))
                   for a in team.agents)  # fmt: skip
        self.hold_error = HOLD_FRACTION * span if hold_error is None else float(hold_error)
        if not (math.isfinite(self.hold_error) and self.hold_error > 0):
            raise ReplayError(f"hold_error must be > 0 (position unit), got {hold_error}")
        if not (math.isfinite(hold_angle) and 0 < hold_angle <= 180):
            raise ReplayError(f"hold_angle must be in (0, 180] degrees, got {hold_angle}")
        self.hold_angle = float(hold_angle)
        self._arms = [_Arm(team, i) if self._robots and a.robot is not None else None
                      for i, a in enumerate(team.agents)]  # fmt: skip
        self.reset()

    @classmethod
    def load(
        cls,
        path: str | Path,
        *,
        config: str | Path | None = None,
        cooperation: str | None = None,
        formation: str | None = None,
        kappa_max: float | None = None,
        handover_rate: float | None = None,
        certainty_floor: float | None = None,
        eta: float | None = None,
        tau: float | None = None,
        dt: float | None = None,
        robots: bool = True,
        hold_error: float | None = None,
        hold_angle: float = HOLD_ANGLE,
        pull_rate: float = 0.0,
        rate_time: float = RATE_TIME,
    ) -> Team:
        """Read a model file (checked as ``gpdmp replay`` reads it) with the replay's
        options as keywords (None: the model's): config, a file of replay-time settings as
        ``--config`` ([cooperation], [replay], [ik], [[link]]; a keyword wins over it), and
        the cooperation flags. tau [s/s]; dt [s]: the default
        control step (None: the model's); robots: solve the arms' IK; hold_error [position
        unit], hold_angle [deg], pull_rate [1/s] and rate_time [s]: the feedback of the module
        docstring (hold_error None: 1 % of the demonstrations' largest range)."""
        from gpdmp_cli.config import load_replay_settings
        from gpdmp_cli.pipeline.checked_model import read_checked_model
        from gpdmp_cli.pipeline.replay_settings import (
            CooperationFlags,
            check_flags,
            replay_settings,
        )

        flags = CooperationFlags(formation, kappa_max, eta, handover_rate, certainty_floor)
        check_flags(flags)
        settings = None if config is None else load_replay_settings(config)
        team = replay_settings(read_checked_model(path), settings, flags)
        if cooperation is not None:
            team = dataclasses.replace(
                team, cooperation=dataclasses.replace(team.cooperation, scheme=cooperation)
            )
        return cls(team, tau=tau, dt=dt, robots=robots, hold_error=hold_error,
                   hold_angle=hold_angle, pull_rate=pull_rate, rate_time=rate_time)  # fmt: skip

    # --- state ---------------------------------------------------------------------------

    def reset(
        self,
        start: Mapping[str, Any] | None = None,
        goal: Mapping[str, Any] | None = None,
    ) -> dict[str, AgentCommand]:
        """Back to the start (the model's, or {agent: values} as --start / --goal: n
        positions, or n + 4 with a quaternion qw, qx, qy, qz); returns the commands at t = 0
        (the arms' start configurations solved)."""
        from gpdmp_cli.core.team.online_kernel import online_state

        ts = team_start(self.model, goal, start, self._tau_arg)
        self._ts = ts
        self._packed = pack_team(ts.dyn, self.model.cooperation, ts.goal_state, ts.goal_rot)
        N, n = ts.x0.shape
        self._n_pos = ts.n_pos
        self._x = np.ascontiguousarray(ts.x0, dtype=float).copy()
        self._z = np.ascontiguousarray(ts.z0, dtype=float).copy()
        self._lns = np.array([math.log(d.params.s0) for d in ts.dyn])

        def outputs(T: int) -> Outputs:
            return Outputs(
                x=np.empty((T, N, n)), xd=np.empty((T, N, n)), c=np.empty((T, N, n)),
                lns=np.empty((T, N)), sigma=np.empty((T, N)), kappa=np.empty((T, N)),
                eta=np.empty((T, N)), leader=np.empty(T, dtype=np.int64),
            )  # fmt: skip

        self._rec = outputs(2)  # a step's start and end: row 1 is the current state's
        rec0 = outputs(1)
        oriented = ts.goal_quat is not None
        # the frames the rotation coordinates are about (the kernel's goal_quat) and the goals
        frames = ts.frame_quat if ts.frame_quat is not None else ts.goal_quat
        self._goal_quat = frames.copy() if frames is not None else np.zeros((N, 0))
        self._goals_q = None if ts.goal_quat is None else ts.goal_quat.copy()
        self._quat = np.zeros((N, 4 if oriented else 0))
        self._rot = np.zeros((N, 3, 3))
        self._oriented = oriented
        self._feedback_buffers(N)
        self._state = online_state(
            x=self._x, z=self._z, lns=self._lns, lead=np.full(1, -1, dtype=np.int64),
            ag=self._packed.agents, lk=self._packed.links, gn=self._packed.gains,
            pushes=_push_table((), N, n, 1.0, 0), wk=work_arrays(N, n),
            kx=np.empty((4, N, n)), kz=np.empty((4, N, n)), kl=np.empty((4, N)),
            xs=self._x.copy(), zs=self._z.copy(), ls=self._lns.copy(), rec=self._rec,
            rec0=rec0, need_sigma=bool(self._packed.need_sigma), n_pos=int(self._n_pos),
            goal_quat=self._goal_quat, quat=self._quat, rot=self._rot, meas=self._meas,
            kinds=self._kinds, fb=self._par, pose=True if self._packed.links.any_pose else None,
        )  # fmt: skip
        self._tau_ratio = 1.0  # the fastest rate grows as tau shrinks (set_tau)
        self._blends: list[_Blend] = []  # set_link's blends under way
        self.t = 0.0
        self.rate = 1.0
        self._evaluate()
        self._out = {}
        self._ik = [arm for arm in self._arms if arm is not None]
        if self._ik:  # Pinocchio and the IK kernels only for a team with arms
            from gpdmp_cli.robot.online_ik import measured_pose, solve

            self._solve_ik = solve
            self._measured_pose = measured_pose
        for i, name in enumerate(self.agents):
            arm = self._arms[i]
            if arm is not None:
                arm.start(self._x[i], self._rot[i] if oriented else None, self._rows[i])
            self._out[name] = AgentCommand(
                name=name, x=self._rec.x[1, i, : self._n_pos], xd=self._rec.xd[1, i, : self._n_pos],
                quat=self._quat[i] if oriented else None,
                q=None if arm is None else arm.q, _team=self, _i=i,
            )  # fmt: skip
        self._solve_arms()
        return self._out

    def _feedback_buffers(self, N: int) -> None:
        """The buffers of a cycle's measurements (``online_kernel.feedback``): per agent its
        position (+ quaternion) and kind, and the feedback's parameters."""
        self._meas = np.zeros((N, self._n_pos + 4))
        self._kinds = np.zeros(N, dtype=np.int64)
        n = self._n_pos
        # an array measurement by its size: n a position, n + 4 a pose (no robot: an arm's
        # n + 4 may be its joints), nq an arm's joint angles
        self._accepts = [{n: 1, **({n + 4: 2} if self._oriented and a is None else {}),
                          **({a.robot.nq: _JOINTS} if a is not None else {})}
                         for a in self._arms]  # fmt: skip
        self._rows = list(self._meas)  # views made once: (n + 4,), (n,), (4,) per agent
        self._row_pos = [r[: self._n_pos] for r in self._rows]
        self._row_quat = [r[self._n_pos :] for r in self._rows]
        ok, ok_angle = OK_FRACTION * self.hold_error, OK_FRACTION * math.radians(self.hold_angle)
        self._par = np.array([0.0, ok, self.hold_error, ok_angle, math.radians(self.hold_angle),
                              STOP_GAIN])  # fmt: skip

    def _evaluate(self) -> None:
        """The commands and signals at the current state (the replay's stage 0)."""
        _evaluate_state(self._state)

    def _solve_arms(self) -> None:
        for arm in self._ik:
            self._solve_ik(arm.state)  # its target: its rows of the team's state

    # --- the control cycle ---------------------------------------------------------------

    def step(
        self, dt: float | None = None, measured: Mapping[str, Any] | None = None
    ) -> dict[str, AgentCommand]:
        """Advance the team by dt [s] (None: the default control step) and return the new
        commands {agent: AgentCommand}. measured: {agent: what the robot measures now}: its
        joint angles (nq,) [rad] for an agent with a robot (turned into the tool pose by the
        compiled forward kinematics), or its tool position (n,) (n + 4 with a quaternion w,
        x, y, z for an agent without a robot), or a dict {"q": ...} or {"x": ..., "quat":
        ...}. The feedback (module docstring) uses the tool position and, where the model has
        orientation, the measured orientation (a quaternion, or the FK of the joint angles
        where the IK tracks the taught orientation)."""
        h = self.dt if dt is None else float(dt)
        if not (math.isfinite(h) and h > 0):
            raise ReplayError(f"dt must be a finite number > 0 s, got {dt}")
        limit = RK4_STEP_LIMIT / (self._packed.fastest_rate * self._tau_ratio)
        if h > limit:
            raise ReplayError(
                f"dt = {h:g} s is above the RK4 step limit of these gains ({limit:.3g} s)"
            )
        target = 1.0 if measured is None else self._feedback(measured, h)
        # the rate follows its target through a first-order lag of rate_time: the team stops
        # and resumes smoothly (a jump of r is a jump of every commanded velocity)
        self.rate += (1.0 - math.exp(-h / self.rate_time)) * (target - self.rate)
        if self._blends:  # a set_link on its way, on the team's own time
            self._advance_links(h * self.rate)
        _step(self._state, h * self.rate)
        self.t += h
        self._solve_arms()
        return self._out

    def _feedback(self, measured: Mapping[str, Any], h: float) -> float:
        """The phase-stopping rate r of the measurements (module docstring), after pulling
        the measured agents' positions towards them (pull_rate > 0): each measurement into
        its row of the cycle's buffer, then one compiled call (``online_kernel.feedback``)."""
        if type(measured) is not dict and not isinstance(measured, Mapping):
            raise ReplayError(f"measured must be a dict {{agent: measurement}} (or None), got "
                              f"{type(measured).__name__}")  # fmt: skip
        kinds = self._kinds
        kinds.fill(0)
        for name, value in measured.items():
            i = self._index.get(name)
            if i is None:
                raise ReplayError(f"measured names unknown agent {name!r}; agents are "
                                  f"{list(self.agents)}")  # fmt: skip
            kinds[i] = self._take(i, name, value)
        self._par[0] = 1.0 - math.exp(-self.pull_rate * h) if self.pull_rate > 0 else 0.0
        r = _feedback_rate(self._state)
        if r < 0:
            i = round(-r) - 1
            raise ReplayError(f"measured[{self.agents[i]!r}] holds a value that is not finite "
                              f"(or a zero quaternion): {measured[self.agents[i]]!r}")  # fmt: skip
        return r

    def _take(self, i: int, name: str, value: Any) -> int:
        """Agent i's measurement into self._meas[i] (an arm's joint angles through its FK);
        returns its kind for ``online_kernel.feedback`` (1: a position, 2: a pose)."""
        arm = self._arms[i]
        quat = None
        if type(value) is np.ndarray or not isinstance(value, Mapping):  # the fast path
            v = _vector(value)
            kind = self._accepts[i].get(v.size, 0)
        else:
            kind, v, quat = self._unpack(i, name, value)
        if kind == 0:
            raise self._size_error(i, name, v.size)
        if kind == _JOINTS and arm is not None:
            np.copyto(arm.q_measured, v)
            self._measured_pose(arm.state)  # its FK into self._meas[i]
            return 2 if self._oriented and arm.taught else 1
        np.copyto(self._row_pos[i] if kind == 1 else self._rows[i], v)
        if quat is not None and self._oriented:
            np.copyto(self._row_quat[i], quat)
            return 2
        return kind

    def _unpack(self, i: int, name: str, value: Mapping[str, Any]) -> tuple[int, Any, Any]:
        """A measurement given as {"q": joint angles} or {"x": position, "quat": (w, x, y, z),
        optional}: (kind as ``_accepts``, or 0 for a wrong size; the values; the quaternion
        or None)."""
        arm = self._arms[i]
        joints = "q" in value
        mixed = joints and "quat" in value  # the orientation of joints is their FK's
        if set(value) - {"q", "x", "quat"} or joints == ("x" in value) or mixed:
            raise ReplayError(f"measured[{name!r}] must hold either 'q' or 'x' (and 'quat'), "
                              f"got keys {sorted(value)}")  # fmt: skip
        if joints and arm is None:
            raise ReplayError(f"measured[{name!r}]: 'q' needs an agent with a robot")
        v = _vector(value["q" if joints else "x"])
        want = arm.robot.nq if joints and arm is not None else self._n_pos
        quat = None
        if "quat" in value:
            quat = _vector(value["quat"])
            if quat.size != 4:
                raise ReplayError(f"measured[{name!r}]['quat'] must be 4 numbers (w, x, y, z), "
                                  f"got {quat.size}")  # fmt: skip
        return (0 if v.size != want else _JOINTS if joints else 1), v, quat

    def _size_error(self, i: int, name: str, size: int) -> ReplayError:
        sizes = " or ".join(str(k) for k in sorted(self._accepts[i]))
        joints = " or the joint angles [rad]" if self._arms[i] is not None else ""
        return ReplayError(f"measured[{name!r}] must be {sizes} finite numbers (the tool "
                           f"position{joints}), got {size} values")  # fmt: skip

    # --- changes while running -------------------------------------------------------------

    def set_goal(self, agent: str, pose: Any) -> None:
        """A new goal for ``agent``: n positions, or n + 4 with a goal orientation (qw, qx,
        qy, qz, any sign and norm). The commanded velocity stays continuous (module
        docstring)."""
        if agent not in self.agents:
            raise ReplayError(f"set_goal names unknown agent {agent!r}; agents are "
                              f"{list(self.agents)}")  # fmt: skip
        i = self.agents.index(agent)
        n = self._n_pos
        v = np.asarray(pose, dtype=float).reshape(-1)
        ok = (n, n + 4) if self._oriented else (n,)
        if v.size not in ok or not np.all(np.isfinite(v)):
            raise ReplayError(f"set_goal({agent!r}) needs {' or '.join(map(str, ok))} finite "
                              f"numbers, got {v.size}")  # fmt: skip
        self._packed.agents.goal[i, :n] = v[:n]
        if v.size == n + 4 and self._oriented:
            norm = float(np.linalg.norm(v[n:]))
            if not norm > 1e-6:
                raise ReplayError(f"set_goal({agent!r}): the quaternion is zero")
            new = v[n:] / norm
            e_old = self._x[i, n:].copy()
            w = left_jacobian(e_old) @ self._z[i, n:]  # tau times the world angular velocity
            R = quaternions(e_old, self._goal_quat[i])
            e_new = coordinates(R[None], new)[0]
            self._x[i, n:] = e_new
            self._z[i, n:] = left_jacobian_inv(e_new) @ w
            self._goal_quat[i] = new  # the new goal is the new frame: its coordinates are 0
            self._packed.agents.goal[i, n:] = 0.0
            self._packed.agents.goal_rot[i] = matrix_from_quat(new)
            assert self._goals_q is not None
            self._goals_q[i] = new
        self._evaluate()

    def set_tau(self, tau: float) -> None:
        """A new time scale tau [s/s] for every agent (2: twice as slow from now on); z is
        moved so that the commanded velocity is continuous (module docstring)."""
        if not (math.isfinite(tau) and tau > 0):
            raise ReplayError(f"tau must be > 0, got {tau}")
        gains = self._packed.agents.gains
        xd = self._rec.xd[1]  # x' at the current state (all state dims)
        for i in range(len(self.agents)):
            # tau x' = z + kappa c: with z <- z + (tau' - tau) x' the velocity is unchanged
            self._z[i] += (tau - gains[i, 3]) * xd[i]
            gains[i, 3] = tau
        self._tau_ratio = self._ts.dyn[0].params.tau / tau
        self._evaluate()

    def set_link(self, first: str, second: str, offset: Any = None, rotation: Any = None,
                 duration: float = LINK_BLEND) -> None:  # fmt: skip
        """Change a link's kept relative pose while running (a re-grasp): a displacement
        link's offset (desired x_second - x_first, n values; for a distance link its norm is
        the new distance), or a pose link's second tool position in the first tool's frame
        (3 values) and rotation (qw, qx, qy, qz). The kept pose moves from the current one to
        the new one over ``duration`` [s] of the team's own time by a minimum-jerk blend
        (module docstring: the commanded velocity stays continuous); duration 0 switches at
        once (the velocity then jumps by kappa times the change / tau)."""
        coop = self.model.cooperation
        pairs = [(self.agents[int(i)], self.agents[int(j)]) for i, j in coop.links]
        if (first, second) not in pairs:
            raise ReplayError(f"set_link: no link between {first!r} and {second!r}; links "
                              f"are {[list(p) for p in pairs]}")  # fmt: skip
        if not (math.isfinite(duration) and duration >= 0):
            raise ReplayError(f"set_link: duration must be a number >= 0 s, got {duration}")
        e = pairs.index((first, second))
        kind, lk = coop.kinds[e], self._packed.links
        if rotation is not None and kind != "pose":
            raise ReplayError("set_link: a rotation is for a pose link")
        view = self._link_view(e)
        target = view.copy()
        if offset is not None:
            off = np.asarray(offset, dtype=float).reshape(-1)
            size = 3 if kind == "pose" else self._n_pos
            if off.size != size or not np.all(np.isfinite(off)):
                raise ReplayError(f"set_link: offset needs {size} finite numbers, got {off.size}")
            target = np.array([np.linalg.norm(off)]) if kind == "distance" else off
        turn = None
        if kind == "pose":
            R = lk.rel_rot[e].copy()
            if rotation is not None:
                new = matrix_from_quat(normalised(np.asarray(rotation, dtype=float).reshape(4)))
                turn = log_map(quat_from_matrix(R.T @ new))
        self._blends = [b for b in self._blends if b.e != e]
        blend = _Blend(e, view.copy(), target - view, None if turn is None else R, turn,
                       float(duration))  # fmt: skip
        if duration == 0:
            self._apply_blend(blend, 1.0)
            self._evaluate()
        else:
            self._blends.append(blend)

    def _link_view(self, e: int) -> np.ndarray:
        """The values of link e that set_link changes (a view of the packed tables): a
        displacement link's offset (n,), a distance link's distance (1,), a pose link's
        relative position (3,)."""
        lk, kind = self._packed.links, self.model.cooperation.kinds[e]
        if kind == "pose":
            return lk.rel_pos[e]
        return lk.distance[e : e + 1] if kind == "distance" else lk.offset[e]

    def _apply_blend(self, b: _Blend, s: float) -> None:
        """Link b.e at the fraction s in [0, 1] of its blend: sigma(s) = 10 s³ - 15 s⁴ + 6 s⁵
        of the way from its start (rotation: R_start exp(sigma turn))."""
        sigma = s * s * s * (10.0 + s * (6.0 * s - 15.0))
        lk = self._packed.links
        self._link_view(b.e)[:] = b.start + sigma * b.change
        if b.rot is not None and b.turn is not None:
            lk.rel_rot[b.e] = b.rot @ matrix_from_quat(exp_map(sigma * b.turn))
        if self.model.cooperation.kinds[b.e] == "pose":
            lk.rel_back[b.e] = lk.rel_rot[b.e].T @ lk.rel_pos[b.e]

    def _advance_links(self, h: float) -> None:
        """The links being blended (set_link) after h [s] more of the team's own time."""
        for b in self._blends:
            b.elapsed = min(b.duration, b.elapsed + h)
            self._apply_blend(b, b.elapsed / b.duration)
        self._blends = [b for b in self._blends if b.elapsed < b.duration]

    @property
    def goal_quat(self) -> np.ndarray | None:
        """(N, 4) the agents' goal orientations, or None without orientation."""
        return self._goals_q if self._oriented else None

    def tool_pose(self, agent: str) -> tuple[np.ndarray, np.ndarray] | None:
        """The FK (position (3,), quaternion (4,)) of the agent's current joint command, or
        None without a robot."""
        arm = self._arms[self.agents.index(agent)]
        if arm is None:
            return None
        from gpdmp_cli.robot.models import tool_pose

        M = tool_pose(arm.robot, arm.q)
        return np.asarray(M.translation), quat_from_matrix(np.asarray(M.rotation))
