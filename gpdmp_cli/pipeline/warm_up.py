"""``gpdmp warm-up``: compile (or load from numba's cache) every kernel that the first
``gpdmp replay`` of the bundled scenario needs, with a progress line per step, so that the
first real run starts warm.

What numba compiles when (each kernel once per installation, then loaded from its cache,
``__pycache__`` beside the module or ``NUMBA_CACHE_DIR``):

- ``gpdmp record``: the smoother (``core.demos.smoothing``);
- ``gpdmp train``: the GP fit's kernels (``core.gp``) and the predictor table's;
- ``gpdmp replay``: the replay kernel (``core.team.rollout_kernel``; a team with pose links
  has its own), then with robots the IK (``robot.ik._track_chain``) and the collision check
  (``robot.collision``) — on a cold cache the IK in a second process that starts with the
  replay, while the replay compiles the collision check's pair sweep (``pipeline.precompile``;
  here, the second process starts with step 1); ``robot.ik._track_avoiding`` only when a pair
  comes closer than [ik] min_distance (collision avoidance), so not here;
- ``Team.step`` (online): ``core.team.online_kernel`` and ``robot.online_ik``, on first use.

Then the native library (``gpdmp_cli.native``, ``pipeline.native_build``): the replay's
kernels compiled ahead of time, so that a replay imports no numba; a replay that finds none
builds it in the background.
"""

from __future__ import annotations

import tempfile
import time
import warnings
from collections.abc import Callable
from pathlib import Path

#: The replay of the bundled model that compiles the IK and the collision check [s]: the
#: kernels' types do not depend on the length.
SHORT_S = 1.0


def warm_up(echo: Callable[[str], None]) -> list[tuple[str, float]]:
    """Run the three steps (module docstring), ``echo`` a line before and after each; the
    (step, seconds) of each."""
    from gpdmp_cli.core.team.rollout import warm_up as warm_rollout
    from gpdmp_cli.pipeline.bundled import prepare_bundled
    from gpdmp_cli.pipeline.native_build import build_native
    from gpdmp_cli.pipeline.precompile import Background
    from gpdmp_cli.pipeline.replay import ReplayOptions, replay_files

    model: list[Path] = []

    def replay_short() -> None:
        with tempfile.TemporaryDirectory() as tmp, warnings.catch_warnings():
            warnings.simplefilter("ignore")  # a 1 s replay misses its goal: not the point
            opts = ReplayOptions(output=Path(tmp) / "replay.h5", rerun="none", duration=SHORT_S)
            replay_files(model[0], opts)

    steps: list[tuple[str, Callable[[], object]]] = [
        ("the replay kernels (with and without pose links)",
         lambda: (warm_rollout(pose=False), warm_rollout(pose=True))),
        ("the bundled Exp 2: record and train (smoother, GP fit)",
         lambda: model.append(prepare_bundled(echo))),
        ("the arms' IK and the collision check (a 1 s replay of Exp 2)", replay_short),
        ("the native library (the replay's kernels ahead of time: no numba at start)",
         lambda: build_native(echo)),
    ]  # fmt: skip
    done = []
    compiling = Background()  # the arms' kernels in a second process meanwhile, on a cold cache
    compiling.start()
    try:
        for k, (name, fn) in enumerate(steps, 1):
            echo(f"warm-up {k} of {len(steps)}: {name} ...")
            t0 = time.perf_counter()
            if k == len(steps):
                compiling.wait(echo)
            fn()
            done.append((name, time.perf_counter() - t0))
            echo(f"warm-up {k} of {len(steps)}: done in {done[-1][1]:.1f} s")
    finally:
        compiling.stop()
    return done
