"""Sphere covers of triangle meshes: spheres whose union contains a mesh's surface.

A mesh's triangles are split until no edge is longer than the target radius,
grouped by a k-means (Lloyd) clustering of their centroids seeded by
farthest-point sampling, and each group gets a sphere whose radius is the
largest distance of the group's triangle vertices from its centre. A ball
holding a triangle's three vertices holds the triangle, so the union of the
spheres contains the whole surface (not only sampled points). With the mesh's
coal model, each centre is sunk into the body along its group's inward normal
as far as that lowers the bound ``r - delta`` on how far the sphere stands out
of the body (``delta``: the centre's distance to the surface, by coal).

Used for the hand's links (:mod:`graspopt.hands.collision`) and for mesh
objects (:mod:`graspopt.objects.mesh`).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

__all__ = ["LLOYD_ITERATIONS", "SINK_DEPTHS", "mesh_cover", "ray_hits"]

#: Lloyd iterations of the mesh cover's clustering
LLOYD_ITERATIONS = 8
#: triangle centroids the clustering is fitted on (every triangle is assigned afterwards)
_FIT_POINTS = 20000
#: depths tried when sinking a mesh cover's sphere into the body
SINK_DEPTHS = 12


def _subdivide(V: FloatArray, F: IntArray, max_edge_m: float) -> tuple[FloatArray, IntArray]:
    """The triangles split in four (at their edges' midpoints) until no edge exceeds ``max_edge_m``.

    The pieces need not share vertices (a cover only needs their union).
    """
    tri = V[F]
    for _ in range(12):
        edges = np.linalg.norm(tri - np.roll(tri, -1, axis=1), axis=2).max(axis=1)
        big = edges > max_edge_m
        if not big.any():
            break
        a, b, c = tri[big, 0], tri[big, 1], tri[big, 2]
        ab, bc, ca = (a + b) / 2, (b + c) / 2, (c + a) / 2
        pieces = np.concatenate([np.stack(t, 1) for t in ((a, ab, ca), (ab, b, bc), (ca, bc, c), (ab, bc, ca))])
        tri = np.concatenate([tri[~big], pieces])
    return tri.reshape(-1, 3), np.arange(3 * len(tri), dtype=np.int64).reshape(-1, 3)


def _farthest_points(points: FloatArray, weights: FloatArray, k: int) -> FloatArray:
    """``k`` seeds by farthest-point sampling, from the point farthest from the weighted mean."""
    mean = weights @ points / weights.sum()
    first = int(np.argmax(np.linalg.norm(points - mean, axis=1)))
    seeds = [first]
    d = np.linalg.norm(points - points[first], axis=1)
    for _ in range(k - 1):
        nxt = int(np.argmax(d))
        if d[nxt] <= 0.0:
            break
        seeds.append(nxt)
        d = np.minimum(d, np.linalg.norm(points - points[nxt], axis=1))
    return np.asarray(points[seeds], float)


def _nearest(points: FloatArray, centres: FloatArray) -> IntArray:
    from scipy.spatial import cKDTree

    return np.asarray(cKDTree(centres).query(points)[1], dtype=np.int64)


def mesh_cover(
    vertices: FloatArray,
    triangles: IntArray,
    radius_m: float,
    max_spheres: int = 48,
    mesh: Any | None = None,
) -> tuple[FloatArray, FloatArray]:
    """Spheres whose union contains a triangle mesh's surface: ``(centres (K, 3), radii (K,))``.

    See the module docstring. ``radius_m`` is the target radius (the longest edge
    after splitting, and the patch size the sphere count is chosen for); the
    count is ``ceil(area / (pi (0.8 radius_m)^2))`` within ``[1, max_spheres]``.
    With ``mesh`` (the coal mesh of these triangles) each centre is sunk into
    the body (:func:`_sink`), else it stays at its patch's centre.
    """
    if len(triangles) == 0:
        return np.zeros((0, 3)), np.zeros(0)
    V, F = _subdivide(np.asarray(vertices, float), np.asarray(triangles, np.int64), radius_m)
    tri = V[F]
    cen = tri.mean(axis=1)
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    w = area + 1e-18
    k = int(min(max_spheres, max(1, math.ceil(area.sum() / (math.pi * (0.8 * radius_m) ** 2)))))
    step = max(1, len(cen) // _FIT_POINTS)
    fit, fw = cen[::step], w[::step]
    C = _farthest_points(fit, fw, k)
    for _ in range(LLOYD_ITERATIONS):
        lab = _nearest(fit, C)
        tot = np.bincount(lab, fw, minlength=len(C))
        for i in range(3):
            s = np.bincount(lab, fw * fit[:, i], minlength=len(C))
            C[:, i] = np.where(tot > 0, s / np.where(tot > 0, tot, 1.0), C[:, i])
    lab = _nearest(cen, C)
    used = np.flatnonzero(np.bincount(lab, minlength=len(C)) > 0)
    centres, radii = [], []
    whole = np.asarray(vertices, float)[np.asarray(triangles, np.int64)]
    faces = (whole[:, 0], whole[:, 1] - whole[:, 0], whole[:, 2] - whole[:, 0])
    for cluster in used.tolist():
        patch = tri[lab == cluster]
        if mesh is not None:
            c, r = _sink(patch, C[cluster], mesh, faces)
        else:
            c, r = C[cluster], float(np.linalg.norm(patch.reshape(-1, 3) - C[cluster], axis=1).max())
        centres.append(c)
        radii.append(r)
    return np.asarray(centres), np.asarray(radii)


def ray_hits(origin: FloatArray, direction: FloatArray, faces: tuple[FloatArray, ...]) -> FloatArray:
    """Distances along a ray to the triangles ``(v0, e1, e2)`` it crosses (Moller-Trumbore), ascending."""
    v0, e1, e2 = faces
    p = np.cross(direction, e2)
    det = np.einsum("ij,ij->i", e1, p)
    ok = np.abs(det) > 1e-18
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    s = origin - v0
    u = np.einsum("ij,ij->i", s, p) * inv
    ok &= (u >= 0) & (u <= 1)  # the rest only for the triangles that pass the first test
    s, e1, e2, inv = s[ok], e1[ok], e2[ok], inv[ok]
    qv = np.cross(s, e1)
    v = (qv @ direction) * inv
    t = np.einsum("ij,ij->i", e2, qv) * inv
    hit = (v >= 0) & (u[ok] + v <= 1) & (t > 0)
    return np.sort(t[hit])


def _surface_distance(mesh: Any, point: FloatArray) -> float:
    """Distance from a point to a coal mesh's triangles (unsigned) [m]."""
    import coal

    req, res = coal.DistanceRequest(), coal.DistanceResult()
    at = coal.Transform3s(np.eye(3), point)
    return float(coal.distance(mesh, coal.Transform3s(), coal.Sphere(1e-12), at, req, res))


def _sink(tri: FloatArray, centre: FloatArray, mesh: Any, faces: tuple[FloatArray, ...]) -> tuple[FloatArray, float]:
    """The sphere holding a patch of triangles, its centre sunk into the body along the patch's inward normal.

    A sphere ``(c, r)`` with ``c`` inside the body stands out of it by at most
    ``r - delta(c)``, ``delta`` the distance from ``c`` to the surface (coal): a
    point of the sphere outside the body is within ``r - delta`` of where the
    segment from ``c`` leaves it. Centred on the patch it stands out by about
    the patch's size; the depth along the patch's inward normal (up to the body's
    thickness there, a ray through the mesh) with the least bound is chosen. The
    radius is always the largest distance of the patch's vertices, so the patch
    stays inside.
    """
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]).sum(axis=0)
    pts = tri.reshape(-1, 3)
    r0 = float(np.linalg.norm(pts - centre, axis=1).max())
    size = float(np.linalg.norm(normal))
    if size <= 0.0 or r0 <= 0.0:
        return centre, r0
    n = normal / size
    hits = ray_hits(centre, -n, faces)
    if not len(hits):  # the centre is outside the body along -n: leave it
        return centre, r0
    best = (r0, centre, r0)
    for d in np.linspace(0.0, min(3.0 * r0, float(hits[0])), SINK_DEPTHS + 1)[1:-1]:
        c = centre - d * n
        r = float(np.linalg.norm(pts - c, axis=1).max())
        bound = r - _surface_distance(mesh, c)
        if bound < best[0]:
            best = (bound, c, r)
    return best[1], best[2]
