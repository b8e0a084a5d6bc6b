"""Shared by the example scripts: where they write their output, and the case-study runner."""

from __future__ import annotations

import argparse
from pathlib import Path

HERE = Path(__file__).parent


def output_dir(description: str | None) -> Path:
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--out", type=Path, default=HERE / "out", help="folder for the result files")
    out: Path = parser.parse_args().out
    out.mkdir(parents=True, exist_ok=True)
    return out


def run_case(name: str, title: str, description: str | None) -> None:
    """Solve ``NAME.toml`` next to the examples, print the grasp, write its JSON and 3-D page."""
    from graspopt import GraspSolver, load_problem
    from graspopt.cli import format_table

    out = output_dir(description)
    problem = load_problem(HERE / f"{name}.toml")
    solver = GraspSolver()
    result = solver.solve(problem)
    print(format_table(result, title))
    result.write_json(out / f"{name}.json")
    try:
        from graspopt.viz import write_html
    except ImportError:
        print("(no viewer: pip install 'graspopt[viz]')")
    else:
        print("page:", write_html(result, out / f"{name}.html", solver.gripper(problem.gripper), title=title))
