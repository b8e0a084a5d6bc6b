"""R2D2's claw (pybullet_data): declared points anywhere on its flat pads, on boxes of several sizes and placements.

Run: ``python benchmarks/claw_points.py [--quick]``. Not a test: it prints, per case, the answer, how it was found
and the solve time, and then the share of verified grasps (issue 23: a verified grasp or the exit-2 line, never
``unreachable``). Each finger has one joint, so its pad lies flat on a box at one opening only: points on the pad's
proximal rim touch tilted; points inside the pad press tilted on an edge of the box. Boxes: cubes of 20, 40 and
60 mm and a 30 x 50 x 70 mm box at the origin; a 40 mm cube at six random placements (seed 0); soft contacts of
mu 0.9, and of mu 0.5 (a friction cone of 22 deg with the safety factor, the pad tilted up to 20 deg). With
``--mesh`` every box is a mesh instead (trimesh's box, its vertices placed, written to an STL file): stage 2 takes
its support from the mesh's hull vertices. Needs the ``assets`` extra (pybullet_data).
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
from hands import CONTACT, _r2d2

#: declared points along the pads [m]: the proximal rim, then inside the pad
POINTS_M = (0.0885, 0.095, 0.105, 0.115)
BOXES_M = ([0.02] * 3, [0.04] * 3, [0.06] * 3, [0.03, 0.05, 0.07])
LOW_MU = {**CONTACT, "mu": 0.5}


def _cases(quick: bool) -> list[tuple[str, dict, dict, float]]:
    rng = np.random.default_rng(0)
    placements = [(rng.uniform(-0.05, 0.05, 3).tolist(), rng.uniform(-np.pi, np.pi, 3).tolist()) for _ in range(6)]
    out = []
    for x in POINTS_M[1:3] if quick else POINTS_M:
        for size in BOXES_M:
            out.append(
                (f"x {x * 1000:.1f} mm, box {'x'.join(f'{s * 1000:.0f}' for s in size)}", {"size": size}, CONTACT, x)
            )
    for k, (pos, rpy) in enumerate(placements[:2] if quick else placements):
        for x in (0.0885, 0.105):
            out.append(
                (
                    f"x {x * 1000:.1f} mm, cube 40 placed {k}",
                    {"size": [0.04] * 3, "position": pos, "rpy": rpy},
                    CONTACT,
                    x,
                )
            )
    for size in BOXES_M[:2] if quick else BOXES_M:
        out.append(
            (f"x 105.0 mm, box {'x'.join(f'{s * 1000:.0f}' for s in size)}, mu 0.5", {"size": size}, LOW_MU, 0.105)
        )
    return out


def _mesh_box(box: dict, folder: Path, k: int) -> dict:
    """The box as an STL mesh (trimesh's box, its vertices moved to the box's placement)."""
    import trimesh

    from graspopt.rotations import rotation_rpy

    tm = trimesh.creation.box(extents=box["size"])
    T = np.eye(4)
    T[:3, :3] = rotation_rpy(box.get("rpy", [0.0, 0.0, 0.0]))
    T[:3, 3] = box.get("position", [0.0, 0.0, 0.0])
    tm.apply_transform(T)
    path = folder / f"box{k}.stl"
    tm.export(path)
    return {"shape": "mesh", "file": str(path), "mass": 0.1}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--quick", action="store_true", help="a third of the cases")
    parser.add_argument("--mesh", action="store_true", help="every box a mesh")
    args = parser.parse_args()

    from graspopt import GraspSolver, Problem

    solver = GraspSolver()
    times, ok = [], 0
    cases = _cases(args.quick)
    folder = Path(tempfile.mkdtemp(prefix="claw_points_"))
    print(f"{'case':<44} {'answer':<14} {'how':<11} {'time [s]':>8}")
    for k, (name, box, contact, x) in enumerate(cases):
        obj = _mesh_box(box, folder, k) if args.mesh else {"shape": "box", "mass": 0.1, **box}
        p = Problem.from_dict(
            {
                "object": obj,
                "contact": contact,
                "gripper": _r2d2(x),
                "solve": {"contacts": 2},
            }
        )
        t0 = time.perf_counter()
        res = solver.solve(p)
        times.append(time.perf_counter() - t0)
        ok += res.status == "success"
        how = res.grasps[0].source if res.grasps else res.reason_code
        print(f"{name:<44} {res.status:<14} {how:<11} {times[-1]:8.2f}", flush=True)
    print(f"verified grasps: {ok} of {len(cases)}; solve time median {statistics.median(times):.2f} s, "
          f"largest {max(times):.2f} s")  # fmt: skip


if __name__ == "__main__":
    main()
