"""Independent checks of a stage-2 posture: Pinocchio for kinematics and torques, coal for clearance.

Nothing here uses the optimiser's CasADi functions or its collision spheres:
the fingertips and torques come from Pinocchio's model of the URDF, the
clearance from the URDF's own collision geometry as Pinocchio loaded it into
coal (primitives, and meshes as coal BVH models, ``package://`` resolved and a
hand cut at its root link included: the gripper's ``geometry``).

**Rules.**

* No part of the hand may enter the object by more than
  :data:`HAND_ENTRY_TOL_M` (0.2 mm).
* A grasping fingertip's own link reaches its contact: the contact lies on or in
  the link's collision geometry within :data:`TIP_REACH_TOL_M` (1 mm: a tip's
  model, a sphere fitted to a mesh or a capsule, may not touch where the hand
  does not).
* A grasping fingertip's own link (the body its frame is fixed to) may touch the
  object near its contact and enter it by at most :data:`TIP_ENTRY_TOL_M`
  (0.5 mm; coarse collision boxes around a round fingertip). "Near" is the
  fingertip's **touch zone**: the ball about its reference point (a sphere tip's
  centre, a capsule's centre, a pad's centre, the point) of radius its extent (the
  sphere's radius, the capsule's radius plus half its segment, the pad's half
  diagonal, 0) plus :data:`TOUCH_ZONE_MARGIN_M` (5 mm). A
  geometry of that link whose point nearest the object (deepest in it) lies in
  the zone touches; the rest of it, outside the zone, answers to the first rule.
* Fingers must not pass through each other: geometries of different fingers
  (different branches below the hand's root) may overlap by at most
  :data:`FINGER_ENTRY_TOL_M` (0.2 mm). Pairs that already overlap at the hand's
  mid-range posture belong to its construction (the guides of a parallel jaw)
  and are left out.

**Distances.** Where coal has the object's shape (sphere, box, cylinder,
ellipsoid): a primitive gets coal's signed distance (GJK, and EPA's penetration
depth when they overlap: the least translation that separates them, never less
than the depth of the part's deepest point), exact both ways (to
:data:`COAL_TOL_M`), a link wholly inside the object or the object wholly inside
a link included. A mesh gets coal's distance while it is
apart from the object (exact); once coal finds them in contact its depth is the
depth of one triangle, not of the link, so the depth is then the least signed
distance of the object over the mesh's triangles (branch and bound on each
triangle, to :data:`MESH_TOL_M`). A positive distance cannot tell whether the
object lies wholly inside a mesh: the object's centre inside the mesh (its
winding number) says so, and the depth is then the object's own depth at its
centre. Where coal lacks the object's shape, points ``spacing_m`` apart on each
primitive's surface, the mesh triangles as above, and the same inside tests.
"""

from __future__ import annotations

import functools
import itertools
import math
import weakref
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import coal
import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from ..hands.collision import point_gaps
from ..hands.gripper import FACE_GAP_M, FACE_TOL_M
from ..model.environment import Environment
from ..objects.mesh import MeshShape
from ..objects.placed import PlacedShape
from ..objects.shapes import Box, Cylinder, Ellipsoid, Shape, Sphere, Superquadric

if TYPE_CHECKING:
    from ..hands.gripper import Gripper
    from ..model.contact import ContactModel

FloatArray = NDArray[np.float64]

__all__ = [
    "COAL_TOL_M",
    "EFFORT_RTOL",
    "FINGERTIP_TOL_M",
    "FINGER_ENTRY_TOL_M",
    "HAND_ENTRY_TOL_M",
    "LIMIT_TOL",
    "MESH_TOL_M",
    "SPACING_M",
    "TIP_ENTRY_TOL_M",
    "TIP_REACH_TOL_M",
    "TOUCH_ZONE_MARGIN_M",
    "GeometryDistance",
    "PostureCheck",
    "check_posture",
    "coupling_problems",
    "face_cone_problems",
    "face_normals",
    "finger_distances",
    "geometry_clearances",
    "geometry_distances",
    "hand_clearance",
    "least_signed_distance",
    "lowest_m",
    "object_geometry",
    "reach_problems",
    "servo_problems",
    "tendon_problems",
    "tilted_faces",
    "tip_reach_m",
    "touch_depths",
]

#: verification tolerances: fingertip distance [m], joint limits [rad], torques relative to their limit
FINGERTIP_TOL_M = 1e-6
LIMIT_TOL = 1e-9
EFFORT_RTOL = 1e-6
#: how far any part of the hand may enter the object [m]
HAND_ENTRY_TOL_M = 2e-4
#: how far a grasping fingertip's own link may enter the object in its touch zone [m]
TIP_ENTRY_TOL_M = 5e-4
#: how far a contact may lie from its fingertip's own link [m]: a tip's model (a sphere fitted to a mesh) may
#: deviate from the link by this much, never touch where the link is not
TIP_REACH_TOL_M = 1e-3
#: how far geometries of different fingers may overlap [m]
FINGER_ENTRY_TOL_M = 2e-4
#: the touch zone's radius beyond the fingertip's own extent [m]
TOUCH_ZONE_MARGIN_M = 0.005
#: coal's GJK and EPA tolerance [m]
COAL_TOL_M = 1e-9
#: accuracy of the least signed distance over a mesh's triangles [m]
MESH_TOL_M = 1e-6
#: spacing of the points on primitives where coal cannot answer (no coal object; outside a touch zone) [m]
SPACING_M = 2e-4
#: the branch and bound stops splitting once this many triangles remain
_BB_LIVE_MAX = 5000
#: largest gap between a sampled circle and its polygon of points [m]
SAGITTA_M = 1e-5


#: against a mesh object (whose distances are queries, not formulas), points on primitives at least this far apart [m]
MESH_OBJECT_SPACING_M = 5e-4


def object_geometry(shape: Shape) -> tuple[Any, pin.SE3] | None:
    """The object as a coal shape and its placement in the object frame, or None where coal has no such shape."""
    if isinstance(shape, PlacedShape):
        inner = object_geometry(shape.base)
        return None if inner is None else (inner[0], pin.SE3(shape.rotation, shape.translation_m) * inner[1])
    if isinstance(shape, MeshShape):
        return shape.coal_geometry(), pin.SE3.Identity()
    g = _primitive_geometry(shape)
    return None if g is None else (g, pin.SE3.Identity())


def _primitive_geometry(shape: Shape) -> Any | None:
    if isinstance(shape, Sphere):
        return coal.Sphere(shape.radius_m)
    if isinstance(shape, Box):
        return coal.Box(*shape.size_m)
    if isinstance(shape, Cylinder):
        return coal.Cylinder(shape.radius_m, shape.height_m)
    if isinstance(shape, Superquadric) and np.all(shape.exponents == 1.0):  # an ellipsoid
        return coal.Ellipsoid(*shape.radii_m)
    return None


# -- points on primitives --------------------------------------------------------------------------------
def _ring(r: float, spacing: float) -> FloatArray:
    """Angles of points on a circle of radius ``r``: ``spacing`` apart at most, sagitta below :data:`SAGITTA_M`."""
    by_sag = math.pi / math.acos(max(-1.0, 1.0 - SAGITTA_M / r)) if r > SAGITTA_M else 12
    n = max(12, math.ceil(2 * math.pi * r / spacing), math.ceil(by_sag))
    return np.asarray(np.linspace(0, 2 * math.pi, n, endpoint=False))


@functools.lru_cache(maxsize=64)
def _sphere_points(r: float, spacing: float) -> FloatArray:
    """Fibonacci points on a sphere of radius ``r`` about the origin, about ``spacing`` apart (read-only)."""
    n = max(20, int(4 * math.pi * r * r / spacing**2))
    i = np.arange(n) + 0.5
    phi, z = math.pi * (1 + 5**0.5) * i, 1 - 2 * i / n
    s = np.sqrt(1 - z * z)
    out = np.asarray(r * np.stack([s * np.cos(phi), s * np.sin(phi), z], 1))
    out.setflags(write=False)
    return out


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
    """Points on the surface of a coal primitive in its own frame (meshes: their vertices; read-only)."""
    if isinstance(g, coal.Sphere):
        return _sphere_points(float(g.radius), spacing)
    if isinstance(g, (coal.Cylinder, coal.Capsule)):
        return _round_points(float(g.radius), float(g.halfLength), isinstance(g, coal.Capsule), spacing)
    if isinstance(g, coal.Box):
        return _box_points(*(float(h) for h in g.halfSide), spacing)
    return np.asarray(g.vertices(), float) if hasattr(g, "vertices") else np.zeros((0, 3))


@functools.lru_cache(maxsize=256)
def _round_points(r: float, hl: float, capsule: bool, spacing: float) -> FloatArray:
    """Points on a cylinder's or a capsule's surface about its axis z (read-only, cached: hands reuse them)."""
    side = _side(r, np.linspace(-hl, hl, max(2, math.ceil(2 * hl / spacing) + 1)), spacing)
    if not capsule:
        out = np.concatenate([side, _disc(r, -hl, spacing), _disc(r, hl, spacing)])
    else:
        ball = _sphere_points(r, spacing)
        up = np.array([0.0, 0.0, hl])
        out = np.concatenate([side, ball[ball[:, 2] >= 0] + up, ball[ball[:, 2] <= 0] - up])
    out.setflags(write=False)
    return out


@functools.lru_cache(maxsize=256)
def _box_points(hx: float, hy: float, hz: float, spacing: float) -> FloatArray:
    """Points on a box's faces about its centre (read-only, cached: hands reuse them)."""
    half = np.array([hx, hy, hz])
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
    out = np.concatenate(pts)
    out.setflags(write=False)
    return out


def _inside(g: Any, pts: FloatArray) -> NDArray[np.bool_]:
    """Which points (in the geometry's frame) lie in a coal primitive or a mesh (winding number)."""
    if isinstance(g, coal.Sphere):
        return np.asarray(np.linalg.norm(pts, axis=1) <= g.radius)
    if isinstance(g, coal.Box):
        return np.asarray(np.all(np.abs(pts) <= np.asarray(g.halfSide), axis=1))
    if isinstance(g, coal.Cylinder):
        return np.asarray((np.hypot(pts[:, 0], pts[:, 1]) <= g.radius) & (np.abs(pts[:, 2]) <= g.halfLength))
    if isinstance(g, coal.Capsule):
        axial = np.clip(pts[:, 2], -g.halfLength, g.halfLength)
        return np.asarray(np.linalg.norm(pts - np.outer(axial, [0.0, 0.0, 1.0]), axis=1) <= g.radius)
    if _is_mesh(g):
        return np.asarray(_winding_numbers(_triangles(g), pts) > 0.5)
    return np.zeros(len(pts), bool)


# -- meshes ----------------------------------------------------------------------------------------------
def _is_mesh(g: Any) -> bool:
    return hasattr(g, "tri_indices")


_TRIANGLES: dict[int, tuple[Any, FloatArray]] = {}


def _triangles(g: Any) -> FloatArray:
    """(T, 3, 3) the triangles of a coal mesh in its frame (cached per mesh object)."""
    key = int(g.id())  # the C++ object's address: Python wrappers of one mesh differ
    hit = _TRIANGLES.get(key)
    if hit is not None and hit[0].num_tris == g.num_tris and hit[0].num_vertices == g.num_vertices:
        return hit[1]
    V = np.asarray(g.vertices(), float).reshape(-1, 3)
    F = np.array([[t[0], t[1], t[2]] for t in (g.tri_indices(i) for i in range(g.num_tris))], dtype=np.int64)
    tri = V[F.reshape(-1, 3)]
    tri.setflags(write=False)
    if len(_TRIANGLES) > 256:
        _TRIANGLES.clear()
    _TRIANGLES[key] = (g, tri)  # the wrapper keeps the mesh alive, so its address stays its own
    return tri


def _winding_numbers(tri: FloatArray, pts: FloatArray) -> FloatArray:
    """Generalised winding numbers of points about a triangle soup (1 inside a closed mesh, 0 outside)."""
    out = np.zeros(len(pts))
    chunk = max(1, 2_000_000 // max(len(tri), 1))
    for s in range(0, len(pts), chunk):
        P = pts[s : s + chunk, None, :]
        a, b, c = tri[None, :, 0] - P, tri[None, :, 1] - P, tri[None, :, 2] - P
        la, lb, lc = (np.linalg.norm(x, axis=2) for x in (a, b, c))
        det = np.einsum("ijk,ijk->ij", a, np.cross(b, c))
        den = (
            la * lb * lc
            + np.einsum("ijk,ijk->ij", a, b) * lc
            + np.einsum("ijk,ijk->ij", b, c) * la
            + np.einsum("ijk,ijk->ij", c, a) * lb
        )
        out[s : s + chunk] = 2.0 * np.arctan2(det, den).sum(axis=1) / (4 * math.pi)
    return out


def _split(tri: FloatArray) -> FloatArray:
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    ab, bc, ca = (a + b) / 2, (b + c) / 2, (c + a) / 2
    return np.concatenate([np.stack(t, 1) for t in ((a, ab, ca), (ab, b, bc), (ca, bc, c), (ab, bc, ca))])


def _least_over_triangles(shape: Shape, tri: FloatArray, tol: float = MESH_TOL_M) -> tuple[float, FloatArray]:
    """The least signed distance of the object over world triangles (T, 3, 3), and where: branch and bound.

    The signed distance is 1-Lipschitz, so over a triangle it is at least its
    value at the centroid less the centroid's largest distance to a vertex;
    triangles that cannot beat the best value found are dropped, the others
    split in four, until that bound is within ``tol`` of the best, or more than
    ``_BB_LIVE_MAX`` triangles share a nearly equal least value (a face lying flat
    on a face of a box: the value is then that shared one, within the survivors' size).
    """
    if not len(tri):
        return math.inf, np.zeros(3)
    corners = np.unique(tri.reshape(-1, 3), axis=0)  # a mesh's triangles share their corners
    vals = shape.signed_distance(corners)
    k = int(np.argmin(vals))
    best, where = float(vals[k]), corners[k]
    live = tri
    for _ in range(60):
        cen = live.mean(axis=1)
        fc = shape.signed_distance(cen)
        k = int(np.argmin(fc))
        if fc[k] < best:
            best, where = float(fc[k]), cen[k]
        reach = np.linalg.norm(live - cen[:, None, :], axis=2).max(axis=1)
        keep = fc - reach < best - tol
        if not keep.any() or keep.sum() > _BB_LIVE_MAX:  # done; or a flat minimum shared by a wide area
            break
        live = _split(live[keep])
    return best, np.asarray(where)


# -- distances to the object -----------------------------------------------------------------------------
def least_signed_distance(shape: Shape, pts: FloatArray) -> tuple[float, FloatArray]:
    """The least signed distance of the object over ``pts`` (world) and the point where, as over all of them.

    On a mesh the convex hull's plane distances bound the signed distance from below
    (:attr:`~graspopt.objects.mesh.MeshShape.hull_planes`), so points whose bound cannot
    beat the least value found are not queried: the answer is that of every point.
    """
    if not len(pts):
        return math.inf, np.zeros(3)
    if not isinstance(shape, MeshShape):
        sd = shape.signed_distance(pts)
        k = int(np.argmin(sd))
        return float(sd[k]), pts[k]
    planes = shape.hull_planes
    bound = (pts @ planes[:, :3].T + planes[:, 3]).max(axis=1)
    order = np.argsort(bound, kind="stable")
    ascending = bound[order]
    best, where, done = math.inf, pts[order[0]], 0
    while done < len(order) and ascending[done] < best:
        end = done + 256 if best == math.inf else int(np.searchsorted(ascending, best, side="left"))
        batch = order[done : max(done + 1, end)]
        sd = shape.signed_distance(pts[batch])
        k = int(np.argmin(sd))
        if sd[k] < best:
            best, where = float(sd[k]), pts[batch[k]]
        done += len(batch)
    return best, where


def _request() -> Any:
    """The coal distance request: signed, GJK and EPA to :data:`COAL_TOL_M` (their defaults stop at 1e-6)."""
    req = coal.DistanceRequest()
    req.enable_signed_distance = True
    req.gjk_tolerance, req.epa_tolerance = COAL_TOL_M, COAL_TOL_M
    req.gjk_max_iterations, req.epa_max_iterations = 256, 256
    return req


def _coal_distance(a: Any, Ma: pin.SE3, b: Any, Mb: pin.SE3 | None = None) -> tuple[float, FloatArray]:
    """The signed distance (coal) of two shapes and the point of ``a`` nearest ``b`` (deepest in it), world."""
    req, res = _request(), coal.DistanceResult()
    Mb = pin.SE3.Identity() if Mb is None else Mb
    Ta, Tb = coal.Transform3s(Ma.rotation, Ma.translation), coal.Transform3s(Mb.rotation, Mb.translation)
    d = float(coal.distance(a, Ta, b, Tb, req, res))
    return d, np.asarray(res.getNearestPoint1(), float).copy()


@dataclass(frozen=True)
class GeometryDistance:
    """How far one collision geometry of the hand is from the object.

    Attributes:
        name: the geometry's name in Pinocchio's model.
        joint: the joint it moves with.
        distance_m: signed distance (negative: it entered the object by that much) [m].
        point_m: its point nearest the object, or deepest in it, in the world [m].
        inside: the object lies wholly inside it.
    """

    name: str
    joint: int
    distance_m: float
    point_m: FloatArray
    inside: bool = False


def _object_point(shape: Shape) -> FloatArray:
    """A point inside the object: a primitive's centre, a mesh's deepest inscribed sphere's."""
    if isinstance(shape, MeshShape):
        return shape.deepest_point_m()
    return shape.translation_m if isinstance(shape, PlacedShape) else np.zeros(3)


def _object_inside(g: Any, M: pin.SE3, shape: Shape) -> bool:
    """Whether the object's inner point (:func:`_object_point`) lies inside a geometry placed at ``M``."""
    return bool(_inside(g, np.asarray(M.actInv(_object_point(shape)), float)[None, :])[0])


def _geometry_points(g: Any, M: pin.SE3, spacing: float) -> FloatArray:
    """Points on a hand geometry's surface in the world (a mesh's vertices)."""
    return np.asarray(_surface_points(g, spacing) @ M.rotation.T + M.translation)


def _distance(g: Any, M: pin.SE3, shape: Shape, spacing: float) -> GeometryDistance:
    target = object_geometry(shape)
    mesh_object = isinstance(shape, MeshShape)
    if target is not None and not _is_mesh(g) and not mesh_object:
        d, p = _coal_distance(g, M, *target)
        return GeometryDistance("", 0, d, p)
    d, p = _coal_distance(g, M, *target) if target is not None else (-math.inf, np.zeros(3))
    if d <= 0.0:  # in contact (or no coal object): the least distance over the triangles or surface points
        if _is_mesh(g):
            d, p = _least_over_triangles(shape, _triangles(g) @ M.rotation.T + M.translation)
        else:
            d, p = least_signed_distance(shape, _geometry_points(g, M, spacing))
    elif mesh_object:  # apart from the mesh's surface: wholly outside it, or wholly inside (coal cannot tell)
        pts = _geometry_points(g, M, spacing)
        if len(pts) and float(shape.signed_distance(pts[:1])[0]) < 0.0:
            d, p = least_signed_distance(shape, pts)
    if _object_inside(g, M, shape):
        centre = float(shape.signed_distance(_object_point(shape)[None, :])[0])
        return GeometryDistance("", 0, min(d, centre), M.translation.copy(), inside=True)
    return GeometryDistance("", 0, d, p)


def geometry_distances(
    gripper: Gripper, shape: Shape, base_T: FloatArray, q: FloatArray, spacing_m: float = SPACING_M
) -> list[GeometryDistance]:
    """The signed distance of every collision geometry of the hand from the object (see the module docstring)."""
    gripper.pin_forward(q)
    gdata = pin.GeometryData(gripper.geometry)
    pin.updateGeometryPlacements(gripper.model, gripper.data, gripper.geometry, gdata)
    world = pin.SE3(base_T[:3, :3], base_T[:3, 3])
    out = []
    for k, obj in enumerate(gripper.geometry.geometryObjects):
        gd = _distance(obj.geometry, world * gdata.oMg[k], shape, spacing_m)
        out.append(GeometryDistance(obj.name, int(obj.parentJoint), gd.distance_m, gd.point_m, gd.inside))
    return out


def geometry_clearances(
    gripper: Gripper, shape: Shape, base_T: FloatArray, q: FloatArray, spacing_m: float = SPACING_M
) -> dict[str, float]:
    """Signed distance [m] from the object to each collision geometry of the hand, by name (no zone left out)."""
    return {g.name: g.distance_m for g in geometry_distances(gripper, shape, base_T, q, spacing_m)}


# -- touch zones -----------------------------------------------------------------------------------------
def _zones(gripper: Gripper, base_T: FloatArray, q: FloatArray) -> list[tuple[int, FloatArray, float]]:
    """Per fingertip: (its link's joint, its reference point in the world, the touch zone's radius)."""
    centres, extents = gripper.pin_tip_positions(base_T, q), gripper.tip_extents_m
    return [
        (int(gripper.model.frames[f].parentJoint), centres[i], float(extents[i]) + TOUCH_ZONE_MARGIN_M)
        for i, f in enumerate(gripper.tip_ids)
    ]


def _outside_zone(g: Any, M: pin.SE3, centre: FloatArray, radius: float, shape: Shape, spacing: float) -> float:
    """The least signed distance of the object over the part of a geometry outside a ball (world ``centre``).

    On that part's boundary: the geometry's surface outside the ball and the
    ball's sphere inside the geometry (points ``spacing`` apart; a mesh's
    triangles not wholly inside the ball).
    """
    g.computeLocalAABB()
    if np.linalg.norm(M.act(np.asarray(g.aabb_center)) - centre) + float(g.aabb_radius) <= radius:
        return math.inf  # wholly inside the zone
    if _is_mesh(g):
        tri = _triangles(g) @ M.rotation.T + M.translation
        far = np.linalg.norm(tri - centre, axis=2).max(axis=1) > radius
        return _least_over_triangles(shape, tri[far])[0]
    local = np.asarray(M.actInv(centre), float)
    surf = _surface_points(g, spacing)
    cut = _sphere_points(radius, spacing) + local
    pts = np.concatenate([surf[np.linalg.norm(surf - local, axis=1) >= radius], cut[_inside(g, cut)]])
    if not len(pts):
        return math.inf
    return least_signed_distance(shape, pts @ M.rotation.T + M.translation)[0]


@dataclass(frozen=True)
class _Clearance:
    hand_m: float
    touch_m: list[float]
    worst: str


def _clearance(
    gripper: Gripper, shape: Shape, base_T: FloatArray, q: FloatArray, spacing_m: float = SPACING_M
) -> _Clearance:
    """The hand's clearance, each fingertip's touch depth and the geometry nearest the object."""
    if isinstance(shape, MeshShape):
        spacing_m = max(spacing_m, MESH_OBJECT_SPACING_M)
    dists = geometry_distances(gripper, shape, base_T, q, spacing_m)
    zones = _zones(gripper, base_T, q)
    touch = [0.0] * len(zones)
    hand, worst = math.inf, ""
    gdata = None
    for k, gd in enumerate(dists):
        # the fingertip's own link, nearest the object in its touch zone: it touches there, the rest counts
        zone = next(
            (
                (i, c, r)
                for i, (j, c, r) in enumerate(zones)
                if j == gd.joint and not gd.inside and np.linalg.norm(gd.point_m - c) <= r
            ),
            None,
        )
        d = gd.distance_m
        if zone is not None:
            i, c, r = zone
            touch[i] = max(touch[i], -d)
            if gdata is None:
                gdata = _placements(gripper, q)
            M = pin.SE3(base_T[:3, :3], base_T[:3, 3]) * gdata.oMg[k]
            d = _outside_zone(gripper.geometry.geometryObjects[k].geometry, M, c, r, shape, spacing_m)
        if d < hand:
            hand, worst = d, gd.name
    return _Clearance(hand, touch, worst)


def hand_clearance(
    gripper: Gripper, shape: Shape, base_T: FloatArray, q: FloatArray, spacing_m: float = SPACING_M
) -> float:
    """Smallest signed distance [m] from the object to the parts that must not touch it.

    Every geometry counts, except that a grasping fingertip's own link, where
    its deepest point lies in the fingertip's touch zone, counts only outside
    the zone (module docstring).
    """
    return _clearance(gripper, shape, base_T, q, spacing_m).hand_m


def touch_depths(
    gripper: Gripper, shape: Shape, base_T: FloatArray, q: FloatArray, spacing_m: float = SPACING_M
) -> list[float]:
    """Per fingertip, how far its own link enters the object in its touch zone [m] (0: not at all)."""
    return _clearance(gripper, shape, base_T, q, spacing_m).touch_m


# -- fingers against each other -----------------------------------------------------------------------------
def _branch(model: Any, joint: int) -> int:
    support = list(model.supports[joint])
    return int(support[1]) if len(support) > 1 else 0


def _placements(gripper: Gripper, q: FloatArray) -> Any:
    gripper.pin_forward(q)
    gdata = pin.GeometryData(gripper.geometry)
    pin.updateGeometryPlacements(gripper.model, gripper.data, gripper.geometry, gdata)
    return gdata


def _point_depth(p: FloatArray, h: Any, N: pin.SE3) -> float:
    """How deep a world point lies inside a hand geometry placed at ``N`` (<= 0: outside)."""
    req, res = _request(), coal.DistanceResult()
    Th = coal.Transform3s(N.rotation, N.translation)
    d = float(coal.distance(h, Th, _POINT, coal.Transform3s(np.eye(3), p), req, res))
    if not _is_mesh(h):
        return -d
    tri = _triangles(h)[res.b1]  # the nearest triangle: its outward normal gives the side
    n = N.rotation @ np.cross(tri[1] - tri[0], tri[2] - tri[0])
    return d if float(np.dot(p - np.asarray(res.getNearestPoint1()), n)) < 0.0 else -d


def _pair_distance(a: Any, Ma: pin.SE3, b: Any, Mb: pin.SE3) -> float:
    """Signed distance of two hand geometries (coal).

    Two primitives: coal's signed distance. With a mesh, coal's distance while
    apart; in contact, the depth of the surface points (a mesh's vertices) of
    each inside the other, among the :data:`_OVERLAP_POINTS` nearest the contact.
    """
    d, where = _coal_distance(a, Ma, b, Mb)
    if d > 0.0 or not (_is_mesh(a) or _is_mesh(b)):
        return d
    depth = -d
    for g, M, h, N in ((a, Ma, b, Mb), (b, Mb, a, Ma)):
        pts = _surface_points(g, 0.001) @ M.rotation.T + M.translation
        near = np.argsort(np.linalg.norm(pts - where, axis=1))[:_OVERLAP_POINTS]
        depth = max([depth, *(_point_depth(p, h, N) for p in pts[near])])
    return -depth


_POINT = coal.Sphere(1e-12)
#: surface points of each geometry tested for the depth of an overlap involving a mesh
_OVERLAP_POINTS = 300
_PAIRS: weakref.WeakKeyDictionary[Any, list[tuple[int, int]]] = weakref.WeakKeyDictionary()


def _finger_pairs(gripper: Gripper) -> list[tuple[int, int]]:
    """Geometry index pairs of different fingers, less those that overlap at the mid-range posture (cached)."""
    if gripper in _PAIRS:
        return _PAIRS[gripper]
    objs = gripper.geometry.geometryObjects
    branch = [_branch(gripper.model, int(o.parentJoint)) for o in objs]
    pairs = [(a, b) for a, b in itertools.combinations(range(len(objs)), 2) if 0 != branch[a] != branch[b] != 0]
    gdata = _placements(gripper, (np.asarray(gripper.lower) + np.asarray(gripper.upper)) / 2)
    keep = [
        (a, b)
        for a, b in pairs
        if _pair_distance(objs[a].geometry, gdata.oMg[a], objs[b].geometry, gdata.oMg[b]) >= -FINGER_ENTRY_TOL_M
    ]
    _PAIRS[gripper] = keep
    return keep


def finger_distances(gripper: Gripper, q: FloatArray) -> list[tuple[str, str, float]]:
    """``(geometry, geometry, signed distance [m])`` of every checked pair of geometries of different fingers.

    Pairs already overlapping at the mid-range posture are left out (module docstring).
    """
    objs = gripper.geometry.geometryObjects
    pairs = _finger_pairs(gripper)
    gdata = _placements(gripper, q)
    return [
        (objs[a].name, objs[b].name, _pair_distance(objs[a].geometry, gdata.oMg[a], objs[b].geometry, gdata.oMg[b]))
        for a, b in pairs
    ]


# -- the verdict -------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class PostureCheck:
    """What :func:`check_posture` found.

    Attributes:
        ok: every check passed.
        tips_m: (N, 3) fingertip positions by Pinocchio.
        fingertip_error_m: largest fingertip-to-contact distance.
        tau_Nm: joint torques ``sum_i J_i^T w_i`` by Pinocchio.
        clearance_m: smallest signed distance of the parts that must not touch the object
            (:func:`hand_clearance`).
        manipulability: per finger.
        problems: what failed, in words.
        touch_m: per fingertip, how far its own link enters the object in its touch zone.
        finger_clearance_m: smallest signed distance between geometries of different fingers.
    """

    ok: bool
    tips_m: FloatArray
    fingertip_error_m: float
    tau_Nm: FloatArray
    clearance_m: float
    manipulability: list[float]
    problems: list[str] = field(default_factory=list)
    touch_m: list[float] = field(default_factory=list)
    finger_clearance_m: float = math.inf


def _geometry_problems(gripper: Gripper, shape: Shape, base_T: FloatArray, q: FloatArray) -> tuple[Any, ...]:
    clr = _clearance(gripper, shape, base_T, q)
    problems = []
    if clr.hand_m < -HAND_ENTRY_TOL_M:
        problems.append(f"gripper {-clr.hand_m:.3g} m inside the object ({clr.worst})")
    for i, depth in enumerate(clr.touch_m):
        if depth > TIP_ENTRY_TOL_M:
            problems.append(f"fingertip {gripper.fingertip_names[i]}'s link {depth:.3g} m inside the object")
    fingers = finger_distances(gripper, q)
    worst = min(fingers, key=lambda f: f[2], default=("", "", math.inf))
    if worst[2] < -FINGER_ENTRY_TOL_M:
        problems.append(f"fingers pass through each other: {worst[0]} and {worst[1]} overlap by {-worst[2]:.3g} m")
    return clr, worst[2], problems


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
    environment: Environment | None = None,
) -> PostureCheck:
    """Check a posture from its numbers alone.

    Args:
        gripper: the hand.
        shape: the object.
        base_T: 4x4 ``world_T_base``.
        q: joint angles.
        targets_m: (N, 3) where each fingertip's reference point must be, in fingertip order.
        wrenches: (N, 6) each fingertip's wrench on the object ``[f; m]``.
        manipulability_floor: the floor each finger must reach.
        effort_Nm: joint torque limits to respect, or None to report only.
        points_m: (N, 3) where each fingertip's force acts (the contacts); default its tip frame.
        environment: its table (no geometry below it by more than :data:`HAND_ENTRY_TOL_M`, by coal) and its
            approach cone, when given.
    """
    tips = gripper.pin_tip_positions(base_T, q)
    err = float(np.linalg.norm(tips - targets_m, axis=1).max())
    tau = gripper.pin_torques(base_T, q, wrenches, points_m)
    clr, finger_clearance, geometry = _geometry_problems(gripper, shape, base_T, q)
    manip = gripper.pin_manipulability(base_T, q)
    problems = []
    if err > FINGERTIP_TOL_M:
        problems.append(f"fingertip {err:.3g} m from its contact")
    if np.any(q < gripper.lower - LIMIT_TOL) or np.any(q > gripper.upper + LIMIT_TOL):
        problems.append("joint limit exceeded")
    problems += geometry
    if min(manip) < manipulability_floor - 1e-7:
        problems.append(f"manipulability {min(manip):.3g} below the floor")
    if effort_Nm is not None:
        over = np.flatnonzero(np.abs(tau) > effort_Nm * (1 + EFFORT_RTOL))
        problems += [f"joint {gripper.joint_names[j]} needs {abs(tau[j]):.4g} N m > {effort_Nm[j]:.4g}" for j in over]
    problems += servo_problems(gripper, q, tau) + tendon_problems(gripper, q)
    problems += coupling_problems(gripper, base_T, q, wrenches, points_m)
    if points_m is not None:
        problems += reach_problems(gripper, base_T, q, points_m)
    if environment is not None:
        problems += environment_problems(gripper, base_T, q, environment)
    return PostureCheck(
        not problems, tips, err, tau, clr.hand_m, manip, problems, list(clr.touch_m), float(finger_clearance)
    )


#: the cone about a flat face's normal may be exceeded by this much of the largest force [N / N]
FACE_CONE_TOL = 1e-6


def lowest_m(shape: Shape, direction: FloatArray) -> float | None:
    """``min d . x`` over the solid [m] (its support function at ``-d``): exact, None where there is no closed form.

    Spheres, ellipsoids, boxes, cylinders (placed or not) and meshes (their vertices); None for a
    superquadric. The numeric twin of :mod:`graspopt.objects.symbolic`'s ``lowest``.
    """
    d = np.asarray(direction, float)
    if isinstance(shape, PlacedShape):
        base = lowest_m(shape.base, shape.rotation.T @ d)
        return None if base is None else float(d @ shape.translation_m) + base
    if isinstance(shape, MeshShape):
        return float((shape.vertices_m @ d).min())
    if isinstance(shape, Sphere):
        return -shape.radius_m * float(np.linalg.norm(d))
    if isinstance(shape, Ellipsoid):
        return -float(np.linalg.norm(shape.radii_m * d))
    if isinstance(shape, Box):
        return -float(shape.half_m @ np.abs(d))
    if isinstance(shape, Cylinder):
        return -(shape.radius_m * float(np.hypot(d[0], d[1])) + 0.5 * shape.height_m * abs(float(d[2])))
    return None


def face_normals(gripper: Gripper, base_T: FloatArray, q: FloatArray, normals: FloatArray) -> FloatArray:
    """(N, 3) per fingertip the outward normal of its contact's cone: the face's own where it presses on an edge.

    A point on a flat face of its link (:attr:`~graspopt.hands.gripper.Gripper.face_tips`) whose link, at this
    posture, crosses the contact's tangent plane by more than twice
    :data:`~graspopt.hands.gripper.FACE_TOL_M` (what stage 2's rows allow a rim; Pinocchio, its
    :attr:`~graspopt.hands.gripper.Gripper.tip_hulls`) touches, where it does not enter the object, an edge or
    a corner of it with that face: the contact's normal is the face's, and the opposite of the face's normal
    is returned (:func:`face_cone_problems` checks that the face rests on the object there). ``normals``
    (fingertip order, the object's outward normals) for every other fingertip.
    """
    out = np.array(normals, float)
    faces = sorted(gripper.face_tips)
    if not faces:
        return out
    gripper.pin_forward(q)
    R = base_T[:3, :3]
    for i in faces:
        R_tip = R @ gripper.data.oMf[gripper.tip_ids[i]].rotation
        height = float((gripper.tip_hulls[i] @ (R_tip.T @ out[i])).min())  # the link over the tangent plane
        if height < -2.0 * FACE_TOL_M:
            out[i] = -(R_tip @ gripper.tip_normals_local[i])
    return out


def tilted_faces(cone_normals: FloatArray, normals: FloatArray) -> list[int]:
    """The fingertips :func:`face_normals` gave the face's own normal: the rows where its answer differs."""
    return [i for i in range(len(cone_normals)) if np.any(cone_normals[i] != normals[i])]


def face_cone_problems(
    gripper: Gripper,
    shape: Shape,
    base_T: FloatArray,
    q: FloatArray,
    points_m: FloatArray,
    normals: FloatArray,
    forces_N: FloatArray,
    torsions_Nm: FloatArray,
    model: ContactModel,
    disturbances: bool = False,
) -> list[str]:
    """What is wrong with the fingertips that press a flat face tilted on an edge of the object, in words.

    Where :func:`face_normals` gives a fingertip the face's own normal ``n_t``: the face must rest on the object
    at its contact ``p`` (the object above the face's plane, ``n_t . p - min_x n_t . x`` at most twice
    :data:`~graspopt.hands.gripper.FACE_GAP_M`, :func:`lowest_m`: on an edge or a corner of the object, not
    tilted on a curved surface or off an edge), and the force (fingertip order, ``forces_N`` (N, 3),
    ``torsions_Nm`` (N,)) must lie in the contact model's cone about ``n_t``, as it lies about the object's
    normal (``normals``). With ``disturbances`` (a disturbance set, whose holds know only the object's normals)
    no face may be tilted.
    """
    cone = face_normals(gripper, base_T, q, normals)
    tilted = tilted_faces(cone, normals)
    out = []
    if disturbances and tilted:
        out.append("a fingertip's face presses tilted on an edge of the object: not for a disturbance set")
    for i in tilted:
        low = lowest_m(shape, -cone[i])
        name = gripper.fingertip_names[i]
        gap = None if low is None else float(-cone[i] @ points_m[i]) - low
        if gap is None:
            out.append(f"fingertip {name}'s face, tilted, presses on the {shape.kind}: no support function to check it")
        elif gap > 2.0 * FACE_GAP_M:
            out.append(
                f"fingertip {name}'s face, tilted, does not rest on the object at its contact: the object reaches "
                f"{gap * 1000:.3g} mm through the face's plane"
            )
    if not tilted:
        return out
    viol = model.cone_violation(forces_N[tilted], torsions_Nm[tilted], cone[tilted])
    scale = max(1.0, float(np.abs(forces_N).max(initial=0.0)))
    return out + [
        f"fingertip {gripper.fingertip_names[i]}'s force leaves the cone about its face's normal by {v:.3g} N "
        "(the face, tilted, presses on an edge of the object)"
        for i, v in zip(tilted, viol, strict=True)
        if v > FACE_CONE_TOL * scale
    ]


def tendon_problems(gripper: Gripper, q: FloatArray) -> list[str]:
    """The limited tendons over several coordinates (an MJCF hand's) whose length ``q`` puts out of range, in words.

    Each :attr:`~graspopt.hands.gripper.Gripper.tendon_limits` length within its range to :data:`LIMIT_TOL` times
    the sum of its coefficients (the joint limits' tolerance, in the tendon's unit).
    """
    if not gripper.tendon_limits:
        return []
    lengths = gripper.tendon_lengths(q)
    out = []
    for (name, limit), length in zip(gripper.tendon_limits.items(), lengths, strict=True):
        tol = LIMIT_TOL * sum(abs(c) for c in limit.coefs)
        if not limit.lower - tol <= length <= limit.upper + tol:
            out.append(
                f"tendon {name}'s length {length:.6g} is outside its range [{limit.lower:.6g}, {limit.upper:.6g}]"
            )
    return out


def servo_problems(gripper: Gripper, q: FloatArray, tau_Nm: FloatArray) -> list[str]:
    """The joints whose position servo cannot command their torque, in words.

    The setpoint ``q + tau / stiffness`` lies outside the servo's control range
    (:attr:`~graspopt.hands.gripper.Gripper.servo_range`, an MJCF hand's).
    """
    setpoints = gripper.setpoints(q, tau_Nm)
    if setpoints is None or not np.isfinite(gripper.servo_range).any():
        return []
    lo, hi = gripper.servo_range[:, 0], gripper.servo_range[:, 1]
    out = np.flatnonzero((setpoints < lo - LIMIT_TOL) | (setpoints > hi + LIMIT_TOL))
    return [
        f"joint {gripper.joint_names[j]}'s servo cannot command its torque: setpoint q + tau / kp = "
        f"{setpoints[j]:.4g} outside its control range [{lo[j]:.4g}, {hi[j]:.4g}]"
        for j in out
    ]


def tip_reach_m(gripper: Gripper, base_T: FloatArray, q: FloatArray, points_m: FloatArray) -> FloatArray:
    """(N,) how far each contact lies from its fingertip's own link, its collision geometry (coal) [m].

    0 where the point is on or in it; NaN for a link without collision geometry.
    """
    gdata, world = _placements(gripper, q), pin.SE3(base_T[:3, :3], base_T[:3, 3])
    out = np.full(len(gripper.tip_ids), np.nan)
    for i, f in enumerate(gripper.tip_ids):
        joint, placed = gripper.model.frames[f].parentJoint, []
        for k, obj in enumerate(gripper.geometry.geometryObjects):
            if obj.parentJoint == joint:
                M = world * gdata.oMg[k]
                placed.append((obj.geometry, coal.Transform3s(M.rotation, M.translation)))
        if placed:
            out[i] = float(point_gaps(placed, np.asarray(points_m[i], float)[None, :])[0])
    return out


def reach_problems(gripper: Gripper, base_T: FloatArray, q: FloatArray, points_m: FloatArray) -> list[str]:
    """The fingertips whose own link does not reach their contact, in words.

    A tip's model (a sphere fitted to a mesh, a capsule, a declared point) stands
    for the hand's surface; the contact must lie on the link's real collision
    geometry within :data:`TIP_REACH_TOL_M`, else the plan touches where the hand
    does not (a fitted tip's back, a declared point off the link).
    """
    reach = tip_reach_m(gripper, base_T, q, points_m)
    return [
        f"fingertip {gripper.fingertip_names[i]}'s link stands {d:.3g} m off its contact (the tip's model "
        "reaches where the hand does not)"
        for i, d in enumerate(reach)
        if d > TIP_REACH_TOL_M
    ]


def coupling_problems(
    gripper: Gripper, base_T: FloatArray, q: FloatArray, wrenches: FloatArray, points_m: FloatArray | None = None
) -> list[str]:
    """The coupled joints whose torque their coupling cannot carry, in words.

    A tendon holds its joint at one end of its play and pushes it one way only
    (:attr:`~graspopt.hands.gripper.Gripper.one_way`): the joint's own torque (Pinocchio, every joint free)
    must have that sign, else the joint would move across the play.
    """
    if not gripper.one_way:
        return []
    own = gripper.pin_joint_torques(base_T, q, wrenches, points_m)
    tol = 1e-9 + 1e-6 * float(np.abs(own).max(initial=0.0))
    out = []
    for name, sign in gripper.one_way.items():
        t = float(own[gripper.model_joint_names.index(name)])
        if sign * t < -tol:
            way = "positive" if sign > 0 else "negative"
            out.append(f"joint {name} needs {t:.4g} N m, but its tendon carries only {way} torque on it (its play)")
    return out


# -- the environment -------------------------------------------------------------------------------------------
def table_clearance(gripper: Gripper, base_T: FloatArray, q: FloatArray, environment: Environment) -> float:
    """The least signed distance [m] of the hand's collision geometry above the table (coal; inf without one)."""
    if environment.table is None:
        return math.inf
    n, d = np.split(environment.parameters(1.0)[:4], [3])
    plane = coal.Halfspace(n, float(d[0]))
    world = pin.SE3(base_T[:3, :3], base_T[:3, 3])
    gdata = _placements(gripper, q)
    return min(
        _coal_distance(obj.geometry, world * gdata.oMg[k], plane)[0]
        for k, obj in enumerate(gripper.geometry.geometryObjects)
    )


def environment_problems(gripper: Gripper, base_T: FloatArray, q: FloatArray, environment: Environment) -> list[str]:
    """What a posture breaks of its environment: the table (coal) and the approach cone."""
    problems = []
    below = table_clearance(gripper, base_T, q, environment)
    if below < -HAND_ENTRY_TOL_M:
        problems.append(f"the hand is {-below * 1e3:.3g} mm below the table")
    if environment.approach is not None:
        par = environment.parameters(1.0)
        cos = float((base_T[:3, :3] @ par[7:10]) @ par[4:7])
        angle = math.degrees(math.acos(max(-1.0, min(1.0, cos))))
        if angle > environment.approach.max_angle_deg + 1e-6:
            problems.append(
                f"the approach is {angle:.3g} deg from its axis (at most {environment.approach.max_angle_deg:g})"
            )
    return problems
