"""Stage 1 against independent numbers: the paper's case studies, an ellipsoid, a box."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import CASE1, CASE2, PAPER_MASS_KG, least_force_options
from reference import convex_forces, kkt_residuals
from test_quality import independent_force_closure, shrunk

from graspopt import Box, ContactModel, Cylinder, Ellipsoid, Sphere, Stage1Options, Task
from graspopt.checks.quality import FORCE_CLOSURE_SAFETY, force_closure
from graspopt.stage1 import ContactSynthesizer
from graspopt.stage1.cones import CLOSURE_SAFETY, n_polar

SOFT = ContactModel("soft", mu=0.9, torsion_m=0.005, safety=1.25)
CASES = {
    "case1": (Sphere(0.05, PAPER_MASS_KG), CASE1, SOFT),
    "case2": (Sphere(0.05, PAPER_MASS_KG), CASE2, SOFT),
    "ellipsoid": (Ellipsoid([0.06, 0.04, 0.03], 0.3), Task(force_N=[2.0, 0.0, 0.0], moment_Nm=[0.0, 0.0, 0.05]), SOFT),
    "box": (Box([0.08, 0.05, 0.04], 0.4), Task(moment_Nm=[0.0, 0.1, 0.0]), ContactModel("hard", mu=0.6)),
    # faces to choose: the best pair is top and bottom, not the two ends the push points along
    "box_push": (Box([0.05, 0.04, 0.04], 0.2), Task(force_N=[0.5, 0.0, 0.0]), SOFT),
}
N_CONTACTS = {"box": 3}


def _options(name: str) -> Stage1Options:
    return least_force_options(n_contacts=N_CONTACTS.get(name, 2))


@pytest.fixture(scope="module")
def results(synthesizer: ContactSynthesizer):
    return {name: synthesizer.synthesize(s, t, m, _options(name)) for name, (s, t, m) in CASES.items()}


@pytest.mark.parametrize("name", CASES)
def test_answer_is_in_equilibrium_inside_the_cones_and_on_the_surface(results, name):
    shape, task, model = CASES[name]
    res = results[name]
    assert res.status == "success", res.message
    c = res.best
    w = task.external_wrench(shape.mass_kg)
    r = np.concatenate([c.forces_N.sum(0) + w[:3], (np.cross(c.points_m, c.forces_N) + c.moments_Nm).sum(0) + w[3:]])
    assert np.linalg.norm(r) < 1e-8
    np.testing.assert_allclose(shape.signed_distance(c.points_m), 0.0, atol=1e-10)
    fn = -np.sum(c.forces_N * c.normals, axis=1)
    ft = np.linalg.norm(c.forces_N + fn[:, None] * c.normals, axis=1)
    assert np.all(fn >= -1e-9)
    assert np.all(ft <= model.mu_eff * fn + 1e-8)
    assert np.all(np.abs(c.torsions_Nm) <= model.torsion_eff_m * fn + 1e-10)
    for i in range(len(c.points_m)):
        for j in range(i + 1, len(c.points_m)):
            assert np.linalg.norm(c.points_m[i] - c.points_m[j]) >= 0.01 - 1e-9


@pytest.mark.parametrize("name", CASES)
def test_force_closure_is_confirmed_independently(results, name):
    shape, _, model = CASES[name]
    c = results[name].best
    L = shape.characteristic_length
    assert independent_force_closure(c.points_m, c.normals, shrunk(model, FORCE_CLOSURE_SAFETY), L)
    fc = force_closure(c.points_m, c.normals, model, L)
    assert fc.closed, fc.reason
    assert fc.rank == 6 and fc.sigma_min > 1e-3


@pytest.mark.parametrize("name", CASES)
def test_forces_equal_the_convex_optimum_at_the_same_contacts(results, name):
    shape, task, model = CASES[name]
    c = results[name].best
    f_ref, t_ref, obj_ref = convex_forces(
        c.points_m, c.normals, model, task.external_wrench(shape.mass_kg), shape.characteristic_length
    )
    scale = np.linalg.norm(f_ref)
    assert np.linalg.norm(c.forces_N - f_ref) <= 1e-6 * scale
    assert np.linalg.norm(c.torsions_Nm - t_ref) <= 1e-6 * scale * shape.characteristic_length
    assert c.objective == pytest.approx(obj_ref, rel=1e-6)
    # and exactly: the KKT conditions in numpy, with the multiplier graspopt reports and with a fitted one
    w, L = task.external_wrench(shape.mass_kg), shape.characteristic_length
    assert c.force_status == "optimal"
    for y in (c.equilibrium_multiplier, None):
        kkt = kkt_residuals(c.points_m, c.normals, c.forces_N, c.torsions_Nm, model, w, L, y)
        assert kkt.worst() <= 1e-8, kkt


@pytest.mark.parametrize("name", CASES)
def test_no_random_start_beats_the_answer(results, synthesizer, name, rng):
    """Global quality of the seeding: 70 random IPOPT starts on the same NLP."""
    shape, task, model = CASES[name]
    opts = _options(name)
    best = results[name].best
    nlp, _ = synthesizer.problem(shape, model, opts)
    w = task.external_wrench(shape.mass_kg)
    L = shape.characteristic_length
    F_s = max(np.linalg.norm(w[:3]), np.linalg.norm(w[3:]) / L)
    w_hat = np.concatenate([w[:3] / F_s, w[3:] / (F_s * L)])
    ours = best.objective / F_s**2
    n = opts.n_contacts
    better = []
    converged = 0
    for _ in range(70):
        pts, patches = shape.sample(rng.random((n, shape.coord_dim)))
        z = np.concatenate([rng.uniform(0, 2, (n, 1)), rng.uniform(-0.5, 0.5, (n, n_polar(model) - 1))], axis=1)[
            :, : n_polar(model)
        ]
        lam = rng.uniform(-1, 1, (n, model.n_vars))
        p = nlp.parameters(shape, w_hat, model, opts.min_contact_distance_m, patches)
        out = nlp.solve_from(nlp.pack(pts / L, z, lam), p)
        if out.converged and nlp.solver.violation(out.x, p) < 1e-8:
            converged += 1
            if out.objective < ours * (1 - 1e-4):
                better.append(out.objective)
    assert converged >= 10
    assert not better, f"{len(better)} random starts beat graspopt: {sorted(better)[:3]} < {ours}"


def test_box_push_is_held_from_top_and_bottom(results):
    c = results["box_push"].best
    np.testing.assert_allclose(sorted(c.points_m[:, 2]), [-0.02, 0.02], atol=1e-12)


def test_case1_contacts_lie_in_the_yz_plane(results):
    c = results["case1"].best
    np.testing.assert_allclose(c.points_m[:, 0], 0.0, atol=1e-9)
    np.testing.assert_allclose(c.forces_N[:, 0], 0.0, atol=1e-8)
    # one contact above the equator, one below: the paper's "upper and lower parts"
    assert c.points_m[0, 2] > 0 > c.points_m[1, 2]
    assert "rotation" in results["case1"].message


def test_case2_contacts_both_lie_below_the_equator(results):
    c = results["case2"].best
    assert np.all(c.points_m[:, 2] < 0)
    # symmetric about the vertical: equal vertical forces carrying the weight
    np.testing.assert_allclose(c.forces_N[:, 2], 2.5, rtol=1e-7)


def test_case1_is_case2_rotated(results):
    """A sphere under a central force is the same problem for every load direction."""
    a = results["case1"].best.objective / (10**2 + 5**2)
    b = results["case2"].best.objective / 5**2
    assert a == pytest.approx(b, rel=1e-7)


def test_new_task_reuses_the_built_problem(synthesizer, paper_sphere, soft):
    synthesizer.synthesize(paper_sphere, CASE1, soft)
    again = synthesizer.synthesize(paper_sphere, Task(force_N=[3.0, -2.0, 1.0], moment_Nm=[0.0, 0.05, 0.0]), soft)
    assert again.build_time == 0.0
    assert again.status == "success"


def test_same_seed_gives_the_same_answer(paper_sphere, soft):
    a = ContactSynthesizer().synthesize(paper_sphere, CASE1, soft, least_force_options(seed=7))
    b = ContactSynthesizer().synthesize(paper_sphere, CASE1, soft, least_force_options(seed=7))
    np.testing.assert_array_equal(a.best.points_m, b.best.points_m)
    np.testing.assert_array_equal(a.best.forces_N, b.best.forces_N)


def test_equilibrium_variant_is_cheaper_or_equal(synthesizer, paper_sphere, soft):
    fc = synthesizer.synthesize(paper_sphere, CASE2, soft)
    eq = synthesizer.synthesize(paper_sphere, CASE2, soft, least_force_options(stability="equilibrium"))
    assert eq.status == "success"
    assert eq.best.objective <= fc.best.objective * (1 + 1e-9)
    # without stability each contact just carries half the weight straight up, anywhere the
    # vertical lies inside its cone (a degenerate family, the paper's Definition 1 alone)
    assert eq.best.objective == pytest.approx(2 * 2.5**2, rel=1e-6)
    np.testing.assert_allclose(eq.best.forces_N, [[0, 0, 2.5], [0, 0, 2.5]], atol=1e-6)
    angle = np.arccos(-eq.best.normals[:, 2])
    assert np.all(angle <= np.arctan(soft.mu_eff) + 1e-6)


def test_spherical_chart_agrees_with_cartesian(synthesizer, paper_sphere, soft):
    cart = synthesizer.synthesize(paper_sphere, CASE1, soft)
    sph = synthesizer.synthesize(paper_sphere, CASE1, soft, least_force_options(chart="spherical"))
    assert sph.status == "success"
    assert sph.best.objective == pytest.approx(cart.best.objective, rel=1e-6)


@pytest.mark.parametrize("n", [3, 4])
def test_more_contacts_never_need_more_force(synthesizer, paper_sphere, soft, n):
    two = synthesizer.synthesize(paper_sphere, CASE2, soft)
    more = synthesizer.synthesize(paper_sphere, CASE2, soft, least_force_options(n_contacts=n))
    assert more.status == "success", more.message
    assert more.best.objective <= two.best.objective * (1 + 1e-6)


def test_cylinder_and_elliptic_limit_surface(synthesizer):
    cyl = Cylinder(0.03, 0.1, 0.3)
    model = ContactModel("soft", mu=0.8, torsion_m=0.004, limit_surface="elliptic")
    res = synthesizer.synthesize(cyl, Task(force_N=[1.0, 0.0, 0.0]), model, least_force_options())
    assert res.status == "success", res.message
    c = res.best
    _, _, obj = convex_forces(c.points_m, c.normals, model, Task(force_N=[1.0, 0, 0]).external_wrench(0.3), 0.05)
    assert c.objective == pytest.approx(obj, rel=1e-6)


@pytest.mark.parametrize(
    ("model", "n", "task", "words"),
    [
        (ContactModel("frictionless"), 2, CASE2, "at least 7"),
        (ContactModel("hard", mu=0.9), 2, CASE2, "two hard-finger"),
        (ContactModel("hard", mu=0.0), 3, CASE2, "at least 7"),
    ],
)
def test_impossible_force_closure_is_an_answer(synthesizer, paper_sphere, model, n, task, words):
    res = synthesizer.synthesize(paper_sphere, task, model, least_force_options(n_contacts=n))
    assert res.status == "infeasible"
    assert words in res.message
    assert res.candidates == []
    assert res.proof == "analytic"


@pytest.mark.parametrize(
    ("shape", "stability", "moment"),
    [
        (Cylinder(0.03, 0.1, 0.3), "force_closure", [0.0, 0.0, 0.0]),
        (Cylinder(0.03, 0.1, 0.3), "equilibrium", [0.0, 0.0, 0.02]),
        (Ellipsoid([0.04, 0.04, 0.06], 0.3), "equilibrium", [0.0, 0.0, -0.01]),
        (Ellipsoid([0.06, 0.03, 0.03], 0.3), "force_closure", [0.0, 0.0, 0.0]),
    ],
)
def test_frictionless_surfaces_of_revolution_resist_no_moment_about_their_axis(synthesizer, shape, stability, moment):
    """Every normal of a surface of revolution meets its axis or parallels it (checked here on 500 points)."""
    rng = np.random.default_rng(0)
    pts, patches = shape.sample(rng.random((500, shape.coord_dim)))
    arms = np.abs(np.cross(pts, shape.normals(pts, patches))).max(axis=0)
    assert arms.min() < 1e-15  # one coordinate axis gets no moment from any contact
    task = Task(moment_Nm=moment)
    res = synthesizer.synthesize(shape, task, ContactModel("frictionless"), least_force_options(7, stability))
    assert (res.status, res.reason_code, res.proof) == ("infeasible", "frictionless_axisymmetric", "analytic")
    assert "axis" in res.message


def test_frictionless_box_placements_are_certified_infeasible(synthesizer):
    """A load three frictionless contacts on this box cannot hold: confirmed by HiGHS, one LP per face assignment.

    With a contact on face k (outward normal n_k, half-extents h), f = -f_n n_k and the
    moment n_k x q with q = f_n p: the face is a polyhedral cone in (f_n, q).
    """
    from itertools import combinations_with_replacement

    from scipy.optimize import linprog

    box = Box([0.0727, 0.0503, 0.1325], 0.516)
    task = Task(force_N=[2.6, 0.8, -0.3], moment_Nm=[-0.01, 0.05, -0.11])
    res = synthesizer.synthesize(box, task, ContactModel("frictionless"), least_force_options(3, "equilibrium"))
    assert (res.status, res.reason_code, res.proof) == ("infeasible", "no_placement", "certificate"), res.message
    w, h = task.external_wrench(box.mass_kg), box.size_m / 2
    for faces in combinations_with_replacement(range(6), 3):
        A_eq, b_eq, A_ub = np.zeros((9, 12)), np.concatenate([-w, np.zeros(3)]), []
        for i, k in enumerate(faces):
            a, nk = k // 2, np.eye(3)[k // 2] * (1 if k % 2 == 0 else -1)
            A_eq[:3, 4 * i] = -nk
            A_eq[3:6, 4 * i + 1 : 4 * i + 4] = [[0, -nk[2], nk[1]], [nk[2], 0, -nk[0]], [-nk[1], nk[0], 0]]
            A_eq[6 + i, 4 * i + 1 + a], A_eq[6 + i, 4 * i] = 1.0, -nk[a] * h[a]
            for j in {0, 1, 2} - {a}:
                for sgn in (1.0, -1.0):
                    row = np.zeros(12)
                    row[4 * i + 1 + j], row[4 * i] = sgn, -h[j]
                    A_ub.append(row)
        bounds = [(0, None), (None, None), (None, None), (None, None)] * 3
        lp = linprog(np.zeros(12), A_ub=np.array(A_ub), b_ub=np.zeros(len(A_ub)), A_eq=A_eq, b_eq=b_eq, bounds=bounds)
        assert lp.status == 2, (faces, lp.message)  # infeasible


def test_a_stalled_start_is_restarted_before_failed(monkeypatch, paper_sphere, soft):
    """IPOPT stops every seeded start at its iteration limit: restarts from where they stopped still give the answer."""
    import graspopt.multistart as ms

    original, calls = ms.IpoptSolver.solve, {"n": 0}

    def stalls_first(self, x0, p, lbx, ubx):
        out = original(self, x0, p, lbx, ubx)
        calls["n"] += 1
        if calls["n"] > 4:
            return out
        # the first four starts stop early, somewhere on the way
        early = original(self, 0.5 * (x0 + out.x), p, lbx, ubx)
        return ms.IpoptOutcome(early.x, early.objective, "Maximum_Iterations_Exceeded", False, 200, out.solve_time)

    monkeypatch.setattr(ms.IpoptSolver, "solve", stalls_first)
    res = ContactSynthesizer().synthesize(paper_sphere, CASE1, soft)
    assert res.status == "success", res.message
    assert res.outcomes[:4] == ["Maximum_Iterations_Exceeded"] * 4 and "Solve_Succeeded" in res.outcomes[4:]
    assert res.best.objective == pytest.approx(69.4908, abs=1e-4)


def test_seeds_on_patches_that_cannot_carry_the_load_are_followed_by_fresh_ones(synthesizer):
    """DE's population settles on the top cap and the side, which cannot hold this load with mu' = 0.15.

    Two contacts on the side, nearly opposite, can: friction on both carries the vertical load.
    """
    cyl = Cylinder(0.03127, 0.13994, 0.1188)
    task = Task(force_N=[-3.178, 0.009, -0.111], moment_Nm=[0.0, -0.015, 0.0])
    model = ContactModel("soft", mu=0.3, torsion_m=0.00908, safety=2.0, limit_surface="elliptic")
    opts = least_force_options(n_contacts=2, stability="equilibrium", min_contact_distance_m=0.005, seed=5)
    res = synthesizer.synthesize(cyl, task, model, opts)
    assert res.status == "success", res.message
    c = res.best
    assert np.all(np.abs(c.normals[:, 2]) < 1e-12)  # both on the side
    w = task.external_wrench(cyl.mass_kg)
    r = np.concatenate([c.forces_N.sum(0) + w[:3], (np.cross(c.points_m, c.forces_N) + c.moments_Nm).sum(0) + w[3:]])
    assert np.linalg.norm(r) < 1e-8
    _, _, obj = convex_forces(c.points_m, c.normals, model, w, cyl.characteristic_length)
    assert c.objective == pytest.approx(obj, rel=1e-6)


def test_frictionless_sphere_cannot_resist_a_pure_moment(synthesizer, paper_sphere):
    res = synthesizer.synthesize(
        paper_sphere,
        Task(moment_Nm=[0.0, 0.0, 0.1]),
        ContactModel("frictionless"),
        least_force_options(n_contacts=4, stability="equilibrium"),
    )
    assert res.status == "infeasible"
    assert "centre" in res.message


def test_frictionless_equilibrium_under_weight_is_possible(synthesizer, paper_sphere):
    res = synthesizer.synthesize(
        paper_sphere, CASE2, ContactModel("frictionless"), least_force_options(n_contacts=3, stability="equilibrium")
    )
    assert res.status == "success", res.message
    assert res.best.force_closure is False


def _soft(mu: float, safety: float) -> ContactModel:
    return ContactModel("soft", mu=mu, torsion_m=0.005, safety=safety)


#: the problems issue 9 found failing at safety 1: (object, task, contact model, N)
SAFETY_ONE = {
    "sphere_mu0.9": (Sphere(0.05, PAPER_MASS_KG), CASE1, _soft(0.9, 1.0), 2),
    "sphere_mu0.5": (Sphere(0.05, PAPER_MASS_KG), CASE2, _soft(0.5, 1.0), 2),
    "ellipsoid": (CASES["ellipsoid"][0], CASES["ellipsoid"][1], _soft(0.9, 1.0), 2),
    "three_hard": (Sphere(0.05, PAPER_MASS_KG), CASE2, ContactModel("hard", mu=0.9, safety=1.0), 3),
    "three_hard_1.001": (Sphere(0.05, PAPER_MASS_KG), CASE2, ContactModel("hard", mu=0.9, safety=1.001), 3),
    "three_hard_1.05": (Sphere(0.05, PAPER_MASS_KG), CASE2, ContactModel("hard", mu=0.9, safety=1.05), 3),
}


@pytest.mark.parametrize("name", SAFETY_ONE)
def test_safety_one_gives_a_verified_force_closure_grasp(synthesizer, name):
    """Issue 9: these ended ``failed`` "(IPOPT: Solve_Succeeded)": IPOPT converged, the check refused.

    The NLP's internal force may lie on the cone mu / safety, which at safety 1 is
    the true cone, while the independent test asked for one strictly inside an
    8-edge pyramid inscribed in it (cos(pi/8) = 0.92 of mu: every safety below
    1.08 could fail). Now the NLP keeps its internal force inside mu / 1.01 and
    the test asks for one inside mu / 1.005, exactly.
    """
    shape, task, model, n = SAFETY_ONE[name]
    res = synthesizer.synthesize(shape, task, model, least_force_options(n_contacts=n))
    assert res.status == "success", res.message
    c = res.best
    w = task.external_wrench(shape.mass_kg)
    r = np.concatenate([c.forces_N.sum(0) + w[:3], (np.cross(c.points_m, c.forces_N) + c.moments_Nm).sum(0) + w[3:]])
    assert np.linalg.norm(r) < 1e-8
    fn = -np.sum(c.forces_N * c.normals, axis=1)
    ft = np.linalg.norm(c.forces_N + fn[:, None] * c.normals, axis=1)
    assert np.all(ft <= model.mu / model.safety * fn + 1e-8)
    assert np.all(np.abs(c.torsions_Nm) <= model.torsion_eff_m * fn + 1e-10)
    L = shape.characteristic_length
    # force closure by the linear program over inscribed cones, with the margin the NLP promises
    assert independent_force_closure(c.points_m, c.normals, shrunk(model, FORCE_CLOSURE_SAFETY), L)
    _, _, obj_ref = convex_forces(c.points_m, c.normals, model, w, L)
    assert c.objective == pytest.approx(obj_ref, rel=1e-6)


def test_the_nlp_promises_more_closure_margin_than_the_check_asks():
    assert CLOSURE_SAFETY > FORCE_CLOSURE_SAFETY > 1.0


def test_safety_one_costs_no_more_than_safety_above_one(synthesizer, paper_sphere):
    """More friction never needs more force: J*(safety 1) <= J*(1.25), and 1.001 is within 0.1 % of 1."""
    j = {s: synthesizer.synthesize(paper_sphere, CASE1, _soft(0.9, s)).best.objective for s in (1.0, 1.001, 1.25)}
    assert j[1.0] <= j[1.25] * (1 + 1e-9)
    assert j[1.001] == pytest.approx(j[1.0], rel=1e-3)
