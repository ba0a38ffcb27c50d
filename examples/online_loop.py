"""Drive a taught team from a 1 kHz control loop with gpdmp's online API (``gpdmp_cli.Team``).

    python examples/online_loop.py MODEL.h5 [--hold right@30-35]

Loads a model (``gpdmp train``'s output), resets the team and steps it once per control cycle,
feeding back what the "robots" measure. The robots here are a stand-in that follows each
joint command through a 20 ms first-order lag (replace ``read_joints`` / ``send_joints`` by
your robot interface: FRI, ros2_control, ...); with --hold one arm is held where it is, as a
person holding it back would, and the team waits for it.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

import gpdmp_cli


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("model")
    ap.add_argument("--hold", default=None, help="NAME@T0-T1: hold that arm from T0 to T1 [s]")
    args = ap.parse_args()
    team = gpdmp_cli.Team.load(args.model)
    out = team.reset()
    dt = team.dt  # [s]: the model's control step (1 ms)
    lag = 1.0 - math.exp(-dt / 0.02)
    robots = {name: c.q.copy() for name, c in out.items() if c.q is not None}
    held = None
    if args.hold:
        name, _, span = args.hold.partition("@")
        t0, _, t1 = span.partition("-")
        held = (name, float(t0), float(t1))
    duration = 1.5 * max(a.duration for a in team.model.agents)
    steps = round(duration / dt)
    start = time.perf_counter()
    for k in range(steps):
        t = k * dt
        # the robots follow their last command (a lag); a held arm does not move
        for name, q in robots.items():
            if held is None or name != held[0] or not held[1] <= t < held[2]:
                q += lag * (out[name].q - q)
        out = team.step(dt, measured={name: q for name, q in robots.items()})
    cpu = time.perf_counter() - start
    for name, c in out.items():
        goal = team.model.agents[team.agents.index(name)].goal
        print(f"{name}: ends {1e3 * float(np.linalg.norm(c.x - goal)):.3g} mm from its goal")
    print(f"{steps} control cycles in {cpu:.2f} s ({1e6 * cpu / steps:.1f} us per cycle)")


if __name__ == "__main__":
    main()
