"""Property tests: random objects, sizes, tasks, friction and contact models.

Every ``success`` passes an independent check written here (equilibrium,
cones, points on the surface, force closure by a linear program over inscribed
cones); every ``infeasible`` carries a reason code that mechanics confirms
where one exists; nothing raises but a GraspoptError; a solver that fails is
reported as ``failed``. The success rates are asserted against floors measured
on these derandomized examples, so a regression to ``failed`` cannot pass.
"""

from __future__ import annotations

import json
from collections import Counter

import numpy as np
import pinocchio as pin
import pytest
from conftest import least_force_options, strip_times
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_quality import independent_force_closure, shrunk

from graspopt import (
    ContactModel,
    ContactSynthesizer,
    GraspoptError,
    GraspSolver,
    Problem,
    Sphere,
    Task,
    make_shape,
)
from graspopt.checks.posture import hand_clearance
from graspopt.checks.quality import FORCE_CLOSURE_SAFETY, force_closure
from graspopt.results import REASON_CODES

SYN = ContactSynthesizer()
SOLVER = GraspSolver()

#: stage-1 examples and the floors measured on them (issue 10): of 60 examples (2026-12-21) 41 success, 0 failed,
#: 19 infeasible with the reason mechanics confirms (frictionless cylinders and ellipsoids with two equal radii
#: included: surfaces of revolution), 0 infeasible by IPOPT alone. Before issue 10, of 300: 211 success, 12
#: failed, 5 unconfirmed. Hypothesis draws some values from the package's own constants, so an edit anywhere can
#: move the examples: hence the margins.
STAGE1_EXAMPLES = 60  # tests/test_stage1_random.py samples 100 more
STAGE1_SUCCESS_FLOOR = 0.98
STAGE1_FAILED_MAX = 2
STAGE1_UNCONFIRMED_MAX = 2
#: full-pipeline examples and the share that must end ``success`` (measured 18 success, 7 unreachable)
PIPELINE_EXAMPLES = 9
PIPELINE_SUCCESS_FLOOR = 0.6

sizes = st.floats(0.02, 0.07)


@st.composite
def shapes(draw):
    kind = draw(st.sampled_from(["sphere", "ellipsoid", "box", "cylinder", "superquadric"]))
    mass = draw(st.floats(0.05, 1.0))
    if kind == "sphere":
        return make_shape(kind, mass, radius=draw(sizes))
    if kind == "ellipsoid":
        return make_shape(kind, mass, radii=[draw(sizes), draw(sizes), draw(sizes)])
    if kind == "box":
        return make_shape(kind, mass, size=[2 * draw(sizes), 2 * draw(sizes), 2 * draw(sizes)])
    if kind == "cylinder":
        return make_shape(kind, mass, radius=draw(sizes), height=2 * draw(sizes))
    return make_shape(
        kind,
        mass,
        radii=[draw(sizes), draw(sizes), draw(sizes)],
        exponents=[draw(st.floats(0.3, 1.0)), draw(st.floats(0.3, 1.0))],
    )


SAFETY = st.floats(1.0, 2.0)  # issue 9: safety 1 works everywhere


@st.composite
def setups(draw, safety=SAFETY):
    shape = draw(shapes())
    kind = draw(st.sampled_from(["soft", "soft", "hard", "frictionless"]))
    mu = draw(st.floats(0.3, 1.2))
    model = ContactModel(
        kind,
        mu=mu,
        torsion_m=draw(st.floats(0.001, 0.01)),
        safety=draw(safety),
        limit_surface=draw(st.sampled_from(["decoupled", "elliptic"])),
    )
    n = draw(st.sampled_from([2, 3])) if kind != "frictionless" else 3
    stabilities = (
        ["equilibrium", "equilibrium", "force_closure"] if kind == "frictionless" else ["force_closure", "equilibrium"]
    )
    stability = draw(st.sampled_from(stabilities))
    vec = st.lists(st.floats(-5.0, 5.0), min_size=3, max_size=3)
    mom = st.lists(st.floats(-0.05, 0.05), min_size=3, max_size=3)
    task = Task(force_N=draw(vec), moment_Nm=draw(mom))
    opts = least_force_options(
        n_contacts=n, stability=stability, seed=draw(st.integers(0, 5)), min_contact_distance_m=0.005
    )
    return shape, task, model, opts


def independent_check(shape, task, model, opts, c):
    w = task.external_wrench(shape.mass_kg)
    resid = np.concatenate(
        [c.forces_N.sum(0) + w[:3], (np.cross(c.points_m, c.forces_N) + c.moments_Nm).sum(0) + w[3:]]
    )
    assert np.linalg.norm(resid) < 1e-8
    np.testing.assert_allclose(shape.signed_distance(c.points_m), 0.0, atol=1e-9)
    fn = -np.sum(c.forces_N * c.normals, axis=1)
    scale = max(1.0, np.abs(c.forces_N).max())
    assert np.all(fn >= -1e-8 * scale)
    ft = np.linalg.norm(c.forces_N + fn[:, None] * c.normals, axis=1)
    if model.effective_kind == "frictionless":
        assert np.all(ft <= 1e-8 * scale)
    else:
        mu, gam = model.mu / model.safety, model.torsion_m / model.safety
        if model.effective_kind == "soft" and model.limit_surface == "elliptic":
            use = np.hypot(ft / mu, c.torsions_Nm / gam)
            assert np.all(use <= fn + 1e-8 * scale)
        else:
            assert np.all(ft <= mu * fn + 1e-8 * scale)
            if model.effective_kind == "soft":
                assert np.all(np.abs(c.torsions_Nm) <= gam * fn + 1e-8 * scale * gam)
    for i in range(len(c.points_m)):
        for j in range(i + 1, len(c.points_m)):
            assert np.linalg.norm(c.points_m[i] - c.points_m[j]) >= opts.min_contact_distance_m - 1e-9
    if opts.stability == "force_closure":
        assert_force_closure(shape, model, c)


def assert_force_closure(shape, model, c):
    """Closed even with friction 0.5 % lower.

    By a linear program over inscribed cones; for the elliptic limit surface
    (whose polytope is slow to solve over) by verifying the package's internal
    force here: no net wrench through a rank-6 grasp matrix built here, inside
    every cone of mu / 1.005.
    """
    L = shape.characteristic_length
    if not (model.effective_kind == "soft" and model.limit_surface == "elliptic"):
        assert independent_force_closure(c.points_m, c.normals, shrunk(model, FORCE_CLOSURE_SAFETY), L)
        return
    lam = force_closure(c.points_m, c.normals, model, L).internal
    assert lam is not None
    p, n = c.points_m / L, c.normals
    G = np.hstack(
        [np.vstack([np.eye(3), skew(pi)]) for pi in p] + [np.concatenate([np.zeros(3), ni])[:, None] for ni in n]
    )
    x = np.concatenate([lam[:, :3].ravel(), lam[:, 3] / L])
    assert np.linalg.svd(G, compute_uv=False)[5] > 1e-6
    assert np.abs(G @ x).max() < 1e-9 * np.abs(x).max()
    fn = -np.sum(lam[:, :3] * n, axis=1)
    ft = np.linalg.norm(lam[:, :3] + fn[:, None] * n, axis=1)
    mu, gam = model.mu / FORCE_CLOSURE_SAFETY, model.torsion_m / FORCE_CLOSURE_SAFETY
    tol = 1e-7 * np.abs(lam).max()
    assert np.all(fn >= 1 - tol)
    assert np.all(np.hypot(ft / mu, lam[:, 3] / gam) <= fn + tol)


def expected_reason(shape, task, model, opts) -> tuple[str, bool] | None:
    """``(reason code, known up front)`` where mechanics says no answer exists, checked numerically here.

    Known up front: graspopt answers ``infeasible`` before solving, with ``proof = "analytic"``.
    """
    kind, n, fc = model.effective_kind, opts.n_contacts, opts.stability == "force_closure"
    rng = np.random.default_rng(0)
    pts, patches = shape.sample(rng.random((20, shape.coord_dim)))
    nrm = shape.normals(pts, patches)
    moment = task.external_wrench(shape.mass_kg)[3:]
    if fc and kind == "frictionless" and n < 7:
        return "too_few_contacts", True  # a positive spanning set of R^6 has at least 7 vectors
    if fc and kind == "hard" and n == 2:
        # nothing resists a moment about the line through the two points: G has rank 5
        for k in range(0, 20, 2):
            G = np.vstack([np.hstack([np.eye(3)] * 2), np.hstack([skew(pts[k]), skew(pts[k + 1])])])
            assert np.linalg.matrix_rank(G, tol=1e-9) == 5
        return "two_hard_fingers", True
    if kind == "frictionless" and isinstance(shape, Sphere) and (fc or np.linalg.norm(moment) > 0):
        # every normal force passes through the centre (the origin): none has a moment about it
        assert np.abs(np.cross(pts, nrm)).max() < 1e-12 * shape.radius_m
        return "frictionless_sphere", True
    if kind == "frictionless" and not isinstance(shape, Sphere):
        # a surface of revolution about a coordinate axis (a cylinder, an ellipsoid with two equal radii):
        # every normal force meets the axis or parallels it, so none has a moment about it
        arms = np.abs(np.cross(pts, nrm)).max(axis=0)
        for k in np.flatnonzero(arms < 1e-8 * shape.characteristic_length):  # graspopt: radii equal to 1e-9
            if fc or moment[k] != 0.0:
                return "frictionless_axisymmetric", True
    return None


def skew(p):
    return np.array([[0.0, -p[2], p[1]], [p[2], 0.0, -p[0]], [-p[1], p[0], 0.0]])


def stage1_outcome(setup) -> str:
    """Solve one random problem, check its answer, and name the outcome."""
    shape, task, model, opts = setup
    try:
        res = SYN.synthesize(shape, task, model, opts)
    except GraspoptError:
        return "error"
    assert res.status in ("success", "infeasible", "failed")
    reason = expected_reason(shape, task, model, opts)
    if res.status == "success":
        assert reason is None, f"success where mechanics says {reason}"
        for c in res.candidates:
            independent_check(shape, task, model, opts, c)
        return "success"
    assert res.message and res.candidates == []
    assert res.reason_code in REASON_CODES
    if res.status == "failed":
        assert reason is None or not reason[1], f"failed where graspopt knows up front: {reason}"
        assert res.reason_code == "stage1_failed" and res.proof == "none"
        return "failed"
    if reason is not None:
        assert res.reason_code == reason[0]
        assert res.proof == "analytic"
        return "infeasible"
    # the search's verdict, or a verified certificate that no placement holds (which the search may reach first,
    # depending on what the shared solver built before: seen in a subset of the suite)
    assert res.reason_code == "no_force_closure" or (res.reason_code, res.proof) == ("no_placement", "certificate")
    assert res.proof in ("certificate", "none")
    return "infeasible_unproven"


def test_stage1_answers_verify_and_meet_the_success_floor():
    counts: Counter[str] = Counter()

    @settings(
        max_examples=STAGE1_EXAMPLES,
        deadline=None,
        derandomize=True,
        database=None,
        suppress_health_check=[HealthCheck.too_slow],
    )
    @given(setups())
    def run(setup):
        counts[stage1_outcome(setup)] += 1

    run()
    print("stage 1 outcomes:", dict(counts))
    ok, failed = counts["success"], counts["failed"]
    assert sum(counts.values()) >= STAGE1_EXAMPLES * 0.95, counts
    assert ok / max(ok + failed, 1) >= STAGE1_SUCCESS_FLOOR, counts
    assert failed <= STAGE1_FAILED_MAX, counts
    assert counts["infeasible_unproven"] <= STAGE1_UNCONFIRMED_MAX, counts
    assert counts["error"] == 0, counts


def check_pipeline_answer(p: Problem, res) -> None:
    """Every posture checked by Pinocchio (fingertips, torques, joint and effort limits) and coal (clearance)."""
    gripper = SOLVER.gripper(p.gripper)
    model = pin.buildModelFromUrdf(str(p.gripper.urdf_path))
    effort = np.asarray(model.effortLimit, float)
    data = model.createData()
    for post in res.postures:
        q, T = post.q, post.base_transform
        np.testing.assert_allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-12)
        pin.computeJointJacobians(model, data, q)
        pin.framesForwardKinematics(model, data, q)
        R, t = T[:3, :3], T[:3, 3]
        tips, tau = [], np.zeros(model.nv)
        c = res.contacts.reordered(post.assignment)  # contact i is fingertip i's
        for tip, w, pt, n in zip(p.gripper.fingertips, c.wrenches, c.points_m, c.normals, strict=True):
            fid = model.getFrameId(getattr(tip, "where", tip))  # a frame name, or a FingertipSpec on a frame
            frame_w = R @ data.oMf[fid].translation + t
            radius = getattr(tip, "radius_m", 0.0)  # a sphere tip's centre lies its radius out along the normal
            tips.append(frame_w - radius * n)
            J = pin.getFrameJacobian(model, data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
            Jv, Jw = R @ J[:3], R @ J[3:]
            Jv = Jv - np.cross(pt - frame_w, Jw.T).T  # the force acts at the contact point
            tau += np.vstack([Jv, Jw]).T @ w
        assert np.abs(np.array(tips) - c.points_m).max() < 1e-6
        assert np.abs(tau - post.tau_Nm).max() < 1e-9
        assert np.all(np.abs(tau) <= effort * (1 + 1e-6))
        assert np.all(q >= model.lowerPositionLimit - 1e-9) and np.all(q <= model.upperPositionLimit + 1e-9)
        assert hand_clearance(gripper, p.object, T, q) >= -2e-4  # issue 11's rule: at most 0.2 mm inside


def test_full_pipeline_answers_verify_and_meet_the_success_floor():
    counts: Counter[str] = Counter()

    @settings(
        max_examples=PIPELINE_EXAMPLES,
        deadline=None,
        derandomize=True,
        database=None,
        suppress_health_check=[HealthCheck.too_slow],
    )
    @given(
        kind=st.sampled_from(["sphere", "box", "ellipsoid"]),
        size=st.floats(0.02, 0.045),
        force=st.lists(st.floats(-3.0, 3.0), min_size=3, max_size=3),
        mu=st.floats(0.5, 1.2),
        safety=st.floats(1.0, 2.0),
    )
    def run(kind, size, force, mu, safety):
        size_key = {
            "sphere": {"radius": size},
            "box": {"size": [2 * size, 1.6 * size, 1.6 * size]},
            "ellipsoid": {"radii": [size, 0.8 * size, 0.9 * size]},
        }[kind]
        p = Problem.from_dict(
            {
                "object": {"shape": kind, **size_key, "mass": 0.2},
                "task": {"force": force},
                "contact": {"model": "soft", "mu": mu, "torsion": 0.004, "safety": safety},
            }
        )
        res = SOLVER.solve(p)
        assert res.status in ("success", "infeasible", "unreachable", "failed")
        js = json.loads(res.to_json())  # always serialisable, no NaN
        counts[res.status] += 1
        assert js["status"] == res.status
        if res.status != "success":
            assert res.message and res.reason_code in REASON_CODES
            return
        assert res.postures
        check_pipeline_answer(p, res)

    run()
    print("pipeline outcomes:", dict(counts))
    assert counts["success"] >= PIPELINE_SUCCESS_FLOOR * PIPELINE_EXAMPLES, counts
    assert counts["failed"] <= 1, counts


def test_a_solver_failure_is_failed_never_success(monkeypatch, paper_sphere, soft):
    import graspopt.multistart as ms

    original = ms.IpoptSolver.solve

    def broken(self, *args):
        out = original(self, *args)
        return ms.IpoptOutcome(out.x, out.objective, "Maximum_Iterations_Exceeded", False, 400, out.solve_time)

    monkeypatch.setattr(ms.IpoptSolver, "solve", broken)
    res = ContactSynthesizer().synthesize(paper_sphere, Task(force_N=[0, 10, 0]), soft)
    assert res.status == "failed"
    assert "Maximum_Iterations_Exceeded" in res.message
    assert res.candidates == []
    full = GraspSolver().solve(Problem.from_dict({"object": {"shape": "sphere", "radius": 0.05, "weight": 5.0}}))
    assert full.status == "failed" and full.postures == []


@pytest.mark.parametrize("seed", [0, 3])
def test_same_problem_and_seed_give_identical_json(seed):
    p = Problem.from_dict(
        {
            "object": {"shape": "box", "size": [0.05, 0.04, 0.04], "mass": 0.2},
            "task": {"force": [0.5, 0, 0]},
            "solve": {"seed": seed},
        }
    )

    a = strip_times(json.loads(GraspSolver().solve(p).to_json()))
    b = strip_times(json.loads(GraspSolver().solve(p).to_json()))
    assert a == b
