"""Regenerate the README's figures.

The case-study screenshots (standalone pages rendered by headless Chromium, the
browser test's code), the capability profile of the case-1 grasps and one
picture per preset hand holding an object (``docs/hands/``, needs the hands
extra).
Run: ``python docs/make_figures.py`` (needs the viz extra and Chromium); ``python docs/make_figures.py
dex3_left dex3_right`` redraws only those hands.
"""

from __future__ import annotations

import sys
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np

from graspopt import GraspSolver, Problem, Task
from graspopt.capability.profile import plot_profile
from graspopt.model.cases import CASE_STUDIES, case_study
from graspopt.model.problem import load_problem
from graspopt.viz import screenshot, write_html

HERE = Path(__file__).parent
CONTACT = {"model": "soft", "mu": 0.9, "torsion": 0.005, "safety": 1.25}
SPHERE = {"shape": "sphere", "weight": 3.0}
#: preset -> (title, object, gripper table, contacts): each preset hand holding an object
HANDS = {
    "allegro_right": ("Allegro right, 4 tips, sphere r 45 mm", {**SPHERE, "radius": 0.045}, {}, 4),
    "allegro_left": (
        "Allegro left, thumb-index, box 40x50x60 mm",
        {"shape": "box", "size": [0.04, 0.05, 0.06], "weight": 3.0},
        {"fingers": ["thumb", "index"]},
        2,
    ),
    "panda_hand": ("Panda hand, box 50x60x70 mm", {"shape": "box", "size": [0.05, 0.06, 0.07], "weight": 3.0}, {}, 2),
    "dex3_left": (
        "Dex3 left, thumb-index, sphere r 30 mm",
        {**SPHERE, "radius": 0.03},
        {"fingers": ["thumb", "index"]},
        2,
    ),
    "dex3_right": (
        "Dex3 right, thumb-index, sphere r 30 mm",
        {**SPHERE, "radius": 0.03},
        {"fingers": ["thumb", "index"]},
        2,
    ),
    "baxter_gripper": (
        "Baxter gripper, box 40x30x50 mm",
        {"shape": "box", "size": [0.04, 0.03, 0.05], "weight": 3.0},
        {},
        2,
    ),
    "two_finger": ("the paper's hand, round tips, sphere r 50 mm", {**SPHERE, "radius": 0.05}, {}, 2),
}


def mesh_figure(solver: GraspSolver, tmp: Path) -> None:
    """``docs/mug.png``: the paper's hand holding the example mug (a mesh), from examples/mug.toml."""
    problem = load_problem(HERE.parent / "examples" / "mug.toml")
    problem = replace(problem, solve=replace(problem.solve, posture=True))
    res = solver.solve(problem)
    if res.status != "success":
        print(f"mug: {res.status} ({res.message})")
        return
    page = write_html(res, tmp / "mug.html", solver.gripper(res.problem.gripper), title="the mug (a mesh)")
    print(screenshot(page, HERE / "mug.png", size=(640, 520)))


def hand_figures(solver: GraspSolver, tmp: Path, names: list[str] | None = None) -> None:
    """``docs/hands/<preset>.png``: each preset hand's first posture (or those ``names``'), or why there is none."""
    out = HERE / "hands"
    out.mkdir(exist_ok=True)
    for name, (title, obj, gripper, n) in HANDS.items():
        if names and name not in names:
            continue
        p = Problem.from_dict(
            {"object": obj, "contact": CONTACT, "gripper": {"preset": name, **gripper}, "solve": {"contacts": n}}
        )
        res = solver.solve(p)
        if res.status != "success":
            print(f"{name}: {res.status} ({res.message})")
            continue
        page = write_html(res, tmp / f"{name}.html", solver.gripper(res.problem.gripper), title=title)
        print(screenshot(page, out / f"{name}.png", size=(640, 520)))


if __name__ == "__main__":
    solver = GraspSolver()
    if len(sys.argv) > 1:  # python docs/make_figures.py dex3_left dex3_right: only those hands' pictures
        with tempfile.TemporaryDirectory() as tmp:
            hand_figures(solver, Path(tmp), sys.argv[1:])
        raise SystemExit(0)
    with tempfile.TemporaryDirectory() as tmp:
        hand_figures(solver, Path(tmp))
        mesh_figure(solver, Path(tmp))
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
    # the weight alone, acting at the object's COM (the wrench about the frame's origin, as the solver's)
    w0, com_m = weight_only.external_wrench(), weight_only.object.com_m
    for label, res in (("two-stage grasp of case 1", two_stage), ("capability-optimal grasp (+Y)", best)):
        g = solver.gripper(res.problem.gripper)
        angles, alphas, _ = solver.capability.profile(g, res.contacts, res.postures[0], w0, (e1, e2), n=72, com_m=com_m)
        curves[label] = alphas
    print(
        plot_profile(
            angles,
            curves,
            HERE / "capability_profile.png",
            title="largest force held along each direction, weight acting [N]",
        )
    )
