"""The arms of a replay: IK of every robot agent along its reproduced tool-point path.

The cooperative DMP runs in Cartesian space on the commanded positions; IK follows it open loop,
warm-started from the previous control step (``robot.ik``). The tool positions actually reached
(``p_tool``, forward kinematics of q) are what the replay's tracking and formation metrics are
computed on (``pipeline.replay``). Shapes: T samples, nq joints.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from gpdmp_cli.core.demos.quaternion import matrix_from_quat, quat_from_matrix
from gpdmp_cli.core.dmp.model import RobotSpec
from gpdmp_cli.core.team.model import TeamModel
from gpdmp_cli.core.team.replay import ReplayResult
from gpdmp_cli.robot.avoid import Avoidance
from gpdmp_cli.robot.clearance import CollisionCheck, avoidance, check_collisions, scene_layout
from gpdmp_cli.robot.ik import solve_point, solve_trajectory, unreachable_report
from gpdmp_cli.robot.models import RobotModel, load_robot


@dataclass(frozen=True, eq=False)
class ArmReplay:
    """One arm's joint-space replay. q (T, nq) [rad]; residual (T,) [m]; converged, at_limit,
    velocity_exceeded (T,) bool; p_tool (T, 3) [m] = FK(q); report: the unreachable report;
    quat_tool (T, 4): the tool orientation of FK(q) (w, x, y, z); orientation_error (T,)
    [rad]: its angle from the tracked (taught or held) orientation, NaN when free; avoided
    (T,) bool: the samples where the collision avoidance moved the arm (None: not solved with
    it, ``avoid_collisions``); points (T, nq + 2, 3) [m]: the joint origins, flange and tool
    point of FK(q) (``robot.collision.arm_points``, from the IK's last FK of each sample; a
    view of the team's scene array when ``solve_arms`` solved it), or None (the collision
    check then computes them)."""

    name: str
    robot: RobotModel
    q: np.ndarray
    residual: np.ndarray
    converged: np.ndarray
    at_limit: np.ndarray
    velocity_exceeded: np.ndarray
    p_tool: np.ndarray
    report: str | None
    quat_tool: np.ndarray | None = None
    orientation_error: np.ndarray | None = None
    avoided: np.ndarray | None = None
    points: np.ndarray | None = None


def solve_arms(
    team: TeamModel,
    result: ReplayResult,
    progress: Callable[[str], None] | None = None,
    *,
    parallel: bool = True,
) -> list[ArmReplay | None]:
    """IK for every agent that has a robot (None for Cartesian agents), in agent order.

    With ``parallel`` (and more than one arm and core) the arms are solved in threads, one per
    arm up to one per core: each arm has its own pinocchio model and data (``load_robot``), and
    its tracking loop and FK sweep are compiled with ``nogil=True`` (``robot.ik``,
    ``robot.chain``), so two arms take about the time of one (Exp 2: IK 0.80 s one after the
    other). Each arm does the same arithmetic in the same order either way, so the results are
    the sequential ones bit for bit; an arm's error is raised in agent order. The arms' IK
    writes their collision points (``ArmReplay.points``) into one array laid out as the
    collision check's scene (``robot.clearance.scene_layout``), which the check then sweeps
    as it is: no FK of its own and no copy."""
    jobs = [(i, a.robot) for i, a in enumerate(team.agents) if a.robot is not None]
    say = progress or (lambda _name: None)
    arms: list[ArmReplay | None] = [None] * len(team.agents)
    robots = {i: load_robot(spec.robot, spec.base, spec.tool) for i, spec in jobs}
    # the collision check's points, written by each arm's IK into one array (robot.clearance)
    nq = [robots[i].nq if i in robots else None for i in range(len(team.agents))]
    width, first = scene_layout(nq, len(team.scene.obstacles))
    X = np.empty((result.rollout.t.shape[0], width, 3))
    into = {i: (X, base) for i, base in enumerate(first) if base is not None}
    workers = min(len(jobs), _cores()) if parallel else 1
    if workers <= 1:
        for i, spec in jobs:
            say(team.agents[i].name)
            arms[i] = _solve_arm(team, result, i, spec, robots[i], points_into=into[i])
        return arms
    with ThreadPoolExecutor(max_workers=workers, thread_name_prefix="gpdmp-ik") as pool:
        futures = []
        for i, spec in jobs:  # every arm starts now
            say(team.agents[i].name)
            futures.append((i, pool.submit(_solve_arm, team, result, i, spec, robots[i],
                                           points_into=into[i])))  # fmt: skip
        for i, future in futures:
            arms[i] = future.result()
    return arms


#: At most this many rounds of ``avoid_collisions`` (each arm solved once per round).
AVOID_ROUNDS = 3


def avoid_collisions(
    team: TeamModel,
    result: ReplayResult,
    arms: list[ArmReplay | None],
    check: CollisionCheck,
    progress: Callable[[str], None] | None = None,
) -> tuple[list[ArmReplay | None], CollisionCheck, int]:
    """The arms solved again with the null-space avoidance of ``robot.avoid`` while some pair
    of ``check`` (the collision check of ``arms``) is closer than [ik] min_distance: each
    round solves every arm, one after the other, against the others' latest trajectories
    (Gauss-Seidel: the second arm already sees where the first has moved), then checks
    again. Stops once every pair is clear, after AVOID_ROUNDS, or when a round does not
    improve the closest distance (that round is dropped). Returns the arms, their check and
    the rounds kept (0: ``arms`` unchanged)."""
    margin = team.ik.min_distance
    say = progress or (lambda _name: None)
    t = result.rollout.t
    kept = 0
    for rnd in range(1, AVOID_ROUNDS + 1):
        if _closest(check) >= margin:
            break
        trial = list(arms)
        for i, arm in enumerate(arms):
            spec = team.agents[i].robot
            if arm is None or spec is None:
                continue
            say(f"{arm.name}, avoiding collisions (round {rnd})")
            trial[i] = _solve_arm(team, result, i, spec, arm.robot,
                                  avoidance(team, trial, t, i))  # fmt: skip
        again = check_collisions(team, trial, t)
        if _closest(again) <= _closest(check):
            break
        arms, check, kept = trial, again, rnd
    return arms, check, kept


def _closest(check: CollisionCheck) -> float:
    """The least distance [m] of any pair kind of ``check`` (inf: no pairs)."""
    return min((c.distance for c in check.closest.values()), default=float("inf"))


def _cores() -> int:
    """The processors this process may run on."""
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


def _solve_arm(
    team: TeamModel, result: ReplayResult, i: int, spec: RobotSpec,
    robot: RobotModel | None = None, avoid: Avoidance | None = None,
    points_into: tuple[np.ndarray, int] | None = None,
) -> ArmReplay:  # fmt: skip
    """The IK of agent i, whose robot is ``spec``, along its reproduced path: the start
    configuration from q_init to the first target, then the trajectory. [ik] orientation
    "taught" (a model with orientation): the start and every sample reach the reproduced
    orientation too (6-D, ``robot.ik``); "hold": the orientation of q_init is kept; "free".
    robot: the loaded spec (None: loaded here); avoid: the null-space avoidance of
    ``robot.avoid``; points_into: where the IK writes the arm's collision points
    (``robot.clearance.scene_layout``; None: an array of their own)."""
    ik = team.ik
    hold = ik.orientation == "hold"
    agent = team.agents[i]
    robot = robot or load_robot(spec.robot, spec.base, spec.tool)
    x = result.rollout.x[:, i]
    quat = result.rollout.quat
    R = None
    if ik.orientation == "taught" and quat is not None:
        R = matrix_from_quat(quat[:, i])
    q_init = robot.q_neutral if spec.q_init is None else np.asarray(spec.q_init, dtype=float)
    q0, _, _ = solve_point(robot, x[0], q_init, hold_orientation=hold, tol=ik.tolerance,
                           R_world=None if R is None else R[0])  # fmt: skip
    res = solve_trajectory(
        robot, x, q0, dt=result.settings.dt, hold_orientation=hold, tol=ik.tolerance,
        max_iter=ik.max_iterations, R_world=R, avoid=avoid, points_into=points_into,
    )  # fmt: skip
    tool = res.tool
    assert tool is not None  # solve_trajectory's result has it
    return ArmReplay(
        name=agent.name,
        robot=robot,
        q=res.q,
        residual=res.residual,
        converged=res.converged,
        at_limit=res.at_limit,
        velocity_exceeded=res.velocity_exceeded,
        # the tool pose from the IK's last FK of each sample (the same arithmetic as
        # tool_positions(robot, res.q)): no second sweep, 0.12 s per arm on Exp 2
        p_tool=np.ascontiguousarray(tool[:, :, 3]),
        report=unreachable_report(res, result.rollout.t, agent.name, ik.tolerance),
        # the reached orientation, for a model that has one (a position-only replay keeps none)
        quat_tool=None if quat is None else quat_from_matrix(np.ascontiguousarray(tool[:, :, :3])),
        orientation_error=res.orientation_error,
        avoided=res.avoided,
        # the collision check's capsule points, from the same FK: no sweep of its own
        points=res.points,
    )
