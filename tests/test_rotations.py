"""Rotation helpers: proper rotations that do what they say."""

from __future__ import annotations

import numpy as np

from graspopt.rotations import cross, rotation_about, rotation_between, skew


def _unit(rng, n):
    v = rng.standard_normal((n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def test_skew_is_the_cross_product(rng):
    a, b = rng.standard_normal((2, 5, 3))
    np.testing.assert_allclose(np.einsum("mij,mj->mi", skew(a), b), np.cross(a, b), atol=1e-12)


def test_cross_is_numpy_s_to_the_last_bit(rng):
    """Single vectors, stacks and a stack against one vector, as ``np.cross`` broadcasts them."""
    a, b = rng.normal(size=(50, 3)), rng.normal(size=(50, 3))
    for x, y in ((a[0], b[0]), (a, b), (a, b[0]), (a[0], b), (a[0].tolist(), b[1].tolist())):
        assert np.array_equal(cross(x, y), np.cross(x, y))
    assert cross(a[0], b[0]).shape == (3,)


def test_rotation_about_turns_about_the_axis(rng):
    for axis, t in zip(_unit(rng, 20), rng.uniform(-np.pi, np.pi, 20), strict=True):
        R = rotation_about(axis, np.cos(t), np.sin(t))
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
        assert abs(np.linalg.det(R) - 1) < 1e-12
        np.testing.assert_allclose(R @ axis, axis, atol=1e-12)
        assert abs(np.trace(R) - (1 + 2 * np.cos(t))) < 1e-12


def test_rotation_between_single_batched_and_opposite(rng):
    b = _unit(rng, 1)[0]
    A = np.vstack([_unit(rng, 30), b, -b])
    R = rotation_between(A, b)
    np.testing.assert_allclose(np.einsum("mij,mj->mi", R, A), np.tile(b, (len(A), 1)), atol=1e-12)
    np.testing.assert_allclose(np.einsum("mij,mkj->mik", R, R), np.tile(np.eye(3), (len(A), 1, 1)), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)
    np.testing.assert_allclose(rotation_between(A[0], b), R[0], atol=1e-15)
