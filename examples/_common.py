"""Shared by the example scripts: where they write their output, the case-study runner, the 3-D page."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

HERE = Path(__file__).parent


def output_dir(description: str | None) -> Path:
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--out", type=Path, default=HERE / "out", help="folder for the result files")
    out: Path = parser.parse_args().out
    out.mkdir(parents=True, exist_ok=True)
    return out


def write_page(result: Any, path: Path, gripper: Any, title: str) -> None:
    """Write the grasp's standalone 3-D page, or say which extra draws it when the viewer is not installed."""
    from graspopt import GraspoptError
    from graspopt.viz import write_html
    from graspopt.viz.scene import meshcat_module

    try:
        meshcat_module()  # raises GraspoptError naming the extra when Meshcat is missing
    except GraspoptError as exc:
        print(f"no 3-D page: {exc}")
        return
    print("page:", write_html(result, path, gripper, title=title))


def run_case(name: str, title: str, description: str | None) -> None:
    """Solve ``NAME.toml`` next to the examples, print the grasp, write its JSON and 3-D page."""
    from graspopt import GraspResult, GraspSolver, load_problem
    from graspopt.cli import format_table

    out = output_dir(description)
    problem = load_problem(HERE / f"{name}.toml")
    solver = GraspSolver()
    result = solver.solve(problem)
    if result.postures:
        result.capability = solver.capability_of(result, [0.0, 1.0, 0.0])
    print(format_table(result, title))
    result.write_json(out / f"{name}.json")
    again = GraspResult.from_json(out / f"{name}.json")  # a result file reads back (graspopt view shows it)
    print(f"result: {out / f'{name}.json'} (reads back: {again.status}, {len(again.postures)} posture(s))")
    write_page(result, out / f"{name}.html", solver.gripper(problem.gripper), title)
