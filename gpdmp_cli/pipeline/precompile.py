"""The arms' compiled kernels (the IK, the collision check), compiled in a second
process while the replay does what does not need them.

On a cold numba cache (after ``pip install``) a replay with robots compiles the rollout kernel
(``core.team.rollout_kernel``) and, later, the arms' kernels, one after the other: numba
compiles under a process-wide lock, so threads cannot share that work, but a second process
can. ``gpdmp replay`` therefore starts ``python -m gpdmp_cli.pipeline.precompile arms`` as
soon as it knows the team has arms and their kernels have no cache entry (``cold``); that
process compiles the IK (``_kernels("arms")``). The replay compiles the rollout kernel
meanwhile, simulates, then compiles its own part (``compile_own``: the collision check's pair
sweep), and waits for the second process (``Background.wait``) just before the IK: by then
the IK loads from the cache the second process wrote, instead of compiling for seconds more.
Numba writes each cache file to a temporary name and renames it, so the two processes never
see half a file; if the second process fails or is too slow, the replay compiles the kernels
itself, as without it.

Both parts run the real code paths (``robot.ik.solve_point`` and ``solve_trajectory`` as
``robot.arms`` calls them, with the orientation taught and held;
``robot.clearance.check_collisions``) on a short synthetic scene of two KUKA LWR 4+
(``robot.joint_scene``), so they compile exactly the signatures a replay uses;
``tests/robot/test_precompile.py`` checks that a replay after them compiles none of the arms'
kernels again.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from collections.abc import Callable
from typing import Any

from gpdmp_cli.native import library as native_library

# Only the standard library at import: a Cartesian replay imports this module and must not
# import the robot package (Pinocchio); the robot code is imported where it is used.

#: Samples of the synthetic scene: the kernels' types do not depend on the length.
SAMPLES = 40
#: How long a replay waits for the second process before compiling the kernels itself [s].
WAIT_S = 300.0


def _kernels(part: str = "all") -> list:
    """The dispatchers a replay with robots calls (their callees are compiled with them): the
    second process's part ("arms": the IK, and first the collision check's joint-origin sweep
    and box distance, so that they are in the cache when the replay needs them), the replay's
    own ("own": the collision check's pair sweep, compiled by ``compile_own`` while the second
    process compiles the IK), or "all"."""
    from gpdmp_cli.robot import collision, ik

    arms = [collision._chain_points, collision.box_distance, ik._track_chain]
    own = [collision.bounded_sweep]
    parts: dict[str, list[Any]] = {"arms": arms, "own": own, "all": arms + own}
    return parts[part]


def cold(part: str = "all") -> bool:
    """True if some kernel of ``_kernels(part)`` has no cache entry for its current source
    (numba's cache index, read as numba reads it); False if every one has, or if the cache
    cannot be read (then nothing is started)."""
    try:
        return any(not k._cache._cache_file._load_index() for k in _kernels(part))
    except (AttributeError, OSError, ValueError, EOFError):  # numba's internals moved
        return False


def _scene() -> Any:
    """``robot.joint_scene.facing_pair`` of SAMPLES samples, without its tools' FK (the
    collision check reads the joints)."""
    import numpy as np

    from gpdmp_cli.robot.joint_scene import facing_pair

    q = np.array([0.0, 0.3, 0.0, -1.2, 0.0, 0.9, 0.0])
    return facing_pair(q, q + 0.1, SAMPLES, 1e-3, fk=False)


def compile_kernels(part: str = "all") -> None:
    """Call every kernel of ``_kernels(part)`` through the code a replay runs, on the
    synthetic scene: "arms" (``_compile_arms``), "own" (``compile_own``) or "all"."""
    if part in ("arms", "all"):
        _compile_arms()
    if part in ("own", "all"):
        compile_own()


def _compile_arms() -> None:
    """The second process's part: the joint-origin sweep and the box distance (with the types
    the pair sweep calls it with: an int64 offset, float64 end points), then the IK of one
    arm as ``robot.arms`` solves it: the start (``solve_point``) and the trajectory with the
    orientation taught and held, to targets from Pinocchio's FK."""
    import numpy as np

    from gpdmp_cli.robot.collision import arm_capsules, arm_points, box_distance, environment
    from gpdmp_cli.robot.ik import solve_point, solve_trajectory
    from gpdmp_cli.robot.models import tool_pose

    _team, _result, arms, _t = _scene()
    arm = arms[0]
    arm_points(arm_capsules(arm.robot, arm.name), arm.q)
    box = environment(None, [(np.zeros(3), np.eye(3), np.ones(3))])
    box_distance(box, 1, 0.0, 0.0, 2.0, 0.5, 0.5, 2.5)
    poses = [tool_pose(arm.robot, q) for q in arm.q]
    P = np.array([h.translation for h in poses])
    R = np.array([h.rotation for h in poses])
    q0, _, _ = solve_point(arm.robot, P[0], arm.q[0], R_world=R[0])
    solve_trajectory(arm.robot, P, q0, dt=1e-3, R_world=R)
    q0, _, _ = solve_point(arm.robot, P[0], arm.q[0], hold_orientation=True)
    solve_trajectory(arm.robot, P, q0, dt=1e-3, hold_orientation=True)


def compile_own() -> None:
    """The replay's own part: the collision check (``robot.clearance.check_collisions``) on
    the synthetic scene's joints. (The tools' poses come from the IK, ``IKResult.tool``: a
    replay compiles no FK sweep.)"""
    from gpdmp_cli.robot.clearance import check_collisions

    team, _result, arms, t = _scene()
    check_collisions(team, arms, t)


def _cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


class Background:
    """The second process (module docstring): ``start`` it, ``wait`` for it before the IK,
    ``stop`` it if the replay ends first."""

    def __init__(self) -> None:
        self._proc: subprocess.Popen[bytes] | None = None
        self._started = False
        #: the second process's exit status once waited for (None: not started, or stopped)
        self.returncode: int | None = None

    def start(self) -> None:
        """Start the second process once, unless it would not help: a warm cache, the native
        library (``gpdmp_cli.native``), a single core, or ``GPDMP_NO_PRECOMPILE`` set."""
        if self._started:
            return
        self._started = True
        if os.environ.get("GPDMP_NO_PRECOMPILE") or _cores() < 2 or native_library():
            return  # (the native library runs the arms' kernels: nothing to compile)
        if not cold("arms"):
            return
        try:
            self._proc = subprocess.Popen(
                [sys.executable, "-m", "gpdmp_cli.pipeline.precompile", "arms"],
                stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            )  # fmt: skip
        except OSError:
            self._proc = None

    @property
    def running(self) -> bool:
        return self._proc is not None and self._proc.poll() is None

    def wait(self, echo: Callable[[str], None]) -> None:
        """Until the second process has ended (``echo`` a line if that takes a while), at most
        WAIT_S; then it is stopped and the caller compiles what is missing itself."""
        if self._proc is None:
            return
        if self.running:
            echo("waiting for the arms' kernels, compiled in a second process (once) ...")
        t0 = time.perf_counter()
        try:
            self._proc.wait(timeout=WAIT_S)
        except subprocess.TimeoutExpired:
            self.stop()
        else:
            self.returncode = self._proc.returncode
            if time.perf_counter() - t0 > 1.0:
                echo(f"... compiled; waited {time.perf_counter() - t0:.1f} s")
        self._proc = None

    def stop(self) -> None:
        """End the second process if it still runs (the replay failed or was interrupted)."""
        if self._proc is not None and self._proc.poll() is None:
            self._proc.terminate()
            try:
                self._proc.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                self._proc.kill()
        self._proc = None


if __name__ == "__main__":
    compile_kernels(sys.argv[1] if len(sys.argv) > 1 else "all")
