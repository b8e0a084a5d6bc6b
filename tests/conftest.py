"""Shared fixtures: the paper's case studies and one solver for the session."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from graspopt import ContactModel, ContactSynthesizer, GraspResult, Problem, Sphere, Stage1Options, Task

PAPER_MASS_KG = 5.0 / 9.81


def pytest_configure(config):
    """The suite's cache in a session folder (set before collection, inherited by subprocesses), never the user's."""
    import os
    import tempfile

    config.graspopt_cache = tempfile.mkdtemp(prefix="graspopt-test-cache-")
    os.environ["GRASPOPT_CACHE_DIR"] = config.graspopt_cache


def pytest_unconfigure(config):
    import shutil

    shutil.rmtree(getattr(config, "graspopt_cache", ""), ignore_errors=True)


@pytest.fixture(scope="session")
def synthesizer() -> ContactSynthesizer:
    return ContactSynthesizer()


@pytest.fixture(scope="session")
def paper_sphere() -> Sphere:
    return Sphere(0.05, PAPER_MASS_KG)


@pytest.fixture(scope="session")
def soft() -> ContactModel:
    return ContactModel("soft", mu=0.9, torsion_m=0.005, safety=1.25, limit_surface="decoupled")


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


#: the bundled paper hand's URDF and its fingertip frames
PAPER_URDF = Path(__file__).resolve().parents[1] / "urdf" / "two_finger.urdf"
PAPER_TIPS = ("finger_1_tip", "finger_2_tip")


@pytest.fixture(scope="session")
def gripper():
    """The paper's hand loaded once for the session (fingertips at the tip frames)."""
    from graspopt.hands.gripper import Gripper

    return Gripper(PAPER_URDF, PAPER_TIPS)


#: one model of each kind (and both soft limit surfaces), for the contact-model tests
CONTACT_MODELS = [
    ContactModel("frictionless"),
    ContactModel("hard", mu=0.6),
    ContactModel("soft", mu=0.9, torsion_m=0.005, limit_surface="decoupled"),
    ContactModel("soft", mu=0.5, torsion_m=0.01, limit_surface="elliptic"),
]


def random_normals(rng: np.random.Generator, m: int) -> np.ndarray:
    """``m`` random unit vectors."""
    n = rng.standard_normal((m, 3))
    return n / np.linalg.norm(n, axis=1, keepdims=True)


CASE1 = Task(force_N=[0.0, 10.0, 0.0])
CASE2 = Task()


def strip_times(value):
    """A result JSON without its wall times (everything else must repeat exactly)."""
    if isinstance(value, dict):
        return {k: strip_times(v) for k, v in value.items() if k not in ("time_s", "timing")}
    if isinstance(value, list):
        return [strip_times(v) for v in value]
    return value


@pytest.fixture(scope="session")
def case1_pushed_500N():
    """Case 1 pulled with 500 N along +Y, solved once: ``(with the torque limits, with them as a report only)``.

    With the limits no posture holds it (``unreachable``, ``over_effort``); as a report only the same
    contacts get a posture over the effort limits.
    """
    from dataclasses import replace

    from graspopt import GraspSolver
    from graspopt.model.cases import case_study

    limited = case_study("case1_force_and_weight").with_task(Task(force_N=[0.0, 500.0, 0.0]))
    stage2 = replace(limited.solve.stage2, torque_limits=False)
    report_only = replace(limited, solve=replace(limited.solve, stage2=stage2))
    solver = GraspSolver()
    return solver.solve(limited), solver.solve(report_only)


@pytest.fixture(scope="session")
def case2_maximizing_y():
    """`graspopt demo`'s capability-optimal grasp, solved once: case 2 maximising the force along +Y."""
    from graspopt import GraspSolver
    from graspopt.model.cases import case_study

    return GraspSolver().solve(case_study("case2_weight_only").with_task(Task(maximize_force=[0.0, 1.0, 0.0])))


class SolvedOnce:
    """Problems solved by one GraspSolver on first use, each once for the session (keyed by its table).

    The solver keeps the hands' CasADi problems between calls, so a hand is built once for every file
    that solves with it (tests/test_hand_grasps.py and tests/test_sim.py pose the same preset-hand problems).
    """

    def __init__(self) -> None:
        from graspopt import GraspSolver

        self.solver = GraspSolver()
        self._results: dict[str, GraspResult] = {}

    def __call__(self, problem: Problem) -> GraspResult:
        """The answer to ``problem`` (solved now if no test asked for it before)."""
        import json

        key = json.dumps(problem.to_dict(), sort_keys=True)
        if key not in self._results:
            self._results[key] = self.solver.solve(problem)
        return self._results[key]


@pytest.fixture(scope="session")
def solved_once() -> SolvedOnce:
    return SolvedOnce()


@pytest.fixture(scope="session")
def case_results():
    """Both case studies solved once: name -> (GraspResult, Gripper, result JSON)."""
    import json

    from graspopt import GraspSolver
    from graspopt.model.cases import CASE_STUDIES, case_study

    solver = GraspSolver()
    out = {}
    for name in CASE_STUDIES:
        res = solver.solve(case_study(name))
        out[name] = (res, solver.gripper(res.problem.gripper), json.loads(res.to_json()))
    return out


def least_force_options(*args, **kwargs) -> Stage1Options:
    """Stage-1 options without the squeeze margin: the least forces, which the references here compute."""
    return Stage1Options(*args, min_normal_force=0.0, **kwargs)


@pytest.fixture(scope="session")
def case1_grasps(case_results):
    """Case 1's result listing three grasps, and its JSON: its own, then its contacts at its second posture
    (then its first) and at its third ("hand-first"): distinct base poses, no new solve."""
    import json
    from dataclasses import replace

    from graspopt.results.grasp import Grasp

    res = case_results["case1_force_and_weight"][0]
    c, p = res.contacts, res.postures
    assert len(p) >= 3, "case 1 has three distinct postures"
    grasps = [res.listed_grasps()[0], Grasp(c, [p[1], p[0]]), Grasp(c, [p[2]], "hand-first")]
    many = replace(res, grasps=grasps)
    return many, json.loads(many.to_json())
