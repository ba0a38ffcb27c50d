"""Write the held-out pose tasks of issue 20 (not bundled; used to measure the targets).

    python benchmarks/pose_task_data.py OUTDIR

writes into OUTDIR (created if missing), overwriting:

- ``tray_task_left_joints.csv``, ``tray_task_right_joints.csv`` and ``tray_task.toml``: the
  tray task of ``gpdmp_cli.testing.pose_scenes.tray_task`` (two KUKA LWR 4+ carry a 0.4 m tray
  for 12 s at 100 Hz: it rises 0.10 m, moves 0.25 m along y, turns 25 deg about the vertical
  and rolls 30 deg about its long axis and back; left guided in [0, 7] s, right in [5, 12] s),
  joint CSV as Exp 3's, a config with one link and the defaults otherwise;
- ``free_tool.csv``, ``free_tool_flipped.csv`` and ``free_tool.toml``: the free tool of
  ``gpdmp_cli.testing.free_tool`` (no arm; 4 s at 200 Hz, a 0.3 m reach with a 120 deg turn and
  a +-8 deg wobble), Cartesian CSV with quaternion and force columns; the flipped file has the
  quaternions of a random half of the rows negated (the same rotations); the config reads the
  plain one (point its ``recording`` at the flipped one to compare).

Deterministic: each task has its own noise stream (``pose_scenes.SEED`` with the task's
number), distinct from Exp 3's. Not run in CI.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from gpdmp_cli.testing import free_tool
from gpdmp_cli.testing.files import write_text
from gpdmp_cli.testing.pose_scenes import BASES, SIDES, joint_csv_text, teach, tray_task

TRAY_CONFIG = """\
# Held-out tray task (issue 20; benchmarks/pose_task_data.py): two KUKA LWR 4+ arms carry a
# rigid 0.4 m tray for 12 s: it rises 0.10 m and moves 0.25 m sideways (y) while it turns 25
# degrees about the vertical and rolls 30 degrees about its long axis and back. Joint angles
# and external joint torques at 100 Hz; the left arm is guided in [0, 7] s, the right arm in
# [5, 12] s.

[record]
# As configs/exp3.toml (the same arms, hand and sensors): on above 5.5 N, off at or below 4 N;
# here the free arms read up to 1.9 N and the guided ones at least 8.4 N.
force_threshold = 5.5  # [N]
hysteresis = 1.5       # [N]
min_segment = 0.5      # [s]
{agents}
[[link]]
between = ["left", "right"]
"""

AGENT = """
[[agent]]
name = "{side}"
recording = "{file}"
format = "joint_csv"
robot = "kuka_lwr4"
base = {base}
"""

TOOL_CONFIG = """\
# Held-out free tool (issue 20; benchmarks/pose_task_data.py): one hand-held tool, no arm. Over
# 4 s (200 Hz) it reaches 0.3 m along a slanted line with a 2 cm bump while it turns 120
# degrees about a slanted axis with a +-8 degree wobble; positions with 0.1 mm noise, the
# quaternion with 0.05 degrees, the hand's force (>= 8 N) over the whole movement.

[[agent]]
name = "tool"
recording = "free_tool.csv"   # or free_tool_flipped.csv: the same rotations, half the signs
"""


def write_tray_task(out: Path) -> list[Path]:
    """The tray task's two joint CSVs and its config."""
    scene = tray_task()
    arms = teach(scene)
    paths, agents = [], []
    for side in SIDES:
        name = f"{scene.name}_{side}_joints.csv"
        paths.append(write_text(out / name, joint_csv_text(arms[side])))
        agents.append(AGENT.format(side=side, file=name, base=list(BASES[side])))
    text = TRAY_CONFIG.format(agents="".join(agents))
    paths.append(write_text(out / f"{scene.name}.toml", text))
    return paths


def write_free_tool(out: Path) -> list[Path]:
    """The free tool's plain and flipped CSVs and its config."""
    tool = free_tool.simulate_free_tool()
    return [
        write_text(out / "free_tool.csv", free_tool.csv_text_of(tool)),
        write_text(out / "free_tool_flipped.csv", free_tool.csv_text_of(tool, flipped=True)),
        write_text(out / "free_tool.toml", TOOL_CONFIG),
    ]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("outdir", type=Path, help="folder to write the tasks into")
    args = parser.parse_args(argv)
    args.outdir.mkdir(parents=True, exist_ok=True)
    for path in [*write_tray_task(args.outdir), *write_free_tool(args.outdir)]:
        print(f"wrote {path} ({path.stat().st_size} bytes)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
