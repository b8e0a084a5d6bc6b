"""Big meshes (graspopt.objects.simplify): lean loading, exact queries, stage 1 on a simplified surface.

The threshold is lowered (monkeypatch) so that the example mug (10066 faces) counts as big: it loads through
the numpy path, answers from its index, and stage 1 searches on a simplified surface of at most half the
threshold's faces. Every answer is checked against the original mesh with references that do not use the
lean path: trimesh's closest points, the ordinary MeshShape (coal's BVH, the full normal tables), numpy.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import trimesh

import graspopt.objects.simplify as simplify
from graspopt import GraspSolver, Problem
from graspopt.objects.mesh import MeshShape, load_mesh
from graspopt.objects.solid import Piece, build_solid
from graspopt.results.grasp import GraspResult

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
MUG = EXAMPLES / "meshes" / "mug.stl"
#: the lowered threshold: the 10066-face mug is big
THRESHOLD = 5000


@pytest.fixture(scope="module")
def big():
    """The threshold lowered for the module's fixtures and tests."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(simplify, "SIMPLIFY_ABOVE_FACES", THRESHOLD)
        yield mp


@pytest.fixture(scope="module")
def mug_result(big):
    """The example mug problem (stage 1 alone), solved as a big mesh."""
    data = tomllib.loads((EXAMPLES / "mug.toml").read_text())
    problem = Problem.from_dict(data, base_dir=EXAMPLES)
    return problem, GraspSolver().solve(problem)


def ordinary(shape: MeshShape) -> MeshShape:
    """The same triangles as an ordinary mesh (coal's BVH, the full normal tables)."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(simplify, "SIMPLIFY_ABOVE_FACES", 10**9)
        return MeshShape(shape.vertices_m, shape.faces, shape.mass_kg, shape.com_m)


def test_a_mesh_below_the_threshold_is_as_before():
    shape = load_mesh(MUG, 1e-3, mass_kg=0.35)
    assert simplify.SIMPLIFY_ABOVE_FACES >= 100_000
    assert shape.search_surface() is None


def test_a_big_mesh_searches_on_a_simplified_surface(mug_result):
    problem, _ = mug_result
    shape = problem.object
    search = shape.search_surface()
    assert search is not None and search is shape.search_surface()  # built once
    assert 100 < search.n_faces <= THRESHOLD // 2 < shape.n_faces
    assert search.characteristic_length == shape.characteristic_length
    # it follows the mesh: its vertices lie within a few cells of the mug's surface
    d = np.abs(ordinary(shape).signed_distance(search.vertices_m))
    assert d.max() < 0.1 * shape.characteristic_length


def test_a_big_mesh_stage1_success_verifies_on_the_original(mug_result):
    """On the file's own triangles (trimesh), the ordinary mesh's smoothed normals, equilibrium and cones (numpy)."""
    problem, res = mug_result
    assert res.status == "success", res.message
    cs, shape = res.contacts, problem.object
    reference = trimesh.load(str(MUG), force="mesh")
    reference.apply_scale(1e-3)
    _, dist, _ = trimesh.proximity.closest_point(reference, cs.points_m)
    assert dist.max() <= 1e-9
    tri = shape.vertices_m[shape.faces[cs.patches]]  # each contact on the face it names
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    assert np.abs(np.einsum("ij,ij->i", cs.points_m - tri[:, 0], n)).max() <= 1e-12
    np.testing.assert_allclose(cs.normals, ordinary(shape).normals(cs.points_m, cs.patches), atol=1e-12)
    w = res.external_wrench
    f, t = cs.forces_N, cs.torsions_Nm
    force = f.sum(axis=0) + w[:3]
    moment = (np.cross(cs.points_m, f) + t[:, None] * cs.normals).sum(axis=0) + w[3:]
    assert np.abs(force).max() <= 1e-9 * max(1.0, np.abs(w).max())
    assert np.abs(moment).max() <= 1e-9 * max(1.0, np.abs(w).max())
    model = problem.contact
    fn = -np.einsum("ij,ij->i", f, cs.normals)
    ft = np.linalg.norm(f + fn[:, None] * cs.normals, axis=1)
    assert np.all(fn > 0)
    assert np.all(ft <= model.mu / model.safety * fn + 1e-9)
    assert np.all(np.abs(t) <= model.torsion_m / model.safety * fn + 1e-9)


def test_a_big_mesh_result_verifies_through_from_json(mug_result, big):
    """Read back as a big mesh (the lean path) and as an ordinary one: both verify the same contacts."""
    _, res = mug_result
    text = res.to_json()
    back = GraspResult.from_json(json.loads(text))
    assert back.status == "success" and back.problem.object.search_surface() is not None
    big.setattr(simplify, "SIMPLIFY_ABOVE_FACES", 10**9)
    try:
        again = GraspResult.from_json(json.loads(text))
    finally:
        big.setattr(simplify, "SIMPLIFY_ABOVE_FACES", THRESHOLD)
    assert again.problem.object.search_surface() is None
    for r in (back, again):
        np.testing.assert_array_equal(r.contacts.points_m, res.contacts.points_m)
        np.testing.assert_array_equal(r.contacts.patches, res.contacts.patches)


def test_the_lean_queries_are_the_ordinary_ones(mug_result, rng):
    """Signed distance, nearest face, smoothed normals, patch numbers and neighbours from the index."""
    lean = mug_result[0].object
    full = ordinary(lean)
    P, k = full.sample(rng.random((300, 3)))
    np.testing.assert_allclose(lean.normals(P, k), full.normals(P, k), atol=1e-12)
    Q = np.concatenate(
        [
            P + rng.normal(size=P.shape) * 3e-3,  # near the surface, both sides
            rng.uniform(-0.06, 0.1, (100, 3)),  # anywhere in and about the mug
            full.vertices_m[full.faces[:30, 0]],  # on vertices and on edges
            0.5 * (full.vertices_m[full.faces[:30, 0]] + full.vertices_m[full.faces[:30, 1]]),
        ]
    )
    d_lean, d_full = lean.signed_distance(Q), full.signed_distance(Q)
    np.testing.assert_allclose(d_lean, d_full, atol=1e-15)
    assert np.all((np.sign(d_lean) == np.sign(d_full)) | (np.abs(d_full) < 1e-15))
    for i in range(0, full.n_faces, 97):
        np.testing.assert_allclose(lean.patch_params(i), full.patch_params(i), atol=1e-12)
        edge = 0.5 * (full.vertices_m[full.faces[i, 1]] + full.vertices_m[full.faces[i, 2]])
        assert lean.adjacent_patch(i, edge) == full.adjacent_patch(i, edge) is not None


def test_the_closed_surface_is_the_ordinary_solid(big):
    """The numpy path gives build_solid's faces, volume and centre of mass, and takes only one closed surface."""
    raw = trimesh.load(str(MUG), force="mesh", process=False)
    V, F = np.asarray(raw.vertices) * 1e-3, np.asarray(raw.faces)
    fast = simplify.large_solid(raw.vertices, raw.faces, 1e-3, np.eye(4), 9)
    slow = build_solid([Piece("", V, F)], source="mug", need_volume="", digits=9)
    assert fast is not None and fast.exact

    def triangles(s):
        """The oriented triangles as rows of 9 coordinates, each from its lexicographically least corner, sorted."""
        t = np.round(s.vertices_m[s.faces], 12)

        def less(a, b):
            return (a[:, 0] < b[:, 0]) | (a[:, 0] == b[:, 0]) & (
                (a[:, 1] < b[:, 1]) | (a[:, 1] == b[:, 1]) & (a[:, 2] < b[:, 2])
            )

        first = np.where(less(t[:, 0], t[:, 1]) & less(t[:, 0], t[:, 2]), 0, np.where(less(t[:, 1], t[:, 2]), 1, 2))
        rows = t[np.arange(len(t))[:, None], (first[:, None] + np.arange(3)) % 3].reshape(len(t), 9)
        return rows[np.lexsort(rows.T[::-1])]

    np.testing.assert_array_equal(triangles(fast), triangles(slow))
    assert fast.volume_m3 == pytest.approx(slow.volume_m3, rel=1e-12)
    np.testing.assert_allclose(fast.com_m, slow.com_m, atol=1e-12)
    inverted = simplify.large_solid(raw.vertices, raw.faces[:, ::-1], 1e-3, np.eye(4), 9)  # inside out: outward
    np.testing.assert_array_equal(triangles(inverted), triangles(slow))
    holed = raw.faces[1:]
    assert simplify.large_solid(raw.vertices, holed, 1e-3, np.eye(4), 9) is None
    two = np.concatenate([V, V + np.array([1.0, 0.0, 0.0])]), np.concatenate([F, F + len(V)])
    assert simplify.large_solid(two[0], two[1], 1.0, np.eye(4), 9) is None  # two bodies: build_solid decides


def test_a_big_stl_loads_as_the_ordinary_path_does(big):
    fast = load_mesh(MUG, 1e-3, mass_kg=0.35)
    big.setattr(simplify, "SIMPLIFY_ABOVE_FACES", 10**9)
    try:
        slow = load_mesh(MUG, 1e-3, mass_kg=0.35)
    finally:
        big.setattr(simplify, "SIMPLIFY_ABOVE_FACES", THRESHOLD)
    assert fast.n_faces == slow.n_faces and len(fast.vertices_m) == len(slow.vertices_m)
    np.testing.assert_allclose(fast.com_m, slow.com_m, atol=1e-12)
    assert fast.solid is not None and slow.solid is not None
    assert fast.solid.volume_m3 == pytest.approx(slow.solid.volume_m3, rel=1e-12)


@pytest.mark.parametrize("clash", [False, True])
def test_merge_rows_groups_equal_rows_exactly(monkeypatch, rng, clash):
    """Even when every row shares its hash (a zero multiplier): the first index of each group, exactly."""
    if clash:
        monkeypatch.setattr(simplify, "_MIX", (np.uint64(0),))
    rows = rng.integers(-4, 4, (200, 3))[rng.integers(0, 200, 3000)]
    first, inverse = simplify.merge_rows(rows)
    np.testing.assert_array_equal(rows[first][inverse], rows)
    _, ref_first = np.unique(rows, axis=0, return_index=True)
    np.testing.assert_array_equal(np.sort(first), np.sort(ref_first))
