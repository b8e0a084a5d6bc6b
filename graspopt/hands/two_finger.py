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
spheres of radius ``1.3 r``.

**Fingertips.** By default (``tip="round"``) each distal link ends in a sphere of
the link radius ``r`` centred on the end of its cylinder, in both the collision
and the visual geometry (the link is a cylinder with a hemispherical end), and
the fingertip frame ``finger_k_tip`` sits at that sphere's centre, ``l3`` from
joint 3 as in the paper. The hand's fingertips are therefore sphere tips of
radius ``r`` (``{ frame = "finger_k_tip", radius = r }``, the ``two_finger``
preset): the sphere touches the contact with its surface, its centre at
``contact + r n``, and the force acts at the contact. ``tip="flat"`` gives the
paper's literal hand: the cylinder ends in a flat disc centred on the tip frame
(a plain point fingertip), whose rim enters a curved object whenever the link is
not along the contact normal.
"""

from __future__ import annotations

import math

from ..errors import ProblemError

__all__ = ["LINK_RADIUS_M", "PAPER_DIMENSIONS_M", "TIP_KINDS", "two_finger_urdf"]

#: the paper's link lengths l1, l2, l3 in [m]
PAPER_DIMENSIONS_M = (0.030, 0.020, 0.015)
#: the default link radius, also the radius of the round fingertips [m]
LINK_RADIUS_M = 0.003
#: the fingertip shapes :func:`two_finger_urdf` makes
TIP_KINDS = ("round", "flat")


def _material(name: str, rgba: str) -> str:
    return f'<material name="{name}"><color rgba="{rgba}"/></material>'


def _inertia(ixx: float, iyy: float, izz: float) -> str:
    return f'<inertia ixx="{ixx:.6g}" iyy="{iyy:.6g}" izz="{izz:.6g}" ixy="0" ixz="0" iyz="0"/>'


def _cylinder_link(name: str, length: float, radius: float, mass: float, color: str, round_end: bool = False) -> str:
    """A cylinder link along +z from its joint; ``round_end`` adds a sphere of its radius on its far end."""
    izz = 0.5 * mass * radius**2
    ixx = mass * (3 * radius**2 + length**2) / 12
    geom = f'<geometry><cylinder radius="{radius:.6g}" length="{length:.6g}"/></geometry>'
    org = f'<origin xyz="0 0 {length / 2:.6g}" rpy="0 0 0"/>'
    parts = [(org, geom)]
    if round_end:
        parts.append(
            (f'<origin xyz="0 0 {length:.6g}" rpy="0 0 0"/>', f'<geometry><sphere radius="{radius:.6g}"/></geometry>')
        )
    visual = "".join(f'\n    <visual>{o}{g}<material name="{color}"/></visual>' for o, g in parts)
    collision = "".join(f"\n    <collision>{o}{g}</collision>" for o, g in parts)
    return f"""  <link name="{name}">
    <inertial>{org}<mass value="{mass:.6g}"/>{_inertia(ixx, ixx, izz)}</inertial>{visual}{collision}
  </link>
"""


def two_finger_urdf(
    l1: float = PAPER_DIMENSIONS_M[0],
    l2: float = PAPER_DIMENSIONS_M[1],
    l3: float = PAPER_DIMENSIONS_M[2],
    link_radius: float = LINK_RADIUS_M,
    effort_Nm: tuple[float, float, float] = (0.5, 0.5, 0.3),
    name: str = "two_finger",
    tip: str = "round",
) -> str:
    """The URDF text of the paper's two-finger gripper.

    Args:
        l1: distance of each finger base from the palm centre [m].
        l2: proximal link length [m].
        l3: distal link length [m].
        link_radius: radius of the link cylinders [m].
        effort_Nm: effort limits of joints 1, 2, 3 [N m].
        name: the robot name.
        tip: ``round`` (default): the distal links end in a sphere of radius
            ``link_radius`` centred on the fingertip frame (a sphere-tip
            fingertip); ``flat``: in a flat disc centred on it (the paper's
            literal hand, a point fingertip).

    Raises:
        ProblemError: a non-positive or non-finite dimension, an unknown ``tip``.
    """
    if tip not in TIP_KINDS:
        raise ProblemError("gripper.tip", f"expected one of {', '.join(TIP_KINDS)}, got {tip!r}", allowed=TIP_KINDS)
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
    tip_note = f", round fingertips r={r:g} m" if tip == "round" else ", flat fingertips"
    out = [
        f'<?xml version="1.0"?>\n<!-- {name}: the paper\'s two-finger gripper, l1={l1:g} m, l2={l2:g} m, l3={l3:g} m'
        f"{tip_note}; made by graspopt.two_finger.two_finger_urdf -->\n",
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
        out.append(_cylinder_link(f"{f}_distal", l3, r, 0.008, "finger_blue", round_end=tip == "round"))
        # the flat hand marks its tip frame with a small dark sphere; the round one's tip is the sphere itself
        tip_link = (
            f'  <link name="{f}_tip"/>\n'
            if tip == "round"
            else f"""  <link name="{f}_tip">
    <visual><geometry><sphere radius="{0.8 * r:.6g}"/></geometry><material name="knuckle_dark"/></visual>
  </link>
"""
        )
        out.append(
            f"""  <joint name="{f}_tip_joint" type="fixed">
    <parent link="{f}_distal"/><child link="{f}_tip"/>
    <origin xyz="0 0 {l3:.6g}" rpy="0 0 0"/>
  </joint>
{tip_link}"""
        )
    out.append("</robot>\n")
    return "".join(out)


if __name__ == "__main__":  # pragma: no cover - regenerates urdf/two_finger.urdf
    import sys

    sys.stdout.write(two_finger_urdf())
