"""Placed primitives through stage 1: is every ``success`` in equilibrium about the real COM? (issue 19)

Run: ``python benchmarks/placements.py [--n 1000] [--seed 0] [--old-com]`` (stage 1 alone, about
0.1 s a problem). Not a test: it prints the status counts, the false successes and the worst
residual.

The distribution (:func:`random_object`): a sphere, ellipsoid, box, cylinder or superquadric of
sizes 20-70 mm and 0.05-1 kg, at a random ``position`` within 0.1 m of the origin and a random
``rpy``; in 30 % of the problems an explicit ``com`` inside the shape (up to half its smallest
half-size from the centre); a random task force (about 5 N per component) and, in 30 %, a random
moment (about 0.05 N m); soft or hard contacts, mu 0.5-1.2, 2-4 contacts, force closure.

Each answer is checked here with plain numpy, against the COM this script computes from the
placement itself (``com`` when given, else ``position``: a primitive's centre of mass is its
centre): ``sum f + F + m g = 0`` and ``sum (p - c) x f + t n + M = 0``. A ``success`` whose residual
exceeds 1e-8 is a false success. ``--old-com`` solves with the COM graspopt used before issue 19
(the given ``com``, else the frame's origin) and checks against the real one: the false successes
of the old code.

Needs graspopt alone (no extra).
"""

from __future__ import annotations

import argparse
import time
from collections import Counter
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from graspopt import GraspSolver, Problem

KINDS = ("sphere", "ellipsoid", "box", "cylinder", "superquadric")
#: a success whose equilibrium residual about the real COM exceeds this is false [N, N m]
TOLERANCE = 1e-8


def _size(kind: str, rng: np.random.Generator) -> tuple[dict[str, Any], float]:
    """The size keys of a random primitive and the radius of a ball about its centre that it holds [m]."""
    r = rng.uniform(0.02, 0.07, 3)
    if kind == "sphere":
        return {"radius": float(r[0])}, float(r[0])
    if kind == "ellipsoid":
        return {"radii": r.tolist()}, float(r.min())
    if kind == "box":
        return {"size": (2 * r).tolist()}, float(r.min())
    if kind == "cylinder":
        return {"radius": float(r[0]), "height": float(2 * r[1])}, float(min(r[0], r[1]))
    exponents = rng.uniform(0.3, 1.0, 2)
    return {"radii": r.tolist(), "exponents": exponents.tolist()}, float(r.min())  # convex: holds the inner box


def random_object(rng: np.random.Generator) -> tuple[dict[str, Any], np.ndarray]:
    """A random placed primitive's ``[object]`` table and its centre of mass, computed here [m]."""
    kind = str(rng.choice(KINDS))
    size, inner_m = _size(kind, rng)
    position = rng.uniform(-0.1, 0.1, 3)
    rpy = rng.uniform(-np.pi, np.pi, 3)
    obj: dict[str, Any] = {"shape": kind, **size, "mass": float(rng.uniform(0.05, 1.0))}
    obj |= {"position": position.tolist(), "rpy": rpy.tolist()}
    com = position
    if rng.random() < 0.3:  # a COM inside the shape: within half the inner box's half-size of its centre
        R = Rotation.from_euler("ZYX", rpy[::-1]).as_matrix()  # URDF rpy: R = Rz(yaw) Ry(pitch) Rx(roll)
        offset = rng.uniform(-1.0, 1.0, 3) * 0.5 * inner_m / np.sqrt(3.0)
        com = position + R @ offset
        obj["com"] = com.tolist()
    return obj, com


def random_problem(rng: np.random.Generator) -> tuple[dict[str, Any], np.ndarray]:
    """A random stage-1 problem as a problem file's tables, and its COM computed here."""
    obj, com = random_object(rng)
    task = {"force": rng.normal(0.0, 5.0, 3).tolist()}
    if rng.random() < 0.3:
        task["moment"] = rng.normal(0.0, 0.05, 3).tolist()
    kind = str(rng.choice(["soft", "soft", "hard"]))
    contact = {"model": kind, "mu": float(rng.uniform(0.5, 1.2))}
    n = int(rng.integers(2, 5)) if kind == "soft" else int(rng.integers(3, 5))
    solve = {"posture": False, "contacts": n, "seed": int(rng.integers(1000))}
    return {"object": obj, "task": task, "contact": contact, "solve": solve}, com


def residual(data: dict[str, Any], com: np.ndarray, points: Any, forces: Any, moments: Any) -> float:
    """The norm of ``[sum f + F + m g; sum (p - com) x f + m_i + M]``, from the problem's own numbers."""
    task, mass = data["task"], data["object"]["mass"]
    F = np.asarray(task["force"], float) + mass * np.array([0.0, 0.0, -9.81])
    M = np.asarray(task.get("moment", [0.0, 0.0, 0.0]), float)
    p, f, m = (np.asarray(v, float).reshape(-1, 3) for v in (points, forces, moments))
    return float(np.linalg.norm(np.concatenate([f.sum(0) + F, (np.cross(p - com, f) + m).sum(0) + M])))


def run(n: int, seed: int, old_com: bool) -> None:
    solver = GraspSolver()
    rng = np.random.default_rng(seed)
    statuses: Counter[str] = Counter()
    false_successes, worst, t0 = 0, 0.0, time.perf_counter()
    for _ in range(n):
        data, com = random_problem(rng)
        problem = Problem.from_dict(data)
        if old_com:  # before issue 19: the given com, else the frame's origin
            problem.object.com_m = np.asarray(data["object"].get("com", [0.0, 0.0, 0.0]), float)
        result = solver.solve(problem)
        statuses[result.status] += 1
        if result.status != "success":
            continue
        assert result.contacts is not None
        sets = [result.contacts, *result.candidates]
        r = max(residual(data, com, c.points_m, c.forces_N, c.moments_Nm) for c in sets)
        worst = max(worst, r)
        false_successes += r > TOLERANCE
    elapsed = time.perf_counter() - t0
    what = "the old COM (given com, else the origin)" if old_com else "graspopt's COM"
    print(f"{n} random placed primitives, stage 1, solved with {what}, seed {seed}: {elapsed:.1f} s")
    print("statuses:", dict(sorted(statuses.items())))
    print(f"false successes (residual about the COM computed here > {TOLERANCE:g}): {false_successes}")
    print(f"worst residual of a success: {worst:.3g}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=1000, help="how many problems (default 1000)")
    ap.add_argument("--seed", type=int, default=0, help="the generator's seed")
    ap.add_argument("--old-com", action="store_true", help="solve with the COM graspopt used before issue 19")
    args = ap.parse_args()
    run(args.n, args.seed, args.old_com)


if __name__ == "__main__":
    main()
