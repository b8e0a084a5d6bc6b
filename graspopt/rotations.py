"""Rotation helpers (numpy) shared by the stages and the viewer.

Euler angles are scipy's: ZYX intrinsic, ``R = Rz(yaw) Ry(pitch) Rx(roll)``, the
hand base's parametrisation in stage 2.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

__all__ = [
    "cross",
    "pose_from_zyx",
    "rotation_about",
    "rotation_between",
    "rotation_rpy",
    "rpy_from_rotation",
    "skew",
    "zyx_from_matrix",
]


def _rotation() -> Any:
    """The ``Rotation`` class of scipy, imported on first use (scipy.spatial costs about 0.4 s to import)."""
    from scipy.spatial.transform import Rotation

    return Rotation


def cross(a: Any, b: Any) -> FloatArray:
    """``a x b`` of vectors (..., 3), broadcast like ``np.cross`` and equal to it to the last bit.

    A third of ``np.cross``'s cost on small arrays (the stages call it on single vectors in their inner loops).
    """
    a, b = np.asarray(a, float), np.asarray(b, float)
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def skew(v: FloatArray) -> FloatArray:
    """Cross-product matrices (..., 3, 3) of vectors (..., 3): ``skew(a) @ b = a x b``."""
    z = np.zeros(v.shape[:-1])
    x, y, w = v[..., 0], v[..., 1], v[..., 2]
    return np.stack([np.stack([z, -w, y], -1), np.stack([w, z, -x], -1), np.stack([-y, x, z], -1)], -2)


def rotation_about(axis: FloatArray, cos: float, sin: float) -> FloatArray:
    """The rotation by the angle of (``cos``, ``sin``) about the unit vector ``axis`` (Rodrigues)."""
    a = np.asarray(axis, float)
    return np.asarray(np.eye(3) * cos + sin * skew(a) + (1 - cos) * np.outer(a, a))


def rotation_between(a: FloatArray, b: FloatArray) -> FloatArray:
    """Rotations taking the unit vector(s) ``a`` (3,) or (M, 3) to the unit vector ``b``.

    Opposite vectors get a half turn about a perpendicular.
    """
    a = np.asarray(a, float)
    single = a.ndim == 1
    A = np.atleast_2d(a)
    c = A @ b
    K = skew(cross(A, b))
    safe = np.abs(1 + c) > 1e-9
    R = np.eye(3) + K + (K @ K) / np.where(safe, 1 + c, 1.0)[:, None, None]
    for m in np.flatnonzero(~safe):
        perp = cross(A[m], [1.0, 0, 0] if abs(A[m, 0]) < 0.9 else [0, 1.0, 0])
        R[m] = rotation_about(perp / np.linalg.norm(perp), -1.0, 0.0)
    return np.asarray(R[0] if single else R)


def zyx_from_matrix(R: FloatArray) -> FloatArray:
    """(yaw, pitch, roll) [rad] of rotation matrices (..., 3, 3), ``R = Rz Ry Rx``.

    At gimbal lock (pitch = +-pi/2) roll is set to 0 and yaw carries the turn: the
    same rotation (scipy warns of it; the angles are still exact).
    """
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", "Gimbal lock detected", UserWarning)
        return np.asarray(_rotation().from_matrix(np.asarray(R, float)).as_euler("ZYX"))


def pose_from_zyx(position_m: FloatArray, zyx_rad: FloatArray) -> FloatArray:
    """The 4x4 ``world_T_frame`` of a position [m] and ZYX angles (yaw, pitch, roll) [rad]."""
    T = np.eye(4)
    T[:3, :3] = _rotation().from_euler("ZYX", np.asarray(zyx_rad, float)).as_matrix()
    T[:3, 3] = np.asarray(position_m, float)
    return T


def rotation_rpy(rpy_rad: FloatArray) -> FloatArray:
    """The rotation of URDF roll-pitch-yaw angles [rad]: ``R = Rz(yaw) Ry(pitch) Rx(roll)``."""
    roll, pitch, yaw = np.asarray(rpy_rad, float).reshape(3)
    return np.asarray(_rotation().from_euler("ZYX", [yaw, pitch, roll]).as_matrix())


def rpy_from_rotation(R: FloatArray) -> FloatArray:
    """URDF (roll, pitch, yaw) [rad] of a rotation matrix (the inverse of :func:`rotation_rpy`)."""
    yaw, pitch, roll = zyx_from_matrix(R)
    return np.array([roll, pitch, yaw])
