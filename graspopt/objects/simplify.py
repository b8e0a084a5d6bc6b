"""Big meshes: lean loading, exact queries without a full BVH, stage 1 on a simplified surface.

A mesh of more than :data:`SIMPLIFY_ABOVE_FACES` faces (a scan, a finely
subdivided CAD export) is handled so that its size costs little:

- **Loading.** A binary STL is read straight into arrays (:func:`read_large_stl`);
  a mesh that is one closed, consistently oriented surface is checked, merged,
  oriented outward and integrated (volume, centre of mass) in vectorised numpy
  (:func:`closed_surface`), where trimesh's processing and copies took most of the
  time and memory. Any other mesh takes the ordinary path.
- **Queries on the original.** :class:`SurfaceIndex` answers what the checks ask
  of the original mesh, exactly, from the faces about each vertex (a sorted
  corner table, no per-face Python objects) and a k-d tree of the vertices: the
  nearest point (among the faces incident to the vertices within the nearest
  vertex's distance plus the longest edge, and the few longest faces always),
  the pseudo-normal of the feature it lies on (the sign of the distance) and the
  smoothed corner normals, for the faces asked about only. Coal's BVH is built
  only when something needs it (stage 2's clearance).
- **The optimiser's surface.** Stage 1 searches on a simplified surface of about
  :data:`SEARCH_FACES` faces (:func:`simplified_surface`: vertex clustering on a
  grid, the two sides of a thin wall kept apart, cached by content); every contact
  it returns is then projected onto the original mesh, its normal taken from the
  original's smoothed normal there, its forces solved again at those contacts and
  checked on the original (:mod:`graspopt.stage1.synthesizer`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..cache import content_key, load_or_build
from .solid import TOUCH_TOL, Piece, Solid

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

__all__ = [
    "SEARCH_FACES",
    "SIMPLIFY_ABOVE_FACES",
    "ClosedSurface",
    "SurfaceIndex",
    "closed_surface",
    "large_solid",
    "merge_rows",
    "read_large_stl",
    "simplified_surface",
    "span",
]

#: meshes with more faces load lean and solve stage 1 on a simplified surface (below: exactly as before)
SIMPLIFY_ABOVE_FACES = 200_000
#: about this many faces on the simplified surface stage 1 searches on
SEARCH_FACES = 30_000
#: faces whose longest edge is above this quantile are tried for every nearest-point query
_LONG_QUANTILE = 0.999
#: faces tried at once in a nearest-point query (bounds the temporaries)
_CHUNK = 200_000
#: the version of the simplification, in its cache key
_SIMPLIFY_VERSION = 1
_MIX = (np.uint64(0xBF58476D1CE4E5B9),)  # SplitMix64's multiplier


# -- reading and the closed surface -------------------------------------------------------------------------
def span(points: FloatArray) -> float:
    """The largest side of the points' bounding box (column by column: ``np.ptp(axis=0)`` is slow on (N, 3))."""
    P = np.asarray(points)
    return max((float(P[:, k].max() - P[:, k].min()) for k in range(P.shape[1])), default=0.0) if len(P) else 0.0


def read_large_stl(path: str | Path) -> Any | None:
    """A binary STL of more than :data:`SIMPLIFY_ABOVE_FACES` triangles as a ``trimesh.Trimesh`` (unprocessed).

    Reads the file's arrays directly (trimesh's STL parser, without its scene and copies) and joins the
    bit-identical copies of each corner (the geometry unchanged); None for any other file, which then loads as
    usual.
    """
    p = Path(path)
    if p.suffix.lower() != ".stl":
        return None
    try:
        with p.open("rb") as f:
            head = f.read(84)
            size = p.stat().st_size
            if len(head) < 84:
                return None
            count = int(np.frombuffer(head[80:84], "<u4")[0])
            if count <= SIMPLIFY_ABOVE_FACES or size != 84 + 50 * count:  # small, or an ASCII STL
                return None
            import trimesh
            from trimesh.exchange.stl import load_stl_binary

            f.seek(0)
            arrays = load_stl_binary(f)
    except (OSError, ValueError, IndexError):
        return None  # the usual path reports what is wrong with the file
    V, F = np.asarray(arrays["vertices"]), np.asarray(arrays["faces"], np.int64)
    first, inverse = merge_rows(V)  # an STL repeats each corner: bit-identical copies are one vertex
    return trimesh.Trimesh(vertices=np.asarray(V[first], float), faces=inverse[F], process=False, validate=False)


def merge_rows(keys: NDArray[Any]) -> tuple[IntArray, IntArray]:
    """Equal rows of ``keys`` (M, 3) grouped: ``(first, inverse)``, ``keys[first][inverse] == keys``.

    ``first`` holds the index of each group's first row (the coordinates trimesh keeps too). Each row is
    hashed, the hash's high bits packed with the row's index into one integer and sorted (a plain sort, several
    times faster than an argsort); rows sharing high hash bits but not their values are put in order by a
    lexicographic sort of those few, so the grouping is exact.

    Args:
        keys: (M, C) rows of 4- or 8-byte numbers (float32 vertices, int64 rounded coordinates).

    Returns:
        ``first`` (G,), the first row of each group, and ``inverse`` (M,), each row's group.
    """
    k = np.ascontiguousarray(keys)
    n = len(k)
    if n == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    bits = max(1, (n - 1).bit_length())
    u = k.view(np.uint32 if k.dtype.itemsize == 4 else np.uint64)
    h = np.zeros(n, np.uint64)
    for c in range(u.shape[1]):
        x = np.ascontiguousarray(u[:, c]).astype(np.uint64, copy=False)
        h ^= x ^ (x >> np.uint64(31))  # floats end in zero bits: fold the high ones down
        h *= _MIX[0]
    h ^= h >> np.uint64(29)
    h = (h >> np.uint64(bits) << np.uint64(bits)) | np.arange(n, dtype=np.uint64)
    h.sort()
    idx = (h & np.uint64((1 << bits) - 1)).astype(np.int64)
    h >>= np.uint64(bits)
    new_hash = np.r_[True, h[1:] != h[:-1]]
    del h
    ks = k[idx]
    same = _same_as_previous(ks)
    clash = ~new_hash & ~same
    if clash.any():  # different rows with the same high hash bits: sort those groups by value
        group = _running_count(new_hash) - 1
        pos = np.flatnonzero(np.isin(group, group[clash]))
        order = np.lexsort((idx[pos], *(ks[pos, c] for c in reversed(range(k.shape[1])))))
        idx[pos], ks[pos] = idx[pos[order]], ks[pos[order]]
        same = _same_as_previous(ks)
    start = ~same  # a new group: a new hash or a new value
    inverse = np.empty(n, np.int64)
    inverse[idx] = _running_count(start) - 1
    return idx[start], inverse


def _same_as_previous(rows: NDArray[Any]) -> NDArray[np.bool_]:
    """Per row: equal to the row before it (column by column: ``all(axis=1)`` is slow on (N, 3))."""
    same = np.ones(len(rows) - 1 if len(rows) else 0, bool)
    for c in range(rows.shape[1]):
        same &= rows[1:, c] == rows[:-1, c]
    return np.r_[False, same]


def _running_count(flags: NDArray[np.bool_]) -> IntArray:
    """The running count of True flags (a bool cumsum is several times slower)."""
    return np.cumsum(flags.view(np.int8), dtype=np.int64)


@dataclass(frozen=True)
class ClosedSurface:
    """A mesh that is one closed, consistently oriented surface, outward.

    Attributes:
        vertices_m: (V, 3) the merged vertices [m].
        faces: (F, 3) vertex indices, counter-clockwise seen from outside.
        volume_m3: the enclosed volume [m^3].
        com_m: the solid's centre of mass (uniform density) [m].
    """

    vertices_m: FloatArray
    faces: IntArray
    volume_m3: float
    com_m: FloatArray


def closed_surface(vertices: Any, faces: Any, scale: float, transform: FloatArray, digits: int) -> ClosedSurface | None:
    """The mesh scaled, placed and merged, when it is one closed, consistently oriented surface; else None.

    The vertices are scaled, moved by ``transform`` (4 x 4) and merged when they agree to ``digits`` decimals
    in metres (trimesh's rule; the first one's coordinates are kept). The mesh qualifies when no face repeats
    a vertex, every edge is shared by exactly two faces that run it in opposite directions, and all faces are
    one connected piece; it is then its own solid (nothing to repair or join), flipped outward if its volume
    is negative. Self-intersections are not looked for (nor are they on the ordinary path).

    Args:
        vertices: (V, 3) the file's vertices (file units).
        faces: (F, 3) vertex indices.
        scale: file units to metres.
        transform: (4, 4) the mesh frame in the object frame.
        digits: vertices equal to this many decimals [m] are one.

    Returns:
        The closed surface, or None when the mesh is not one (or encloses no volume).
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    V0, F0 = np.asarray(vertices), np.asarray(faces, np.int64)
    used = np.flatnonzero(np.bincount(F0.ravel(), minlength=len(V0)))
    V = np.asarray(V0 if len(used) == len(V0) else V0[used], float) * float(scale)
    if not np.array_equal(transform, np.eye(4)):
        V = V @ transform[:3, :3].T + transform[:3, 3]
    first, inverse = merge_rows(np.round(V * 10.0**digits).astype(np.int64))
    remap = np.empty(len(V0), np.int64)
    remap[used] = inverse
    F = remap[F0]
    V = V[first]
    if np.any((F[:, 0] == F[:, 1]) | (F[:, 1] == F[:, 2]) | (F[:, 2] == F[:, 0])):
        return None
    if not _paired_edges(F, len(V)):
        return None
    links = (F[:, :2].ravel(), F[:, 1:].ravel())  # v0 - v1 and v1 - v2 join a face's corners
    graph = coo_matrix((np.ones(len(links[0]), np.int8), links), shape=(len(V), len(V)))
    if connected_components(graph, directed=True, connection="weak")[0] != 1:
        return None  # several bodies: the ordinary path decides
    volume, com = _mass_properties(V, F)
    if volume < 0.0:
        F, volume = F[:, [0, 2, 1]], -volume
    if volume <= 1e-12 * span(V) ** 3:
        return None  # no volume: the ordinary path says so
    return ClosedSurface(V, np.ascontiguousarray(F), float(volume), com)


def large_solid(vertices: Any, faces: Any, scale: float, transform: FloatArray, digits: int) -> Solid | None:
    """A big mesh that is one closed surface (:func:`closed_surface`) as its own exact :class:`Solid`; else None.

    None for a mesh of at most :data:`SIMPLIFY_ABOVE_FACES` faces or any other mesh: those take
    :func:`graspopt.objects.solid.build_solid`. Such a surface has nothing to join, drop or fill, so the solid
    is the surface itself (what ``build_solid`` answers for one closed piece), found without trimesh's copies.
    The arguments are :func:`closed_surface`'s.
    """
    if len(faces) <= SIMPLIFY_ABOVE_FACES:
        return None
    surface = closed_surface(vertices, faces, scale, transform, digits)
    if surface is None:
        return None
    V, F = surface.vertices_m, surface.faces
    extent = span(V)
    return Solid(
        V,
        F,
        True,
        surface.volume_m3,
        surface.com_m,
        (Piece("", V, F),),
        file_vertices_m=V,
        file_faces=F,
        tolerance_m=TOUCH_TOL * extent,
        length_m=0.5 * extent,
        bodies=(("",),),
        exact=True,
    )


def _paired_edges(F: IntArray, n_vertices: int) -> bool:
    """Every edge lies in exactly two faces that run it in opposite directions (closed, consistently oriented)."""
    a, b = F.ravel(), np.roll(F, -1, axis=1).ravel()  # half-edge e of a face runs from vertex e to e + 1
    key = np.sort((np.minimum(a, b) * np.int64(n_vertices) + np.maximum(a, b)) * 2 + (a > b))
    if len(key) % 2:
        return False
    edge, way = key >> 1, key & 1
    pairs = edge[0::2] == edge[1::2]  # each edge twice, ...
    single = edge[1::2][:-1] != edge[0::2][1:]  # ... not three times ...
    return bool(pairs.all() and single.all() and np.all(way[0::2] != way[1::2]))  # ... once each way


def _mass_properties(V: FloatArray, F: IntArray) -> tuple[float, FloatArray]:
    """Signed volume and centroid of the solid a closed surface bounds (tetrahedra to the origin, in chunks)."""
    volume, moment = 0.0, np.zeros(3)
    for s in range(0, len(F), _CHUNK):
        tri = V[F[s : s + _CHUNK]]
        a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
        six = np.einsum("ij,ij->i", a, np.cross(b, c))  # six times each tetrahedron's signed volume
        volume += float(six.sum()) / 6.0
        moment += (six[:, None] * (a + b + c)).sum(axis=0) / 24.0
    com = moment / volume if volume != 0.0 else np.zeros(3)
    return volume, np.asarray(com, float)


# -- exact queries on a big mesh ------------------------------------------------------------------------------
def _corner_angles(V: FloatArray, F: IntArray) -> FloatArray:
    """(M, 3) the angle of each face at each of its corners [rad]."""
    tri = V[F]
    out = np.empty((len(F), 3))
    for k in range(3):
        a, b = tri[:, (k + 1) % 3] - tri[:, k], tri[:, (k + 2) % 3] - tri[:, k]
        cos = np.einsum("ij,ij->i", a, b) / (np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1))
        out[:, k] = np.arccos(np.clip(cos, -1.0, 1.0))
    return out


class SurfaceIndex:
    """Exact nearest points, pseudo-normals and smoothed normals of a big mesh, for the faces asked about only.

    Args:
        vertices_m: (V, 3) vertices [m].
        faces: (F, 3) vertex indices.
        face_normals: (F, 3) unit face normals.
        crease_deg: faces meeting at a larger angle keep their own normals (as :func:`corner_normals`).
        triangles: (F, 3, 3) ``vertices_m[faces]`` when at hand (saves gathering them again).
    """

    def __init__(
        self,
        vertices_m: FloatArray,
        faces: IntArray,
        face_normals: FloatArray,
        crease_deg: float,
        triangles: FloatArray | None = None,
    ) -> None:
        self.vertices_m, self.faces, self.face_normals = vertices_m, faces, face_normals
        self.cos_crease = math.cos(math.radians(crease_deg))
        corner_vertex = faces.ravel()
        bits = max(1, (len(corner_vertex) - 1).bit_length())  # corners (3 f + k) by vertex, in order: one sort
        packed = np.sort((corner_vertex << bits) | np.arange(len(corner_vertex)))
        self._order = packed & ((1 << bits) - 1)
        del packed
        self._starts = np.concatenate([[0], np.cumsum(np.bincount(corner_vertex, minlength=len(vertices_m)))])
        longest = np.zeros(len(faces))  # each face's longest edge, squared
        for s in range(0, len(faces), _CHUNK):
            tri = vertices_m[faces[s : s + _CHUNK]] if triangles is None else triangles[s : s + _CHUNK]
            for k in range(3):
                e = tri[:, (k + 1) % 3] - tri[:, k]
                np.maximum(longest[s : s + _CHUNK], np.einsum("ij,ij->i", e, e), out=longest[s : s + _CHUNK])
        longest = np.sqrt(longest)
        cut = float(np.quantile(longest, _LONG_QUANTILE))
        self._long = np.flatnonzero(longest > cut)  # always tried: a few long faces must not widen every query
        self._reach = cut  # the longest edge of every other face
        self._used = np.flatnonzero(np.diff(self._starts) > 0)  # vertices on some face
        from scipy.spatial import cKDTree

        self._tree = cKDTree(vertices_m[self._used], balanced_tree=False, compact_nodes=False)  # twice as fast

    @classmethod
    def of_big(
        cls,
        vertices_m: FloatArray,
        faces: IntArray,
        face_normals: FloatArray,
        crease_deg: float,
        triangles: FloatArray | None = None,
    ) -> SurfaceIndex | None:
        """The index of a mesh of more than :data:`SIMPLIFY_ABOVE_FACES` faces; None for a smaller one."""
        if len(faces) <= SIMPLIFY_ABOVE_FACES:
            return None
        return cls(vertices_m, faces, face_normals, crease_deg, triangles)

    def _star(self, vertices: IntArray) -> tuple[IntArray, IntArray]:
        """The corners at each vertex: ``(owner, corner)``, ``owner`` the position in ``vertices``."""
        lo, hi = self._starts[vertices], self._starts[np.asarray(vertices) + 1]
        counts = hi - lo
        owner = np.repeat(np.arange(len(lo)), counts)
        offsets = np.arange(int(counts.sum())) - np.repeat(np.cumsum(counts) - counts, counts)
        return owner, self._order[np.repeat(lo, counts) + offsets]

    def nearest(self, points: FloatArray) -> tuple[FloatArray, IntArray, FloatArray]:
        """Per point: unsigned distance, nearest face and nearest point (exact)."""
        from .mesh import closest_on_triangles

        P = np.atleast_2d(np.asarray(points, float))
        bound, _ = self._tree.query(P)  # the nearest vertex: no surface point is farther
        dist, faces, near = np.empty(len(P)), np.empty(len(P), np.int64), np.empty((len(P), 3))
        for i, p in enumerate(P):
            r = (bound[i] + self._reach) * (1.0 + 1e-9) + 1e-300
            verts = self._used[np.asarray(self._tree.query_ball_point(p, r), np.int64)]
            cand = np.unique(np.concatenate([self._star(verts)[1] // 3, self._long]))
            best = (np.inf, -1, p)
            for s in range(0, len(cand), _CHUNK):
                c = cand[s : s + _CHUNK]
                q = closest_on_triangles(np.broadcast_to(p, (len(c), 3)), self.vertices_m[self.faces[c]])
                d = np.linalg.norm(q - p, axis=1)
                j = int(np.argmin(d))
                if d[j] < best[0]:
                    best = (float(d[j]), int(c[j]), q[j])
            dist[i], faces[i], near[i] = best
        return dist, faces, near

    def neighbour(self, face: int, edge: int) -> int:
        """The face across edge ``edge`` (vertex ``edge`` to ``edge + 1``) of ``face``; -1 when not exactly one."""
        a, b = self.faces[face, edge], self.faces[face, (edge + 1) % 3]
        fa = self._star(np.array([a]))[1] // 3
        fb = self._star(np.array([b]))[1] // 3
        other = np.setdiff1d(np.intersect1d(fa, fb), [face])
        return int(other[0]) if len(other) == 1 else -1

    def vertex_normals(self, vertices: IntArray) -> FloatArray:
        """Angle-weighted normals of the faces about each vertex (the pseudo-normal of a vertex)."""
        owner, corner = self._star(np.asarray(vertices, np.int64))
        f = corner // 3
        w = _corner_angles(self.vertices_m, self.faces[f])[np.arange(len(f)), corner % 3]
        n = np.zeros((len(vertices), 3))
        np.add.at(n, owner, w[:, None] * self.face_normals[f])
        return np.asarray(n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300))

    def corner_normals(self, faces: IntArray) -> FloatArray:
        """(M, 3, 3) the smoothed normals at the corners of ``faces`` (the rule of :func:`corner_normals`)."""
        k = np.asarray(faces, np.int64).reshape(-1)
        owner, corner = self._star(self.faces[k].ravel())  # owner: 3 i + j for corner j of faces[i]
        f = corner // 3
        w = _corner_angles(self.vertices_m, self.faces[f])[np.arange(len(f)), corner % 3]
        ok = np.einsum("ij,ij->i", self.face_normals[f], self.face_normals[k[owner // 3]]) >= self.cos_crease
        n = np.zeros((3 * len(k), 3))
        np.add.at(n, owner, np.where(ok, w, 0.0)[:, None] * self.face_normals[f])
        return np.asarray((n / np.linalg.norm(n, axis=1, keepdims=True)).reshape(len(k), 3, 3))

    def feature_normals(self, near: FloatArray, faces: IntArray) -> FloatArray:
        """The pseudo-normal of the feature (face, edge or vertex) each nearest point lies on."""
        from .mesh import barycentric

        b = barycentric(near, self.vertices_m[self.faces[faces]])
        small = b <= 1e-9
        out = self.face_normals[faces].copy()
        for i in np.flatnonzero(small.sum(axis=1) == 1):  # on the edge opposite vertex e
            e = int(np.argmax(small[i]))
            nb = self.neighbour(int(faces[i]), (e + 1) % 3)
            m = out[i] + self.face_normals[nb if nb >= 0 else faces[i]]
            out[i] = m / max(float(np.linalg.norm(m)), 1e-300)
        on_vertex = np.flatnonzero(small.sum(axis=1) >= 2)
        if len(on_vertex):
            v = self.faces[faces[on_vertex], np.argmax(b[on_vertex], axis=1)]
            out[on_vertex] = self.vertex_normals(v)
        return out


# -- the simplified surface ---------------------------------------------------------------------------------
def simplified_surface(
    vertices_m: FloatArray, faces: IntArray, area_normals: FloatArray, target_faces: int | None = None
) -> tuple[FloatArray, IntArray]:
    """About ``target_faces`` (default :data:`SEARCH_FACES`) faces that follow the mesh, cached by content.

    Args:
        vertices_m: (V, 3) the mesh's vertices [m].
        faces: (F, 3) its faces.
        area_normals: (F, 3) the faces' normals times their areas [m^2] (a vertex's normal is their sum).
        target_faces: about how many faces (at most half :data:`SIMPLIFY_ABOVE_FACES`).

    Returns:
        ``(vertices_m, faces)`` of the simplified surface.

    Vertex clustering: the vertices of each grid cell (split by the side their normal faces, so the two sides
    of a wall thinner than a cell stay apart) become their mean; faces whose corners fall in three different
    clusters stay, repeated ones go. The grid's cell is sized from the area for the target count and corrected
    from the count it gives. The result need not be closed: stage 1 only searches on it (its answers are
    projected onto and checked on the original).
    """
    target = int(SEARCH_FACES if target_faces is None else target_faces)
    target = max(4, min(target, SIMPLIFY_ABOVE_FACES // 2))  # the simplified surface is no big mesh itself
    V, F = np.asarray(vertices_m, float), np.asarray(faces, np.int64)
    key = content_key("simplified", _SIMPLIFY_VERSION, target, V, F)
    return load_or_build("simplified", key, lambda: _simplify(V, F, np.asarray(area_normals, float), target))


def _simplify(V: FloatArray, F: IntArray, area_normals: FloatArray, target: int) -> tuple[FloatArray, IntArray]:
    area = float(np.linalg.norm(area_normals, axis=1).sum())
    vn = np.stack(
        [np.bincount(F.ravel(), np.repeat(area_normals[:, k], 3), minlength=len(V)) for k in range(3)], axis=1
    ).astype(float)
    h = math.sqrt(2.4 * area / target)  # about the count on a smooth surface (corrected below)
    best: tuple[FloatArray, IntArray] | None = None
    for _ in range(4):
        Vs, Fs = _cluster(V, F, vn, h)
        if best is None or abs(math.log(max(len(Fs), 1) / target)) < abs(math.log(max(len(best[1]), 1) / target)):
            best = (Vs, Fs)
        if 0.75 * target <= len(Fs) <= 1.35 * target:
            break
        h *= math.sqrt(max(len(Fs), 1) / target)
    assert best is not None
    return best


def _cluster(V: FloatArray, F: IntArray, vn: FloatArray, h: float) -> tuple[FloatArray, IntArray]:
    """One clustering at cell size ``h`` [m] (see :func:`simplified_surface`)."""
    q = np.floor((V - V.min(axis=0)) / h).astype(np.int64)
    size = q.max(axis=0) + 1
    _, cell = np.unique((q[:, 2] * size[1] + q[:, 1]) * size[0] + q[:, 0], return_inverse=True)
    mean = np.stack([np.bincount(cell, vn[:, k]) for k in range(3)], axis=1)
    side = np.einsum("ij,ij->i", vn, mean[cell]) < 0.0
    _, cluster = np.unique(cell * 2 + side, return_inverse=True)
    count = np.bincount(cluster)
    C = np.stack([np.bincount(cluster, V[:, k]) for k in range(3)], axis=1) / count[:, None]
    G = cluster[F]
    G = G[(G[:, 0] != G[:, 1]) & (G[:, 1] != G[:, 2]) & (G[:, 2] != G[:, 0])]
    s = np.sort(G, axis=1)
    m = np.int64(len(C))
    _, first, repeats = np.unique((s[:, 0] * m + s[:, 1]) * m + s[:, 2], return_index=True, return_counts=True)
    G = G[np.sort(first[repeats == 1])]  # a face twice (a wall collapsed onto itself) is no surface
    used, G = np.unique(G, return_inverse=True)
    return np.asarray(C[used]), np.asarray(G.reshape(-1, 3), np.int64)
