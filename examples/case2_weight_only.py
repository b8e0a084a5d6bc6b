"""The paper's case study 2: lift a 5 N sphere against its weight alone.

Solves ``case2_weight_only.toml`` next to this script, prints the grasp,
and writes the result JSON and a standalone 3-D page.
"""

from __future__ import annotations

from _common import HERE, output_dir

from graspopt import GraspSolver, load_problem
from graspopt.cli import format_table

if __name__ == "__main__":
    out = output_dir(__doc__)
    problem = load_problem(HERE / "case2_weight_only.toml")
    solver = GraspSolver()
    result = solver.solve(problem)
    print(format_table(result, "case 2: the weight alone"))
    result.write_json(out / "case2_weight_only.json")
    try:
        from graspopt.viz import write_html
    except ImportError:
        print("(no viewer: pip install 'graspopt[viz]')")
    else:
        print("page:", write_html(result, out / "case2_weight_only.html", solver.gripper(problem.gripper)))
