"""Reactive and passive holds of a disturbance set (graspopt.holds), against independent computations.

* the stiffness model by hand: a frictionless pinch of two prismatic fingers (series springs), ``G A = 0``
  and ``G B = -I`` on the range of ``G``, free motions of two hard contacts;
* reactive holds: a closed form (a Cartesian pinch), bounds by scipy's linprog on inscribed and
  circumscribed friction pyramids (hard contacts), cvxpy with SCS (soft elliptic contacts), infeasible
  pinches (a wedge that friction cannot hold, a frictionless pinch pushed sideways), loads from 1e-3 N
  to 1e5 N, a load beyond the effort;
* passive holds: a closed form (a frictionless pinch with unequal fingers), the forces insensitive to the
  contact normal stiffness (x0.3, x3), the joint stiffness scaled uniformly, a load beyond the effort,
  an infeasible load named, a free motion;
* every returned load: equilibrium about the centre of mass, forces in the shrunk cones with the margin,
  the torques ``sum J_i^T [f_i; t_i n_i]``.

The realistic Jacobians are the paper hand's on a 42 mm sphere of 0.3 kg with ``disturbances = "shake"``
(at ``disturbance_scale = 0.3``: at full scale this sphere's grasps are not held passively by that hand,
so no posture comes back), solved once for the module.
"""

from __future__ import annotations

import math
from dataclasses import replace

import cvxpy as cp
import numpy as np
import pytest
from scipy.optimize import linprog

from graspopt import ContactModel
from graspopt.conic import tangent_basis
from graspopt.errors import GripperError
from graspopt.holds import (
    DEFAULT_STIFFNESS_RAD,
    NO_FORCES,
    HoldInputs,
    StiffnessModel,
    default_contact_stiffness,
    grasp_matrix,
    hand_jacobian,
    inverse_stiffness,
    joint_stiffness,
    model_response,
    motion_problem,
    passive_hold,
    reactive_hold,
)
from graspopt.holds.passive import NORMAL_MARGIN
from graspopt.holds.stiffness import MAX_ROTATION_DEG, MAX_TRANSLATION_M
from graspopt.results.hold import ContactStiffness, HoldReport, LoadHold
from graspopt.rotations import skew

HARD = ContactModel("hard", mu=0.6, safety=1.2)  # mu_eff = 0.5
SOFT = ContactModel()  # soft, elliptic, mu 0.9, torsion 5 mm, safety 1.25
MODELS = [ContactModel("frictionless"), HARD, SOFT, ContactModel("soft", limit_surface="decoupled")]
WEIGHT_N = 0.3 * 9.81


# -- hands made by hand ----------------------------------------------------------------------------------------
def cartesian_pinch(model: ContactModel, limits, floor: float = 0.0, half_m: float = 0.04) -> HoldInputs:
    """Two fingers of three prismatic joints each (x, y, z), touching a sphere at -x and +x."""
    P = np.array([[-half_m, 0, 0], [half_m, 0, 0]])
    N = np.array([[-1.0, 0, 0], [1.0, 0, 0]])
    J = [np.zeros((6, 6)), np.zeros((6, 6))]
    J[0][:3, :3] = np.eye(3)
    J[1][:3, 3:] = np.eye(3)
    names = tuple(f"f{i}_{a}" for i in (1, 2) for a in "xyz")
    return HoldInputs(model, P, N, J, np.zeros(3), np.asarray(limits, float), floor, names)


def prismatic_pinch(floor: float = 0.0, limit: float = 10.0) -> HoldInputs:
    """A frictionless pinch along x: finger 1's joint pushes +x, finger 2's -x (one joint each)."""
    J1, J2 = np.zeros((6, 2)), np.zeros((6, 2))
    J1[0, 0], J2[0, 1] = 1.0, -1.0
    P, N = np.array([[-0.04, 0, 0], [0.04, 0, 0]]), np.array([[-1.0, 0, 0], [1.0, 0, 0]])
    return HoldInputs(ContactModel("frictionless"), P, N, [J1, J2], np.zeros(3), np.full(2, limit), floor)


def three_finger(model: ContactModel, floor: float = 0.1, limit: float = 0.5) -> HoldInputs:
    """Three revolute fingers (abduction + two flexions) reaching down to a 40 mm sphere, 120 degrees apart."""
    R, z0, nq = 0.04, -0.01, 9
    P, N, J = [], [], []
    ez = np.array([0.0, 0.0, 1.0])
    for i, th in enumerate(np.deg2rad([90.0, 210.0, 330.0])):
        er, et = np.array([np.cos(th), np.sin(th), 0.0]), np.array([-np.sin(th), np.cos(th), 0.0])
        p = math.sqrt(R**2 - z0**2) * er + z0 * ez
        base, knuckle = p + 0.03 * er + 0.07 * ez, p + 0.035 * er + 0.025 * ez
        Ji = np.zeros((6, nq))
        for k, (axis, origin) in enumerate([(ez, base), (et, base), (et, knuckle)]):
            Ji[:3, 3 * i + k] = np.cross(axis, p - origin)
            Ji[3:, 3 * i + k] = axis
        P.append(p)
        N.append(p / R)
        J.append(Ji)
    return HoldInputs(model, np.array(P), np.array(N), J, np.array([0.0, 0.0, 0.002]), np.full(nq, limit), floor)


def wedge(model: ContactModel, alpha_deg: float = 45.0) -> HoldInputs:
    """Two Cartesian fingers on a sphere above its equator (contacts at +-alpha): friction 0.5 < tan(alpha)."""
    a = math.radians(alpha_deg)
    N = np.array([[-math.cos(a), 0, math.sin(a)], [math.cos(a), 0, math.sin(a)]])
    J = [np.zeros((6, 6)), np.zeros((6, 6))]
    J[0][:3, :3] = np.eye(3)
    J[1][:3, 3:] = np.eye(3)
    return HoldInputs(model, 0.04 * N, N, J, np.zeros(3), np.full(6, 5.0), 0.1)


def shake(size: float = WEIGHT_N) -> list[tuple[str, np.ndarray]]:
    return [(f"{s}{a}", (size if s == "+" else -size) * np.eye(6)[k]) for k, a in enumerate("xyz") for s in "+-"]


# -- the paper hand on a sphere --------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def paper_grasp():
    """``(inputs, loads, task_wrench, q, effort)`` of the paper hand's first posture on the shaken sphere."""
    from graspopt import GraspSolver, Problem
    from graspopt.hands.gripper import torque_limits_Nm

    problem = Problem.from_dict(
        {
            "object": {"shape": "sphere", "radius": 0.042, "mass": 0.3},
            "gripper": {"preset": "two_finger"},
            "task": {"disturbances": "shake", "disturbance_scale": 0.3},
            "solve": {"hold": "reactive"},  # the posture the reactive search finds; each test poses its own hold
        }
    )
    solver = GraspSolver()
    result = solver.solve(problem)
    assert result.postures, result.message
    post, contacts = result.postures[0], result.contacts
    gripper = solver.gripper(problem.gripper)
    points = contacts.points_m[post.assignment]
    inputs = HoldInputs(
        contacts.model,
        points,
        contacts.normals[post.assignment],
        gripper.pin_jacobians(post.base_transform, post.q, points),
        contacts.com_m,
        torque_limits_Nm(gripper, problem.solve.stage2),
        contacts.normal_floor_N,
        tuple(gripper.joint_names),
    )
    spec = problem.solve.stage2.hold
    return inputs, spec.wrenches(), np.array(spec.task_wrench), post.q.copy(), np.asarray(gripper.effort, float)


# -- checks of a returned load ---------------------------------------------------------------------------------
def check_load(inputs: HoldInputs, load: LoadHold, w: np.ndarray) -> None:
    """Equilibrium about the COM, the shrunk cones with the margin, tau = sum J^T [f; t n], the effort use."""
    f, t, n = load.forces_N, load.torsions_Nm, inputs.normals
    arms = inputs.points_m - inputs.com_m
    total = np.concatenate([f.sum(0), (np.cross(arms, f) + t[:, None] * n).sum(0)]) + w
    L = inputs.length
    size = max(float(np.abs(w[:3]).max()), float(np.abs(w[3:]).max()) / L, float(np.abs(f).max()))
    assert np.abs(total[:3]).max() <= 1e-8 * size
    assert np.abs(total[3:]).max() <= 1e-8 * size * L
    assert inputs.model.cone_violation(f, t, n).max() <= 1e-7 * size
    assert (-np.sum(f * n, axis=1)).min() >= inputs.min_normal_N - 1e-7 * size
    tau = sum(J.T @ np.concatenate([fi, ti * ni]) for J, fi, ti, ni in zip(inputs.jacobians, f, t, n, strict=True))
    assert np.allclose(load.tau_Nm, tau, rtol=0, atol=1e-10 * max(1.0, float(np.abs(tau).max())))
    fin = np.isfinite(inputs.effort_limit_Nm)
    use = float(np.max(np.abs(tau[fin]) / inputs.effort_limit_Nm[fin], initial=0.0))
    assert load.max_effort_use == pytest.approx(use, rel=1e-12, abs=1e-15)
    assert load.held == (use <= 1 + 1e-6)


def relative_change(a: HoldReport, b: HoldReport) -> float:
    """The largest change of a load's forces over that load's largest force."""
    return max(
        float(np.abs(x.forces_N - y.forces_N).max() / np.abs(y.forces_N).max())
        for x, y in zip(a.loads, b.loads, strict=True)
    )


# -- the stiffness model ---------------------------------------------------------------------------------------
def test_pinch_of_series_springs_by_hand():
    """Finger i (joint stiffness k_i) in series with its contact (k_c): squeeze, load share, displacement."""
    inputs = prismatic_pinch()
    k1, k2, kc = 1000.0, 3000.0, 5000.0
    sm = StiffnessModel.build(inputs, np.array([k1, k2]), ContactStiffness(kc, kc, 1.0))
    ks1, ks2 = 1 / (1 / k1 + 1 / kc), 1 / (1 / k2 + 1 / kc)
    squeeze = ks1 * ks2 / (ks1 + ks2)
    assert np.allclose(hand_jacobian(inputs), np.eye(2))  # each finger moving in: +f_n's motion
    assert np.allclose(sm.forces([1e-3, 0.0], np.zeros(6)), [1e-3 * squeeze] * 2)  # both contacts push
    assert np.allclose(sm.forces([0.0, 1e-3], np.zeros(6)), [1e-3 * squeeze] * 2)
    F = 2.0  # pushes the object towards finger 2: finger 2 takes ks2 / (ks1 + ks2) more, finger 1 as much less
    w = np.array([F, 0, 0, 0, 0, 0])
    assert np.allclose(sm.forces([0.0, 0.0], w), [-F * ks1 / (ks1 + ks2), F * ks2 / (ks1 + ks2)])
    assert np.allclose(sm.displacement([0.0, 0.0], w), [F / (ks1 + ks2), 0, 0, 0, 0, 0])
    assert np.allclose(sm.displacement([1e-3, 0.0], np.zeros(6))[0], 1e-3 * ks1 / (ks1 + ks2))  # pushed by finger 1
    assert sm.free_motions == 5 and sm.in_range(w) and not sm.in_range(np.array([0, 1.0, 0, 0, 0, 0]))
    x = np.array([0.7, 1.3])
    assert np.allclose(sm.torques(x), x)  # each motor pushes its finger into the object


@pytest.mark.parametrize("model", MODELS, ids=lambda m: f"{m.kind}-{m.limit_surface}")
@pytest.mark.parametrize("hand", ["cartesian", "three_finger"])
def test_setpoints_squeeze_and_loads_are_carried(model, hand, rng):
    inputs = cartesian_pinch(model, np.full(6, 1.0)) if hand == "cartesian" else three_finger(model)
    Kq = rng.uniform(2.0, 20.0, inputs.nq)
    sm = StiffnessModel.build(inputs, Kq, default_contact_stiffness(inputs, Kq))
    G = grasp_matrix(inputs)
    scale_A = np.abs(G).max() * np.abs(np.linalg.solve(sm.C, sm.Jc)).max()  # (A may be 0: nothing to squeeze)
    assert np.abs(G @ sm.A).max() <= 1e-10 * scale_A  # G A = 0: a setpoint only squeezes
    R = sm.range_basis  # G B = -I on the range of G (the whole space unless some motion is free)
    S = np.diag([1, 1, 1, 1 / inputs.length, 1 / inputs.length, 1 / inputs.length])
    proj = np.linalg.inv(S) @ R @ R.T @ S
    assert np.abs(G @ sm.B + proj).max() <= 1e-9
    if model.effective_kind == "soft" or (hand == "three_finger" and model.effective_kind == "hard"):
        assert sm.free_motions == 0 and np.abs(G @ sm.B + np.eye(6)).max() <= 1e-9
    x = rng.standard_normal(G.shape[1])
    f, t = model.split(x.reshape(len(inputs.normals), -1), inputs.normals)
    tau = sum(
        J.T @ np.concatenate([fi, ti * ni])
        for J, fi, ti, ni in zip(inputs.jacobians, f, t, inputs.normals, strict=True)
    )
    assert np.allclose(hand_jacobian(inputs).T @ x, tau)  # Jc^T x is the actuators' torque
    w = rng.standard_normal(6) * [1, 1, 1, 0.02, 0.02, 0.02]
    delta = rng.standard_normal(inputs.nq) * 0.01
    u = sm.displacement(delta, w)
    if sm.free_motions == 0:  # the contacts' springs: x = Kc (Jc dq - G^T u), dq = delta - Kq^-1 Jc^T x
        xs = sm.forces(delta, w)
        dq = delta - (hand_jacobian(inputs).T @ xs) / Kq
        Kc = np.linalg.inv(sm.C - (sm.Jc / Kq) @ sm.Jc.T)
        assert np.allclose(xs, Kc @ (sm.Jc @ dq - G.T @ u), atol=1e-9 * np.abs(xs).max())
        assert np.allclose(G @ xs + w, 0, atol=1e-9 * np.abs(xs).max())
    got = model_response(model, inputs.points_m, inputs.normals, inputs.jacobians, inputs.com_m, Kq,
                       default_contact_stiffness(inputs, Kq), delta, w)  # fmt: skip
    f, t = model.split(sm.forces(delta, w).reshape(len(inputs.normals), -1), inputs.normals)
    assert np.allclose(got[0], f) and np.allclose(got[1], t) and np.allclose(got[2], u)


def test_two_hard_contacts_leave_the_rotation_about_their_line_free():
    inputs = cartesian_pinch(HARD, np.full(6, 1.0))
    Kq = np.full(6, 10.0)
    sm = StiffnessModel.build(inputs, Kq, default_contact_stiffness(inputs, Kq))
    assert sm.free_motions == 1
    assert not sm.in_range(np.array([0, 0, 0, 0.01, 0, 0]))  # a moment about x: nothing resists it
    assert sm.in_range(np.array([0.3, -1.0, 2.0, 0, 0.01, -0.02]))


def test_default_contact_stiffness_and_joint_stiffness(rng):
    inputs = three_finger(SOFT)
    Kq = rng.uniform(1.0, 10.0, inputs.nq)
    Kq[0] = np.inf  # a rigid joint
    hand_normal = [
        1 / float(n @ J[:3] @ np.diag(1 / Kq) @ J[:3].T @ n)
        for J, n in zip(inputs.jacobians, inputs.normals, strict=True)
    ]
    c = default_contact_stiffness(inputs, Kq)
    assert c.normal_N_per_m == pytest.approx(10 * max(hand_normal))
    assert c.tangential_N_per_m == pytest.approx(0.8 * c.normal_N_per_m)
    assert c.torsional_Nm_per_rad == pytest.approx(c.normal_N_per_m * 0.005**2)
    thin = ContactModel("soft", torsion_m=0.001)  # a contact patch is at least 2 mm across
    assert default_contact_stiffness(replace(inputs, model=thin), Kq).torsional_Nm_per_rad == pytest.approx(
        c.normal_N_per_m * 0.002**2
    )
    rigid = default_contact_stiffness(inputs, np.full(inputs.nq, np.inf))
    assert math.isfinite(rigid.normal_N_per_m) and rigid.normal_N_per_m > 0
    Kq_default, source = joint_stiffness(np.array([0.5, 0.0, np.inf]), None)
    assert np.allclose(Kq_default[:1], 0.5 / DEFAULT_STIFFNESS_RAD) and np.all(np.isinf(Kq_default[1:]))
    assert "effort" in source
    jaw, source = joint_stiffness(np.array([0.5, 20.0]), None, np.array([False, True]))  # a revolute joint, a jaw
    assert np.allclose(jaw, [0.5 / 0.1, 20.0 / 0.05]) and "prismatic joints: effort / 0.05 m" in source
    given, source = joint_stiffness(np.ones(3), np.array([3.0, np.inf, 5.0]))
    assert np.array_equal(given, [3.0, np.inf, 5.0]) and source == "[gripper] stiffness"
    assert np.array_equal(inverse_stiffness(given), [1 / 3, 0.0, 0.2])
    with pytest.raises(GripperError):
        inverse_stiffness(np.array([1.0, 0.0]))
    limits = replace(inputs, effort_limit_Nm=np.array([0.0, np.nan, 2.0, *[np.inf] * 6])).effort_limit_Nm
    assert np.array_equal(limits[:3], [np.inf, np.inf, 2.0])  # no usable limit: none (as stage 2's)


# -- reactive holds --------------------------------------------------------------------------------------------
def test_reactive_pinch_in_closed_form():
    """Weight W between two Cartesian fingers: each carries W/2 up, squeezes W / (2 mu); s = the worse joint."""
    lim = np.array([2.0, 3.0, 1.5, 2.0, 3.0, 1.5])
    inputs = cartesian_pinch(HARD, lim, floor=0.1)
    W = 3.0
    loads = [("down", np.array([0, 0, -W, 0, 0, 0.0])), ("light", np.array([0, 0, -1, 0, 0, 0.0]))]
    rep = reactive_hold(inputs, loads)
    heavy, light = rep.loads
    assert heavy.max_effort_use == pytest.approx(max(W / (2 * 0.5) / 2.0, W / 2 / 1.5), rel=1e-7)
    assert not heavy.held and heavy.reason.startswith("needs 1.5x joint f") and "_x's effort" in heavy.reason
    assert light.held and light.max_effort_use == pytest.approx(max(1 / (2 * 0.5) / 2.0, 0.5 / 1.5), rel=1e-7)
    for load, (_, w) in zip(rep.loads, loads, strict=True):
        check_load(inputs, load, w)


@pytest.mark.parametrize("size", [1e-3, 1.0, 1e5])
def test_reactive_scale_of_loads(size):
    """The effort use is homogeneous in the load (no margin): 1e-3 N and 1e5 N solve alike."""
    inputs = cartesian_pinch(HARD, np.full(6, 1.0))
    w = size * np.array([0.2, 0.3, -1.0, 0.0, 0.001, 0.002])
    (load,) = reactive_hold(inputs, [("w", w)]).loads
    (unit,) = reactive_hold(inputs, [("w", w / size)]).loads
    assert load.max_effort_use == pytest.approx(size * unit.max_effort_use, rel=1e-6)
    check_load(inputs, load, w)


def _pyramid_bound(inputs: HoldInputs, w: np.ndarray, inner: bool, sides: int = 64) -> float:
    """The least effort use with the friction cones replaced by pyramids (hard contacts), by HiGHS."""
    n, nq = len(inputs.normals), inputs.nq
    mu = inputs.model.mu_eff * (math.cos(math.pi / sides) if inner else 1.0)
    rows, rhs = [], []
    for i, nrm in enumerate(inputs.normals):
        t1, t2 = tangent_basis(nrm)
        for phi in np.linspace(0, 2 * math.pi, sides, endpoint=False):
            r = np.zeros(3 * n + 1)
            r[3 * i : 3 * i + 3] = math.cos(phi) * t1 + math.sin(phi) * t2 + mu * nrm  # d . f <= mu f_n
            rows.append(r)
            rhs.append(0.0)
        r = np.zeros(3 * n + 1)
        r[3 * i : 3 * i + 3] = nrm  # f_n >= floor
        rows.append(r)
        rhs.append(-inputs.min_normal_N)
    JT = np.hstack([J[:3].T for J in inputs.jacobians])  # (nq, 3n)
    for j in range(nq):
        for sign in (1.0, -1.0):
            r = np.zeros(3 * n + 1)
            r[: 3 * n], r[-1] = sign * JT[j], -inputs.effort_limit_Nm[j]
            rows.append(r)
            rhs.append(0.0)
    arms = inputs.points_m - inputs.com_m
    G = np.hstack([np.vstack([np.eye(3), skew(a)]) for a in arms])
    c = np.zeros(3 * n + 1)
    c[-1] = 1.0
    res = linprog(c, np.array(rows), np.array(rhs), np.hstack([G, np.zeros((6, 1))]), -w, bounds=(None, None))
    assert res.status == 0, res.message
    return float(res.x[-1])


def test_reactive_optimum_lies_between_pyramid_bounds():
    inputs = three_finger(HARD)
    loads = [*shake(), ("twist", np.array([0.5, -0.3, -WEIGHT_N, 0.01, -0.02, 0.015]))]
    for load, (_, w) in zip(reactive_hold(inputs, loads).loads, loads, strict=True):
        check_load(inputs, load, w)
        lower, upper = _pyramid_bound(inputs, w, inner=False), _pyramid_bound(inputs, w, inner=True)
        assert lower - 1e-7 <= load.max_effort_use <= upper + 1e-7
        assert upper <= 1.01 * lower  # the bounds are tight: the optimum is pinned to 1 %


def _cvxpy_least_use(inputs: HoldInputs, w: np.ndarray) -> float:
    """The least effort use with soft elliptic contacts, by cvxpy and SCS (a solver graspopt does not use)."""
    n, model = len(inputs.normals), inputs.model
    mu, gam = model.mu_eff, model.torsion_eff_m
    f, t, s = cp.Variable((n, 3)), cp.Variable(n), cp.Variable()
    cons, force, moment, tau = [], 0, 0, 0
    for i, (p, nrm, J) in enumerate(zip(inputs.points_m - inputs.com_m, inputs.normals, inputs.jacobians, strict=True)):
        fn = -nrm @ f[i]
        cons += [
            fn >= inputs.min_normal_N,
            cp.SOC(fn, cp.hstack([(f[i] + fn * nrm) / mu, cp.reshape(t[i] / gam, (1,), order="C")])),
        ]
        force = force + f[i]
        moment = moment + skew(p) @ f[i] + t[i] * nrm
        tau = tau + J[:3].T @ f[i] + J[3:].T @ nrm * t[i]
    fin = np.isfinite(inputs.effort_limit_Nm)
    cons += [force + w[:3] == 0, moment + w[3:] == 0, cp.abs(tau[fin]) <= s * inputs.effort_limit_Nm[fin]]
    prob = cp.Problem(cp.Minimize(s), cons)
    prob.solve(solver=cp.SCS, eps_abs=1e-9, eps_rel=1e-9, max_iters=200_000)
    assert prob.status == "optimal", prob.status
    return float(s.value)


def test_reactive_paper_hand_against_cvxpy(paper_grasp):
    inputs, loads, w0, _, _ = paper_grasp
    named = [("task", w0), *loads]
    for load, (_, w) in zip(reactive_hold(inputs, named).loads, named, strict=True):
        check_load(inputs, load, w)
        assert load.max_effort_use == pytest.approx(_cvxpy_least_use(inputs, w), rel=1e-4)


def test_reactive_loads_friction_cannot_hold():
    """A wedge pulled down out of the pinch (friction 0.5 < tan 45), a frictionless pinch pushed sideways."""
    pulled = np.array([0, 0, -1.0, 0, 0, 0])
    for inputs, w in [(wedge(HARD), pulled), (cartesian_pinch(ContactModel("frictionless"), np.ones(6)), pulled)]:
        (load,) = reactive_hold(inputs, [("out", w)]).loads
        assert not load.held and load.reason.startswith(NO_FORCES)
        assert load.max_effort_use == math.inf and np.all(load.forces_N == 0) and np.all(load.tau_Nm == 0)
    (up,) = reactive_hold(wedge(HARD), [("in", -pulled)]).loads  # pushed into the pinch: the fingers hold it
    assert up.held
    check_load(wedge(HARD), up, -pulled)


def test_reactive_without_limits_least_forces():
    inputs = replace(three_finger(SOFT), effort_limit_Nm=np.full(9, np.inf))
    (load,) = reactive_hold(inputs, [("w", np.array([0, 0, -WEIGHT_N, 0, 0, 0]))]).loads
    assert load.held and load.max_effort_use == 0.0
    from graspopt.stage1.forces import least_forces

    ref = least_forces(SOFT, inputs.points_m - inputs.com_m, inputs.normals, np.array([0, 0, -WEIGHT_N, 0, 0, 0]),
                       inputs.length, inputs.min_normal_N)  # fmt: skip
    assert np.allclose(load.forces_N, ref.forces_N, atol=1e-4 * WEIGHT_N)


def test_reactive_load_beyond_the_effort(paper_grasp):
    inputs, _, w0, _, _ = paper_grasp
    (load,) = reactive_hold(inputs, [("heavy", 1000 * w0)]).loads
    assert not load.held and load.max_effort_use > 1
    assert "effort" in load.reason and any(name in load.reason for name in inputs.joint_names)


# -- passive holds ---------------------------------------------------------------------------------------------
def test_passive_pinch_in_closed_form():
    """Frictionless pinch, fingers k1 < k2: a push F along x loads finger 2 by b F and unloads finger 1 by a F.

    With a = ks1 / (ks1 + ks2), b = ks2 / (ks1 + ks2) (ks: a finger in series with its contact) and loads
    +-F, the least squeeze keeps finger 2 at the margin under -F: t = floor + b F; the worst joint is finger
    2's under +F, at t + b F (under -F finger 1's, at t + a F). t is made by
    (delta_1 + delta_2) ks1 ks2 / (ks1 + ks2).
    """
    floor, F, lim = 0.2, 1.5, 10.0
    inputs = prismatic_pinch(floor, lim)
    Kq = np.array([1000.0, 3000.0])
    contact = ContactStiffness(5000.0, 4000.0, 1.0)
    ks1, ks2 = 1 / (1 / Kq[0] + 1 / 5000.0), 1 / (1 / Kq[1] + 1 / 5000.0)
    a, b = ks1 / (ks1 + ks2), ks2 / (ks1 + ks2)
    loads = [("+x", np.array([F, 0, 0, 0, 0, 0])), ("-x", np.array([-F, 0, 0, 0, 0, 0]))]
    rep = passive_hold(inputs, loads, np.zeros(6), Kq, contact, np.array([0.1, -0.2]), "given")
    squeeze = floor + b * F
    assert rep.held and rep.contact_stiffness == contact and rep.stiffness_source == "given"
    push, pull = rep.loads
    assert np.allclose(-np.sum(push.forces_N * inputs.normals, axis=1), [squeeze - a * F, squeeze + b * F])
    assert np.allclose(-np.sum(pull.forces_N * inputs.normals, axis=1), [squeeze + a * F, squeeze - b * F])
    assert push.max_effort_use == pytest.approx((squeeze + b * F) / lim, rel=1e-6)
    assert pull.max_effort_use == pytest.approx((squeeze + a * F) / lim, rel=1e-6)
    for load in rep.loads:
        check_load(inputs, load, load.wrench)
        assert load.displacement_m[0] * load.wrench[0] > 0  # pushed along +x, it moves along +x
    delta = rep.setpoints - np.array([0.1, -0.2])
    assert (delta[0] + delta[1]) * ks1 * ks2 / (ks1 + ks2) == pytest.approx(squeeze, rel=1e-6)


def _passive(inputs, loads, w0, Kq, contact=None):
    return passive_hold(inputs, loads, w0, Kq, contact, np.zeros(inputs.nq), "test")


def _synthetic_three_finger():
    inputs = three_finger(SOFT)
    return inputs, shake(), np.array([0, 0, -WEIGHT_N, 0, 0, 0]), np.full(inputs.nq, 5.0)


def test_passive_loads_check_out(paper_grasp):
    inputs, loads, w0, q, effort = paper_grasp
    Kq, source = joint_stiffness(effort, None)
    rep = passive_hold(inputs, loads, w0, Kq, None, q, source)
    assert rep.mode == "passive" and rep.held, [ld.reason for ld in rep.loads]
    assert [ld.name for ld in rep.loads] == [name for name, _ in loads]
    assert np.array_equal(rep.stiffness_Nm_per_rad, Kq) and rep.contact_stiffness == default_contact_stiffness(
        inputs, Kq
    )
    delta = rep.setpoints - q
    sm = StiffnessModel.build(inputs, Kq, rep.contact_stiffness)
    for load, (_, w) in zip(rep.loads, loads, strict=True):
        check_load(inputs, load, w)
        f, t, _ = model_response(inputs.model, inputs.points_m, inputs.normals, inputs.jacobians, inputs.com_m, Kq,
                            rep.contact_stiffness, delta, w)  # fmt: skip
        assert np.allclose(f, load.forces_N, atol=1e-9) and np.allclose(t, load.torsions_Nm, atol=1e-12)
        assert np.allclose(load.displacement_m, sm.displacement(delta, w))
        reactive = reactive_hold(inputs, [("w", w)]).loads[0]  # one setpoint for all: never better than its own
        assert reactive.max_effort_use <= load.max_effort_use + 1e-6


@pytest.mark.parametrize("grasp", ["paper", "three_finger"])
def test_passive_forces_barely_depend_on_the_contact_normal_stiffness(grasp, paper_grasp):
    if grasp == "paper":
        inputs, loads, w0, _, effort = paper_grasp
        Kq = joint_stiffness(effort, None)[0]
    else:
        inputs, loads, w0, Kq = _synthetic_three_finger()
    base = _passive(inputs, loads, w0, Kq)
    assert base.held
    c = base.contact_stiffness
    for factor in (0.3, 3.0):
        other = _passive(inputs, loads, w0, Kq, replace(c, normal_N_per_m=factor * c.normal_N_per_m))
        assert other.held and relative_change(other, base) < 0.10


@pytest.mark.parametrize("grasp", ["paper", "three_finger"])
def test_passive_stiffer_joints_need_proportionally_smaller_offsets(grasp, paper_grasp):
    """Kq x 10 (and the default contact stiffness with it): the same forces from delta / 10.

    From 10 x to 100 x the default, where the motion bound is slack in both (it is absolute: it binds a soft hand).
    """
    if grasp == "paper":
        inputs, loads, w0, _, effort = paper_grasp
        Kq = 10 * joint_stiffness(effort, None)[0]
    else:
        inputs, loads, w0, Kq = _synthetic_three_finger()
        Kq = 10 * Kq
    base, stiff = _passive(inputs, loads, w0, Kq), _passive(inputs, loads, w0, 10 * Kq)
    assert max(ld.translation_m for ld in base.loads) < 0.9 * MAX_TRANSLATION_M
    assert max(ld.rotation_deg for ld in base.loads) < 0.9 * MAX_ROTATION_DEG
    assert stiff.contact_stiffness.normal_N_per_m == pytest.approx(10 * base.contact_stiffness.normal_N_per_m)
    # the offsets to Clarabel's accuracy over two programs (1.4e-5 of the largest seen; allowed 1e-4, as below)
    assert np.allclose(stiff.setpoints, base.setpoints / 10, atol=1e-4 * np.abs(base.setpoints).max())
    assert relative_change(stiff, base) < 1e-5  # the same optimum, to Clarabel's tolerance over two programs
    for a, b in zip(stiff.loads, base.loads, strict=True):
        assert np.allclose(a.displacement_m, b.displacement_m / 10, atol=1e-4 * np.abs(b.displacement_m).max())


def _bounded_least_use(inputs, loads, w0, Kq):
    """The passive program with the motion bound, by cvxpy (SCS): the least effort use over setpoint offsets."""
    sm = StiffnessModel.build(inputs, Kq, default_contact_stiffness(inputs, Kq))
    mu, gam = inputs.model.mu_eff, inputs.model.torsion_eff_m
    delta, s = cp.Variable(inputs.nq), cp.Variable()
    U = sm.motion_per_offset()
    fin = np.isfinite(inputs.effort_limit_Nm)
    cons = []
    for w in [w0] + [w for _, w in loads]:
        x = sm.A @ delta + sm.B @ w
        u = U @ delta + sm.Kg_inv @ w
        for i, nrm in enumerate(inputs.normals):
            f, t = x[4 * i : 4 * i + 3], x[4 * i + 3]
            fn = -(f @ nrm)
            cons += [fn >= inputs.min_normal_N,  # held with less normal force (NORMAL_MARGIN)
                     cp.SOC((1 - NORMAL_MARGIN) * fn,
                            cp.hstack([(f + fn * nrm) / mu, cp.reshape(t / gam, (1,), order="C")]))]  # fmt: skip
        cons += [cp.norm(u[:3]) <= MAX_TRANSLATION_M, cp.norm(u[3:]) <= np.radians(MAX_ROTATION_DEG)]
        cons.append(cp.abs((sm.Jc.T @ x)[fin]) <= s * inputs.effort_limit_Nm[fin])
    cp.Problem(cp.Minimize(s), cons).solve(solver=cp.SCS, eps_abs=1e-10, eps_rel=1e-10, max_iters=400_000)
    return float(s.value)


def test_passive_setpoint_keeps_every_predicted_motion_within_the_model_s_range(paper_grasp):
    """At the default stiffness the bound binds: every motion within it, the effort use cvxpy's least."""
    inputs, loads, w0, _, effort = paper_grasp
    Kq = joint_stiffness(effort, None)[0]
    rep = _passive(inputs, loads, w0, Kq)
    assert rep.held
    for ld in rep.loads:
        assert ld.translation_m <= MAX_TRANSLATION_M * (1 + 1e-6) and ld.rotation_deg <= MAX_ROTATION_DEG * (1 + 1e-6)
    assert max(ld.max_effort_use for ld in rep.loads) == pytest.approx(
        _bounded_least_use(inputs, loads, w0, Kq), rel=1e-3, abs=1e-4
    )


def test_passive_loads_hold_with_a_quarter_less_normal_force(paper_grasp):
    """The stiffness model's forces are an estimate: each load stays in the cones with (1 - NORMAL_MARGIN) of every
    normal force, and asking no margin needs no more effort."""
    assert NORMAL_MARGIN == pytest.approx(0.15)
    inputs, loads, w0, _, effort = paper_grasp
    Kq = joint_stiffness(effort, None)[0]
    rep, bare = _passive(inputs, loads, w0, Kq), passive_hold(inputs, loads, w0, Kq, None, np.zeros(inputs.nq), "", 0.0)
    assert rep.held and bare.held
    for ld in rep.loads:
        fn = -np.sum(ld.forces_N * inputs.normals, axis=1)
        weaker = ld.forces_N + NORMAL_MARGIN * fn[:, None] * inputs.normals  # tangential part and torsion kept
        assert inputs.model.cone_violation(weaker, ld.torsions_Nm, inputs.normals).max() <= 1e-6 * fn.max()
    assert max(ld.max_effort_use for ld in bare.loads) <= max(ld.max_effort_use for ld in rep.loads) + 1e-9


def test_passive_too_soft_a_hand_moves_the_object_beyond_the_model_s_range(paper_grasp):
    """A hand 1000 x softer would let the loads move the object by centimetres: no load is held, and why."""
    inputs, loads, w0, _, effort = paper_grasp
    rep = _passive(inputs, loads, w0, joint_stiffness(effort, None)[0] / 1000)
    assert not any(ld.held for ld in rep.loads)
    assert all("1.5 mm and 3 deg" in ld.reason for ld in rep.loads)
    assert motion_problem(np.array([0.0, 0.002, 0.0, 0.0, 0.0, 0.0])).startswith("the stiffness model predicts")
    assert motion_problem(np.array([0.001, 0.0, 0.0, 0.0, 0.02, 0.0])) == ""


def test_passive_load_beyond_the_effort(paper_grasp):
    inputs, loads, w0, q, effort = paper_grasp
    Kq, _ = joint_stiffness(effort, None)
    rep = passive_hold(inputs, [*loads, ("heavy", 1000 * w0)], w0, Kq, None, q)
    heavy = rep.loads[-1]
    assert not rep.held and not heavy.held and heavy.max_effort_use > 1
    assert "effort" in heavy.reason and any(name in heavy.reason for name in inputs.joint_names)
    check_load(inputs, heavy, 1000 * w0)


def test_passive_names_the_load_no_setpoint_holds():
    """The wedge (friction 0.5 < tan 45) at rest, without a margin: its only squeeze (along x) leaves the cones.

    Pushed sideways no setpoint holds it; pushed into the fingers a squeeze would, but not the one at rest.
    """
    inputs = replace(wedge(HARD), min_normal_N=0.0)
    into, push = ("into", np.array([0, 0, 1.0, 0, 0, 0])), ("push", np.array([1.0, 0, 0, 0, 0, 0]))
    Kq = np.full(6, 10.0)
    rep = _passive(inputs, [into, push], np.zeros(6), Kq)
    assert not rep.held and all(ld.max_effort_use == math.inf and np.all(ld.forces_N == 0) for ld in rep.loads)
    assert "no setpoint holds push" in rep.loads[0].reason and "no setpoint holds it" in rep.loads[1].reason
    (alone,) = _passive(inputs, [into], np.zeros(6), Kq).loads
    assert not alone.held and "together" in alone.reason
    (own,) = _passive(inputs, [into], into[1], Kq).loads  # the task pushed in too: the squeeze holds both
    assert own.held
    check_load(inputs, own, into[1])


def test_passive_free_motion_is_not_held_and_does_not_constrain_the_rest():
    inputs = cartesian_pinch(HARD, np.full(6, 5.0), floor=0.1)
    loads = [*shake(1.0), ("spin", np.array([0, 0, 0, 0.01, 0, 0]))]
    rep = _passive(inputs, loads, np.array([0, 0, -1.0, 0, 0, 0]), np.full(6, 1e4))  # 1 N moves it 0.1 mm
    *held, spin = rep.loads
    assert all(ld.held for ld in held) and not spin.held and "do not resist" in spin.reason
    for load, (_, w) in zip(held, loads[:-1], strict=True):
        check_load(inputs, load, w)


def test_passive_task_load_over_effort_fails_every_load():
    """The task (5 N down) needs 2.5x the z joints; a small push alone would be within every limit."""
    inputs = cartesian_pinch(HARD, [10.0, 10.0, 1.0, 10.0, 10.0, 1.0], floor=0.1)
    rep = _passive(
        inputs, [("small", np.array([0.1, 0, 0, 0, 0, 0]))], np.array([0, 0, -5.0, 0, 0, 0]), np.full(6, 1e4)
    )
    (small,) = rep.loads
    assert not small.held and "the task's own load" in small.reason and "effort" in small.reason


def test_passive_rigid_and_unlimited_joints():
    """A rigid joint (Kq = inf) goes where it is told; an unlimited one does not count; a rigid hand works too."""
    inputs, loads, w0, Kq = _synthetic_three_finger()
    Kq = Kq.copy()
    Kq[[0, 4]] = np.inf
    inputs = replace(inputs, effort_limit_Nm=np.where(np.arange(9) == 1, np.inf, inputs.effort_limit_Nm))
    for stiffness in (Kq, np.full(9, np.inf)):
        rep = _passive(inputs, loads, w0, stiffness)
        assert rep.held and np.all(np.isfinite(rep.setpoints))
        for load, (_, w) in zip(rep.loads, loads, strict=True):
            check_load(inputs, load, w)
