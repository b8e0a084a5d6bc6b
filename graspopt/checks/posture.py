"""Independent checks of a stage-2 posture: Pinocchio for kinematics and torques, coal for clearance.

Nothing here uses the optimiser's CasADi functions or its collision spheres:
the fingertips and torques come from Pinocchio's model of the URDF, the
clearance from coal's exact distance between each of the URDF's collision
geometries and the object (where coal has the object's shape: sphere,
ellipsoid, box, cylinder), else from dense points on the geometry's surface.
The links that carry a fingertip may touch the object within
``tip_exclusion_m`` of it (the zone): what lies outside the zone counts. A
geometry clear of the zone, and the slices of a cylinder through the tip that
lie beyond it, get coal's exact distance; the rest is checked on points of its
boundary, the zone's sphere included (the least distance of a link cut by the
zone usually lies on that cut), 0.1 mm apart near a cylinder's zone.
"""

from __future__ import annotations

import functools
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

__all__ = [
    "EFFORT_RTOL",
    "FINGERTIP_TOL_M",
    "LIMIT_TOL",
    "PostureCheck",
    "check_posture",
    "geometry_clearances",
    "hand_clearance",
    "object_geometry",
]

#: verification tolerances: fingertip distance [m], joint limits [rad], torques relative to their limit
FINGERTIP_TOL_M = 1e-6
LIMIT_TOL = 1e-9
EFFORT_RTOL = 1e-6
#: largest gap between a sampled circle and its polygon of points [m]
SAGITTA_M = 1e-5
#: how much finer than ``spacing_m`` the points near a fingertip's zone are
BAND_REFINE = 15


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


def _ring(r: float, spacing: float) -> FloatArray:
    """Angles of points on a circle of radius ``r``: ``spacing`` apart at most, sagitta below :data:`SAGITTA_M`."""
    by_sag = math.pi / math.acos(max(-1.0, 1.0 - SAGITTA_M / r)) if r > SAGITTA_M else 12
    n = max(12, math.ceil(2 * math.pi * r / spacing), math.ceil(by_sag))
    return np.asarray(np.linspace(0, 2 * math.pi, n, endpoint=False))


def _sphere_points(r: float, spacing: float) -> FloatArray:
    """Fibonacci points on a sphere of radius ``r`` about the origin, about ``spacing`` apart."""
    n = max(20, int(4 * math.pi * r * r / spacing**2))
    i = np.arange(n) + 0.5
    phi, z = math.pi * (1 + 5**0.5) * i, 1 - 2 * i / n
    s = np.sqrt(1 - z * z)
    return np.asarray(r * np.stack([s * np.cos(phi), s * np.sin(phi), z], 1))


def _disc(r: float, z: float, spacing: float) -> FloatArray:
    a = _ring(r, spacing)
    rho = np.linspace(0, r, max(2, math.ceil(r / spacing) + 1))
    return np.column_stack(
        [np.outer(rho, np.cos(a)).ravel(), np.outer(rho, np.sin(a)).ravel(), np.full(rho.size * a.size, z)]
    )


def _side(r: float, zs: FloatArray, spacing: float) -> FloatArray:
    a = _ring(r, spacing)
    return np.stack([np.tile(r * np.cos(a), len(zs)), np.tile(r * np.sin(a), len(zs)), np.repeat(zs, len(a))], 1)


def _surface_points(g: Any, spacing: float) -> FloatArray:
    """Points on the surface of a coal primitive in its own frame (meshes: their vertices)."""
    if isinstance(g, coal.Sphere):
        return _sphere_points(float(g.radius), spacing)
    if isinstance(g, (coal.Cylinder, coal.Capsule)):
        r, hl = float(g.radius), float(g.halfLength)
        side = _side(r, np.linspace(-hl, hl, max(2, math.ceil(2 * hl / spacing) + 1)), spacing)
        if isinstance(g, coal.Cylinder):
            return np.concatenate([side, _disc(r, -hl, spacing), _disc(r, hl, spacing)])
        ball = _sphere_points(r, spacing)
        caps = [ball[ball[:, 2] >= 0] + [0.0, 0.0, hl], ball[ball[:, 2] <= 0] - [0.0, 0.0, hl]]
        return np.concatenate([side, *caps])
    if isinstance(g, coal.Box):
        half = np.asarray(g.halfSide, float)
        pts = []
        for k in range(3):
            i1, i2 = (k + 1) % 3, (k + 2) % 3
            u = np.linspace(-half[i1], half[i1], max(2, math.ceil(2 * half[i1] / spacing) + 1))
            v = np.linspace(-half[i2], half[i2], max(2, math.ceil(2 * half[i2] / spacing) + 1))
            U, V = np.meshgrid(u, v)
            for sign in (-1.0, 1.0):
                P = np.zeros((U.size, 3))
                P[:, k], P[:, i1], P[:, i2] = sign * half[k], U.ravel(), V.ravel()
                pts.append(P)
        return np.concatenate(pts)
    return np.asarray(g.vertices(), float) if hasattr(g, "vertices") else np.zeros((0, 3))


def _inside(g: Any, pts: FloatArray) -> NDArray[np.bool_]:
    """Which points (in the primitive's frame) lie in a coal primitive; none for other shapes."""
    if isinstance(g, coal.Sphere):
        return np.asarray(np.linalg.norm(pts, axis=1) <= g.radius)
    if isinstance(g, coal.Box):
        return np.asarray(np.all(np.abs(pts) <= np.asarray(g.halfSide), axis=1))
    if isinstance(g, coal.Cylinder):
        return np.asarray((np.hypot(pts[:, 0], pts[:, 1]) <= g.radius) & (np.abs(pts[:, 2]) <= g.halfLength))
    if isinstance(g, coal.Capsule):
        axial = np.clip(pts[:, 2], -g.halfLength, g.halfLength)
        return np.asarray(np.linalg.norm(pts - np.outer(axial, [0.0, 0.0, 1.0]), axis=1) <= g.radius)
    return np.zeros(len(pts), bool)


@functools.lru_cache(maxsize=64)
def _cylinder_outside_zone(
    r: float, hl: float, zt: float, excl: float, fine: float
) -> tuple[list[tuple[Any, float]], FloatArray]:
    """A cylinder (radius ``r``, half length ``hl``) with the fingertip on its axis at ``z = zt``, less the zone.

    The slices of the cylinder farther than ``excl`` from the tip along its axis are
    coal cylinders (``(geometry, z of its centre)``); of the slab in between, the
    part outside the zone is given by points ``fine`` apart on its boundary: the
    side, the end discs, and the zone's sphere inside the cylinder.
    """
    pieces = [
        (coal.Cylinder(r, b - a), (a + b) / 2)
        for a, b in ((-hl, min(hl, zt - excl)), (max(-hl, zt + excl), hl))
        if b - a > 1e-12
    ]
    inner = math.sqrt(max(excl**2 - r**2, 0.0))  # axial offset from the tip where the side leaves the zone
    rows = [
        np.linspace(max(-hl, lo), min(hl, hi), max(2, math.ceil((hi - lo) / fine) + 1))
        for lo, hi in ((zt - excl, zt - inner), (zt + inner, zt + excl))
        if min(hl, hi) >= max(-hl, lo)
    ]
    phi_max = math.asin(min(1.0, r / excl))
    phis = np.linspace(0.0, phi_max, max(2, math.ceil(excl * phi_max / fine) + 1))
    cut = [
        np.column_stack(
            [
                np.outer(excl * np.sin(phis), np.cos(_ring(r, fine))).ravel(),
                np.outer(excl * np.sin(phis), np.sin(_ring(r, fine))).ravel(),
                np.repeat(zt + sign * excl * np.cos(phis), len(_ring(r, fine))),
            ]
        )
        for sign in (-1.0, 1.0)
    ]
    pts = np.concatenate([*(_side(r, z, fine) for z in rows), _disc(r, -hl, fine), _disc(r, hl, fine), *cut])
    pts = pts[(np.abs(pts[:, 2]) <= hl * (1 + 1e-12)) & (np.abs(pts[:, 2] - zt) < excl)]
    pts = pts[np.linalg.norm(pts - [0.0, 0.0, zt], axis=1) >= excl * (1 - 1e-9)]
    pts.setflags(write=False)  # cached
    return pieces, pts


def _coal_distance(a: Any, Ma: pin.SE3, b: Any, Mb: pin.SE3 | None = None) -> float:
    req, res = coal.DistanceRequest(), coal.DistanceResult()
    req.enable_signed_distance = True
    Mb = pin.SE3.Identity() if Mb is None else Mb
    Ta, Tb = coal.Transform3s(Ma.rotation, Ma.translation), coal.Transform3s(Mb.rotation, Mb.translation)
    return float(coal.distance(a, Ta, b, Tb, req, res))


def _points_distance(shape: Shape, M: pin.SE3, local: FloatArray) -> float:
    if not len(local):
        return math.inf
    return float(shape.signed_distance(local @ M.rotation.T + M.translation).min())


def _tip_link_distance(g: Any, M: pin.SE3, tip: FloatArray, excl: float, shape: Shape, spacing: float) -> float:
    """Distance from the object to the part of a fingertip link's geometry outside the zone about its tip.

    ``M`` places the geometry in the world, ``tip`` is the fingertip in the geometry's frame.
    Exact (coal) for a geometry clear of the zone and for the slices of a cylinder
    through the tip beyond it; the rest by points on its boundary, the zone's
    sphere included (``spacing / BAND_REFINE`` apart near a cylinder's zone, else
    ``spacing`` apart).
    """
    target = object_geometry(shape)
    if target is not None and _coal_distance(g, pin.SE3.Identity(), coal.Sphere(excl), pin.SE3(np.eye(3), tip)) >= 0:
        return _coal_distance(g, M, target)
    if target is not None and isinstance(g, coal.Cylinder) and math.hypot(tip[0], tip[1]) < 1e-9:
        pieces, pts = _cylinder_outside_zone(
            float(g.radius), float(g.halfLength), float(tip[2]), excl, spacing / BAND_REFINE
        )
        d = [_coal_distance(p, M * pin.SE3(np.eye(3), np.array([0.0, 0.0, z])), target) for p, z in pieces]
        return min([*d, _points_distance(shape, M, pts)])
    surf = _surface_points(g, spacing)
    cut = _sphere_points(excl, spacing) + tip
    pts = np.concatenate([surf[np.linalg.norm(surf - tip, axis=1) >= excl], cut[_inside(g, cut)]])
    return _points_distance(shape, M, pts)


def geometry_clearances(
    gripper: Gripper, shape: Shape, base_T: FloatArray, q: FloatArray, spacing_m: float = 0.0015
) -> dict[str, float]:
    """Signed distance [m] from the object to each collision geometry of the hand, by name.

    A geometry on a fingertip's link counts only outside ``gripper.tip_exclusion_m``
    of that fingertip. Exact (coal) where coal has the object's shape, except near a
    fingertip's zone (see :func:`_tip_link_distance`); elsewhere points ``spacing_m``
    apart on the geometry's surface.
    """
    gripper.pin_forward(q)
    gdata = pin.GeometryData(gripper.geometry)
    pin.updateGeometryPlacements(gripper.model, gripper.data, gripper.geometry, gdata)
    world = pin.SE3(base_T[:3, :3], base_T[:3, 3])
    tips = {gripper.model.frames[f].parentJoint: gripper.data.oMf[f].translation for f in gripper.tip_ids}
    target = object_geometry(shape)
    out: dict[str, float] = {}
    for k, obj in enumerate(gripper.geometry.geometryObjects):
        M = world * gdata.oMg[k]
        if obj.parentJoint in tips:
            tip = gdata.oMg[k].actInv(tips[obj.parentJoint])
            out[obj.name] = _tip_link_distance(obj.geometry, M, tip, gripper.tip_exclusion_m, shape, spacing_m)
        elif target is not None:
            out[obj.name] = _coal_distance(obj.geometry, M, target)
        else:
            out[obj.name] = _points_distance(shape, M, _surface_points(obj.geometry, spacing_m))
    return out


def hand_clearance(
    gripper: Gripper, shape: Shape, base_T: FloatArray, q: FloatArray, spacing_m: float = 0.0015
) -> float:
    """Smallest signed distance [m] from the object to the hand's parts that must not touch it."""
    return min(geometry_clearances(gripper, shape, base_T, q, spacing_m).values(), default=math.inf)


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
    points_m: FloatArray | None = None,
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
        points_m: (N, 3) where each fingertip's force acts (the contacts); default its tip frame.
    """
    tips = gripper.pin_tip_positions(base_T, q)
    err = float(np.linalg.norm(tips - targets_m, axis=1).max())
    tau = gripper.pin_torques(base_T, q, wrenches, points_m)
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
