"""A custom object: a box under a twist, with hard and then soft fingertips.

Two hard fingers cannot resist a moment about the line through them, so the
first problem is ``infeasible`` (an answer, with the reason); soft fingertips
with torsional friction hold it, and the paper's gripper reaches the grasp.
"""

from __future__ import annotations

from dataclasses import replace

from _common import HERE, output_dir

from graspopt import ContactModel, GraspSolver, load_problem
from graspopt.cli import format_table

if __name__ == "__main__":
    out = output_dir(__doc__)
    solver = GraspSolver()
    hard = load_problem(HERE / "custom_box.toml")
    result = solver.solve(hard)
    print(format_table(result, "box, two hard fingers"))
    print()
    soft = replace(hard, contact=ContactModel("soft", mu=0.8, torsion_m=0.004), solve=replace(hard.solve, posture=True))
    result = solver.solve(soft)
    print(format_table(result, "box, two soft fingers"))
    result.write_json(out / "custom_box.json")
