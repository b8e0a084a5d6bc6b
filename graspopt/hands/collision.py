"""The hand's collision model for the optimiser: sphere covers of its URDF collision geometry.

Every collision geometry of the URDF is covered by spheres (centres fixed to a
joint, each with its radius) whose union contains it, fitted to the geometry's
own shape:

* a sphere is itself;
* a cylinder or capsule is spheres along its axis, spaced by about its radius
  ``r`` and of radius ``hypot(r, spacing / 2)``;
* a box is a grid of spheres over its mid-plane (spacing ``spacing_m``, or
  coarser on a box at least 18 mm thick while no sphere stands out of it by
  more than :data:`BOX_STANDOUT_M`) of radius ``sqrt(h^2 + (s1/2)^2 + (s2/2)^2)``, ``h``
  its smallest half extent;
* a mesh (the triangles Pinocchio loaded into coal) is a **surface cover**
  (:func:`mesh_cover`): its triangles are split until no edge is longer than
  the target radius (``spacing_m``), grouped by a k-means (Lloyd) clustering of
  their centroids seeded by farthest-point sampling, and each group gets a
  sphere whose radius is the largest distance of the group's triangle vertices
  from its centre. A ball holding a triangle's three vertices holds the
  triangle, so the union of the spheres contains the whole mesh surface (not
  only sampled points). The centre starts at the group's area-weighted centre
  and is sunk into the body along the group's inward normal as far as that
  lowers the bound ``r - delta`` on how far the sphere stands out of the body
  (``delta``: the centre's distance to the surface, by coal). At most
  ``max_mesh_spheres`` (48) spheres per mesh, computed once per mesh. For the
  G1 Dex3 finger meshes (about 60 x 18 x 26 mm) the spheres stand out of the
  surface by 3.5 mm on average and 6.5 mm at most (the former bounding-box
  cover: 12 and 34 mm). The inside of a closed mesh is not covered: an object
  cannot enter it without crossing the surface, except when wholly inside it,
  which the re-check tests (:mod:`graspopt.checks.posture`).

Each :class:`CollisionSample` says which finger moves it (``finger``: the
grasping fingertip whose kinematic chain carries it, None for the palm and for
fingers that do not grasp; ``branch``: the first joint below the hand's root on
the way to it, 0 for the palm), so that finger-finger rows can pair samples of
different branches.

**Touch zones.** A grasping fingertip touches the object with its own link, so
the spheres of that link that reach into the fingertip's own extent (the ball of
radius :func:`touch_extents_m` about its reference point: the sphere of a
sphere tip, the disc of a pad, the point of a point tip) are left out of the
optimiser's model; the re-check of every posture allows that link to enter the
object by at most 0.5 mm near its contact and uses coal's exact distances on
the real geometry (:mod:`graspopt.checks.posture`). :func:`touch_cones` gives,
per fingertip, the cone of contact directions in which the rest of its link
stays within that allowance (a smooth row for the optimiser).
"""

from __future__ import annotations

import hashlib
import itertools
import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import coal
import numpy as np
from numpy.typing import NDArray

from ..errors import GripperError
from ..objects.cover import mesh_cover

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

__all__ = [
    "BOX_STANDOUT_M",
    "MAX_MESH_SPHERES",
    "THICK_BOX_HALF_M",
    "TOUCH_REACH_M",
    "CollisionSample",
    "TouchCone",
    "collision_samples",
    "hand_samples",
    "link_gap_m",
    "link_radius_m",
    "mesh_cover",
    "mesh_triangles",
    "near_hull",
    "near_points",
    "point_gaps",
    "reference_gap_m",
    "sphere_cover",
    "touch_cones",
    "touch_extents_m",
]

log = logging.getLogger(__name__)

#: largest number of spheres covering one mesh
MAX_MESH_SPHERES = 48
#: how far a thick box's spheres may stand out of its faces (a coarser grid than ``spacing_m``) [m]
BOX_STANDOUT_M = 0.002
#: a box is thick when its smallest half extent is at least this [m]
THICK_BOX_HALF_M = 0.009
#: a touch cone's directions put the contact within this of the fingertip link's own geometry [m] (the verifier
#: allows 1 mm: :data:`graspopt.checks.posture.TIP_REACH_TOL_M`)
TOUCH_REACH_M = 8e-4
#: mesh covers by (mesh content, spacing, count): a hand's fingers often share one mesh
_COVERS: dict[tuple[str, float, int], tuple[FloatArray, FloatArray]] = {}


@dataclass(frozen=True)
class CollisionSample:
    """One swept sphere of the optimiser's collision model.

    Attributes:
        joint: Pinocchio joint index the sphere moves with.
        point_m: centre in that joint's frame [m].
        radius_m: radius [m].
        geometry: name of the collision geometry it covers.
        finger: index (into the gripper's fingertips) of the grasping fingertip
            whose kinematic chain moves it (the first such one when fingertips
            share links); None for the palm (joint 0) and for links of fingers
            that do not grasp.
        branch: the joint index of the first joint below the hand's root on the
            way to ``joint`` (0 for the palm): samples of different non-zero
            branches are on different fingers, grasping or not.
    """

    joint: int
    point_m: FloatArray
    radius_m: float
    geometry: str
    finger: int | None = None
    branch: int = 0


@dataclass(frozen=True)
class TouchCone:
    """The contact directions in which a fingertip's own link stays out of the object.

    With ``u`` the unit direction from the fingertip's reference point to its
    contact, in the fingertip frame (``u = -R_tip^T n`` for an outward object
    normal ``n``), the rest of the link enters the tangent half-space of the
    contact by at most ``allowance_m`` when ``u . axis >= cos_half_angle``.

    Attributes:
        axis: unit axis in the fingertip frame.
        cos_half_angle: cosine of the cone's half angle (-1: any direction).
        allowance_m: the allowed entry the cone was sized for [m].
    """

    axis: FloatArray
    cos_half_angle: float
    allowance_m: float


# -- covers of the primitives -----------------------------------------------------------------------
def _box_cover(half: FloatArray, centre: FloatArray, spacing: float) -> tuple[FloatArray, FloatArray]:
    """A grid of spheres over the box's mid-plane: ``spacing`` apart, or farther on a thick box.

    A sphere of the grid stands out of the box's faces by ``r - h`` (``h``: the smallest
    half extent); on a thick box (``h`` at least :data:`THICK_BOX_HALF_M`: a palm, a
    phalanx) the grid is as coarse as keeps that within :data:`BOX_STANDOUT_M`, which
    needs far fewer spheres; a thin box (a pad, a finger plate) keeps ``spacing``.
    """
    k = int(np.argmin(half))
    h = float(half[k])
    if h >= THICK_BOX_HALF_M:
        spacing = max(spacing, 2.0 * math.sqrt(((h + BOX_STANDOUT_M) ** 2 - h**2) / 2.0))
    axes = [i for i in range(3) if i != k]
    counts = [max(2, math.ceil(2 * half[i] / spacing) + 1) for i in axes]
    grids = [np.linspace(-half[i], half[i], c) for i, c in zip(axes, counts, strict=True)]
    # spheres this big contain the box between the grid points
    r = math.sqrt(half[k] ** 2 + sum((half[i] / (c - 1)) ** 2 for i, c in zip(axes, counts, strict=True)))
    A, B = np.meshgrid(grids[0], grids[1], indexing="ij")
    pts = np.tile(np.asarray(centre, float), (A.size, 1))
    pts[:, axes[0]], pts[:, axes[1]] = A.ravel(), B.ravel()
    return pts, np.full(len(pts), r)


def mesh_triangles(geometry: Any) -> tuple[FloatArray, IntArray]:
    """``(vertices (V, 3), triangles (T, 3))`` of a coal BVH mesh (as Pinocchio loaded it), in its frame."""
    V = np.asarray(geometry.vertices(), float).reshape(-1, 3)
    F = np.array(
        [[t[0], t[1], t[2]] for t in (geometry.tri_indices(i) for i in range(geometry.num_tris))], dtype=np.int64
    ).reshape(-1, 3)
    return V, F


def sphere_cover(geometry: Any, spacing_m: float, max_spheres: int = MAX_MESH_SPHERES) -> tuple[FloatArray, FloatArray]:
    """Sphere centres (in the geometry's frame) and radii whose union contains a coal shape (module docstring).

    Mesh covers are computed once per mesh content and reused.
    """
    if isinstance(geometry, coal.Sphere):
        return np.zeros((1, 3)), np.array([float(geometry.radius)])
    if isinstance(geometry, (coal.Cylinder, coal.Capsule)):
        r, hl = float(geometry.radius), float(geometry.halfLength)
        n = max(2, math.ceil(2 * hl / max(r, 1e-6)) + 1)
        pts = np.column_stack([np.zeros(n), np.zeros(n), np.linspace(-hl, hl, n)])
        return pts, np.full(n, math.hypot(r, hl / (n - 1)))  # spheres this big contain the cylinder between them
    if isinstance(geometry, coal.Box):
        return _box_cover(np.asarray(geometry.halfSide, float), np.zeros(3), spacing_m)
    if hasattr(geometry, "tri_indices"):
        V, F = mesh_triangles(geometry)
        key = (hashlib.sha1(V.tobytes() + F.tobytes()).hexdigest(), float(spacing_m), int(max_spheres))
        if key not in _COVERS:
            if len(_COVERS) > 128:
                _COVERS.clear()
            _COVERS[key] = mesh_cover(V, F, spacing_m, max_spheres, mesh=geometry)
        centres, radii = _COVERS[key]
        return centres.copy(), radii.copy()
    geometry.computeLocalAABB()  # another coal shape (a URDF does not make them): its bounding box
    lo, hi = np.asarray(geometry.aabb_local.min_, float), np.asarray(geometry.aabb_local.max_, float)
    log.info("collision geometry %s: covered as its bounding box", type(geometry).__name__)
    return _box_cover((hi - lo) / 2, (hi + lo) / 2, spacing_m)


# -- the hand's samples ------------------------------------------------------------------------------
def touch_extents_m(tip_radii: FloatArray, tip_sizes: FloatArray, tip_lengths: FloatArray | None = None) -> FloatArray:
    """Each fingertip's extent about its reference point [m].

    A sphere's radius, a pad's half diagonal, a capsule's radius plus half its segment's length (``tip_lengths``,
    0 for the other kinds), else 0.
    """
    sizes = np.asarray(tip_sizes, float).reshape(-1, 2)
    radii = np.asarray(tip_radii, float)
    if tip_lengths is not None:
        radii = radii + 0.5 * np.asarray(tip_lengths, float)
    return np.maximum(radii, 0.5 * np.hypot(sizes[:, 0], sizes[:, 1]))


def _branch(model: Any, joint: int) -> int:
    support = list(model.supports[joint])
    return int(support[1]) if len(support) > 1 else 0


def hand_samples(
    model: Any,
    geometry_model: Any,
    tip_ids: Sequence[int],
    tip_extents: Sequence[float],
    spacing_m: float = 0.006,
    max_mesh_spheres: int = MAX_MESH_SPHERES,
) -> list[CollisionSample]:
    """The sphere cover of every collision geometry, tagged with its finger, less the fingertips' touch zones.

    Args:
        model: the hand's Pinocchio model (the one the geometry was built for).
        geometry_model: Pinocchio's collision ``GeometryModel``.
        tip_ids: the grasping fingertips' frame ids.
        tip_extents: each fingertip's extent about its frame [m] (:func:`touch_extents_m`).
        spacing_m: largest spacing of the spheres on boxes, target radius on meshes [m].
        max_mesh_spheres: largest number of spheres per mesh.

    Returns:
        The samples; a fingertip's own link (the body of its frame's joint) loses
        the spheres that reach into the ball of radius ``tip_extents[i]`` about the tip.
    """
    tips = [(int(model.frames[f].parentJoint), np.asarray(model.frames[f].placement.translation)) for f in tip_ids]
    chains = [set(int(j) for j in model.supports[j_tip]) for j_tip, _ in tips]
    out: list[CollisionSample] = []
    for obj in geometry_model.geometryObjects:
        j = int(obj.parentJoint)
        finger = next((i for i, chain in enumerate(chains) if j > 0 and j in chain), None)
        centres, radii = sphere_cover(obj.geometry, spacing_m, max_mesh_spheres)
        for c, r in zip(centres, radii, strict=True):
            p = obj.placement.act(c)
            if any(
                jt == j and np.linalg.norm(p - ref) < ext + r for (jt, ref), ext in zip(tips, tip_extents, strict=True)
            ):
                continue
            out.append(CollisionSample(j, p, float(r), obj.name, finger, _branch(model, j)))
    return out


def collision_samples(
    geometry_model: Any, tip_frames: list[tuple[int, FloatArray]], spacing_m: float, tip_exclusion_m: float | None
) -> tuple[list[CollisionSample], float]:
    """The former interface: the cover less the spheres centred within ``tip_exclusion_m`` of a fingertip.

    Kept for callers without a model (no ``finger``/``branch`` tags: None and 0);
    :func:`hand_samples` is the model-aware one. Default zone: twice the distal
    links' largest cylinder radius, at least 4 mm.
    """
    tip_joints = {j for j, _ in tip_frames}
    raw: list[CollisionSample] = []
    distal_radius = 0.0
    for obj in geometry_model.geometryObjects:
        g = obj.geometry
        if obj.parentJoint in tip_joints and isinstance(g, (coal.Cylinder, coal.Capsule)):
            distal_radius = max(distal_radius, float(g.radius))
        centres, radii = sphere_cover(g, spacing_m)
        raw += [
            CollisionSample(int(obj.parentJoint), obj.placement.act(c), float(r), obj.name)
            for c, r in zip(centres, radii, strict=True)
        ]
    excl = tip_exclusion_m if tip_exclusion_m is not None else max(2.0 * distal_radius, 0.004)
    keep = [
        s
        for s in raw
        if not any(j == s.joint and np.linalg.norm(s.point_m - p) < excl * (1 - 1e-6) for j, p in tip_frames)
    ]
    return keep, excl


# -- touch cones -------------------------------------------------------------------------------------
def _fibonacci(n: int) -> FloatArray:
    i = np.arange(n) + 0.5
    phi, z = math.pi * (1 + 5**0.5) * i, 1 - 2 * i / n
    s = np.sqrt(1 - z * z)
    return np.asarray(np.stack([s * np.cos(phi), s * np.sin(phi), z], 1))


def _support_points(geometry: Any) -> FloatArray:
    """Points whose convex hull is (or, for round shapes, closely approximates) a coal shape's, in its frame."""
    if isinstance(geometry, coal.Box):
        h = np.asarray(geometry.halfSide, float)
        return np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * h
    if hasattr(geometry, "tri_indices"):
        return mesh_triangles(geometry)[0]
    if isinstance(geometry, (coal.Sphere, coal.Cylinder, coal.Capsule)):
        d = _fibonacci(2000) * float(geometry.radius)
        r = float(geometry.radius)
        if isinstance(geometry, coal.Sphere):
            return d
        hl = float(geometry.halfLength)
        if isinstance(geometry, coal.Capsule):
            up = np.array([0.0, 0.0, hl])
            return np.concatenate([d + up, d - up])
        a = np.linspace(0, 2 * math.pi, 720, endpoint=False)
        ring = np.column_stack([r * np.cos(a), r * np.sin(a), np.zeros_like(a)])
        up = np.array([0.0, 0.0, hl])
        return np.concatenate([ring + up, ring - up])
    raise GripperError(f"gripper: no support points for a coal {type(geometry).__name__} collision geometry")


def point_gaps(placed: list[tuple[Any, Any]], points: FloatArray) -> FloatArray:
    """(M,) each point's distance from the nearest of the placed coal geometries (0 on or inside a primitive) [m].

    ``placed``: ``(geometry, coal.Transform3s)`` pairs in the points' frame. A sphere in closed form; the other
    shapes by coal, one query per point; inf without geometry.
    """
    tiny, req = coal.Sphere(1e-12), coal.DistanceRequest()
    out = np.full(len(points), math.inf)
    for g, T in placed:
        if isinstance(g, coal.Sphere):
            d = np.linalg.norm(points - np.asarray(T.getTranslation()), axis=1) - float(g.radius)
            out = np.minimum(out, np.maximum(d, 0.0))
            continue
        for k, p in enumerate(points):
            if out[k] == 0.0:
                continue
            d = float(coal.distance(g, T, tiny, coal.Transform3s(np.eye(3), p), req, coal.DistanceResult()))
            out[k] = min(out[k], max(0.0, d))
    return out


def touch_cones(
    model: Any,
    geometry_model: Any,
    tip_ids: Sequence[int],
    tip_radii: Sequence[float],
    allowance_m: float = 4e-4,
    directions: int = 1500,
    standoff_m: float = 4e-4,
) -> list[TouchCone]:
    """Per fingertip, the widest cone of contact directions in which its own link keeps out of the object.

    The object is bounded by the tangent half-space at the contact (exact for a
    flat face, conservative for a convex object): with the contact at
    ``ref + radius u``, the link enters it by ``h(u) - radius``, ``h`` the
    support function of the link's collision geometry about the tip's
    reference point. Directions ``u`` (a Fibonacci set) with ``h(u) - radius <=
    allowance_m`` are allowed, as long as the link also reaches the tangent
    plane to within ``standoff_m`` (``h(u) - radius >= -standoff_m``: a tip
    sphere fitted to a curved mesh stands proud of it away from the fit, and a
    contact there would touch the model, not the hand), and as long as the contact
    ``ref + radius u`` itself lies within :data:`TOUCH_REACH_M` of the link's
    geometry (coal: the link's surface reaches the tangent plane where the contact
    is, not beside it); the cone is the widest one about an allowed direction
    containing no disallowed one. Meaningful for sphere and point tips.
    """
    out = []
    dirs = _fibonacci(directions)
    for f, rho in zip(tip_ids, tip_radii, strict=True):
        P, placed = _link_points(model, geometry_model, f)
        if not len(P):
            out.append(TouchCone(np.array([0.0, 0.0, 1.0]), -1.0, allowance_m))
            continue
        entry = (dirs @ P.T).max(axis=1) - float(rho)
        ok = (entry <= allowance_m) & (entry >= -standoff_m)
        ok[ok] = point_gaps(placed, float(rho) * dirs[ok]) <= TOUCH_REACH_M
        if ok.all() or not ok.any():
            axis = dirs[int(np.argmin(entry))]
            out.append(TouchCone(axis, -1.0 if ok.all() else 1.0, allowance_m))
            continue
        # per allowed direction, the cosine to its nearest disallowed one; the widest cone wins
        nearest_bad = (dirs[ok] @ dirs[~ok].T).max(axis=1)
        best = int(np.argmin(nearest_bad))
        out.append(TouchCone(dirs[ok][best], float(nearest_bad[best]), allowance_m))
    return out


def reference_gap_m(model: Any, geometry_model: Any, frame_id: int) -> float:
    """How far a fingertip's reference point lies from its own link's collision geometry [m] (0 on or in it).

    NaN for a link without collision geometry.
    """
    placed = _link_points(model, geometry_model, frame_id)[1]
    return float(point_gaps(placed, np.zeros((1, 3)))[0]) if placed else math.nan


def _link_points(model: Any, geometry_model: Any, frame_id: int) -> tuple[FloatArray, list[tuple[Any, Any]]]:
    """A fingertip's own link: its geometries' support points (M, 3) and the geometries, in the fingertip frame."""
    frame = model.frames[frame_id]
    j, M = frame.parentJoint, frame.placement
    pts, placed = [], []
    for obj in geometry_model.geometryObjects:
        if obj.parentJoint == j:
            G = M.actInv(obj.placement)  # the geometry in the fingertip frame
            pts.append(_support_points(obj.geometry) @ np.asarray(G.rotation).T + np.asarray(G.translation))
            placed.append((obj.geometry, coal.Transform3s(np.asarray(G.rotation), np.asarray(G.translation))))
    return (np.concatenate(pts) if pts else np.zeros((0, 3))), placed


def _hull(P: FloatArray) -> FloatArray:
    """The vertices of the convex hull of ``P`` (all of them when fewer than 5 or flat)."""
    from scipy.spatial import ConvexHull, QhullError

    if len(P) < 5:
        return np.asarray(P, float)
    try:
        return np.asarray(P[ConvexHull(P).vertices], float)
    except QhullError:  # flat or degenerate: every point
        return np.asarray(P, float)


def _triangle_distances(V: FloatArray, F: IntArray) -> FloatArray:
    """(T,) each triangle's least distance from the origin [m] (vertices, edges, or its face)."""
    A, B, C = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]

    def segment(P: FloatArray, Q: FloatArray) -> FloatArray:
        d = Q - P
        t = np.clip(-np.einsum("ij,ij->i", P, d) / np.maximum(np.einsum("ij,ij->i", d, d), 1e-30), 0.0, 1.0)
        return np.asarray(np.linalg.norm(P + t[:, None] * d, axis=1))

    best = np.minimum(np.minimum(segment(A, B), segment(B, C)), segment(C, A))
    n = np.cross(B - A, C - A)
    nn = np.linalg.norm(n, axis=1)
    ok = nn > 1e-30
    n[ok] /= nn[ok, None]
    h = np.einsum("ij,ij->i", A, n)  # the origin's height below the face's plane
    X = h[:, None] * n  # its projection on that plane
    inside = ok.copy()
    for P, Q in ((A, B), (B, C), (C, A)):
        inside &= np.einsum("ij,ij->i", np.cross(Q - P, X - P), n) >= 0
    return np.where(inside, np.minimum(best, np.abs(h)), best)


def near_points(model: Any, geometry_model: Any, frame_id: int, reach_m: float) -> FloatArray:
    """(K, 3) the support points of the parts of a fingertip's own link that come within ``reach_m`` of it [m].

    In the fingertip frame: every vertex of a mesh triangle whose least distance from the fingertip's
    reference point is within ``reach_m``, and every support point of a primitive (box corners, points on
    round shapes) that comes within it (coal). The parts are whole, so the least of a linear function over
    these points (a height over a plane) is at most its least over the link's surface within the ball.
    """
    _, placed = _link_points(model, geometry_model, frame_id)
    out, tiny, req = [], coal.Sphere(1e-9), coal.DistanceRequest()
    for geometry, T in placed:
        R, t = np.asarray(T.getRotation()), np.asarray(T.getTranslation())
        if hasattr(geometry, "tri_indices"):
            V, F = mesh_triangles(geometry)
            V = V @ R.T + t
            out.append(V[np.unique(F[_triangle_distances(V, F) <= reach_m])])
            continue
        d = coal.distance(geometry, T, tiny, coal.Transform3s(), req, coal.DistanceResult())
        if d <= reach_m:
            out.append(_support_points(geometry) @ R.T + t)
    return np.concatenate(out) if out else np.zeros((0, 3))


def near_hull(model: Any, geometry_model: Any, frame_id: int, reach_m: float) -> FloatArray:
    """(K, 3) the convex hull's vertices of :func:`near_points` (the least of a linear function over them) [m]."""
    return _hull(near_points(model, geometry_model, frame_id, reach_m))


def link_radius_m(geometry_model: Any, joint: int) -> float:
    """How far the collision geometry of a joint's link reaches from the joint's origin [m] (its support points)."""
    r = 0.0
    for obj in geometry_model.geometryObjects:
        if obj.parentJoint == joint:
            P = _support_points(obj.geometry) @ np.asarray(obj.placement.rotation).T + np.asarray(
                obj.placement.translation
            )
            r = max(r, float(np.linalg.norm(P, axis=1).max(initial=0.0)))
    return r


def link_gap_m(model: Any, geometry_model: Any, joint_a: int, joint_b: int, qs: FloatArray) -> FloatArray:
    """(M,) the least distance between the collision geometries of two joints' links at each posture [m] (coal).

    Args:
        model: the hand's Pinocchio model.
        geometry_model: its collision geometry.
        joint_a: one link's joint.
        joint_b: the other's.
        qs: (M, nq) postures.
    """
    import pinocchio as pin

    data, gdata = model.createData(), pin.GeometryData(geometry_model)
    objs = list(enumerate(geometry_model.geometryObjects))
    A = [(k, o.geometry) for k, o in objs if o.parentJoint == joint_a]
    B = [(k, o.geometry) for k, o in objs if o.parentJoint == joint_b]
    req, out = coal.DistanceRequest(), np.full(len(qs), math.inf)
    for m, q in enumerate(qs):
        pin.updateGeometryPlacements(model, data, geometry_model, gdata, np.asarray(q, float))
        for (ka, ga), (kb, gb) in itertools.product(A, B):
            Ma, Mb = gdata.oMg[ka], gdata.oMg[kb]
            Ta, Tb = (coal.Transform3s(np.asarray(M.rotation), np.asarray(M.translation)) for M in (Ma, Mb))
            out[m] = min(out[m], float(coal.distance(ga, Ta, gb, Tb, req, coal.DistanceResult())))
    return out
