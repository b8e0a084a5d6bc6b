"""Shapes: CasADi surface maps against the numpy ones, normals, distances."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from graspopt import Box, Cylinder, Ellipsoid, ProblemError, Sphere, Superquadric, make_shape
from graspopt.objects import SmoothShape
from graspopt.objects.placed import place
from graspopt.objects.symbolic import symbolic
from graspopt.rotations import rotation_rpy

SHAPES = [
    Sphere(0.05, 0.5),
    Ellipsoid([0.06, 0.04, 0.03], 0.3),
    Superquadric([0.04, 0.05, 0.03], [0.4, 0.7], 0.3),
    Box([0.08, 0.05, 0.04], 0.4),
    Cylinder(0.03, 0.1, 0.3),
]


def _casadi_maps(shape):
    p = ca.SX.sym("p", 3)
    sp = ca.SX.sym("sp", len(shape.unit_params()))
    pp = ca.SX.sym("pp", shape.n_patch_params)
    eq, ineq, n = symbolic(shape).surface(p, sp, pp)
    return ca.Function("m", [p, sp, pp], [eq, ineq, n])


@pytest.mark.parametrize("shape", SHAPES, ids=lambda s: s.kind)
def test_sampled_points_lie_on_the_surface_in_both_maps(shape, rng):
    pts, patches = shape.sample(rng.random((200, shape.coord_dim)))
    np.testing.assert_allclose(shape.signed_distance(pts), 0.0, atol=1e-12)
    f = _casadi_maps(shape)
    L = shape.characteristic_length
    normals = shape.normals(pts, patches)
    np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0, atol=1e-12)
    for p, k, n in zip(pts, patches, normals, strict=True):
        eq, ineq, n_ca = f(p / L, shape.unit_params(), shape.patch_params(k))
        assert abs(float(eq)) < 1e-12
        assert np.all(np.asarray(ineq) <= 1e-12)
        np.testing.assert_allclose(np.asarray(n_ca).ravel(), n, atol=1e-9)


@pytest.mark.parametrize("shape", SHAPES, ids=lambda s: s.kind)
def test_normals_point_outwards_and_distance_has_the_right_sign(shape, rng):
    pts, patches = shape.sample(rng.random((100, shape.coord_dim)))
    n = shape.normals(pts, patches)
    eps = 1e-4 * shape.characteristic_length
    assert np.all(shape.signed_distance(pts + eps * n) > 0)
    assert np.all(shape.signed_distance(pts - eps * n) < 0)
    assert shape.contains(np.zeros((1, 3)))[0]


@pytest.mark.parametrize("shape", SHAPES, ids=lambda s: s.kind)
def test_project_returns_points_near_the_surface_to_it(shape, rng):
    pts, patches = shape.sample(rng.random((50, shape.coord_dim)))
    moved = pts + 1e-6 * rng.standard_normal(pts.shape)
    back = shape.project(moved, patches)
    np.testing.assert_allclose(shape.signed_distance(back), 0.0, atol=1e-12)
    np.testing.assert_allclose(back, pts, atol=1e-5)


@pytest.mark.parametrize("shape", SHAPES[:3], ids=lambda s: s.kind)
def test_normal_is_the_normalised_gradient_of_the_implicit_function(shape, rng):
    assert isinstance(shape, SmoothShape)
    pts, _ = shape.sample(rng.random((20, 2)))
    h = 1e-7
    for p in pts:
        g = np.array([(shape.h((p + h * e)[None]) - shape.h((p - h * e)[None]))[0] / (2 * h) for e in np.eye(3)])
        np.testing.assert_allclose(shape.grad_h(p[None])[0], g, rtol=1e-5, atol=1e-6)


def test_exact_signed_distances_of_sphere_box_and_cylinder():
    s, b, c = Sphere(0.05, 1), Box([0.2, 0.1, 0.04], 1), Cylinder(0.03, 0.1, 1)
    assert s.signed_distance(np.array([[0.0, 0.0, 0.08]]))[0] == pytest.approx(0.03)
    assert b.signed_distance(np.array([[0.13, 0.09, 0.0]]))[0] == pytest.approx(np.hypot(0.03, 0.04))
    assert b.signed_distance(np.array([[0.0, 0.0, 0.01]]))[0] == pytest.approx(-0.01)
    assert c.signed_distance(np.array([[0.0, 0.05, 0.0]]))[0] == pytest.approx(0.02)
    assert c.signed_distance(np.array([[0.0, 0.0, 0.04]]))[0] == pytest.approx(-0.01)


def test_characteristic_lengths_and_symmetry():
    assert Box([0.08, 0.05, 0.04], 1).characteristic_length == pytest.approx(0.04)
    assert Cylinder(0.03, 0.1, 1).characteristic_length == pytest.approx(0.05)
    assert Ellipsoid([0.02, 0.02, 0.05], 1).symmetry_axes()[0].tolist() == [0.0, 0.0, 1.0]
    assert Sphere(0.1, 1).symmetry_axes() is None
    assert Box([1, 1, 1], 1).symmetry_axes() == []


def test_symmetry_axes_pass_through_the_com():
    """A placed primitive's axes through its COM: its own at its centre, the one through an offset COM, or none."""
    t, R = np.array([0.03, -0.02, 0.05]), rotation_rpy([0.3, 0.2, 0.1])
    sphere = place(Sphere(0.04, 1), t, [0.3, 0.2, 0.1])
    np.testing.assert_allclose(sphere.com_m, t)  # the centre, not the frame's origin
    assert sphere.symmetry_axes() is None
    sphere.com_m = t + np.array([0.0, 0.0, 0.01])
    np.testing.assert_allclose(np.abs(np.ravel(sphere.symmetry_axes())), [0.0, 0.0, 1.0], atol=1e-15)
    cylinder = place(Cylinder(0.03, 0.1, 1), t, [0.3, 0.2, 0.1])
    axis = R @ np.array([0.0, 0.0, 1.0])
    np.testing.assert_allclose(np.ravel(cylinder.symmetry_axes()), axis, atol=1e-15)
    cylinder.com_m = t + 0.02 * axis  # on the axis: kept
    np.testing.assert_allclose(np.ravel(cylinder.symmetry_axes()), axis, atol=1e-15)
    cylinder.com_m = t + np.array([0.01, 0.0, 0.0])  # off it: no symmetry
    assert cylinder.symmetry_axes() == []
    centred = Sphere(0.04, 1)
    centred.com_m = np.array([0.0, 0.01, 0.0])
    np.testing.assert_allclose(np.ravel(centred.symmetry_axes()), [0.0, 1.0, 0.0])


def test_to_dict_always_writes_the_com():
    assert Sphere(0.05, 1).to_dict()["com"] == [0.0, 0.0, 0.0]
    box = place(Box([0.08, 0.05, 0.04], 1), [0.01, 0.02, 0.03], [0.0, 0.0, 0.5])
    assert box.to_dict()["com"] == [0.01, 0.02, 0.03]


@pytest.mark.parametrize(
    ("kind", "size", "field"),
    [
        ("sphere", {"radius": -0.05}, "object.radius"),
        ("sphere", {"radius": float("nan")}, "object.radius"),
        ("box", {"size": [0.1, 0.1]}, "object.size"),
        ("ellipsoid", {"radii": [0.1, "a", 0.1]}, "object.radii[1]"),
        ("superquadric", {"radii": [0.1, 0.1, 0.1], "exponents": [0.05, 1.0]}, "object.exponents[0]"),
        ("torus", {"radius": 0.1}, "object.shape"),
        ("sphere", {"radius": 0.1, "height": 0.2}, "object.height"),
        ("cylinder", {"radius": 0.1}, "object.height"),
    ],
)
def test_bad_sizes_name_the_field(kind, size, field):
    with pytest.raises(ProblemError) as exc:
        make_shape(kind, 1.0, **size)
    assert exc.value.field == field


@pytest.mark.parametrize("shape", SHAPES, ids=lambda s: s.kind)
def test_casadi_signed_distance_matches_numpy(shape, rng):
    p = ca.SX.sym("p", 3)
    sp = ca.SX.sym("sp", len(shape.unit_params()))
    f = ca.Function("sd", [p, sp], [symbolic(shape).signed_distance(p, sp)])
    L = shape.characteristic_length
    pts = rng.uniform(-2 * L, 2 * L, (300, 3))
    num = shape.signed_distance(pts)
    sym = np.array([float(f(x / L, shape.unit_params())) * L for x in pts])
    np.testing.assert_allclose(sym, num, atol=1e-8 * L)


@pytest.mark.parametrize(
    "shape",
    [
        *[s for s in SHAPES if s.kind != "superquadric"],
        place(Box([0.08, 0.05, 0.04], 0.4), [0.01, -0.02, 0.03], [0.3, -0.5, 1.1]),
    ],
    ids=lambda s: s.kind,
)
def test_casadi_lowest_is_the_least_of_d_dot_x_over_the_solid(shape, rng):
    """``lowest(d)`` against the least of ``d . x`` over many surface samples (and never above it)."""
    d, sp = ca.SX.sym("d", 3), ca.SX.sym("sp", len(shape.unit_params()))
    low = symbolic(shape).lowest
    assert low is not None
    f = ca.Function("low", [d, sp], [low(d, sp)])
    L = shape.characteristic_length
    pts, _ = shape.sample(rng.uniform(size=(200000, shape.coord_dim)))
    for u in rng.normal(size=(20, 3)):
        u /= np.linalg.norm(u)
        far = np.atleast_2d(shape.centre_m - 1e4 * L * u)  # projected: a box's corner that way
        sampled = float((np.concatenate([pts, shape.project(far, shape.patch_of(far))]) @ u).min())
        exact = float(f(u, shape.unit_params())) * L
        assert exact <= sampled + 1e-9
        assert sampled - exact <= 2e-3 * L  # the samples come that close to the lowest point


def test_a_superquadric_has_no_lowest_map():
    assert symbolic(SHAPES[2]).lowest is None
