"""A mesh file as the solid it describes: the outer boundary of the union of its closed pieces.

Meshes as asset libraries ship them are seldom one clean closed surface. A
physics simulator's object is often several closed convex pieces in one file (a
convex decomposition: OBJ groups ``o convex_0`` ...) that overlap or meet face
to face with small gaps; a modelled part may be one connected mesh with
internal faces; a scan may have holes. :func:`build_solid` turns the file's
triangles into the solid a finger can touch:

1. **Pieces**: the file's OBJ groups (``o``/``g``) when each is closed, else the
   connected components of its triangles.
2. **Internal faces**: in a piece that is not closed (an edge in more than two
   faces), a face is internal when both its sides, its centroid
   ``+- 1e-6 L`` along its normal (:data:`SIDE`), have a winding number of at least
   1 (3/4 in floating point), either of the whole piece (two cells sharing a
   wall, each closed) or of the piece without that face and its twins (a single
   partition face, which adds -1/2 and +1/2 to its two sides); internal faces
   are dropped. The test runs per patch of faces joined by ordinary edges (a
   few of its largest faces). Partitions that cross each other leave fractional
   winding numbers and may stay: the piece is then not closed (step 3), and
   contacts are still checked against it.
3. **Holes**: a piece still open exits 2 where its volume is needed, unless
   ``[object] repair = true``: then each boundary loop is closed by a fan of
   triangles about its centroid, and :class:`Solid` says what was filled.
4. **Union**: pieces within :data:`TOUCH_TOL` of each other touch (manifold3d's
   ``min_gap``). Where two touching pieces have faces facing each other (normals
   within 60 degrees of opposed), each such pair of faces gives a **bridge**: the
   convex hull of the parts of both faces within the tolerance of the other
   face (its prism and slab grown by the tolerance), moved half the tolerance
   into their own piece. Between two convex pieces (hull within 1e-4 of the
   volume: a decomposition's) the space within the tolerance of both is convex,
   and one hull of all their pairs' points bridges it. A bridge fills the gap
   between the faces and overlaps both pieces, so the union (manifold3d's
   booleans at a relative precision of 1e-6, which also clears slivers) has no
   surface in the gap: faces pressed against another piece are inside. Bridges
   only fill space within the tolerance of both pieces (a fillet of at most the
   tolerance in the concave corners at a seam's rim). Of the union's shells only
   the outer boundary is kept (cavities and shells inside another dropped).
5. **Bodies**: pieces that touch, directly or through others, are one body.
   Several bodies exit 2 unless ``[object] bodies = "one"`` (grasp them as one
   rigid object).

Mass and centre of mass come from that solid. Contacts are checked against the
file's own geometry (:meth:`Solid.contact_problems`): on the file's faces
(within twice the tolerance: a bridge's faces lie that close) and outside
every closed piece just outside the contact (winding numbers at
``1e-6 L`` and at 1.5 tolerances along its normal, so a contact on a face
pressed against another piece is refused too); the faces whose centroid fails
that test (:attr:`Solid.face_ok`) are neither sampled nor hopped to by stage 1.
The union is costly: it is cached (``graspopt.cache``, kind ``"union"``) by the
pieces' coordinates and the settings.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, TypeVar

import numpy as np
from numpy.typing import NDArray

from .. import cache
from ..errors import ProblemError

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
T = TypeVar("T")

__all__ = [
    "BODIES",
    "SIDE",
    "TOUCH_TOL",
    "Piece",
    "Solid",
    "build_solid",
    "distances",
    "winding_numbers",
]

#: pieces closer than this share of the mesh's size (its bounding box's largest side) touch: 2e-4, i.e. 1.2-2 mm
#: on pybullet's 6-10 unit objects, above the 0.0007-unit gaps their convex decompositions leave
TOUCH_TOL = 2e-4
#: a face's two sides: its centroid +- this share of L along its normal
SIDE = 1e-6
#: faces whose normals are within this angle of opposed face each other (a bridge joins them) [deg]
FACING_DEG = 60.0
#: ``[object] bodies``: "single" (the default: several bodies exit 2) or "one" (several bodies, one rigid object)
BODIES = ("single", "one")
#: bumped when the solid's construction changes (part of the cache key)
SOLID_VERSION = 2
#: the union's relative precision (manifold3d: what counts as coplanar or degenerate, of the pieces' size):
#: coarse enough that no sliver is left for the mesh to drop, 200 times below the touching tolerance
PRECISION = 1e-6
#: points x faces evaluated at once by the winding numbers and closest points
_CHUNK = 400_000


@dataclass(frozen=True)
class Piece:
    """A piece of a mesh file: its name and triangles (object frame, [m]).

    Attributes:
        name: the OBJ group's name, or ``component K``.
        vertices_m: (V, 3) vertices [m].
        faces: (F, 3) vertex indices.
    """

    name: str
    vertices_m: FloatArray
    faces: IntArray


@dataclass
class Solid:
    """The solid a mesh file describes (module docstring), object frame, [m].

    Attributes:
        vertices_m: (V, 3) the outer boundary's vertices [m].
        faces: (F, 3) its triangles, counter-clockwise seen from outside.
        closed: the boundary is closed (its volume known).
        volume_m3: the solid's volume [m^3] (0 when not closed).
        com_m: its centre of mass at uniform density [m] (the vertices' mean when not closed).
        pieces: the closed pieces (internal faces dropped, holes filled when asked).
        file_vertices_m: the file's own vertices [m] (scaled and placed).
        file_faces: the file's own triangles.
        tolerance_m: pieces this close touch [m].
        length_m: the file's L: half its bounding box's largest side [m].
        bodies: groups of piece names that touch (one group: one body).
        internal_faces: faces dropped as internal.
        bridges: bridges that closed gaps between pieces.
        repaired: what ``repair = true`` filled (``holes``, ``faces_added``, ``volume_change``), or None.
        exact: the solid is the file's own surface (one closed piece, nothing dropped, filled or joined).
        face_ok: per face of the boundary, :meth:`graspable` at its centroid (None for an exact solid).
    """

    vertices_m: FloatArray
    faces: IntArray
    closed: bool
    volume_m3: float
    com_m: FloatArray
    pieces: tuple[Piece, ...]
    file_vertices_m: FloatArray
    file_faces: IntArray
    tolerance_m: float
    length_m: float
    bodies: tuple[tuple[str, ...], ...] = ()
    internal_faces: int = 0
    bridges: int = 0
    repaired: dict[str, Any] | None = None
    exact: bool = True
    face_ok: NDArray[np.bool_] | None = None

    @property
    def offsets_m(self) -> tuple[float, float]:
        """How far outside a contact the pieces are tested [m]: a face's side, and 1.5 tolerances."""
        return SIDE * self.length_m, 1.5 * self.tolerance_m

    def outside(
        self, points_m: FloatArray, normals: FloatArray, *, windings: bool = True
    ) -> tuple[FloatArray, NDArray[np.bool_], list[str]]:
        """Per point: its distance to the file's faces, whether it is outside every piece, and the piece it is in.

        Args:
            points_m: (M, 3) points on the solid's boundary [m].
            normals: (M, 3) their outward unit normals.
            windings: test the pieces (False: the distances alone; every point counts as outside).

        Returns:
            ``(distance_m, outside, inside_of)``: the distance to the nearest of the file's triangles [m];
            every point ``p + delta n`` (``delta`` in :attr:`offsets_m`) has a winding number below 1/2
            for every closed piece; the first piece that holds one ("" for none).
        """
        P = np.atleast_2d(np.asarray(points_m, float))
        N = np.atleast_2d(np.asarray(normals, float))
        dist = distances(P, self.file_vertices_m, self.file_faces)
        inside_of = [""] * len(P)
        for delta in self.offsets_m if windings else ():
            Q = P + delta * N
            for piece in self.pieces:
                near = np.all((Q >= piece.vertices_m.min(axis=0)) & (Q <= piece.vertices_m.max(axis=0)), axis=1)
                idx = np.flatnonzero(near)
                w = winding_numbers(Q[idx], piece.vertices_m, piece.faces)
                for i in idx[w >= 0.5]:
                    inside_of[i] = inside_of[i] or piece.name
        return dist, np.array([not s for s in inside_of], bool), inside_of

    def contact_problems(self, points_m: FloatArray, normals: FloatArray) -> list[str]:
        """What the file's own geometry says against contacts: off its faces, or inside the solid.

        A contact must lie on the file's faces (within twice :attr:`tolerance_m`) and just outside it
        every closed piece must have a winding number below 1/2 (:meth:`outside`). Empty when the
        solid is the file's own surface (:attr:`exact`) or every contact passes.
        """
        if self.exact or not len(np.atleast_2d(points_m)):
            return []
        dist, _, inside_of = self.outside(points_m, normals)
        out = []
        for i, (d, piece) in enumerate(zip(dist, inside_of, strict=True)):
            if d > 2.0 * self.tolerance_m:
                out.append(f"contact {i} lies {d:.3g} m from the mesh file's faces (> {2 * self.tolerance_m:.3g} m)")
            elif piece:
                out.append(f"contact {i} lies inside the solid (just outside it is inside piece {piece!r})")
        return out

    def graspable(self, points_m: FloatArray, normals: FloatArray, *, windings: bool = True) -> NDArray[np.bool_]:
        """Per point: :meth:`contact_problems` has nothing against it (for the faces the optimiser may use).

        ``windings=False`` tests the distance to the file's faces alone (a single piece: a point on its
        boundary is outside it).
        """
        P = np.atleast_2d(np.asarray(points_m, float))
        if self.exact:
            return np.ones(len(P), bool)
        dist, outside, _ = self.outside(P, normals, windings=windings)
        return np.asarray(outside & (dist <= 2.0 * self.tolerance_m))


# -- geometry ------------------------------------------------------------------------------------------------
def winding_numbers(points_m: FloatArray, vertices_m: FloatArray, faces: IntArray) -> FloatArray:
    """The generalised winding number of each point w.r.t. a triangle mesh (1 inside a closed outward mesh, 0 out).

    The sum of the triangles' signed solid angles over 4 pi (Van Oosterom and Strackee), chunked.
    """
    P = np.atleast_2d(np.asarray(points_m, float))
    tri = np.asarray(vertices_m, float)[np.asarray(faces, np.int64)]
    out = np.zeros(len(P))
    step = max(1, _CHUNK // max(len(tri), 1))
    for s in range(0, len(P), step):
        out[s : s + step] = _solid_angles(P[s : s + step], tri).sum(axis=1) / (4.0 * math.pi)
    return out


def _solid_angles(P: FloatArray, tri: FloatArray) -> FloatArray:
    """(M, F) each triangle's signed solid angle seen from each point (positive from inside an outward mesh)."""
    a = tri[None, :, 0, :] - P[:, None, :]
    b = tri[None, :, 1, :] - P[:, None, :]
    c = tri[None, :, 2, :] - P[:, None, :]
    la, lb, lc = (np.linalg.norm(x, axis=2) for x in (a, b, c))
    det = np.einsum("mfi,mfi->mf", a, np.cross(b, c))
    ab, ac, bc = (np.einsum("mfi,mfi->mf", x, y) for x, y in ((a, b), (a, c), (b, c)))
    return np.asarray(2.0 * np.arctan2(det, la * lb * lc + ab * lc + ac * lb + bc * la))


def distances(points_m: FloatArray, vertices_m: FloatArray, faces: IntArray) -> FloatArray:
    """Each point's distance to the nearest of a set of triangles [m] (coal's BVH)."""
    import coal

    P = np.atleast_2d(np.asarray(points_m, float))
    bvh = coal.BVHModelOBBRSS()
    bvh.beginModel(len(faces), len(vertices_m))
    bvh.addVertices(np.ascontiguousarray(vertices_m, float))
    bvh.addTriangles(np.ascontiguousarray(faces, np.int32))
    bvh.endModel()
    req, res = coal.DistanceRequest(), coal.DistanceResult()
    probe, origin, at = coal.Sphere(0.0), coal.Transform3s(), coal.Transform3s()
    out = np.empty(len(P))
    for i, p in enumerate(P):
        at.setTranslation(p)
        res.clear()
        out[i] = coal.distance(bvh, origin, probe, at, req, res)
    return np.maximum(out, 0.0)


# -- building ------------------------------------------------------------------------------------------------
def build_solid(
    pieces: Sequence[Piece],
    *,
    source: str,
    need_volume: str,
    repair: bool = False,
    digits: int = 8,
) -> Solid:
    """The solid the file's pieces describe (module docstring).

    Args:
        pieces: the file's pieces (its OBJ groups, or all its triangles as one), object frame [m].
        source: the file, for messages.
        need_volume: what needs the volume, in words ("a mass from density"; "" for nothing: an open
            surface is then kept as it is, unless it has several pieces, whose union needs them closed).
        repair: fill the holes of open pieces (``[object] repair``).
        digits: vertices equal to this many decimals [m] are merged.

    Raises:
        ProblemError: an open surface where the volume is needed (without ``repair``), holes that
            cannot be filled, no volume.
    """
    tm = _trimesh()
    name = source.replace("\\", "/").rsplit("/", 1)[-1] or "the mesh"
    file_V = np.concatenate([p.vertices_m for p in pieces])
    starts = np.cumsum([0] + [len(p.vertices_m) for p in pieces[:-1]])
    file_F = np.concatenate([p.faces + s for p, s in zip(pieces, starts, strict=True)])
    extent = float(np.ptp(file_V, axis=0).max())
    meshes = _pieces(tm, pieces, digits)
    base = {"file_vertices_m": file_V, "file_faces": file_F, "tolerance_m": TOUCH_TOL * extent}
    base["length_m"] = 0.5 * extent
    if len(meshes) == 1 and meshes[0][1].is_watertight:  # the common case, as cheap as before
        mesh = meshes[0][1]
        mesh.fix_normals()
        return _finish(tm, name, [Piece(meshes[0][0], mesh.vertices, mesh.faces)], mesh, base, exact=True)
    key = (SOLID_VERSION, TOUCH_TOL, SIDE, FACING_DEG, bool(repair), bool(need_volume), digits)
    parts = [key, *[x for n, m in meshes for x in (n, np.asarray(m.vertices), np.asarray(m.faces))]]
    return _load_or_build("union", parts, lambda: _build(tm, name, meshes, base, need_volume, repair))


def _pieces(tm: Any, pieces: Sequence[Piece], digits: int) -> list[tuple[str, Any]]:
    """The pieces as merged trimesh meshes: the groups when every one is closed, else the connected components."""
    out = []
    for p in pieces:
        m = tm.Trimesh(p.vertices_m, p.faces, process=False)
        m.merge_vertices(digits_vertex=digits)
        out.append((p.name, m))
    if len(out) > 1 and all(m.is_watertight for _, m in out):
        return out
    whole = tm.Trimesh(np.concatenate([p.vertices_m for p in pieces]), _stacked_faces(pieces), process=False)
    whole.merge_vertices(digits_vertex=digits)
    parts = _components(whole)
    if len(parts) <= 1:
        return [(pieces[0].name if len(pieces) == 1 else "", whole)]
    return [(f"component {k}", m) for k, m in enumerate(parts)]


def _components(mesh: Any) -> list[Any]:
    """The mesh's connected components: faces joined by a shared edge, however many faces it lies in."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    F = np.asarray(mesh.faces, np.int64)
    e = np.sort(np.stack([F, np.roll(F, -1, axis=1)], axis=2).reshape(-1, 2), axis=1)
    key = e[:, 0] * (int(F.max(initial=0)) + 1) + e[:, 1]
    order = np.argsort(key, kind="stable")
    same = key[order][1:] == key[order][:-1]
    a, b = order[:-1][same] // 3, order[1:][same] // 3
    graph = coo_matrix((np.ones(len(a)), (a, b)), shape=(len(F), len(F)))
    n, labels = connected_components(graph, directed=False)
    if n <= 1:
        return [mesh]
    return [mesh.submesh([np.flatnonzero(labels == k)], append=True) for k in range(n)]


def _stacked_faces(pieces: Sequence[Piece]) -> IntArray:
    starts = np.cumsum([0] + [len(p.vertices_m) for p in pieces[:-1]])
    return np.concatenate([p.faces + s for p, s in zip(pieces, starts, strict=True)])


def _build(
    tm: Any, name: str, meshes: list[tuple[str, Any]], base: dict[str, Any], need_volume: str, repair: bool
) -> Solid:
    """The costly part of :func:`build_solid`: internal faces, holes, the union with its bridges."""
    L = base["length_m"]
    closed: list[Piece] = []
    internal, fills = 0, []
    for piece_name, mesh in meshes:
        mesh, dropped, fill = _close(tm, mesh, piece_name or name, L, repair)
        internal += dropped
        if fill is not None:
            fills.append(fill)
        if not mesh.is_watertight:
            if need_volume or len(meshes) > 1:
                raise _open_error(name, piece_name, mesh, need_volume, len(meshes))
            exact = not internal and _edge_counts(mesh).max(initial=0) <= 2  # else: checked against it
            return _finish(tm, name, [Piece(piece_name, mesh.vertices, mesh.faces)], mesh, base, exact=exact)
        closed.append(Piece(piece_name or name, mesh.vertices, mesh.faces))  # unnamed: the file's one piece
    extra: dict[str, Any] = {"internal_faces": internal, "repaired": _repaired(fills)}
    if len(closed) == 1:
        boundary = tm.Trimesh(closed[0].vertices_m, closed[0].faces, process=False)
    else:
        V, F, bridges, bodies = _union(closed, base["tolerance_m"])
        boundary = tm.Trimesh(V, F, process=False)
        extra.update(bridges=bridges, bodies=bodies)
    solid = _finish(tm, name, closed, boundary, {**base, **extra}, exact=False)
    tri = solid.vertices_m[solid.faces]
    solid.face_ok = solid.graspable(tri.mean(axis=1), _unit_normals(tri), windings=len(closed) > 1)
    return solid


def _finish(tm: Any, name: str, pieces: list[Piece], mesh: Any, base: dict[str, Any], *, exact: bool) -> Solid:
    """The :class:`Solid` of a boundary mesh: its volume and centre of mass (refused when zero)."""
    extent = 2.0 * base["length_m"]
    closed = bool(mesh.is_watertight)
    volume = float(mesh.volume) if closed else 0.0
    if closed and volume <= 1e-12 * extent**3:
        raise ProblemError("object.file", f"{name} encloses zero volume", value=name)
    com = np.asarray(mesh.center_mass, float) if closed else np.asarray(mesh.vertices, float).mean(axis=0)
    base = {"bodies": (tuple(p.name for p in pieces),), **base}
    return Solid(
        np.asarray(mesh.vertices, float),
        np.asarray(mesh.faces, np.int64),
        closed,
        volume,
        com,
        tuple(pieces),
        exact=exact,
        **base,
    )


def _load_or_build(kind: str, parts: list[Any], build: Callable[[], T]) -> T:
    """``graspopt.cache.load_or_build`` keyed by ``content_key(*parts)`` (the pieces' arrays and the settings)."""
    return cache.load_or_build(kind, cache.content_key(*parts), build)


def _trimesh() -> Any:
    try:
        import trimesh
    except ImportError as exc:  # pragma: no cover - trimesh is a dependency
        raise ProblemError("object.file", "mesh objects need trimesh: pip install trimesh") from exc
    return trimesh


# -- internal faces and holes ----------------------------------------------------------------------------------
def _close(tm: Any, mesh: Any, name: str, L: float, repair: bool) -> tuple[Any, int, dict[str, Any] | None]:
    """A piece with its internal faces dropped and, when asked, its holes filled (and oriented outward)."""
    dropped = 0
    if _edge_counts(mesh).max(initial=0) > 2:
        internal = internal_faces(mesh, L)
        dropped = int(internal.sum())
        if dropped:
            mesh = tm.Trimesh(mesh.vertices, mesh.faces[~internal], process=False)
            mesh.remove_unreferenced_vertices()
    fill = None
    if not mesh.is_watertight and repair and _edge_counts(mesh).max(initial=0) <= 2:
        mesh, fill = _fill_holes(tm, mesh)
    if mesh.is_watertight:
        mesh.fix_normals()
    return mesh, dropped, fill


def _edge_counts(mesh: Any) -> IntArray:
    """How many faces each of the mesh's distinct edges lies in."""
    e = np.sort(np.asarray(mesh.edges, np.int64), axis=1)
    if not len(e):
        return np.zeros(0, np.int64)
    _, counts = np.unique(e, axis=0, return_counts=True)
    return np.asarray(counts, np.int64)


def internal_faces(mesh: Any, length_m: float) -> NDArray[np.bool_]:
    """Per face: internal (both sides inside the piece; module docstring, step 2).

    Faces joined by edges that lie in exactly two faces form patches; each patch is decided by up to three of
    its largest faces, by majority. A side is inside when the winding number of the whole piece, or of the
    piece without the face and its twins (faces with the same corners), is at least 3/4 there (1 in exact
    arithmetic: 1/2 is what a face on the outside shows from either side).
    """
    tm = _trimesh()
    V, F = np.asarray(mesh.vertices, float), np.asarray(mesh.faces, np.int64)
    labels = tm.graph.connected_component_labels(mesh.face_adjacency, node_count=len(F))
    areas, n, c = mesh.area_faces, mesh.face_normals, mesh.triangles_center
    delta = SIDE * length_m
    samples = []
    for lab in np.unique(labels):
        members = np.flatnonzero(labels == lab)
        samples += [(lab, int(f)) for f in members[np.argsort(-areas[members])][:3]]
    faces = np.array([f for _, f in samples], np.int64)
    P = np.concatenate([c[faces] + delta * n[faces], c[faces] - delta * n[faces]])
    total = winding_numbers(P, V, F)
    key = np.sort(F, axis=1)
    own = np.zeros(len(P))
    for k, f in enumerate(faces):
        twins = np.flatnonzero(np.all(key == key[f], axis=1))
        for side in (k, k + len(faces)):
            own[side] = _solid_angles(P[side : side + 1], V[F[twins]]).sum() / (4.0 * math.pi)
    m = len(faces)
    both = lambda w: (w[:m] >= 0.75) & (w[m:] >= 0.75)  # noqa: E731
    votes = both(total) | both(total - own)
    internal_labels = {
        lab
        for lab in np.unique(labels)
        if 2 * sum(v for (l2, _), v in zip(samples, votes, strict=True) if l2 == lab)
        > sum(1 for l2, _ in samples if l2 == lab)
    }
    return np.isin(labels, list(internal_labels))


def _fill_holes(tm: Any, mesh: Any) -> tuple[Any, dict[str, Any]]:
    """Each boundary loop closed by a fan of triangles about its centroid; what was filled."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    V, F = np.asarray(mesh.vertices, float), np.asarray(mesh.faces, np.int64)
    directed = np.stack([F, np.roll(F, -1, axis=1)], axis=2).reshape(-1, 2)  # edge a -> b of each face
    key = np.sort(directed, axis=1)
    _, inverse, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    boundary = directed[counts[inverse.ravel()] == 1]
    if not len(boundary):
        return mesh, {"holes": 0, "faces_added": 0, "volume_change": 0.0}
    graph = coo_matrix((np.ones(len(boundary)), (boundary[:, 0], boundary[:, 1])), shape=(len(V), len(V)))
    _, loop_of = connected_components(graph, directed=False)
    loops = np.unique(loop_of[boundary[:, 0]])
    centre_index = {int(lp): len(V) + k for k, lp in enumerate(loops)}
    centres = np.array([V[np.unique(boundary[loop_of[boundary[:, 0]] == lp])].mean(axis=0) for lp in loops])
    added = np.array([[b, a, centre_index[int(loop_of[a])]] for a, b in boundary], np.int64)
    V2, F2 = np.concatenate([V, centres]), np.concatenate([F, added])
    before = _signed_volume(V, F, V.mean(axis=0))
    filled = tm.Trimesh(V2, F2, process=False)
    after = _signed_volume(V2, F2, V.mean(axis=0))
    change = (after - before) / after if after != 0.0 else 0.0
    info = {"holes": len(loops), "faces_added": len(added), "volume_change": float(change)}
    return filled, info


def _signed_volume(V: FloatArray, F: IntArray, origin: FloatArray) -> float:
    """The signed volume a triangle surface encloses, seen from ``origin`` (origin-free when it is closed)."""
    t = V[F] - origin
    return float(np.einsum("ij,ij->i", t[:, 0], np.cross(t[:, 1], t[:, 2])).sum() / 6.0)


def _repaired(fills: list[dict[str, Any]]) -> dict[str, Any] | None:
    """The pieces' fills added up (``volume_change``: the largest share of a piece's volume the fill made)."""
    fills = [f for f in fills if f["faces_added"]]
    if not fills:
        return None
    return {
        "holes": sum(f["holes"] for f in fills),
        "faces_added": sum(f["faces_added"] for f in fills),
        "volume_change": max((f["volume_change"] for f in fills), key=abs),
    }


def _open_error(name: str, piece: str, mesh: Any, need_volume: str, n_pieces: int) -> ProblemError:
    counts = _edge_counts(mesh)
    where = f" (piece {piece!r})" if piece and n_pieces > 1 else ""
    what = f"{int(np.sum(counts == 1))} open edges"
    if counts.max(initial=0) > 2:
        what += f", {int(np.sum(counts > 2))} edges in more than two faces"
    need = need_volume or "the union of its pieces"
    hint = " (these cannot be filled)" if counts.max(initial=0) > 2 else ": set [object] repair = true to fill it"
    return ProblemError("object.file", f"{name}{where} is not a closed surface ({what}); {need} needs one{hint}")


# -- the union -----------------------------------------------------------------------------------------------
def _union(pieces: list[Piece], tol: float) -> tuple[FloatArray, IntArray, int, tuple[tuple[str, ...], ...]]:
    """The outer boundary of the pieces' union with bridges across the gaps; the bridges; the bodies."""
    import manifold3d as mf

    solids = [_manifold(mf, p.vertices_m, p.faces, p.name) for p in pieces]
    lo = np.array([p.vertices_m.min(axis=0) for p in pieces])
    hi = np.array([p.vertices_m.max(axis=0) for p in pieces])
    parent = list(range(len(pieces)))

    def root(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    convex = [_is_convex(p) for p in pieces]
    bridges = []
    for i in range(len(pieces)):
        for j in range(i + 1, len(pieces)):
            if np.any(lo[i] > hi[j] + tol) or np.any(lo[j] > hi[i] + tol):
                continue
            if solids[i].min_gap(solids[j], 2.0 * tol) > tol:
                continue
            parent[root(i)] = root(j)
            sets = face_bridges(pieces[i], pieces[j], tol)
            if convex[i] and convex[j] and sets:  # the space within tol of both is convex: one hull bridges it
                sets = [np.concatenate(sets)]
            for pts in sets:
                hull = mf.Manifold.hull_points(pts)
                if not hull.is_empty():
                    bridges.append(hull)
    extent = float(np.ptp(np.concatenate([p.vertices_m for p in pieces]), axis=0).max())
    inputs = [m.with_precision(PRECISION) for m in solids + bridges]
    total = mf.Manifold.batch_boolean(inputs, mf.OpType.Add).remove_degenerates()
    out = total.to_mesh64()
    V, F = np.asarray(out.vert_properties, float)[:, :3], np.asarray(out.tri_verts, np.int64)
    V, F = _outer_shells(V, _flip_slivers(V, F, extent))
    groups: dict[int, list[str]] = {}
    for k, p in enumerate(pieces):
        groups.setdefault(root(k), []).append(p.name)
    return V, F, len(bridges), tuple(tuple(g) for g in groups.values())


def _is_convex(piece: Piece) -> bool:
    """The piece is its convex hull, to 1e-4 of its volume (a decomposition's hulls, written to a few digits)."""
    from scipy.spatial import ConvexHull

    volume = _signed_volume(piece.vertices_m, piece.faces, piece.vertices_m.mean(axis=0))
    try:
        hull = float(ConvexHull(piece.vertices_m).volume)
    except Exception:  # flat or too few points: scipy's Qhull refuses
        return False
    return bool(volume > 0.0 and hull <= (1.0 + 1e-4) * volume)


def _manifold(mf: Any, V: FloatArray, F: IntArray, name: str) -> Any:
    m = mf.Manifold(mf.Mesh64(np.ascontiguousarray(V, float), np.ascontiguousarray(F, np.uint64)))
    if m.status() != mf.Error.NoError:
        raise ProblemError("object.file", f"piece {name!r} is not a closed manifold solid ({m.status().name})")
    return m


def face_bridges(a: Piece, b: Piece, tol: float) -> list[FloatArray]:
    """The point sets whose hulls bridge the gaps between two pieces' facing faces (module docstring, step 4).

    For each face of ``a`` and face of ``b`` within ``tol`` whose normals are within :data:`FACING_DEG` of
    opposed: the part of each face inside the other's region (its prism and slab grown by ``tol``), moved
    ``tol / 2`` into its own piece.
    """
    from scipy.spatial import cKDTree

    ta, tb = a.vertices_m[a.faces], b.vertices_m[b.faces]
    na, nb = _unit_normals(ta), _unit_normals(tb)
    ca, cb = ta.mean(axis=1), tb.mean(axis=1)
    ra = np.linalg.norm(ta - ca[:, None], axis=2).max(axis=1)
    rb = np.linalg.norm(tb - cb[:, None], axis=2).max(axis=1)
    near = cKDTree(ca).sparse_distance_matrix(cKDTree(cb), float(ra.max() + rb.max() + tol), output_type="ndarray")
    fa, fb = near["i"].astype(np.int64), near["j"].astype(np.int64)
    facing = np.einsum("ij,ij->i", na[fa], nb[fb]) <= -math.cos(math.radians(FACING_DEG))
    keep = (near["v"] <= ra[fa] + rb[fb] + tol) & facing
    fa, fb = fa[keep], fb[keep]
    (Pa, qa), (Pb, qb) = _regions(ta, na, tol), _regions(tb, nb, tol)
    # a pair is kept unless one of the regions' planes has all three corners of the other face outside it
    outside_b = np.all(np.einsum("pkd,pvd->pkv", Pb[fb], ta[fa]) > qb[fb][:, :, None], axis=2).any(axis=1)
    outside_a = np.all(np.einsum("pkd,pvd->pkv", Pa[fa], tb[fb]) > qa[fa][:, :, None], axis=2).any(axis=1)
    out = []
    for i, j in zip(fa[~(outside_a | outside_b)], fb[~(outside_a | outside_b)], strict=True):
        pa = _clip(ta[i], Pb[j], qb[j])
        pb = _clip(tb[j], Pa[i], qa[i]) if len(pa) else pa
        if len(pa) and len(pb):
            out.append(np.concatenate([pa - 0.5 * tol * na[i], pb - 0.5 * tol * nb[j]]))
    return out


def _unit_normals(tri: FloatArray) -> FloatArray:
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    return np.asarray(n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300))


def _regions(tri: FloatArray, n: FloatArray, tol: float) -> tuple[FloatArray, FloatArray]:
    """(F, 5, 3) and (F, 5): the half-spaces ``a . x <= b`` of each triangle's slab and prism grown by ``tol``."""
    A = np.empty((len(tri), 5, 3))
    A[:, 0], A[:, 1] = n, -n
    for e in range(3):
        o = np.cross(tri[:, (e + 1) % 3] - tri[:, e], n)
        A[:, 2 + e] = o / np.maximum(np.linalg.norm(o, axis=1, keepdims=True), 1e-300)
    corner = tri[:, [0, 0, 0, 1, 2]]  # a point on each plane
    return A, np.einsum("fkd,fkd->fk", A, corner) + tol


def _clip(poly: FloatArray, A: FloatArray, b: FloatArray) -> FloatArray:
    """A convex polygon (K, 3) clipped by the half-spaces ``A x <= b`` (Sutherland-Hodgman); (0, 3) if none is left."""
    P = np.asarray(poly, float)
    for a, limit in zip(A, b, strict=True):
        if not len(P):
            break
        s = P @ a - limit
        inside = s <= 0.0
        if inside.all():
            continue
        keep: list[FloatArray] = []
        for k in range(len(P)):
            m = (k + 1) % len(P)
            if inside[k]:
                keep.append(P[k])
            if inside[k] != inside[m]:
                keep.append(P[k] + (P[m] - P[k]) * (s[k] / (s[k] - s[m])))
        P = np.asarray(keep).reshape(-1, 3)
    return P


def _flip_slivers(V: FloatArray, F: IntArray, extent: float) -> IntArray:
    """The triangles with the booleans' slivers taken away (a closed mesh stays closed).

    A sliver is a triangle :class:`~graspopt.objects.mesh.MeshShape` would drop as degenerate (twice its area
    at most ``1e-11`` of the extent squared); manifold3d's own clean-up at :data:`PRECISION` leaves few. One
    with an edge shorter than ``1e-6`` of the extent loses that edge (its two ends merged: the surface moves by
    at most that); else its corner ``c`` lies on its longest edge ``ab``: it is removed and the face across
    ``ab`` split at ``c`` (the surface moves by the sliver's height).
    """
    F = np.array(F, np.int64)
    skipped: set[tuple[int, ...]] = set()
    tri = V[F]
    area2 = np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    for _ in range(4 * int(np.sum(area2 <= 1e-11 * extent**2))):
        tri = V[F]
        area2 = np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
        slivers = [k for k in np.flatnonzero(area2 <= 1e-11 * extent**2) if tuple(F[k]) not in skipped]
        if not slivers:
            break
        k = int(slivers[0])
        lengths = np.linalg.norm(tri[k, [1, 2, 0]] - tri[k], axis=1)  # edge e: corner e to e + 1
        if lengths.min() <= 1e-6 * extent:
            e = int(np.argmin(lengths))
            u, v = F[k, e], F[k, (e + 1) % 3]
            F[F == v] = u
            F = F[(F[:, 0] != F[:, 1]) & (F[:, 1] != F[:, 2]) & (F[:, 2] != F[:, 0])]
            continue
        e = int(np.argmax(lengths))
        a, b, c = F[k, e], F[k, (e + 1) % 3], F[k, (e + 2) % 3]
        across = np.flatnonzero(np.any((F == b) & (np.roll(F, -1, axis=1) == a), axis=1))
        if not len(across):
            skipped.add(tuple(F[k]))
            continue
        j = int(across[0])
        x = F[j, (int(np.flatnonzero(F[j] == b)[0]) + 2) % 3]
        F[j] = (b, c, x)
        F = np.concatenate([np.delete(F, k, axis=0), [[c, a, x]]])
    return F


def _outer_shells(V: FloatArray, F: IntArray) -> tuple[FloatArray, IntArray]:
    """The union's outer boundary: its shells of positive volume that lie inside no other such shell."""
    tm = _trimesh()
    mesh = tm.Trimesh(V, F, process=False)
    shells = mesh.split(only_watertight=False) if len(F) else []
    if len(shells) <= 1:
        return V, F
    keep = [s for s in shells if _signed_volume(s.vertices, s.faces, s.vertices.mean(axis=0)) > 0.0]
    outer = []
    for k, s in enumerate(keep):
        probe = s.vertices[:1]
        inside = any(winding_numbers(probe, o.vertices, o.faces)[0] >= 0.5 for m, o in enumerate(keep) if m != k)
        if not inside:
            outer.append(s)
    if not outer:
        return V, F
    joined = tm.util.concatenate(outer)
    return np.asarray(joined.vertices, float), np.asarray(joined.faces, np.int64)
