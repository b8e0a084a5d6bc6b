"""Contact sets that start from the hand: antipodal pairs for two fingertips, hand placements for more.

Stage 1 chooses the contacts that need the least force without knowing the hand;
on a mesh most of those lie where no posture reaches. The field's synthesisers
start from the hand instead (Dex-Net, GPD and Contact-GraspNet sample antipodal
pairs for parallel jaws; DexGraspNet, BODex and FRoGGeR place the palm around the
object and close the fingers). This module makes those starts, each a contact set
on the object's surface with postures that put the fingertips near it:

* **two fingertips** (parallel jaws, the paper's hand): :func:`antipodal_candidates`
  pairs surface samples whose line lies within both friction cones (the angle
  between the line and each inward normal at most ``atan(mu)``), as far apart as
  the fingertips' contacts can be (:func:`tip_gap_range_m`), and ranks them by
  that angle and the line's distance from the centre of mass (the weight's moment);
  the hand's pose follows from the pair up to its turn about the line, which
  :func:`graspopt.stage2.seeding.aligned_seeds` samples.
* **more fingertips** (dexterous hands): :func:`closing_candidates` places the palm
  facing a sampled surface point (the direction from the palm to the fingertips
  turned onto its inward normal, several turns about it) and closes every finger
  along a closing motion until its fingertip touches the surface: the contacts are
  where the fingers first touch, the posture where they stop.

Every candidate is only a start: :mod:`graspopt.grasps.search` solves its forces,
checks them and poses the hand, and only what verifies is an answer.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Iterator
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from ..conic import tangent_basis
from ..hands.gripper import Gripper
from ..objects.shapes import Shape
from ..rotations import rotation_about, rotation_between, zyx_from_matrix
from ..stage2.reach import crowded
from ..stage2.seeding import base_frame_tips, random_postures
from ..stage2.span import fingertip_spans

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

__all__ = [
    "SURFACE_SAMPLES",
    "Candidate",
    "EdgePoint",
    "antipodal_candidates",
    "closing_candidates",
    "closing_path",
    "edge_candidates",
    "edge_points",
    "pad_candidates",
    "tip_gap_range_m",
]

#: surface points sampled (by area) for the antipodal pairs and the approach directions
SURFACE_SAMPLES = 700
#: approach directions (surface points' inward normals) and turns about each
APPROACHES, TURNS = 40, 6
#: weight of a pair's line's distance from the COM in its rank (the weight's moment; a pair at the centre of a
#: large object is out of the fingers' depth, which stage 2's surrogate ranks next)
COM_WEIGHT = 0.25
#: steps of the closing motion of :func:`closing_candidates`
CLOSING_STEPS = 16
#: where a closing motion holds the joints centred on zero (abduction, a thumb's opposition), as a share of
#: half their range from the middle: each finger closes at the first of these at which its fingertip touches
#: (a thumb whose rotation is centred on zero sweeps past a small object unless it is turned to oppose)
CENTRED_SHARES = (0.0, 0.5, -0.5)
#: a flat pad's pair: the second contact lies beside the line through the first by at most this share of
#: the smaller pad's side (both on their pads, which face each other)
PAD_OVERLAP = 0.8
#: a pad's footprint is tested this far off the contact's tangent plane [m]
PAD_LIFT_M = 5e-4
#: a pair's gap stays this far inside the fingertips' range (a jaw neither fully open nor closed)
GAP_MARGIN = 0.05
#: :func:`edge_points`: tangent directions searched, steps over twice L, how far off the object a point of
#: the tangent plane is beyond an edge [m], to what accuracy [m], the least slope at which the surface
#: falls away (probed this far beyond [m]), and how far apart the edge points are [m]
EDGE_DIRECTIONS, EDGE_STEPS, EDGE_OFF_M, EDGE_TOL_M = 16, 100, 2e-5, 2e-6
EDGE_SLOPE, EDGE_PROBE_M, EDGE_APART_M = 0.25, 2e-3, 2e-3
#: an edge point's patch is the one this far before it [m]; its other face the one nearest a point this far below
#: it [m]; the probe of the slope at most this share of L
EDGE_BACK_M, EDGE_SIDE_M, EDGE_PROBE_L = 1e-5, 5e-4, 0.05
#: two edges are parallel when their directions' cosine is at least this
EDGE_PARALLEL = 0.999


@dataclass(frozen=True)
class Candidate:
    """A contact set from the hand (fingertip ``i`` on contact ``i``) with postures near it.

    Attributes:
        points_m: (N, 3) the contacts, on the object's surface [m].
        normals: (N, 3) their outward normals.
        patches: (N,) their patches.
        seeds: (M, 6 + nq) postures ``[t / G, yaw, pitch, roll, q]`` near it (empty: stage 2 fits them).
        cost: its rank (lower first): the antipodal angle over the friction angle plus the line's
            distance from the COM over L, or the contacts' centroid's distance from the COM over L.
        kind: ``antipodal`` or ``closing``.
    """

    points_m: FloatArray
    normals: FloatArray
    patches: IntArray
    seeds: FloatArray
    cost: float
    kind: str


@functools.lru_cache(maxsize=16)
def tip_gap_range_m(gripper: Gripper) -> tuple[float, float]:
    """The least and largest distance between two fingertips' contacts over the joint limits [m].

    The largest is :func:`~graspopt.stage2.span.fingertip_spans`'; the least the smallest
    over the hand's random postures (:func:`~graspopt.stage2.seeding.random_postures`) of the
    fingertips' distance less their radii (a jaw's closed gap). Two-fingertip hands only.
    """
    _, _, dist = random_postures(gripper, 0, 2000)
    r = _round_radii(gripper)
    lo = float(np.maximum(dist[:, 0] - r[0] - r[1], 0.0).min())
    return lo, float(fingertip_spans(gripper)[0, 1])


def _round_radii(gripper: Gripper) -> FloatArray:
    """Per fingertip, how far its surface stands out of its reference point at least [m].

    A sphere's or capsule's radius, an ellipsoid's smallest semi-axis, 0 for the other kinds.
    """
    return np.maximum(gripper.tip_radii, gripper.tip_semi_axes.min(axis=1))


def _usable_gap_m(gripper: Gripper, min_distance_m: float) -> tuple[float, float]:
    """The fingertips' gap (:func:`tip_gap_range_m`) less :data:`GAP_MARGIN` at both ends, >= ``min_distance_m``."""
    lo, hi = tip_gap_range_m(gripper)
    return max(lo + GAP_MARGIN * (hi - lo), min_distance_m), hi - GAP_MARGIN * (hi - lo)


def _surface_samples(shape: Shape, seed: int, n: int) -> tuple[FloatArray, FloatArray, IntArray]:
    """``n`` surface points (by the shape's sampler), their outward normals and patches."""
    u = np.random.default_rng(seed).uniform(size=(n, shape.coord_dim))
    pts, patches = shape.sample(u)
    return pts, shape.normals(pts, patches), patches


def antipodal_candidates(
    shape: Shape, gripper: Gripper, mu: float, seed: int, min_distance_m: float, k: int
) -> list[Candidate]:
    """Up to ``k`` distinct antipodal pairs within the fingertips' gap (see the module docstring).

    Args:
        shape: the object.
        gripper: a hand with two fingertips.
        mu: the friction coefficient the cones use (the contact model's effective one).
        seed: the sampler's seed.
        min_distance_m: the least distance between the two contacts [m].
        k: pairs returned at most, best first, their endpoints a quarter of L apart from every other's.
    """
    pts, nrm, patches = _surface_samples(shape, seed, SURFACE_SAMPLES)
    lo, hi = _usable_gap_m(gripper, min_distance_m)
    d = pts[None, :, :] - pts[:, None, :]  # d[i, j] = p_j - p_i
    dist = np.linalg.norm(d, axis=2)
    u = d / np.maximum(dist, 1e-12)[:, :, None]
    cos_i = -np.einsum("ijk,ik->ij", u, nrm)  # the line from i to j against i's inward normal
    cos_j = np.einsum("ijk,jk->ij", u, nrm)  # and from j to i against j's
    cos_min = math.cos(math.atan(mu))
    angle = np.arccos(np.clip(np.minimum(cos_i, cos_j), -1.0, 1.0))
    ok = (dist >= lo) & (dist <= hi) & (cos_i >= cos_min) & (cos_j >= cos_min) & np.triu(np.ones_like(dist, bool), 1)
    ii, jj = np.nonzero(ok)
    if not len(ii):
        return []
    L, com = shape.characteristic_length, shape.com_m
    off = np.cross(com - pts[ii], u[ii, jj])  # the COM's distance from the line
    cost = angle[ii, jj] / math.atan(mu) + COM_WEIGHT * np.linalg.norm(off, axis=1) / L
    out: list[Candidate] = []
    for m in np.argsort(cost, kind="stable"):
        P = pts[[ii[m], jj[m]]]
        if all(_apart(P, c.points_m, 0.25 * L) for c in out):
            sl = [ii[m], jj[m]]
            out.append(Candidate(P, nrm[sl], patches[sl], np.zeros((0, 6 + gripper.nq)), float(cost[m]), "antipodal"))
            if len(out) == k:
                break
    return out


class EdgePoint(NamedTuple):
    """Where a flat region of the surface ends in a convex edge (:func:`edge_points`).

    Attributes:
        distance_m: how far from the contact it lies [m].
        point_m: the point, on the surface [m].
        patch: its patch.
        towards: the direction from the contact it was met along.
        along: the edge's direction there (unit; the cross product of the two faces' normals).
    """

    distance_m: float
    point_m: FloatArray
    patch: int
    towards: FloatArray
    along: FloatArray


def edge_points(
    shape: Shape, point_m: FloatArray, normal: FloatArray, patch: int, directions: FloatArray | None = None
) -> list[EdgePoint]:
    """Where the flat region of the surface around a contact ends in a convex edge, nearest first.

    Along each direction of the contact's tangent plane (``directions`` (M, 3), turned into that plane;
    None: :data:`EDGE_DIRECTIONS` of them), the first point the object leaves by :data:`EDGE_OFF_M` (the
    plane stays on its surface until then: no hollow, to :data:`EDGE_OFF_M`), found to :data:`EDGE_TOL_M`,
    where the surface falls away at least as steeply as :data:`EDGE_SLOPE` (a crease, not a curve); each
    projected on the contact's own patch where it lies on it (a box's face up to its edge), otherwise on the
    one it lies on just before the edge (a mesh's triangle there). The edge's direction is the cross product
    of the contact's normal and the normal of the surface just beyond and below the edge.
    """
    n = np.asarray(normal, float)
    if directions is None:
        t1, t2 = tangent_basis(n)
        a = np.linspace(0.0, 2 * math.pi, EDGE_DIRECTIONS, endpoint=False)
        directions = np.cos(a)[:, None] * t1 + np.sin(a)[:, None] * t2
    dirs = directions - (directions @ n)[:, None] * n
    keep = np.linalg.norm(dirs, axis=1) > 1e-6
    dirs = dirs[keep] / np.linalg.norm(dirs[keep], axis=1)[:, None]
    steps = np.linspace(0.0, 2.0 * shape.characteristic_length, EDGE_STEPS + 1)[1:]
    d = shape.signed_distance((point_m + steps[None, :, None] * dirs[:, None, :]).reshape(-1, 3))
    found = []
    for u, row in zip(dirs, d.reshape(len(dirs), len(steps)), strict=True):
        off = np.flatnonzero(row > EDGE_OFF_M)
        if not len(off) or off[0] == 0 or (row[: off[0]] < -EDGE_OFF_M).any():
            continue
        hit = _edge_along(shape, point_m, n, patch, u, float(steps[off[0] - 1]), float(steps[off[0]]))
        if hit is not None:
            found.append(hit)
    return sorted(found, key=lambda f: f.distance_m)


def _edge_along(
    shape: Shape, point_m: FloatArray, n: FloatArray, patch: int, u: FloatArray, lo: float, hi: float
) -> EdgePoint | None:
    """The edge between ``lo`` and ``hi`` along ``u`` (bisection), or None where the surface only curves away."""
    while hi - lo > EDGE_TOL_M:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if float(shape.signed_distance((point_m + mid * u)[None])[0]) > EDGE_OFF_M else (mid, hi)
    probe = min(EDGE_PROBE_M, EDGE_PROBE_L * shape.characteristic_length)
    if float(shape.signed_distance((point_m + (lo + probe) * u)[None])[0]) < EDGE_SLOPE * probe:
        return None
    p = point_m + lo * u
    inside = int(shape.patch_of((p - EDGE_BACK_M * u)[None])[0])  # the patch just before the edge
    on = [(float(np.linalg.norm(q - p)), j, k, q) for j, k in enumerate((patch, inside))
          for q in shape.project(p[None], np.array([k]))]  # fmt: skip
    _, _, k, q = min(on, key=lambda o: o[:2])  # the patch it lies on, the contact's own first
    side = np.atleast_2d(p - EDGE_SIDE_M * n)  # beyond the edge (by about EDGE_OFF_M), below the plane: the other face
    side_patch = shape.patch_of(side)
    n_side = shape.normals(shape.project(side, side_patch), side_patch)[0]
    along = np.cross(n, n_side)
    if np.linalg.norm(along) < 1e-6:
        return None
    return EdgePoint(lo, q, k, u, along / np.linalg.norm(along))


def _slid(
    shape: Shape, point_m: FloatArray, normal: FloatArray, patch: int, towards_m: FloatArray, along: FloatArray
) -> FloatArray | None:
    """``point_m`` moved in its tangent plane level with ``towards_m`` along ``along``, on its patch; or None.

    Along ``along`` turned into the plane of ``normal`` until ``(p - t) . along = 0``; None where the patch
    ends before (the point would leave it) or ``along`` is normal to the plane: the two contacts of a claw
    whose joints turn about the edge lie level along it.
    """
    a = along - float(along @ normal) * normal
    if float(a @ along) < EDGE_PARALLEL:
        return None
    moved = point_m - float((point_m - towards_m) @ along) / float(a @ along) * a
    on = shape.project(moved[None], np.array([patch]))[0]
    return on if float(np.linalg.norm(on - moved)) <= EDGE_TOL_M else None


def edge_candidates(shape: Shape, gripper: Gripper, pairs: list[Candidate], per_pair: int) -> list[Candidate]:
    """For fingertips inside flat faces, pairs with a contact moved onto the nearest edges of the object.

    A flat face of a finger that cannot turn (:attr:`~graspopt.hands.gripper.Gripper.face_tips`) touches
    tilted only on an edge or a corner of the object, turning about the edge. Per antipodal pair, for the
    nearest edges of its first contact (:func:`edge_points`, :data:`EDGE_APART_M` apart): both contacts
    moved the same way onto parallel edges, then the first alone, then the second alone onto its nearest;
    the other contact slid level with the moved one along the edge (:func:`_slid`). Up to ``per_pair``
    variants within the fingertips' gap.
    """
    lo, hi = tip_gap_range_m(gripper)
    L = shape.characteristic_length
    out: list[Candidate] = []
    for c in pairs:
        made = 0
        for P, K in _edge_variants(shape, c):
            if made == per_pair:
                break
            if not lo <= float(np.linalg.norm(P[1] - P[0])) <= hi:
                continue
            moved = float(np.linalg.norm(P - c.points_m, axis=1).sum()) / L
            out.append(Candidate(P, shape.normals(P, K), K, c.seeds, c.cost + moved, "edge"))
            made += 1
    return out


def _edge_variants(shape: Shape, c: Candidate) -> Iterator[tuple[FloatArray, IntArray]]:
    """A pair's contacts on the object's edges (see :func:`edge_candidates`), as ``(points, patches)``."""
    (p0, p1), (n0, n1), (k0, k1) = c.points_m, c.normals, (int(k) for k in c.patches)
    firsts: list[EdgePoint] = []
    for hit in edge_points(shape, p0, n0, k0):
        if all(np.linalg.norm(hit.point_m - f.point_m) > EDGE_APART_M for f in firsts):
            firsts.append(hit)
    for e in firsts[:2]:
        both = edge_points(shape, p1, n1, k1, e.towards[None])
        if both and abs(float(both[0].along @ e.along)) >= EDGE_PARALLEL:
            q1 = _slid(shape, both[0].point_m, n1, both[0].patch, e.point_m, both[0].along)
            if q1 is not None:
                yield np.stack([e.point_m, q1]), np.array([e.patch, both[0].patch], np.int64)
        q1 = _slid(shape, p1, n1, k1, e.point_m, e.along)
        if q1 is not None:
            yield np.stack([e.point_m, q1]), np.array([e.patch, k1], np.int64)
    for e in edge_points(shape, p1, n1, k1)[:1]:
        q0 = _slid(shape, p0, n0, k0, e.point_m, e.along)
        if q0 is not None:
            yield np.stack([q0, e.point_m]), np.array([k0, e.patch], np.int64)


def pad_candidates(shape: Shape, gripper: Gripper, seed: int, min_distance_m: float, k: int) -> list[Candidate]:
    """Up to ``k`` distinct pairs for two flat pads: surface points with exactly opposite normals, face to face.

    A flat pad touches where the surface normal is its own, so both contacts of a
    parallel jaw need opposite normals. For each sampled point ``p1`` (normal ``n1``),
    the mesh's points whose smoothed normal is exactly ``-n1``
    (:meth:`~graspopt.objects.mesh.MeshShape.points_with_normal`), and the other samples
    with a normal opposite to 1e-9 (flat parallel faces), are its partners when they lie
    across the object along ``n1`` within the jaw's gap (:func:`tip_gap_range_m`) and
    beside the line through ``p1`` by less than :data:`PAD_OVERLAP` of the smaller pad's
    side (both contacts on their pads), and where a disc of half that about each contact in
    its tangent plane stays outside the object (:func:`_pad_fits`: not in a pocket). Pairs
    rank by that sideways offset over the pad and the line's distance from the COM over L.
    Spheres, ellipsoids and a cylinder's side give their points with a normal in closed form (their
    ``points_with_normal``); boxes and caps are flat parallel faces.
    """
    pts, nrm, patches = _surface_samples(shape, seed, SURFACE_SAMPLES)
    lo, hi = _usable_gap_m(gripper, min_distance_m)
    side = PAD_OVERLAP * float(np.min(gripper.tip_sizes))
    L, com = shape.characteristic_length, shape.com_m
    found: list[tuple[float, int, FloatArray, int]] = []  # (cost, sample, partner point, partner patch)
    for i in range(len(pts)):
        cand_p, cand_k = _opposite_points(shape, pts, nrm, patches, i)
        d = cand_p - pts[i]
        gap = -d @ nrm[i]
        lateral = np.linalg.norm(d + gap[:, None] * nrm[i], axis=1)
        ok = (gap >= lo) & (gap <= hi) & (lateral <= side)
        for m in np.flatnonzero(ok):
            mid = 0.5 * (pts[i] + cand_p[m])
            off = float(np.linalg.norm(np.cross(com - mid, nrm[i])))
            found.append((float(lateral[m]) / max(side, 1e-12) + COM_WEIGHT * off / L, i, cand_p[m], int(cand_k[m])))
    found.sort(key=lambda f: f[0])
    out: list[Candidate] = []
    for cost, i, p2, k2 in found:
        P = np.stack([pts[i], p2])
        if all(_apart(P, c.points_m, 0.25 * L) for c in out):
            patch = np.array([patches[i], k2], np.int64)
            N = shape.normals(P, patch)
            if not _pad_fits(shape, P, N, 0.5 * side):
                continue
            out.append(Candidate(P, N, patch, np.zeros((0, 6 + gripper.nq)), cost, "antipodal"))
            if len(out) == k:
                break
    return out


def _pad_fits(shape: Shape, points_m: FloatArray, normals: FloatArray, radius_m: float) -> bool:
    """Whether a flat pad's disc of ``radius_m`` about each contact, in its tangent plane, lies outside the object.

    Eight points of the circle, lifted :data:`PAD_LIFT_M` off the plane: in a concave pocket or on a ledge
    the object rises around the contact and the pad would enter it.
    """
    ring = []
    for p, n in zip(points_m, normals, strict=True):
        u = np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
        u /= np.linalg.norm(u)
        v = np.cross(n, u)
        a = np.linspace(0.0, 2 * math.pi, 8, endpoint=False)
        ring.append(p + radius_m * (np.cos(a)[:, None] * u + np.sin(a)[:, None] * v) + PAD_LIFT_M * n)
    return bool(np.all(shape.signed_distance(np.concatenate(ring)) > 0.0))


def _opposite_points(
    shape: Shape, pts: FloatArray, nrm: FloatArray, patches: IntArray, i: int
) -> tuple[FloatArray, IntArray]:
    """Surface points whose normal is exactly opposite sample ``i``'s: the mesh's own and the other samples'."""
    exact = np.abs(nrm @ nrm[i] + 1.0) <= 1e-9
    P, K = pts[exact], patches[exact]
    with_normal = getattr(shape, "points_with_normal", None)
    if with_normal is not None:
        P2, K2 = with_normal(-nrm[i])
        P, K = np.concatenate([P, P2]), np.concatenate([K, K2])
    return P, K


def _apart(a: FloatArray, b: FloatArray, tol_m: float) -> bool:
    """Whether two contact sets differ by more than ``tol_m`` at some contact, in either order of a pair."""
    same = float(np.linalg.norm(a - b, axis=1).max()) <= tol_m
    if len(a) == 2:
        same = same or float(np.linalg.norm(a - b[::-1], axis=1).max()) <= tol_m
    return not same


def _approach_rotations(normals: FloatArray, palm_dirs: FloatArray, turns: int) -> FloatArray:
    """(A, M, T, 3, 3) rotations taking each posture's palm direction to each inward normal, turned about it."""
    out = []
    for n_out in normals:
        a = -n_out
        R0 = rotation_between(palm_dirs, a)  # (M, 3, 3)
        Ts = [rotation_about(a, math.cos(t), math.sin(t)) for t in np.linspace(0, 2 * math.pi, turns, endpoint=False)]
        out.append(np.stack([np.einsum("ij,mjk->mik", T, R0) for T in Ts], axis=1))
    return np.asarray(out)


def closing_path(gripper: Gripper, steps: int = CLOSING_STEPS, centred_share: float = 0.0) -> FloatArray:
    """(steps, nq) a closing motion: each joint from near its lower limit to near its upper limit.

    A joint whose range is centred on zero (an abduction or a wrist-like joint, ``|lower + upper|``
    under a fifth of its span) stays at its middle plus ``centred_share`` of its half range; the
    others sweep 5 % to 95 % of their range.
    """
    lo, hi = np.asarray(gripper.lower, float), np.asarray(gripper.upper, float)
    span, mid = hi - lo, 0.5 * (lo + hi)
    centred = np.abs(lo + hi) < 0.2 * span
    held = mid + 0.5 * centred_share * span
    q_open = np.where(centred, held, lo + 0.05 * span)
    q_closed = np.where(centred, held, lo + 0.95 * span)
    return q_open + np.linspace(0.0, 1.0, steps)[:, None] * (q_closed - q_open)


@dataclass(frozen=True)
class _Closing:
    """The fingertips along each closing motion (:data:`CENTRED_SHARES`) at every palm placement.

    Attributes:
        W: per motion, (P, S, N, 3) the fingertips' reference points [m].
        sd: per motion, (P, S, N) their distance from the object less the tip's radius [m].
        first: per motion, (P, N) the first step at which each touches.
        motion: (P, N) the motion each finger closes along (-1: it touches along none).
    """

    W: list[FloatArray]
    sd: list[FloatArray]
    first: list[IntArray]
    motion: IntArray


def _closings(shape: Shape, gripper: Gripper, Qs: list[FloatArray], Rs: FloatArray, t: FloatArray) -> _Closing:
    """Each finger closing along the first motion at which it touches (fingers sharing joints: all together)."""
    Ws, sds, firsts, goods = [], [], [], []
    for Qv in Qs:
        Wv = np.einsum("pij,snj->psni", Rs, base_frame_tips(gripper, Qv)) + t[:, None, None, :]  # (P, S, N, 3)
        sdv = shape.signed_distance(Wv.reshape(-1, 3)).reshape(Wv.shape[:3]) - _round_radii(gripper)
        touch = sdv <= 0.0
        first = np.argmax(touch, axis=1)  # (P, N) the first touching step
        Ws.append(Wv)
        sds.append(sdv)
        firsts.append(first)
        goods.append(touch.any(axis=1) & (first > 0))
    good = np.stack(goods)  # (V, P, N): the finger touches along motion v, outside the object at its start
    n = good.shape[2]
    shared = sum(len(j) for j in gripper.finger_joints) > len(set().union(*map(set, gripper.finger_joints)))
    if shared:  # fingers sharing joints close along one motion together: the first at which all touch
        whole = good.all(axis=2)  # (V, P)
        motion = np.where(whole.any(axis=0), np.argmax(whole, axis=0), -1)[:, None].repeat(n, axis=1)
    else:  # each finger along the first motion at which it touches
        motion = np.where(good.any(axis=0), np.argmax(good, axis=0), -1)  # (P, N)
    return _Closing(Ws, sds, firsts, motion)


def _touch(cl: _Closing, gripper: Gripper, Qs: list[FloatArray], c: int) -> tuple[FloatArray, FloatArray]:
    """At placement ``c``: (N, 3) each fingertip where it touches (between the steps, linearly) and the posture."""
    fingers = range(cl.motion.shape[1])
    v = cl.motion[c]
    s_i = np.array([cl.first[v[i]][c, i] for i in fingers])
    sd0 = np.array([cl.sd[v[i]][c, s_i[i] - 1, i] for i in fingers])
    sd1 = np.array([cl.sd[v[i]][c, s_i[i], i] for i in fingers])
    frac = sd0 / np.maximum(sd0 - sd1, 1e-12)
    W0 = np.array([cl.W[v[i]][c, s_i[i] - 1, i] for i in fingers])
    W1 = np.array([cl.W[v[i]][c, s_i[i], i] for i in fingers])
    q = Qs[0][0].copy()
    for i, joints in enumerate(gripper.finger_joints):
        Qv = Qs[v[i]]
        q[joints] = (Qv[s_i[i] - 1] + frac[i] * (Qv[s_i[i]] - Qv[s_i[i] - 1]))[joints]
    return W0 + frac[:, None] * (W1 - W0), q


def closing_candidates(shape: Shape, gripper: Gripper, seed: int, min_distance_m: float, k: int) -> list[Candidate]:
    """Up to ``k`` distinct contact sets where the fingers, closing, first touch the object.

    The palm faces a sampled surface point (the direction from the palm to the fingertips
    halfway along :func:`closing_path` turned onto its inward normal, :data:`TURNS` turns
    about it), the fingertips' centroid halfway along the path at the object's centre (and
    a third of its radius nearer or farther). Every finger then closes along the path until
    its fingertip touches (the first step where its distance from the surface falls below
    its radius, refined linearly between the steps); a finger that never touches, or starts
    inside, closes again with its centred joints moved to the next of :data:`CENTRED_SHARES`
    (fingers that share joints: the whole hand, to the first at which all touch); a placement
    where a finger touches along none of them, or the palm's origin lies inside, is dropped.
    The contact is the touching tip's nearest surface point; the posture (each finger's joints at its own touch) is the
    candidate's seed. Placements rank by the contacts' centroid's distance from the COM over L
    (a grasp around the centre of mass), those on the plain motion alone first (so the other motions
    are tried only when the plain one gives fewer than ``k``).
    """
    out = _closing_candidates(shape, gripper, seed, min_distance_m, k, CENTRED_SHARES[:1])
    return out if len(out) == k else _closing_candidates(shape, gripper, seed, min_distance_m, k, CENTRED_SHARES)


def _closing_candidates(
    shape: Shape, gripper: Gripper, seed: int, min_distance_m: float, k: int, shares: tuple[float, ...]
) -> list[Candidate]:
    """:func:`closing_candidates` along the closing motions of ``shares`` (the first the plain one)."""
    Qs = [closing_path(gripper, centred_share=c) for c in shares]  # (V) the motions, the first the plain one
    Q = Qs[0]
    B = base_frame_tips(gripper, Q)  # (S, N, 3)
    centre, L, com = 0.5 * np.add(*shape.bounds_m()), shape.characteristic_length, shape.com_m
    spts, snrm, _ = _surface_samples(shape, seed + 1, SURFACE_SAMPLES)
    radius = float(np.median(np.linalg.norm(spts - centre, axis=1)))
    half = B[len(B) // 2].mean(axis=0)
    palm = half / max(float(np.linalg.norm(half)), 1e-12)
    step = max(1, len(spts) // APPROACHES)
    Rs = _approach_rotations(snrm[::step][:APPROACHES], palm[None, :], TURNS)[:, 0].reshape(-1, 3, 3)  # (A T, 3, 3)
    shifts = [d * radius * snrm[::step][:APPROACHES] for d in (-1 / 3, 0.0, 1 / 3)]  # along each outward normal
    Rs = np.concatenate([Rs] * len(shifts))
    t = np.concatenate([np.repeat(centre + sh, TURNS, axis=0) for sh in shifts]) - Rs @ half
    cl = _closings(shape, gripper, Qs, Rs, t)
    ok = (cl.motion >= 0).all(axis=1) & (shape.signed_distance(t) > 0.0)
    out: list[Candidate] = []
    scored: list[tuple[bool, float, int, FloatArray, IntArray, FloatArray]] = []
    for c in np.flatnonzero(ok):
        tips, q = _touch(cl, gripper, Qs, int(c))
        patches = shape.patch_of(tips)
        P = shape.project(tips, patches)
        # the plain motion's placements first (as before), then those where some finger closes along another
        scored.append(
            (bool(cl.motion[c].any()), float(np.linalg.norm(P.mean(axis=0) - com)) / L, int(c), P, patches, q)
        )
    scored.sort(key=lambda v: (v[0], v[1], v[2]))
    for _, cost, m, P, patches, q in scored:
        if len(out) == k:
            break
        if crowded(P, min_distance_m) or not all(_apart(P, o.points_m, 0.25 * L) for o in out):
            continue
        x = np.concatenate([t[m] / gripper.size_m, zyx_from_matrix(Rs[m]), q])
        out.append(Candidate(P, shape.normals(P, patches), patches, x[None, :], cost, "closing"))
    return out
