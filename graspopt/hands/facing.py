"""Fingertips that can never touch as declared, refused before solving: off their link, facing into it, or apart.

:func:`check_points_on_links` and :func:`check_normals_outward` read a fingertip's own link (their docstrings);
:func:`check_opposable` asks whether two fingertips can ever face each other enough for a grasp.

Two contacts hold an object in force closure only if the segment between them
lies in both friction cones, so their inward normals are at least
``pi - 2 atan(mu)`` apart. A declared point's outward normal lies within its
normal cone ``alpha`` (:attr:`~graspopt.hands.gripper.Gripper.tip_cones_rad`) of
its contact's inward normal, a pad's exactly on it, so the two fingertips'
normals must open at least ``pi - 2 atan(mu) - alpha_1 - alpha_2`` apart at some
posture. The base turns both alike, so only the joints count: each finger's
normals are sampled over its own joints' range (a grid of :data:`GRID_STEPS`
steps per joint), and the largest angle between the two sets, plus the most a
normal can turn within half a grid step of each joint (1 rad per rad of each
revolute joint of the chain it drives, times its coupling's scale; none for a
prismatic one), bounds the angle any posture reaches. When that bound falls
short, no opening of the hand brings the fingertips within their cones of two
contacts in force closure on any object, and :func:`check_opposable` says so (a :class:`~graspopt.errors.GripperError`,
exit 2) before anything is solved.

That last check covers two-fingertip hands whose fingers share no joint and have at
most :data:`MAX_JOINTS` joints each; any other hand passes it.
"""

from __future__ import annotations

import functools
import itertools
import math

import numpy as np
from numpy.typing import NDArray

from ..errors import GripperError
from .collision import near_points, reference_gap_m
from .gripper import Gripper
from .kinematics import joint_axis

FloatArray = NDArray[np.float64]

__all__ = [
    "ANGLE_TOL_RAD",
    "BEHIND_M",
    "FRONT_M",
    "GRID_STEPS",
    "MAX_JOINTS",
    "NEAR_M",
    "ON_LINK_M",
    "check_normals_outward",
    "check_opposable",
    "check_points_on_links",
    "widest_opening_rad",
]

#: grid steps per joint of a finger
GRID_STEPS = 41
#: fingers with more joints than this are not sampled
MAX_JOINTS = 2
#: rounding allowed in the comparison [rad] (two pads exactly opposed, frictionless)
ANGLE_TOL_RAD = 1e-6
#: how far a point fingertip may lie from its own link (the verifier's reach tolerance) [m]
ON_LINK_M = 1e-3
#: :func:`check_normals_outward`: the link's geometry within this of the point counts [m]
NEAR_M = 0.03
#: ... a normal is reversed when none of it lies more than this behind the point [m]
BEHIND_M = 5e-4
#: ... and some lies more than this in front [m]
FRONT_M = 2e-3


def _normals(gripper: Gripper, tip: int, others: FloatArray) -> tuple[FloatArray, float]:
    """A tip's outward normals (M, 3) in the base frame over its joints' grid, and the grid's turning bound [rad]."""
    joints = gripper.finger_joints[tip]
    axes = [np.linspace(gripper.lower[j], gripper.upper[j], GRID_STEPS) for j in joints]
    chain = [int(k) for k in gripper.model.supports[gripper.model.frames[gripper.tip_ids[tip]].parentJoint] if k > 0]
    turn = {j: 0.0 for j in joints}  # how fast the normal can turn per unit of each coordinate [rad/rad or rad/m]
    for k in chain:  # every revolute joint of the chain, a coupled one at its coupling's scale
        c, scale, _ = gripper.coupling[k]
        if joint_axis(gripper.full_model.joints[k])[0] == "revolute":  # (the coupled model's are mimic joints)
            turn[c] += abs(scale)
    bound = sum(turn[j] * 0.5 * (gripper.upper[j] - gripper.lower[j]) / (GRID_STEPS - 1) for j in joints)
    out = []
    for values in itertools.product(*axes):
        q = others.copy()
        q[joints] = values
        out.append(gripper.pin_tip_normals(np.eye(4), q)[tip])
    return np.asarray(out), bound


@functools.lru_cache(maxsize=16)
def widest_opening_rad(gripper: Gripper) -> float | None:
    """An upper bound on the angle between the two fingertips' normals over the joints' range [rad].

    None when the hand is not one this module checks (see the module docstring).
    """
    if len(gripper.tip_ids) != 2 or any(gripper.fingertips[i].kind not in ("point", "pad") for i in (0, 1)):
        return None
    a, b = (set(gripper.finger_joints[i]) for i in (0, 1))
    if a & b or max(len(a), len(b)) > MAX_JOINTS or not np.all(np.isfinite([gripper.lower, gripper.upper])):
        return None
    mid = 0.5 * (np.asarray(gripper.lower, float) + np.asarray(gripper.upper, float))
    (na, ba), (nb, bb) = _normals(gripper, 0, mid), _normals(gripper, 1, mid)
    cos = float(np.clip((na @ nb.T).min(), -1.0, 1.0))
    return min(math.pi, math.acos(cos) + ba + bb)


def check_opposable(gripper: Gripper, mu: float) -> None:
    """Raise when the two fingertips' normals can never open wide enough for two contacts in force closure.

    Args:
        gripper: the hand.
        mu: the friction coefficient the contacts' cones use (``mu / safety``; 0 frictionless).

    Raises:
        GripperError: ``gripper.fingertips``, naming both fingertips, the widest angle their normals reach, the
            angle force closure needs and the cones.
    """
    widest = widest_opening_rad(gripper)
    if widest is None:
        return
    cones = [float(gripper.tip_cones_rad[i]) for i in (0, 1)]
    need = math.pi - 2.0 * math.atan(mu) - sum(cones)
    if widest + ANGLE_TOL_RAD >= need:
        return
    a, b = gripper.fingertip_names
    raise GripperError(
        f"gripper.fingertips: no opening of the hand turns {a!r} and {b!r} towards each other: their normals open "
        f"at most {math.degrees(widest):.1f} deg apart over the joints' range, and two contacts in force closure "
        f"need {math.degrees(need):.1f} deg (180 less twice atan(mu = {mu:.3g}) less the normal cones, "
        f"{math.degrees(cones[0]):.3g} and {math.degrees(cones[1]):.3g} deg): is a declared normal reversed?",
        field="gripper.fingertips",
    )


@functools.lru_cache(maxsize=16)
def _into_link(gripper: Gripper) -> tuple[str, ...]:
    """The oriented fingertips whose own link near them lies wholly in front of them along their normal."""
    names = []
    for i in gripper.oriented_tips:
        P = near_points(gripper.model, gripper.geometry, gripper.tip_ids[i], NEAR_M)
        h = P @ np.asarray(gripper.tip_normals_local[i], float)
        if len(h) and h.min() > -BEHIND_M and h.max() > FRONT_M:
            names.append(gripper.fingertip_names[i])
    return tuple(names)


def check_normals_outward(gripper: Gripper) -> None:
    """Raise when a declared point's or pad's outward normal points into its own link.

    The parts of the link's collision geometry that come within :data:`NEAR_M` of the point (whole mesh
    triangles and primitives, :func:`~graspopt.hands.collision.near_points`) lie wholly in front of it along
    the normal: nothing more than
    :data:`BEHIND_M` behind the point, something more than :data:`FRONT_M` ahead. A correct normal has the link
    behind the point; one reversed has it in front, and no contact can oppose it. (Independent of how a mesh's
    triangles are wound, and of holes in it.)

    Raises:
        GripperError: ``gripper.fingertips``, naming the fingertips.
    """
    into = _into_link(gripper)
    if into:
        raise GripperError(
            f"gripper.fingertips: the declared normal of {', '.join(repr(n) for n in into)} points into its own "
            f"link (its collision geometry within {NEAR_M * 1e3:g} mm lies in front of the point along the normal, "
            f"up to more than {FRONT_M * 1e3:g} mm, and none of it behind): a fingertip's normal points out of its "
            "link, towards the object",
            field="gripper.fingertips",
        )


@functools.lru_cache(maxsize=16)
def _off_links(gripper: Gripper) -> tuple[str, ...]:
    """The point fingertips farther than :data:`ON_LINK_M` from their own link, named with that distance."""
    off = []
    for i, tip in enumerate(gripper.fingertips):
        if tip.kind in ("frame", "point"):
            gap = reference_gap_m(gripper.model, gripper.geometry, gripper.tip_ids[i])
            if gap > ON_LINK_M:  # NaN (no geometry): not checked
                off.append(f"{gripper.fingertip_names[i]!r} ({gap * 1e3:.3g} mm)")
    return tuple(off)


def check_points_on_links(gripper: Gripper) -> None:
    """Raise when a point fingertip (a frame's point or a declared point) lies off its own link.

    Such a tip's contact is that point, fixed to the link, so its distance from the link's collision geometry
    is the same at every posture; the verifier wants every contact within :data:`ON_LINK_M` of its fingertip's
    link (:data:`graspopt.checks.posture.TIP_REACH_TOL_M`), so a point farther off can never give a grasp.
    A link without collision geometry is not checked.

    Raises:
        GripperError: ``gripper.fingertips``, naming the fingertips and their distances.
    """
    off = _off_links(gripper)
    if off:
        raise GripperError(
            f"gripper.fingertips: the point of {', '.join(off)} lies off its own link's collision geometry; a "
            f"point fingertip touches with that point, which must lie on the link (within {ON_LINK_M * 1e3:g} mm, "
            "as the verifier checks every contact), at every posture alike",
            field="gripper.fingertips",
        )
