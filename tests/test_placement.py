"""Placed primitives (``[object] position``, ``rpy``, ``com``): one centre of mass for every equilibrium (issue 19).

A placed primitive's centre of mass is its centre unless ``com`` is given. Every check here
computes that COM itself from the placement (``position``, or ``com``) with plain numpy and
scipy, and the equilibrium ``sum f + F + m g = 0``, ``sum (p - c) x f + t n + M = 0`` from the
answer's own contacts and forces; placed shapes pickle and deep-copy (``graspopt batch``).
"""

from __future__ import annotations

import copy
import math
import pickle
from collections import Counter

import numpy as np
import pytest
from conftest import least_force_options
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from reference import kkt_residuals
from scipy.spatial.transform import Rotation

from graspopt import ContactModel, GraspResult, GraspSolver, Problem, Sphere, Task
from graspopt.capability import capability
from graspopt.objects.placed import place
from graspopt.objects.shapes import Cylinder, make_shape

SOLVER = GraspSolver()
G = np.array([0.0, 0.0, -9.81])
#: equilibrium residual of a success about the COM computed here [N, N m]
TOL = 1e-8
KINDS = ("sphere", "ellipsoid", "box", "cylinder", "superquadric")
PROPERTY_EXAMPLES = 25
#: successes among the examples (measured: 25 of 25): a floor so the property cannot pass on nothing
PROPERTY_SUCCESS_FLOOR = 20


def rotation(rpy) -> np.ndarray:
    """URDF roll-pitch-yaw: ``R = Rz(yaw) Ry(pitch) Rx(roll)`` (scipy)."""
    roll, pitch, yaw = rpy
    return Rotation.from_euler("ZYX", [yaw, pitch, roll]).as_matrix()


def residual_about(com, mass_kg, force_N, moment_Nm, contacts) -> float:
    """``|[sum f + F + m g; sum (p - com) x f + m_i + M]|`` from a result file's ``contacts``."""
    p = np.array([c["point"] for c in contacts], float)
    f = np.array([c["force"] for c in contacts], float)
    m = np.array([c["moment"] for c in contacts], float)
    F = np.asarray(force_N, float) + mass_kg * G
    res = np.concatenate([f.sum(0) + F, (np.cross(p - com, f) + m).sum(0) + np.asarray(moment_Nm, float)])
    return float(np.linalg.norm(res))


def solved(obj: dict, task: dict | None = None, **solve) -> tuple[GraspResult, dict]:
    problem = Problem.from_dict({"object": obj, "task": task or {}, "solve": {"posture": False, **solve}})
    result = SOLVER.solve(problem)
    return result, result.to_dict()


# -- 1. the sphere ----------------------------------------------------------------------------------------
def test_sphere_placed_off_the_origin_is_held_about_its_centre():
    """40 mm sphere at 30 mm under its 5 N weight: before issue 19 a success leaving 0.15 N m about its centre."""
    obj = {"shape": "sphere", "radius": 0.04, "weight": 5.0, "position": [0.03, 0.0, 0.0]}
    result, d = solved(obj)
    assert result.status == "success", result.message
    centre, mass = np.array([0.03, 0.0, 0.0]), 5.0 / 9.81
    assert residual_about(centre, mass, [0, 0, 0], [0, 0, 0], d["contacts"]) < TOL
    for cand in d["stage1"]["candidates"]:
        assert residual_about(centre, mass, [0, 0, 0], [0, 0, 0], cand["contacts"]) < TOL
    np.testing.assert_allclose(d["problem"]["object"]["com"], centre, atol=1e-15)
    np.testing.assert_allclose(d["external_wrench"], [0, 0, -5.0, 0.0, 0.15, 0.0], atol=1e-12)  # c x (m g)
    assert GraspResult.from_json(d).to_dict() == d


def test_explicit_com_is_the_given_point_wherever_the_shape_is_placed():
    """``com`` is in the object frame: not moved by ``position`` or turned by ``rpy``, and read back the same."""
    com = [0.03, 0.012, -0.004]
    obj = {"shape": "box", "size": [0.06, 0.05, 0.04], "mass": 0.4, "position": [0.03, 0.01, 0.0], "rpy": [0.3, 0, 1]}
    obj["com"] = com
    problem = Problem.from_dict({"object": obj, "solve": {"posture": False}})
    np.testing.assert_array_equal(problem.object.com_m, com)
    again = Problem.from_dict(problem.to_dict())
    np.testing.assert_array_equal(again.object.com_m, com)
    assert again.to_dict()["object"] == problem.to_dict()["object"]
    assert Problem.from_dict({"object": {"shape": "sphere", "radius": 0.04, "mass": 1.0}}).to_dict()["object"][
        "com"
    ] == [0.0, 0.0, 0.0]


# -- 2. random placements -----------------------------------------------------------------------------------------
sizes = st.floats(0.02, 0.06)
unit = st.floats(-1.0, 1.0)


@st.composite
def placed_objects(draw):
    """``([object] table, the COM computed here, mass)``: a random primitive, placed and turned."""
    kind = draw(st.sampled_from(KINDS))
    r = [draw(sizes) for _ in range(3)]
    size = {
        "sphere": {"radius": r[0]},
        "ellipsoid": {"radii": r},
        "box": {"size": [2 * v for v in r]},
        "cylinder": {"radius": r[0], "height": 2 * r[1]},
        "superquadric": {"radii": r, "exponents": [draw(st.floats(0.4, 1.0)), draw(st.floats(0.4, 1.0))]},
    }[kind]
    inner = min(r[:2]) if kind == "cylinder" else (r[0] if kind == "sphere" else min(r))  # a ball about the centre
    position = np.array([draw(st.floats(-0.1, 0.1)) for _ in range(3)])
    rpy = np.array([draw(st.floats(-math.pi, math.pi)) for _ in range(3)])
    mass = draw(st.floats(0.05, 1.0))
    obj = {"shape": kind, **size, "mass": mass, "position": position.tolist(), "rpy": rpy.tolist()}
    com = position  # a primitive's centre of mass is its centre
    if draw(st.integers(0, 2)) == 0:  # sometimes a COM of its own, inside the shape
        offset = np.array([draw(unit) for _ in range(3)]) * 0.5 * inner / math.sqrt(3.0)
        com = position + rotation(rpy) @ offset
        obj["com"] = com.tolist()
    return obj, com, mass


@st.composite
def placed_problems(draw):
    obj, com, mass = draw(placed_objects())
    force = [draw(st.floats(-5.0, 5.0)) for _ in range(3)]
    moment = [draw(st.floats(-0.03, 0.03)) for _ in range(3)] if draw(st.booleans()) else [0.0, 0.0, 0.0]
    return obj, com, mass, {"force": force, "moment": moment}


def test_every_placed_success_is_in_equilibrium_about_the_com_computed_here():
    counts: Counter[str] = Counter()

    @settings(
        max_examples=PROPERTY_EXAMPLES,
        deadline=None,
        derandomize=True,
        database=None,
        suppress_health_check=[HealthCheck.too_slow],
    )
    @given(placed_problems())
    def run(case):
        obj, com, mass, task = case
        result, d = solved(obj, task)
        counts[result.status] += 1
        if result.status != "success":
            return
        for contacts in [d["contacts"], *(c["contacts"] for c in d["stage1"]["candidates"])]:
            res = residual_about(com, mass, task["force"], task["moment"], contacts)
            assert res < TOL, (obj, task, res)
        np.testing.assert_allclose(d["problem"]["object"]["com"], com, atol=1e-15)
        F = np.asarray(task["force"]) + mass * G
        np.testing.assert_allclose(d["external_wrench"], [*F, *(np.asarray(task["moment"]) + np.cross(com, F))])

    run()
    print("placed primitives, stage 1:", dict(counts))
    assert counts["success"] >= PROPERTY_SUCCESS_FLOOR, counts


def test_the_canonical_member_of_a_placed_spheres_family_is_certified_about_its_centre(synthesizer):
    """A placed sphere under a load through its centre: a family, turned about the axis through the COM; the
    reported forces are the optimum at their contacts (KKT in numpy with the multiplier graspopt reports)."""
    centre = np.array([0.03, -0.02, 0.05])
    shape = place(Sphere(0.04, 0.5), centre, [0.3, 0.2, 0.1])
    model = ContactModel("soft", mu=0.8, torsion_m=0.005)
    task = Task(force_N=[1.0, 2.0, 0.0])
    r = synthesizer.synthesize(shape, task, model, least_force_options(n_contacts=2, seed=1))
    assert r.status == "success" and "unique only up to a rotation" in r.message, r.message
    F = task.force_N + 0.5 * G
    w = np.concatenate([F, np.cross(centre, F)])
    c = r.best
    assert np.linalg.norm(np.concatenate([c.forces_N.sum(0) + F, np.cross(c.points_m - centre, c.forces_N).sum(0)
                                          + c.moments_Nm.sum(0)])) < TOL  # fmt: skip
    # the contacts lie in the plane through the COM spanned by the load and gravity
    plane = np.cross(task.force_N, G)
    np.testing.assert_allclose((c.points_m - centre) @ plane / np.linalg.norm(plane), 0.0, atol=1e-9)
    kkt = kkt_residuals(c.points_m, c.normals, c.forces_N, c.torsions_Nm, model, w, 0.04, c.equilibrium_multiplier)
    assert kkt.worst() <= 1e-8, kkt


def test_frictionless_placed_cylinder_cannot_resist_a_moment_about_its_own_axis(synthesizer):
    """The surface's axis passes through its centre, wherever it is placed: an analytic ``infeasible``."""
    shape = place(Cylinder(0.03, 0.08, 0.5), [0.03, -0.02, 0.05], [0.3, 0.2, 0.1])
    axis = rotation([0.3, 0.2, 0.1]) @ np.array([0.0, 0.0, 1.0])
    opts = least_force_options(n_contacts=3, seed=1, stability="equilibrium")
    model = ContactModel("frictionless")
    r = synthesizer.synthesize(shape, Task(force_N=[1.0, 0.5, 0.0], moment_Nm=0.01 * axis), model, opts)
    assert r.status == "infeasible" and r.reason_code == "frictionless_axisymmetric" and r.proof == "analytic"
    held = synthesizer.synthesize(shape, Task(force_N=[1.0, 0.5, 0.0]), model, opts)  # no moment: held
    assert held.status == "success", held.message


def test_capability_force_acts_at_the_com(synthesizer):
    """A force direction's extra force acts at the COM: the forces at the limit balance it there."""
    com = np.array([0.03, -0.02, 0.05])
    shape = place(Sphere(0.04, 0.5), com, [0.0, 0.0, 0.0])
    task = Task(force_N=[0.0, 0.0, 0.0])
    model = ContactModel("soft", mu=0.8, torsion_m=0.005)
    contacts = synthesizer.synthesize(shape, task, model, least_force_options(n_contacts=2, seed=1)).best
    rng = np.random.default_rng(3)
    jacobians = [rng.normal(0.0, 0.1, (6, 3)) for _ in range(2)]
    w0 = shape.wrench_about_origin(task.external_wrench(0.5))
    u = np.array([0.0, 1.0, 0.0])
    cap = capability(contacts, jacobians, np.full(3, 2.0), ["a", "b", "c"], w0, u, com)
    assert cap.status == "success" and cap.alpha > 0, cap.active
    F = 0.5 * G + cap.alpha * u
    f, m = cap.forces_N, cap.torsions_Nm[:, None] * contacts.normals
    res = np.concatenate([f.sum(0) + F, (np.cross(contacts.points_m - com, f) + m).sum(0)])
    assert np.linalg.norm(res) < 1e-6 * max(1.0, cap.alpha)


def test_the_simulated_object_has_its_mass_at_the_placed_com(gripper):
    """MuJoCo's object body: its centre of mass at the placed sphere's centre, its inertia the sphere's about it."""
    pytest.importorskip("mujoco")
    from graspopt.sim.scene import build_scene

    centre = np.array([0.03, -0.02, 0.05])
    shape = place(Sphere(0.04, 0.5), centre, [0.3, 0.2, 0.1])
    base = np.eye(4)
    base[:3, 3] = [0.0, 0.0, 0.3]
    scene = build_scene(gripper, shape, ContactModel("soft", mu=0.9, torsion_m=0.005), base, np.zeros(gripper.nq))
    np.testing.assert_allclose(scene.data.xipos[scene.object_body], centre, atol=1e-12)
    np.testing.assert_allclose(scene.model.body_inertia[scene.object_body], 0.4 * 0.5 * 0.04**2, rtol=1e-9)


# -- 3. pickling ------------------------------------------------------------------------------------------------
PLACED = [
    ("sphere", {"radius": 0.04}),
    ("ellipsoid", {"radii": [0.05, 0.03, 0.02]}),
    ("box", {"size": [0.06, 0.05, 0.04]}),
    ("cylinder", {"radius": 0.03, "height": 0.08}),
    ("superquadric", {"radii": [0.04, 0.05, 0.03], "exponents": [0.5, 0.8]}),
]


@pytest.mark.parametrize(("kind", "size"), PLACED, ids=[k for k, _ in PLACED])
@pytest.mark.parametrize("com", [None, [0.021, -0.012, 0.043]], ids=["centre", "com"])
def test_placed_shapes_pickle_and_deep_copy(kind, size, com, rng):
    shape = place(make_shape(kind, 0.3, **size), [0.02, -0.01, 0.04], [0.4, -0.2, 1.1])
    if com is not None:
        shape.com_m = np.array(com)
    u = rng.random((50, shape.coord_dim))
    pts, patches = shape.sample(u)
    for other in (pickle.loads(pickle.dumps(shape)), copy.deepcopy(shape)):
        assert type(other) is type(shape)
        np.testing.assert_array_equal(other.com_m, shape.com_m)
        q, k = other.sample(u)
        np.testing.assert_array_equal(q, pts)
        np.testing.assert_array_equal(k, patches)
        np.testing.assert_array_equal(other.normals(pts, patches), shape.normals(pts, patches))
        np.testing.assert_array_equal(other.signed_distance(pts + 0.01), shape.signed_distance(pts + 0.01))
        assert other.to_dict() == shape.to_dict()
        other.com_m[0] += 1.0  # a copy of its own
        assert shape.com_m[0] != other.com_m[0]
    problem = Problem.from_dict({"object": {"shape": kind, **size, "mass": 0.3, "position": [0.03, 0, 0]}})
    assert pickle.loads(pickle.dumps(problem)).to_dict()["object"] == problem.to_dict()["object"]


def test_a_placed_problem_reads_back_to_the_numbers_it_was_given():
    """`rpy` is written as given (not recomputed from the rotation, which moves its last digits)."""
    data = {
        "object": {
            "shape": "box",
            "size": [0.04, 0.05, 0.06],
            "mass": 0.2,
            "position": [0.01, 0, 0],
            "rpy": [0.3, 0, 0.5],
        },
        "task": {"force": [0.0, 0.0, 0.0]},
        "contact": {"model": "soft", "mu": 0.8, "torsion": 0.005},
    }
    obj = Problem.from_dict(data).to_dict()["object"]
    assert obj["rpy"] == [0.3, 0.0, 0.5]
    assert obj["position"] == [0.01, 0.0, 0.0]
    assert Problem.from_dict({**data, "object": obj}).to_dict()["object"] == obj


def test_quality_figures_do_not_depend_on_where_the_frame_is():
    """The same sphere and load, centred and placed 80 mm away: epsilon and sigma_min are about the COM."""
    base = {"shape": "sphere", "radius": 0.04, "weight": 5.0}
    results = [
        SOLVER.solve(Problem.from_dict({"object": {**base, **where}, "solve": {"posture": False}}))
        for where in ({}, {"position": [0.08, -0.03, 0.05]})
    ]
    assert all(r.status == "success" for r in results)
    centred, placed = (r.contacts for r in results)
    assert placed.objective == pytest.approx(centred.objective, rel=1e-6)
    assert placed.epsilon == pytest.approx(centred.epsilon, rel=1e-3)
    assert placed.sigma_min == pytest.approx(centred.sigma_min, rel=1e-6)
