"""Planning code: one solver, many tasks, no rebuilds.

A planner that must hold the paper's sphere against a force that changes
direction asks graspopt for a grasp per task. The CasADi problems are built on
the first call only; every later call re-solves them with new parameters.
"""

from __future__ import annotations

import math
import time

from _common import output_dir

from graspopt import GraspSolver, Task
from graspopt.model.cases import case_study

if __name__ == "__main__":
    output_dir(__doc__)
    solver = GraspSolver()
    base = case_study("case1_force_and_weight")
    print(
        f"{'angle [deg]':>11} {'status':>8} {'build [ms]':>10} {'stage 1 [ms]':>12} {'stage 2 [ms]':>12} "
        f"{'sum f^2 [N^2]':>13} {'max |tau| [N m]':>15}"
    )
    for deg in range(0, 181, 45):
        a = math.radians(deg)
        problem = base.with_task(Task(force_N=[0.0, 10.0 * math.cos(a), 10.0 * math.sin(a)]))
        t0 = time.perf_counter()
        r = solver.solve(problem)
        tau = r.postures[0].max_abs_torque if r.postures else float("nan")
        obj = r.contacts.objective if r.contacts else float("nan")
        print(
            f"{deg:>11} {r.status:>8} {r.timing.build_s * 1e3:>10.1f} {r.timing.stage1_s * 1e3:>12.1f} "
            f"{r.timing.stage2_s * 1e3:>12.1f} {obj:>13.4f} {tau:>15.5f}"
        )
