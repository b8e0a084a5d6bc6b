"""Disturbance sets in MuJoCo: reactive and passive holds, the grasp-dataset benchmark, the CLI.

One solved grasp (a 42 mm, 0.3 kg sphere in the paper's hand, solved for its task and given the problem
with ``[task] disturbances = "shake"``), with hold reports built here from its own torques (the
pipeline's holds are not needed to exercise the simulation): reactive, every load's torques the
posture's; passive, setpoints ``q + tau / K`` with ``K = effort / 0.1 rad``.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

pytest.importorskip("mujoco")

from graspopt import Problem
from graspopt.errors import SimulationError
from graspopt.hands.gripper import Gripper
from graspopt.results.grasp import GraspResult
from graspopt.results.hold import HoldReport, LoadHold
from graspopt.sim import (
    BENCHMARK_DISPLACEMENT_M,
    BENCHMARK_DURATION_S,
    BENCHMARK_ROTATION_DEG,
    DEFAULT_SQUEEZE_RAD,
    default_protocol,
    simulate,
)

PROBLEM = {
    "object": {"shape": "sphere", "radius": 0.042, "mass": 0.3},
    "gripper": {"preset": "two_finger"},
    "solve": {"contacts": 2},
    "task": {"disturbances": "shake"},
}
AXES = ("+x", "-x", "+y", "-y", "+z", "-z")


@pytest.fixture(scope="module")
def solved(solved_once):
    """The sphere's grasp, its hand, its loads and its planned forces.

    Solved for its task alone (once for the session), then given the problem with its disturbance set:
    the simulation is tested on holds built here, whatever the pipeline plans for the set.
    """
    problem = Problem.from_dict(PROBLEM)
    res = solved_once(Problem.from_dict({k: v for k, v in PROBLEM.items() if k != "task"}))
    assert res.status == "success" and res.postures, res.message
    res = dataclasses.replace(res, problem=problem)
    post = res.postures[0]
    loads = problem.object_task().disturbance_loads(problem.object.mass_kg)
    forces = res.contacts.forces_N[list(post.assignment)]
    return res, Gripper.from_spec(problem.gripper), loads, forces


def _with_hold(res: GraspResult, hold: HoldReport) -> GraspResult:
    """The result with ``hold`` at its best posture (its one grasp: the listed ones dropped)."""
    post = dataclasses.replace(res.postures[0], hold=hold)
    return dataclasses.replace(res, postures=[post, *res.postures[1:]], grasps=[])


def _hold(solved, mode: str, tau: np.ndarray | None = None, setpoints: np.ndarray | None = None) -> HoldReport:
    """Every load's forces the task's and its torques ``tau`` (default the posture's); passive: ``K = effort / 0.1``."""
    res, _, loads, forces = solved
    post = res.postures[0]
    tau = post.tau_Nm if tau is None else tau
    per_load = [LoadHold(name, w, forces, np.zeros(len(forces)), tau, 0.1, True) for name, w in loads]
    if mode == "reactive":
        return HoldReport("reactive", per_load)
    K = post.effort_Nm / DEFAULT_SQUEEZE_RAD
    setpoints = post.q + tau / K if setpoints is None else setpoints
    return HoldReport("passive", per_load, setpoints=setpoints, stiffness_Nm_per_rad=K)


@pytest.mark.parametrize("mode", ["reactive", "passive"])
def test_a_hold_runs_one_trial_per_load_of_the_set(solved, mode):
    """The default protocol of a posture with a hold: its set's six loads in order, each with its plan."""
    res, gripper, loads, forces = solved
    held = _with_hold(res, _hold(solved, mode))
    assert default_protocol(held) == "disturbances" and default_protocol(res) == "task"
    report = simulate(held, gripper=gripper)
    assert report.protocol == "disturbances"
    assert [t.name for t in report.trials] == [name for name, _ in loads] == [f"shake {a}" for a in AXES]
    for t in report.trials:
        np.testing.assert_array_equal(t.planned_forces_N, forces)
        assert t.sim_forces_N.shape == forces.shape and t.times_s[-1] == pytest.approx(1.0)
        assert (t.bound_displacement_m, t.bound_rotation_deg) == (5e-3, 5.0)
    d = report.to_dict()
    assert d["trials"][0]["planned_forces"] == forces.tolist()
    if mode == "reactive":
        assert report.actuation == "torque" and d["actuation"] == "torque" and "position" not in d
    else:  # position actuators at the hold's setpoints and stiffness, critically damped
        post = res.postures[0]
        assert report.actuation == "position"
        np.testing.assert_allclose(report.kp, post.effort_Nm / DEFAULT_SQUEEZE_RAD)
        np.testing.assert_allclose(report.setpoints, held.postures[0].hold.setpoints)
        assert np.all(report.kv > 0) and d["position"]["kp"] == report.kp.tolist()
    # the task's own load holds with either hold (its weight rests on the fingertips)
    task = simulate(held, protocol="task", gripper=gripper)
    assert task.actuation == report.actuation and task.held


def test_without_the_squeeze_a_passive_hold_drops_the_object(solved):
    """Setpoints at the contact posture (no squeeze): the loads the squeezed hand holds, it drops.

    The squeezed hand: the task's torques plus a squeeze along the line between the contacts, to 0.85 of
    the effort; both at the same stiffness.
    """
    res, gripper, _, _ = solved
    post, c = res.postures[0], res.contacts
    points = c.points_m[list(post.assignment)]
    axis = (points[1] - points[0]) / np.linalg.norm(points[1] - points[0])
    wrenches = np.zeros((2, 6))
    wrenches[:, :3] = [axis, -axis]  # 1 N pressing each fingertip towards the other
    unit = gripper.pin_torques(post.base_transform, post.q, wrenches, points)
    scale = (0.85 - np.max(np.abs(post.tau_Nm) / post.effort_Nm)) / np.max(np.abs(unit) / post.effort_Nm)
    tau = post.tau_Nm + scale * unit
    squeezed = simulate(_with_hold(res, _hold(solved, "passive", tau)), gripper=gripper)
    loose = simulate(_with_hold(res, _hold(solved, "passive", tau, setpoints=post.q.copy())), gripper=gripper)
    held = {t.name for t in squeezed.trials if t.held}
    dropped = {t.name for t in loose.trials if not t.held}
    assert held & dropped, (
        [t.max_displacement_m for t in squeezed.trials],
        [t.max_displacement_m for t in loose.trials],
    )
    assert not loose.held


def test_the_benchmark_runs_six_trials_of_2_s_on_any_result(solved):
    """Gravity off, the squeeze pose ``q + tau / K`` held, the weight along each axis for 2 s: 5 cm, 15 deg."""
    res, gripper, _, _ = solved
    post = res.postures[0]
    for result, setpoints in (
        (res, post.q + post.tau_Nm / (post.effort_Nm / DEFAULT_SQUEEZE_RAD)),
        (_with_hold(res, _hold(solved, "passive", setpoints=post.q + 0.01)), post.q + 0.01),
    ):
        report = simulate(result, protocol="benchmark", gripper=gripper)
        assert report.protocol == "benchmark" and report.actuation == "position"
        np.testing.assert_allclose(report.setpoints, setpoints)
        assert [t.name for t in report.trials] == [f"benchmark {a}" for a in AXES]
        for t in report.trials:
            assert t.times_s[-1] == pytest.approx(BENCHMARK_DURATION_S)
            assert (t.bound_displacement_m, t.bound_rotation_deg) == (0.05, 15.0)
            within = t.max_displacement_m < BENCHMARK_DISPLACEMENT_M and t.max_rotation_deg < BENCHMARK_ROTATION_DEG
            assert t.held == within
        assert report.held == all(t.held for t in report.trials)


def test_bad_protocols_are_clear_errors(solved):
    res, gripper, _, _ = solved
    with pytest.raises(
        SimulationError, match="unknown protocol 'wobble'; allowed: task, shake, disturbances, benchmark"
    ):
        simulate(res, protocol="wobble", gripper=gripper)
    with pytest.raises(SimulationError, match="no hold of its disturbance set"):
        simulate(res, protocol="disturbances", gripper=gripper)
    no_set = dataclasses.replace(res, problem=Problem.from_dict({k: v for k, v in PROBLEM.items() if k != "task"}))
    with pytest.raises(SimulationError, match=r"needs the result's problem to have a disturbance set"):
        simulate(_with_hold(no_set, _hold(solved, "reactive")), protocol="disturbances", gripper=gripper)


def test_the_command_line_defaults_to_the_set_and_lists_each_trial(solved, tmp_path, capsys, monkeypatch):
    """``graspopt simulate`` on a passive hold: its set's six trials, one row each; ``-q`` prints nothing.

    The result is handed to the command as read (the file's reader recomputes a hold's claims, which the
    holds built here do not make good).
    """
    from graspopt.cli import main

    res, _, _, _ = solved
    held = _with_hold(res, _hold(solved, "passive"))
    monkeypatch.setattr("graspopt.cli.GraspResult.from_json", lambda *_args, **_kw: held)
    path = str(tmp_path / "held.json")
    assert main(["simulate", path]) == 0
    out = capsys.readouterr().out
    assert "(disturbances)" in out and all(f"  shake {a} " in out for a in AXES)
    assert main(["simulate", path, "--protocol", "benchmark", "-q"]) == 0
    assert capsys.readouterr() == ("", "")
