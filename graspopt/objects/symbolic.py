"""The shapes' surface maps in CasADi, for the optimisers.

Everything is on *unit* coordinates ``p_hat = p / L`` (``L`` the shape's
characteristic length) and takes the shape's parameters
(:meth:`Shape.unit_params`) and a patch's parameters
(:meth:`Shape.patch_params`) as symbols, so one built problem serves every
size and every patch combination. The numeric twins of these maps, used to
seed, polish and verify, are the methods of :mod:`graspopt.objects.shapes`.

Per shape kind a :class:`SymbolicShape` gives

* ``surface(p_hat, sp, pp) -> (eq, ineq, normal)``: ``eq = 0`` on the surface,
  ``ineq <= 0`` on the patch, the outward unit normal (exact on the surface);
* ``signed_distance(p_hat, sp)``: the same estimate as the numeric
  ``signed_distance`` divided by L, smoothed only where exact forms have a kink
  (by 1e-9 L);
* ``spherical(angles, sp)`` (smooth shapes): the surface point at polar angle
  and azimuth;
* ``lowest(d, sp)`` (spheres, ellipsoids, boxes, cylinders, placed or not, and
  meshes): ``min d . p_hat`` over the solid, ``-h(-d)`` with ``h`` its support
  function, smoothed from below where ``|d_i|`` has a kink (by :data:`_LOW_EPS`);
  a mesh's is the soft minimum over its kept convex-hull vertices (sharpness
  ``1 / _LOW_EPS``), not its smooth model's spheres, which stand millimetres out
  of its corners; None for a superquadric. Its numeric twin is
  :func:`graspopt.checks.posture.lowest_m`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca

from ..errors import ProblemError
from .mesh import COVER_SPHERES, HULL_VERTICES
from .placed import PlacedShape
from .shapes import Shape

__all__ = ["SymbolicShape", "soft_min", "symbolic"]

SX = ca.SX
_EPS = 1e-9


@dataclass(frozen=True)
class SymbolicShape:
    """The CasADi maps of one shape kind (see the module docstring)."""

    surface: Callable[[SX, SX, SX], tuple[SX, SX, SX]]
    signed_distance: Callable[[SX, SX], SX]
    spherical: Callable[[SX, SX], SX] | None = None
    lowest: Callable[[SX, SX], SX] | None = None


# -- smooth shapes: H(p) = 1, H homogeneous of degree 1 ---------------------------------------


def _smooth(
    h: Callable[[SX, SX], SX],
    sdf: Callable[[SX, SX], SX] | None = None,
    lowest: Callable[[SX, SX], SX] | None = None,
) -> SymbolicShape:
    def surface(p_hat: SX, sp: SX, pp: SX) -> tuple[SX, SX, SX]:
        # differentiate on fresh symbols: p_hat may be an expression (spherical chart)
        p, s = SX.sym("p", 3), SX.sym("sp", sp.numel())
        hp = h(p, s)
        g = ca.gradient(hp, p)
        eq, normal = ca.Function("surface", [p, s], [hp - 1.0, g / ca.norm_2(g)])(p_hat, sp)
        return eq, SX(0, 1), normal

    def signed_distance(p_hat: SX, sp: SX) -> SX:
        p, s = SX.sym("p", 3), SX.sym("sp", sp.numel())
        hp = h(p, s)
        return ca.Function("sdf", [p, s], [(hp - 1.0) / ca.norm_2(ca.gradient(hp, p))])(p_hat, sp)

    def spherical(angles: SX, sp: SX) -> SX:
        theta, phi = angles[0], angles[1]
        d = ca.vertcat(ca.sin(theta) * ca.cos(phi), ca.sin(theta) * ca.sin(phi), ca.cos(theta))
        return d / h(d, sp)

    return SymbolicShape(surface, sdf or signed_distance, spherical, lowest)


#: the support functions' smoothing of ``|x|`` (unit lengths): ``sqrt(x^2 + e^2) >= |x|``, so ``lowest`` errs low
#: (by at most ``e`` times the shape's unit sizes: 2e-5 L on a box) and its curvature at a face's or an edge's
#: direction, where a claw's face turns about the edge, stays about ``1 / e``
_LOW_EPS = 1e-5


def _abs(x: SX) -> SX:
    """``|x|`` smoothed by :data:`_LOW_EPS`, from above."""
    return ca.sqrt(x * x + _LOW_EPS * _LOW_EPS)


def _h_superquadric(p: SX, sp: SX) -> SX:
    a, b, c, e1, e2 = (sp[i] for i in range(5))
    xy = ca.power((p[0] / a) ** 2, 1.0 / e2) + ca.power((p[1] / b) ** 2, 1.0 / e2)
    f = ca.power(xy, e2 / e1) + ca.power((p[2] / c) ** 2, 1.0 / e1)
    return ca.power(f, e1 / 2.0)


# -- boxes: faces as patches ----------------------------------------------------------------


def _box_surface(p_hat: SX, sp: SX, pp: SX) -> tuple[SX, SX, SX]:
    n, d = pp[0:3], pp[3]
    t1, e1, t2, e2 = pp[4:7], pp[7], pp[8:11], pp[11]
    u1, u2 = ca.dot(t1, p_hat), ca.dot(t2, p_hat)
    return ca.dot(n, p_hat) - d, ca.vertcat(u1 - e1, -u1 - e1, u2 - e2, -u2 - e2), n


def _box_sdf(p_hat: SX, sp: SX) -> SX:
    q = ca.fabs(p_hat) - sp[0:3]
    outside = ca.sqrt(ca.sumsqr(ca.fmax(q, 0.0)) + _EPS * _EPS) - _EPS
    return outside + ca.fmin(ca.fmax(q[0], ca.fmax(q[1], q[2])), 0.0)


def _box_lowest(d: SX, sp: SX) -> SX:
    return -(sp[0] * _abs(d[0]) + sp[1] * _abs(d[1]) + sp[2] * _abs(d[2]))


# -- cylinders about z: side and caps as patches ----------------------------------------------------


def _cylinder_surface(p_hat: SX, sp: SX, pp: SX) -> tuple[SX, SX, SX]:
    r, hh = sp[0], sp[1]
    w_side, w_cap, sign = pp[0], pp[1], pp[2]
    x, y, z = p_hat[0], p_hat[1], p_hat[2]
    rho2 = (x * x + y * y) / (r * r)
    eq = w_side * (rho2 - 1.0) + w_cap * (sign * z / hh - 1.0)
    ineq = ca.vertcat(w_side * (z - hh) + w_cap * (rho2 - 1.0), w_side * (-z - hh) - w_cap)
    normal = w_side * ca.vertcat(x / r, y / r, 0.0) + w_cap * ca.vertcat(0.0, 0.0, sign)
    return eq, ineq, normal


def _cylinder_sdf(p_hat: SX, sp: SX) -> SX:
    r, hh = sp[0], sp[1]
    d0 = ca.sqrt(p_hat[0] ** 2 + p_hat[1] ** 2 + _EPS * _EPS) - r
    d1 = ca.fabs(p_hat[2]) - hh
    outside = ca.sqrt(ca.fmax(d0, 0.0) ** 2 + ca.fmax(d1, 0.0) ** 2 + _EPS * _EPS) - _EPS
    return outside + ca.fmin(ca.fmax(d0, d1), 0.0)


def _cylinder_lowest(d: SX, sp: SX) -> SX:
    return -(sp[0] * ca.sqrt(d[0] ** 2 + d[1] ** 2 + _LOW_EPS * _LOW_EPS) + sp[1] * _abs(d[2]))


# -- meshes: triangles as patches; stage 2's smooth model a soft minimum over spheres ------------------------

#: the smooth model's soft-minimum sharpness, in unit lengths (1 / 400 of L: 0.125 mm for L = 50 mm)
MESH_SOFTMIN_BETA = 400.0


def _triangle_surface(p_hat: SX, sp: SX, pp: SX) -> tuple[SX, SX, SX]:
    """On the face's plane, inside its edges, the corner normals blended (:meth:`MeshShape.patch_params`)."""
    n, d = pp[0:3], pp[3]
    rows = [ca.dot(pp[4 + 4 * e : 7 + 4 * e], p_hat) - pp[7 + 4 * e] for e in range(3)]  # -b_(e+2)
    b = [-rows[1], -rows[2], -rows[0]]  # b_0 is opposite edge 1, b_1 opposite edge 2, b_2 opposite edge 0
    blend = sum((b[k] * pp[16 + 3 * k : 19 + 3 * k] for k in range(3)), SX.zeros(3))
    return ca.dot(n, p_hat) - d, ca.vertcat(*rows), blend / ca.norm_2(blend)


def soft_min(x: SX, s: float) -> SX:
    """The soft minimum ``m - s log sum exp(-(x - m) / s)``, ``m = min x``, of length scale ``s``.

    Never above ``min x``, and below it by at most ``s log n`` (``n`` entries); ``m`` taken out keeps the
    exponentials finite, and its derivative cancels.
    """
    m = ca.mmin(x)
    return m - s * ca.log(ca.sum1(ca.exp(-(x - m) / s)))


def _mesh_sdf(p_hat: SX, sp: SX) -> SX:
    k = COVER_SPHERES
    C, R = ca.reshape(sp[0 : 3 * k], 3, k), sp[3 * k : 4 * k]
    diff = C - ca.repmat(p_hat, 1, k)
    d = ca.sqrt(ca.sum1(diff * diff) + _EPS * _EPS).T - R  # (k, 1) distances to the spheres
    return soft_min(d, 1.0 / MESH_SOFTMIN_BETA)


def _mesh_lowest(d: SX, sp: SX) -> SX:
    """The soft minimum of ``d . v`` over the mesh's kept hull vertices (:func:`.mesh.support_vertices`)."""
    k = 4 * COVER_SPHERES
    V = ca.reshape(sp[k : k + 3 * HULL_VERTICES], 3, HULL_VERTICES)
    return soft_min((d.T @ V).T, _LOW_EPS)


_SYMBOLIC: dict[str, SymbolicShape] = {
    "sphere": _smooth(
        lambda p, sp: ca.norm_2(p), lambda p, sp: ca.norm_2(p) - 1.0, lambda d, sp: -ca.sqrt(ca.sumsqr(d) + _EPS**2)
    ),
    "ellipsoid": _smooth(lambda p, sp: ca.norm_2(p / sp[0:3]), None, lambda d, sp: -ca.norm_2(sp[0:3] * d)),
    "superquadric": _smooth(_h_superquadric),
    "box": SymbolicShape(_box_surface, _box_sdf, lowest=_box_lowest),
    "cylinder": SymbolicShape(_cylinder_surface, _cylinder_sdf, lowest=_cylinder_lowest),
    "mesh": SymbolicShape(_triangle_surface, _mesh_sdf, lowest=_mesh_lowest),
}


def _placed(base: SymbolicShape) -> SymbolicShape:
    """The maps of a placed primitive: ``sp = [R row by row, t / L, the primitive's own]``."""

    def frame(p_hat: SX, sp: SX) -> tuple[SX, SX, SX]:
        R = ca.reshape(sp[0:9], 3, 3).T  # row by row
        return R, R.T @ (p_hat - sp[9:12]), sp[12:]

    def surface(p_hat: SX, sp: SX, pp: SX) -> tuple[SX, SX, SX]:
        R, local, own = frame(p_hat, sp)
        eq, ineq, normal = base.surface(local, own, pp)
        return eq, ineq, R @ normal

    def signed_distance(p_hat: SX, sp: SX) -> SX:
        _, local, own = frame(p_hat, sp)
        return base.signed_distance(local, own)

    def lowest(d: SX, sp: SX) -> SX:
        R = ca.reshape(sp[0:9], 3, 3).T
        return ca.dot(d, sp[9:12]) + base.lowest(R.T @ d, sp[12:])  # type: ignore[misc]

    return SymbolicShape(surface, signed_distance, lowest=lowest if base.lowest is not None else None)


def symbolic(shape: type[Shape] | Shape) -> SymbolicShape:
    """The CasADi maps of a shape (class or instance); a placed primitive's move points into its frame.

    Raises:
        ProblemError: the shape kind has no symbolic form.
    """
    cls = shape if isinstance(shape, type) else type(shape)
    if issubclass(cls, PlacedShape):
        return _placed(symbolic(cls.base_class))
    kind = shape.kind
    if kind not in _SYMBOLIC:
        raise ProblemError("object.shape", f"no CasADi surface map for shape {kind!r}", value=kind)
    return _SYMBOLIC[kind]
