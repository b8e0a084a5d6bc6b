"""Batch throughput: verified grasps per second with 1 and 2 local workers, side by side. Not part of the tests.

Run: ``python benchmarks/batch.py`` (``--quick`` for a shorter run,
``--workers 1 2 4`` for other counts). Two sets, both through the whole pipeline
(stage 1, stage 2 with the two-finger gripper, the independent checks):

* the paper's two case studies, each with many seeds;
* a mixed set: five shapes x four tasks, with seeds.

Per set and worker count: the wall time (spawning the workers included), the
verified grasps per second over it, the same at steady state (from the
``workers``-th record on, so the ~1 s start of the workers is left out), and
the ratio to one worker. BODex makes 49 grasps/s on one RTX 3090 GPU.

Needs graspopt alone (no extra).
"""

from __future__ import annotations

import argparse
import time
from typing import Any

from graspopt import Problem
from graspopt.batch import BatchItem, solve_many
from graspopt.model.cases import CASE_STUDIES, case_study

BODEX_GRASPS_PER_S = 49.0  # BODex on one RTX 3090

SHAPES: list[dict[str, Any]] = [
    {"shape": "sphere", "radius": 0.04, "mass": 0.3},
    {"shape": "box", "size": [0.05, 0.04, 0.04], "mass": 0.3},
    {"shape": "cylinder", "radius": 0.03, "height": 0.08, "mass": 0.3},
    {"shape": "ellipsoid", "radii": [0.045, 0.035, 0.03], "mass": 0.3},
    {"shape": "superquadric", "radii": [0.04, 0.035, 0.03], "exponents": [0.6, 0.6], "mass": 0.3},
]
TASKS: list[dict[str, Any]] = [
    {},
    {"force": [0.0, 3.0, 0.0]},
    {"moment": [0.0, 0.0, 0.02]},
    {"force": [1.0, 0.0, 0.0], "moment": [0.01, 0.0, 0.0]},
]


def case_items(seeds: int) -> list[BatchItem]:
    return [BatchItem(f"{name}-{s}", case_study(name)) for name in CASE_STUDIES for s in range(seeds)]


def mixed_items(seeds: int) -> list[BatchItem]:
    items = []
    for shape in SHAPES:
        for j, task in enumerate(TASKS):
            problem = Problem.from_dict({"object": shape, "task": task, "contact": {"model": "soft", "mu": 0.8}})
            items += [BatchItem(f"{shape['shape']}-t{j}-{s}", problem) for s in range(seeds)]
    return items


def measure(items: list[BatchItem], workers: int) -> dict[str, float]:
    """One batch; wall time, grasps/s over it and at steady state."""
    t0 = time.perf_counter()
    stamps: list[tuple[float, bool]] = []
    run = solve_many(items, workers=workers, seed=0)
    for rec in run:
        stamps.append((time.perf_counter() - t0, rec.found))
    wall = time.perf_counter() - t0
    k = min(workers, len(stamps) - 1)
    t_k = stamps[k - 1][0] if k > 0 else 0.0
    steady = sum(found for _, found in stamps[k:]) / max(stamps[-1][0] - t_k, 1e-9)
    s = run.summary
    return {
        "n": len(items),
        "success": s.statuses["success"],
        "wall_s": wall,
        "rate": s.statuses["success"] / wall,
        "steady": steady,
        "stage1_ms": 1e3 * s.stage_s["stage1_s"] / s.solved,
        "stage2_ms": 1e3 * s.stage_s["stage2_s"] / s.solved,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer seeds")
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    args = ap.parse_args()
    seeds_case, seeds_mixed = (8, 1) if args.quick else (40, 4)
    sets = {"case studies": case_items(seeds_case), "mixed (5 shapes x 4 tasks)": mixed_items(seeds_mixed)}
    print(f"{'set':<28}{'workers':>8}{'problems':>9}{'success':>8}{'wall s':>8}{'grasps/s':>10}{'steady':>8}", end="")
    print(f"{'x 1 worker':>11}{'stage 1 ms':>11}{'stage 2 ms':>11}")
    for name, items in sets.items():
        base: dict[str, float] = {}
        for w in args.workers:
            m = measure(items, w)
            base = base or m
            ratio = m["steady"] / base["steady"] if base["steady"] else float("nan")
            print(
                f"{name:<28}{w:>8}{m['n']:>9}{m['success']:>8}{m['wall_s']:>8.1f}{m['rate']:>10.2f}{m['steady']:>8.2f}"
                f"{ratio:>11.2f}{m['stage1_ms']:>11.1f}{m['stage2_ms']:>11.1f}"
            )
    print(f"BODex: {BODEX_GRASPS_PER_S:.0f} grasps/s on one RTX 3090 GPU")


if __name__ == "__main__":
    main()
