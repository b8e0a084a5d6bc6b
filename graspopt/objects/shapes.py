"""Objects to grasp: primitive shapes with surface maps, normals and distances.

Each primitive is centred on its frame's origin, its axes those of the frame;
:mod:`graspopt.objects.placed` places one elsewhere in the object frame and
``com_m`` moves its centre of mass (where gravity and the task act).
Every shape offers

* its surface maps numerically (plain numpy, vectorised over points), used to
  seed, polish and independently verify solutions; their CasADi twins for the
  optimisers (on unit coordinates ``p_hat = p / L``) are in
  :mod:`graspopt.objects.symbolic`;
* a signed distance (negative inside) and an inside test;
* its mass and characteristic length ``L`` (largest semi-axis / half-extent).

Smooth shapes (sphere, ellipsoid, superquadric) are one patch described by a
degree-1 homogeneous implicit function ``H`` (``H = 1`` on the surface). Box
faces and cylinder sides/caps are separate patches; which patch a contact lies
on is chosen by the global sampler and passed to the optimiser as a
parameter, so one CasADi problem serves every patch combination.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from ..errors import ProblemError
from ..model.ranges import MAX_RADII_RATIO
from ..model.validate import ranged, ranged_vector
from ..rotations import cross

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

__all__ = [
    "SHAPES",
    "Box",
    "Cylinder",
    "Ellipsoid",
    "Shape",
    "SmoothShape",
    "Sphere",
    "Superquadric",
    "make_shape",
]


#: a COM within this share of L of the centre (or of an axis: of its direction) is on it
COM_AT_CENTRE = 1e-12


def _unit_sphere_directions(u: FloatArray) -> FloatArray:
    """Map ``u`` in [0, 1]^2 (shape (M, 2)) to uniformly spread unit vectors."""
    z = 2.0 * u[:, 0] - 1.0
    phi = 2.0 * math.pi * u[:, 1]
    s = np.sqrt(np.clip(1.0 - z * z, 0.0, 1.0))
    return np.stack([s * np.cos(phi), s * np.sin(phi), z], axis=1)


class Shape(ABC):
    """A rigid object in the object frame; its centre of mass ``com_m`` (default: the shape's centre).

    Attributes:
        mass_kg: the object's mass in [kg].
    """

    kind: ClassVar[str]
    #: surface charts this shape supports in the optimiser
    charts: ClassVar[tuple[str, ...]] = ("cartesian",)
    #: how many numbers describe one patch to the CasADi surface map
    n_patch_params: ClassVar[int] = 0
    #: how many sampler coordinates in [0, 1] pick one surface point
    coord_dim: ClassVar[int] = 2
    #: every surface normal passes through the centre (a sphere): frictionless
    #: contact forces then have no moment about the COM
    normals_through_centre: ClassVar[bool] = False

    def __init__(self, mass_kg: float) -> None:
        self.mass_kg = ranged("object.mass", mass_kg)
        #: the centre of mass in the object frame [m] (where gravity and the task wrench act);
        #: a primitive's centre (the frame's origin) unless set
        self.com_m = np.zeros(3)

    @property
    def centre_m(self) -> FloatArray:
        """The shape's centre in the object frame [m]: the point its symmetry axes pass through (the origin)."""
        return np.zeros(3)

    def bounds_m(self) -> tuple[FloatArray, FloatArray]:
        """An axis-aligned box ``(lo, hi)`` holding the object, object frame [m] (a primitive: its ``L`` cube)."""
        L = self.characteristic_length
        return np.full(3, -L), np.full(3, L)

    def unit_box(self, margin: float = 0.2) -> tuple[FloatArray, FloatArray]:
        """The optimisers' bounds on a contact's unit coordinates ``p / L``: :meth:`bounds_m` and a margin."""
        lo, hi = self.bounds_m()
        L = self.characteristic_length
        return lo / L - margin, hi / L + margin

    def wrench_about_origin(self, wrench_at_com: FloatArray) -> FloatArray:
        """A wrench ``[F; M]`` acting at the centre of mass, as the same wrench about the object frame's origin."""
        w = np.asarray(wrench_at_com, float)
        return np.concatenate([w[:3], w[3:] + cross(self.com_m, w[:3])])

    # -- description ---------------------------------------------------------
    @property
    @abstractmethod
    def characteristic_length(self) -> float:
        """L in [m]: the largest semi-axis or half-extent."""

    @abstractmethod
    def size_dict(self) -> dict[str, Any]:
        """The size fields of the problem file (``radius``, ``size``, ...)."""

    def to_dict(self) -> dict[str, Any]:
        """The ``[object]`` table as understood, sizes in [m], mass in [kg]."""
        return {"shape": self.kind, **self.size_dict(), "mass": self.mass_kg, "com": self.com_m.tolist()}

    @abstractmethod
    def unit_params(self) -> FloatArray:
        """Shape parameters of the CasADi surface map, lengths divided by L."""

    def unit_params_near(self, points_m: FloatArray) -> FloatArray:
        """:meth:`unit_params` for a solve about these contacts [m] (a mesh keeps its support vertices near them)."""
        return self.unit_params()

    def centre_symmetry_axes(self) -> list[FloatArray] | None:
        """The shape's axes of continuous rotational symmetry through its centre :attr:`centre_m`.

        Returns:
            ``None`` when every axis through the centre is one (a sphere), else the
            list of unit axes (possibly empty; the default: none).
        """
        return []

    def symmetry_axes(self) -> list[FloatArray] | None:
        """Axes through the COM of continuous rotational symmetry (of the surface and the COM together).

        Those of :meth:`centre_symmetry_axes` that pass through ``com_m``: all of them
        when the COM is the centre; with the COM elsewhere, the one axis through both
        (a sphere's: along the offset), or none.

        Returns:
            ``None`` when every axis through the COM is one (a sphere about its centre),
            else the list of unit axes (possibly empty).
        """
        axes = self.centre_symmetry_axes()
        offset = self.com_m - self.centre_m
        far = float(np.linalg.norm(offset))
        if far <= COM_AT_CENTRE * self.characteristic_length:
            return axes
        along = offset / far
        if axes is None:
            return [along]
        return [a for a in axes if np.linalg.norm(cross(a, along)) <= COM_AT_CENTRE]

    # -- optimiser maps (CasADi) -----------------------------------------------
    @classmethod
    def n_ineq(cls) -> int:
        """Length of the ``ineq`` vector of the CasADi surface map (:mod:`graspopt.objects.symbolic`)."""
        return 0

    def patch_params(self, patch: int) -> FloatArray:
        """Parameters of patch ``patch`` for the CasADi surface map (unit lengths)."""
        return np.zeros(0)

    # -- numeric maps (numpy) --------------------------------------------------
    @abstractmethod
    def sample(self, u: FloatArray) -> tuple[FloatArray, IntArray]:
        """Map sampler coordinates (M, coord_dim) in [0, 1] to surface points.

        Returns:
            ``(points, patches)``: (M, 3) points on the surface in [m] and the
            (M,) patch index of each.
        """

    @abstractmethod
    def normals(self, points: FloatArray, patches: IntArray) -> FloatArray:
        """Outward unit normals (M, 3) at points (M, 3) on the given patches."""

    @abstractmethod
    def project(self, points: FloatArray, patches: IntArray) -> FloatArray:
        """Move points (M, 3) near the surface exactly onto their patches."""

    @abstractmethod
    def patch_of(self, points: FloatArray) -> IntArray:
        """The patch each surface point (M, 3) lies on."""

    @abstractmethod
    def signed_distance(self, points: FloatArray) -> FloatArray:
        """Signed distance in [m] of points (M, 3): negative inside.

        Exact for sphere, box and cylinder; for ellipsoids and superquadrics the
        first-order estimate ``(H - 1) / |grad H|``, exact in sign and zero on
        the surface.
        """

    def contains(self, points: FloatArray) -> NDArray[np.bool_]:
        """True for points strictly inside the object."""
        return np.asarray(self.signed_distance(points) < 0.0)

    def patch_name(self, patch: int) -> str:
        """A human name of a patch (``"surface"``, ``"+x"``, ``"side"``...)."""
        return "surface"

    def adjacent_patch(self, patch: int, point: FloatArray) -> int | None:
        """The patch a contact at ``point``, stopped on the border of ``patch``, moves on to (None: it stays).

        Only meshes, whose faces are small, hop (:meth:`graspopt.objects.mesh.MeshShape.adjacent_patch`);
        a box's or cylinder's patches meet at real edges.
        """
        return None


class SmoothShape(Shape):
    """A star-shaped smooth surface ``H(p) = 1``, ``H`` homogeneous of degree 1."""

    charts = ("cartesian", "spherical")

    @abstractmethod
    def h(self, points: FloatArray) -> FloatArray:
        """``H`` at points (M, 3) in [m] (numpy); 1 on the surface."""

    @abstractmethod
    def grad_h(self, points: FloatArray) -> FloatArray:
        """Gradient of ``H`` (M, 3) in [1/m] (numpy)."""

    def sample(self, u: FloatArray) -> tuple[FloatArray, IntArray]:
        d = _unit_sphere_directions(u)
        return d / self.h(d)[:, None], np.zeros(len(u), dtype=np.int64)

    def normals(self, points: FloatArray, patches: IntArray) -> FloatArray:
        g = self.grad_h(points)
        return g / np.linalg.norm(g, axis=1, keepdims=True)

    def project(self, points: FloatArray, patches: IntArray) -> FloatArray:
        return points / self.h(points)[:, None]

    def patch_of(self, points: FloatArray) -> IntArray:
        return np.zeros(len(points), dtype=np.int64)

    def signed_distance(self, points: FloatArray) -> FloatArray:
        points = np.atleast_2d(np.asarray(points, float))
        r = np.linalg.norm(points, axis=1)
        centre = r <= 1e-12 * self.characteristic_length
        # grad H is homogeneous of degree 0: evaluate it on the unit sphere
        d = np.where(centre[:, None], np.array([0.0, 0.0, 1.0]), points / np.where(centre, 1.0, r)[:, None])
        dist = (self.h(points) - 1.0) / np.linalg.norm(self.grad_h(d), axis=1)
        return np.asarray(np.where(centre, -self.inradius_m, dist))

    @property
    def inradius_m(self) -> float:
        """Distance from the centre to the nearest surface point [m]."""
        d = _unit_sphere_directions(
            np.stack(np.meshgrid(np.linspace(0, 1, 41), np.linspace(0, 1, 41)), -1).reshape(-1, 2)
        )
        return float(np.min(1.0 / self.h(d)))

    @staticmethod
    def spherical_coords(points: FloatArray) -> FloatArray:
        """Polar angle and azimuth (M, 2) in [rad] of points (M, 3)."""
        r = np.linalg.norm(points, axis=1)
        return np.stack([np.arccos(np.clip(points[:, 2] / r, -1, 1)), np.arctan2(points[:, 1], points[:, 0])], axis=1)


class Sphere(SmoothShape):
    """A solid sphere of radius ``radius_m`` centred at the origin."""

    kind = "sphere"
    normals_through_centre = True

    def __init__(self, radius_m: float, mass_kg: float) -> None:
        super().__init__(mass_kg)
        self.radius_m = ranged("object.radius", radius_m)

    @property
    def characteristic_length(self) -> float:
        return self.radius_m

    def size_dict(self) -> dict[str, Any]:
        return {"radius": self.radius_m}

    def unit_params(self) -> FloatArray:
        return np.zeros(0)

    def centre_symmetry_axes(self) -> list[FloatArray] | None:
        return None

    def h(self, points: FloatArray) -> FloatArray:
        return np.linalg.norm(points, axis=1) / self.radius_m

    def grad_h(self, points: FloatArray) -> FloatArray:
        return points / (np.linalg.norm(points, axis=1, keepdims=True) * self.radius_m)

    def signed_distance(self, points: FloatArray) -> FloatArray:
        return np.asarray(np.linalg.norm(np.atleast_2d(points), axis=1) - self.radius_m)

    def points_with_normal(self, normal: FloatArray) -> tuple[FloatArray, IntArray]:
        """The surface point whose outward normal is the unit ``normal``: ``r n`` [m] (patch 0)."""
        return self.radius_m * np.asarray(normal, float).reshape(1, 3), np.zeros(1, np.int64)


class Superquadric(SmoothShape):
    """A superellipsoid ``(|x/a|^(2/e2) + |y/b|^(2/e2))^(e2/e1) + |z/c|^(2/e1) = 1``.

    Exponents are limited to [0.1, 1] (convex shapes, from box-like to the
    ellipsoid at 1). With ``e2 > e1`` the surface map has unbounded derivatives
    at the poles on the z axis; keep contacts away from them or use ``e2 <= e1``.
    """

    kind = "superquadric"

    def __init__(self, radii_m: Any, exponents: Any, mass_kg: float) -> None:
        super().__init__(mass_kg)
        self.radii_m = ranged_vector("object.radii", radii_m, 3)
        if self.radii_m.max() > MAX_RADII_RATIO * self.radii_m.min():
            raise ProblemError(
                "object.radii",
                f"the largest radius is more than {MAX_RADII_RATIO:g} times the smallest ({self.radii_m.tolist()}); "
                "model a needle or a sheet as a cylinder or a box",
                value=self.radii_m.tolist(),
            )
        self.exponents = ranged_vector("object.exponents", exponents, 2)  # [0.1, 1]: convex shapes

    @property
    def characteristic_length(self) -> float:
        return float(self.radii_m.max())

    def size_dict(self) -> dict[str, Any]:
        return {"radii": self.radii_m.tolist(), "exponents": self.exponents.tolist()}

    def unit_params(self) -> FloatArray:
        return np.concatenate([self.radii_m / self.characteristic_length, self.exponents])

    def centre_symmetry_axes(self) -> list[FloatArray] | None:
        a, b, _ = self.radii_m
        return [np.array([0.0, 0.0, 1.0])] if math.isclose(a, b) and self.exponents[1] == 1.0 else []

    def _f_parts(self, points: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        e1, e2 = self.exponents
        q = (points / self.radii_m) ** 2
        xy = q[:, 0] ** (1 / e2) + q[:, 1] ** (1 / e2)
        f = xy ** (e2 / e1) + q[:, 2] ** (1 / e1)
        return q, xy, f

    def h(self, points: FloatArray) -> FloatArray:
        _, _, f = self._f_parts(points)
        return np.asarray(f ** (self.exponents[0] / 2.0))

    def grad_h(self, points: FloatArray) -> FloatArray:
        e1, e2 = self.exponents
        q, xy, f = self._f_parts(points)
        with np.errstate(divide="ignore", invalid="ignore"):
            dxy = np.where(xy > 0, (e2 / e1) * xy ** (e2 / e1 - 1.0), 0.0)
            g = np.empty_like(points)
            for i in range(2):
                g[:, i] = (
                    dxy
                    * (1 / e2)
                    * np.where(q[:, i] > 0, q[:, i] ** (1 / e2 - 1), 0.0)
                    * 2
                    * points[:, i]
                    / self.radii_m[i] ** 2
                )
            g[:, 2] = (
                (1 / e1) * np.where(q[:, 2] > 0, q[:, 2] ** (1 / e1 - 1), 0.0) * 2 * points[:, 2] / self.radii_m[2] ** 2
            )
        return np.asarray((e1 / 2.0) * f[:, None] ** (e1 / 2.0 - 1.0) * g)


class Ellipsoid(Superquadric):
    """A solid ellipsoid with semi-axes ``radii_m`` = (a, b, c) along x, y, z."""

    kind = "ellipsoid"

    def __init__(self, radii_m: Any, mass_kg: float) -> None:
        super().__init__(radii_m, [1.0, 1.0], mass_kg)

    def size_dict(self) -> dict[str, Any]:
        return {"radii": self.radii_m.tolist()}

    def unit_params(self) -> FloatArray:
        return np.asarray(self.radii_m / self.characteristic_length)

    def centre_symmetry_axes(self) -> list[FloatArray] | None:
        a, b, c = self.radii_m
        if math.isclose(a, b) and math.isclose(b, c):
            return None
        axes = []
        for (i, j), k in (((0, 1), 2), ((1, 2), 0), ((0, 2), 1)):
            if math.isclose(self.radii_m[i], self.radii_m[j]):
                axes.append(np.eye(3)[k])
        return axes

    def h(self, points: FloatArray) -> FloatArray:
        return np.asarray(np.linalg.norm(points / self.radii_m, axis=1))

    def grad_h(self, points: FloatArray) -> FloatArray:
        return np.asarray(points / self.radii_m**2 / self.h(points)[:, None])

    def points_with_normal(self, normal: FloatArray) -> tuple[FloatArray, IntArray]:
        """The surface point whose outward normal is the unit ``normal``: ``A^2 n / |A n|``, ``A = diag(radii)``."""
        a2n = self.radii_m**2 * np.asarray(normal, float)
        return (a2n / np.linalg.norm(self.radii_m * np.asarray(normal, float))).reshape(1, 3), np.zeros(1, np.int64)


_BOX_FACES = ("+x", "-x", "+y", "-y", "+z", "-z")
#: points of a cylinder's side line with a given normal (:meth:`Cylinder.points_with_normal`)
CYLINDER_LINE_POINTS = 31


class Box(Shape):
    """A solid box of edge lengths ``size_m`` = (x, y, z), faces as patches 0..5.

    Patches in order ``+x, -x, +y, -y, +z, -z``. A contact lies on one face, inside
    its edges; the sampler picks the face.
    """

    kind = "box"
    n_patch_params = 12
    coord_dim = 3

    def __init__(self, size_m: Any, mass_kg: float) -> None:
        super().__init__(mass_kg)
        self.size_m = ranged_vector("object.size", size_m, 3)
        self.half_m = self.size_m / 2.0

    @property
    def characteristic_length(self) -> float:
        return float(self.half_m.max())

    def size_dict(self) -> dict[str, Any]:
        return {"size": self.size_m.tolist()}

    def unit_params(self) -> FloatArray:
        return np.asarray(self.half_m / self.characteristic_length)

    def centre_symmetry_axes(self) -> list[FloatArray] | None:
        return []

    @classmethod
    def n_ineq(cls) -> int:
        return 4

    def _face_frame(self, patch: int) -> tuple[int, float, int, int]:
        axis, sign = divmod(int(patch), 2)
        return axis, (1.0 if sign == 0 else -1.0), (axis + 1) % 3, (axis + 2) % 3

    def patch_params(self, patch: int) -> FloatArray:
        axis, sign, i1, i2 = self._face_frame(patch)
        eye = np.eye(3)
        L = self.characteristic_length
        return np.concatenate(
            [sign * eye[axis], [self.half_m[axis] / L], eye[i1], [self.half_m[i1] / L], eye[i2], [self.half_m[i2] / L]]
        )

    def sample(self, u: FloatArray) -> tuple[FloatArray, IntArray]:
        patches = np.minimum((u[:, 0] * 6).astype(np.int64), 5)
        pts = np.empty((len(u), 3))
        for k in range(6):
            sel = patches == k
            axis, sign, i1, i2 = self._face_frame(k)
            pts[sel, axis] = sign * self.half_m[axis]
            pts[sel, i1] = (2 * u[sel, 1] - 1) * self.half_m[i1]
            pts[sel, i2] = (2 * u[sel, 2] - 1) * self.half_m[i2]
        return pts, patches

    def normals(self, points: FloatArray, patches: IntArray) -> FloatArray:
        axis, sign = np.divmod(np.asarray(patches, dtype=np.int64), 2)
        n = np.zeros((len(patches), 3))
        n[np.arange(len(patches)), axis] = np.where(sign == 0, 1.0, -1.0)
        return n

    def project(self, points: FloatArray, patches: IntArray) -> FloatArray:
        out = np.clip(points, -self.half_m, self.half_m)
        axis, sign = np.divmod(np.asarray(patches, dtype=np.int64), 2)
        rows = np.arange(len(points))
        out[rows, axis] = np.where(sign == 0, 1.0, -1.0) * self.half_m[axis]
        return out

    def patch_of(self, points: FloatArray) -> IntArray:
        r = np.abs(points) / self.half_m
        axis = np.argmax(r, axis=1)
        neg = points[np.arange(len(points)), axis] < 0
        return np.asarray(2 * axis + neg, dtype=np.int64)

    def signed_distance(self, points: FloatArray) -> FloatArray:
        q = np.abs(np.atleast_2d(points)) - self.half_m
        outside = np.linalg.norm(np.maximum(q, 0.0), axis=1)
        return np.asarray(outside + np.minimum(q.max(axis=1), 0.0))

    def patch_name(self, patch: int) -> str:
        return _BOX_FACES[int(patch)]


_CYL_PATCHES = ("side", "top", "bottom")


class Cylinder(Shape):
    """A solid right circular cylinder about z: ``radius_m``, ``height_m``.

    Patches: 0 the side, 1 the top cap (+z), 2 the bottom cap (-z).
    """

    kind = "cylinder"
    n_patch_params = 3
    coord_dim = 3

    def __init__(self, radius_m: float, height_m: float, mass_kg: float) -> None:
        super().__init__(mass_kg)
        self.radius_m = ranged("object.radius", radius_m)
        self.height_m = ranged("object.height", height_m)

    @property
    def characteristic_length(self) -> float:
        return max(self.radius_m, self.height_m / 2.0)

    def size_dict(self) -> dict[str, Any]:
        return {"radius": self.radius_m, "height": self.height_m}

    def unit_params(self) -> FloatArray:
        L = self.characteristic_length
        return np.array([self.radius_m / L, self.height_m / 2.0 / L])

    def centre_symmetry_axes(self) -> list[FloatArray] | None:
        return [np.array([0.0, 0.0, 1.0])]

    @classmethod
    def n_ineq(cls) -> int:
        return 2

    def patch_params(self, patch: int) -> FloatArray:
        return np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 1.0], [0.0, 1.0, -1.0]][int(patch)])

    def sample(self, u: FloatArray) -> tuple[FloatArray, IntArray]:
        r, hh = self.radius_m, self.height_m / 2.0
        side_area, cap_area = 2 * math.pi * r * 2 * hh, math.pi * r * r
        f_side = side_area / (side_area + 2 * cap_area)
        f_top = f_side + cap_area / (side_area + 2 * cap_area)
        patches = np.where(u[:, 0] < f_side, 0, np.where(u[:, 0] < f_top, 1, 2)).astype(np.int64)
        phi = 2 * math.pi * u[:, 1]
        rho = np.where(patches == 0, r, r * np.sqrt(u[:, 2]))
        z = np.where(patches == 0, (2 * u[:, 2] - 1) * hh, np.where(patches == 1, hh, -hh))
        return np.stack([rho * np.cos(phi), rho * np.sin(phi), z], axis=1), patches

    def normals(self, points: FloatArray, patches: IntArray) -> FloatArray:
        side = (patches == 0)[:, None]
        radial = points * np.array([1.0, 1.0, 0.0])
        radial = radial / np.maximum(np.linalg.norm(radial, axis=1, keepdims=True), 1e-300)
        cap = np.zeros_like(points)
        cap[:, 2] = np.where(patches == 1, 1.0, -1.0)
        return np.where(side, radial, cap)

    def project(self, points: FloatArray, patches: IntArray) -> FloatArray:
        r, hh = self.radius_m, self.height_m / 2.0
        rho = np.linalg.norm(points[:, :2], axis=1)
        side = patches == 0
        scale = np.where(side, r / np.maximum(rho, 1e-300), np.minimum(1.0, r / np.maximum(rho, 1e-300)))
        out = points.copy()
        out[:, :2] *= scale[:, None]
        out[:, 2] = np.where(side, np.clip(points[:, 2], -hh, hh), np.where(patches == 1, hh, -hh))
        return out

    def patch_of(self, points: FloatArray) -> IntArray:
        d_side = np.abs(np.linalg.norm(points[:, :2], axis=1) - self.radius_m)
        d_cap = np.abs(np.abs(points[:, 2]) - self.height_m / 2.0)
        return np.asarray(np.where(d_side <= d_cap, 0, np.where(points[:, 2] > 0, 1, 2)), dtype=np.int64)

    def signed_distance(self, points: FloatArray) -> FloatArray:
        points = np.atleast_2d(points)
        d = np.stack(
            [np.linalg.norm(points[:, :2], axis=1) - self.radius_m, np.abs(points[:, 2]) - self.height_m / 2], axis=1
        )
        return np.asarray(np.minimum(d.max(axis=1), 0.0) + np.linalg.norm(np.maximum(d, 0.0), axis=1))

    def patch_name(self, patch: int) -> str:
        return _CYL_PATCHES[int(patch)]

    def points_with_normal(self, normal: FloatArray) -> tuple[FloatArray, IntArray]:
        """Side points whose outward normal is the unit ``normal`` (horizontal to 1e-12): a line along the axis.

        :data:`CYLINDER_LINE_POINTS` points of that line [m] (patch 0), ends left out; none for other normals
        (a cap's normal holds on the whole flat cap: its points are not isolated, as on a mesh's flat face).
        """
        n = np.asarray(normal, float)
        if abs(n[2]) > 1e-12:
            return np.zeros((0, 3)), np.zeros(0, np.int64)
        hh = self.height_m / 2.0
        z = np.linspace(-hh, hh, CYLINDER_LINE_POINTS + 2)[1:-1]
        radial = self.radius_m * n[:2] / np.linalg.norm(n[:2])
        pts = np.column_stack([np.full_like(z, radial[0]), np.full_like(z, radial[1]), z])
        return pts, np.zeros(len(z), np.int64)


SHAPES: dict[str, type[Shape]] = {cls.kind: cls for cls in (Sphere, Ellipsoid, Cylinder, Box, Superquadric)}

#: the size fields each shape takes in a problem file
SIZE_FIELDS: dict[str, tuple[str, ...]] = {
    "sphere": ("radius",),
    "ellipsoid": ("radii",),
    "cylinder": ("radius", "height"),
    "box": ("size",),
    "superquadric": ("radii", "exponents"),
}


def make_shape(kind: str, mass_kg: float, **size: Any) -> Shape:
    """Build a shape from its kind and size fields (as in a problem file).

    Args:
        kind: one of :data:`SHAPES`.
        mass_kg: mass in [kg].
        **size: the fields of :data:`SIZE_FIELDS` for ``kind``, lengths in [m].

    Raises:
        ProblemError: unknown kind, missing or extra size fields, bad values.
    """
    if kind not in SHAPES:
        raise ProblemError("object.shape", f"unknown shape {kind!r}; allowed: {', '.join(SHAPES)}")
    fields = SIZE_FIELDS[kind]
    for name in fields:
        if name not in size:
            raise ProblemError(f"object.{name}", f"missing; a {kind} needs {', '.join(fields)}")
    for name in size:
        if name not in fields:
            raise ProblemError(f"object.{name}", f"not a field of a {kind}; it takes {', '.join(fields)}")
    if kind == "sphere":
        return Sphere(size["radius"], mass_kg)
    if kind == "ellipsoid":
        return Ellipsoid(size["radii"], mass_kg)
    if kind == "cylinder":
        return Cylinder(size["radius"], size["height"], mass_kg)
    if kind == "box":
        return Box(size["size"], mass_kg)
    return Superquadric(size["radii"], size["exponents"], mass_kg)
