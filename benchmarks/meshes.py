"""Mesh objects: load and build time, warm stage 1 against the primitive sphere, a 100k-face mesh.

Run: ``python benchmarks/meshes.py [--repeat 5]``. Not a test: it prints, per
object, the time to load the mesh (trimesh, the face patches, coal's BVH), the
first stage-1 solve (which builds the CasADi problem when the kind is new) and
the warm median, with the objective and the ratio to the primitive sphere's
warm time in the same run (the baseline). Targets (issue 12): stage 1 on a
10k-face mesh warm under 0.3 s (aim 0.1 s), build and load under 2 s, a
100k-face mesh works.

Needs graspopt alone (no extra).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from dataclasses import replace
from pathlib import Path

HERE = Path(__file__).resolve().parent
MESHES = HERE.parent / "examples" / "meshes"


def _timed(fn, repeat: int) -> tuple[float, object]:
    out, times = None, []
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()

    import trimesh

    from graspopt.model.cases import case_study
    from graspopt.objects.mesh import load_mesh, mesh_from_trimesh
    from graspopt.stage1.synthesizer import ContactSynthesizer

    sys.path.insert(0, str(MESHES))
    from make_meshes import dense_mug

    problem = case_study("case2_weight_only")
    synth = ContactSynthesizer()
    ico = trimesh.creation.icosphere(subdivisions=4, radius=0.05)
    objects = {
        "sphere (primitive, baseline)": lambda: problem.object,
        "icosphere 5120 faces": lambda: mesh_from_trimesh(ico, mass_kg=problem.object.mass_kg),
        "mug 10066 faces": lambda: load_mesh(MESHES / "mug.stl", 1e-3, mass_kg=0.35),
        "bottle 8640 faces": lambda: load_mesh(MESHES / "bottle.stl", 1e-3, mass_kg=0.5),
        "dense mug 161k faces": lambda: mesh_from_trimesh(dense_mug().apply_scale(1e-3), mass_kg=0.35),
    }
    print(f"{'object':<30} {'load [s]':>9} {'first [s]':>10} {'warm [s]':>9} {'x sphere':>9} {'J* [N^2]':>10}")
    base = None
    for name, make in objects.items():
        t0 = time.perf_counter()
        shape = make()
        load = time.perf_counter() - t0
        p = replace(problem, object=shape)
        t0 = time.perf_counter()
        synth.synthesize(p.object, p.task, p.contact, p.solve.stage1)
        first = time.perf_counter() - t0
        warm, res = _timed(lambda p=p: synth.synthesize(p.object, p.task, p.contact, p.solve.stage1), args.repeat)
        base = base or warm
        objective = res.best.objective if res.found else float("nan")  # type: ignore[union-attr]
        print(f"{name:<30} {load:>9.3f} {first:>10.3f} {warm:>9.3f} {warm / base:>9.2f} {objective:>10.4f}")


if __name__ == "__main__":
    main()
