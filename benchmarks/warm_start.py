"""What ``GraspSolver.solve(problem, warm_start=previous)`` does along a planner's sweep.

Run: ``python benchmarks/warm_start.py [--steps 49]``. Not a test: case 1's 10 N
force turns 2 degrees about the world's z axis per step (the weight acting), and
both stages are solved at every step twice in the same process: cold (no warm
start, the global search each time) and warm-started from the previous step's
result. It prints, for each, the steps whose best posture jumps by more than
0.5 rad in some joint or 5 mm at the base from the step before (a planner
tracking the grasp would see a discontinuity there), the successes, and the
median time per step; the ratio of the medians is against the cold solve of the
same run (the baseline).

Needs graspopt alone (no extra).
"""

from __future__ import annotations

import argparse
import math
import statistics
import time

import numpy as np

from graspopt import GraspSolver, Task
from graspopt.model.cases import case_study

JOINT_JUMP_RAD = 0.5
BASE_JUMP_M = 0.005


def _sweep(solver: GraspSolver, steps: int, warm: bool) -> tuple[int, int, list[float]]:
    """(steps that jump, successes, times [s]) along the sweep."""
    problem = case_study("case1_force_and_weight")
    previous, jumps, ok, times = None, 0, 0, []
    for k in range(steps):
        a = math.radians(2.0 * k)
        task = Task(force_N=[-10.0 * math.sin(a), 10.0 * math.cos(a), 0.0])
        t0 = time.perf_counter()
        res = solver.solve(problem.with_task(task), warm_start=previous if warm else None)
        times.append(time.perf_counter() - t0)
        ok += res.found
        if res.found and previous is not None and previous.found:
            p, q = previous.postures[0], res.postures[0]
            dq = float(np.max(np.abs(p.q - q.q)))
            db = float(np.linalg.norm(p.base_position_m - q.base_position_m))
            jumps += dq > JOINT_JUMP_RAD or db > BASE_JUMP_M
        previous = res if res.found else previous
    return jumps, ok, times


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--steps", type=int, default=49)
    args = parser.parse_args()
    solver = GraspSolver()
    solver.solve(case_study("case1_force_and_weight"))  # build once: both runs below are warm builds
    rows = {name: _sweep(solver, args.steps, warm) for name, warm in (("cold", False), ("warm_start", True))}
    base = statistics.median(rows["cold"][2])
    print(f"case 1, the 10 N force turning 2 deg per step, {args.steps} steps (both stages)")
    print(f"| solve | steps that jump (> {JOINT_JUMP_RAD} rad or > 5 mm) | success | median [ms] | x cold |")
    print("|---|---|---|---|---|")
    for name, (jumps, ok, times) in rows.items():
        med = statistics.median(times)
        print(f"| {name} | {jumps} of {args.steps - 1} | {ok}/{args.steps} | {med * 1e3:.1f} | {med / base:.2f} |")


if __name__ == "__main__":
    main()
