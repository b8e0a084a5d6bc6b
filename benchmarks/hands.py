"""Warm solve times of the preset hands (example-robot-data): both stages, the coupled fallback, unreachable answers.

Run: ``python benchmarks/hands.py [--repeat 3]``. Not a test: it prints a table of
the median wall time of ``GraspSolver.solve`` once every problem is built (the
first solve of each case is not counted), its status, and how it was found
(two stages, or contacts, forces and posture solved together). Targets (issue 11):
Allegro with 4 contacts under 3 s (aim 1 s), the Panda hand under 0.5 s, an
unreachable answer under 5 s.

Needs the ``hands`` extra (``pip install "graspopt[hands]"``: the preset hands' URDFs) and, for the Shadow
hand, ``mjcf-hands`` (gymnasium-robotics' MJCF).
"""

from __future__ import annotations

import argparse
import statistics
import time

CONTACT = {"model": "soft", "mu": 0.9, "torsion": 0.005, "safety": 1.25}
SPHERE45 = {"shape": "sphere", "radius": 0.045, "weight": 3.0}

#: name -> (object, gripper table, contacts)
CASES = {
    "allegro 2 (thumb-index), sphere 45 mm": (SPHERE45, {"preset": "allegro_right", "fingers": ["thumb", "index"]}, 2),
    "allegro 3, sphere 45 mm": (SPHERE45, {"preset": "allegro_right", "fingers": ["thumb", "index", "middle"]}, 3),
    "allegro 4, sphere 45 mm": (SPHERE45, {"preset": "allegro_right"}, 4),
    "panda, box 50x60x70": ({"shape": "box", "size": [0.05, 0.06, 0.07], "weight": 3.0}, {"preset": "panda_hand"}, 2),
    "panda, cylinder r25 h70": (
        {"shape": "cylinder", "radius": 0.025, "height": 0.07, "weight": 3.0},
        {"preset": "panda_hand"},
        2,
    ),
    "panda, box 50x60x100 (fallback)": (
        {"shape": "box", "size": [0.05, 0.06, 0.1], "weight": 3.0},
        {"preset": "panda_hand"},
        2,
    ),
    "baxter, box 40x30x50": (
        {"shape": "box", "size": [0.04, 0.03, 0.05], "weight": 3.0},
        {"preset": "baxter_gripper"},
        2,
    ),
    "dex3 2 (thumb-index), sphere 30 mm": (
        {"shape": "sphere", "radius": 0.03, "weight": 3.0},
        {"preset": "dex3_right", "fingers": ["thumb", "index"]},
        2,
    ),
    "dex3 3, bar r25 h100": (
        {"shape": "cylinder", "radius": 0.025, "height": 0.1, "weight": 3.0},
        {"preset": "dex3_right"},
        3,
    ),
    "shadow 3 (th-ff-mf), sphere 50 mm": (
        {"shape": "sphere", "radius": 0.025, "weight": 1.0},
        {"preset": "shadow_right", "fingers": ["th", "ff", "mf"]},
        3,
    ),
    "shadow 5, sphere 50 mm": ({"shape": "sphere", "radius": 0.025, "weight": 1.0}, {"preset": "shadow_right"}, 5),
    "shadow 5, sphere 70 mm": ({"shape": "sphere", "radius": 0.035, "weight": 1.0}, {"preset": "shadow_right"}, 5),
    "unreachable: dex3 3, sphere 30 mm": (
        {"shape": "sphere", "radius": 0.03, "weight": 3.0},
        {"preset": "dex3_right"},
        3,
    ),
    "unreachable: panda, box 90x100x110": (
        {"shape": "box", "size": [0.09, 0.1, 0.11], "weight": 3.0},
        {"preset": "panda_hand"},
        2,
    ),
    "unreachable: allegro 2, sphere 200 mm": (
        {"shape": "sphere", "radius": 0.2, "weight": 3.0},
        {"preset": "allegro_right", "fingers": ["thumb", "index"]},
        2,
    ),
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--only", default="", help="only the cases whose name contains this (e.g. shadow)")
    args = parser.parse_args()

    from graspopt import GraspSolver, Problem

    solver = GraspSolver()
    print(f"{'case':<40} {'warm median [s]':>15} {'first [s]':>10}  {'status':<12} how")
    for name, (obj, gripper, n) in CASES.items():
        if args.only not in name:
            continue
        p = Problem.from_dict({"object": obj, "contact": CONTACT, "gripper": gripper, "solve": {"contacts": n}})
        t0 = time.perf_counter()
        res = solver.solve(p)  # builds everything
        first = time.perf_counter() - t0
        times = []
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            res = solver.solve(p)
            times.append(time.perf_counter() - t0)
        how = "coupled" if "solved together found" in res.message else "two stages"
        if res.problem.gripper.tendon_ends:  # an MJCF hand's tendons at other limits than their default ends
            how += ", tendons at " + ", ".join(sorted({e for _, e in res.problem.gripper.tendon_ends}))
        if res.status != "success":
            how = res.reason_code
        print(f"{name:<40} {statistics.median(times):>15.2f} {first:>10.2f}  {res.status:<12} {how}")


if __name__ == "__main__":
    main()
