"""Regenerate the README's figures: the case-study screenshots (headless Chromium).

Run: ``python docs/make_figures.py`` (needs the viz extra and Chromium).
"""

from __future__ import annotations

import tempfile
from pathlib import Path

from graspopt import GraspSolver
from graspopt.cases import CASE_STUDIES, case_study
from graspopt.viz import screenshot, write_html

HERE = Path(__file__).parent

if __name__ == "__main__":
    solver = GraspSolver()
    with tempfile.TemporaryDirectory() as tmp:
        for name, (title, _) in CASE_STUDIES.items():
            res = solver.solve(case_study(name))
            page = write_html(res, Path(tmp) / f"{name}.html", solver.gripper(res.problem.gripper), title=title)
            print(screenshot(page, HERE / f"{name}.png", size=(900, 640)))
