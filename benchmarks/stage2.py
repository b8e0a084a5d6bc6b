"""Stage-2 time per case study (warm: problems built) and end-to-end ``graspopt solve`` wall time.

Run: ``python benchmarks/stage2.py [--repeat 5]``. Not a test: it prints a table.

Needs graspopt alone (no extra).
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()

    from graspopt import GraspSolver
    from graspopt.model.cases import CASE_STUDIES, case_study

    solver = GraspSolver()
    print(f"{'case':<26} {'stage 2 warm median [ms]':>25} {'max |tau| [N m]':>16} {'graspopt solve [s]':>19}")
    for name in CASE_STUDIES:
        p = case_study(name)
        res = solver.solve(p)  # builds everything
        s1 = res.contacts
        assert s1 is not None
        gripper = solver.gripper(p.gripper)
        opts = p.solve.stage2
        times = []
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            s2 = solver.postures.solve(gripper, p.object, s1, opts)
            times.append(time.perf_counter() - t0)
        problem_file = EXAMPLES / f"{name}.toml"
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            subprocess.run(
                [sys.executable, "-m", "graspopt.cli", "solve", str(problem_file), "--json", f"{tmp}/r.json", "-q"],
                check=True,
            )
            wall = time.perf_counter() - t0
        print(
            f"{name:<26} {statistics.median(times) * 1e3:>25.1f} {s2.postures[0].max_abs_torque:>16.5f} {wall:>19.2f}"
        )


if __name__ == "__main__":
    main()
