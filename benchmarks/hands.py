"""Warm solve times of the preset hands (example-robot-data): both stages, the coupled fallback, unreachable answers.

Run: ``python benchmarks/hands.py [--repeat 3]``. Not a test: it prints a table of
the median wall time of ``GraspSolver.solve`` once every problem is built (the
first solve of each case is not counted), its status, and how it was found
(two stages; hand-first: contacts from the hand's own postures; coupled: contacts, forces and posture
solved together). Targets (issue 11):
Allegro with 4 contacts under 3 s (aim 1 s), the Panda hand under 0.5 s, an
unreachable answer under 5 s.

Needs the ``hands`` extra (``pip install "graspopt[hands]"``: the preset hands' URDFs), for the Shadow
hand ``mjcf-hands`` (gymnasium-robotics' MJCF), and for R2D2's claw (pybullet_data's ``r2d2.urdf``: two
fingers of one joint each, declared points on their pads' proximal rims, or mid-pad) ``assets``.
"""

from __future__ import annotations

import argparse
import statistics
import time

CONTACT = {"model": "soft", "mu": 0.9, "torsion": 0.005, "safety": 1.25}
SPHERE45 = {"shape": "sphere", "radius": 0.045, "weight": 3.0}


def _r2d2(x_m: float) -> dict:
    """R2D2's claw (pybullet_data), its fingertips declared points at ``x_m`` along the pads (0.0885: the rim)."""
    import os

    import pybullet_data

    return {
        "urdf": os.path.join(pybullet_data.getDataPath(), "r2d2.urdf"),
        "root_link": "gripper_pole",
        "fingertips": [
            {"link": "left_tip", "point": [x_m, -0.011, 0.0], "normal": [0.0, -1.0, 0.0]},
            {"link": "right_tip", "point": [x_m, 0.0208, 0.0], "normal": [0.0, 1.0, 0.0]},
        ],
    }


def _cube(side_m: float) -> dict:
    return {"shape": "box", "size": [side_m] * 3, "mass": 0.1}


#: name -> (object, gripper table (or what makes it), contacts)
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
    "dex3 3 (knuckle edges), sphere 60 mm": (
        {"shape": "sphere", "radius": 0.03, "weight": 3.0},
        {"preset": "dex3_right", "fingers": ["thumb_pad", "index_edge", "middle_edge"]},
        3,
    ),
    "shadow 3 (th-ff-mf), sphere 50 mm": (
        {"shape": "sphere", "radius": 0.025, "weight": 1.0},
        {"preset": "shadow_right", "fingers": ["th", "ff", "mf"]},
        3,
    ),
    "shadow 5, sphere 50 mm": ({"shape": "sphere", "radius": 0.025, "weight": 1.0}, {"preset": "shadow_right"}, 5),
    "shadow 5, sphere 70 mm": ({"shape": "sphere", "radius": 0.035, "weight": 1.0}, {"preset": "shadow_right"}, 5),
    "adroit 3 (th-ff-mf), sphere 60 mm": (
        {"shape": "sphere", "radius": 0.03, "weight": 1.0},
        {"preset": "adroit_right", "fingers": ["th", "ff", "mf"]},
        3,
    ),
    "r2d2 claw, cube 20 mm, points on the rims": (_cube(0.02), lambda: _r2d2(0.0885), 2),
    "r2d2 claw, cube 40 mm, points on the rims": (_cube(0.04), lambda: _r2d2(0.0885), 2),
    "r2d2 claw, cube 60 mm, points on the rims": (_cube(0.06), lambda: _r2d2(0.0885), 2),
    "r2d2 claw, cube 40 mm, mid-pad points": (_cube(0.04), lambda: _r2d2(0.105), 2),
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
        hand = gripper() if callable(gripper) else gripper
        p = Problem.from_dict({"object": obj, "contact": CONTACT, "gripper": hand, "solve": {"contacts": n}})
        t0 = time.perf_counter()
        res = solver.solve(p)  # builds everything
        first = time.perf_counter() - t0
        times = []
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            res = solver.solve(p)
            times.append(time.perf_counter() - t0)
        source = res.grasps[0].source if res.grasps else ""
        how = source if source in ("coupled", "hand-first") else "two stages"
        if res.problem.gripper.tendon_ends:  # an MJCF hand's tendons at other limits than their default ends
            how += ", tendons at " + ", ".join(sorted({e for _, e in res.problem.gripper.tendon_ends}))
        if res.status != "success":
            how = res.reason_code
        print(f"{name:<40} {statistics.median(times):>15.2f} {first:>10.2f}  {res.status:<12} {how}")


if __name__ == "__main__":
    main()
