"""Declared points with a normal cone: a claw whose fingers have one joint each (pybullet_data's R2D2 gripper).

R2D2's gripper closes two fingers of one revolute joint each; each ends in a
rubber pad (``l_finger_tip.stl``) flat at ``y = -11 mm`` of its link (the right
finger's turned about x, its pad at ``y = +20.8 mm``) from ``x = 88.3`` to 121 mm.
The pads are parallel at one opening only, so on a box of another width a pad
touches tilted, with its proximal rim: the declared points there, with the
default cone of a finger of fewer than 3 joints. The checks here are the mesh
files themselves (trimesh) placed by Pinocchio, not graspopt's checks.
"""

from __future__ import annotations

import json
import math
import os

import numpy as np
import pinocchio as pin
import pybullet_data
import pytest
import trimesh

from graspopt import GraspResult, GraspSolver, Problem, ProblemError
from graspopt.cli import main
from graspopt.hands.gripper import Gripper
from graspopt.model.hand import DEFAULT_POINT_CONE_DEG, FingertipSpec
from graspopt.results.verify import ResultRefused
from graspopt.stage2.hand_rows import PLANE_FAR_M, PLANE_REACH_M, plane_rows, tilt_limits_rad
from graspopt.stage2.posture import flat_note

R2D2 = os.path.join(pybullet_data.getDataPath(), "r2d2.urdf")
#: the pads' proximal rim and their middle, along the link's x [m]
RIM_X_M, MIDDLE_X_M = 0.0885, 0.105


def _tips(x_m: float = RIM_X_M, sign: float = 1.0) -> list[dict]:
    return [
        {"link": "left_tip", "point": [x_m, -0.011, 0.0], "normal": [0.0, -sign, 0.0]},
        {"link": "right_tip", "point": [x_m, 0.0208, 0.0], "normal": [0.0, sign, 0.0]},
    ]


def _problem(width_m: float = 0.03, tips: list[dict] | None = None) -> Problem:
    return Problem.from_dict({
        "object": {"shape": "box", "size": [width_m, width_m, width_m], "mass": 0.1},
        "task": {"gravity": [0.0, 0.0, -9.81]},
        "contact": {"model": "soft", "mu": 0.8, "torsion": 0.005},
        "gripper": {"urdf": R2D2, "root_link": "gripper_pole", "fingertips": tips or _tips()},
        "solve": {"contacts": 2, "posture": True},
    })  # fmt: skip


def test_a_declared_point_states_its_cone_and_bad_cones_are_named():
    tip = FingertipSpec.parse("t", {"link": "a", "point": [0, 0, 0.01], "normal": [0, 1, 0], "cone": 12.5})
    assert tip.kind == "point" and tip.cone_deg == 12.5
    assert FingertipSpec.parse("t", tip.to_value()) == tip
    for bad in (
        {"normal": [0, 1, 0], "cone": 61},  # wider than MAX_POINT_CONE_DEG
        {"normal": [0, 1, 0], "cone": -1},
        {"normal": [0, 1, 0], "cone": True},
        {"normal": [0, 1, 0], "size": [0.01, 0.01], "cone": 5},  # a pad's normal is exact
        {"radius": 0.01, "cone": 5},  # a sphere has no declared normal
        {"cone": 5},
    ):
        with pytest.raises(ProblemError, match="cone"):
            FingertipSpec.parse("t", {"link": "a", **bad})


def test_a_one_joint_finger_s_point_gets_the_default_cone_unless_it_states_one():
    g = Gripper.from_spec(_problem().gripper)
    assert [len(j) for j in g.finger_joints] == [1, 1]
    np.testing.assert_allclose(np.degrees(g.tip_cones_rad), [DEFAULT_POINT_CONE_DEG] * 2)
    tips = _tips()
    tips[1] = {**tips[1], "cone": 0.0}
    np.testing.assert_allclose(Gripper.from_spec(_problem(tips=tips).gripper).tip_cones_rad, [math.radians(20.0), 0.0])


def _link_mesh(g: Gripper, base_T: np.ndarray, q: np.ndarray, tip: int) -> trimesh.Trimesh:
    """A fingertip's own link (finger and pad meshes) in the world, from the mesh files and Pinocchio."""
    g.pin_forward(q)
    gdata = pin.GeometryData(g.geometry)
    pin.updateGeometryPlacements(g.model, g.data, g.geometry, gdata)
    joint = g.model.frames[g.tip_ids[tip]].parentJoint
    out = []
    for k, obj in enumerate(g.geometry.geometryObjects):
        if obj.parentJoint == joint:
            mesh = trimesh.load(obj.meshPath, force="mesh")
            M = gdata.oMg[k]
            V = mesh.vertices * np.asarray(obj.meshScale) @ M.rotation.T + M.translation
            out.append(trimesh.Trimesh(V @ base_T[:3, :3].T + base_T[:3, 3], mesh.faces, process=False))
    return trimesh.util.concatenate(out)


@pytest.fixture(scope="module")
def claw_grasp() -> GraspResult:
    res = GraspSolver().solve(_problem())
    assert res.status == "success", res.message
    return res


def test_the_claw_holds_a_box_with_its_pads_tilted_on_their_rims(claw_grasp):
    res = claw_grasp
    back = GraspResult.from_json(res.to_dict())  # every claim recomputed from the file
    assert back.status == "success"
    g = Gripper.from_spec(res.problem.gripper)
    half = 0.015
    for post in res.postures:
        cs = res.contacts.reordered(post.assignment)
        T = post.base_transform
        n_tips = g.pin_tip_normals(T, post.q)
        angles = [math.degrees(math.acos(float(np.clip(n_tips[i] @ -cs.normals[i], -1, 1)))) for i in (0, 1)]
        assert max(angles) <= DEFAULT_POINT_CONE_DEG + 1e-6  # within the cones
        assert sum(angles) > 2.0  # the pads are parallel at 8 mm apart, not 30: they touch tilted
        for i in (0, 1):
            link = _link_mesh(g, T, post.q, i)
            V = np.asarray(link.vertices)
            depth = np.min(half - np.abs(V), axis=1)  # > 0: inside the box
            near = np.linalg.norm(V - cs.points_m[i], axis=1) <= 0.005
            assert depth[near].max(initial=0.0) <= 5e-4 and depth[~near].max(initial=0.0) <= 2e-4
            on_link = float(trimesh.proximity.closest_point(link, cs.points_m[i][None, :])[1][0])
            assert on_link <= 1e-3  # the contact is on the pad (its rim)


def test_a_tampered_cone_is_refused(claw_grasp):
    d = claw_grasp.to_dict()
    for tip in d["problem"]["gripper"]["fingertips"]:
        tip["cone"] = 0.1
    with pytest.raises(ResultRefused, match="normal"):
        GraspResult.from_json(d)


def test_the_plane_rows_hold_the_link_s_parts_within_reach_above_the_plane():
    """The hull of the whole triangles that reach within 30 mm: its least height is theirs, at most the surface's."""
    import casadi as ca

    g = Gripper.from_spec(_problem().gripper)
    rng = np.random.default_rng(3)
    q = rng.uniform(g.lower, g.upper)
    R_tips = np.asarray(g.kinematics.tip_rotations(np.eye(4), q))
    tips = g.pin_tip_positions(np.eye(4), q)
    normals = rng.normal(size=(3, 2))
    normals /= np.linalg.norm(normals, axis=0)
    rows = np.asarray(plane_rows(g, ca.DM(R_tips), ca.DM(normals))).ravel() * g.size_m
    for i in (0, 1):
        link = _link_mesh(g, np.eye(4), q, i)
        # never above the least height of the surface within the reach (sampled) ...
        S = np.asarray(trimesh.sample.sample_surface_even(link, 20000, seed=1)[0]) - tips[i]
        surface = float((S[np.linalg.norm(S, axis=1) <= PLANE_REACH_M] @ normals[:, i]).min()) + PLANE_FAR_M
        assert rows[i] <= surface + 1e-12
        # ... nor below the least over the whole triangles that reach into it, by more than the soft minimum's
        near = trimesh.triangles.closest_point(link.triangles, np.tile(tips[i], (len(link.faces), 1)))
        whole = np.linalg.norm(near - tips[i], axis=1) <= PLANE_REACH_M
        V = np.asarray(link.vertices)[np.unique(link.faces[whole])] - tips[i]
        exact = float((V @ normals[:, i]).min()) + PLANE_FAR_M
        assert exact - 1e-4 <= rows[i] <= exact + 1e-12


def test_a_point_inside_its_flat_pad_can_barely_tilt_and_the_answer_says_so():
    rim = tilt_limits_rad(Gripper.from_spec(_problem().gripper))
    middle = Gripper.from_spec(_problem(tips=_tips(MIDDLE_X_M)).gripper)
    assert min(rim.values()) > math.radians(10.0)
    assert max(tilt_limits_rad(middle).values()) < math.radians(2.0)
    assert flat_note(Gripper.from_spec(_problem().gripper)) == ""
    assert "inside a flat face" in flat_note(middle) and "left_tip" in flat_note(middle)


@pytest.fixture(scope="module", params=["box", "mesh"])
def edge_grasp(request, tmp_path_factory) -> GraspResult:
    """Mid-pad points on a 40 mm cube: the primitive, or trimesh's box mesh (its support from its hull vertices)."""
    problem = _problem(width_m=0.04, tips=_tips(MIDDLE_X_M))
    if request.param == "mesh":
        path = tmp_path_factory.mktemp("cube") / "cube.stl"
        trimesh.creation.box(extents=[0.04, 0.04, 0.04]).export(path)
        problem = Problem.from_dict({**problem.to_dict(), "object": {"shape": "mesh", "file": str(path), "mass": 0.1}})
    res = GraspSolver().solve(problem)
    assert res.status == "success", res.message
    return res


def test_a_point_inside_its_flat_pad_holds_a_box_with_the_pad_pressing_on_an_edge(edge_grasp):
    """Mid-pad points: a pad that cannot lie flat on the box at its opening presses tilted on the box's edge.

    Checked on the mesh files (trimesh, the pad's surface sampled) placed by Pinocchio: no part of the pad
    enters the box by more than graspopt's tolerances; a tilted pad's contact lies on an edge of the box and its
    force in the friction cone about the pad's own normal (numpy), as well as about the box face's.
    """
    res = edge_grasp
    assert GraspResult.from_json(res.to_dict()).status == "success"  # every claim recomputed from the file
    g = Gripper.from_spec(res.problem.gripper)
    half, mu, tilted = 0.02, res.problem.contact.mu, 0
    for post in res.postures:
        cs = res.contacts.reordered(post.assignment)
        n_tips = g.pin_tip_normals(post.base_transform, post.q)
        for i in (0, 1):
            link = _link_mesh(g, post.base_transform, post.q, i)
            S = np.concatenate([link.vertices, trimesh.sample.sample_surface_even(link, 20000, seed=1)[0]])
            depth = np.min(half - np.abs(S), axis=1)  # > 0: inside the box
            near = np.linalg.norm(S - cs.points_m[i], axis=1) <= 0.005
            assert depth[near].max(initial=0.0) <= 5e-4 and depth[~near].max(initial=0.0) <= 2e-4
            assert float(trimesh.proximity.closest_point(link, cs.points_m[i][None, :])[1][0]) <= 1e-3
            if math.degrees(math.acos(float(np.clip(n_tips[i] @ -cs.normals[i], -1, 1)))) < 2.0:
                continue
            tilted += 1
            assert np.sum(np.abs(np.abs(cs.points_m[i]) - half) <= 1e-6) >= 2  # on an edge of the box
            f = cs.forces_N[i]
            fn = float(f @ n_tips[i])  # the pad pushes along its own normal ...
            assert fn > 0 and np.linalg.norm(f - fn * n_tips[i]) <= mu * fn  # ... within its friction cone
    assert tilted >= 1


@pytest.mark.parametrize(
    ("tips", "says"),
    [
        (_tips(sign=-1.0), "the declared normal of 'left_tip', 'right_tip' points into its own link"),
        (  # 19 mm in front of the left pad: no posture can touch with it
            [{**_tips()[0], "point": [MIDDLE_X_M, -0.03, 0.0]}, _tips()[1]],
            "the point of 'left_tip' (19 mm) lies off its own link's collision geometry",
        ),
        (  # both on the pads' +z sides (0.4 mm off them), normals along +z: parallel at every opening
            [
                {"link": n, "point": [MIDDLE_X_M, y, 0.0095], "normal": [0.0, 0.0, 1.0]}
                for n, y in (("left_tip", 0.0), ("right_tip", 0.0098))
            ],
            "no opening of the hand turns 'left_tip' and 'right_tip' towards each other",
        ),
    ],
)
def test_normals_that_cannot_face_the_object_are_refused_before_solving(tmp_path, capsys, tips, says):
    path = tmp_path / "normals.json"
    path.write_text(json.dumps(_problem(tips=tips).to_dict()))
    assert main(["solve", str(path), "-q"]) == 2
    assert says in capsys.readouterr().err


def test_a_tilted_pad_must_rest_on_an_edge_not_on_a_face(edge_grasp):
    """The edge grasp's posture against a box whose face runs on past the contact: the tilted pad would enter it."""
    from graspopt import Box
    from graspopt.checks.posture import face_cone_problems
    from graspopt.objects.placed import place

    res = edge_grasp
    g = Gripper.from_spec(res.problem.gripper)
    post = res.postures[0]
    cs = res.contacts.reordered(post.assignment)
    T, half = post.base_transform, 0.02
    args = (cs.points_m, cs.normals, cs.forces_N, cs.torsions_Nm, cs.model)
    assert face_cone_problems(g, res.problem.object, T, post.q, *args) == []
    n_tips = g.pin_tip_normals(T, post.q)
    i = max((0, 1), key=lambda k: math.acos(float(np.clip(n_tips[k] @ -cs.normals[k], -1, 1))))  # the tilted pad
    p, n = cs.points_m[i], cs.normals[i]
    across = [k for k in range(3) if abs(abs(p[k]) - half) <= 1e-6 and abs(n[k]) < 0.5]  # the edge's other face
    size, centre = np.full(3, 2 * half), np.zeros(3)
    size[across[0]] = 4 * half
    centre[across[0]] = np.sign(p[across[0]]) * half  # the same face, running on past the edge
    longer = place(Box(size, 0.1), centre)
    said = face_cone_problems(g, longer, T, post.q, *args)
    assert any("does not rest on the object" in s and g.fingertip_names[i] in s for s in said)


def test_on_a_superquadric_the_answer_says_a_mid_pad_point_is_held_flat():
    """A superquadric has no support function in stage 2: the unreachable answer's note says the face stays flat."""
    from graspopt import Box, Superquadric

    middle = Gripper.from_spec(_problem(tips=_tips(MIDDLE_X_M)).gripper)
    assert "on a superquadric stage 2 holds it flat" in flat_note(middle, Superquadric([0.02] * 3, [0.5, 0.5], 0.1))
    assert "touches only an edge or a corner" in flat_note(middle, Box([0.04] * 3, 0.1))
