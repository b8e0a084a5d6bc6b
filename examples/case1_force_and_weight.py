"""The paper's case study 1: hold a 5 N sphere against 10 N along +Y.

Solves ``case1_force_and_weight.toml`` next to this script, prints the grasp,
and writes the result JSON and a standalone 3-D page.
"""

from __future__ import annotations

from _common import HERE, output_dir

from graspopt import GraspSolver, load_problem
from graspopt.cli import format_table

if __name__ == "__main__":
    out = output_dir(__doc__)
    problem = load_problem(HERE / "case1_force_and_weight.toml")
    solver = GraspSolver()
    result = solver.solve(problem)
    print(format_table(result, "case 1: 10 N along +Y while lifting the weight"))
    result.write_json(out / "case1_force_and_weight.json")
    try:
        from graspopt.viz import write_html
    except ImportError:
        print("(no viewer: pip install 'graspopt[viz]')")
    else:
        print("page:", write_html(result, out / "case1_force_and_weight.html", solver.gripper(problem.gripper)))
