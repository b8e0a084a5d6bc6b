"""Objects as triangle meshes: every face a patch, contacts exactly on the mesh.

**Representation for the optimisers.** Each triangle is a patch, as a box's
faces are: the CasADi surface map (:mod:`graspopt.objects.symbolic`) holds a
contact on its triangle's plane (``n . p = d``) and inside its three edges (three
half-planes in the plane, scaled so that they read the barycentric
coordinates), from 25 numbers per patch passed as parameters, so one built
problem serves every mesh and every choice of faces. The contact's normal is
the mesh's **smoothed normal**: the face's corner normals (the angle-weighted
mean of the normals of the faces about each vertex that lie within
:data:`CREASE_DEG` of the face's own) blended by the point's barycentric
coordinates and normalised; faces meeting at a sharper edge keep their own
normals (a box mesh has flat faces), so the normal is continuous across smooth
edges and the optimiser sees how it turns. The global sampler picks faces (by
area) and barycentric coordinates; after IPOPT, a contact that ends on an edge
**hops** to the face across it and IPOPT runs again from there
(:meth:`MeshShape.adjacent_patch`), until no contact stops on an edge or a set
of faces repeats. Every returned point lies on its face (to rounding). Measured:
an icosphere of 2562 vertices gives the sphere's case-2 objective 13.8982 N^2
(0.00 %) and case-1 69.5020 N^2 (+0.016 %); with face normals instead of
smoothed ones, IPOPT stays on the sampled faces and ends 3-4 % higher.

**Distances.** The signed distance is exact: the nearest point on the mesh by
coal's BVH, and the sign by the angle-weighted pseudo-normal of the nearest
feature (face, edge or vertex; Baerentzen and Aanaes), which is exact for a
closed, consistently oriented mesh, so points wholly inside read negative.
Stage 2's optimiser sees the mesh through a smooth conservative model: the soft
minimum of the distances to :data:`COVER_SPHERES` spheres whose union contains
the mesh's surface (:func:`graspopt.objects.cover.mesh_cover`, sunk into the
body) and spheres inscribed in its inside (so a link cannot sit wholly inside
the object unseen); the re-check uses coal on the mesh itself. Its support
function ``min d . x`` (a flat face of a fingertip pressing on an edge) is the
soft minimum over :data:`HULL_VERTICES` of the convex hull's vertices, the rest
of the mesh's parameter vector (:func:`support_vertices`: all of a box's; of a
finer hull, a quarter spread over the directions and the rest nearest the
solve's contacts; a big mesh's from its simplified surface); the re-check takes
every vertex.

**Frames.** The object frame is the mesh file's frame (scaled to metres);
gravity and the task wrench act at the centre of mass ``com_m``, which need not
be the origin.
"""

from __future__ import annotations

import functools
import logging
import math
import time
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import FileMissing, ProblemError
from ..model.ranges import RANGES
from ..model.validate import ranged
from ..rotations import rotation_rpy
from .cover import mesh_cover
from .shapes import Shape
from .simplify import SurfaceIndex, large_solid, read_large_stl, simplified_surface, span
from .solid import BODIES, Piece, Solid, build_solid

log = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

__all__ = [
    "COVER_SPHERES",
    "HULL_VERTICES",
    "INNER_SPHERES",
    "MeshShape",
    "hull_vertices",
    "inline_mesh",
    "load_mesh",
    "mesh_from_trimesh",
    "support_vertices",
    "widest_support",
]

#: spheres of the smooth model stage 2 uses (surface cover + inscribed), a fixed number so one NLP serves all meshes
COVER_SPHERES = 32
#: of those, spheres inscribed in the inside
INNER_SPHERES = 8
#: convex-hull vertices stage 2's support function takes (:func:`support_vertices`), a fixed number
HULL_VERTICES = 64
#: faces whose normals differ by more than this meet at a sharp edge: their normals are not blended [deg]
CREASE_DEG = 30.0
#: barycentric coordinate below which a point lies on an edge (hops to the face across it)
EDGE_TOL = 1e-7
#: the units a mesh file may be in
UNITS = {"m": 1.0, "mm": 1e-3, "cm": 1e-2}
_FAR = 1e3  # padding spheres of the smooth model sit this far away (unit lengths), radius 0


class MeshShape(Shape):
    """A closed triangle mesh (the object frame is the mesh's frame), its faces as patches.

    Args:
        vertices_m: (V, 3) vertices in [m].
        faces: (F, 3) vertex indices, counter-clockwise seen from outside.
        mass_kg: mass [kg].
        com_m: centre of mass in the object frame [m].
        source: where the mesh came from (a file), for messages.
        crease_deg: faces meeting at a larger angle keep their own normals (a sharp edge).
        length_m: the characteristic length L [m] (default: half the bounding box's largest side).

    A mesh of more than :data:`graspopt.objects.simplify.SIMPLIFY_ABOVE_FACES` faces answers its queries
    from a :class:`~graspopt.objects.simplify.SurfaceIndex` (its BVH built only when asked for) and stage 1
    searches on its :meth:`search_surface`.
    """

    kind = "mesh"
    n_patch_params = 25
    coord_dim = 3

    def __init__(
        self,
        vertices_m: Any,
        faces: Any,
        mass_kg: float,
        com_m: Any = (0.0, 0.0, 0.0),
        source: str = "",
        crease_deg: float = CREASE_DEG,
        length_m: float | None = None,
    ) -> None:
        super().__init__(mass_kg)
        V = np.asarray(vertices_m, float).reshape(-1, 3)
        F = np.asarray(faces, np.int64).reshape(-1, 3)
        if not np.all(np.isfinite(V)):
            raise ProblemError("object.file", f"{source or 'the mesh'} has NaN or infinite vertices", value=source)
        if len(F) < 4 or F.min() < 0 or F.max() >= len(V):
            raise ProblemError("object.file", f"{source or 'the mesh'} has no closed surface of triangles")
        tri = V[F]
        cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        area2 = np.linalg.norm(cross, axis=1)
        keep = area2 > 1e-12 * max(span(V) ** 2, 1e-300)
        if not keep.all():  # (no copies of a big mesh's arrays when every face is kept)
            F, tri, cross, area2 = F[keep], tri[keep], cross[keep], area2[keep]
        self.source = source
        self.vertices_m, self.faces = V, F
        self.face_normals = cross / area2[:, None]
        self.areas_m2 = 0.5 * area2
        self.com_m = np.asarray(com_m, float).reshape(3)
        self._cdf = np.cumsum(self.areas_m2) / self.areas_m2.sum()
        self._length = 0.5 * span(V) if length_m is None else float(length_m)
        self._crease_deg = crease_deg
        self._index = SurfaceIndex.of_big(V, F, self.face_normals, crease_deg, tri)  # None: not a big mesh
        self._search: MeshShape | None = None
        self._bvh: Any = None
        if self._index is None:
            self._edges(tri)
            self._bvh = _bvh(V, F)
            self._vertex_normals, self._edge_normals = _pseudo_normals(V, F, self.face_normals, self._neighbours)
            self.corner_normals = corner_normals(V, F, self.face_normals, crease_deg)
        self._params: FloatArray | None = None
        #: the solid the mesh came from (the file's pieces, their union, what a repair filled), if any
        self.solid: Solid | None = None
        #: ``[object] bodies``: "one" when several bodies are grasped as one rigid object
        self.bodies = "single"
        #: faces a contact may lie on (not inside the solid, not a filled hole: :meth:`attach_solid`)
        self._graspable = np.ones(len(F), bool)
        #: how the shape was loaded, for the problem file it writes (:meth:`to_dict`)
        self.file_args: dict[str, Any] = {}
        self.placement: dict[str, list[float]] = {}

    # -- description ---------------------------------------------------------
    @property
    def characteristic_length(self) -> float:
        return self._length

    @property
    def n_faces(self) -> int:
        """Number of triangles (patches)."""
        return len(self.faces)

    def size_dict(self) -> dict[str, Any]:
        """The file, its scale and placement; a mesh not loaded from a file: its vertices and faces inline."""
        bodies = {"bodies": self.bodies} if self.bodies != "single" else {}
        if self.file_args:
            return {**self.file_args, **bodies, **self.placement}
        return {"vertices": self.vertices_m.tolist(), "faces": self.faces.tolist(), **bodies}

    def to_dict(self) -> dict[str, Any]:
        """The ``[object]`` table that loads this mesh again (``file``, ``scale``, placement, mass, ``com``).

        With ``repaired`` when a repair filled holes (``holes``, ``faces_added``, ``volume_change``).
        """
        out = {**super().to_dict(), "com": self.com_m.tolist()}
        if self.repaired is not None:
            out["repaired"] = dict(self.repaired)
        return out

    @property
    def repaired(self) -> dict[str, Any] | None:
        """What ``[object] repair = true`` filled (``holes``, ``faces_added``, ``volume_change``), or None."""
        return None if self.solid is None else self.solid.repaired

    def attach_solid(self, solid: Solid, bodies: str = "single") -> None:
        """Keep the solid this mesh is the boundary of; faces it refuses a contact on are not sampled or hopped to.

        Args:
            solid: the solid (:func:`graspopt.objects.solid.build_solid`) whose boundary this mesh is.
            bodies: ``[object] bodies``.
        """
        self.solid, self.bodies = solid, bodies
        if solid.exact:
            return
        ok = solid.face_ok  # computed (and cached) with the solid, for its faces: all of them kept here
        if ok is None or len(ok) != self.n_faces:
            centres = self.vertices_m[self.faces].mean(axis=1)
            ok = solid.graspable(centres, self.face_normals, windings=len(solid.pieces) > 1)
        if ok.any():
            self._graspable = ok
            weights = np.cumsum(self.areas_m2 * ok)
            self._cdf = weights / weights[-1]

    def surface_problems(self, points_m: FloatArray, normals: FloatArray) -> list[str]:
        """What the mesh file's own geometry says against contacts (:meth:`Solid.contact_problems`): empty if none.

        A contact must lie on the file's faces and outside every closed piece of the file just outside it
        (so never on a face inside the solid); nothing to say when the mesh is the file's own closed surface.
        """
        return [] if self.solid is None else self.solid.contact_problems(points_m, normals)

    def symmetry_axes(self) -> list[FloatArray] | None:
        return []

    def bounds_m(self) -> tuple[FloatArray, FloatArray]:
        return self.vertices_m.min(axis=0), self.vertices_m.max(axis=0)

    @functools.cached_property
    def hull_planes(self) -> FloatArray:
        """(H, 4) the convex hull's facets ``[n, d]``, ``n`` outward and unit, inside where ``n . x + d <= 0``.

        The object lies in its hull, so ``max(n . x + d)`` over the facets is a lower
        bound of its signed distance at every point ``x`` (inside the object too).
        Falls back to the bounding box's six planes when the hull is degenerate.
        """
        from scipy.spatial import ConvexHull, QhullError

        try:
            eq = np.asarray(ConvexHull(self.vertices_m).equations, float)
        except (QhullError, ValueError):
            lo, hi = self.bounds_m()
            eye = np.eye(3)
            eq = np.concatenate([np.column_stack([eye, -hi]), np.column_stack([-eye, lo])])
        eq.setflags(write=False)
        return eq

    def coal_geometry(self) -> Any:
        """The mesh as a coal BVH model (object frame); a big mesh builds it on the first call."""
        if self._bvh is None:
            self._bvh = _bvh(self.vertices_m, self.faces)
        return self._bvh

    def search_surface(self) -> MeshShape | None:
        """The simplified surface stage 1 searches on, for a big mesh (:mod:`graspopt.objects.simplify`); else None.

        About :data:`~graspopt.objects.simplify.SEARCH_FACES` faces, the same mass, centre of mass and
        characteristic length; built once (and cached by content).
        """
        if self._index is None:
            return None
        if self._search is None:
            t0 = time.perf_counter()
            V, F = simplified_surface(self.vertices_m, self.faces, self.face_normals * self.areas_m2[:, None])
            if len(F) < 4:  # nothing left to search on: stage 1 searches the mesh itself
                return None
            name = f"{self.source or 'the mesh'} (simplified)"
            self._search = MeshShape(V, F, self.mass_kg, self.com_m, name, self._crease_deg, length_m=self._length)
            log.info(
                "mesh simplified for stage 1: %d of %d faces, %.2f s", len(F), self.n_faces, time.perf_counter() - t0
            )
        return self._search

    # -- optimiser maps ------------------------------------------------------------
    @classmethod
    def n_ineq(cls) -> int:
        return 3

    def patch_params(self, patch: int) -> FloatArray:
        """The face's 25 numbers: ``[n, d / L, (g_e, c_e) for e = 0, 1, 2, corner normals (9)]``.

        The face's plane is ``n . p_hat = d / L``; ``g_e . p_hat - c_e = -b_(e+2)``, minus the
        barycentric coordinate of the vertex opposite edge ``e`` (so ``<= 0`` keeps the contact on the
        face); then the smoothed normals at its corners.
        """
        L, k = self.characteristic_length, int(patch)
        if self._index is None:
            plane_d, out, edge_d, edge_h = self._plane_d[k], self._edge_out[k], self._edge_d[k], self._edge_h[k]
            corners = self.corner_normals[k]
        else:  # a big mesh: this face's numbers only
            planes = _face_planes(self.vertices_m[self.faces[k : k + 1]], self.face_normals[k : k + 1])
            plane_d, out, edge_d, edge_h = (a[0] for a in planes)
            corners = self._index.corner_normals(np.array([k]))[0]
        parts = [self.face_normals[k], [plane_d / L]]
        for e in range(3):
            h = edge_h[e] / L  # the opposite vertex's height over the edge, unit lengths
            parts += [out[e] / h, [edge_d[e] / L / h]]
        return np.concatenate([*parts, corners.ravel()])

    def unit_params(self) -> FloatArray:
        """``[centres / L (3K), radii / L (K), hull vertices / L (3M)]``: the smooth model's spheres, then the support.

        ``K`` is :data:`COVER_SPHERES`, ``M`` :data:`HULL_VERTICES` (module docstring); the hull vertices are those
        of :func:`widest_support` (see :meth:`unit_params_near`).
        """
        if self._params is None:
            self._params = np.concatenate([self.cover_params, self._support(None)])
        return self._params

    def unit_params_near(self, points_m: FloatArray) -> FloatArray:
        """:meth:`unit_params` with the support vertices kept near these contacts [m] (:func:`support_vertices`)."""
        if len(self.support_hull[0]) <= HULL_VERTICES:
            return self.unit_params()
        return np.concatenate([self.cover_params, self._support(np.asarray(points_m, float))])

    @functools.cached_property
    def cover_params(self) -> FloatArray:
        """The smooth model's spheres, ``[centres / L (3K), radii / L (K)]``, the head of :meth:`unit_params`.

        A big mesh takes its simplified surface's (stage 2 re-checks on the mesh).
        """
        search = self.search_surface()
        return self._smooth_model() if search is None else search.cover_params

    def _support(self, near_m: FloatArray | None) -> FloatArray:
        H, widest = self.support_hull
        return (support_vertices(H, HULL_VERTICES, widest, near_m) / self.characteristic_length).ravel()

    @functools.cached_property
    def support_hull(self) -> tuple[FloatArray, IntArray]:
        """The convex hull's vertices (H, 3) [m] and their :func:`widest_support` order.

        Stage 2's support vertices are kept from these; a big mesh takes its simplified surface's.
        """
        search = self.search_surface()
        if search is not None:
            return search.support_hull
        H = hull_vertices(self.vertices_m)
        return H, widest_support(H, HULL_VERTICES) if len(H) > HULL_VERTICES else np.arange(len(H))

    def _smooth_model(self) -> FloatArray:
        L = self.characteristic_length
        surf = COVER_SPHERES - INNER_SPHERES
        radius = math.sqrt(self.areas_m2.sum() / (math.pi * surf)) / 0.8
        C, R = mesh_cover(self.vertices_m, self.faces, radius, surf, mesh=self._bvh)
        Ci, Ri = self._inner_spheres
        C, R = np.concatenate([C, Ci]), np.concatenate([R, Ri])
        pad = COVER_SPHERES - len(R)
        C = np.concatenate([C / L, np.full((pad, 3), _FAR)])
        R = np.concatenate([R / L, np.zeros(pad)])
        return np.concatenate([C.ravel(), R])

    def deepest_point_m(self) -> FloatArray:
        """A point deep inside the mesh (the centre of its largest inscribed sphere on a grid) [m]."""
        C, _ = self._inner_spheres
        return C[0] if len(C) else self.vertices_m.mean(axis=0)

    @functools.cached_property
    def _inner_spheres(self) -> tuple[FloatArray, FloatArray]:
        """Up to :data:`INNER_SPHERES` spheres inside: the deepest grid points not yet covered, deepest first."""
        lo, hi = self.vertices_m.min(axis=0), self.vertices_m.max(axis=0)
        axes = [np.linspace(a, b, 14)[1:-1] for a, b in zip(lo, hi, strict=True)]
        G = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
        depth = -self.signed_distance(G)
        G, depth = G[depth > 0], depth[depth > 0]
        C: list[FloatArray] = []
        R: list[float] = []
        for _ in range(INNER_SPHERES):
            if not len(G):
                break
            i = int(np.argmax(depth))
            C.append(G[i])
            R.append(float(depth[i]))
            far = np.linalg.norm(G - G[i], axis=1) > depth[i]
            G, depth = G[far], depth[far]
        return np.asarray(C).reshape(-1, 3), np.asarray(R)

    # -- numeric maps ---------------------------------------------------------------
    def sample(self, u: FloatArray) -> tuple[FloatArray, IntArray]:
        u = np.atleast_2d(u)
        patches = np.minimum(np.searchsorted(self._cdf, u[:, 0], side="right"), self.n_faces - 1).astype(np.int64)
        s = np.sqrt(np.clip(u[:, 1], 0.0, 1.0))
        b = np.stack([1.0 - s, s * (1.0 - u[:, 2]), s * u[:, 2]], axis=1)
        return np.einsum("mk,mkd->md", b, self.vertices_m[self.faces[patches]]), patches

    def normals(self, points: FloatArray, patches: IntArray) -> FloatArray:
        """The smoothed normal: the corner normals blended by the point's barycentric coordinates, normalised."""
        k = np.asarray(patches, np.int64)
        b = np.clip(barycentric(np.atleast_2d(np.asarray(points, float)), self.vertices_m[self.faces[k]]), 0.0, 1.0)
        corners = self.corner_normals[k] if self._index is None else self._index.corner_normals(k)
        n = np.einsum("mk,mkd->md", b, corners)
        return np.asarray(n / np.linalg.norm(n, axis=1, keepdims=True))

    def points_with_normal(self, normal: FloatArray) -> tuple[FloatArray, IntArray]:
        """Every point of the mesh whose smoothed normal (:meth:`normals`) is ``normal``, one per face at most.

        On a face with corner normals ``C = [c1 c2 c3]`` the smoothed normal at barycentric
        coordinates ``b`` is ``C b / |C b|``: it equals the unit ``normal`` where
        ``b = C^-1 normal / sum(C^-1 normal)`` with that sum positive and ``b >= 0``. A flat face
        (its corners all the face's normal, ``C`` singular) has it everywhere when its normal is
        ``normal`` (to 1e-12); it is left out (its points are not isolated). Not for meshes searched
        on a simplified surface (none returned).

        Returns:
            ``(points (M, 3) [m], patches (M,))``.
        """
        if self._index is not None:
            return np.zeros((0, 3)), np.zeros(0, np.int64)
        inv, ok = self._corner_inverses
        b = np.einsum("fij,j->fi", inv, np.asarray(normal, float))
        total = b.sum(axis=1)
        good = ok & (total > 1e-12)
        b = b / np.where(good, total, 1.0)[:, None]
        good &= np.all(b >= -1e-12, axis=1)
        faces = np.flatnonzero(good).astype(np.int64)
        bc = np.clip(b[faces], 0.0, None)
        bc /= bc.sum(axis=1, keepdims=True)
        return np.einsum("mk,mkd->md", bc, self.vertices_m[self.faces[faces]]), faces

    @functools.cached_property
    def _corner_inverses(self) -> tuple[FloatArray, NDArray[np.bool_]]:
        """Each face's inverse of its corner-normal matrix (zero where it is singular) and which are regular."""
        C = self.corner_normals.transpose(0, 2, 1)  # (F, 3 coordinates, 3 corners)
        ok = np.abs(np.linalg.det(C)) > 1e-9
        inv = np.zeros_like(C)
        inv[ok] = np.linalg.inv(C[ok])
        return inv, ok

    def project(self, points: FloatArray, patches: IntArray) -> FloatArray:
        tri = self.vertices_m[self.faces[np.asarray(patches, np.int64)]]
        return closest_on_triangles(np.atleast_2d(np.asarray(points, float)), tri)

    def patch_of(self, points: FloatArray) -> IntArray:
        return self._nearest(np.atleast_2d(np.asarray(points, float)))[1]

    def signed_distance(self, points: FloatArray) -> FloatArray:
        P = np.atleast_2d(np.asarray(points, float))
        d, faces, near = self._nearest(P)
        n = self._feature_normals(near, faces)
        sign = np.where(np.einsum("ij,ij->i", P - near, n) < 0.0, -1.0, 1.0)
        return np.asarray(sign * d)

    def adjacent_patch(self, patch: int, point: FloatArray) -> int | None:
        """The face across the edge that ``point`` (on face ``patch``) lies on; None when it is inside the face."""
        b = barycentric(np.asarray(point, float)[None], self.vertices_m[self.faces[int(patch)]][None])[0]
        e = int(np.argmin(b))  # the edge opposite vertex e is edge (e+1, e+2)
        if b[e] > EDGE_TOL:
            return None
        if self._index is None:
            nb = int(self._neighbours[int(patch), (e + 1) % 3])
        else:
            nb = self._index.neighbour(int(patch), (e + 1) % 3)
        return None if nb < 0 or not self._graspable[nb] else nb

    def patch_name(self, patch: int) -> str:
        return f"face {int(patch)}"

    # -- internals ---------------------------------------------------------------
    def _edges(self, tri: FloatArray) -> None:
        """Each face's plane offset, its edges' in-plane outward normals and offsets, and its neighbours."""
        self._plane_d, self._edge_out, self._edge_d, self._edge_h = _face_planes(tri, self.face_normals)
        F = self.faces
        a, b = F, np.roll(F, -1, axis=1)  # edge e runs from vertex e to vertex e + 1
        key = np.minimum(a, b).ravel() * (int(F.max()) + 1) + np.maximum(a, b).ravel()
        order = np.argsort(key, kind="stable")
        sk = key[order]
        first = np.flatnonzero(np.r_[True, sk[1:] != sk[:-1]])
        count = np.diff(np.r_[first, len(sk)])
        flat = np.full(3 * len(F), -1, np.int64)
        pairs = first[count == 2]
        e1, e2 = order[pairs], order[pairs + 1]
        flat[e1], flat[e2] = e2 // 3, e1 // 3
        nb = flat.reshape(len(F), 3)
        self.open_edges = int(np.sum(count != 2))
        self._neighbours = nb  # neighbour across edge e (vertex e to e+1)

    def _nearest(self, P: FloatArray) -> tuple[FloatArray, IntArray, FloatArray]:
        """Per point: unsigned distance, nearest face and nearest point (exact), by coal's BVH (big: the index)."""
        if self._bvh is None and self._index is not None:  # a big mesh whose BVH nothing has needed yet
            return self._index.nearest(P)
        import coal

        req, res = coal.DistanceRequest(), coal.DistanceResult()
        probe, origin, at = coal.Sphere(0.0), coal.Transform3s(), coal.Transform3s()
        faces = np.empty(len(P), np.int64)
        for i, p in enumerate(P):
            at.setTranslation(p)
            res.clear()
            coal.distance(self._bvh, origin, probe, at, req, res)
            faces[i] = res.b1
        near = closest_on_triangles(P, self.vertices_m[self.faces[faces]])
        return np.linalg.norm(P - near, axis=1), faces, near

    def _feature_normals(self, near: FloatArray, faces: IntArray) -> FloatArray:
        """The pseudo-normal of the feature (face, edge or vertex) each nearest point lies on."""
        if self._index is not None:
            return self._index.feature_normals(near, faces)
        tri = self.vertices_m[self.faces[faces]]
        b = barycentric(near, tri)
        small = b <= 1e-9
        out = self.face_normals[faces].copy()
        on_edge = small.sum(axis=1) == 1
        for i in np.flatnonzero(on_edge):
            e = int(np.argmax(small[i]))  # opposite vertex e: edge (e+1, e+2)
            out[i] = self._edge_normals[faces[i], (e + 1) % 3]
        on_vertex = small.sum(axis=1) >= 2
        for i in np.flatnonzero(on_vertex):
            v = int(np.argmax(b[i]))
            out[i] = self._vertex_normals[self.faces[faces[i], v]]
        return out


def hull_vertices(V: FloatArray) -> FloatArray:
    """(H, 3) the convex hull's vertices of ``V``; of a flat set, those of its joggled hull (Qhull's ``QJ``)."""
    from scipy.spatial import ConvexHull, QhullError

    try:
        return np.asarray(V[ConvexHull(V).vertices], float)
    except (QhullError, ValueError):
        try:
            return np.asarray(V[np.unique(ConvexHull(V, qhull_options="QJ").vertices)], float)
        except (QhullError, ValueError):  # fewer than 4 points
            return np.unique(np.asarray(V, float), axis=0)


def widest_support(H: FloatArray, m: int) -> IntArray:
    """Up to ``m`` indices into the hull vertices ``H``, in the order picked: the support they keep nearest the hull's.

    Greedy over 4096 directions spread over the sphere: each next vertex is the lowest one along the direction the
    kept ones miss most (a box's corners first, then a rounded side evenly); it stops when none is missed by more
    than round-off. So any first ``k`` of them are spread over the directions.
    """
    i = np.arange(4096) + 0.5
    z, phi = 1.0 - 2.0 * i / 4096, math.pi * (1.0 + math.sqrt(5.0)) * i
    D = np.column_stack([np.sqrt(1.0 - z * z) * np.cos(phi), np.sqrt(1.0 - z * z) * np.sin(phi), z])
    low = np.concatenate([np.argmin(D[k : k + 256] @ H.T, axis=1) for k in range(0, len(D), 256)])
    least = np.einsum("ij,ij->i", D, H[low])
    eps = 1e-12 * max(float(np.abs(H).max()), 1e-12)
    kept, miss = [int(low[0])], D @ H[low[0]] - least
    while len(kept) < m and miss.max() > eps:
        k = int(low[np.argmax(miss)])
        if k in kept:
            break
        kept.append(k)
        miss = np.minimum(miss, D @ H[k] - least)
    return np.asarray(kept, dtype=np.int64)


def support_vertices(H: FloatArray, m: int, widest: IntArray, near_m: FloatArray | None = None) -> FloatArray:
    """(m, 3) hull vertices for stage 2's support function ``min d . v``: all of them when there are at most m.

    Otherwise the first quarter of ``widest`` (:func:`widest_support`), then, taken in turn, the vertices nearest
    each point of ``near_m`` (the contacts: a face that presses there rests on the hull near them), or all of
    ``widest`` without points. Fewer than m are padded with their centroid, which is never lower than them along
    any direction. The kept vertices' support is at least the hull's: what lies lower is left to the re-check on
    the mesh.
    """
    if len(H) > m:
        if near_m is None or not len(near_m):
            keep = list(widest[:m])
        else:
            keep = list(widest[: m // 4])
            order = np.argsort(np.linalg.norm(H[None, :, :] - np.asarray(near_m)[:, None, :], axis=2), axis=1)
            seen = set(keep)
            for k in order.T.ravel():  # each point's nearest, then each one's second nearest, ...
                if len(keep) == m:
                    break
                if int(k) not in seen:
                    seen.add(int(k))
                    keep.append(int(k))
        H = H[np.sort(np.asarray(keep, dtype=np.int64))]
    return np.concatenate([H, np.repeat(H.mean(axis=0, keepdims=True), m - len(H), axis=0)])


def _face_planes(tri: FloatArray, n: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Per face: its plane's offset, its edges' in-plane outward normals, their offsets, the opposite heights."""
    plane_d = np.einsum("ij,ij->i", n, tri[:, 0])
    out = np.empty((len(tri), 3, 3))
    for e in range(3):  # edge e runs from vertex e to vertex e+1
        d = tri[:, (e + 1) % 3] - tri[:, e]
        o = np.cross(d, n)
        out[:, e] = o / np.linalg.norm(o, axis=1, keepdims=True)
    edge_d = np.einsum("fej,fej->fe", out, tri)
    opposite = tri[:, [2, 0, 1]]  # edge e's opposite vertex is e + 2
    return plane_d, out, edge_d, edge_d - np.einsum("fej,fej->fe", out, opposite)


def _bvh(V: FloatArray, F: IntArray) -> Any:
    import coal  # imported on first use, as every heavy library below the solvers

    m = coal.BVHModelOBBRSS()
    m.beginModel(len(F), len(V))
    m.addVertices(np.ascontiguousarray(V, float))
    m.addTriangles(np.ascontiguousarray(F, np.int32))
    m.endModel()
    return m


def _pseudo_normals(
    V: FloatArray, F: IntArray, face_normals: FloatArray, neighbours: IntArray
) -> tuple[FloatArray, FloatArray]:
    """Angle-weighted vertex normals and per-face-edge normals (sum of the two faces' normals)."""
    tri = V[F]
    vn = np.zeros_like(V)
    for k in range(3):
        a = tri[:, (k + 1) % 3] - tri[:, k]
        b = tri[:, (k + 2) % 3] - tri[:, k]
        cos = np.einsum("ij,ij->i", a, b) / (np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1))
        np.add.at(vn, F[:, k], np.arccos(np.clip(cos, -1.0, 1.0))[:, None] * face_normals)
    vn /= np.maximum(np.linalg.norm(vn, axis=1, keepdims=True), 1e-300)
    other = np.where(neighbours >= 0, neighbours, np.arange(len(F))[:, None])
    en = face_normals[:, None, :] + face_normals[other]
    en /= np.maximum(np.linalg.norm(en, axis=2, keepdims=True), 1e-300)
    return vn, en


def corner_normals(V: FloatArray, F: IntArray, face_normals: FloatArray, crease_deg: float) -> FloatArray:
    """(F, 3, 3) each face corner's smoothed normal.

    The angle-weighted mean of the normals of the faces about that vertex within ``crease_deg`` of this
    face's own (its own always included). Vectorised over the (face, corner, face about the vertex) triples.
    """
    tri = V[F]
    angles = np.empty((len(F), 3))
    for k in range(3):
        a, b = tri[:, (k + 1) % 3] - tri[:, k], tri[:, (k + 2) % 3] - tri[:, k]
        cos = np.einsum("ij,ij->i", a, b) / (np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1))
        angles[:, k] = np.arccos(np.clip(cos, -1.0, 1.0))
    corner_vertex = F.ravel()  # corner c = 3 f + k
    order = np.argsort(corner_vertex, kind="stable")
    starts = np.searchsorted(corner_vertex[order], np.arange(len(V) + 1))
    counts = np.diff(starts)[corner_vertex]  # corners sharing each corner's vertex
    owner = np.repeat(np.arange(3 * len(F)), counts)  # the corner each pair is for
    offsets = np.arange(len(owner)) - np.repeat(np.cumsum(counts) - counts, counts)
    other = order[starts[corner_vertex[owner]] + offsets]  # a corner at the same vertex
    fo, ff = owner // 3, other // 3
    ok = np.einsum("ij,ij->i", face_normals[ff], face_normals[fo]) >= math.cos(math.radians(crease_deg))
    w = np.where(ok, angles.ravel()[other], 0.0)
    n = np.zeros((3 * len(F), 3))
    np.add.at(n, owner, w[:, None] * face_normals[ff])
    return np.asarray((n / np.linalg.norm(n, axis=1, keepdims=True)).reshape(len(F), 3, 3))


def barycentric(P: FloatArray, tri: FloatArray) -> FloatArray:
    """Barycentric coordinates (M, 3) of points (M, 3) in triangles (M, 3, 3) (of their projections)."""
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    v0, v1, v2 = b - a, c - a, P - a
    d00, d01, d11 = (np.einsum("ij,ij->i", x, y) for x, y in ((v0, v0), (v0, v1), (v1, v1)))
    d20, d21 = np.einsum("ij,ij->i", v2, v0), np.einsum("ij,ij->i", v2, v1)
    den = d00 * d11 - d01 * d01
    v = (d11 * d20 - d01 * d21) / den
    w = (d00 * d21 - d01 * d20) / den
    return np.stack([1.0 - v - w, v, w], axis=1)


def closest_on_triangles(P: FloatArray, tri: FloatArray) -> FloatArray:
    """The point of each triangle (M, 3, 3) nearest each point (M, 3) (Ericson's regions, vectorised)."""
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    ab, ac, ap = b - a, c - a, P - a
    dot = lambda x, y: np.einsum("ij,ij->i", x, y)  # noqa: E731
    d1, d2 = dot(ab, ap), dot(ac, ap)
    bp, cp = P - b, P - c
    d3, d4, d5, d6 = dot(ab, bp), dot(ac, bp), dot(ab, cp), dot(ac, cp)
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore"):
        den = 1.0 / (va + vb + vc)
        out = a + ab * (vb * den)[:, None] + ac * (vc * den)[:, None]  # inside the face
        t_ab = d1 / (d1 - d3)
        t_ac = d2 / (d2 - d6)
        t_bc = (d4 - d3) / ((d4 - d3) + (d5 - d6))
    rules = [
        ((vc <= 0) & (d1 >= 0) & (d3 <= 0), a + ab * t_ab[:, None]),
        ((vb <= 0) & (d2 >= 0) & (d6 <= 0), a + ac * t_ac[:, None]),
        ((va <= 0) & ((d4 - d3) >= 0) & ((d5 - d6) >= 0), b + (c - b) * t_bc[:, None]),
        ((d6 >= 0) & (d5 <= d6), c),
        ((d3 >= 0) & (d4 <= d3), b),
        ((d1 <= 0) & (d2 <= 0), a),
    ]
    for mask, value in rules:  # the vertex regions last: they take precedence
        out = np.where(mask[:, None], value, out)
    return np.asarray(out)


# -- loading -------------------------------------------------------------------------------------------------
def _trimesh() -> Any:
    try:
        import trimesh
    except ImportError as exc:  # pragma: no cover - trimesh is a dependency
        raise ProblemError("object.file", "mesh objects need trimesh: pip install trimesh") from exc
    return trimesh


def load_mesh(
    path: str | Path,
    scale: float = 1.0,
    mass_kg: float | None = None,
    density_kg_m3: float | None = None,
    com_m: Any | None = None,
    position_m: Any | None = None,
    rpy_rad: Any | None = None,
    *,
    repair: bool = False,
    bodies: str = "single",
) -> MeshShape:
    """A mesh object from a file (OBJ, STL, PLY, GLB, ... through trimesh): the solid it describes.

    The file's pieces are its OBJ groups (``o``/``g``) or its connected components; the object is the outer
    boundary of their union (:mod:`graspopt.objects.solid`).

    Args:
        path: the mesh file.
        scale: file units to metres (``units = "mm"`` is 0.001).
        mass_kg: the mass [kg]; or
        density_kg_m3: a density [kg/m^3] (the mass is ``density * volume``; needs a closed mesh).
        com_m: the centre of mass in the object frame [m] (default: the solid's, by trimesh).
        position_m: where the mesh's frame sits in the object frame [m] (default: they coincide).
        rpy_rad: the mesh frame's roll-pitch-yaw in the object frame [rad].
        repair: fill the holes of a surface that is not closed (``[object] repair``).
        bodies: ``"one"``: several bodies that do not touch are one rigid object (``[object] bodies``).

    Raises:
        ProblemError: missing or unreadable file, NaN vertices, a non-positive
            scale, zero volume, a mesh that is not closed where the mass or the
            centre of mass needs its volume (without ``repair``), several bodies
            (without ``bodies = "one"``).
    """
    p = Path(path)
    t0 = time.perf_counter()
    scale = ranged("object.scale", scale)
    if p.is_dir():
        raise ProblemError("object.file", f"{str(p)!r} is a folder, not a mesh file", value=str(p))
    if not p.is_file():
        raise FileMissing("object.file", f"mesh file not found: {p}", path=str(p))
    tm = _trimesh()
    try:
        mesh = read_large_stl(p)  # a big binary STL: its arrays, without trimesh's scene and copies
        if mesh is None:
            mesh = tm.load(str(p), force="mesh", process=False)  # processing would drop NaN vertices unseen
    except Exception as exc:  # any parser failure is a bad file
        raise ProblemError("object.file", f"cannot read mesh {p.name}: {exc}", value=str(p)) from exc
    if not isinstance(mesh, tm.Trimesh) or len(mesh.faces) == 0:
        raise ProblemError("object.file", f"{p.name} holds no triangles", value=str(p))
    pieces = _obj_groups(tm, p) if p.suffix.lower() == ".obj" else None
    groups = f", {len(pieces)} groups" if pieces else ""
    log.info("mesh load: %s read: %d faces%s, %.2f s", p.name, len(mesh.faces), groups, time.perf_counter() - t0)
    shape = mesh_from_trimesh(
        mesh,
        scale,
        mass_kg,
        density_kg_m3,
        com_m,
        str(p),
        position_m,
        rpy_rad,
        pieces=pieces,
        repair=repair,
        bodies=bodies,
    )
    shape.file_args = {"file": str(p.resolve()), "scale": float(scale), **({"repair": True} if repair else {})}
    return shape


def _obj_groups(tm: Any, path: Path) -> list[Piece] | None:
    """An OBJ file's ``o``/``g`` groups as pieces (file units), or None for fewer than two."""
    try:
        with path.open("rb") as fh:
            loaded = tm.exchange.obj.load_obj(fh, split_objects=True, split_groups=True, group_material=False)
    except Exception:  # the whole file was read already: groups it cannot split are no groups
        return None
    groups = loaded.get("geometry", {}) if isinstance(loaded, dict) else {}
    pieces = [
        Piece(str(name), np.asarray(g["vertices"], float), np.asarray(g["faces"], np.int64))
        for name, g in groups.items()
        if len(g.get("faces", ())) and len(g.get("vertices", ()))
    ]
    return pieces if len(pieces) > 1 else None


def inline_mesh(
    vertices: Any,
    faces: Any,
    scale: float = 1.0,
    mass_kg: float | None = None,
    density_kg_m3: float | None = None,
    com_m: Any | None = None,
    position_m: Any | None = None,
    rpy_rad: Any | None = None,
    *,
    repair: bool = False,
    bodies: str = "single",
) -> MeshShape:
    """A mesh given in the problem itself (``[object] vertices``, ``faces``); see :func:`load_mesh`."""
    try:
        V = np.asarray(vertices, float).reshape(-1, 3)
        F = np.asarray(faces, np.int64).reshape(-1, 3)
    except (TypeError, ValueError) as exc:
        raise ProblemError("object.vertices", "vertices are [x, y, z] rows and faces [i, j, k] rows") from exc
    if len(F) and (F.min() < 0 or F.max() >= len(V)):
        raise ProblemError("object.faces", f"face indices must lie in [0, {len(V) - 1}]")
    if not np.all(np.isfinite(V)):
        raise ProblemError("object.vertices", "the mesh has NaN or infinite vertices")
    mesh = _trimesh().Trimesh(V, F, process=False)
    return mesh_from_trimesh(
        mesh, scale, mass_kg, density_kg_m3, com_m, "inline mesh", position_m, rpy_rad, repair=repair, bodies=bodies
    )


def mesh_from_trimesh(
    mesh: Any,
    scale: float = 1.0,
    mass_kg: float | None = None,
    density_kg_m3: float | None = None,
    com_m: Any | None = None,
    source: str = "mesh",
    position_m: Any | None = None,
    rpy_rad: Any | None = None,
    *,
    pieces: list[Piece] | None = None,
    repair: bool = False,
    bodies: str = "single",
) -> MeshShape:
    """A :class:`MeshShape` from a ``trimesh.Trimesh`` (see :func:`load_mesh`): the solid it describes.

    Args:
        mesh: the triangles (file units).
        scale: file units to metres.
        mass_kg: the mass [kg]; or
        density_kg_m3: a density [kg/m^3].
        com_m: the centre of mass in the object frame [m] (default: the solid's).
        source: where the mesh came from, for messages.
        position_m: where the mesh's frame sits in the object frame [m].
        rpy_rad: the mesh frame's roll-pitch-yaw in the object frame [rad].
        pieces: the file's groups (file units), when it has them; else the mesh's connected components.
        repair: fill holes (nothing is filled unless asked).
        bodies: ``"one"``: several bodies that do not touch are one rigid object.
    """
    name = Path(source).name
    V = np.asarray(mesh.vertices, float)
    if not np.all(np.isfinite(V)):
        raise ProblemError("object.file", f"{name} has NaN or infinite vertices", value=source)
    scale = ranged("object.scale", scale)
    extent = span(V) * scale
    if not RANGES["object.file"].contains(extent):
        raise ProblemError(
            "object.file",
            f"{name} is {extent:.4g} m across (its bounding box's largest side, scaled), outside the accepted "
            f"range: {RANGES['object.file'].text} (units or scale?)",
            value=source,
            allowed=RANGES["object.file"].text,
        )
    T = np.eye(4)
    T[:3, :3] = rotation_rpy(np.zeros(3) if rpy_rad is None else rpy_rad)
    T[:3, 3] = np.zeros(3) if position_m is None else np.asarray(position_m, float)
    digits = 8 + max(0, math.ceil(math.log10(0.01 / extent)))  # 1e-8 m; below 1 cm, 1e-6 of the size
    t0 = time.perf_counter()
    solid = None if pieces else large_solid(mesh.vertices, mesh.faces, scale, T, digits)  # big and closed
    if solid is None:
        parts = pieces or [Piece("", np.asarray(mesh.vertices, float), np.asarray(mesh.faces, np.int64))]
        placed = [Piece(q.name, (q.vertices_m * scale) @ T[:3, :3].T + T[:3, 3], q.faces) for q in parts]
        need = "a mass from density" if density_kg_m3 is not None else ""
        need = need or ("its centre of mass (give com)" if com_m is None else "")
        solid = build_solid(placed, source=source, need_volume=need, repair=bool(repair), digits=digits)
    log.info(
        "mesh solid (pieces, union, repair): %s: %d piece(s), %d faces%s, %.2f s",
        name, len(solid.pieces), len(solid.faces), ", repaired" if solid.repaired else "", time.perf_counter() - t0,
    )  # fmt: skip
    t0 = time.perf_counter()
    _check_bodies(solid, name, bodies)
    volume = solid.volume_m3
    if density_kg_m3 is not None:
        mass_kg = density_kg_m3 * volume
        if not RANGES["object.mass"].contains(mass_kg):
            raise ProblemError(
                "object.density",
                f"{density_kg_m3:g} kg/m^3 over {name}'s {volume:.4g} m^3 is a mass of {mass_kg:.4g} kg, outside the "
                f"accepted range of masses: {RANGES['object.mass'].text}",
                value=density_kg_m3,
                allowed=RANGES["object.mass"].text,
            )
    if mass_kg is None:
        raise ProblemError("object", "a mesh needs mass (kg), weight (N) or density (kg/m^3)")
    com = solid.com_m if com_m is None else np.asarray(com_m, float)
    shape = MeshShape(solid.vertices_m, solid.faces, mass_kg, com, source=source)
    shape.attach_solid(solid, bodies)
    shape.placement = {
        k: [float(x) for x in v] for k, v in (("position", position_m), ("rpy", rpy_rad)) if v is not None
    }
    log.info("mesh model (distances, normals, contact faces): %s, %.2f s", name, time.perf_counter() - t0)
    return shape


def _check_bodies(solid: Solid, name: str, bodies: str) -> None:
    """Several bodies that do not touch are refused unless ``bodies = "one"`` (one line naming them)."""
    if bodies not in BODIES:
        raise ProblemError("object.bodies", f"expected one of {', '.join(BODIES)}, got {bodies!r}", allowed=BODIES)
    if len(solid.bodies) <= 1 or bodies == "one":
        return

    def named(group: tuple[str, ...]) -> str:
        return ", ".join(group[:3]) + (f" and {len(group) - 3} more" if len(group) > 3 else "")

    listed = "; ".join(f"body {k + 1}: {named(g)}" for k, g in enumerate(solid.bodies[:4]))
    raise ProblemError(
        "object.bodies",
        f"{name} is {len(solid.bodies)} bodies that do not touch (pieces more than {solid.tolerance_m:.2g} m "
        f'apart; {listed}): set [object] bodies = "one" to grasp them as one rigid object',
        value="single",
        allowed=BODIES,
    )
