"""Write the example meshes: a bottle, a mug, a torus and a spray can, as binary STL in millimetres.

Every mesh is built here from its dimensions (nothing is downloaded), is a closed,
watertight, outward-oriented triangle mesh, and has its origin at the bottom centre
of the object, on its axis, with z up; the torus has its origin at its centre. The
mug's handle and the spray can's valve and nozzle are joined to the body by boolean
unions, which need ``manifold3d`` (a tool for this script, not a dependency of
graspopt: ``pip install manifold3d``).

Run ``python examples/meshes/make_meshes.py``: it writes the files next to itself
and prints a line per file. The output is the same, byte for byte, on every run.
``dense_mug`` gives a finely subdivided mug for benchmarks (read from the written
``mug.stl``, so it needs no boolean engine); it is not written to disk.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path

import numpy as np
import trimesh
from numpy.typing import NDArray

HERE = Path(__file__).parent
SEGMENTS = 80  # around the axis of every revolved part
MAX_STEP_MM = 8.0  # longest straight step of a profile, for well-shaped triangles

Profile = NDArray[np.float64]  # (n, 2) points (radius, z) [mm], from the axis back to the axis


def _line(start: tuple[float, float], stop: tuple[float, float], max_step: float = MAX_STEP_MM) -> Profile:
    """Sample a straight profile segment.

    Args:
        start: First point (radius, z) [mm].
        stop: Last point (radius, z) [mm].
        max_step: Longest step between samples [mm].

    Returns:
        The points from ``start`` to ``stop``, both included.
    """
    a, b = np.asarray(start, dtype=float), np.asarray(stop, dtype=float)
    n = max(1, int(np.ceil(np.linalg.norm(b - a) / max_step)))
    return a + np.linspace(0.0, 1.0, n + 1)[:, None] * (b - a)


def _arc(centre: tuple[float, float], radius: float, start_deg: float, stop_deg: float, n: int = 6) -> Profile:
    """Sample a circular arc of a profile (a fillet, a rim or a bead).

    Args:
        centre: Centre of the arc (radius, z) [mm].
        radius: Radius of the arc [mm].
        start_deg: Angle of the first point from the +radius direction [deg].
        stop_deg: Angle of the last point [deg].
        n: Number of steps.

    Returns:
        The ``n + 1`` points of the arc, both ends included.
    """
    t = np.radians(np.linspace(start_deg, stop_deg, n + 1))
    return np.column_stack((centre[0] + radius * np.cos(t), centre[1] + radius * np.sin(t)))


def _chain(*pieces: Profile) -> Profile:
    """Join profile pieces, dropping the point each piece shares with the previous one.

    Args:
        *pieces: Consecutive pieces, each starting where the previous one ends.

    Returns:
        The joined (n, 2) profile.
    """
    out = [pieces[0]]
    for piece in pieces[1:]:
        if not np.allclose(piece[0], out[-1][-1]):
            raise ValueError(f"profile pieces do not meet: {out[-1][-1]} then {piece[0]}")
        out.append(piece[1:])
    return np.vstack(out)


def _revolve(profile: Profile, segments: int = SEGMENTS) -> trimesh.Trimesh:
    """Revolve a closed profile about the z axis into a solid.

    Args:
        profile: Points (radius, z) [mm] from the axis back to the axis, counter-clockwise
            in the (radius, z) plane, so that the normals point outwards.
        segments: Number of segments around the axis.

    Returns:
        The watertight solid of revolution.
    """
    if not (np.isclose(profile[0, 0], 0.0) and np.isclose(profile[-1, 0], 0.0)):
        raise ValueError("a closed profile starts and ends on the axis")
    return trimesh.creation.revolve(profile, sections=segments)


def _union(parts: list[trimesh.Trimesh]) -> trimesh.Trimesh:
    """Join solids with manifold3d.

    Args:
        parts: Watertight solids that overlap.

    Returns:
        Their union as one watertight solid.
    """
    return trimesh.boolean.union(parts, engine="manifold")


def _tube(path: NDArray[np.float64], radius: float, binormal: NDArray[np.float64], sides: int = 24) -> trimesh.Trimesh:
    """Sweep a circle along a plane curve, with flat end caps.

    Args:
        path: (n, 3) points of the centre line [mm], in a plane.
        radius: Tube radius [mm].
        binormal: Unit normal of the curve's plane.
        sides: Number of sides around the tube.

    Returns:
        The closed tube.
    """
    tangent = np.gradient(path, axis=0)
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    normal = np.cross(binormal, tangent)
    phi = np.linspace(0.0, 2.0 * np.pi, sides, endpoint=False)
    ring = np.cos(phi)[None, :, None] * normal[:, None, :] + np.sin(phi)[None, :, None] * binormal
    rings = (path[:, None, :] + radius * ring).reshape(-1, 3)
    # vertex (i, j) is side j of ring i; each quad between rings i and i + 1 gives two triangles
    i, j = np.meshgrid(np.arange(len(path) - 1), np.arange(sides), indexing="ij")
    a = (i * sides + j).ravel()
    b = (i * sides + (j + 1) % sides).ravel()
    side = np.vstack((np.column_stack((a, b, a + sides)), np.column_stack((b, b + sides, a + sides))))
    # each end cap is a fan around the end point of the centre line
    k = np.arange(sides)
    start, end = len(rings), len(rings) + 1
    last = (len(path) - 1) * sides
    caps = np.vstack(
        (
            np.column_stack((np.full(sides, start), (k + 1) % sides, k)),
            np.column_stack((np.full(sides, end), last + k, last + (k + 1) % sides)),
        )
    )
    vertices = np.vstack((rings, path[0], path[-1]))
    return trimesh.Trimesh(vertices=vertices, faces=np.vstack((side, caps)))


def bottle() -> trimesh.Trimesh:
    """A 200 mm bottle: a body of radius 35 mm, a smooth shoulder, a neck of radius 13 mm and a cap.

    Returns:
        The bottle [mm], origin at the bottom centre.
    """
    t = np.linspace(0.0, 1.0, 17)
    shoulder = np.column_stack((13.0 + 11.0 * (1.0 + np.cos(np.pi * t)), 135.0 + 37.0 * t))
    profile = _chain(
        _line((0.0, 0.0), (31.0, 0.0)),
        _arc((31.0, 4.0), 4.0, -90.0, 0.0),
        _line((35.0, 4.0), (35.0, 135.0)),
        shoulder,
        _line((13.0, 172.0), (13.0, 181.0)),
        _line((13.0, 181.0), (15.0, 181.0)),
        _line((15.0, 181.0), (15.0, 198.5)),
        _arc((13.5, 198.5), 1.5, 0.0, 90.0, n=4),
        _line((13.5, 200.0), (0.0, 200.0)),
    )
    return _revolve(profile)


def _mug_body() -> trimesh.Trimesh:
    """The mug without its handle: radius 40 mm, height 95 mm, wall 4 mm, bottom 6 mm, open top.

    Returns:
        The body [mm]; the cavity is part of its surface.
    """
    profile = _chain(
        _line((0.0, 0.0), (37.0, 0.0)),
        _arc((37.0, 3.0), 3.0, -90.0, 0.0),
        _line((40.0, 3.0), (40.0, 93.0)),
        _arc((38.0, 93.0), 2.0, 0.0, 180.0, n=8),  # the rounded rim
        _line((36.0, 93.0), (36.0, 8.0)),
        _arc((34.0, 8.0), 2.0, 0.0, -90.0, n=4),
        _line((34.0, 6.0), (0.0, 6.0)),
    )
    return _revolve(profile)


def _mug_handle() -> trimesh.Trimesh:
    """The mug's handle: a half ellipse swept by a 6 mm circle, in the xz plane on the +x side.

    The ends are vertical disks at x = 38 mm, inside the 36-40 mm wall, so the union
    closes the joint without reaching into the cavity.

    Returns:
        The handle [mm].
    """
    theta = np.linspace(-np.pi / 2.0, np.pi / 2.0, 41)
    path = np.column_stack((38.0 + 30.0 * np.cos(theta), np.zeros_like(theta), 50.0 + 27.0 * np.sin(theta)))
    return _tube(path, radius=6.0, binormal=np.array([0.0, -1.0, 0.0]))


def mug() -> trimesh.Trimesh:
    """A mug with a handle, open at the top.

    Returns:
        The mug [mm], origin at the bottom centre on the axis of the body.
    """
    return _union([_mug_body(), _mug_handle()])


def dense_mug(target_faces: int = 100_000) -> trimesh.Trimesh:
    """The mug, subdivided until it has at least ``target_faces`` faces (for benchmarks).

    Every subdivision splits each triangle into four; the shape does not change.

    Args:
        target_faces: Least number of faces.

    Returns:
        The subdivided mug [mm].
    """
    base = trimesh.load(Path(__file__).resolve().parent / "mug.stl", force="mesh")  # the written mug: no boolean
    vertices, faces = base.vertices, base.faces
    while len(faces) < target_faces:
        vertices, faces = trimesh.remesh.subdivide(vertices, faces)
    return trimesh.Trimesh(vertices=vertices, faces=faces)


def torus() -> trimesh.Trimesh:
    """A torus of major radius 40 mm and tube radius 12 mm, in the xy plane.

    Returns:
        The torus [mm], origin at its centre.
    """
    return trimesh.creation.torus(major_radius=40.0, minor_radius=12.0, major_sections=64, minor_sections=32)


def spray_can() -> trimesh.Trimesh:
    """A spray can: a 160 mm can of radius 33 mm with a rounded shoulder, a valve cup and a nozzle block.

    Returns:
        The can [mm], 180 mm high, origin at the bottom centre; the nozzle points along +x.
    """
    t = np.linspace(0.0, np.pi / 2.0, 13)
    shoulder = np.column_stack((15.0 + 18.0 * np.cos(t), 135.0 + 25.0 * np.sin(t)))  # a quarter ellipse
    can = _chain(
        _line((0.0, 0.0), (30.0, 0.0)),
        _arc((30.0, 3.0), 3.0, -90.0, 0.0),
        _line((33.0, 3.0), (33.0, 135.0)),
        shoulder,
        _line((15.0, 160.0), (0.0, 160.0)),
    )
    valve_cup = _chain(
        _line((0.0, 157.0), (13.0, 157.0)),
        _line((13.0, 157.0), (13.0, 164.5)),
        _arc((11.5, 164.5), 1.5, 0.0, 90.0, n=4),  # the rolled rim
        _line((11.5, 166.0), (0.0, 166.0)),
    )
    actuator = _chain(
        _line((0.0, 165.0), (9.0, 165.0)),
        _line((9.0, 165.0), (9.0, 178.0)),
        _arc((7.0, 178.0), 2.0, 0.0, 90.0, n=4),
        _line((7.0, 180.0), (0.0, 180.0)),
    )
    at_nozzle = trimesh.transformations.translation_matrix((9.0, 0.0, 173.5))
    nozzle = trimesh.creation.box(extents=(8.0, 6.0, 5.0), transform=at_nozzle)  # sticks out 4 mm along +x
    return _union([_revolve(can), _revolve(valve_cup, 64), _revolve(actuator, 48), nozzle])


MESHES: dict[str, Callable[[], trimesh.Trimesh]] = {
    "bottle.stl": bottle,
    "mug.stl": mug,
    "torus.stl": torus,
    "spray_can.stl": spray_can,
}


def check(mesh: trimesh.Trimesh, name: str) -> None:
    """Raise if a mesh is not a closed, consistently outward-oriented solid of 2,000-12,000 faces.

    Args:
        mesh: The mesh to check.
        name: Its name, for the message.

    Raises:
        ValueError: If a check fails.
    """
    failed = [
        label
        for label, ok in (
            ("watertight", mesh.is_watertight),
            ("consistent winding", mesh.is_winding_consistent),
            ("positive volume", mesh.volume > 0.0),
            ("one body", mesh.body_count == 1),
            ("2,000-12,000 faces", 2_000 <= len(mesh.faces) <= 12_000),
        )
        if not ok
    ]
    if failed:
        raise ValueError(f"{name}: not {', '.join(failed)}")


def main() -> None:
    """Build, check and write every mesh, and print a line for each."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=HERE, help="folder for the STL files")
    out: Path = parser.parse_args().out
    out.mkdir(parents=True, exist_ok=True)
    for name, build in MESHES.items():
        mesh = build()
        check(mesh, name)
        mesh.export(out / name, file_type="stl")
        lo, hi = np.round(mesh.bounds, 1)
        print(
            f"{name:14s} faces={len(mesh.faces):6d} watertight={mesh.is_watertight} "
            f"volume={mesh.volume / 1000.0:7.1f} cm^3 bounds=[{lo.tolist()}, {hi.tolist()}] mm"
        )


if __name__ == "__main__":
    main()
