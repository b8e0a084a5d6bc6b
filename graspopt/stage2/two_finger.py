"""The paper's gripper as a URDF, at its published size or any other.

Two identical three-joint fingers on a flat palm (paper section 2): the finger
bases sit 180 degrees apart at distance ``l1`` from the palm centre, on the
palm's top face (the palm normal is the base frame's +z). Per finger, joint 1
turns about the palm normal and joint 2 about an axis parallel to the palm,
both at the finger base; link ``l2`` leads to joint 3, parallel to joint 2, and
link ``l3`` to the fingertip frame ``finger_k_tip``. With every joint at zero
the fingers point straight up; positive joint-2 and joint-3 angles curl a
finger towards the palm centre.

Limits (rad, N m) and why:

* joint 1: [-pi/2, pi/2]. A half turn of the finger plane each way; with the
  free base pose the rest of the circle is redundant.
* joints 2 and 3: [-pi/2, pi/2] and [-2.0, 2.0]: the finger curls to about 115 deg
  at its tip either way, short of folding onto itself.
* effort 0.5 N m (joints 1, 2) and 0.3 N m (joint 3): the stall torque class of
  small digital servos that a hand of 30/20/15 mm carries; the paper's case
  studies need about 0.1-0.2 N m, so these limits leave the capability
  analysis room and still bind for loads of a few tens of newtons.

Geometry: the palm is a box ``(2 l1 + 4 r) x 6 r x 2 r`` below the base frame's
xy plane; links are cylinders of radius ``r`` (3 mm by default); knuckles are
spheres of radius ``1.3 r``; the fingertip frame carries no collision geometry.
"""

from __future__ import annotations

import math

from ..errors import ProblemError

__all__ = ["PAPER_DIMENSIONS_M", "two_finger_urdf"]

#: the paper's link lengths l1, l2, l3 in [m]
PAPER_DIMENSIONS_M = (0.030, 0.020, 0.015)


def _material(name: str, rgba: str) -> str:
    return f'<material name="{name}"><color rgba="{rgba}"/></material>'


def _inertia(ixx: float, iyy: float, izz: float) -> str:
    return f'<inertia ixx="{ixx:.6g}" iyy="{iyy:.6g}" izz="{izz:.6g}" ixy="0" ixz="0" iyz="0"/>'


def _cylinder_link(name: str, length: float, radius: float, mass: float, color: str) -> str:
    izz = 0.5 * mass * radius**2
    ixx = mass * (3 * radius**2 + length**2) / 12
    geom = f'<geometry><cylinder radius="{radius:.6g}" length="{length:.6g}"/></geometry>'
    org = f'<origin xyz="0 0 {length / 2:.6g}" rpy="0 0 0"/>'
    return f"""  <link name="{name}">
    <inertial>{org}<mass value="{mass:.6g}"/>{_inertia(ixx, ixx, izz)}</inertial>
    <visual>{org}{geom}<material name="{color}"/></visual>
    <collision>{org}{geom}</collision>
  </link>
"""


def two_finger_urdf(
    l1: float = PAPER_DIMENSIONS_M[0],
    l2: float = PAPER_DIMENSIONS_M[1],
    l3: float = PAPER_DIMENSIONS_M[2],
    link_radius: float = 0.003,
    effort_Nm: tuple[float, float, float] = (0.5, 0.5, 0.3),
    name: str = "two_finger",
) -> str:
    """The URDF text of the paper's two-finger gripper.

    Args:
        l1: distance of each finger base from the palm centre [m].
        l2: proximal link length [m].
        l3: distal link length [m].
        link_radius: radius of the link cylinders [m].
        effort_Nm: effort limits of joints 1, 2, 3 [N m].
        name: the robot name.

    Raises:
        ProblemError: a non-positive or non-finite dimension.
    """
    for field, v in (
        ("l1", l1),
        ("l2", l2),
        ("l3", l3),
        ("link_radius", link_radius),
        *zip(("effort",) * 3, effort_Nm, strict=True),
    ):
        if not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
            raise ProblemError(f"gripper.{field}", f"expected a finite number > 0, got {v!r}")
    r = link_radius
    palm = (2 * l1 + 4 * r, 6 * r, 2 * r)
    pm = 0.05
    palm_geom = f'<geometry><box size="{palm[0]:.6g} {palm[1]:.6g} {palm[2]:.6g}"/></geometry>'
    palm_org = f'<origin xyz="0 0 {-palm[2] / 2:.6g}" rpy="0 0 0"/>'
    ixx, iyy, izz = (
        pm * (palm[1] ** 2 + palm[2] ** 2) / 12,
        pm * (palm[0] ** 2 + palm[2] ** 2) / 12,
        pm * (palm[0] ** 2 + palm[1] ** 2) / 12,
    )
    limits = [(-math.pi / 2, math.pi / 2), (-math.pi / 2, math.pi / 2), (-2.0, 2.0)]
    out = [
        f'<?xml version="1.0"?>\n<!-- {name}: the paper\'s two-finger gripper, l1={l1:g} m, l2={l2:g} m, l3={l3:g} m;'
        " made by graspopt.two_finger.two_finger_urdf -->\n",
        f'<robot name="{name}">\n',
        "  " + _material("palm_grey", "0.55 0.57 0.62 1") + "\n",
        "  " + _material("finger_blue", "0.20 0.40 0.80 1") + "\n",
        "  " + _material("knuckle_dark", "0.15 0.15 0.18 1") + "\n",
        f"""  <link name="palm">
    <inertial>{palm_org}<mass value="{pm}"/>{_inertia(ixx, iyy, izz)}</inertial>
    <visual>{palm_org}{palm_geom}<material name="palm_grey"/></visual>
    <collision>{palm_org}{palm_geom}</collision>
  </link>
""",
    ]
    for k, (x, yaw) in enumerate(((l1, 0.0), (-l1, math.pi)), start=1):
        f = f"finger_{k}"
        knuckle = f'<geometry><sphere radius="{1.3 * r:.6g}"/></geometry>'

        def joint(j: int, parent: str, child: str, xyz: str, rpy: str, axis: str, f: str = f) -> str:
            lo, hi = limits[j - 1]
            return (
                f'  <joint name="{f}_joint_{j}" type="revolute">\n'
                f'    <parent link="{parent}"/><child link="{child}"/>\n'
                f'    <origin xyz="{xyz}" rpy="{rpy}"/><axis xyz="{axis}"/>\n'
                f'    <limit lower="{lo:.17g}" upper="{hi:.17g}" effort="{effort_Nm[j - 1]:.6g}" velocity="3.0"/>\n'
                "  </joint>\n"
            )

        out.append(joint(1, "palm", f"{f}_base", f"{x:.6g} 0 0", f"0 0 {yaw:.17g}", "0 0 1"))
        out.append(
            f"""  <link name="{f}_base">
    <inertial><mass value="0.005"/>{_inertia(1e-7, 1e-7, 1e-7)}</inertial>
    <visual>{knuckle}<material name="knuckle_dark"/></visual>
    <collision>{knuckle}</collision>
  </link>
"""
        )
        out.append(joint(2, f"{f}_base", f"{f}_proximal", "0 0 0", "0 0 0", "0 -1 0"))
        out.append(_cylinder_link(f"{f}_proximal", l2, r, 0.01, "finger_blue"))
        out.append(joint(3, f"{f}_proximal", f"{f}_distal", f"0 0 {l2:.6g}", "0 0 0", "0 -1 0"))
        out.append(_cylinder_link(f"{f}_distal", l3, r, 0.008, "finger_blue"))
        out.append(
            f"""  <joint name="{f}_tip_joint" type="fixed">
    <parent link="{f}_distal"/><child link="{f}_tip"/>
    <origin xyz="0 0 {l3:.6g}" rpy="0 0 0"/>
  </joint>
  <link name="{f}_tip">
    <visual><geometry><sphere radius="{0.8 * r:.6g}"/></geometry><material name="knuckle_dark"/></visual>
  </link>
"""
        )
    out.append("</robot>\n")
    return "".join(out)


if __name__ == "__main__":  # pragma: no cover - regenerates urdf/two_finger.urdf
    import sys

    sys.stdout.write(two_finger_urdf())
