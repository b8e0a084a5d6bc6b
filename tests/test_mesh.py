"""Mesh objects: both stages on triangle meshes, every success verified against the mesh itself.

The references never use graspopt's surface model: trimesh (closest points on the
mesh, its face normals, its signed distance and centre of mass), coal (distances
between the URDF's collision geometry, placed by Pinocchio at the returned base
pose and joints, and a BVH built here from the mesh's own triangles), numpy
(equilibrium, friction cones) and cvxpy (an internal force strictly inside the
true cones, for force closure). Each problem is solved once per module.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import subprocess
import sys
from pathlib import Path

import coal
import cvxpy as cp
import numpy as np
import pinocchio as pin
import pytest
import trimesh
from conftest import PAPER_MASS_KG, PAPER_URDF

from graspopt import GraspSolver, Problem
from graspopt.cli import main
from graspopt.errors import ProblemError
from graspopt.model.cases import case_study
from graspopt.objects.mesh import MeshShape, mesh_from_trimesh
from graspopt.results.grasp import GraspResult
from graspopt.rotations import rotation_rpy

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
SOFT = {"model": "soft", "mu": 0.9, "torsion": 0.005, "safety": 1.25}
HARD = {"model": "hard", "mu": 0.6, "safety": 1.25}
G = np.array([0.0, 0.0, -9.81])
#: the paper's case studies on a sphere r = 0.05 m (objectives [N^2], test_synthesis's references)
CASE_OBJECTIVES = {"case2_weight_only": 13.8982, "case1_force_and_weight": 69.4908}
CASE_FORCES = {"case2_weight_only": np.zeros(3), "case1_force_and_weight": np.array([0.0, 10.0, 0.0])}
#: the torus of examples/meshes (104 mm across) is too wide for the paper's hand: 73 mm across it holds
TORUS_SCALE = 0.0007
TIP_RADIUS_M = 0.003
HAND_DEPTH_M, TIP_DEPTH_M, TIP_NEAR_M = 2e-4, 5e-4, 5e-3


# -- the independent references --------------------------------------------------------------------------------
def bvh(mesh: trimesh.Trimesh) -> coal.BVHModelOBBRSS:
    """coal's BVH of a trimesh mesh (its triangles as they are)."""
    m = coal.BVHModelOBBRSS()
    m.beginModel(len(mesh.faces), len(mesh.vertices))
    m.addVertices(np.ascontiguousarray(mesh.vertices, float))
    m.addTriangles(np.ascontiguousarray(mesh.faces, np.int32))
    m.endModel()
    return m


def example_mesh(name: str, scale: float = 1e-3) -> trimesh.Trimesh:
    """An example STL read by trimesh, in metres."""
    mesh = trimesh.load(str(EXAMPLES / "meshes" / f"{name}.stl"), force="mesh")
    mesh.apply_scale(scale)
    return mesh


def inside_depth(mesh: trimesh.Trimesh, points: np.ndarray) -> np.ndarray:
    """trimesh's signed distance: positive inside the mesh [m]."""
    return np.asarray(trimesh.proximity.signed_distance(mesh, np.atleast_2d(points)))


def length_m(mesh: trimesh.Trimesh) -> float:
    """The characteristic length: half the bounding box's longest side."""
    return 0.5 * float(np.ptp(mesh.vertices, axis=0).max())


def expected_wrench(mass_kg: float, com_m, force_N=(0.0, 0.0, 0.0), gravity=G) -> np.ndarray:
    """``[F + m g ; c x (F + m g)]`` about the object frame's origin, the load acting at the COM ``c``."""
    f = np.asarray(force_N, float) + mass_kg * np.asarray(gravity, float)
    return np.concatenate([f, np.cross(np.asarray(com_m, float), f)])


def nearest_distances(mesh: trimesh.Trimesh, points: np.ndarray) -> np.ndarray:
    """(M, F) each point's distance to every triangle of the mesh (brute force, exact)."""
    tri = mesh.triangles
    return np.array(
        [np.linalg.norm(trimesh.triangles.closest_point(tri, np.tile(p, (len(tri), 1))) - p, axis=1) for p in points]
    )


def smoothing_spread_deg(mesh: trimesh.Trimesh, face: int) -> float:
    """The widest angle between a face's normal and a face about its vertices within 30 degrees of it: a
    normal blended from those faces' normals lies within it of the face's own."""
    about = np.unique(mesh.vertex_faces[mesh.faces[face]])
    about = about[about >= 0]
    angles = np.degrees(np.arccos(np.clip(mesh.face_normals[about] @ mesh.face_normals[face], -1.0, 1.0)))
    return float(angles[angles <= 30.0].max())


def verify_contacts(c, mesh: trimesh.Trimesh, w_ext: np.ndarray, contact: dict, normal_deg: float | None) -> None:
    """Contacts on the mesh (1e-6 m), unit normals within ``normal_deg`` of the nearest face's (None: within the
    smoothing spread of its vertices' faces), equilibrium against ``w_ext`` and the shrunk cones, in numpy."""
    P, N, F, t = c.points_m, c.normals, c.forces_N, c.torsions_Nm
    dist = nearest_distances(mesh, P)
    assert dist.min(axis=1).max() <= 1e-6, dist.min(axis=1)
    np.testing.assert_allclose(np.linalg.norm(N, axis=1), 1.0, atol=1e-9)
    for p, n, d in zip(P, N, dist, strict=True):  # every face within 1e-6 m of the point (an edge has two)
        faces = np.flatnonzero(d <= d.min() + 1e-6)
        angle = np.degrees(np.arccos(np.clip(mesh.face_normals[faces] @ n, -1.0, 1.0)))
        allowed = [normal_deg if normal_deg is not None else smoothing_spread_deg(mesh, f) + 1e-6 for f in faces]
        assert np.any(angle <= allowed), (p, angle, allowed)
    L = length_m(mesh)
    total = np.concatenate([F.sum(axis=0) + w_ext[:3], (np.cross(P, F) + t[:, None] * N).sum(axis=0) + w_ext[3:]])
    scale = np.linalg.norm(w_ext[:3]) + np.linalg.norm(w_ext[3:]) / L
    assert np.linalg.norm(np.concatenate([total[:3], total[3:] / L])) <= 1e-6 * scale, total
    mu = contact["mu"] / contact["safety"]
    gam = contact.get("torsion", 0.0) / contact["safety"] if contact["model"] == "soft" else 0.0
    fn = -np.einsum("ij,ij->i", F, N)
    ft = np.linalg.norm(F + fn[:, None] * N, axis=1)
    assert np.all(fn >= -1e-9), fn
    assert np.all(ft <= mu * fn + 1e-9), (ft, mu * fn)
    assert np.all(np.abs(t) <= gam * fn + 1e-12), (t, gam * fn)


def closure_margin(points: np.ndarray, normals: np.ndarray, contact: dict, L: float, edges: int = 16) -> float:
    """Force closure by the textbook test (Murray, Li and Sastry, prop. 5.3), written for these tests.

    The grasp map (here: the wrenches of the true cones' edges, moments over L)
    must have rank 6, and some internal force (zero net wrench, normal forces
    summing to N) must lie strictly inside every true cone: the largest margin
    ``s`` with ``||f_t|| <= mu f_n - s`` and ``|t| / L <= gamma / L f_n - s``, by
    cvxpy (Clarabel). Returns ``s`` (closed when > 0), or -1 when the rank is short.
    """
    mu, soft = contact["mu"], contact["model"] == "soft"
    gam = contact.get("torsion", 0.0) / L if soft else 0.0
    P, N = np.asarray(points) / L, np.asarray(normals)
    cols = []
    for p, n in zip(P, N, strict=True):
        a = np.eye(3)[int(np.argmin(np.abs(n)))]
        t1 = np.cross(n, a) / np.linalg.norm(np.cross(n, a))
        t2 = np.cross(n, t1)
        for b in 2 * np.pi * np.arange(edges) / edges:
            f = -n + mu * (np.cos(b) * t1 + np.sin(b) * t2)
            for s in (1.0, -1.0) if soft else (0.0,):
                cols.append(np.concatenate([f, np.cross(p, f) + s * gam * n]))
    if np.linalg.matrix_rank(np.array(cols).T, tol=1e-9) < 6:
        return -1.0
    m = len(P)
    f, tau, s = cp.Variable((m, 3)), cp.Variable(m), cp.Variable()
    fn = [-(N[i] @ f[i]) for i in range(m)]
    skew = [np.array([[0.0, -p[2], p[1]], [p[2], 0.0, -p[0]], [-p[1], p[0], 0.0]]) for p in P]
    cons = [sum(f[i] for i in range(m)) == 0, sum(skew[i] @ f[i] + tau[i] * N[i] for i in range(m)) == 0]
    cons += [sum(fn) == m, s <= 1.0]
    for i in range(m):
        cons.append(cp.norm(f[i] + fn[i] * N[i]) <= mu * fn[i] - s)
        cons.append(cp.abs(tau[i]) <= gam * fn[i] - s if soft else tau[i] == 0)
    prob = cp.Problem(cp.Maximize(s), cons)
    prob.solve(solver=cp.CLARABEL)
    assert prob.status == cp.OPTIMAL, prob.status
    return float(s.value)


@functools.cache
def hand(urdf: str) -> tuple[pin.Model, pin.GeometryModel]:
    model = pin.buildModelFromUrdf(urdf)
    return model, pin.buildGeomFromUrdf(model, urdf, pin.GeometryType.COLLISION)


def filled(geometry, step: float = 2.5e-4, most: int = 30000) -> np.ndarray:
    """Points filling a collision primitive (its frame), ``step`` apart (wider for a large one: ``most`` points)."""
    if isinstance(geometry, coal.Box):
        step = max(step, (float(np.prod(geometry.halfSide)) * 8 / most) ** (1 / 3))
    elif isinstance(geometry, coal.Cylinder):
        step = max(step, (math.pi * geometry.radius**2 * 2 * geometry.halfLength / most) ** (1 / 3))
    if isinstance(geometry, coal.Sphere):
        r = geometry.radius
        axis = np.arange(-r, r + step, step)
        P = np.stack(np.meshgrid(axis, axis, axis, indexing="ij"), -1).reshape(-1, 3)
        return P[np.linalg.norm(P, axis=1) <= r]
    if isinstance(geometry, coal.Cylinder):
        r, h = geometry.radius, geometry.halfLength
        ax, az = np.arange(-r, r + step, step), np.arange(-h, h + step, step)
        P = np.stack(np.meshgrid(ax, ax, az, indexing="ij"), -1).reshape(-1, 3)
        return P[np.hypot(P[:, 0], P[:, 1]) <= r]
    h = np.asarray(geometry.halfSide)
    return np.stack(
        np.meshgrid(*(np.linspace(-a, a, math.ceil(2 * a / step) + 1) for a in h), indexing="ij"), -1
    ).reshape(-1, 3)


def verify_postures(js: dict, mesh: trimesh.Trimesh) -> None:
    """Every posture of a result file: fingertip spheres on their contacts, the hand clear of the mesh.

    Pinocchio places the URDF's collision geometry at the base pose and joints of
    the file; coal measures each geometry against a BVH of the mesh (negative:
    through the surface). A geometry that reaches through the surface is filled
    with points whose depth trimesh measures (coal's depth is a triangle's, which
    a body deep inside can pass unseen), and one that does not must lie outside.
    The hand may enter 0.2 mm, a fingertip's own link 0.5 mm within 5 mm of its contact.
    """
    assert js["postures"]
    g = js["problem"]["gripper"]
    assert Path(g["urdf"]).read_text() == PAPER_URDF.read_text()  # the paper's hand, as bundled
    model, geom = hand(g["urdf"])
    obj = bvh(mesh)
    tips = [t if isinstance(t, dict) else {"frame": t} for t in g["fingertips"]]
    for post in js["postures"]:
        q = pin.neutral(model)
        for name, v in post["joints"].items():
            q[model.joints[model.getJointId(name)].idx_q] = v
        assert np.all(q >= model.lowerPositionLimit - 1e-9) and np.all(q <= model.upperPositionLimit + 1e-9)
        data, gdata = model.createData(), pin.GeometryData(geom)
        pin.framesForwardKinematics(model, data, q)
        pin.updateGeometryPlacements(model, data, geom, gdata)
        T = np.asarray(post["base_transform"])
        world = pin.SE3(T[:3, :3], T[:3, 3])
        near: dict[int, np.ndarray] = {}
        for i, tip in enumerate(tips):
            assert tip.get("radius") == TIP_RADIUS_M
            fid = model.getFrameId(tip["frame"])
            c = js["contacts"][post["assignment"][i]]
            p, n = np.asarray(c["point"]), np.asarray(c["normal"])
            centre = (world * data.oMf[fid]).translation
            assert np.linalg.norm(centre - (p + TIP_RADIUS_M * n)) <= 1e-6
            near[model.frames[fid].parentJoint] = p
        for k, go in enumerate(geom.geometryObjects):
            M = world * gdata.oMg[k]
            req, res = coal.DistanceRequest(), coal.DistanceResult()
            req.enable_signed_distance = True
            d = coal.distance(
                go.geometry, coal.Transform3s(M.rotation, M.translation), obj, coal.Transform3s(), req, res
            )
            contact = near.get(go.parentJoint)
            if d > 0.0:
                assert inside_depth(mesh, M.translation)[0] < 0.0, go.name  # not wholly inside
                continue
            pts = filled(go.geometry) @ M.rotation.T + M.translation
            depth = np.maximum(inside_depth(mesh, pts), 0.0)
            allowed = np.full(len(pts), HAND_DEPTH_M)
            if contact is not None:
                allowed[np.linalg.norm(pts - contact, axis=1) <= TIP_NEAR_M] = TIP_DEPTH_M
            worst = int(np.argmax(depth - allowed))
            assert depth[worst] <= allowed[worst] + 1e-9, (go.name, depth[worst], -d)
            if contact is None:
                assert -d <= HAND_DEPTH_M + 1e-9, (go.name, d)
            else:
                p1 = np.asarray(res.getNearestPoint1())
                limit = TIP_DEPTH_M if np.linalg.norm(p1 - contact) <= TIP_NEAR_M else HAND_DEPTH_M
                assert -d <= limit + 1e-9, (go.name, d)


# -- the solves, once each ----------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def solver() -> GraspSolver:
    return GraspSolver()


@pytest.fixture(scope="module")
def icosphere() -> trimesh.Trimesh:
    mesh = trimesh.creation.icosphere(subdivisions=4, radius=0.05)
    assert len(mesh.vertices) >= 2562
    return mesh


@pytest.fixture(scope="module")
def ico_shape(icosphere) -> MeshShape:
    return mesh_from_trimesh(icosphere, mass_kg=PAPER_MASS_KG, com_m=[0.0, 0.0, 0.0], source="icosphere")


@pytest.fixture(scope="module")
def ico_results(solver, ico_shape):
    """Both case studies on the icosphere (stage 1)."""
    return {
        name: solver.solve(dataclasses.replace(case_study(name, posture=False), object=ico_shape))
        for name in CASE_OBJECTIVES
    }


def example_problem(name: str, posture: bool, scale: float | None = None) -> Problem:
    data = tomllib.loads((EXAMPLES / f"{name}.toml").read_text())
    data["solve"]["posture"] = posture
    if scale is not None:
        del data["object"]["units"]
        data["object"]["scale"] = scale
    return Problem.from_dict(data, base_dir=EXAMPLES)


#: name -> (example, scale or None for the file's units)
EXAMPLE_CASES = {"mug": ("mug", None), "torus": ("torus", TORUS_SCALE)}
#: the examples also solved with the paper's hand (the mug's two-stage search costs half a minute: its stage-1
#: contacts are out of the hand's reach and the coupled fallback finds the grasp; tests/test_hand_grasps.py and
#: benchmarks/wild_meshes.py cover that path)
TWO_STAGE = ("torus",)


@pytest.fixture(scope="module")
def example_results(solver):
    """The mug and the (scaled) torus, stage 1 alone (and, for TWO_STAGE, with the paper's hand): name -> results."""
    out = {}
    for name, (example, scale) in EXAMPLE_CASES.items():
        postures = (False, True) if name in TWO_STAGE else (False,)
        out[name] = tuple(solver.solve(example_problem(example, posture, scale)) for posture in postures)
    return out


# -- 1. an icosphere behaves as the sphere ------------------------------------------------------------------
@pytest.mark.parametrize("name", CASE_OBJECTIVES)
def test_icosphere_objective_is_the_spheres(ico_results, name):
    """2562 vertices, 0.16 mm inside the sphere at its faces' centres: the objective within 0.5 %."""
    res = ico_results[name]
    assert res.status == "success", res.message
    assert res.contacts.objective == pytest.approx(CASE_OBJECTIVES[name], rel=5e-3)


@pytest.mark.parametrize("name", CASE_OBJECTIVES)
def test_icosphere_contacts_verify_against_the_mesh(ico_results, icosphere, name):
    """On the mesh (trimesh), its face normals within 3 degrees, equilibrium and cones in numpy."""
    res = ico_results[name]
    w = expected_wrench(PAPER_MASS_KG, np.zeros(3), CASE_FORCES[name])
    np.testing.assert_allclose(res.external_wrench, w, atol=1e-12)
    verify_contacts(res.contacts, icosphere, w, SOFT, 3.0)
    assert np.linalg.norm(res.contacts.points_m[0] - res.contacts.points_m[1]) >= 0.01 - 1e-9


@pytest.mark.parametrize("name", CASE_OBJECTIVES)
def test_icosphere_grasps_are_force_closure_by_an_independent_test(ico_results, icosphere, name):
    """Rank 6 and a strictly interior internal force (cvxpy), with the returned normals and the mesh's faces'."""
    c = ico_results[name].contacts
    L = length_m(icosphere)
    assert closure_margin(c.points_m, c.normals, SOFT, L) > 1e-3
    _, _, tri = trimesh.proximity.closest_point(icosphere, c.points_m)
    assert closure_margin(c.points_m, icosphere.face_normals[tri], SOFT, L) > 1e-3


# -- 2. a box mesh is the box -------------------------------------------------------------------------------
BOX_SIZE, BOX_MASS = [0.06, 0.08, 0.1], 0.4
BOX_TASK = {"force": [0.5, 0.0, 0.0]}
BOX_CASES = {"soft_2": (SOFT, 2), "hard_3": (HARD, 3)}


@pytest.fixture(scope="module")
def box_results(solver):
    """name -> (primitive box, box mesh), the same mass, task and contact model."""
    out = {}
    mesh = trimesh.creation.box(extents=BOX_SIZE)
    for name, (contact, n) in BOX_CASES.items():
        prim = Problem.from_dict(
            {
                "object": {"shape": "box", "size": BOX_SIZE, "mass": BOX_MASS},
                "task": BOX_TASK,
                "contact": contact,
                # the least forces: with a squeeze margin the forces depend on where in a face's set of
                # equally good points stage 1 stops, so the two would not be comparable
                "solve": {"contacts": n, "posture": False, "min_normal_force": 0.0},
            }
        )
        shape = mesh_from_trimesh(mesh, mass_kg=BOX_MASS, source="box")
        out[name] = (solver.solve(prim), solver.solve(dataclasses.replace(prim, object=shape)))
    return out


@pytest.mark.parametrize("name", BOX_CASES)
def test_box_mesh_gives_the_primitive_boxs_objective(box_results, name):
    """12 triangles: contacts hop across the faces' diagonals to the box's optimum (0.1 %); verified on the mesh."""
    prim, mesh_res = box_results[name]
    assert prim.status == "success" and mesh_res.status == "success", (prim.message, mesh_res.message)
    assert mesh_res.contacts.objective == pytest.approx(prim.contacts.objective, rel=1e-3)
    contact, n = BOX_CASES[name]
    assert mesh_res.contacts.n_contacts == n
    w = expected_wrench(BOX_MASS, np.zeros(3), BOX_TASK["force"])
    verify_contacts(mesh_res.contacts, trimesh.creation.box(extents=BOX_SIZE), w, contact, normal_deg=1e-4)


# -- 3. placement: position, rpy and com --------------------------------------------------------------------
CYLINDER = {"shape": "cylinder", "radius": 0.03, "height": 0.1, "mass": 0.3}
LYING_RPY = [math.pi / 2, 0.3, 0.2]
CYL_FORCE = np.array([1.0, 0.5, 0.0])
#: box offsets: every face within 1.2 L (L = 0.05 m) of the origin, and the top face 1.6 L from it
BOX_NEAR, BOX_FAR = [0.008, -0.006, 0.005], [0.02, -0.01, 0.03]


def _stage1(obj: dict, task: dict) -> Problem:
    """Stage 1 alone, least forces (with a squeeze margin the forces depend on where among equally good
    points stage 1 stops, so placed and centred objects would not compare)."""
    solve = {"posture": False, "min_normal_force": 0.0}
    return Problem.from_dict({"object": obj, "task": task, "contact": SOFT, "solve": solve})


def test_lying_cylinder_is_the_upright_one_under_turned_gravity(solver):
    """Cylinder at ``rpy`` under g and F = the upright cylinder under R^T g and R^T F: the same objective
    (rel 1e-6), and its contacts are the upright ones turned by R."""
    R = rotation_rpy(LYING_RPY)
    lying = solver.solve(_stage1({**CYLINDER, "rpy": LYING_RPY}, {"force": CYL_FORCE.tolist()}))
    upright = solver.solve(_stage1(CYLINDER, {"force": (R.T @ CYL_FORCE).tolist(), "gravity": (R.T @ G).tolist()}))
    assert lying.status == "success" and upright.status == "success", (lying.message, upright.message)
    assert lying.contacts.objective == pytest.approx(upright.contacts.objective, rel=1e-6)
    np.testing.assert_allclose(lying.contacts.points_m, upright.contacts.points_m @ R.T, atol=1e-6)
    np.testing.assert_allclose(lying.external_wrench, expected_wrench(0.3, np.zeros(3), CYL_FORCE), atol=1e-12)


@pytest.mark.parametrize("kind", ["primitive", "mesh"])
@pytest.mark.parametrize("offset", [BOX_NEAR, BOX_FAR], ids=["near", "far"])
def test_moved_box_with_its_com_moved_alike_is_the_centred_box(solver, box_results, kind, offset):
    """A box (primitive, or mesh placed by ``position_m``) at ``position = com = d``: the centred box's objective
    (rel 1e-6; the top contact carries no force, so where it sits is not unique), verified on the moved mesh,
    and the load's moment ``d x (F + m g)`` about the object frame's origin. ``far`` puts the top face 1.6 L
    from the origin."""
    centred = box_results["soft_2"][0 if kind == "primitive" else 1]
    if kind == "primitive":
        obj = {"shape": "box", "size": BOX_SIZE, "mass": BOX_MASS, "position": offset, "com": offset}
        moved = solver.solve(_stage1(obj, BOX_TASK))
    else:
        shape = mesh_from_trimesh(
            trimesh.creation.box(extents=BOX_SIZE), mass_kg=BOX_MASS, com_m=offset, source="box", position_m=offset
        )
        moved = solver.solve(dataclasses.replace(centred.problem, object=shape))
    w = expected_wrench(BOX_MASS, offset, BOX_TASK["force"])
    np.testing.assert_allclose(moved.external_wrench, w, atol=1e-12)
    assert centred.status == "success", centred.message
    assert moved.status == "success", moved.message
    assert moved.contacts.objective == pytest.approx(centred.contacts.objective, rel=1e-6)
    box = trimesh.creation.box(extents=BOX_SIZE)
    box.apply_translation(offset)
    verify_contacts(moved.contacts, box, w, SOFT, normal_deg=1e-4)


# -- 4. the example meshes with the paper's hand ------------------------------------------------------------
def _example_truth(name: str) -> tuple[trimesh.Trimesh, np.ndarray, dict]:
    """The example's mesh in metres, its load about the origin (trimesh's mass and centre of mass from the
    problem file's numbers) and its ``[contact]`` table."""
    example, scale = EXAMPLE_CASES[name]
    mesh = example_mesh(example, 1e-3 if scale is None else scale)
    data = tomllib.loads((EXAMPLES / f"{example}.toml").read_text())
    obj = data["object"]
    mass = obj["mass"] if "mass" in obj else obj["density"] * mesh.volume
    return (
        mesh,
        expected_wrench(mass, mesh.center_mass, data["task"]["force"], data["task"]["gravity"]),
        data["contact"],
    )


@pytest.mark.parametrize("name", EXAMPLE_CASES)
def test_example_mesh_stage1_grasp_verifies_and_is_force_closure(example_results, name):
    """Stage 1 alone: on the mesh, equilibrium against the load at trimesh's centre of mass, cones, closure."""
    mesh, w, contact = _example_truth(name)
    res = example_results[name][0]
    assert res.status == "success", res.message
    np.testing.assert_allclose(res.external_wrench, w, rtol=1e-6, atol=1e-9)
    verify_contacts(res.contacts, mesh, w, contact, None)
    assert closure_margin(res.contacts.points_m, res.contacts.normals, contact, length_m(mesh)) > 1e-3


@pytest.mark.parametrize("name", TWO_STAGE)
def test_example_mesh_two_stage_grasp_clears_the_mesh(example_results, name):
    """With the paper's hand: its contacts verify as stage 1's, and every posture (read from the result JSON)
    puts the tip spheres on the contacts and keeps the URDF's collision geometry out of the mesh (coal)."""
    mesh, w, contact = _example_truth(name)
    res = example_results[name][1]
    assert res.status == "success", res.message
    verify_contacts(res.contacts, mesh, w, contact, None)
    assert closure_margin(res.contacts.points_m, res.contacts.normals, contact, length_m(mesh)) > 1e-3
    verify_postures(json.loads(res.to_json()), mesh)


# -- 5. inside is inside --------------------------------------------------------------------------------------
def test_a_sphere_inside_the_mesh_is_inside(icosphere, ico_shape):
    """coal's plain distance sees a mesh's surface only (a 2 mm sphere at the centre reads 47.8 mm away);
    the signed distance reads the centre 50 mm inside (49.84 mm to the faces' planes)."""
    req, res = coal.DistanceRequest(), coal.DistanceResult()
    d = coal.distance(bvh(icosphere), coal.Transform3s(), coal.Sphere(0.002), coal.Transform3s(), req, res)
    assert d == pytest.approx(0.0498 - 0.002, abs=2e-4)
    assert ico_shape.signed_distance(np.zeros((1, 3)))[0] == pytest.approx(-0.05, abs=3e-4)
    assert ico_shape.signed_distance(np.zeros((1, 3)))[0] == pytest.approx(-inside_depth(icosphere, np.zeros(3))[0])


@pytest.mark.parametrize("name", ["icosphere", "torus", "mug"])
def test_signed_distance_agrees_with_trimesh(icosphere, name, rng):
    """400 random points in the bounding box (grown 20 %): the sign (trimesh's, by ray tests) and the value
    (the least distance to every triangle, brute force: trimesh's own closest points are 3e-8 m off at times)."""
    mesh = icosphere if name == "icosphere" else example_mesh(name)
    shape = mesh_from_trimesh(mesh, mass_kg=1.0, source=name)
    lo, hi = mesh.bounds
    P = rng.uniform(lo - 0.2 * (hi - lo), hi + 0.2 * (hi - lo), (400, 3))
    ref = -inside_depth(mesh, P)
    ours = shape.signed_distance(P)
    keep = np.abs(ref) > 1e-6
    assert keep.sum() > 390 and (ref[keep] < 0).sum() > 20
    np.testing.assert_array_equal(np.sign(ours[keep]), np.sign(ref[keep]))
    np.testing.assert_allclose(np.abs(ours), nearest_distances(mesh, P).min(axis=1), rtol=0, atol=1e-12)


# -- 6. bad meshes ------------------------------------------------------------------------------------------
def _obj(V, F) -> str:
    return "".join(f"v {x} {y} {z}\n" for x, y, z in V) + "".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in F)


def _flat() -> str:
    """An octahedron pressed flat: closed (every edge in two faces), no face degenerate, zero volume."""
    V = [(1, 0, 0), (0, 1, 0), (-1, 0, 0), (0, -1, 0), (0.3, 0.1, 0), (-0.3, -0.1, 0)]
    F = [(0, 1, 4), (1, 2, 4), (2, 3, 4), (3, 0, 4), (1, 0, 5), (2, 1, 5), (3, 2, 5), (0, 3, 5)]
    return _obj(V, F)


def _open_box() -> str:
    """A box with its top face (16 triangles) taken away: too big a hole for trimesh to fill."""
    b = trimesh.creation.box(extents=[0.05, 0.05, 0.05]).subdivide().subdivide()
    return _obj(b.vertices, b.faces[b.triangles_center[:, 2] < 0.0249])


TETRA_NAN = _obj([("nan", 0, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1)], [(0, 2, 1), (0, 1, 3), (0, 3, 2), (1, 2, 3)])
#: name -> (file name, file contents or None, [object] keys besides shape and file, words the message must hold)
BAD_MESHES = {
    "missing_file": ("nope.stl", None, {"mass": 0.1}, ["not found", "nope.stl"]),
    "garbage_bytes": ("garbage.stl", bytes(range(256)) * 12, {"mass": 0.1}, ["garbage.stl"]),
    "nan_vertex": ("tetra.obj", TETRA_NAN, {"mass": 0.1}, ["nan"]),
    "zero_volume": ("flat.obj", _flat(), {"mass": 0.1}, ["zero volume"]),
    "open_with_density": ("open.obj", _open_box(), {"density": 500.0}, ["not a closed surface", "density"]),
    "scale_zero": ("box.obj", None, {"mass": 0.1, "scale": 0}, ["object.scale"]),
    "scale_negative": ("box.obj", None, {"mass": 0.1, "scale": -1}, ["object.scale"]),
    "mass_and_density": ("box.obj", None, {"mass": 0.1, "density": 500.0}, ["mass", "density"]),
}


@pytest.mark.filterwarnings("ignore:invalid value encountered in divide:RuntimeWarning")  # trimesh, zero volume
@pytest.mark.parametrize("name", BAD_MESHES)
def test_bad_mesh_exits_2_with_one_line(tmp_path, capsys, name):
    """``graspopt solve`` on each bad mesh: exit 2, one stderr line naming the problem, no result file."""
    file, text, keys, words = BAD_MESHES[name]
    path = tmp_path / file
    if isinstance(text, bytes):
        path.write_bytes(text)
    elif text is not None:
        path.write_text(text)
    elif file == "box.obj":
        b = trimesh.creation.box(extents=[0.05, 0.05, 0.05])
        path.write_text(_obj(b.vertices, b.faces))
    lines = [f'file = "{file}"'] + [f"{k} = {json.dumps(v)}" for k, v in keys.items()]
    problem = tmp_path / "problem.toml"
    problem.write_text('[object]\nshape = "mesh"\n' + "\n".join(lines) + "\n[solve]\nposture = false\n")
    out = tmp_path / "r.json"
    code = main(["solve", str(problem), "--json", str(out), "-q"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and err[0].startswith("graspopt: error:"), err
    assert not out.exists()
    missing = [w for w in words if w.lower() not in err[0].lower()]
    assert not missing, err[0]


def test_the_command_itself_says_one_line(tmp_path):
    """``python -m graspopt.cli solve`` in its own process on a missing mesh: exit 2, stdout empty, one stderr
    line naming the file, no traceback."""
    problem = tmp_path / "problem.toml"
    problem.write_text('[object]\nshape = "mesh"\nfile = "meshes/nope.stl"\nmass = 0.1\n[solve]\nposture = false\n')
    r = subprocess.run(
        [sys.executable, "-m", "graspopt.cli", "solve", str(problem)], capture_output=True, text=True, timeout=120
    )
    assert r.returncode == 2 and r.stdout == "", r
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("graspopt: error:") and "nope.stl" in lines[0], r.stderr
    assert str(tmp_path / "meshes" / "nope.stl") in lines[0]  # resolved against the problem file's folder


def test_nan_vertex_through_trimesh_is_named():
    """The same NaN vertex handed over as a trimesh mesh (not read from a file) is named as such."""
    mesh = trimesh.Trimesh(
        [[np.nan, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]], process=False
    )
    with pytest.raises(ProblemError, match="NaN"):
        mesh_from_trimesh(mesh, mass_kg=0.1)


# -- 7. the result file ----------------------------------------------------------------------------------------
def _same(back: GraspResult, res: GraspResult) -> None:
    a, b = res.contacts, back.contacts
    for name in ("points_m", "normals", "forces_N", "torsions_Nm", "patches"):
        np.testing.assert_array_equal(getattr(b, name), getattr(a, name), err_msg=name)
    assert b.objective == a.objective
    assert [p.q.tolist() for p in back.postures] == [p.q.tolist() for p in res.postures]
    assert back.to_dict() == res.to_dict()


def test_mesh_file_result_round_trips_through_json(example_results, tmp_path):
    """The torus with the hand: ``from_json`` of the parsed text and of the file gives the same contacts,
    objective, postures and file (the mesh read again from the path the file names)."""
    res = example_results["torus"][1]
    text = res.to_json()
    path = tmp_path / "r.json"
    path.write_text(text)
    for back in (GraspResult.from_json(json.loads(text)), GraspResult.from_json(path)):
        _same(back, res)
        assert back.problem.object.n_faces == res.problem.object.n_faces


def test_mesh_made_in_code_result_round_trips_through_json(ico_results):
    """A mesh handed over as a trimesh mesh (no file): its result file reads back the same."""
    res = ico_results["case1_force_and_weight"]
    d = json.loads(res.to_json())
    back = GraspResult.from_json(d)
    _same(back, res)


def test_widest_support_picks_spread_vertices_first_and_no_vertex_twice(rng):
    """On a capsule's 1026 hull vertices: the first 16 picks already keep the support within 8 mm of the hull's
    along every direction, all 64 within 2 mm (random directions, trimesh's vertices); a flat square keeps its
    four corners."""
    import trimesh

    from graspopt.objects.mesh import hull_vertices, widest_support

    V = np.asarray(trimesh.creation.capsule(height=0.05, radius=0.02, count=[32, 32]).vertices)
    H = hull_vertices(V)
    order = widest_support(H, 64)
    assert len(order) == len(set(order.tolist())) == 64
    U = rng.normal(size=(5000, 3))
    U /= np.linalg.norm(U, axis=1)[:, None]
    least = (U @ V.T).min(axis=1)
    for k, bound in ((16, 8e-3), (64, 2e-3)):
        miss = (U @ H[order[:k]].T).min(axis=1) - least
        assert miss.min() >= -1e-12 and miss.max() <= bound
    square = np.array([[0.0, 0.0, 0.0], [0.03, 0.0, 0.0], [0.03, 0.03, 0.0], [0.0, 0.03, 0.0], [0.015, 0.015, 0.0]])
    assert sorted(map(tuple, hull_vertices(square).tolist())) == sorted(map(tuple, square[:4].tolist()))
