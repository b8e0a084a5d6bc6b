"""Meshes as they ship: pybullet's asset-library objects, stage 1, and no contact inside the solid.

Run: ``python benchmarks/wild_meshes.py [--cache]`` (needs ``pip install "graspopt[assets]"``: the
objects are read from the installed ``pybullet_data``, never copied into the repository): the OBJ files
of ``random_urdfs/000`` to ``029`` (convex decompositions, ``o convex_0`` ...), ``duck_vhacd`` and
``teddy_vhacd`` (15 overlapping hulls), each with the scale and mass of its URDF. Each is solved at
stage 1 (soft contacts, mu 0.6, torsion 0.005 m, the weight as the task, ``posture = false``).

Per object: the file's faces and pieces, the solid's bodies and faces, the answer (``exit 2`` when the
problem is refused), the time (loading, the union and stage 1; a fresh cache unless ``--cache``), and
how many contacts lie inside the solid by an independent check: the file re-read here (its ``o``/``g``
groups by a few lines of parsing, each a trimesh mesh), a contact is inside when a point just outside it
(``1e-6 L`` and 1e-3 file units along its normal: above the 0.0007-unit gaps between pybullet's pieces)
is inside one of the file's pieces (trimesh's ``contains``), or when it lies more than 1e-3 file units
from every face of the file. Target (issue 20): at least 27 of the 30 (here 32) give an answer, 0
contacts inside.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import numpy as np

#: pybullet's convex decompositions are pressed together with gaps up to 0.0007 file units: probe beyond them
PROBE_UNITS = 1e-3


def objects() -> list[tuple[str, Path, float, float]]:
    """``(name, obj file, scale, mass [kg])`` of the 30 objects and the extra one, from their URDFs."""
    try:
        import pybullet_data
    except ImportError:
        sys.exit('benchmarks/wild_meshes.py needs pybullet_data: pip install "graspopt[assets]"')
    root = Path(pybullet_data.getDataPath())
    urdfs = [root / "random_urdfs" / f"{i:03d}" / f"{i:03d}.urdf" for i in range(30)]
    urdfs += [root / "duck_vhacd.urdf", root / "teddy_vhacd.urdf"]
    out = []
    for urdf in urdfs:
        link = ET.parse(urdf).getroot()
        mesh = link.find(".//collision/geometry/mesh")
        mass = link.find(".//inertial/mass")
        assert mesh is not None and mass is not None, urdf
        scale = float(mesh.get("scale", "1 1 1").split()[0])
        out.append((urdf.stem, urdf.parent / mesh.get("filename", ""), scale, float(mass.get("value", "0"))))
    return out


def file_pieces(path: Path, scale: float) -> list[Any]:
    """The OBJ file's ``o``/``g`` groups as trimesh meshes in metres (parsed here, not by graspopt)."""
    import trimesh

    vertices: list[list[float]] = []
    groups: list[list[list[int]]] = [[]]
    for line in path.read_text().splitlines():
        parts = line.split()
        if not parts:
            continue
        if parts[0] == "v":
            vertices.append([float(x) for x in parts[1:4]])
        elif parts[0] in ("o", "g") and groups[-1]:
            groups.append([])
        elif parts[0] == "f":
            idx = [int(p.split("/")[0]) for p in parts[1:]]
            idx = [i - 1 if i > 0 else len(vertices) + i for i in idx]
            groups[-1] += [[idx[0], idx[k], idx[k + 1]] for k in range(1, len(idx) - 1)]
    V = np.asarray(vertices) * scale
    out = []
    for faces in groups:
        if faces:
            m = trimesh.Trimesh(V, np.asarray(faces), process=True)
            m.fix_normals()
            out.append(m)
    return out


def inside_count(pieces: list[Any], points: np.ndarray, normals: np.ndarray, scale: float) -> tuple[int, float]:
    """Contacts inside the solid by the independent test (module docstring), and the largest distance to the file."""
    import trimesh

    whole: Any = trimesh.util.concatenate(pieces)
    L = 0.5 * float(np.ptp(whole.vertices, axis=0).max())
    _, dist, _ = trimesh.proximity.closest_point(whole, points)
    bad = dist > PROBE_UNITS * scale
    for delta in (1e-6 * L, PROBE_UNITS * scale):
        probe = points + delta * normals
        for m in pieces:
            bad |= m.contains(probe)
    return int(bad.sum()), float(dist.max(initial=0.0))


def run(solver: Any, name: str, path: Path, scale: float, mass: float) -> dict[str, Any]:
    """One object: load, solve stage 1, check the contacts independently."""
    from graspopt import Problem
    from graspopt.errors import ProblemError

    pieces = file_pieces(path, scale)
    row: dict[str, Any] = {"name": name, "faces": sum(len(m.faces) for m in pieces), "pieces": len(pieces)}
    problem = {
        "object": {"shape": "mesh", "file": str(path), "scale": scale, "mass": mass},
        "contact": {"model": "soft", "mu": 0.6, "torsion": 0.005},
        "solve": {"posture": False, "seed": 0},
    }
    t0 = time.perf_counter()
    try:
        p = Problem.from_dict(problem)
        result = solver.solve(p)
    except ProblemError as exc:
        row.update(status="exit 2", time=time.perf_counter() - t0, bodies="-", solid="-", inside=0, dist=0.0)
        row["why"] = str(exc)
        return row
    row["time"] = time.perf_counter() - t0
    solid = p.object.solid  # type: ignore[attr-defined]
    row.update(status=result.status, bodies=len(solid.bodies), solid=p.object.n_faces)  # type: ignore[attr-defined]
    row["inside"], row["dist"] = 0, 0.0
    if result.contacts is not None:
        row["inside"], row["dist"] = inside_count(pieces, result.contacts.points_m, result.contacts.normals, scale)
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--cache", action="store_true", help="use the user's cache folder (default: a fresh one)")
    parser.add_argument("names", nargs="*", help="only these objects (e.g. 000 duck_vhacd)")
    args = parser.parse_args()
    if not args.cache:
        os.environ["GRASPOPT_CACHE_DIR"] = tempfile.mkdtemp(prefix="graspopt-wild-")
    from graspopt import GraspSolver

    solver = GraspSolver()
    rows = []
    print(
        f"{'object':<13} {'faces':>6} {'pieces':>6} {'bodies':>6} {'solid':>6} {'status':>11} {'time [s]':>8} "
        f"{'inside':>6} {'to file [m]':>11}"
    )
    for name, path, scale, mass in objects():
        if args.names and name not in args.names:
            continue
        r = run(solver, name, path, scale, mass)
        rows.append(r)
        print(
            f"{r['name']:<13} {r['faces']:>6} {r['pieces']:>6} {r['bodies']!s:>6} {r['solid']!s:>6} "
            f"{r['status']:>11} {r['time']:>8.2f} {r['inside']:>6} {r['dist']:>11.2e}",
            flush=True,
        )
        if "why" in r:
            print(f"    {r['why']}")
    answers = sum(r["status"] != "exit 2" for r in rows)
    successes = sum(r["status"] == "success" for r in rows)
    inside = sum(r["inside"] for r in rows)
    print(
        f"\nof {len(rows)} objects: {answers} answers (target: 27 of 30), {successes} success; contacts inside "
        f"the solid: {inside} (target 0); total time {sum(r['time'] for r in rows):.1f} s"
    )


if __name__ == "__main__":
    main()
