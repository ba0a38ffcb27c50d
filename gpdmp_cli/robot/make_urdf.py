"""Generate the kinematic URDFs of the KUKA LWR 4+ and LBR iiwa 14 R820.

    python -m gpdmp_cli.robot.make_urdf      # rewrites gpdmp_cli/robot/urdf/*.urdf

Convention (ECOSYSTEM.md, from CentroEPiaggio/kuka-lwr, IFL-CAMP/iiwa_stack, lbr-stack and the
drake iiwa14 URDF): every joint origin is a pure z-offset from the previous joint with rpy = 0,
so the zero configuration is the arm pointing straight up; the flange frame sits on the axis of
A7. Straight-up flange heights: 1.1785 m (LWR 4+), 1.306 m (iiwa 14).

Units in the tables: lengths [m], position limits [deg], velocity limits [deg/s], effort [N m].
The URDF carries SI units: [m], [rad], [rad/s], [N m]. Visual geometry is primitive (a
cylinder per link, a sphere per joint); no inertia (the files are kinematic models). Collision
geometry: link_1..link_7 each carry the capsule of gpdmp's collision check
(``robot.collision``: from the link's joint origin to the next one, radius ``LINK_RADIUS``,
the LWR's flange ``FLANGE_RADIUS``), written as a cylinder and a sphere at each end (URDF has
no capsule), so that Pinocchio, MoveIt or any URDF reader checks what gpdmp checks.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

URDF_DIR = Path(__file__).resolve().parent / "urdf"


@dataclass(frozen=True)
class ArmTable:
    """One column of the ECOSYSTEM.md KUKA table.

    offsets: (8,) z-offsets [m] of A1..A7 from the previous joint (A1 from the base), then of
    the flange from A7. axes: (7,) axis of each joint in its own frame. lower/upper: (7,)
    position limits [deg]; velocity: (7,) [deg/s]; effort: (7,) [N m]; radius [m] of the links.
    """

    name: str
    title: str
    offsets: tuple[float, ...]
    axes: tuple[str, ...]
    limit_deg: tuple[float, ...]
    velocity_deg: tuple[float, ...]
    effort: tuple[float, ...]
    radius: float
    link_rgba: str
    joint_rgba: str


_AXIS_XYZ = {"z": "0 0 1", "+y": "0 1 0", "-y": "0 -1 0"}

# Two columns of the same table: the same fields, one arm each (kept as two records).
KUKA_LWR4 = ArmTable(
    name="kuka_lwr4",
    title="KUKA LWR 4+",
    offsets=(0.11, 0.2005, 0.20, 0.20, 0.20, 0.19, 0.078, 0.0),
    axes=("z", "-y", "z", "+y", "z", "-y", "z"),
    limit_deg=(170, 120, 170, 120, 170, 120, 170),
    velocity_deg=(110, 110, 128, 128, 204, 184, 184),
    effort=(176, 176, 100, 100, 100, 38, 38),
    radius=0.06,
    link_rgba="1.0 0.42 0.04 1.0",
    joint_rgba="0.25 0.25 0.25 1.0",
)

IIWA14 = ArmTable(
    name="iiwa14",
    title="KUKA LBR iiwa 14 R820",
    offsets=(0.1575, 0.2025, 0.2045, 0.2155, 0.1845, 0.2155, 0.081, 0.045),
    axes=("z", "+y", "z", "-y", "z", "+y", "z"),
    limit_deg=(170, 120, 170, 120, 170, 120, 175),
    velocity_deg=(85, 85, 100, 75, 130, 135, 135),
    effort=(320, 320, 176, 176, 110, 40, 40),
    radius=0.07,
    link_rgba="0.85 0.85 0.85 1.0",
    joint_rgba="1.0 0.42 0.04 1.0",
)

TABLES = {t.name: t for t in (KUKA_LWR4, IIWA14)}


def _f(x: float) -> str:
    """A float written deterministically with 12 significant digits."""
    return f"{x:.12g}"


def _collision(length: float, radius: float) -> list[str]:
    """The capsule from the link's frame origin up (+z) by length [m] of ``radius`` [m]: a
    cylinder and two spheres (one sphere when length is 0)."""

    def sphere(z: float) -> list[str]:
        return ["    <collision>", f'      <origin xyz="0 0 {_f(z)}" rpy="0 0 0"/>',
                f'      <geometry><sphere radius="{_f(radius)}"/></geometry>',
                "    </collision>"]  # fmt: skip

    if length <= 0.0:
        return sphere(0.0)
    return [
        "    <collision>",
        f'      <origin xyz="0 0 {_f(length / 2)}" rpy="0 0 0"/>',
        f'      <geometry><cylinder radius="{_f(radius)}" length="{_f(length)}"/></geometry>',
        "    </collision>",
        *sphere(0.0),
        *sphere(length),
    ]


def _link(
    name: str, length: float, radius: float, sphere: bool, collision: float | None = None
) -> list[str]:
    """A link whose cylinder runs from its frame origin up (+z) by length [m]; collision: the
    radius [m] of its collision capsule (None: none)."""
    capsule = [] if collision is None else _collision(length, collision)
    length = max(length, 0.02)  # a zero-length last link still gets a visible disc
    out = [f'  <link name="{name}">']
    if sphere:
        out += [
            "    <visual>",
            '      <origin xyz="0 0 0" rpy="0 0 0"/>',
            f'      <geometry><sphere radius="{_f(1.1 * radius)}"/></geometry>',
            '      <material name="joint"/>',
            "    </visual>",
        ]
    out += [
        "    <visual>",
        f'      <origin xyz="0 0 {_f(length / 2)}" rpy="0 0 0"/>',
        f'      <geometry><cylinder radius="{_f(radius)}" length="{_f(length)}"/></geometry>',
        '      <material name="link"/>',
        "    </visual>",
        *capsule,
        "  </link>",
    ]
    return out


def urdf_text(table: ArmTable) -> str:
    """The URDF (a string) of one arm: links base_link, link_1..link_7, flange."""
    from gpdmp_cli.robot.collision import FLANGE_RADIUS, LINK_RADIUS  # (imports the models)

    prefix = table.name
    radius = [LINK_RADIUS[table.name]] * 7
    radius[6] = FLANGE_RADIUS.get(table.name, radius[6])
    lines = [
        '<?xml version="1.0"?>',
        f"<!-- {table.title}: kinematic model generated by gpdmp_cli/robot/make_urdf.py;",
        "     do not edit by hand (python -m gpdmp_cli.robot.make_urdf rewrites it). -->",
        f'<robot name="{prefix}">',
        f'  <material name="link"><color rgba="{table.link_rgba}"/></material>',
        f'  <material name="joint"><color rgba="{table.joint_rgba}"/></material>',
    ]
    lines += _link("base_link", table.offsets[0], 1.2 * table.radius, sphere=False)
    parent = "base_link"
    for i in range(7):
        child = f"link_{i + 1}"
        lo, hi = -math.radians(table.limit_deg[i]), math.radians(table.limit_deg[i])
        lines += [
            f'  <joint name="{prefix}_a{i + 1}" type="revolute">',
            f'    <parent link="{parent}"/>',
            f'    <child link="{child}"/>',
            f'    <origin xyz="0 0 {_f(table.offsets[i])}" rpy="0 0 0"/>',
            f'    <axis xyz="{_AXIS_XYZ[table.axes[i]]}"/>',
            f'    <limit lower="{_f(lo)}" upper="{_f(hi)}" '
            f'velocity="{_f(math.radians(table.velocity_deg[i]))}" '
            f'effort="{_f(table.effort[i])}"/>',
            "  </joint>",
        ]
        lines += _link(child, table.offsets[i + 1], table.radius, sphere=True,
                       collision=radius[i])  # fmt: skip
        parent = child
    lines += [
        f'  <joint name="{prefix}_flange_joint" type="fixed">',
        '    <parent link="link_7"/>',
        '    <child link="flange"/>',
        f'    <origin xyz="0 0 {_f(table.offsets[7])}" rpy="0 0 0"/>',
        "  </joint>",
        '  <link name="flange"/>',
        "</robot>",
        "",
    ]
    return "\n".join(lines)


def urdf_path(name: str) -> Path:
    """Path of the committed URDF of the arm `name` ("kuka_lwr4" or "iiwa14")."""
    return URDF_DIR / f"{name}.urdf"


def main() -> None:
    """Rewrite gpdmp_cli/robot/urdf/<name>.urdf for every arm of TABLES."""
    URDF_DIR.mkdir(parents=True, exist_ok=True)
    for name, table in TABLES.items():
        urdf_path(name).write_text(urdf_text(table), encoding="utf-8")
        print(f"wrote {urdf_path(name)}")


if __name__ == "__main__":
    main()
