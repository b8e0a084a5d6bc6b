"""How far apart a result's grasps are: the result file's ``grasp_spread`` and the CLI table's spread line.

Each grasp is represented by its best posture (``postures[0]``): the hand's base
pose and its actuated joints. Grasps without a posture (stage 2 did not run)
count, but give no figure.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from .grasp import Grasp

FloatArray = NDArray[np.float64]

__all__ = ["grasp_spread", "rotation_angle_rad"]


def rotation_angle_rad(Ra: FloatArray, Rb: FloatArray) -> float:
    """The geodesic angle between two rotation matrices, in [0, pi] [rad] (accurate near 0 and pi alike)."""
    R = np.asarray(Ra, float).T @ np.asarray(Rb, float)
    vee = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    return float(math.atan2(0.5 * float(np.linalg.norm(vee)), 0.5 * (float(np.trace(R)) - 1.0)))


def _median(values: list[float]) -> float | None:
    return float(np.median(values)) if values else None


def _joint_unit(prismatic: set[bool]) -> str:
    """``rad`` (revolute joints), ``m`` (prismatic) or both, for a hand with both kinds."""
    if prismatic == {True}:
        return "m"
    if prismatic == {False} or not prismatic:
        return "rad"
    return "rad (revolute), m (prismatic)"


def grasp_spread(grasps: Sequence[Grasp]) -> dict[str, Any]:
    """The spread of grasps by their best postures.

    Args:
        grasps: the grasps (a result's ``grasps``).

    Returns:
        ``count`` (the grasps), ``median_distance_mm`` (the median over pairs of grasps of the distance
        between their best postures' base positions [mm]), ``median_rotation_deg`` (the median over pairs
        of the geodesic angle between their base rotations [deg]), ``mean_joint_std`` (the mean over the
        actuated joints of each joint's standard deviation across the best postures, population
        (``ddof = 0``); rad for revolute joints, m for prismatic ones) and ``joint_unit`` (which of
        the two). A figure is None with fewer than two postures (or postures of different joints).
    """
    best = [g.postures[0] for g in grasps if g.postures]
    pairs = list(itertools.combinations(best, 2))
    distance = [1e3 * float(np.linalg.norm(a.base_position_m - b.base_position_m)) for a, b in pairs]
    rotation = [math.degrees(rotation_angle_rad(a.base_transform[:3, :3], b.base_transform[:3, :3])) for a, b in pairs]
    std: float | None = None
    same_joints = len({tuple(p.joint_names) for p in best}) == 1
    if len(best) >= 2 and same_joints and len(best[0].q):
        std = float(np.mean(np.std(np.array([p.q for p in best]), axis=0)))
    prismatic = {n in p.prismatic for p in best[:1] for n in p.joint_names}
    return {
        "count": len(grasps),
        "median_distance_mm": _median(distance),
        "median_rotation_deg": _median(rotation),
        "mean_joint_std": std,
        "joint_unit": _joint_unit(prismatic),
    }
