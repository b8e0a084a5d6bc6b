"""The independent force-closure test on hand-checkable grasps."""

from __future__ import annotations

import numpy as np
import pytest

from graspopt import ContactModel
from graspopt.checks.quality import ferrari_canny, force_closure, grasp_matrix

SOFT = ContactModel("soft", mu=0.5, torsion_m=0.005)
HARD = ContactModel("hard", mu=0.5)
FRICTIONLESS = ContactModel("frictionless")
R = 0.05


def antipodal(angle_from_axis: float = 0.0):
    """Two contacts on a sphere; their segment makes ``angle_from_axis`` with each normal."""
    p1 = R * np.array([1.0, 0.0, 0.0])
    p2 = R * np.array([-np.cos(2 * angle_from_axis), np.sin(2 * angle_from_axis), 0.0])
    return np.array([p1, p2]), np.array([p1, p2]) / R


def test_antipodal_soft_pair_is_force_closure():
    assert force_closure(*antipodal(), SOFT, R).closed


def test_soft_pair_outside_the_friction_cone_is_not():
    # half-angle of the cone: atan(0.5) = 26.6 deg; the segment makes 35 deg with the normals
    assert not force_closure(*antipodal(np.radians(35)), SOFT, R).closed
    assert force_closure(*antipodal(np.radians(20)), SOFT, R).closed


def test_two_hard_fingers_and_frictionless_pairs_are_never_force_closure():
    fc = force_closure(*antipodal(), HARD, R)
    assert not fc.closed and fc.rank == 5
    assert not force_closure(*antipodal(), FRICTIONLESS, R).closed


def test_three_hard_fingers_around_an_equator_are_force_closure():
    ang = np.radians([90, 210, 330])
    p = R * np.stack([np.cos(ang), np.sin(ang), np.zeros(3)], 1)
    assert force_closure(p, p / R, HARD, R).closed
    # all on one side of the sphere: the fingers cannot pull back
    ang = np.radians([0, 20, 40])
    p = R * np.stack([np.cos(ang), np.sin(ang), np.zeros(3)], 1)
    assert not force_closure(p, p / R, HARD, R).closed


def test_grasp_matrix_maps_forces_to_the_object_wrench(rng):
    p = rng.standard_normal((3, 3))
    n = p / np.linalg.norm(p, axis=1, keepdims=True)
    x = rng.standard_normal(12)
    G = grasp_matrix(p, n, SOFT)
    f = x.reshape(3, 4)[:, :3]
    t = x.reshape(3, 4)[:, 3]
    w = np.concatenate([f.sum(0), (np.cross(p, f) + t[:, None] * n).sum(0)])
    np.testing.assert_allclose(G @ x, w, atol=1e-12)
    assert G.shape == (6, 12)
    assert force_closure(p, n, SOFT, 1.0).sigma_min == pytest.approx(np.linalg.svd(G, compute_uv=False)[5])


def test_ferrari_canny_of_an_antipodal_soft_pair_is_its_torsional_reach():
    """The weakest direction is a twist about the contact axis, resisted by torsion alone.

    L1 (total normal force 1): epsilon = gamma / R. L-infinity (each normal force
    up to 1): the two torsions add, and the weakest direction tilts slightly towards
    the contact axis, epsilon = 2 (gamma/R) / sqrt(1 + (gamma/R)^2).
    """
    p, n = antipodal()
    g = SOFT.torsion_m / R
    assert ferrari_canny(p, n, SOFT, R, "L1") == pytest.approx(g, rel=1e-9)
    assert ferrari_canny(p, n, SOFT, R, "Linf") == pytest.approx(2 * g / np.sqrt(1 + g * g), rel=1e-9)


def test_ferrari_canny_is_zero_without_force_closure():
    p, n = antipodal()
    assert ferrari_canny(p, n, HARD, R, "L1") == 0.0
    assert ferrari_canny(p, n, HARD, R, "Linf") == 0.0
    assert ferrari_canny(*antipodal(np.radians(35)), SOFT, R, "L1") == 0.0
    ang = np.radians([0, 20, 40])
    q = R * np.stack([np.cos(ang), np.sin(ang), np.zeros(3)], 1)
    assert ferrari_canny(q, q / R, HARD, R, "L1") == 0.0


def test_ferrari_canny_grows_with_friction():
    ang = np.radians([90, 210, 330])
    p = R * np.stack([np.cos(ang), np.sin(ang), np.zeros(3)], 1)
    eps = [ferrari_canny(p, p / R, ContactModel("hard", mu=mu), R, "L1") for mu in (0.3, 0.5, 0.8)]
    assert 0 < eps[0] < eps[1] < eps[2]
