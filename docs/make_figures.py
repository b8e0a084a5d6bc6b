"""Regenerate the README's figures.

The case-study screenshots (standalone pages rendered by headless Chromium, the
browser test's code) and the capability profile of the case-1 grasps.
Run: ``python docs/make_figures.py`` (needs the viz extra and Chromium).
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

from graspopt import GraspSolver, Task
from graspopt.capability.profile import plot_profile
from graspopt.model.cases import CASE_STUDIES, case_study
from graspopt.viz import screenshot, write_html

HERE = Path(__file__).parent

if __name__ == "__main__":
    solver = GraspSolver()
    with tempfile.TemporaryDirectory() as tmp:
        for name, (title, _) in CASE_STUDIES.items():
            res = solver.solve(case_study(name))
            page = write_html(res, Path(tmp) / f"{name}.html", solver.gripper(res.problem.gripper), title=title)
            print(screenshot(page, HERE / f"{name}.png", size=(900, 640)))
    # capability in the Y-Z plane while the weight acts: the two-stage grasp of case 1,
    # and the grasp synthesised for the largest force along +Y
    e1, e2 = np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0])
    weight_only = case_study("case2_weight_only")
    curves = {}
    two_stage = solver.solve(case_study("case1_force_and_weight"))
    best = solver.solve(weight_only.with_task(Task(maximize_force=[0.0, 1.0, 0.0])))
    w0 = weight_only.task.external_wrench(weight_only.object.mass_kg)
    for label, res in (("two-stage grasp of case 1", two_stage), ("capability-optimal grasp (+Y)", best)):
        g = solver.gripper(res.problem.gripper)
        angles, alphas, _ = solver.capability.profile(g, res.contacts, res.postures[0], w0, (e1, e2), n=72)
        curves[label] = alphas
    print(
        plot_profile(
            angles,
            curves,
            HERE / "capability_profile.png",
            title="largest force held along each direction, weight acting [N]",
        )
    )
