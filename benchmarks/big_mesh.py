"""A 2-million-face mesh through stage 1: load, first and warm solve, peak memory, the objective, verification.

Run: ``python benchmarks/big_mesh.py [--faces 2000000] [--seeds 5]``. Not a test. It builds the
mesh in code (the example mug, ``examples/meshes/mug.stl``, subdivided until it has at least
``--faces`` faces: 2 576 896; the shape does not change) and writes it as a binary STL to a temporary
folder; nothing is downloaded or kept. A fresh process then loads it as a user would (the example mug
problem, ``examples/mug.toml``, with the big file), so its peak memory (``ru_maxrss``) is graspopt's
alone, and solves stage 1 (``posture = false``) once cold and once warm. Printed:

- the load (trimesh's STL reader, the closed-surface check, the model and its index), the first
  solve (the simplified surface, the CasADi build, DE and IPOPT, the checks on the mesh) and a warm
  one; the peak memory of the load and first solve;
- the objective over ``--seeds`` seeds next to the same problem on the mug's own 10 066 faces
  (the baseline, in this run): stage 1's answer is a local optimum whichever mesh it runs on;
- whether the answer verifies on the original mesh: ``GraspResult.from_json`` reads the result back
  (the mesh loaded again, every claim recomputed), and the contacts' distance to the mesh's own
  triangles by a coal BVH built here.

Targets (issue 20): load and first solve under 20 s, under 2 GB (the wall times on a busy machine
are longer than the CPU times, printed beside them). The cache is off in the measured
process (``GRASPOPT_CACHE_DIR=off``: a cold first run); ``--cached`` runs it with a cache folder, twice.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
EXAMPLES = HERE.parent / "examples"


def _problem(stl: Path):
    """The example mug problem with another mesh file (stage 1 alone)."""
    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10
        import tomli as tomllib

    from graspopt import Problem

    data = tomllib.loads((EXAMPLES / "mug.toml").read_text())
    data["object"]["file"] = str(stl)
    data["solve"]["posture"] = False
    return Problem.from_dict(data, base_dir=EXAMPLES)


def _peak_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def write_mesh(path: Path, faces: int) -> int:
    """The subdivided mug written as a binary STL [mm]; its face count."""
    sys.path.insert(0, str(EXAMPLES / "meshes"))
    from make_meshes import dense_mug

    mesh = dense_mug(faces)
    mesh.export(path)
    return len(mesh.faces)


def measure(stl: Path, seeds: int) -> dict:
    """In this (fresh) process: load, first and warm solve, the peak memory, then the verification."""
    import dataclasses

    t0 = time.perf_counter()
    import trimesh  # noqa: F401  (imports, apart: every mesh pays them)

    from graspopt import GraspSolver

    out: dict = {"import_s": time.perf_counter() - t0}
    t0, c0 = time.perf_counter(), time.process_time()
    problem = _problem(stl)
    out.update(load_s=time.perf_counter() - t0, load_cpu_s=time.process_time() - c0, faces=problem.object.n_faces)
    solver = GraspSolver()
    t0, c0 = time.perf_counter(), time.process_time()
    res = solver.solve(problem)
    out.update(first_s=time.perf_counter() - t0, first_cpu_s=time.process_time() - c0)
    out["peak_mb"] = _peak_mb()
    surface = problem.object.search_surface()  # None below the threshold: stage 1 searches the mesh itself
    out["search_faces"] = surface.n_faces if surface is not None else len(problem.object.faces)
    t0 = time.perf_counter()
    solver.solve(problem)
    out["warm_s"] = time.perf_counter() - t0
    out["status"] = res.status
    out["objectives"] = []
    for seed in range(seeds):
        r = res if seed == 0 else solver.solve(dataclasses.replace(problem, solve=problem.solve.with_seed(seed)))
        out["objectives"].append(r.contacts.objective if r.found else None)
    out.update(verify(res, problem.object))
    return out


def verify(res, shape) -> dict:
    """The result read back (from_json: the mesh loaded again, every claim recomputed) and coal's distances."""
    import coal

    from graspopt.results.grasp import GraspResult

    if not res.found:
        return {"verified": False, "why": res.message}
    t0 = time.perf_counter()
    try:
        GraspResult.from_json(json.loads(res.to_json()))
        verified, why = True, ""
    except Exception as exc:  # a refused claim: report it
        verified, why = False, str(exc)
    bvh = coal.BVHModelOBBRSS()
    bvh.beginModel(len(shape.faces), len(shape.vertices_m))
    bvh.addVertices(np.ascontiguousarray(shape.vertices_m))
    bvh.addTriangles(np.ascontiguousarray(shape.faces, np.int32))
    bvh.endModel()
    req, dist = coal.DistanceRequest(), []
    for p in res.contacts.points_m:
        r = coal.DistanceResult()
        dist.append(coal.distance(bvh, coal.Transform3s(), coal.Sphere(0.0), coal.Transform3s(np.eye(3), p), req, r))
    return {
        "verified": verified,
        "why": why,
        "surface_m": float(np.abs(dist).max()),
        "verify_s": time.perf_counter() - t0,
    }


def baseline(seeds: int) -> list[float | None]:
    """The same problem on the mug's own 10 066 faces, per seed."""
    import dataclasses

    from graspopt import GraspSolver

    problem, solver = _problem(EXAMPLES / "meshes" / "mug.stl"), GraspSolver()
    out = []
    for seed in range(seeds):
        r = solver.solve(dataclasses.replace(problem, solve=problem.solve.with_seed(seed)))
        out.append(r.contacts.objective if r.found else None)
    return out


def _run_child(stl: Path, seeds: int, cache: str) -> dict:
    env = {**os.environ, "GRASPOPT_CACHE_DIR": cache}
    cmd = [sys.executable, __file__, "--measure", str(stl), "--seeds", str(seeds)]
    r = subprocess.run(cmd, capture_output=True, text=True, env=env, check=False)
    if r.returncode:
        raise SystemExit(f"the measuring process failed:\n{r.stderr}")
    return json.loads(r.stdout.strip().splitlines()[-1])


def _fmt(values: list[float | None]) -> str:
    ok = [v for v in values if v is not None]
    if not ok:
        return "none found"
    return f"best {min(ok):.3f}, median {statistics.median(ok):.3f} N^2 ({' '.join(f'{v:.2f}' for v in ok)})"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--faces", type=int, default=2_000_000, help="at least this many faces")
    parser.add_argument("--seeds", type=int, default=5, help="stage-1 seeds for the objective")
    parser.add_argument("--cached", action="store_true", help="with a cache folder: a cold and a cached run")
    parser.add_argument("--measure", type=Path, help=argparse.SUPPRESS)  # the measuring child process
    args = parser.parse_args()
    if args.measure is not None:
        print(json.dumps(measure(args.measure, args.seeds)))
        return
    with tempfile.TemporaryDirectory(prefix="graspopt-big-mesh-") as tmp:
        stl = Path(tmp) / "dense_mug.stl"
        t0 = time.perf_counter()
        n = write_mesh(stl, args.faces)
        size_mb, took = stl.stat().st_size / 1e6, time.perf_counter() - t0
        print(f"mesh: the example mug subdivided, {n} faces, {size_mb:.0f} MB STL ({took:.1f} s)")
        runs = [("cold (cache off)", "off")]
        if args.cached:
            runs = [("cold (empty cache)", str(Path(tmp) / "cache")), ("cached", str(Path(tmp) / "cache"))]
        for name, cache in runs:
            m = _run_child(stl, args.seeds, cache)
            total = m["load_s"] + m["first_s"]
            print(f"\n{name}: {m['faces']} faces, stage 1 on {m['search_faces']} simplified faces")
            print(f"  imports     {m['import_s']:7.2f} s   (graspopt, trimesh: any mesh pays them)")
            print(f"  load        {m['load_s']:7.2f} s   (CPU {m['load_cpu_s']:.2f} s)")
            print(f"  first solve {m['first_s']:7.2f} s   (CPU {m['first_cpu_s']:.2f} s; load + first: {total:.2f} s)")
            print(f"  warm solve  {m['warm_s']:7.2f} s")
            print(f"  peak memory {m['peak_mb']:7.0f} MB  (load and first solve, target < 2048 MB)")
            print(f"  status      {m['status']}; objective {_fmt(m['objectives'])}")
            print(
                f"  verified on the original: {'yes' if m['verified'] else 'NO ' + m['why']} (from_json), "
                f"contacts {m.get('surface_m', float('nan')):.1e} m from its triangles (coal)"
            )
    print(f"\nbaseline, the mug's own 10066 faces: objective {_fmt(baseline(args.seeds))}")


if __name__ == "__main__":
    main()
