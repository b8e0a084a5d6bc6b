"""The squeeze margin and the elliptic soft-finger limit: graspopt's defaults, the paper's by three keys.

The margin is checked from the result JSON alone (every normal force at least
the floor) and the forces against an independent SOCP with the floor (cvxpy
and SCS); the paper's formulation must still give the case studies' J*; a box
whose least-force grasp tips over in MuJoCo holds with the defaults.
"""

from __future__ import annotations

import functools
import json

import cvxpy as cp
import numpy as np
import pytest

from graspopt import ContactModel, GraspSolver, Problem, ProblemError
from graspopt.model.options import AUTO_SQUEEZE

BOX = {"shape": "box", "size": [0.05, 0.04, 0.04], "mass": 0.3}
PAPER = {"limit_surface": "decoupled"}, {"min_normal_force": 0.0, "wrench_margin": 0.0}


def _problem(paper: bool, obj: dict = BOX, task: dict | None = None, posture: bool = True) -> Problem:
    contact = {"model": "soft", "mu": 0.8, **(PAPER[0] if paper else {})}
    solve = {**(PAPER[1] if paper else {}), "posture": posture}
    return Problem.from_dict({"object": obj, "task": task or {}, "contact": contact, "solve": solve})


@functools.cache
def solved(paper: bool):
    return GraspSolver().solve(_problem(paper))


def _floor_socp(js: dict) -> tuple[np.ndarray, np.ndarray]:
    """The least forces (and torsions) at the result's contacts with every f_n >= the floor: cvxpy + SCS."""
    P = np.array([c["point"] for c in js["contacts"]])
    N = np.array([c["normal"] for c in js["contacts"]])
    w = np.array(js["external_wrench"])
    con = js["problem"]["contact"]
    mu, gam = con["mu"] / con["safety"], con["torsion"] / con["safety"]
    floor, L = js["stage1"]["min_normal_force"], 0.025
    f, t = cp.Variable((len(P), 3)), cp.Variable(len(P))
    cons = []
    for i in range(len(P)):
        fn = -N[i] @ f[i]
        ft = f[i] + fn * N[i]
        cons += [fn >= floor, cp.SOC(fn, cp.hstack([ft / mu, cp.reshape(t[i] / gam, (1,), order="C")]))]
    moment = sum(
        cp.hstack(
            [
                P[i, 1] * f[i, 2] - P[i, 2] * f[i, 1],
                P[i, 2] * f[i, 0] - P[i, 0] * f[i, 2],
                P[i, 0] * f[i, 1] - P[i, 1] * f[i, 0],
            ]
        )
        + t[i] * N[i]
        for i in range(len(P))
    )
    cons += [cp.sum(f, axis=0) + w[:3] == 0, moment + w[3:] == 0]
    cp.Problem(cp.Minimize(cp.sum_squares(f) + cp.sum_squares(t / L)), cons).solve(solver=cp.SCS, eps=1e-9)
    return np.asarray(f.value), np.asarray(t.value)


def test_defaults_are_the_elliptic_limit_and_an_auto_squeeze():
    assert ContactModel().limit_surface == "elliptic"
    p = _problem(paper=False)
    assert p.contact.limit_surface == "elliptic" and p.solve.stage1.min_normal_force == "auto"
    w = p.external_wrench()
    assert p.solve.stage1.normal_floor_N(w) == pytest.approx(AUTO_SQUEEZE * np.linalg.norm(w[:3]))
    heavy = _problem(paper=False, obj={**BOX, "mass": 0.6})  # the margin scales with the load
    assert heavy.solve.stage1.normal_floor_N(heavy.external_wrench()) == pytest.approx(
        2 * p.solve.stage1.normal_floor_N(w)
    )


def test_every_contact_carries_the_margin_and_the_forces_are_the_least_with_it():
    res = solved(False)
    assert res.status == "success", res.message
    js = json.loads(res.to_json())
    floor = js["stage1"]["min_normal_force"]
    assert floor == pytest.approx(AUTO_SQUEEZE * 0.3 * 9.81)
    fn = [-np.dot(c["force"], c["normal"]) for c in js["contacts"]]
    assert min(fn) >= floor * (1 - 1e-7) and js["stage1"]["least_normal_force"] == pytest.approx(min(fn))
    f_ref, t_ref = _floor_socp(js)
    np.testing.assert_allclose([c["force"] for c in js["contacts"]], f_ref, atol=2e-5)
    np.testing.assert_allclose([c["torsion"] for c in js["contacts"]], t_ref, atol=2e-7)


def test_the_paper_formulation_leaves_a_contact_unloaded_and_keeps_the_case_studies():
    """Without the margin the box's weight rests on one fingertip; the three keys give the paper's J*."""
    res = solved(True)
    assert res.status == "success"
    fn = -np.einsum("ij,ij->i", res.contacts.forces_N, res.contacts.normals)
    assert fn.min() < 1e-6 * fn.max()
    for force, J in (([0.0, 10.0, 0.0], 69.4908), ([0.0, 0.0, 0.0], 13.8982)):
        sphere = {"shape": "sphere", "radius": 0.05, "weight": 5.0}
        p = Problem.from_dict(
            {
                "object": sphere,
                "task": {"force": force},
                "contact": {"model": "soft", "mu": 0.9, "torsion": 0.005, "safety": 1.25, **PAPER[0]},
                "solve": {**PAPER[1], "posture": False},
            }
        )
        assert GraspSolver().solve(p).contacts.objective == pytest.approx(J, abs=1e-4)


def test_the_squeezed_box_holds_in_mujoco_where_the_least_force_grasp_tips():
    pytest.importorskip("mujoco")
    from graspopt.sim import simulate

    paper, robust = simulate(solved(True)), simulate(solved(False))
    assert not paper.held and robust.held


@pytest.mark.parametrize(
    ("solve", "field"),
    [
        ({"min_normal_force": -1.0}, "solve.min_normal_force"),
        ({"min_normal_force": "lots"}, "solve.min_normal_force"),
        ({"wrench_margin": 0.1}, "solve.wrench_margin"),
    ],
)
def test_bad_margins_name_their_field(solve, field):
    with pytest.raises(ProblemError) as err:
        Problem.from_dict({"object": BOX, "solve": solve})
    assert err.value.field == field
