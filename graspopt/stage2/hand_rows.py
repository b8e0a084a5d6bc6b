"""Stage 2's rows about the hand itself: where a fingertip's own link may touch, and fingers apart.

* **Touch cones.** A sphere or point fingertip's own link enters the object near
  the contact (or stands off it: a tip sphere fitted to a curved mesh) unless the
  contact's direction from the tip, in the tip's frame, lies in its cone
  (:func:`graspopt.hands.collision.touch_cones`: axis ``a``, half angle
  ``theta``). The row is ``(R_tip a) . (-n) >= cos theta``, ``R_tip`` the tip
  frame's rotation (``kinematics.tip_rotations``), exact. Cones narrower than
  :data:`MIN_CONE_DEG` (a flat tip: one allowed direction) or spanning every
  direction give no row; nor do pads, whose normal rows already hold them flat
  on the object, nor capsules, whose own rows say which side touches (the
  re-check by coal answers for the rest of their link).
* **Tangent planes.** A declared point with a normal cone (a finger of fewer
  than 3 joints, :attr:`~graspopt.hands.gripper.Gripper.tip_cones_rad`) tilts
  its link against the object, and the spheres covering that link stand out of
  a flat pad by millimetres. Its own link within :data:`PLANE_REACH_M` of the
  point is held by a row instead: each vertex ``v`` of the convex hull of its
  link's parts that come within that reach (:func:`graspopt.hands.collision.near_hull`,
  whole triangles and primitives) keeps ``n . (R_tip v) >= -a`` above the
  contact's tangent plane, ``a`` :data:`PLANE_FAR_M` (the re-check lets no part
  of the hand enter by more than 0.2 mm outside a fingertip's touch zone, 0.5 mm
  in it), as one soft minimum per fingertip (never above the least; its scale at
  most 0.3 :data:`PLANE_FAR_M` over ``log K`` for ``K`` vertices). On a convex object
  the tangent plane bounds it, so the rows are exact on a flat face and
  conservative on a curved one (a point inside a flat face of its link, off its
  rim, holds the whole object above that face's plane instead: :func:`plane_rows`,
  exact, which lets the face press tilted on an edge of the object); the link's
  spheres whose centres lie within
  that reach are left out of the clearance rows (the re-check by coal answers
  for every part on any object, those the spheres left out beyond the reach
  among them).
* **Fingers apart.** Each link of a finger (a branch below the hand's root) is
  enclosed in at most :data:`COARSE_PER_LINK` spheres, each holding a slice
  (about 1.5 collision radii long) of its collision spheres and centred on the
  collision sphere nearest the slice's middle (so its centre costs nothing to
  compute); pairs of such spheres on different fingers keep
  ``|c_a - c_b| >= r_a + r_b``, one soft-min row per pair of links. Pairs that stay :data:`PAIR_MARGIN_M` apart over
  the hand's cached random postures, pairs that overlap at the mid-range
  posture (the hand's construction, e.g. a parallel jaw's guides), and pairs of
  links that only prismatic joints move (a parallel jaw's fingers: its joint limits
  keep them from crossing, and their enclosing spheres overlap long before the
  fingers touch a thin object) give no row; nor do two links moved by one
  revolute joint each (a claw's fingers) whose real geometry (coal) stays
  :data:`PAIR_MARGIN_M` apart over those joints' whole range (a branch and
  bound over the two joints, :func:`_claws_apart`). The re-check tests the fingers'
  real geometry against each other (coal) in every case.
"""

from __future__ import annotations

import functools
import itertools
import logging
import math
from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from ..hands.collision import link_gap_m, link_radius_m, touch_cones
from ..hands.gripper import FACE_GAP_M, FACE_REACH_M, FACE_TOL_M, Gripper
from ..objects.symbolic import soft_min
from .seeding import random_postures

FloatArray = NDArray[np.float64]

__all__ = [
    "COARSE_PER_LINK",
    "FINGER_SOFTMIN_M",
    "FLAT_TILT_DEG",
    "MIN_CONE_DEG",
    "PAIR_MARGIN_M",
    "PLANE_FAR_M",
    "PLANE_REACH_M",
    "finger_rows",
    "inner_face_tips",
    "planar_tips",
    "plane_rows",
    "plane_spheres",
    "tilt_limits_rad",
    "touch_rows",
]

log = logging.getLogger(__name__)

#: narrowest touch cone that gives a row [deg]
MIN_CONE_DEG = 10.0
#: enclosing spheres per link for the finger-finger rows, at most (slices about 1.5 collision radii long)
COARSE_PER_LINK = 6
#: the soft minimum's length scale in the finger-finger rows [m]
FINGER_SOFTMIN_M = 5e-4
#: pairs of enclosing spheres farther apart than this over the random postures give no row [m]
PAIR_MARGIN_M = 0.005
#: random postures the pairs are screened on
SCREEN_POSTURES = 600
#: a coned point's own link is held above its contact's tangent plane this far from the point [m]
PLANE_REACH_M = FACE_REACH_M
#: how far the link may cross the plane [m] (the re-check: 0.2 mm outside a touch zone)
PLANE_FAR_M = FACE_TOL_M
#: the soft minimum's length scale of a tip's tangent-plane row [m]
PLANE_SOFTMIN_M = 3e-5
#: the widest tilt :func:`tilt_limits_rad` looks for [deg]
TILT_SCAN_DEG = 30.0
#: a coned point whose normal can turn less than this in every direction lies inside a flat face [deg]
FLAT_TILT_DEG = 2.0


@dataclass(frozen=True)
class _Cone:
    """A touch cone's row: tip ``i``, its axis in the tip frame, ``cos theta``."""

    tip: int
    axis: FloatArray
    cos_half_angle: float


@functools.lru_cache(maxsize=16)
def _cones(gripper: Gripper) -> tuple[_Cone, ...]:
    """The touch-cone rows of a hand (see the module docstring)."""
    cones = touch_cones(gripper.model, gripper.geometry, gripper.tip_ids, [float(r) for r in gripper.tip_radii])
    out = []
    for i, cone in enumerate(cones):
        wide = -1.0 < cone.cos_half_angle <= math.cos(math.radians(MIN_CONE_DEG))
        if gripper.fingertips[i].kind in ("pad", "capsule", "ellipsoid") or not wide:  # their own rows
            continue
        out.append(_Cone(i, np.asarray(cone.axis, float), float(cone.cos_half_angle)))
    return tuple(out)


def touch_rows(gripper: Gripper, R_tips: ca.SX, normals: ca.SX) -> ca.SX:
    """``(R_tip a) . (-n) - cos theta`` per touch cone (>= 0); ``R_tips`` (3, 3 N) the tips' ``world_R_tip``."""
    rows = []
    for c in _cones(gripper):
        a = R_tips[:, 3 * c.tip : 3 * c.tip + 3] @ ca.DM(c.axis)
        rows.append(-ca.dot(a, normals[:, c.tip]) - c.cos_half_angle)
    return ca.vertcat(*rows)


@dataclass(frozen=True)
class _Hull:
    """A coned point's tangent-plane row: tip ``i`` and its link's hull vertices near it (tip frame)."""

    tip: int
    points: FloatArray


def planar_tips(gripper: Gripper) -> list[int]:
    """The fingertips whose own link the tangent-plane rows hold: declared points with a normal cone."""
    return [i for i in gripper.oriented_tips if gripper.tip_cones_rad[i] > 0]


@functools.lru_cache(maxsize=16)
def _hulls(gripper: Gripper) -> tuple[_Hull, ...]:
    """Per coned point, its link's hull vertices near it (:attr:`~graspopt.hands.gripper.Gripper.tip_hulls`)."""
    return tuple(_Hull(i, gripper.tip_hulls.get(i, np.zeros((0, 3)))) for i in planar_tips(gripper))


def plane_rows(
    gripper: Gripper,
    R_tips: ca.SX,
    normals: ca.SX,
    points: ca.SX | None = None,
    lowest: Callable[[ca.SX], ca.SX] | None = None,
) -> ca.SX:
    """Per coned point, the soft minimum of ``(n . (R_tip v) + a) / G`` over its link's hull vertices (>= 0).

    ``R_tips`` (3, 3 N) the tips' ``world_R_tip``, ``normals`` (3, N) the contacts' outward normals; the
    point itself is at its contact (the fingertip rows), so ``R_tip v`` is the vertex less the contact.

    With ``points`` (3, N) the contacts [m] and ``lowest`` (a world direction ``d`` -> ``min d . x`` over the
    object [m]), a point inside a flat face of its link, off its rim (:func:`inner_face_tips`: its link lies
    below that face's plane), reads ``(lowest(n_t) - n_t . p + g) / G`` instead, ``n_t`` the point's normal,
    ``g`` :data:`~graspopt.hands.gripper.FACE_GAP_M`: the whole object above the face's plane, to ``g``. That
    plane separates the two (the link below it to :data:`~graspopt.hands.gripper.FACE_TOL_M`; held to the
    tangent plane, such a face could only lie flat), the face resting on the object at the contact, and the face
    may press tilted on an edge or a corner of the object (a pad of a finger that cannot turn). A point on or
    near the face's rim (:attr:`~graspopt.hands.gripper.Gripper.face_tips` but not inner) reads the larger of
    that and the tangent-plane row: either plane separates the link from the object.
    """
    rows, inner = [], inner_face_tips(gripper)
    for h in _hulls(gripper):
        if not len(h.points):
            continue
        R = R_tips[:, 3 * h.tip : 3 * h.tip + 3]
        above = None
        if lowest is not None and points is not None and h.tip in gripper.face_tips:  # the object above the face
            n_t = R @ ca.DM(np.asarray(gripper.tip_normals_local[h.tip], float))
            above = lowest(n_t) - ca.dot(n_t, points[:, h.tip]) + FACE_GAP_M
            if h.tip in inner:
                rows.append(above / gripper.size_m)
                continue
        up = R.T @ normals[:, h.tip]  # the normal in the tip frame
        s = min(PLANE_SOFTMIN_M, 0.3 * PLANE_FAR_M / max(math.log(len(h.points)), 1.0))  # s log K: a fraction of it
        row = soft_min(ca.DM(h.points) @ up + PLANE_FAR_M, s)
        rows.append((row if above is None else ca.fmax(row, above)) / gripper.size_m)
    return ca.vertcat(*rows) if rows else ca.SX(0, 1)


@functools.lru_cache(maxsize=16)
def tilt_limits_rad(gripper: Gripper) -> dict[int, float]:
    """Per coned point, how far its contact normal can turn from the declared one, the most in any direction [rad].

    The largest tilt ``t`` (to :data:`TILT_SCAN_DEG`, in steps of 0.05 deg, over 72 tangent directions ``d``)
    with every tangent-plane row held: ``-(cos t n + sin t d) . v + a >= 0`` for the hull vertices ``v`` in the
    tip frame (``n`` the declared normal). A point inside a flat face of its link gets a fraction of a degree:
    that link touches the object flat, or not at all.
    """
    out = {}
    tilts = np.radians(np.arange(0.0, TILT_SCAN_DEG + 1e-9, 0.05))
    for h in _hulls(gripper):
        if not len(h.points):
            continue
        n = np.asarray(gripper.tip_normals_local[h.tip], float)
        u, v = (np.asarray(a, float) for a in gripper.fingertips[h.tip].pad_axes())
        best = 0.0
        for phi in np.radians(np.arange(0.0, 360.0, 5.0)):
            d = math.cos(phi) * u + math.sin(phi) * v
            rows = -(np.cos(tilts)[:, None] * (h.points @ n) + np.sin(tilts)[:, None] * (h.points @ d)) + PLANE_FAR_M
            held = np.all(rows >= 0.0, axis=1)
            k = int(np.argmin(held)) if not held.all() else len(tilts)
            best = max(best, float(tilts[k - 1]) if k > 0 else 0.0)
        out[h.tip] = best
    return out


@functools.lru_cache(maxsize=16)
def inner_face_tips(gripper: Gripper) -> frozenset[int]:
    """The coned points inside a flat face of their link, off its rim.

    Their normal can turn less than :data:`FLAT_TILT_DEG` (:func:`tilt_limits_rad`) before the face crosses
    the contact's tangent plane: tilted further, the face presses on an edge or a corner of the object.
    """
    limits = tilt_limits_rad(gripper)
    return frozenset(i for i in gripper.face_tips if limits.get(i, math.inf) < math.radians(FLAT_TILT_DEG))


@functools.lru_cache(maxsize=16)
def plane_spheres(gripper: Gripper) -> frozenset[int]:
    """Indices into ``gripper.samples`` of the spheres the tangent-plane rows replace (centres within reach)."""
    out = set()
    for h in _hulls(gripper):
        if not len(h.points):  # no rows hold it: its spheres stay
            continue
        fr = gripper.model.frames[gripper.tip_ids[h.tip]]
        for k, smp in enumerate(gripper.samples):
            if smp.joint == fr.parentJoint and np.linalg.norm(smp.point_m - fr.placement.translation) <= PLANE_REACH_M:
                out.add(k)
    return frozenset(out)


@dataclass(frozen=True)
class _Coarse:
    """An enclosing sphere: the sample it is centred on, its radius and its finger (branch)."""

    centre: int
    radius_m: float
    branch: int
    joint: int


def _coarse_spheres(gripper: Gripper) -> list[_Coarse]:
    """At most :data:`COARSE_PER_LINK` enclosing spheres per finger link, slices along its longest extent."""
    model, out = gripper.model, []
    joints = np.array([s.joint for s in gripper.samples])
    for j in np.unique(joints):
        support = list(model.supports[int(j)])
        branch = int(support[1]) if len(support) > 1 else 0
        if branch == 0:
            continue
        idx = np.flatnonzero(joints == j)
        P = np.array([gripper.samples[k].point_m for k in idx])
        r = np.array([gripper.samples[k].radius_m for k in idx])
        axis = np.linalg.svd(P - P.mean(axis=0))[2][0] if len(idx) > 1 else np.zeros(3)
        along = (P - P.mean(axis=0)) @ axis
        slices = min(COARSE_PER_LINK, max(1, math.ceil(float(np.ptp(along)) / (1.5 * float(r.max())))))
        for part in np.array_split(idx[np.argsort(along, kind="stable")], slices):
            if not len(part):
                continue
            sel = np.isin(idx, part)
            k = int(np.argmin(np.linalg.norm(P[sel] - P[sel].mean(axis=0), axis=1)))
            radius = float((np.linalg.norm(P[sel] - P[sel][k], axis=1) + r[sel]).max())
            out.append(_Coarse(int(idx[sel][k]), radius, branch, int(j)))
    return out


def _slides(gripper: Gripper, joint: int) -> bool:
    """Whether only prismatic joints move ``joint``'s link (a parallel jaw's finger: its limits keep fingers apart)."""
    chain = [gripper.model.names[int(j)] for j in gripper.model.supports[int(joint)] if int(j) > 0]
    return bool(chain) and all(name in gripper.prismatic_joints for name in chain)


@functools.lru_cache(maxsize=16)
def _pairs(gripper: Gripper) -> tuple[tuple[_Coarse, _Coarse], ...]:
    """The pairs of enclosing spheres on different fingers that may come close (see the module docstring)."""
    coarse = _coarse_spheres(gripper)
    if len(coarse) < 2:
        return ()
    qs = random_postures(gripper, 0, 2000)[0][:SCREEN_POSTURES]
    qs = np.vstack([0.5 * (gripper.lower + gripper.upper), qs])  # row 0: the mid-range posture
    m = len(qs)
    S = np.asarray(gripper.kinematics.sample_points.map(m)(np.tile(np.eye(4), (1, m)), qs.T))
    S = S.reshape(3, m, -1)  # (3, posture, sample)
    C = S[:, :, [c.centre for c in coarse]]  # (3, posture, coarse)
    out = []
    sliding = {c.joint: _slides(gripper, c.joint) for c in coarse}
    for a, b in itertools.combinations(range(len(coarse)), 2):
        ca_, cb = coarse[a], coarse[b]
        if ca_.branch == cb.branch or (sliding[ca_.joint] and sliding[cb.joint]):
            continue
        gap = np.linalg.norm(C[:, :, a] - C[:, :, b], axis=0) - ca_.radius_m - cb.radius_m
        if gap[0] >= 0 and gap.min() < PAIR_MARGIN_M:
            out.append((ca_, cb))
    apart = {link for link in {(a.joint, b.joint) for a, b in out} if _claws_apart(gripper, *link)}
    return tuple((a, b) for a, b in out if (a.joint, b.joint) not in apart)


def _claws_apart(gripper: Gripper, joint_a: int, joint_b: int) -> bool:
    """Whether two links that one revolute joint each moves stay :data:`PAIR_MARGIN_M` apart over those joints' range.

    A branch and bound on their real geometry (coal) over the two joints' box: a cell is cleared when the
    distance at its centre, less how far either link's geometry can move within the cell (its reach from its
    joint times the cell's half width), exceeds the margin; other cells are halved down to 1/256 of the range,
    where a distance within the margin says they come close. Links moved by more joints, or by a prismatic one,
    are not screened so (False).
    """
    chains = [[int(j) for j in gripper.model.supports[int(joint)] if int(j) > 0] for joint in (joint_a, joint_b)]
    if any(len(c) != 1 for c in chains) or chains[0] == chains[1]:
        return False
    names = [gripper.model.names[c[0]] for c in chains]
    if any(n not in gripper.joint_names or n in gripper.prismatic_joints for n in names):
        return False
    cols = [gripper.joint_names.index(n) for n in names]
    lo, hi = gripper.lower[cols], gripper.upper[cols]
    if not np.all(np.isfinite([lo, hi])):
        return False
    reach = np.array([link_radius_m(gripper.geometry, j) for j in (joint_a, joint_b)])
    mid, least = 0.5 * (gripper.lower + gripper.upper), (hi - lo) / 512.0
    cells = [(np.array([a, b]), (hi - lo) / 8.0) for a in lo[0] + (hi[0] - lo[0]) * (np.arange(4) + 0.5) / 4
             for b in lo[1] + (hi[1] - lo[1]) * (np.arange(4) + 0.5) / 4]  # fmt: skip
    while cells:
        qs = np.tile(mid, (len(cells), 1))
        qs[:, cols] = np.array([c for c, _ in cells])
        gaps = link_gap_m(gripper.model, gripper.geometry, joint_a, joint_b, qs)
        nxt = []
        for (c, half), d in zip(cells, gaps, strict=True):
            if d - float(reach @ half) > PAIR_MARGIN_M:
                continue
            if np.all(half <= least):
                return False
            nxt += [(c + half * np.array(s) / 2, half / 2) for s in itertools.product((-1, 1), repeat=2)]
        cells = nxt
    return True


def finger_rows(gripper: Gripper, S: ca.SX) -> ca.SX:
    """Per pair of links on different fingers, the soft minimum of their enclosing spheres' gaps over G (>= 0).

    The gap of two enclosing spheres is ``|c_a - c_b| - r_a - r_b``; the soft
    minimum (length scale :data:`FINGER_SOFTMIN_M`) never exceeds the least gap.
    """
    by_links: dict[tuple[int, int], list[ca.SX]] = {}
    for a, b in _pairs(gripper):
        gap = ca.sqrt(ca.sumsqr(S[:, a.centre] - S[:, b.centre]) + 1e-12) - a.radius_m - b.radius_m
        by_links.setdefault((a.joint, b.joint), []).append(gap)
    rows = []
    for gaps in by_links.values():
        d = ca.vertcat(*gaps)
        rows.append(soft_min(d, FINGER_SOFTMIN_M) if len(gaps) > 1 else ca.mmin(d))
    return ca.vertcat(*rows) / gripper.size_m
