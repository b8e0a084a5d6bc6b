"""Rotation helpers (numpy) shared by the stages and the viewer."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

__all__ = ["rotation_about", "rotation_between", "skew"]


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
    K = skew(np.cross(A, b))
    safe = np.abs(1 + c) > 1e-9
    R = np.eye(3) + K + (K @ K) / np.where(safe, 1 + c, 1.0)[:, None, None]
    for m in np.flatnonzero(~safe):
        perp = np.cross(A[m], [1.0, 0, 0] if abs(A[m, 0]) < 0.9 else [0, 1.0, 0])
        R[m] = rotation_about(perp / np.linalg.norm(perp), -1.0, 0.0)
    return np.asarray(R[0] if single else R)
