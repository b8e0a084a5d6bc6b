"""Property tests: random objects, sizes, tasks, friction and contact models.

Every ``success`` passes an independent check written here (equilibrium,
cones, points on the surface, force closure by the LP test); nothing raises
but a GraspoptError; a solver that fails is reported as ``failed``.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import strip_times
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from graspopt import (
    ContactModel,
    ContactSynthesizer,
    GraspoptError,
    GraspSolver,
    Problem,
    Stage1Options,
    Task,
    make_shape,
)
from graspopt.checks.quality import force_closure

SYN = ContactSynthesizer()
SOLVER = GraspSolver()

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


@st.composite
def setups(draw):
    shape = draw(shapes())
    kind = draw(st.sampled_from(["soft", "soft", "hard", "frictionless"]))
    mu = draw(st.floats(0.3, 1.2))
    model = ContactModel(
        kind,
        mu=mu,
        torsion_m=draw(st.floats(0.001, 0.01)),
        safety=draw(st.floats(1.1, 2.0)),
        limit_surface=draw(st.sampled_from(["decoupled", "elliptic"])),
    )
    n = draw(st.sampled_from([2, 3])) if kind != "frictionless" else 3
    stability = "equilibrium" if kind == "frictionless" else draw(st.sampled_from(["force_closure", "equilibrium"]))
    vec = st.lists(st.floats(-5.0, 5.0), min_size=3, max_size=3)
    mom = st.lists(st.floats(-0.05, 0.05), min_size=3, max_size=3)
    task = Task(force_N=draw(vec), moment_Nm=draw(mom))
    opts = Stage1Options(n_contacts=n, stability=stability, seed=draw(st.integers(0, 5)), min_contact_distance_m=0.005)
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
    if model.effective_kind == "frictionless":
        ft = np.linalg.norm(c.forces_N + fn[:, None] * c.normals, axis=1)
        assert np.all(ft <= 1e-8 * scale)
    else:
        assert np.all(model.cone_violation(c.forces_N, c.torsions_Nm, c.normals) <= 1e-8 * scale)
    for i in range(len(c.points_m)):
        for j in range(i + 1, len(c.points_m)):
            assert np.linalg.norm(c.points_m[i] - c.points_m[j]) >= opts.min_contact_distance_m - 1e-9
    if opts.stability == "force_closure":
        assert force_closure(c.points_m, c.normals, model, shape.characteristic_length, edges=16).closed


@settings(max_examples=300, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(setups())
def test_stage1_answers_pass_the_independent_check(setup):
    shape, task, model, opts = setup
    try:
        res = SYN.synthesize(shape, task, model, opts)
    except GraspoptError:
        return
    assert res.status in ("success", "infeasible", "failed")
    if res.status == "success":
        for c in res.candidates:
            independent_check(shape, task, model, opts, c)
    else:
        assert res.message and res.candidates == []


@settings(max_examples=25, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(
    kind=st.sampled_from(["sphere", "box", "ellipsoid"]),
    size=st.floats(0.02, 0.045),
    force=st.lists(st.floats(-3.0, 3.0), min_size=3, max_size=3),
    mu=st.floats(0.5, 1.2),
)
def test_full_pipeline_answers_verify(kind, size, force, mu):
    size_key = {
        "sphere": {"radius": size},
        "box": {"size": [2 * size, 1.6 * size, 1.6 * size]},
        "ellipsoid": {"radii": [size, 0.8 * size, 0.9 * size]},
    }[kind]
    p = Problem.from_dict(
        {
            "object": {"shape": kind, **size_key, "mass": 0.2},
            "task": {"force": force},
            "contact": {"model": "soft", "mu": mu, "torsion": 0.004},
        }
    )
    res = SOLVER.solve(p)
    assert res.status in ("success", "infeasible", "unreachable", "failed")
    js = json.loads(res.to_json())  # always serialisable, no NaN
    if res.status != "success":
        assert res.message
        return
    gripper = SOLVER.gripper(p.gripper)
    for post in res.postures:
        q = np.array([post.joints[j] for j in gripper.joint_names])
        tips = gripper.pin_tip_positions(post.base_transform, q)
        targets = res.contacts.points_m[post.assignment]
        assert np.abs(tips - targets).max() < 1e-6
        wrench = np.concatenate([res.contacts.forces_N, res.contacts.moments_Nm], axis=1)[post.assignment]
        tau = gripper.pin_torques(post.base_transform, q, wrench)
        assert np.abs(tau - np.array(list(post.torques.values()))).max() < 1e-9
        assert np.all(q >= gripper.lower - 1e-9) and np.all(q <= gripper.upper + 1e-9)
        pts = gripper.pin_geometry_points(post.base_transform, q)
        assert p.object.signed_distance(pts).min() >= 0.0
    assert js["status"] == "success"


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
