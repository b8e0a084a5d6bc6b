"""Disturbance sets: the task's loads, grasps that hold all of them (passive and reactive), their files and MuJoCo.

The sphere of radius 42 mm and 0.3 kg in the paper's hand is solved once per hold mode (module fixtures);
every claim of its answer is recomputed on reading it back, and MuJoCo checks that it holds each load.
"""

from __future__ import annotations

import copy
import importlib.util

import numpy as np
import pytest

from graspopt import GraspResult, GraspSolver, Problem
from graspopt.errors import GraspoptError, ProblemError

HAS_MUJOCO = importlib.util.find_spec("mujoco") is not None
WEIGHT_N = 0.3 * 9.81


def sphere_problem(hold: str, **task: object) -> Problem:
    return Problem.from_dict(
        {
            "object": {"shape": "sphere", "radius": 0.042, "mass": 0.3},
            "task": {"disturbances": "shake", **task},
            "gripper": {"preset": "two_finger"},
            "solve": {"contacts": 2, "hold": hold},
        }
    )


@pytest.fixture(scope="module")
def solver() -> GraspSolver:
    return GraspSolver()


@pytest.fixture(scope="module", params=["passive", "reactive"])
def shaken(request: pytest.FixtureRequest, solver: GraspSolver) -> GraspResult:
    return solver.solve(sphere_problem(request.param))


# -- the set in the task -------------------------------------------------------------------------------------
def test_shake_turns_the_weight_to_each_axis_of_the_object_frame() -> None:
    p = sphere_problem("passive")
    loads = p.object_task().disturbance_loads(p.object.mass_kg)
    assert [name for name, _ in loads] == ["shake +x", "shake -x", "shake +y", "shake -y", "shake +z", "shake -z"]
    np.testing.assert_allclose(np.array([w for _, w in loads])[:, :3], WEIGHT_N * np.kron(np.eye(3), [[1], [-1]]))
    half = sphere_problem("passive", disturbance_scale=0.5).object_task()
    assert half.disturbance_loads(0.3)[0][1][0] == pytest.approx(WEIGHT_N / 2)
    fixed = sphere_problem("passive", disturbance_force=4.0).object_task()
    assert fixed.disturbance_loads(0.3)[5][1][2] == pytest.approx(-4.0)


def test_listed_loads_add_to_the_tasks_own_and_round_trip() -> None:
    d = {
        "object": {"shape": "sphere", "radius": 0.042, "mass": 0.3},
        "task": {"force": [0.0, 1.0, 0.0], "disturbances": [[1.0, 0, 0, 0, 0, 0.01], [0, 0, 2.0, 0, 0, 0]]},
    }
    p = Problem.from_dict(d)
    (n1, w1), (n2, w2) = p.task.disturbance_loads(0.3)
    assert (n1, n2) == ("load 1", "load 2")
    np.testing.assert_allclose(w1, [1.0, 1.0, -WEIGHT_N, 0, 0, 0.01])
    np.testing.assert_allclose(w2, [0.0, 1.0, 2.0 - WEIGHT_N, 0, 0, 0])
    assert Problem.from_dict(p.to_dict()).solve.stage2.hold == p.solve.stage2.hold
    assert p.solve.hold == "passive" and p.solve.stage2.hold is not None and p.solve.stage2.hold.mode == "passive"


@pytest.mark.parametrize(
    ("task", "field"),
    [
        ({"disturbances": "wobble"}, "task.disturbances"),
        ({"disturbances": [[1, 2, 3]]}, "task.disturbances[0]"),
        ({"disturbances": [[0, 0, 0, 0, 0, "x"]]}, "task.disturbances[0][3:6][2]"),
        ({"disturbances": "shake", "maximize_force": [1, 0, 0]}, "task.disturbances"),
        ({"disturbances": [[0, 0, 1, 0, 0, 0]], "disturbance_force": 3.0}, "task.disturbance_force"),
        ({"disturbances": "shake", "disturbance_scale": 0.0}, "task.disturbance_scale"),
    ],
)
def test_a_bad_set_is_a_clear_error(task: dict, field: str) -> None:
    with pytest.raises(ProblemError) as err:
        Problem.from_dict({"object": {"shape": "sphere", "radius": 0.042, "mass": 0.3}, "task": task})
    assert err.value.field == field


def test_a_weightless_shake_needs_its_magnitude() -> None:
    p = Problem.from_dict({"object": {"shape": "sphere", "radius": 0.04, "mass": 0.3}, "task": {"gravity": [0, 0, 0]}})
    from dataclasses import replace

    with pytest.raises(ProblemError, match="disturbance_force"):
        replace(p, task=replace(p.task, disturbances="shake"))


# -- grasps that hold the set ------------------------------------------------------------------------------------
def test_the_sphere_holds_all_six_loads_and_its_file_checks_out(shaken: GraspResult) -> None:
    assert shaken.status == "success", shaken.message
    hold = shaken.postures[0].hold
    assert hold is not None and hold.mode == shaken.problem.solve.hold and hold.held
    assert [ld.name for ld in hold.loads] == list(shaken.problem.solve.stage2.hold.names)
    assert max(ld.max_effort_use for ld in hold.loads) <= 1.0 + 1e-6
    back = GraspResult.from_json(shaken.to_dict())  # every hold claim recomputed
    assert back.verification is not None and back.verification.ok
    assert back.postures[0].hold is not None and back.postures[0].hold.held
    if hold.mode == "passive":
        data = shaken.to_dict()["postures"][0]
        assert set(data["setpoints"]) == set(data["stiffness"]) == set(shaken.postures[0].joint_names)


def test_a_tampered_hold_is_refused(shaken: GraspResult) -> None:
    data = shaken.to_dict()
    bad = copy.deepcopy(data)
    bad["postures"][0]["disturbances"][2]["forces"][0][0] += 0.5
    with pytest.raises(GraspoptError, match=r"disturbances\[2\]"):
        GraspResult.from_json(bad)
    gone = copy.deepcopy(data)
    del gone["postures"][0]["disturbances"], gone["postures"][0]["hold"]
    with pytest.raises(GraspoptError, match="hold"):
        GraspResult.from_json(gone)


@pytest.mark.skipif(not HAS_MUJOCO, reason="MuJoCo (graspopt[sim]) is not installed")
def test_mujoco_holds_each_load_of_the_set(shaken: GraspResult, solver: GraspSolver) -> None:
    from graspopt.sim import simulate

    report = simulate(shaken, gripper=solver.gripper(shaken.problem.gripper))
    assert report.protocol == "disturbances"
    assert [t.name for t in report.trials] == list(shaken.problem.solve.stage2.hold.names)
    assert report.held, [(t.name, t.max_displacement_m) for t in report.trials]
    if shaken.problem.solve.hold == "passive":  # the stiffness model's forces are MuJoCo's settled ones
        for t in report.trials:
            gap = np.linalg.norm(t.sim_forces_N - t.planned_forces_N, axis=1)
            bound = 0.2 * np.maximum(np.linalg.norm(t.sim_forces_N, axis=1), WEIGHT_N)
            assert np.all(gap <= bound), (t.name, gap, bound)


def test_a_load_beyond_the_efforts_is_an_honest_answer(solver: GraspSolver) -> None:
    res = solver.solve(sphere_problem("reactive", disturbance_force=50.0))
    assert res.status == "unreachable" and res.reason_code == "disturbance", res.message
    assert "shake" in res.message and not res.postures


def test_a_passive_file_with_another_stiffness_is_refused(shaken: GraspResult) -> None:
    if shaken.problem.solve.hold != "passive":
        pytest.skip("a passive hold's stiffness")
    data = copy.deepcopy(shaken.to_dict())
    post = data["postures"][0]
    hold, q = post["hold"], dict(zip(post["joints"], post["q"], strict=False))
    for name in hold["stiffness"]:  # twice as stiff, half the offsets: the same model forces, half the squeeze
        hold["stiffness"][name] *= 2.0
        hold["setpoints"][name] = q[name] + 0.5 * (hold["setpoints"][name] - q[name])
    with pytest.raises(GraspoptError, match="stiffness"):
        GraspResult.from_json(data)


def test_a_passive_file_whose_motions_are_not_the_model_s_is_refused(shaken: GraspResult) -> None:
    """A stored twist is recomputed from the stiffness model (1 mm more along x is refused, naming the twist)."""
    if shaken.problem.solve.hold != "passive":
        pytest.skip("a passive hold's predicted motion")
    data = copy.deepcopy(shaken.to_dict())
    data["postures"][0]["disturbances"][1]["twist"][0] += 1e-3
    with pytest.raises(GraspoptError, match="twist"):
        GraspResult.from_json(data)


def test_a_rigid_joint_round_trips_in_the_hold() -> None:
    from graspopt.results.hold import ContactStiffness, HoldReport, LoadHold

    names = ("a", "b")
    load = LoadHold("shake +x", np.zeros(6), np.zeros((2, 3)), np.zeros(2), np.zeros(2), 0.5, True)
    report = HoldReport("passive", [load], np.array([0.1, 0.2]), np.array([3.0, np.inf]), ContactStiffness(1, 2, 3))
    d = report.to_dict(names)
    assert d["stiffness"] == {"a": 3.0}  # JSON has no infinity: a rigid joint is left out
    back = HoldReport.from_dict(d, [load.to_dict(names)], names)
    assert back.stiffness_Nm_per_rad is not None and back.stiffness_Nm_per_rad[1] == np.inf


def test_without_stage_2_only_contact_sets_that_hold_the_set_stay(solver: GraspSolver) -> None:
    base = {
        "object": {"shape": "sphere", "radius": 0.04, "mass": 0.3},
        "contact": {"model": "frictionless"},
        "solve": {"contacts": 7, "stability": "equilibrium", "posture": False, "min_normal_force": 0.0},
    }
    moment = solver.solve(Problem.from_dict({**base, "task": {"disturbances": [[0, 0, 0, 0, 0, 0.01]]}}))
    assert moment.status == "failed" and moment.reason_code == "disturbance", moment.message
    assert "load 1" in moment.message  # frictionless forces on a sphere never resist a moment
    force = solver.solve(Problem.from_dict({**base, "task": {"disturbances": [[0.5, 0, 0, 0, 0, 0]]}}))
    assert force.status == "success", force.message
    assert GraspResult.from_json(force.to_dict()).verification.ok  # its contacts hold the load (recomputed)


@pytest.mark.skipif(not HAS_MUJOCO, reason="MuJoCo (graspopt[sim]) is not installed")
def test_case_2_with_the_shake_is_honest_and_holds_at_half_scale(solver: GraspSolver) -> None:
    """Case 2's own hand and contacts model, passive: the full shake names a load; at half scale MuJoCo holds all."""
    from dataclasses import replace

    from graspopt.model.cases import case_study
    from graspopt.sim import simulate

    base = case_study("case2_weight_only")

    def shaken_case(scale: float) -> GraspResult:
        task = replace(base.task, disturbances="shake", disturbance_scale=scale)
        return solver.solve(replace(base, task=task, solve=replace(base.solve, hold="passive")))

    full = shaken_case(1.0)
    assert full.status == "unreachable" and full.reason_code == "disturbance", full.message
    assert "shake" in full.message
    half = shaken_case(0.5)
    assert half.status == "success", half.message
    assert GraspResult.from_json(half.to_dict()).status == "success"
    report = simulate(half, gripper=solver.gripper(half.problem.gripper))
    assert report.held, [(t.name, t.max_displacement_m, t.max_rotation_deg) for t in report.trials]
