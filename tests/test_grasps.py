"""Grasps that start from the hand (graspopt.grasps): antipodal pairs on meshes, many grasps, any seed.

Every grasp is re-verified from its own result file (GraspResult.from_json recomputes each claim), and the
geometry is checked here against numbers the solver did not make: trimesh's box faces and the jaw's opening
from the URDF's joint limits.
"""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from graspopt import GraspSolver, Problem
from graspopt.grasps import antipodal_candidates, pad_candidates
from graspopt.results.grasp import GraspResult

BOX_MM = (31.0, 60.0, 80.0)


@pytest.fixture(scope="module")
def box_stl(tmp_path_factory):
    path = tmp_path_factory.mktemp("box") / "box.stl"
    trimesh.creation.box(extents=np.array(BOX_MM) / 1000).export(path)
    return path


@pytest.fixture(scope="module")
def solver():
    return GraspSolver()


def _problem(path, hand: str, seed: int = 0, grasps: int = 1, **solve) -> Problem:
    return Problem.from_dict(
        {
            "object": {"shape": "mesh", "file": str(path), "mass": 0.2},
            "contact": {"model": "soft", "mu": 0.6, "torsion": 0.005},
            "gripper": {"preset": hand},
            "solve": {"seed": seed, "grasps": grasps, **solve},
        }
    )


def test_pad_pairs_on_a_box_mesh_face_each_other_within_the_jaw(box_stl, solver):
    problem = _problem(box_stl, "panda_hand")
    gripper = solver.gripper(problem.gripper)
    cands = pad_candidates(problem.object, gripper, 0, 0.01, 8)
    assert cands
    for c in cands:
        assert np.allclose(c.normals[0], -c.normals[1], atol=1e-9)  # flat pads: exactly opposite normals
        gap = float(-(c.points_m[1] - c.points_m[0]) @ c.normals[0])
        assert 0.0 < gap <= 0.080  # the Panda's jaw opens 80 mm
        # the 31 mm or the 60 mm faces (the 80 mm ones are beyond the jaw's margin); an STL holds float32
        assert min(abs(gap - 0.031), abs(gap - 0.060)) < 1e-6


@pytest.mark.parametrize("placed", [False, True])
def test_pad_pairs_on_a_cylinder_face_each_other_across_its_side(placed, solver):
    """The caps are 80 mm apart, beyond the jaw's margin: only the side's opposite lines are pairs."""
    obj = {"shape": "cylinder", "radius": 0.024, "height": 0.08, "mass": 0.1}
    if placed:
        obj |= {"position": [0.01, -0.02, 0.03], "rpy": [0.3, -0.5, 1.1]}
    problem = Problem.from_dict({"object": obj, "contact": {"model": "soft", "mu": 0.6, "torsion": 0.005},
                                 "gripper": {"preset": "panda_hand"}})  # fmt: skip
    shape, gripper = problem.object, solver.gripper(problem.gripper)
    cands = pad_candidates(shape, gripper, 0, 0.01, 8)
    assert len(cands) >= 4
    for c in cands:
        assert np.allclose(c.normals[0], -c.normals[1], atol=1e-9)
        assert np.allclose(shape.signed_distance(c.points_m), 0.0, atol=1e-12)
        assert float(-(c.points_m[1] - c.points_m[0]) @ c.normals[0]) == pytest.approx(0.048, abs=1e-9)


def test_antipodal_pairs_lie_in_both_friction_cones(box_stl, solver):
    problem = _problem(box_stl, "two_finger")
    gripper = solver.gripper(problem.gripper)
    cands = antipodal_candidates(problem.object, gripper, 0.6, 0, 0.01, 8)
    assert cands
    for c in cands:
        u = (c.points_m[1] - c.points_m[0]) / np.linalg.norm(c.points_m[1] - c.points_m[0])
        assert -u @ c.normals[0] >= np.cos(np.arctan(0.6)) - 1e-12
        assert u @ c.normals[1] >= np.cos(np.arctan(0.6)) - 1e-12


def test_panda_grasps_a_box_mesh_on_two_parallel_faces(box_stl, solver):
    """Stage 1's least-force contacts lie out of the jaw's reach; the pads' pairs reach."""
    res = solver.solve(_problem(box_stl, "panda_hand", posture_starts=1))
    assert res.status == "success", res.message
    back = GraspResult.from_json(res.to_dict())  # every claim recomputed from the file
    assert back.status == "success"
    P, N = res.contacts.points_m, res.contacts.normals
    assert np.allclose(N[0], -N[1], atol=1e-9)
    gap = float(np.abs((P[1] - P[0]) @ N[0]))
    assert gap <= 0.080 + 1e-9  # within the jaw's opening
    assert np.allclose(np.abs(P @ np.abs(N[0])), np.abs(N[0]) @ np.array(BOX_MM) / 2000, atol=1e-6)  # on faces


def test_the_paper_hand_grasps_the_box_mesh_for_every_seed(box_stl, solver):
    """Seeds 0-2: the same status (success), each grasp verified from its file and on the box's faces."""
    for seed in range(3):
        res = solver.solve(_problem(box_stl, "two_finger", seed))
        assert res.status == "success", (seed, res.message)
        assert GraspResult.from_json(res.to_dict()).status == "success"
        _, dist, _ = trimesh.proximity.closest_point(
            trimesh.creation.box(extents=np.array(BOX_MM) / 1000), res.contacts.points_m
        )
        assert np.all(dist < 1e-6)


def test_k_distinct_grasps_of_the_paper_hand_each_verify(box_stl, solver):
    res = solver.solve(_problem(box_stl, "two_finger", grasps=3))
    assert res.status == "success", res.message
    assert 2 <= len(res.grasps) <= 3
    d = res.to_dict()
    assert len(d["grasps"]) == len(res.grasps) and d["grasp_spread"]["count"] == len(res.grasps)
    objectives = [g.objective for g in res.grasps]
    assert objectives == sorted(objectives)
    back = GraspResult.from_json(d)  # each grasp's equilibrium, cones, posture and clearance recomputed
    assert len(back.grasps) == len(res.grasps)
    for a in range(len(res.grasps)):
        for b in range(a + 1, len(res.grasps)):
            pa, pb = res.grasps[a].contacts.points_m, res.grasps[b].contacts.points_m
            moved = min(np.linalg.norm(pa - pb, axis=1).max(), np.linalg.norm(pa - pb[::-1], axis=1).max())
            Ta, Tb = res.grasps[a].postures[0].base_transform, res.grasps[b].postures[0].base_transform
            assert moved > 1e-3 or np.linalg.norm(Ta[:3, 3] - Tb[:3, 3]) > 1e-3


def test_allegro_grasps_a_cylinder_mesh_with_three_fingertips_on_its_surface(tmp_path, solver):
    """A dexterous hand on a mesh: the palm placed facing the surface, the fingers closed onto it.

    Checked apart from the solver: the contacts on trimesh's surface of the file, the forces' balance of the
    weight in numpy, and each fingertip sphere's centre at ``p + r n`` by Pinocchio on the hand's own URDF.
    """
    import pinocchio as pin

    path = tmp_path / "can.stl"
    can = trimesh.creation.cylinder(radius=0.032, height=0.12, sections=48)
    can.export(path)
    problem = Problem.from_dict(
        {
            "object": {"shape": "mesh", "file": str(path), "mass": 0.1},
            "contact": {"model": "soft", "mu": 0.6, "torsion": 0.005},
            "gripper": {"preset": "allegro_right", "fingers": ["thumb", "index", "middle"]},
            "solve": {"contacts": 3},
        }
    )
    res = solver.solve(problem)
    assert res.status == "success", res.message
    assert res.grasps[0].source in ("hand-first", "coupled")
    assert GraspResult.from_json(res.to_dict()).status == "success"  # every claim recomputed from the file
    P, N, F = res.contacts.points_m, res.contacts.normals, res.contacts.forces_N
    _, dist, _ = trimesh.proximity.closest_point(can, P)
    assert np.all(dist < 1e-6)  # on the file's surface
    weight = np.array([0.0, 0.0, -9.81 * 0.1])
    assert np.allclose(F.sum(axis=0) + weight, 0.0, atol=1e-6)  # the forces hold the weight
    post = res.postures[0]
    model = pin.buildModelFromUrdf(str(problem.gripper.urdf_path))
    data = model.createData()
    q = np.array([post.joints[model.names[j]] for j in range(1, model.njoints)])
    pin.framesForwardKinematics(model, data, q)
    for i, tip in enumerate(problem.gripper.fingertips):
        centre = post.base_transform @ np.append(data.oMf[model.getFrameId(tip.frame)].translation, 1.0)
        k = post.assignment[i]
        assert np.linalg.norm(centre[:3] - (P[k] + tip.radius_m * N[k])) < 1e-5


def test_edge_points_end_a_flat_face_at_its_edges_and_a_curve_has_none():
    """From a box's face point, the nearest points where the face ends are on its edges; a sphere has none."""
    from graspopt import Box, Sphere
    from graspopt.grasps.candidates import edge_points

    box = Box([0.04, 0.06, 0.08], 0.2)
    p, n = np.array([0.005, -0.01, 0.04]), np.array([0.0, 0.0, 1.0])  # on the +z face (patch 4)
    hits = edge_points(box, p, n, 4)
    assert hits, "a box's face ends at its edges"
    first = hits[0]
    q = first.point_m
    assert first.patch == 4 and abs(q[2] - 0.04) <= 1e-12  # still on the face, with its normal
    assert abs(q[0] - 0.02) <= 1e-5  # on its nearest edge, x = +20 mm, 15 mm away ...
    assert first.distance_m == pytest.approx(0.015, abs=0.0015)
    assert abs(first.along[1]) == pytest.approx(1.0)  # ... which runs along y
    assert all(hits[k].distance_m <= hits[k + 1].distance_m for k in range(len(hits) - 1))
    assert edge_points(Sphere(0.03, 0.2), np.array([0.0, 0.0, 0.03]), n, 0) == []


def test_edge_points_on_a_box_mesh_find_its_edges(box_stl):
    from graspopt.grasps.candidates import edge_points

    shape = Problem.from_dict({"object": {"shape": "mesh", "file": str(box_stl), "mass": 0.2}}).object
    half = np.array(BOX_MM) / 2000
    p = np.array([0.0, 0.0, half[2]])
    patch = int(shape.patch_of(p[None])[0])
    hits = edge_points(shape, p, np.array([0.0, 0.0, 1.0]), patch)
    q = hits[0].point_m
    assert np.sum(np.abs(np.abs(q) - half) <= 2e-5) >= 2  # on an edge of the box: two coordinates at its sides
    assert hits[0].distance_m == pytest.approx(half[0], abs=1e-3)  # the nearest: across the 31 mm side
    assert abs(hits[0].along[1]) == pytest.approx(1.0, abs=1e-6)  # along y
