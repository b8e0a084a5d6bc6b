"""The independent force-closure test on hand-checkable grasps, and against a linear program written here."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from scipy.optimize import linprog
from scipy.spatial import ConvexHull

from graspopt import ContactModel
from graspopt.checks.quality import (
    FORCE_CLOSURE_SAFETY,
    ferrari_canny,
    force_closure,
    grasp_matrix,
    primitive_wrenches,
)

SOFT = ContactModel("soft", mu=0.5, torsion_m=0.005, limit_surface="decoupled")
HARD = ContactModel("hard", mu=0.5)
FRICTIONLESS = ContactModel("frictionless")
R = 0.05


def sphere_directions(n: int) -> np.ndarray:
    """``n`` unit vectors spread over the sphere (Fibonacci lattice)."""
    i = np.arange(n) + 0.5
    phi, z = np.pi * (1 + 5**0.5) * i, 1 - 2 * i / n
    s = np.sqrt(1 - z * z)
    return np.stack([s * np.cos(phi), s * np.sin(phi), z], 1)


#: generators of an inscribed polytope of the elliptic limit surface, in (f_t1 / mu, f_t2 / mu, t / gamma)
ELLIPTIC_DIRECTIONS = sphere_directions(1000)


def independent_force_closure(points_m, normals, model, length_m, edges=64) -> bool:
    """Force closure by a linear program (HiGHS) over inscribed polyhedral cones, written for the tests.

    Every true cone is replaced by an inscribed polyhedral cone: ``edges`` edges
    around the friction cone (each with torsion +-gamma for a decoupled soft
    finger), or 1000 directions on the elliptic limit surface. Closed when the
    generators span R^6 and a combination of them with every weight >= 1 is
    zero (an internal force strictly inside every cone). Inscribed, so
    "closed" is never wrong; a grasp whose internal forces all lie within
    ``1 - cos(pi / edges)`` (0.12 %; 0.4 % elliptic) of a cone's surface reads "open".
    """
    kind, L = model.effective_kind, length_m
    mu, gam = model.mu, model.torsion_m / L
    ang = 2 * np.pi * np.arange(edges) / edges
    cols = []
    for p, n in zip(np.asarray(points_m) / L, np.asarray(normals), strict=True):
        a = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.5 else np.array([0.0, 0.0, 1.0])
        t1 = np.cross(n, a) / np.linalg.norm(np.cross(n, a))
        t2 = np.cross(n, t1)
        if kind == "frictionless":
            gens = [(-n, 0.0)]
        elif kind == "soft" and model.limit_surface == "elliptic":
            gens = [(-n + mu * (u * t1 + v * t2), w * gam) for u, v, w in ELLIPTIC_DIRECTIONS]
        else:
            ring = [-n + mu * (np.cos(b) * t1 + np.sin(b) * t2) for b in ang]
            gens = [(f, s * gam) for f in ring for s in ((1.0, -1.0) if kind == "soft" else (0.0,))]
        cols += [np.concatenate([f, np.cross(p, f) + t * n]) for f, t in gens]
    W = np.array(cols).T
    if np.linalg.matrix_rank(W, tol=1e-9) < 6:
        return False
    k = W.shape[1]
    # weights bounded: HiGHS's absolute residual 1e-7 must not let huge weights pass an internal force
    # on a cone's surface for one inside it
    return linprog(np.ones(k), A_eq=W, b_eq=np.zeros(6), bounds=[(1.0, 1e8)] * k, method="highs").status == 0


def shrunk(model: ContactModel, factor: float) -> ContactModel:
    """The same model with mu and torsion divided by ``factor``."""
    return replace(model, mu=model.mu / factor, torsion_m=model.torsion_m / factor)


def test_the_elliptic_polytope_of_the_reference_is_within_0_4_percent_of_the_cone():
    """Its inradius (every facet at least this far out) exceeds 1 / FORCE_CLOSURE_SAFETY = 0.995."""
    hull = ConvexHull(ELLIPTIC_DIRECTIONS)
    assert float(-hull.equations[:, -1].max()) > 1 - 4e-3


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


MODELS = [
    SOFT,
    HARD,
    FRICTIONLESS,
    ContactModel("soft", mu=0.8, torsion_m=0.004, limit_surface="elliptic"),
    ContactModel("soft", mu=0.3, torsion_m=0.01, limit_surface="decoupled"),
]


@pytest.mark.parametrize("model", MODELS, ids=lambda m: f"{m.kind}-{m.limit_surface}-{m.mu}")
def test_force_closure_is_sandwiched_between_two_independent_linear_programs(model, rng):
    """Closed with friction / 1.005 (inscribed LP) => the package says closed => closed with the true cones.

    The package's test asks for an internal force inside the cones with every
    coefficient divided by FORCE_CLOSURE_SAFETY, by a conic solver; the
    references are linear programs over inscribed polyhedral cones. The
    package's internal force, its certificate, is verified here in numpy.
    """
    assert FORCE_CLOSURE_SAFETY == pytest.approx(1.005)
    n = {"frictionless": 9, "hard": 4, "soft": 3}[model.effective_kind]
    decided = {True: 0, False: 0}
    elliptic = model.effective_kind == "soft" and model.limit_surface == "elliptic"
    for _ in range(16 if elliptic else 40):
        p = rng.standard_normal((n, 3))
        p = R * p / np.linalg.norm(p, axis=1, keepdims=True)
        nrm = p / R + 0.3 * rng.standard_normal((n, 3))  # not through the centre: generic grasps
        nrm = nrm / np.linalg.norm(nrm, axis=1, keepdims=True)
        fc = force_closure(p, nrm, model, R)
        decided[fc.closed] += 1
        if not fc.closed:
            assert not independent_force_closure(p, nrm, shrunk(model, FORCE_CLOSURE_SAFETY), R)
            continue
        assert independent_force_closure(p, nrm, model, R)
        f, t = model.split(fc.internal, nrm)
        tol = 1e-7 * np.abs(fc.internal).max()
        w = np.concatenate([f.sum(0), (np.cross(p, f) + t[:, None] * nrm).sum(0)])
        assert np.abs(w).max() < 1e-9 * np.abs(fc.internal).max()
        assert np.all(-np.sum(f * nrm, axis=1) >= 1 - tol)
        assert np.all(shrunk(model, FORCE_CLOSURE_SAFETY).cone_violation(f, t, nrm, shrunk=False) <= tol)
    assert decided[True] >= 3 and decided[False] >= 3, decided


def test_elliptic_generators_lie_inside_the_elliptic_cone():
    """The limit surface ||(f_t / mu, t / gamma)|| <= f_n is smaller than the decoupled box; so is its epsilon."""
    ell = ContactModel("soft", mu=0.5, torsion_m=0.005, limit_surface="elliptic")
    ang = np.radians([90, 210, 330])
    p = R * np.stack([np.cos(ang), np.sin(ang), np.zeros(3)], 1)
    W = primitive_wrenches(p, p / R, ell, R)
    k = W.shape[1] // 3
    for i in range(3):
        f = W[:3, i * k : (i + 1) * k].T
        t = (W[3:, i * k : (i + 1) * k].T * R - np.cross(p[i], f)) @ (p[i] / R)
        assert np.all(ell.cone_violation(f, t, np.tile(p[i] / R, (k, 1)), shrunk=False) <= 1e-12)
    assert 0 < ferrari_canny(p, p / R, ell, R, "L1") < ferrari_canny(p, p / R, SOFT, R, "L1")
