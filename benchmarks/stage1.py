"""Stage-1 time per case study: warm (problem built) and cold (import + build + solve).

Run: ``python benchmarks/stage1.py [--repeat 20]``. Not a test: it prints a table.

Needs graspopt alone (no extra).
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time

COLD = """
import time
t0 = time.perf_counter()
from graspopt import ContactSynthesizer
from graspopt.model.cases import case_study
p = case_study({name!r})
res = ContactSynthesizer().synthesize(p.object, p.task, p.contact, p.solve.stage1)
assert res.status == "success", res.message
print(time.perf_counter() - t0)
"""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeat", type=int, default=20)
    args = parser.parse_args()

    from graspopt import ContactSynthesizer
    from graspopt.model.cases import CASE_STUDIES, case_study

    print(f"{'case':<26} {'warm median [ms]':>17} {'warm min [ms]':>14} {'cold [s]':>9} {'objective [N^2]':>16}")
    for name in CASE_STUDIES:
        p = case_study(name)
        syn = ContactSynthesizer()
        res = syn.synthesize(p.object, p.task, p.contact, p.solve.stage1)  # build
        times = []
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            res = syn.synthesize(p.object, p.task, p.contact, p.solve.stage1)
            times.append(time.perf_counter() - t0)
        cold = float(
            subprocess.run(
                [sys.executable, "-c", COLD.format(name=name)], capture_output=True, text=True, check=True
            ).stdout
        )
        print(
            f"{name:<26} {statistics.median(times) * 1e3:>17.1f} {min(times) * 1e3:>14.1f} {cold:>9.2f} "
            f"{res.best.objective:>16.6f}"
        )


if __name__ == "__main__":
    main()
