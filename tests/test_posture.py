"""Stage 2, verified from the result JSON and the URDF alone with Pinocchio.

Every posture a test here gets back goes through :func:`_verify`: fingertips on
their contacts (a sphere tip's centre at ``p + r n``, 1e-6 m), torques equal to
``J(p)^T w`` with each fingertip's Jacobian taken at its contact point (1e-9 N m),
within the URDF's effort limits (when the limits are on), joint limits, and the
hand outside the object (numpy points filling each collision primitive: at most
0.2 mm inside, 0.5 mm for a fingertip's own link within 5 mm of its tip).
"""

from __future__ import annotations

import itertools
import json
import math
import re

import coal
import numpy as np
import pinocchio as pin
import pytest
from scipy.spatial.transform import Rotation

from graspopt import GraspSolver, Problem
from graspopt.hands.two_finger import two_finger_urdf
from graspopt.model.cases import case_study
from graspopt.stage2.posture import PostureSolver, verify_posture

CASE1, CASE2 = "case1_force_and_weight", "case2_weight_only"
PAPER = {
    "object": {"shape": "sphere", "radius": 0.05, "weight": 5.0},
    "contact": {"model": "soft", "mu": 0.9, "torsion": 0.005, "safety": 1.25},
}
BOX = {"object": {"shape": "box", "size": [0.05, 0.04, 0.04], "mass": 0.2}, "task": {"force": [0.5, 0.0, 0.0]}}
#: the effort limits are met to this relative tolerance (IPOPT's constraint tolerance is far below it)
EFFORT_RTOL = 1e-6


@pytest.fixture(scope="module")
def solver() -> GraspSolver:
    return GraspSolver()


@pytest.fixture(scope="module")
def results(case_results, solver):
    """Result JSONs: the case studies (the session's), and a box."""
    out = {"case1": case_results[CASE1][2], "case2": case_results[CASE2][2]}
    out["box"] = json.loads(solver.solve(Problem.from_dict(BOX)).to_json())
    return out


@pytest.fixture(scope="module")
def push_500(case1_pushed_500N):
    """Case 1 with 500 N along +Y: with the torque limits, and with them as a report only (the session's)."""
    limited, free = case1_pushed_500N
    return limited, json.loads(free.to_json())


# -- the independent verifier ------------------------------------------------------------------------------------
def _interior_points(geom, rng, n=2000):
    """Random points inside a coal primitive, in its own frame."""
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


def _sdf(obj, p):
    """Signed distance of world points to the result file's object (sphere or box at the origin)."""
    if obj["shape"] == "sphere":
        return np.linalg.norm(p, axis=1) - obj["radius"]
    q = np.abs(p) - np.asarray(obj["size"]) / 2
    return np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(axis=1), 0.0)


def _frame(tip):
    """A fingertip entry's frame name (a plain name, or a table's ``frame``)."""
    return tip if isinstance(tip, str) else tip["frame"]


def _zyx(yaw, pitch, roll):
    cy, sy, cp, sp, cr, sr = (
        math.cos(yaw),
        math.sin(yaw),
        math.cos(pitch),
        math.sin(pitch),
        math.cos(roll),
        math.sin(roll),
    )
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    return Rz @ Ry @ Rx


def _verify(res, post, rng, limited=None):
    """Check one posture of a result JSON from the JSON and the URDF alone; its torques (Pinocchio).

    ``limited``: the torques must be within ``effort_fraction * effort`` (default: as the problem says).
    """
    prob = res["problem"]
    urdf, tips = prob["gripper"]["urdf"], prob["gripper"]["fingertips"]
    limited = prob["solve"]["torque_limits"] if limited is None else limited
    model = pin.buildModelFromUrdf(urdf)
    data = model.createData()
    geom = pin.buildGeomFromUrdf(model, urdf, pin.GeometryType.COLLISION)
    gdata = pin.GeometryData(geom)
    names = [model.names[j] for j in range(1, model.njoints)]
    T = np.array(post["base_transform"])
    R, t = T[:3, :3], T[:3, 3]
    assert np.allclose(R.T @ R, np.eye(3), atol=1e-12) and np.allclose(T[3], [0, 0, 0, 1])
    assert np.allclose(_zyx(*post["base_zyx"]), R, atol=1e-12) and np.allclose(post["base_position"], t, atol=1e-15)
    q = np.array([post["joints"][n] for n in names])
    assert np.array_equal(q, post["q"])
    assert np.all(q >= model.lowerPositionLimit - 1e-9) and np.all(q <= model.upperPositionLimit + 1e-9)
    pin.computeJointJacobians(model, data, q)
    pin.framesForwardKinematics(model, data, q)
    pin.updateGeometryPlacements(model, data, geom, gdata)
    tau = np.zeros(model.nv)
    for i, tip in enumerate(tips):
        fid = model.getFrameId(_frame(tip))
        radius = 0.0 if isinstance(tip, str) else tip.get("radius", 0.0)
        c = res["contacts"][post["assignment"][i]]
        p, n = np.array(c["point"]), np.array(c["normal"])
        frame_w = R @ data.oMf[fid].translation + t
        assert np.linalg.norm(frame_w - (p + radius * n)) < 1e-6
        J = pin.getFrameJacobian(model, data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        Jv, Jw = R @ J[:3], R @ J[3:]
        Jv = Jv - np.cross(p - frame_w, Jw.T).T  # the contact point's velocity: v + w x (p - frame)
        tau += np.vstack([Jv, Jw]).T @ np.concatenate([c["force"], c["moment"]])
    assert np.abs(np.array([post["torques"][n] for n in names]) - tau).max() < 1e-9
    assert post["max_abs_torque"] == pytest.approx(np.abs(tau).max(), abs=1e-9)  # as the torques themselves
    effort = np.asarray(model.effortLimit)
    assert [post["effort"][n] for n in names] == effort.tolist()
    assert post["max_effort_use"] == pytest.approx(np.max(np.abs(tau) / effort), abs=1e-9 / effort.min())
    if limited:
        assert np.all(np.abs(tau) <= prob["solve"]["effort_fraction"] * effort * (1 + EFFORT_RTOL)), tau
    _verify_clearance(prob, model, data, geom, gdata, T, rng)
    return tau


def _verify_clearance(prob, model, data, geom, gdata, T, rng):
    """Points filling every collision primitive stay outside the object: at most 0.2 mm inside, 0.5 mm for a
    fingertip's own link within 5 mm of its tip (issue 11's rule)."""
    tips = {}
    for tip in prob["gripper"]["fingertips"]:
        f = model.getFrameId(_frame(tip))
        radius = 0.0 if isinstance(tip, str) else tip.get("radius", 0.0)
        tips[model.frames[f].parentJoint] = (data.oMf[f].translation, radius + 0.005)
    worst_other, worst_tip = np.inf, np.inf
    for k, go in enumerate(geom.geometryObjects):
        pts = _interior_points(go.geometry, rng) @ np.array(gdata.oMg[k].rotation).T + gdata.oMg[k].translation
        near = np.zeros(len(pts), bool)
        if go.parentJoint in tips:
            centre, zone = tips[go.parentJoint]
            near = np.linalg.norm(pts - centre, axis=1) <= zone
        d = _sdf(prob["object"], pts @ T[:3, :3].T + T[:3, 3])
        worst_other = min(worst_other, float(d[~near].min(initial=np.inf)))
        worst_tip = min(worst_tip, float(d[near].min(initial=np.inf)))
    assert worst_other >= -2e-4, f"gripper {-worst_other:.2e} m inside the object"
    assert worst_tip >= -5e-4, f"a fingertip's own link {-worst_tip:.2e} m inside the object near its tip"


def _verify_all(res, rng, limited=None):
    assert res["postures"], res["message"]
    return [_verify(res, post, rng, limited) for post in res["postures"]]


# -- the answers --------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["case1", "case2", "box"])
def test_every_posture_verifies_with_pinocchio_from_the_json(results, name, rng):
    res = results[name]
    assert res["status"] == "success", res["message"]
    _verify_all(res, rng)
    for post in res["postures"]:
        assert post["fingertip_error"] < 1e-6 and post["clearance"] >= 0.0
        assert min(post["manipulability"]) >= res["problem"]["solve"]["manipulability_floor"] - 1e-7


@pytest.mark.parametrize("name", ["case1", "case2"])
def test_case_studies_give_two_postures_ranked(results, name):
    posts = results[name]["postures"]
    assert len(posts) >= 2
    assert [p["max_abs_torque"] for p in posts] == sorted(p["max_abs_torque"] for p in posts)


def test_case1_holds_10N_within_the_effort_limits(case_results):
    res, _, js = case_results[CASE1]
    assert res.contacts.objective == pytest.approx(69.4908, abs=5e-5)  # the paper's J* [N^2]
    assert js["postures"][0]["max_effort_use"] < 1.0


def test_500N_along_y_is_unreachable_naming_the_joint_and_its_torque(push_500, rng):
    limited, free = push_500
    assert limited.status == "unreachable" and limited.reason_code == "over_effort", limited.message
    assert limited.postures == []
    named = {
        m["joint"]: (float(m["need"]), float(m["limit"]))
        for m in re.finditer(
            r"joint (?P<joint>\S+) would need (?P<need>[\d.e+-]+) N m > (?P<limit>[\d.e+-]+) N m", limited.message
        )
    }
    assert "finger_1_joint_2" in named and "finger_2_joint_2" in named, limited.message
    # the same contacts with the limits as a report only: the torques, by Pinocchio, at the posture
    # that overloads the hand least
    taus = _verify_all(free, rng, limited=False)
    k = int(
        np.argmin(
            [max(abs(v) / free["postures"][0]["effort"][n] for n, v in p["torques"].items()) for p in free["postures"]]
        )
    )
    names = list(free["postures"][k]["joints"])
    effort = pin.buildModelFromUrdf(free["problem"]["gripper"]["urdf"]).effortLimit
    over = {n for n, v, e in zip(names, taus[k], effort, strict=True) if abs(v) > e}
    assert set(named) == over
    for n, (need, limit) in named.items():
        j = names.index(n)
        assert limit == pytest.approx(effort[j], rel=1e-3) and need > limit
        assert need == pytest.approx(abs(taus[k][j]), rel=1e-3)


def test_torque_limits_off_reports_torques_over_the_effort(push_500, rng):
    _, free = push_500
    assert free["status"] == "success", free["message"]
    for tau, post in zip(_verify_all(free, rng, limited=False), free["postures"], strict=True):
        effort = np.array(list(post["effort"].values()))
        assert np.any(np.abs(tau) > effort)
        assert post["max_effort_use"] > 1.0


def test_a_binding_effort_limit_changes_the_posture(tmp_path, solver, case_results, rng):
    """Joint 3 limited to 1 mN m (it carries about 1.8 mN m at case 1's answer): another posture, at its limit."""
    (tmp_path / "weak.urdf").write_text(two_finger_urdf(effort_Nm=(0.5, 0.5, 0.001), name="weak_hand"))
    tips = [{"frame": f"finger_{k}_tip", "radius": 0.003} for k in (1, 2)]  # the round tips of two_finger_urdf
    gripper = {"urdf": str(tmp_path / "weak.urdf"), "fingertips": tips}
    res = json.loads(
        solver.solve(Problem.from_dict({**PAPER, "gripper": gripper, "task": {"force": [0, 10, 0]}})).to_json()
    )
    assert res["status"] == "success", res["message"]
    unlimited = case_results[CASE1][0].postures[0]
    assert abs(unlimited.torques["finger_1_joint_3"]) > 0.0015  # the premise
    for tau, post in zip(_verify_all(res, rng), res["postures"], strict=True):
        j3 = [list(post["joints"]).index(n) for n in ("finger_1_joint_3", "finger_2_joint_3")]
        assert np.abs(tau[j3]).max() == pytest.approx(0.001, rel=1e-4)
        assert np.abs(tau).max() > unlimited.max_abs_torque


def test_sum_of_squares_objective(solver, case_results, rng):
    res = solver.solve(case_study(CASE2, posture_objective="sum_squares"))
    assert res.status == "success", res.message
    js = json.loads(res.to_json())
    taus = _verify_all(js, rng)
    assert float(np.sum(taus[0] ** 2)) == pytest.approx(res.postures[0].objective, rel=1e-9)
    assert res.postures[0].max_abs_torque >= case_results[CASE2][0].postures[0].max_abs_torque * (1 - 1e-6)


def test_contacts_far_beyond_the_hand_are_unreachable(solver):
    res = solver.solve(Problem.from_dict({"object": {"shape": "sphere", "radius": 0.2, "weight": 5.0}}))
    assert res.status == "unreachable" and res.reason_code == "too_far_apart"
    assert "too large for the hand" in res.message
    assert res.postures == [] and res.contacts is not None


def test_starts_that_cannot_reach_the_contacts_are_ended_as_stalled(solver):
    """The paper's hand cannot reach a cylinder's two cap centres: its starts stall and are ended early."""
    from graspopt.multistart import STALLED

    p = Problem.from_dict({"object": {"shape": "cylinder", "radius": 0.03, "height": 0.08, "mass": 0.3}})
    contacts = solver.contacts.synthesize(p.object, p.task, p.contact, p.solve.stage1).best
    assert np.allclose(np.abs(contacts.points_m[:, 2]), 0.04)  # on the caps
    res = solver.postures.solve(solver.gripper(p.gripper), p.object, contacts, p.solve.stage2)
    assert res.postures == [] and STALLED in res.outcomes
    assert STALLED in res.message  # the reason lists the statuses


def test_stage1_alone_when_posture_is_off(solver):
    res = solver.solve(case_study(CASE1, posture=False))
    assert res.status == "success" and res.postures == []


def test_a_urdf_of_your_own(tmp_path, solver, rng):
    """Any URDF through the problem file: the paper's hand scaled up grasps a bigger sphere."""
    from graspopt import load_problem

    (tmp_path / "big_hand.urdf").write_text(two_finger_urdf(0.06, 0.04, 0.03, link_radius=0.005, name="big_hand"))
    (tmp_path / "p.toml").write_text(
        '[object]\nshape = "sphere"\nradius = 0.09\nweight = 8.0\n'
        '[gripper]\nurdf = "big_hand.urdf"\n'
        'fingertips = [{ frame = "finger_1_tip", radius = 0.005 }, { frame = "finger_2_tip", radius = 0.005 }]\n'
    )
    res = solver.solve(load_problem(tmp_path / "p.toml"))
    assert res.status == "success", res.message
    assert res.problem.gripper.urdf_path == (tmp_path / "big_hand.urdf").resolve()
    _verify_all(json.loads(res.to_json()), rng)


# -- global quality --------------------------------------------------------------------------------------------------
def _random_starts(urdf, tips, obj, targets, G, rng, m, clear_m):
    """``m`` starts ``[t/G, yaw, pitch, roll, q]`` drawn here: random joints, the base fitted rigidly.

    Joint vectors are uniform within the URDF limits, kept when their fingertips are within
    1 cm of the contacts' distance apart; the base turns the fingertip segment onto the contact
    segment, by a uniformly random angle about it, and puts the fingertips' midpoint on the contacts';
    kept when the base's origin is ``clear_m`` outside the object.
    """
    model = pin.buildModelFromUrdf(urdf)
    data = model.createData()
    frames = [model.getFrameId(_frame(t)) for t in tips]
    d_contacts = np.linalg.norm(targets[1] - targets[0])
    b = (targets[1] - targets[0]) / d_contacts
    out = []
    while len(out) < m:
        q = rng.uniform(model.lowerPositionLimit, model.upperPositionLimit)
        pin.framesForwardKinematics(model, data, q)
        B = np.array([data.oMf[f].translation for f in frames])
        if abs(np.linalg.norm(B[1] - B[0]) - d_contacts) > 0.01:
            continue
        a = (B[1] - B[0]) / np.linalg.norm(B[1] - B[0])
        align = Rotation.align_vectors([b], [a])[0]
        Rw = (Rotation.from_rotvec(b * rng.uniform(0, 2 * np.pi)) * align).as_matrix()
        t = targets.mean(axis=0) - Rw @ B.mean(axis=0)
        if _sdf(obj, t[None])[0] < clear_m:  # the palm inside the object
            continue
        out.append(np.concatenate([t / G, Rotation.from_matrix(Rw).as_euler("ZYX"), q]))
    return out


#: random stage-2 starts per assignment of fingertips to contacts (measured with 30: 45 and 51 of 60 verified,
#: none better than the answer)
POSTURE_STARTS = 20


@pytest.mark.parametrize("name", [CASE1, CASE2])
def test_no_random_posture_start_beats_the_answer(case_results, name):
    """Global quality of stage 2: starts drawn here, not by graspopt's seeding, straight into IPOPT."""
    res, gripper, js = case_results[name]
    problem, c, options = res.problem, res.contacts, res.problem.solve.stage2
    assert c.n_contacts == 2
    best = res.postures[0].max_abs_torque
    nlp, _ = PostureSolver().problem(gripper, problem.object, options.objective)
    rng = np.random.default_rng(7)
    better, verified = [], 0
    for perm in itertools.permutations(range(c.n_contacts)):
        order = list(perm)
        hand, obj = js["problem"]["gripper"], js["problem"]["object"]
        radii = np.array([0.0 if isinstance(t, str) else t.get("radius", 0.0) for t in hand["fingertips"]])
        centres = c.points_m[order] + radii[:, None] * c.normals[order]  # where the tip spheres' centres go
        p = nlp.parameters(problem.object, centres, c.wrenches[order], options, c.points_m[order])
        for x0 in _random_starts(hand["urdf"], hand["fingertips"], obj, centres, nlp.G, rng, POSTURE_STARTS, 0.01):
            out = nlp.solver.solve(nlp.start_vector(x0, p), p, nlp.lbx, nlp.ubx)
            if not out.converged:
                continue
            base = np.concatenate([out.x[0:3] * nlp.G, out.x[3:6]])
            post = verify_posture(gripper, problem.object, base, out.x[6 : 6 + gripper.nq], order, c, options)
            if post is None:
                continue
            verified += 1
            if post.max_abs_torque < best * (1 - 1e-4):
                better.append(post.max_abs_torque)
    assert verified >= 5
    assert not better, f"{len(better)} random starts beat {best}: {sorted(better)[:3]}"


def test_the_torque_bound_that_skips_the_over_effort_report_holds(case_results, rng):
    """No posture loads a joint beyond the bound under which stage 2 does not look for over-effort postures."""
    from graspopt.stage2.posture import _torque_bound_Nm

    res, gripper, js = case_results[CASE1]
    bound = _torque_bound_Nm(gripper, res.contacts)
    model = pin.buildModelFromUrdf(js["problem"]["gripper"]["urdf"])
    data = model.createData()
    frames = [model.getFrameId(_frame(t)) for t in js["problem"]["gripper"]["fingertips"]]
    worst = np.zeros(model.nv)
    for _ in range(2000):
        q = rng.uniform(model.lowerPositionLimit, model.upperPositionLimit)
        pin.computeJointJacobians(model, data, q)
        pin.framesForwardKinematics(model, data, q)
        w = res.contacts.wrenches[rng.permutation(2)]
        J = [pin.getFrameJacobian(model, data, f, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED) for f in frames]
        # the base's rotation turns the wrenches; a random one
        R = Rotation.random(random_state=rng).as_matrix()
        tau = sum(Ji.T @ np.concatenate([R @ wi[:3], R @ wi[3:]]) for Ji, wi in zip(J, w, strict=True))
        worst = np.maximum(worst, np.abs(tau))
    assert np.all(worst <= bound)
    assert worst.max() >= 0.4 * bound.max()  # and it is not vacuous
