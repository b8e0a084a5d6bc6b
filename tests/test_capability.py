"""Wrench capability against an independent convex solve built from the URDF and the JSON."""

from __future__ import annotations

import json
import re

import cvxpy as cp
import numpy as np
import pinocchio as pin
import pytest

from graspopt import ContactModel, GraspSolver, Task
from graspopt.capability import CapabilitySolver
from graspopt.model.cases import case_study


@pytest.fixture(scope="module")
def solved(case_results):
    return case_results


def reference_capability(res_json: dict, posture: dict, direction: np.ndarray) -> float:
    """max alpha by cvxpy/Clarabel, from the URDF (Pinocchio) and the result JSON alone."""
    prob = res_json["problem"]
    model = pin.buildModelFromUrdf(prob["gripper"]["urdf"])
    data = model.createData()
    q = np.array([posture["joints"][model.names[j]] for j in range(1, model.njoints)])
    pin.computeJointJacobians(model, data, q)
    pin.framesForwardKinematics(model, data, q)
    T = np.array(posture["base_transform"])
    R = T[:3, :3]
    c = prob["contact"]
    mu, gam = c["mu"] / c["safety"], c["torsion"] / c["safety"]
    contacts = res_json["contacts"]
    n = len(contacts)
    f = cp.Variable((n, 3))
    t = cp.Variable(n)
    alpha = cp.Variable()
    tau = 0
    cons = []
    fsum, msum = 0, 0
    for tip_index, tip in enumerate(prob["gripper"]["fingertips"]):
        k = posture["assignment"][tip_index]
        J = pin.getFrameJacobian(model, data, model.getFrameId(tip), pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        Jw = np.vstack([R @ J[:3], R @ J[3:]])
        nk, pk = np.array(contacts[k]["normal"]), np.array(contacts[k]["point"])
        tau = tau + Jw[:3].T @ f[k] + Jw[3:].T @ nk * t[k]
        fn = -nk @ f[k]
        cons += [cp.SOC(mu * fn, f[k] + fn * nk), t[k] <= gam * fn, -t[k] <= gam * fn]
        fsum = fsum + f[k]
        msum = (
            msum
            + cp.hstack(
                [
                    pk[1] * f[k, 2] - pk[2] * f[k, 1],
                    pk[2] * f[k, 0] - pk[0] * f[k, 2],
                    pk[0] * f[k, 1] - pk[1] * f[k, 0],
                ]
            )
            + t[k] * nk
        )
    w0 = np.array(res_json["external_wrench"])
    cons += [fsum + w0[:3] + alpha * direction[:3] == 0, msum + w0[3:] + alpha * direction[3:] == 0]
    tau_max = np.asarray(model.effortLimit)
    cons += [cp.abs(tau) <= tau_max]
    p = cp.Problem(cp.Maximize(alpha), cons)
    for tol in (1e-10, 1e-9, 1e-8):
        p.solve(solver=cp.CLARABEL, tol_gap_abs=tol, tol_gap_rel=tol, tol_feas=tol)
        if p.status == cp.OPTIMAL:
            break
    assert p.status == cp.OPTIMAL
    return float(alpha.value)


DIRECTIONS = {"+Y": [0, 1, 0], "-Y": [0, -1, 0], "+Z": [0, 0, 1], "+X": [1, 0, 0], "diag": [0.3, -0.5, 0.8]}


@pytest.mark.parametrize("name", ["case1_force_and_weight", "case2_weight_only"])
@pytest.mark.parametrize("dname", DIRECTIONS)
def test_capability_equals_the_convex_optimum(solved, name, dname):
    res, gripper, js = solved[name]
    d = np.array(DIRECTIONS[dname], float)
    d /= np.linalg.norm(d)
    cap = CapabilitySolver().at_posture(
        gripper, res.contacts, res.postures[0], res.problem.contact, res.external_wrench, d
    )
    assert cap.status == "success"
    ref = reference_capability(js, js["postures"][0], np.concatenate([d, np.zeros(3)]))
    assert cap.alpha == pytest.approx(ref, rel=1e-6, abs=1e-7)
    # the answer holds: equilibrium, cones and torque limits by plain numpy
    w = res.external_wrench + cap.alpha * np.concatenate([d, np.zeros(3)])
    c = res.contacts
    m = cap.torsions_Nm[:, None] * c.normals
    resid = np.concatenate([cap.forces_N.sum(0) + w[:3], (np.cross(c.points_m, cap.forces_N) + m).sum(0) + w[3:]])
    assert np.linalg.norm(resid) < 1e-6
    assert res.problem.contact.cone_violation(cap.forces_N, cap.torsions_Nm, c.normals).max() < 1e-6
    tau = np.array(list(cap.torques_Nm.values()))
    assert np.all(np.abs(tau) <= gripper.effort * (1 + 1e-7))


@pytest.mark.parametrize("name", ["case1_force_and_weight", "case2_weight_only"])
def test_reported_limit_is_active(solved, name):
    res, gripper, _ = solved[name]
    cap = CapabilitySolver().at_posture(
        gripper, res.contacts, res.postures[0], res.problem.contact, res.external_wrench, [0, 1, 0]
    )
    lim = cap.limiting
    if lim.startswith("joint "):
        j = lim.split()[1]
        assert abs(cap.torques_Nm[j]) == pytest.approx(gripper.effort[gripper.joint_names.index(j)], rel=1e-6)
    else:
        k = int(re.search(r"contact (\d+)", lim).group(1))
        c = res.contacts
        model: ContactModel = res.problem.contact
        margin = model.friction_margin(cap.forces_N[k : k + 1], cap.torsions_Nm[k : k + 1], c.normals[k : k + 1])[0]
        fn = -cap.forces_N[k] @ c.normals[k]
        assert fn < 1e-6 or margin == pytest.approx(1 - 1 / model.safety, abs=1e-6)


def test_case2_cannot_be_lifted_beyond_its_weight(solved):
    """Both case-2 contacts lie below the equator: the fingers cannot pull the sphere down."""
    res, gripper, _ = solved["case2_weight_only"]
    cap = CapabilitySolver().at_posture(
        gripper, res.contacts, res.postures[0], res.problem.contact, res.external_wrench, [0, 0, 1]
    )
    assert cap.alpha == pytest.approx(5.0, rel=1e-6)
    assert "contact" in cap.limiting  # a cone or an unloaded contact: the fingers cannot pull


def test_capability_synthesis_beats_the_two_stage_grasp():
    """The coupled problem optimises over a superset of the two-stage grasps."""
    solver = GraspSolver()
    problem = case_study("case2_weight_only").with_task(Task(maximize_force=np.array([0.0, 1.0, 0.0])))
    res = solver.solve(problem)
    assert res.status == "success", res.message
    cap = res.capability
    two_stage = solver.solve(case_study("case2_weight_only"))
    alpha_two_stage = solver.capability_of(two_stage, [0.0, 1.0, 0.0]).alpha
    assert cap["two_stage_alpha"] == pytest.approx(alpha_two_stage, rel=1e-6)
    assert cap["alpha"] >= alpha_two_stage * (1 - 1e-9)
    # the reported grasp holds weight + alpha along +Y: equilibrium from the JSON alone
    js = json.loads(res.to_json())
    f = np.array([c["force"] for c in js["contacts"]])
    p = np.array([c["point"] for c in js["contacts"]])
    m = np.array([c["moment"] for c in js["contacts"]])
    w = np.array(js["external_wrench"])
    np.testing.assert_allclose(w, [0, cap["alpha"], -5.0, 0, 0, 0], atol=1e-9)
    resid = np.concatenate([f.sum(0) + w[:3], (np.cross(p, f) + m).sum(0) + w[3:]])
    assert np.linalg.norm(resid) < 1e-6
    # and the fixed-posture capability of the reported grasp is alpha, by cvxpy
    js_w0 = dict(js, external_wrench=[0.0, 0.0, -5.0, 0.0, 0.0, 0.0])
    ref = reference_capability(js_w0, js["postures"][0], np.array([0, 1.0, 0, 0, 0, 0]))
    assert cap["alpha"] == pytest.approx(ref, rel=1e-6)
    assert max(abs(v) for v in js["postures"][0]["torques"].values()) <= 0.5 * (1 + 1e-7)
