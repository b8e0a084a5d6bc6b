"""Independent checks of a stage-2 posture: Pinocchio for kinematics and torques, coal for clearance.

Nothing here uses the optimiser's CasADi functions or its collision spheres:
the fingertips and torques come from Pinocchio's model of the URDF, the
clearance from coal's exact distance between each of the URDF's collision
geometries and the object (where coal has the object's shape: sphere,
ellipsoid, box, cylinder), else from dense points on the geometry's surface.
The links that carry a fingertip may touch the object within
``tip_exclusion_m`` of it; they are checked on dense surface points outside
that zone.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import coal
import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from ..objects.shapes import Box, Cylinder, Shape, Sphere, Superquadric

if TYPE_CHECKING:
    from ..stage2.gripper import Gripper

FloatArray = NDArray[np.float64]

__all__ = ["FINGERTIP_TOL_M", "LIMIT_TOL", "PostureCheck", "check_posture", "hand_clearance", "object_geometry"]

#: verification tolerances
FINGERTIP_TOL_M = 1e-6
LIMIT_TOL = 1e-9
EFFORT_RTOL = 1e-6


def object_geometry(shape: Shape) -> Any | None:
    """The object as a coal shape at the origin, or None where coal has no such shape."""
    if isinstance(shape, Sphere):
        return coal.Sphere(shape.radius_m)
    if isinstance(shape, Box):
        return coal.Box(*shape.size_m)
    if isinstance(shape, Cylinder):
        return coal.Cylinder(shape.radius_m, shape.height_m)
    if isinstance(shape, Superquadric) and np.all(shape.exponents == 1.0):  # an ellipsoid
        return coal.Ellipsoid(*shape.radii_m)
    return None


def _surface_points(g: Any, spacing: float) -> FloatArray:
    """Points on the surface of a coal primitive in its own frame (meshes: their vertices)."""
    if isinstance(g, coal.Sphere):
        r = float(g.radius)
        n = max(20, int(4 * math.pi * r * r / spacing**2))
        i = np.arange(n) + 0.5
        phi, z = math.pi * (1 + 5**0.5) * i, 1 - 2 * i / n
        s = np.sqrt(1 - z * z)
        return r * np.stack([s * np.cos(phi), s * np.sin(phi), z], 1)
    if isinstance(g, (coal.Cylinder, coal.Capsule)):
        r, hl = float(g.radius), float(g.halfLength)
        a = np.linspace(0, 2 * math.pi, max(12, int(2 * math.pi * r / spacing)), endpoint=False)
        zs = np.linspace(-hl, hl, max(2, int(2 * hl / spacing) + 1))
        side = np.stack([np.tile(r * np.cos(a), len(zs)), np.tile(r * np.sin(a), len(zs)), np.repeat(zs, len(a))], 1)
        rho = np.linspace(0, r, max(2, int(r / spacing) + 1))
        disc = np.stack([np.outer(rho, np.cos(a)).ravel(), np.outer(rho, np.sin(a)).ravel()], 1)
        caps = [np.column_stack([disc, np.full(len(disc), s * hl)]) for s in (-1.0, 1.0)]
        return np.concatenate([side, *caps])
    if isinstance(g, coal.Box):
        half = np.asarray(g.halfSide, float)
        pts = []
        for k in range(3):
            i1, i2 = (k + 1) % 3, (k + 2) % 3
            u = np.linspace(-half[i1], half[i1], max(2, int(2 * half[i1] / spacing) + 1))
            v = np.linspace(-half[i2], half[i2], max(2, int(2 * half[i2] / spacing) + 1))
            U, V = np.meshgrid(u, v)
            for sign in (-1.0, 1.0):
                P = np.zeros((U.size, 3))
                P[:, k], P[:, i1], P[:, i2] = sign * half[k], U.ravel(), V.ravel()
                pts.append(P)
        return np.concatenate(pts)
    return np.asarray(g.vertices(), float) if hasattr(g, "vertices") else np.zeros((0, 3))


def _coal_distance(a: Any, Ma: pin.SE3, b: Any) -> float:
    req, res = coal.DistanceRequest(), coal.DistanceResult()
    req.enable_signed_distance = True
    return float(coal.distance(a, coal.Transform3s(Ma.rotation, Ma.translation), b, coal.Transform3s(), req, res))


def hand_clearance(gripper: Gripper, shape: Shape, base_T: FloatArray, q: FloatArray, spacing_m: float = 0.0015) -> float:
    """Smallest signed distance [m] from the object to the hand's parts that must not touch it."""
    gripper.pin_forward(q)
    gdata = pin.GeometryData(gripper.geometry)
    pin.updateGeometryPlacements(gripper.model, gripper.data, gripper.geometry, gdata)
    world = pin.SE3(base_T[:3, :3], base_T[:3, 3])
    tips = {gripper.model.frames[f].parentJoint: gripper.data.oMf[f].translation for f in gripper.tip_ids}
    target = object_geometry(shape)
    worst = math.inf
    for k, obj in enumerate(gripper.geometry.geometryObjects):
        M = world * gdata.oMg[k]
        if obj.parentJoint not in tips and target is not None:
            worst = min(worst, _coal_distance(obj.geometry, M, target))
            continue
        local = _surface_points(obj.geometry, spacing_m)
        pts_base = local @ gdata.oMg[k].rotation.T + gdata.oMg[k].translation
        if obj.parentJoint in tips:
            pts_base = pts_base[np.linalg.norm(pts_base - tips[obj.parentJoint], axis=1) >= gripper.tip_exclusion_m]
        if len(pts_base):
            worst = min(worst, float(shape.signed_distance(pts_base @ base_T[:3, :3].T + base_T[:3, 3]).min()))
    return worst


@dataclass(frozen=True)
class PostureCheck:
    """What :func:`check_posture` found.

    Attributes:
        ok: every check passed.
        tips_m: (N, 3) fingertip positions by Pinocchio.
        fingertip_error_m: largest fingertip-to-contact distance.
        tau_Nm: joint torques ``sum_i J_i^T w_i`` by Pinocchio.
        clearance_m: smallest signed distance of the non-touching parts from the object.
        manipulability: per finger.
        problems: what failed, in words.
    """

    ok: bool
    tips_m: FloatArray
    fingertip_error_m: float
    tau_Nm: FloatArray
    clearance_m: float
    manipulability: list[float]
    problems: list[str] = field(default_factory=list)


def check_posture(
    gripper: Gripper,
    shape: Shape,
    base_T: FloatArray,
    q: FloatArray,
    targets_m: FloatArray,
    wrenches: FloatArray,
    *,
    manipulability_floor: float,
    effort_Nm: FloatArray | None,
) -> PostureCheck:
    """Check a posture from its numbers alone.

    Args:
        gripper: the hand.
        shape: the object.
        base_T: 4x4 ``world_T_base``.
        q: joint angles.
        targets_m: (N, 3) the contact of each fingertip, in fingertip order.
        wrenches: (N, 6) each fingertip's wrench on the object ``[f; m]``.
        manipulability_floor: the floor each finger must reach.
        effort_Nm: joint torque limits to respect, or None to report only.
    """
    tips = gripper.pin_tip_positions(base_T, q)
    err = float(np.linalg.norm(tips - targets_m, axis=1).max())
    tau = gripper.pin_torques(base_T, q, wrenches)
    clearance = hand_clearance(gripper, shape, base_T, q)
    manip = gripper.pin_manipulability(base_T, q)
    problems = []
    if err > FINGERTIP_TOL_M:
        problems.append(f"fingertip {err:.3g} m from its contact")
    if np.any(q < gripper.lower - LIMIT_TOL) or np.any(q > gripper.upper + LIMIT_TOL):
        problems.append("joint limit exceeded")
    if clearance < 0.0:
        problems.append(f"gripper {-clearance:.3g} m inside the object")
    if min(manip) < manipulability_floor - 1e-7:
        problems.append(f"manipulability {min(manip):.3g} below the floor")
    if effort_Nm is not None:
        over = np.flatnonzero(np.abs(tau) > effort_Nm * (1 + EFFORT_RTOL))
        problems += [f"joint {gripper.joint_names[j]} needs {abs(tau[j]):.4g} N m > {effort_Nm[j]:.4g}" for j in over]
    return PostureCheck(not problems, tips, err, tau, clearance, manip, problems)
