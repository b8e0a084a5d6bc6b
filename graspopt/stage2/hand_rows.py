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
  fingers touch a thin object) give no row. The re-check tests the fingers'
  real geometry against each other (coal) in every case.
"""

from __future__ import annotations

import functools
import itertools
import logging
import math
from dataclasses import dataclass

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from ..hands.collision import touch_cones
from ..hands.gripper import Gripper
from .seeding import random_postures

FloatArray = NDArray[np.float64]

__all__ = [
    "COARSE_PER_LINK",
    "FINGER_SOFTMIN_M",
    "MIN_CONE_DEG",
    "PAIR_MARGIN_M",
    "finger_rows",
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
        if gripper.fingertips[i].kind in ("pad", "capsule") or not wide:  # a pad or capsule: its own rows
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
    return tuple(out)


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
        m = ca.mmin(d)
        rows.append(m - FINGER_SOFTMIN_M * ca.log(ca.sum1(ca.exp(-(d - m) / FINGER_SOFTMIN_M))) if len(gaps) > 1 else m)
    return ca.vertcat(*rows) / gripper.size_m
