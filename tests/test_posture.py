"""Stage 2, verified from the result JSON and the URDF alone with Pinocchio."""

from __future__ import annotations

import json

import coal
import numpy as np
import pinocchio as pin
import pytest

from graspopt import GraspSolver, Problem
from graspopt.model.cases import case_study
from graspopt.objects import make_shape

PROBLEMS = {
    "case1": lambda: case_study("case1_force_and_weight"),
    "case2": lambda: case_study("case2_weight_only"),
    "box": lambda: Problem.from_dict(
        {"object": {"shape": "box", "size": [0.05, 0.04, 0.04], "mass": 0.2}, "task": {"force": [0.5, 0.0, 0.0]}}
    ),
}


@pytest.fixture(scope="module")
def solver() -> GraspSolver:
    return GraspSolver()


@pytest.fixture(scope="module")
def results(solver):
    return {name: json.loads(solver.solve(make()).to_json()) for name, make in PROBLEMS.items()}


def _interior_points(geom, rng, n=400):
    """Random points inside a coal primitive, in its own frame (an independent sampler)."""
    if isinstance(geom, coal.Box):
        return rng.uniform(-1, 1, (n, 3)) * np.asarray(geom.halfSide)
    if isinstance(geom, coal.Cylinder):
        r = geom.radius * np.sqrt(rng.uniform(0, 1, n))
        a = rng.uniform(0, 2 * np.pi, n)
        return np.stack([r * np.cos(a), r * np.sin(a), rng.uniform(-geom.halfLength, geom.halfLength, n)], 1)
    if isinstance(geom, coal.Sphere):
        d = rng.standard_normal((n, 3))
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        return d * geom.radius * rng.uniform(0, 1, (n, 1)) ** (1 / 3)
    raise AssertionError(type(geom))


def _check_posture(res, post, rng):
    prob = res["problem"]
    urdf, tips = prob["gripper"]["urdf"], prob["gripper"]["fingertips"]
    model = pin.buildModelFromUrdf(urdf)
    data = model.createData()
    geom = pin.buildGeomFromUrdf(model, urdf, pin.GeometryType.COLLISION)
    gdata = pin.GeometryData(geom)
    T = np.array(post["base_transform"])
    assert np.allclose(T[:3, :3].T @ T[:3, :3], np.eye(3), atol=1e-12) and np.allclose(T[3], [0, 0, 0, 1])
    q = np.array([post["joints"][model.names[j]] for j in range(1, model.njoints)])
    assert np.all(q >= model.lowerPositionLimit - 1e-9) and np.all(q <= model.upperPositionLimit + 1e-9)
    pin.computeJointJacobians(model, data, q)
    pin.framesForwardKinematics(model, data, q)
    pin.updateGeometryPlacements(model, data, geom, gdata)
    R, t = T[:3, :3], T[:3, 3]
    tau = np.zeros(model.nv)
    for i, tip in enumerate(tips):
        fid = model.getFrameId(tip)
        c = res["contacts"][post["assignment"][i]]
        p_world = R @ data.oMf[fid].translation + t
        assert np.linalg.norm(p_world - np.array(c["point"])) < 1e-6
        J = pin.getFrameJacobian(model, data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        Jw = np.vstack([R @ J[:3], R @ J[3:]])
        tau += Jw.T @ np.concatenate([c["force"], c["moment"]])
    reported = np.array([post["torques"][model.names[j]] for j in range(1, model.njoints)])
    assert np.abs(reported - tau).max() < 1e-9
    assert post["max_abs_torque"] == pytest.approx(np.abs(tau).max(), abs=1e-12)
    # clearance: random points inside every collision primitive stay outside the object,
    # except the distal links within the tip exclusion of their fingertip
    obj = dict(prob["object"])
    shape = make_shape(obj.pop("shape"), obj.pop("mass"), **obj)
    tip_pos = {
        model.frames[model.getFrameId(tip)].parentJoint: data.oMf[model.getFrameId(tip)].translation for tip in tips
    }
    worst = np.inf
    for k, go in enumerate(geom.geometryObjects):
        local = _interior_points(go.geometry, rng)
        pts = local @ gdata.oMg[k].rotation.T + gdata.oMg[k].translation
        if go.parentJoint in tip_pos:
            pts = pts[np.linalg.norm(pts - tip_pos[go.parentJoint], axis=1) > 0.0061]
        worst = min(worst, float(shape.signed_distance(pts @ R.T + t).min()))
    assert worst >= 0.0, f"gripper {-worst:.2e} m inside the object"
    assert post["clearance"] >= 0.0


@pytest.mark.parametrize("name", PROBLEMS)
def test_every_posture_verifies_with_pinocchio_from_the_json(results, name, rng):
    res = results[name]
    assert res["status"] == "success", res["message"]
    assert len(res["postures"]) >= 1
    for post in res["postures"]:
        _check_posture(res, post, rng)
        assert post["fingertip_error"] < 1e-6
        assert min(post["manipulability"]) >= res["problem"]["solve"]["manipulability_floor"] - 1e-7


@pytest.mark.parametrize("name", ["case1", "case2"])
def test_case_studies_give_two_postures_ranked(results, name):
    posts = results[name]["postures"]
    assert len(posts) >= 2
    assert [p["max_abs_torque"] for p in posts] == sorted(p["max_abs_torque"] for p in posts)


def test_torques_are_well_within_the_effort_limits(results):
    for name in ("case1", "case2"):
        assert results[name]["postures"][0]["max_abs_torque"] < 0.3


def test_sum_of_squares_objective(solver):
    p = case_study("case2_weight_only", posture_objective="sum_squares")
    res = solver.solve(p)
    assert res.status == "success"
    best_max = solver.solve(case_study("case2_weight_only")).postures[0].max_abs_torque
    ss = res.postures[0]
    assert sum(v**2 for v in ss.torques.values()) == pytest.approx(ss.objective, rel=1e-9)
    assert ss.max_abs_torque >= best_max * (1 - 1e-6)


def test_contacts_far_beyond_the_hand_are_unreachable(solver):
    p = Problem.from_dict({"object": {"shape": "sphere", "radius": 0.2, "weight": 5.0}})
    res = solver.solve(p)
    assert res.status == "unreachable"
    assert "too large for the hand" in res.message
    assert res.postures == [] and res.contacts is not None


def test_stage1_alone_when_posture_is_off(solver):
    p = case_study("case1_force_and_weight", posture=False)
    res = solver.solve(p)
    assert res.status == "success" and res.postures == []


@pytest.mark.parametrize("name", ["case1", "case2"])
def test_no_random_posture_start_beats_the_answer(solver, results, name):
    """Global quality of stage 2: 50 random fitted starts per assignment, straight into IPOPT."""
    import itertools
    import math

    problem = PROBLEMS[name]()
    res = solver.solve(problem)
    best = res.postures[0].max_abs_torque
    gripper = solver.gripper(problem.gripper)
    opts = solver.posture_options(problem)
    nlp, _ = solver.postures.problem(gripper, problem.object, opts.objective)
    c = res.contacts
    wrench = np.concatenate([c.forces_N, c.moments_Nm], axis=1)
    G = nlp.G
    reach = (problem.object.characteristic_length + G) / G * 1.5
    lo = np.concatenate([[-reach] * 3, [-math.pi, -math.pi / 2, -math.pi], gripper.lower])
    hi = np.concatenate([[reach] * 3, [math.pi, math.pi / 2, math.pi], gripper.upper])
    rng = np.random.default_rng(7)
    better, verified = [], 0
    for perm in itertools.permutations(range(c.n_contacts)):
        order = list(perm)
        p = nlp.parameters(
            problem.object, c.points_m[order], wrench[order], opts.clearance_m, opts.manipulability_floor
        )
        seeds = solver.postures._aligned_seeds(gripper, nlp, c.points_m[order], p, lo, hi, rng, 400)
        for x0 in seeds[rng.choice(len(seeds), 50, replace=False)]:
            post, _ = solver.postures._start(gripper, problem.object, nlp, x0, p, order, wrench, c.points_m, opts)
            if post is None:
                continue
            verified += 1
            if post.max_abs_torque < best * (1 - 1e-4):
                better.append(post.max_abs_torque)
    assert verified >= 5
    assert not better, f"{len(better)} random starts beat {best}: {sorted(better)[:3]}"


def test_a_urdf_of_your_own(tmp_path, solver):
    """Any URDF through the problem file: the paper's hand scaled up grasps a bigger sphere."""
    from graspopt.stage2.two_finger import two_finger_urdf

    (tmp_path / "big_hand.urdf").write_text(two_finger_urdf(0.06, 0.04, 0.03, link_radius=0.005, name="big_hand"))
    (tmp_path / "p.toml").write_text(
        '[object]\nshape = "sphere"\nradius = 0.09\nweight = 8.0\n'
        '[gripper]\nurdf = "big_hand.urdf"\nfingertips = ["finger_1_tip", "finger_2_tip"]\n'
    )
    from graspopt import load_problem

    res = solver.solve(load_problem(tmp_path / "p.toml"))
    assert res.status == "success", res.message
    assert res.problem.gripper.urdf_path == (tmp_path / "big_hand.urdf").resolve()
    assert res.postures[0].fingertip_error_m < 1e-6 and res.postures[0].clearance_m >= 0
