"""Meshes as they ship (issue 20): a mesh is the solid it describes, and no contact lies inside it.

The files are written here: three boxes as OBJ pieces (two overlapping, one pressed on another with a
0.0005-unit gap), a box split in two by an inner quad (one connected mesh), two boxes apart, and an open
box. The references are the boxes themselves: volumes and centres of mass by hand, whether a point lies
inside a box by its coordinates (never graspopt's own geometry).
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
import trimesh

from graspopt import GraspResult, GraspSolver, Problem
from graspopt.cli import main
from graspopt.results.verify import ResultRefused

SOFT = {"model": "soft", "mu": 0.9, "torsion": 0.005}
#: the three boxes' file (units: cm): a and b overlap, c sits on b's top face across a gap
SCALE, GAP = 0.01, 0.0005
BOXES = {
    "a": ((0.0, 0.0, 0.0), (4.0, 2.0, 2.0)),
    "b": ((3.0, 0.5, -1.0), (5.0, 1.5, 3.0)),
    "c": ((3.2, 0.6, 3.0 + GAP), (4.8, 1.4, 4.0)),
}
#: the partitioned box (units: 2 cm): split at x = 0 by a quad facing +x
HALF = np.array([1.0, 1.5, 2.0])


def _obj(pieces: dict[str, tuple[np.ndarray, np.ndarray]]) -> str:
    """An OBJ file: one ``o`` group per piece (no group line for a single unnamed piece)."""
    lines, base = [], 1
    for name, (V, F) in pieces.items():
        lines += [f"o {name}"] if name else []
        lines += ["v " + " ".join(repr(float(x)) for x in v) for v in np.asarray(V, float)]
        lines += [f"f {a + base} {b + base} {c + base}" for a, b, c in np.asarray(F, int)]
        base += len(V)
    return "\n".join(lines) + "\n"


def _box(lo, hi) -> tuple[np.ndarray, np.ndarray]:
    b = trimesh.creation.box(bounds=[lo, hi])
    return np.asarray(b.vertices), np.asarray(b.faces)


def _depth(P: np.ndarray, lo, hi) -> np.ndarray:
    """How deep each point lies inside the axis-aligned box (negative outside) [its units]."""
    return np.minimum(P - np.asarray(lo), np.asarray(hi) - P).min(axis=1)


def _solve(tmp_path, name: str, text: str, obj: dict, task: dict | None = None) -> tuple[Problem, object]:
    path = tmp_path / name
    path.write_text(text)
    problem = Problem.from_dict(
        {
            "object": {"shape": "mesh", "file": str(path), **obj},
            "task": task or {},
            "contact": SOFT,
            "solve": {"posture": False},
        }
    )
    return problem, SOLVER.solve(problem)


SOLVER = GraspSolver()


# -- 1. three boxes: the union of the pieces -------------------------------------------------------------------
@pytest.fixture(scope="module")
def three_boxes(tmp_path_factory):
    text = _obj({name: _box(lo, hi) for name, (lo, hi) in BOXES.items()})
    return _solve(tmp_path_factory.mktemp("boxes"), "boxes.obj", text, {"scale": SCALE, "density": 500.0})


def _union_by_hand() -> tuple[float, np.ndarray]:
    """The three boxes' union, the gap under c filled (c reaches down to b's top): volume, centre [units]."""
    parts = [(BOXES["a"], 1), (BOXES["b"], 1), (((3.0, 0.5, 0.0), (4.0, 1.5, 2.0)), -1)]  # a + b - (a and b)
    parts.append((((3.2, 0.6, 3.0), (4.8, 1.4, 4.0)), 1))
    vol = sum(s * np.prod(np.subtract(hi, lo)) for (lo, hi), s in parts)
    moment = sum(s * np.prod(np.subtract(hi, lo)) * (np.add(lo, hi) / 2) for (lo, hi), s in parts)
    return float(vol), moment / vol


def test_the_pieces_are_one_solid_with_the_union_s_volume_and_centre(three_boxes):
    """The solid's volume, mass (density) and centre of mass are the union's, computed by hand from the boxes."""
    problem, _ = three_boxes
    shape = problem.object
    vol, centre = _union_by_hand()
    assert len(shape.solid.pieces) == 3 and len(shape.solid.bodies) == 1
    assert shape.solid.volume_m3 == pytest.approx(vol * SCALE**3, rel=1e-5)
    assert shape.mass_kg == pytest.approx(500.0 * vol * SCALE**3, rel=1e-5)
    np.testing.assert_allclose(shape.com_m, centre * SCALE, atol=1e-5 * 2.5 * SCALE)


def test_no_face_of_the_solid_lies_inside_a_box_or_in_the_gap(three_boxes):
    """Every face of the solid is on or outside every box; none faces a box across the gap (pressed faces
    are inside the solid): 2 gaps out along its normal is outside every box."""
    shape = three_boxes[0].object
    centres = shape.vertices_m[shape.faces].mean(axis=1) / SCALE
    out = centres + 2 * GAP * shape.face_normals
    for lo, hi in BOXES.values():
        assert _depth(centres, lo, hi).max() <= 1e-7, "a face of the solid inside a box"
        assert _depth(out, lo, hi).max() <= 0.0, "a face of the solid pressed against a box"


def test_a_stage1_grasp_on_the_boxes_touches_their_outer_boundary(three_boxes):
    """Every contact lies on a box's face, inside none, and just outside it (2 gaps) outside every box; the
    result file's ``outer_boundary`` claim holds when read back."""
    _, res = three_boxes
    assert res.status == "success", res.message
    P, N = res.contacts.points_m / SCALE, res.contacts.normals
    depths = np.array([_depth(P, lo, hi) for lo, hi in BOXES.values()])
    assert depths.max() <= 1e-7  # inside no box
    assert np.abs(depths).min(axis=0).max() <= 2e-3  # on a box's face (a seam's fillet: within 2 tolerances)
    for lo, hi in BOXES.values():
        assert _depth(P + 2 * GAP * N, lo, hi).max() <= 0.0
    back = GraspResult.from_json(json.loads(res.to_json()))
    claim = next(c for c in back.verification.claims if c.name == "stage1.outer_boundary")
    assert claim.holds is True


# -- 2. a box split by an inner quad -----------------------------------------------------------------------------
def _partitioned_box() -> str:
    """One connected mesh: a box with its sides split at x = 0 and the quad x = 0 inside (facing +x)."""
    hx, hy, hz = HALF
    V = [(x, y, z) for x in (-hx, 0.0, hx) for y in (-hy, hy) for z in (-hz, hz)]
    at = {v: k for k, v in enumerate(V)}

    def quad(a, b, c, d):  # counter-clockwise seen from the side it faces
        i = [at[v] for v in (a, b, c, d)]
        return [(i[0], i[1], i[2]), (i[0], i[2], i[3])]

    F = quad((hx, -hy, -hz), (hx, hy, -hz), (hx, hy, hz), (hx, -hy, hz))  # +x end
    F += quad((-hx, -hy, -hz), (-hx, -hy, hz), (-hx, hy, hz), (-hx, hy, -hz))  # -x end
    for x0, x1 in ((-hx, 0.0), (0.0, hx)):
        F += quad((x0, -hy, -hz), (x1, -hy, -hz), (x1, -hy, hz), (x0, -hy, hz))  # -y
        F += quad((x0, hy, -hz), (x0, hy, hz), (x1, hy, hz), (x1, hy, -hz))  # +y
        F += quad((x0, -hy, -hz), (x0, hy, -hz), (x1, hy, -hz), (x1, -hy, -hz))  # -z
        F += quad((x0, -hy, hz), (x1, -hy, hz), (x1, hy, hz), (x0, hy, hz))  # +z
    F += quad((0.0, -hy, -hz), (0.0, hy, -hz), (0.0, hy, hz), (0.0, -hy, hz))  # the partition, facing +x
    return _obj({"": (np.array(V), np.array(F))})


@pytest.fixture(scope="module")
def partitioned(tmp_path_factory):
    """Solved with mass and centre of mass given (so a mesh with the quad left in would load too), pushed
    along -x so that the contacts take the two x ends."""
    obj = {"scale": 0.02, "mass": 0.1, "com": [0.0, 0.0, 0.0]}
    return _solve(tmp_path_factory.mktemp("split"), "split.obj", _partitioned_box(), obj, {"force": [-2.0, 0, 0]})


def test_the_inner_quad_is_dropped_and_no_contact_lands_on_it(partitioned):
    """The quad's two faces are internal (both sides inside): the solid is the outer box (20 faces, its volume);
    the grasp's contacts lie on the outer box."""
    problem, res = partitioned
    shape = problem.object
    assert shape.solid.internal_faces == 2 and shape.n_faces == 20
    centres = shape.vertices_m[shape.faces].mean(axis=1) / 0.02
    assert not np.any((np.abs(centres[:, 0]) < 1e-9) & (np.abs(shape.face_normals[:, 0]) > 0.99))
    assert shape.solid.volume_m3 == pytest.approx(np.prod(2 * HALF) * 0.02**3, rel=1e-9)
    assert res.status == "success", res.message
    P = res.contacts.points_m / 0.02
    np.testing.assert_allclose(np.max(np.abs(P) / HALF, axis=1), 1.0, atol=1e-9)  # on the outer box


def test_a_contact_moved_onto_the_inner_quad_is_refused(partitioned):
    """The +x contact moved along its own force line onto the quad (equilibrium, cones and normal as they
    were): the file read back is refused, the contact is not on the solid."""
    problem, res = partitioned
    cs = res.contacts
    k = int(np.argmax(cs.normals[:, 0]))  # the contact on the +x end
    f = cs.forces_N[k] / np.linalg.norm(cs.forces_N[k])
    moved = cs.points_m[k] - cs.points_m[k][0] / f[0] * f  # where its force line meets x = 0
    assert np.all(np.abs(moved / 0.02)[1:] < HALF[1:])  # on the quad
    points = cs.points_m.copy()
    points[k] = moved
    patches = cs.patches.copy()
    patches[k] = int(problem.object.patch_of(moved[None])[0])
    tampered = dataclasses.replace(res, contacts=dataclasses.replace(cs, points_m=points, patches=patches))
    with pytest.raises(ResultRefused, match=r"surface|outer_boundary"):
        GraspResult.from_json(json.loads(tampered.to_json()))


# -- 3. bodies that do not touch ----------------------------------------------------------------------------------
def _problem_file(tmp_path, mesh_name: str, text: str, extra: str = "") -> tuple:
    (tmp_path / mesh_name).write_text(text)
    problem = tmp_path / "problem.toml"
    problem.write_text(
        f'[object]\nshape = "mesh"\nfile = "{mesh_name}"\nmass = 0.1\n{extra}\n'
        '[contact]\nmodel = "soft"\nmu = 0.9\ntorsion = 0.005\n[solve]\nposture = false\n'
    )
    return problem, tmp_path / "r.json"


def test_two_bodies_apart_exit_2_naming_the_key_and_with_it_give_an_answer(tmp_path, capsys):
    """Two boxes 1 cm apart: one line naming both bodies and ``bodies = "one"``; with the key, an answer."""
    text = _obj({"left": _box((0, 0, 0), (2, 2, 2)), "right": _box((3, 0, 0), (5, 2, 2))})
    problem, out = _problem_file(tmp_path, "apart.obj", text, "scale = 0.01")
    assert main(["solve", str(problem), "--json", str(out), "-q"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "2 bodies" in err[0] and 'bodies = "one"' in err[0], err
    assert "left" in err[0] and "right" in err[0] and not out.exists()
    problem.write_text(problem.read_text().replace("scale = 0.01", 'scale = 0.01\nbodies = "one"'))
    assert main(["solve", str(problem), "--json", str(out), "-q"]) == 0
    data = json.loads(out.read_text())
    assert data["status"] in ("success", "infeasible", "unreachable", "failed")
    assert data["problem"]["object"]["bodies"] == "one"


# -- 4. an open box: repaired only when asked ---------------------------------------------------------------------
def _open_box() -> str:
    """A box 5 cm across with its top face (a 4 x 4 grid of squares) taken away."""
    b = trimesh.creation.box(extents=[0.05, 0.05, 0.05]).subdivide().subdivide()
    return _obj({"": (b.vertices, b.faces[b.triangles_center[:, 2] < 0.0249])})


def test_an_open_box_exits_2_unless_repair_is_asked_then_says_what_was_filled(tmp_path, capsys):
    """Density needs the volume: exit 2 naming ``repair = true``; with it, an answer whose ``problem.object``
    says what was filled (one hole, 16 faces) and reads back; no contact on the filled top."""
    problem, out = _problem_file(tmp_path, "open.obj", _open_box(), "")
    problem.write_text(problem.read_text().replace("mass = 0.1", "density = 500.0"))
    assert main(["solve", str(problem), "--json", str(out), "-q"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not a closed surface" in err[0] and "repair = true" in err[0], err
    problem.write_text(problem.read_text().replace("density = 500.0", "density = 500.0\nrepair = true"))
    assert main(["solve", str(problem), "--json", str(out), "-q"]) == 0
    data = json.loads(out.read_text())
    assert data["status"] == "success", data["message"]
    repaired = data["problem"]["object"]["repaired"]
    assert repaired["holes"] == 1 and repaired["faces_added"] == 16 and 0.0 < repaired["volume_change"] < 1.0
    assert data["problem"]["object"]["mass"] == pytest.approx(500.0 * 0.05**3, rel=1e-9)
    back = GraspResult.from_json(data)
    assert back.to_dict()["problem"]["object"]["repaired"] == repaired
    assert max(c["point"][2] for c in data["contacts"]) < 0.025 - 1e-6  # none on the filled top
