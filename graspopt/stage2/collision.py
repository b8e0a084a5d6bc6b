"""The hand's collision model for the optimiser: sphere covers of its URDF collision geometry.

Every collision primitive is covered by spheres (centres fixed to a joint,
with a radius) whose union contains it: a sphere is itself; a cylinder or
capsule is spheres along its axis, spaced by about its radius ``r`` and of
radius ``hypot(r, spacing / 2)``; a box is a grid of spheres over its mid-plane
(spacing ``spacing_m``) of radius ``sqrt(h^2 + (s1/2)^2 + (s2/2)^2)``, ``h`` its
smallest half extent; a mesh is its bounding box (centred where the box is).
The distal link of each finger may touch the object near its fingertip, so its
spheres within ``tip_exclusion_m`` of the fingertip frame are left out. The
re-check of every posture uses coal's exact distances instead
(:mod:`graspopt.checks.posture`).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import Any

import coal
import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

__all__ = ["CollisionSample", "collision_samples", "sphere_cover"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class CollisionSample:
    """One swept sphere of the optimiser's collision model.

    Attributes:
        joint: Pinocchio joint index the sphere moves with.
        point_m: centre in that joint's frame [m].
        radius_m: radius [m].
        geometry: name of the collision geometry it covers.
    """

    joint: int
    point_m: FloatArray
    radius_m: float
    geometry: str


def _box_cover(half: FloatArray, centre: FloatArray, spacing: float) -> tuple[list[FloatArray], float]:
    k = int(np.argmin(half))
    axes = [i for i in range(3) if i != k]
    counts = [max(2, math.ceil(2 * half[i] / spacing) + 1) for i in axes]
    grids = [np.linspace(-half[i], half[i], c) for i, c in zip(axes, counts, strict=True)]
    # spheres this big contain the box between the grid points
    r = math.sqrt(half[k] ** 2 + sum((half[i] / (c - 1)) ** 2 for i, c in zip(axes, counts, strict=True)))
    pts = []
    for a in grids[0]:
        for b in grids[1]:
            p = centre.copy()
            p[axes[0]], p[axes[1]] = a, b
            pts.append(p)
    return pts, r


def sphere_cover(geometry: Any, spacing_m: float) -> tuple[list[FloatArray], float]:
    """Sphere centres (in the geometry's frame) and one radius whose union contains a coal shape."""
    if isinstance(geometry, coal.Sphere):
        return [np.zeros(3)], float(geometry.radius)
    if isinstance(geometry, (coal.Cylinder, coal.Capsule)):
        r, hl = float(geometry.radius), float(geometry.halfLength)
        n = max(2, math.ceil(2 * hl / max(r, 1e-6)) + 1)
        pts = [np.array([0.0, 0.0, z]) for z in np.linspace(-hl, hl, n)]
        return pts, math.hypot(r, hl / (n - 1))  # spheres this big contain the cylinder between them
    if isinstance(geometry, coal.Box):
        return _box_cover(np.asarray(geometry.halfSide, float), np.zeros(3), spacing_m)
    geometry.computeLocalAABB()
    lo, hi = np.asarray(geometry.aabb_local.min_), np.asarray(geometry.aabb_local.max_)
    log.info("collision geometry %s: covered as its bounding box", type(geometry).__name__)
    return _box_cover((hi - lo) / 2, (hi + lo) / 2, spacing_m)


def collision_samples(
    geometry_model: Any, tip_frames: list[tuple[int, FloatArray]], spacing_m: float, tip_exclusion_m: float | None
) -> tuple[list[CollisionSample], float]:
    """The sphere cover of every collision geometry, less the fingertips' touching zones.

    Args:
        geometry_model: Pinocchio's collision ``GeometryModel``.
        tip_frames: per fingertip, its parent joint and its placement in that joint's frame.
        spacing_m: largest spacing of the spheres on boxes [m].
        tip_exclusion_m: radius about a fingertip inside which its own link may
            touch [m]; default twice the distal links' largest radius (at least 4 mm).

    Returns:
        ``(samples, tip_exclusion_m)``.
    """
    tip_joints = {j for j, _ in tip_frames}
    raw: list[CollisionSample] = []
    distal_radius = 0.0
    for obj in geometry_model.geometryObjects:
        g = obj.geometry
        if obj.parentJoint in tip_joints and isinstance(g, (coal.Cylinder, coal.Capsule)):
            distal_radius = max(distal_radius, float(g.radius))
        pts, r = sphere_cover(g, spacing_m)
        raw += [CollisionSample(int(obj.parentJoint), obj.placement.act(p), r, obj.name) for p in pts]
    excl = tip_exclusion_m if tip_exclusion_m is not None else max(2.0 * distal_radius, 0.004)
    keep = [
        s
        for s in raw
        if not any(j == s.joint and np.linalg.norm(s.point_m - p) < excl * (1 - 1e-6) for j, p in tip_frames)
    ]
    return keep, excl
