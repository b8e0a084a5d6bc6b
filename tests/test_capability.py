"""Wrench capability against an independent SOCP (cvxpy + SCS) built from the URDF (Pinocchio) and the result JSON."""

from __future__ import annotations

import json
import math
import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from reference import pinocchio_tip_jacobians, reference_capability

from graspopt import GraspSolver, Task
from graspopt.capability import CapabilitySolver
from graspopt.errors import ProblemError
from graspopt.hands.gripper import Gripper
from graspopt.model.cases import case_study

CASES = ["case1_force_and_weight", "case2_weight_only"]
#: force directions (3) and wrench directions (6), normalised in the tests
DIRECTIONS = {
    "+Y": [0, 1, 0],
    "-Y": [0, -1, 0],
    "+Z": [0, 0, 1],
    "-Z": [0, 0, -1],
    "+X": [1, 0, 0],
    "diag": [0.3, -0.5, 0.8],
    "Mx": [0, 0, 0, 1, 0, 0],
    "Mz": [0, 0, 0, 0, 0, 1],
}
#: more directions for the sign test: the 26 cube directions as forces, and the six unit moments
SIGN_DIRECTIONS = [
    np.array([x, y, z, 0, 0, 0], float)
    for x in (-1, 0, 1)
    for y in (-1, 0, 1)
    for z in (-1, 0, 1)
    if (x, y, z) != (0, 0, 0)
] + [np.eye(6)[k] * s for k in range(3, 6) for s in (1, -1)]
#: relative relaxation of the limits in the binding test
RELAX = 1e-4


def unit6(d) -> np.ndarray:
    d = np.asarray(d, float)
    d = np.concatenate([d, np.zeros(6 - len(d))])
    return d / np.linalg.norm(d)


def own_solution_slack(name: str, cap, contacts, js, posture) -> float:
    """The relative slack of a constraint at graspopt's own forces, by numpy and Pinocchio (not by graspopt)."""
    c = js["problem"]["contact"]
    mu, gam = c["mu"] / c["safety"], c["torsion"] / c["safety"]
    words = name.split()
    if words[0] == "joint":
        Js, names, effort = pinocchio_tip_jacobians(js, posture)
        w = np.concatenate([cap.forces_N, cap.torsions_Nm[:, None] * contacts.normals], axis=1)
        tau = sum(Js[tip].T @ w[k] for tip, k in enumerate(posture["assignment"]))
        j = names.index(words[1])
        return float(1.0 - abs(tau[j]) / effort[j])
    k = int(re.search(r"contact (\d+)", name).group(1))
    f, n = cap.forces_N[k], contacts.normals[k]
    fn, scale = -f @ n, max(float(np.linalg.norm(f)), 1e-12)
    if name.startswith("cone"):
        return float(mu * fn - np.linalg.norm(f + fn * n)) / scale
    if name.startswith("torsion"):
        return float(gam * fn - abs(cap.torsions_Nm[k])) / (gam * scale)
    return fn / scale  # loses contact


@pytest.fixture(scope="module")
def solver() -> GraspSolver:
    return GraspSolver()


@pytest.mark.parametrize("name", CASES)
@pytest.mark.parametrize("dname", DIRECTIONS)
def test_capability_equals_the_reference_optimum(case_results, solver, name, dname):
    """alpha at every posture equals the SCS optimum; graspopt's forces hold it (numpy, Pinocchio)."""
    res, gripper, js = case_results[name]
    d = unit6(DIRECTIONS[dname])
    for k, post in enumerate(js["postures"]):
        cap = solver.capability_of(res, d, posture=k)  # w0 = the task's external wrench
        assert cap.status == "success", cap.active
        ref = reference_capability(js, post, d)
        assert ref.status == "optimal"
        assert cap.alpha == pytest.approx(ref.alpha, rel=1e-6, abs=1e-7)
        np.testing.assert_allclose(cap.w0_wrench, js["external_wrench"], atol=0)
        c = res.contacts
        w = np.asarray(js["external_wrench"]) + cap.alpha * d
        m = cap.torsions_Nm[:, None] * c.normals
        resid = np.concatenate([cap.forces_N.sum(0) + w[:3], (np.cross(c.points_m, cap.forces_N) + m).sum(0) + w[3:]])
        assert np.linalg.norm(resid) < 1e-6
        for i in range(c.n_contacts):
            for what in ("cone", "torsion limit"):
                assert own_solution_slack(f"{what} of contact {i}", cap, c, js, post) > -1e-6
        for j in gripper.joint_names:
            assert own_solution_slack(f"joint {j}", cap, c, js, post) > -1e-6


@pytest.mark.parametrize("name", CASES)
@pytest.mark.parametrize("dname", DIRECTIONS)
def test_listed_constraints_bind_and_the_others_do_not(case_results, solver, name, dname):
    """Every listed limit is on its boundary (in the reference and in graspopt's solution); relaxing
    the listed limits raises the reference alpha, relaxing all the others does not."""
    res, gripper, js = case_results[name]
    d, post = unit6(DIRECTIONS[dname]), js["postures"][0]
    cap = solver.capability_of(res, d)
    assert cap.active and cap.limiting == cap.active[0]
    ref = reference_capability(js, post, d)
    for limit in cap.active:
        assert ref.slack(limit) == pytest.approx(0.0, abs=1e-6), limit
        assert own_solution_slack(limit, cap, res.contacts, js, post) == pytest.approx(0.0, abs=1e-6), limit
    every = [f"joint {j}" for j in gripper.joint_names]
    every += [f"{what} of contact {i}" for i in range(res.contacts.n_contacts) for what in ("cone", "torsion limit")]
    others = [c for c in every if c not in cap.active]
    gain_listed = reference_capability(js, post, d, relax=dict.fromkeys(cap.active, 1 + RELAX)).alpha - ref.alpha
    gain_others = reference_capability(js, post, d, relax=dict.fromkeys(others, 1 + RELAX)).alpha - ref.alpha
    # elasticities d(alpha)/alpha per relative relaxation: ~1 when binding, 0 when not (measured <= 3e-4 noise)
    assert gain_listed / ref.alpha / RELAX > 0.1
    assert abs(gain_others) / ref.alpha / RELAX < 1e-2


def test_case2_cannot_be_lifted_beyond_its_weight(case_results, solver):
    """Both case-2 contacts lie below the equator: the fingers cannot pull the sphere down."""
    res, _, js = case_results["case2_weight_only"]
    cap = solver.capability_of(res, [0, 0, 1])
    assert cap.alpha == pytest.approx(5.0, rel=1e-6)
    assert reference_capability(js, js["postures"][0], unit6([0, 0, 1])).alpha == pytest.approx(5.0, rel=1e-6)
    assert "contact" in cap.limiting  # a cone or an unloaded contact: the fingers cannot pull


@pytest.fixture(scope="module")
def near_limit(solver):
    """Case 1 pulled with 95 N along +Y: a posture uses ~99 % of an effort limit."""
    res = solver.solve(case_study("case1_force_and_weight").with_task(Task(force_N=[0.0, 95.0, 0.0])))
    assert res.status == "success", res.message
    return res, json.loads(res.to_json())


def test_capability_is_never_negative_at_a_success_posture(case_results, near_limit, solver):
    """Issue 9: case 1 read with 500 N gave alpha = -437.7 N at a `success` posture. With torque limits in
    stage 2, every returned posture holds the task, so alpha >= 0 along every direction."""
    results = [(r, js) for r, _, js in case_results.values()] + [near_limit]
    for res, js in results:
        assert res.status == "success"
        for k, post in enumerate(js["postures"]):
            assert post["max_effort_use"] <= 1 + 1e-6
            for d in SIGN_DIRECTIONS:
                cap = solver.capability_of(res, d, posture=k)
                assert cap.status == "success", (k, d, cap.solver_status)
                assert cap.alpha >= -1e-6, (k, d, cap.alpha)


def test_capability_near_the_effort_limits_matches_the_reference(near_limit, solver):
    """A posture at ~99 % effort: Clarabel stalled at a 1e-10 gap here (AlmostSolved, once reported as failed)."""
    res, js = near_limit
    assert max(p["max_effort_use"] for p in js["postures"]) > 0.95
    for k, post in enumerate(js["postures"]):
        for dname in ("+Y", "+Z", "+X", "diag"):
            d = unit6(DIRECTIONS[dname])
            cap = solver.capability_of(res, d, posture=k)
            assert cap.status == "success", (k, dname, cap.solver_status)
            assert cap.alpha == pytest.approx(reference_capability(js, post, d).alpha, rel=1e-6, abs=1e-7)


def test_over_effort_posture_has_negative_capability_in_report_only_mode(case1_pushed_500N, solver):
    """The finding's numbers: with torque limits only reported, case 1 with 500 N returns a posture over the
    limits, whose capability along +Y is negative (the reference agrees); with limits on it is unreachable.
    Both solves are the session's (tests/conftest.py)."""
    limited, res = case1_pushed_500N
    assert res.problem.solve.stage2.torque_limits is False and limited.problem.solve.stage2.torque_limits
    np.testing.assert_allclose(res.external_wrench[:3], [0.0, 500.0, -5.0], atol=1e-9)
    assert res.status == "success" and res.postures[0].max_abs_torque > 0.5
    js = json.loads(res.to_json())
    cap = solver.capability_of(res, [0, 1, 0])
    ref = reference_capability(js, js["postures"][0], unit6([0, 1, 0]))
    assert cap.alpha == pytest.approx(ref.alpha, rel=1e-6) and cap.alpha < -100
    assert limited.status == "unreachable"


# -- capability synthesis (task.maximize_force) --------------------------------------------------------------------


@pytest.fixture(scope="module")
def coupled(case2_maximizing_y):
    """`graspopt demo`'s capability-optimal grasp: case 2 maximising the force along +Y (the session's)."""
    res = case2_maximizing_y
    np.testing.assert_allclose(res.problem.task.maximize_force, [0.0, 1.0, 0.0])
    assert res.status == "success", res.message
    return res, json.loads(res.to_json())


def test_coupled_answer_beats_every_two_stage_grasp(coupled, case_results, solver):
    """The coupled problem starts from the two-stage grasps: never below the best of them."""
    res, js = coupled
    cap = res.capability
    assert cap.synthesis == "coupled" and cap.two_stage_alpha is not None
    assert cap.alpha >= cap.two_stage_alpha * (1 - 1e-9)
    two_stage, _, _ = case_results["case2_weight_only"]
    best_seed = max(solver.capability_of(two_stage, [0, 1, 0], posture=k).alpha for k in range(len(two_stage.postures)))
    assert cap.two_stage_alpha >= best_seed * (1 - 1e-9)
    # the reported grasp holds the task plus alpha along +Y: equilibrium from the JSON alone
    f = np.array([c["force"] for c in js["contacts"]])
    p = np.array([c["point"] for c in js["contacts"]])
    m = np.array([c["moment"] for c in js["contacts"]])
    np.testing.assert_allclose(js["external_wrench"], [0, 0, -5.0, 0, 0, 0], atol=1e-12)
    held = np.array(js["stage1"]["held_wrench"])
    np.testing.assert_allclose(held, [0, cap.alpha, -5.0, 0, 0, 0], atol=1e-9)
    resid = np.concatenate([f.sum(0) + held[:3], (np.cross(p, f) + m).sum(0) + held[3:]])
    assert np.linalg.norm(resid) < 1e-6
    # alpha is the fixed-posture optimum of the reported grasp (SCS), within the effort limits (Pinocchio)
    ref = reference_capability(js, js["postures"][0], unit6([0, 1, 0]))
    assert cap.alpha == pytest.approx(ref.alpha, rel=1e-6)
    Js, _, effort = pinocchio_tip_jacobians(js, js["postures"][0])
    w = np.concatenate([f, m], axis=1)
    tau = sum(Js[tip].T @ w[k] for tip, k in enumerate(js["postures"][0]["assignment"]))
    assert np.all(np.abs(tau) <= effort * (1 + 1e-7))


def test_coupled_answer_carries_its_quality(coupled):
    """Issue 9: the coupled answer had no friction margin, sigma_min 0 and no epsilon (numpy, from the JSON)."""
    res, js = coupled
    c = js["problem"]["contact"]
    L = res.problem.object.characteristic_length
    cols = []
    for ci in js["contacts"]:
        f, n, t = np.array(ci["force"]), np.array(ci["normal"]), ci["torsion"]
        fn = -f @ n
        use = max(np.linalg.norm(f + fn * n) / (c["mu"] * fn), abs(t) / (c["torsion"] * fn))
        assert ci["friction_margin"] == pytest.approx(1 - use, abs=1e-9)
        assert ci["friction_margin"] > 0
        p = np.array(ci["point"]) / L
        cols += [np.concatenate([e, np.cross(p, e)]) for e in np.eye(3)] + [np.concatenate([np.zeros(3), n / L])]
    sigma = np.linalg.svd(np.array(cols).T, compute_uv=False)[5]
    assert js["stage1"]["sigma_min"] == pytest.approx(sigma, rel=1e-9) and sigma > 0
    assert js["stage1"]["epsilon"] is not None and js["stage1"]["epsilon"] > 0
    assert js["stage1"]["force_closure"] is True
    assert len(res.contacts.friction_margin) == 2


def test_coupled_message_names_every_active_constraint(coupled):
    """Issue 9: the demo named one limiting constraint where two joints are at their limits."""
    res, js = coupled
    cap = res.capability
    assert len(cap.active) >= 2
    for limit in cap.active:
        assert limit in res.message
    # every joint at its limit in the reference optimum is named
    ref = reference_capability(js, js["postures"][0], unit6([0, 1, 0]))
    at_limit = [f"joint {j}" for j in ref.joint_names if abs(ref.slack(f"joint {j}")) < 1e-6]
    assert at_limit and all(j in res.message for j in at_limit)
    assert re.search(r"holds -", res.message) is None


def test_coupled_message_never_holds_a_negative_force(solver):
    """Issue 9: with maximize_force the message read "the grasp holds -405.738 N" (case 1 with 500 N,
    torques only reported). No grasp holds the task within the limits: the answer says so."""
    base = case_study("case1_force_and_weight")
    task = Task(force_N=[0.0, 500.0, 0.0], maximize_force=np.array([0.0, 1.0, 0.0]))
    report_only = replace(base.solve, stage2=replace(base.solve.stage2, torque_limits=False))
    problem = replace(base.with_task(task), solve=report_only)
    res = solver.solve(problem)
    assert re.search(r"holds\s+-", res.message) is None, res.message
    assert res.status == "unreachable" and res.reason_code == "over_effort"
    assert res.capability is not None and res.capability.alpha < 0
    assert "short of the task" in res.message


# -- answers that are not an optimum, and bad directions -----------------------------------------------------------


@pytest.fixture(scope="module")
def unlimited_hand(case_results, tmp_path_factory) -> Gripper:
    """The case-study hand with every effort 0 (no limit, as stage 2 reads it)."""
    _, gripper, js = case_results["case2_weight_only"]
    text = re.sub(r'effort="[^"]*"', 'effort="0"', Path(js["problem"]["gripper"]["urdf"]).read_text())
    path = tmp_path_factory.mktemp("urdf") / "unlimited.urdf"
    path.write_text(text)
    return Gripper(path, gripper.fingertips)


def test_unbounded_direction_has_a_status_not_an_exception(case_results, unlimited_hand):
    """Pushing along contact 0's outward normal (through the sphere's centre) is limited by no cone: with
    no torque limit nothing bounds it."""
    res, gripper, js = case_results["case2_weight_only"]
    d = unit6(res.contacts.normals[0])
    post = res.postures[0]
    cap = CapabilitySolver().at_posture(unlimited_hand, res.contacts, post, res.external_wrench, d)
    assert cap.status == "unbounded" and math.isinf(cap.alpha)
    assert len(cap.active) == 1 and "unbounded" in cap.limiting
    assert reference_capability(js, js["postures"][0], d, effort=np.zeros(gripper.nq)).status == "unbounded"
    # with the URDF's limits the same direction is bounded, and agrees with the reference
    bounded = CapabilitySolver().at_posture(gripper, res.contacts, post, res.external_wrench, d)
    assert bounded.status == "success"
    assert bounded.alpha == pytest.approx(reference_capability(js, js["postures"][0], d).alpha, rel=1e-6)


def test_infeasible_program_has_a_status_not_an_exception(case_results):
    """A 10 kN sideways w0 that no force along +Y can offset."""
    res, gripper, js = case_results["case2_weight_only"]
    w0 = np.array([1e4, 0, 0, 0, 0, 0])
    cap = CapabilitySolver().at_posture(gripper, res.contacts, res.postures[0], w0, [0, 1, 0])
    assert cap.status == "infeasible" and math.isnan(cap.alpha)
    assert len(cap.active) == 1 and "infeasible" in cap.limiting
    assert reference_capability(js, js["postures"][0], unit6([0, 1, 0]), w0=w0).status == "infeasible"


@pytest.mark.parametrize("direction", [[0, 0, 0], [0, 0, 0, 0, 0, 0], [0, float("nan"), 1], [1, 0]])
def test_bad_direction_is_a_problem_error(case_results, solver, direction):
    res, gripper, _ = case_results["case1_force_and_weight"]
    with pytest.raises(ProblemError) as err:
        solver.capability_of(res, direction)
    assert err.value.field == "direction"
    with pytest.raises(ProblemError):
        CapabilitySolver().at_posture(gripper, res.contacts, res.postures[0], res.external_wrench, direction)


def test_readme_states_the_capability_optimal_grasp(coupled):
    """The README's figure for `graspopt demo`'s capability-optimal grasp is today's (to its one decimal)."""
    text = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    stated = re.findall(r"grasp holds (\d+\.\d) N along \+Y, at the joint torque limits", text)
    assert stated, "the README no longer states the capability-optimal grasp's force"
    assert float(stated[0]) == pytest.approx(coupled[0].capability.alpha, abs=0.051)


@pytest.mark.parametrize("direction", [(1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)])
def test_a_one_way_row_of_an_untouched_finger_with_a_spring_leaves_alpha_unchanged(case_results, direction):
    """A one-way coupling on a finger that touches nothing (a zero row) whose spring alone loads it its own way
    is always met: alpha is the program's without it, to 1e-9 (the row is scaled by its spring's torque too,
    not blown up to 1e12)."""
    from graspopt.capability.fixed import capability

    res, gripper, _ = case_results["case2_weight_only"]
    post, c = res.postures[0], res.contacts
    Js = gripper.pin_jacobians(post.base_transform, post.q, c.points_m[post.assignment])
    by_contact = [Js[post.assignment.index(k)] for k in range(c.n_contacts)]
    lower, upper = gripper.torque_range_at(post.q)
    args = (c, by_contact, upper, gripper.joint_names, res.external_wrench, direction, None, lower)
    plain = capability(*args)
    held = capability(*args, [np.zeros((1, 6))] * c.n_contacts, np.array([5.0]))
    assert plain.status == held.status == "success"
    assert held.alpha == pytest.approx(plain.alpha, rel=1e-9)
