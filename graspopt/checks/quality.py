"""Grasp quality: force closure, Ferrari-Canny epsilon, cone margins.

Everything here is independent of the synthesis constraints (stage 1's CasADi
NLP and its IPOPT answers).

Force closure is decided exactly, with the true second-order cones: a grasp is
called force closure when its grasp matrix has rank 6 and an internal force
(one that applies no net wrench) exists with every normal part at least 1 and
every contact's part inside the cone whose coefficients are the true ``mu`` and
``torsion`` divided by :data:`FORCE_CLOSURE_SAFETY` (1.005). That is strictly
inside the true cones, so the grasp is force closure, with a documented margin:
it stays force closure with 0.5 % less friction. The conic solver (Clarabel)
only proposes the internal force; it is accepted once numpy has verified it
(after the least-norm correction that makes its net wrench vanish exactly).
Stage 1's NLP keeps its own internal force inside ``mu / max(safety, 1.01)``
(:data:`graspopt.stage1.cones.CLOSURE_SAFETY`), so every grasp it returns passes
this test with room to spare, safety 1 included.

Ferrari-Canny epsilon discretises the true cones into inscribed polyhedral
cones (its edge generators, so the figure is conservative) and takes convex
hulls (scipy's Qhull).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import clarabel
import numpy as np
from numpy.typing import NDArray

from ..conic import ConicProgram, cone_rows, solve_conic, tangent_basis
from ..errors import ProblemError
from ..model.contact import ContactModel
from ..rotations import cross

FloatArray = NDArray[np.float64]

__all__ = [
    "FORCE_CLOSURE_SAFETY",
    "ForceClosure",
    "ferrari_canny",
    "force_closure",
    "grasp_matrix",
    "primitive_wrenches",
]

#: the margin of the force-closure test: the internal force must lie in the cones of mu / 1.005, torsion / 1.005
FORCE_CLOSURE_SAFETY = 1.005
#: tolerance of the numpy verification of the internal force, relative to its largest component: far
#: below the margin (0.5 % of mu), so a verified force lies strictly inside the true cones
_VERIFY_TOL = 1e-7
#: the solver proposes its internal force inside cones this much (relative) smaller than the ones verified
_PROPOSE_MARGIN = 1e-4


def grasp_matrix(points_m: FloatArray, normals: FloatArray, model: ContactModel, length_m: float = 1.0) -> FloatArray:
    """The grasp matrix G (6 x N n_vars): object wrench = G @ contact variables.

    Moments are divided by ``length_m`` (torque units of [N] when ``length_m``
    is the object's characteristic length) so that G's singular values compare.
    """
    B = model.wrench_basis(np.asarray(points_m) / length_m, np.asarray(normals))
    return np.concatenate(list(B), axis=1)


def _cone_generators(model: ContactModel, edges: int) -> FloatArray:
    """Unit-normal-force generators of one contact's true cone: (K, 3) of (u1, u2, tau).

    The tangential force is ``mu (u1 t1 + u2 t2)``, the torsion ``tau * torsion``.
    Hard: ``edges`` points on the unit circle. Decoupled soft: each with
    ``tau = +-1``. Elliptic soft: points on the unit sphere (rings at latitudes
    0 and +-45 degrees and the two poles), all on the limit surface, so their
    hull is inscribed in it.
    """
    ang = 2.0 * math.pi * np.arange(edges) / edges
    ring = np.stack([np.cos(ang), np.sin(ang)], axis=1)
    if model.effective_kind == "hard":
        return np.column_stack([ring, np.zeros(edges)])
    if model.limit_surface == "decoupled":
        return np.concatenate([np.column_stack([ring, np.full(edges, s)]) for s in (1.0, -1.0)])
    c = math.cos(math.pi / 4)
    parts = [np.column_stack([ring, np.zeros(edges)])]
    parts += [np.column_stack([c * ring, np.full(edges, s * c)]) for s in (1.0, -1.0)]
    parts.append(np.array([[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]]))
    return np.concatenate(parts)


def primitive_wrenches(
    points_m: FloatArray, normals: FloatArray, model: ContactModel, length_m: float, edges: int = 8
) -> FloatArray:
    """Edge generators of every contact's (true, unshrunk) wrench cone.

    Each contact's cone is replaced by an inscribed polyhedral cone of unit
    normal force (see :func:`_cone_generators`): a pyramid with ``edges`` edges,
    whose edges carry a torsion of ``+-torsion`` each for a decoupled soft
    finger, or points of the elliptic limit surface. Moments are divided by
    ``length_m``.

    Returns:
        (6, K) wrenches on the object, forces in [N] per unit normal force.
    """
    cols = []
    kind = model.effective_kind
    gens = None if kind == "frictionless" else _cone_generators(model, edges)
    for p, n in zip(np.asarray(points_m, float), np.asarray(normals, float), strict=True):
        if gens is None:
            cols.append(np.concatenate([-n, cross(p, -n) / length_m]))
            continue
        t1, t2 = tangent_basis(n)
        for u1, u2, tau in gens:
            f = -n + model.mu * (u1 * t1 + u2 * t2)
            cols.append(np.concatenate([f, (cross(p, f) + tau * model.torsion_m * n) / length_m]))
    return np.array(cols).T


@dataclass(frozen=True)
class ForceClosure:
    """The answer of :func:`force_closure`.

    Attributes:
        closed: the contacts positively span every wrench.
        rank: rank of the grasp matrix (6 needed).
        sigma_min: smallest singular value of G (moments over L).
        reason: why not, when not closed.
        internal: when closed, the verified internal force (N, n_vars) in the
            contact variables of :meth:`ContactModel.wrench_basis` ([N], torsions
            [N m]): no net wrench, every normal part at least 1, inside the cones
            of ``mu / safety`` and ``torsion / safety``.
    """

    closed: bool
    rank: int
    sigma_min: float
    reason: str
    internal: FloatArray | None = None


def _closure_program(G: FloatArray, normals: FloatArray, model: ContactModel) -> ConicProgram:
    """``min sum f_n`` over internal forces ``G x = 0`` with ``f_n >= 1``, inside ``model``'s shrunk cones."""
    n, nv = len(normals), model.n_vars
    unit = np.zeros((n, n * nv))  # rows giving -f_n of each contact
    for i, nrm in enumerate(normals):
        unit[i, i * nv : i * nv + (1 if nv == 1 else 3)] = [-1.0] if nv == 1 else nrm
    cones = cone_rows(model, normals)
    A = np.vstack([G, unit, cones.A])
    b = np.concatenate([np.zeros(6), -np.ones(n), np.zeros(len(cones.A))])
    kinds = [clarabel.ZeroConeT(6), clarabel.NonnegativeConeT(n), *cones.cones]
    return ConicProgram(None, -unit.sum(axis=0), A, b, kinds)


def _verified_internal(x: FloatArray, G: FloatArray, normals: FloatArray, model: ContactModel) -> FloatArray | None:
    """The solver's internal force corrected to ``G x = 0`` exactly, if it then passes every test in numpy."""
    x = x - np.linalg.pinv(G, rcond=1e-12) @ (G @ x)
    lam = x.reshape(len(normals), model.n_vars)
    f, t = model.split(lam, normals)
    tol = _VERIFY_TOL * max(1.0, float(np.abs(lam).max()))
    fn_ok = bool(np.all(-np.sum(f * normals, axis=1) >= 1.0 - tol))
    in_cones = bool(np.all(model.cone_violation(f, t, normals) <= tol))
    return lam if fn_ok and in_cones and np.abs(G @ x).max() <= tol else None


def force_closure(
    points_m: FloatArray,
    normals: FloatArray,
    model: ContactModel,
    length_m: float,
    *,
    safety: float = FORCE_CLOSURE_SAFETY,
) -> ForceClosure:
    """Independent force-closure test, exact in the true cones (see the module docstring).

    The grasp is force closure iff its grasp matrix has rank 6 and an internal
    force lies strictly inside every cone. Tested: rank 6, and an internal force
    with every normal part at least 1 inside the cones of ``mu / safety`` and
    ``torsion / safety``, found as a second-order cone program (Clarabel) and
    verified in numpy. ``safety > 1`` makes "inside" strict with a margin.

    Args:
        points_m: (N, 3) contact points [m].
        normals: (N, 3) outward unit normals.
        model: contact model (its true ``mu`` and ``torsion`` are used; its own safety is not).
        length_m: characteristic length to scale moments (of G's singular values and the program's rows).
        safety: the margin, >= 1 (default :data:`FORCE_CLOSURE_SAFETY`).
    """
    points_m, normals = np.asarray(points_m, float), np.asarray(normals, float)
    sv = np.linalg.svd(grasp_matrix(points_m, normals, model, length_m), compute_uv=False)
    sigma_min = float(sv[5]) if len(sv) >= 6 else 0.0
    rank = int(np.sum(sv > 1e-9 * max(1.0, float(sv[0]))))
    if rank < 6:
        return ForceClosure(False, rank, sigma_min, f"the contact wrenches span only {rank} of 6 dimensions")
    margin = replace(model, safety=safety)
    # physical contact variables (torsions in [N m]) with the moment rows over L
    G = np.concatenate(list(model.wrench_basis(points_m, normals)), axis=1)
    G[3:] /= length_m
    # proposed a little deeper inside than verified: round-off of the solver (~1e-7 where the
    # cones are tight at its optimum) must not make a closed grasp read open
    sol = solve_conic(_closure_program(G, normals, replace(model, safety=safety * (1.0 + _PROPOSE_MARGIN))))
    lam = _verified_internal(sol.x, G, normals, margin) if sol.status in ("Solved", "AlmostSolved") else None
    if lam is not None:
        return ForceClosure(True, rank, sigma_min, "", lam)
    what = f"no internal force lies inside every cone with friction divided by {safety:g}"
    if "Infeasible" in sol.status:
        return ForceClosure(False, rank, sigma_min, f"{what} (the conic solver certifies it: {sol.status})")
    return ForceClosure(False, rank, sigma_min, f"{what} that numpy could verify (conic solver: {sol.status})")


def ferrari_canny(
    points_m: FloatArray,
    normals: FloatArray,
    model: ContactModel,
    length_m: float,
    norm: str = "L1",
    edges: int = 8,
    max_points: int = 20000,
) -> float:
    """Ferrari-Canny epsilon: the radius of the largest ball about the origin in the grasp wrench space.

    The wrench space is built from unit-normal-force primitive wrenches of the
    true (unshrunk) cones, moments divided by ``length_m``: for ``L1`` the convex
    hull of their union (the total normal force is 1), for ``Linf`` the convex hull
    of the Minkowski sum over contacts of each contact's wrenches and zero (every
    normal force between 0 and 1). Zero when
    the origin is not strictly inside (the grasp is not force closure).

    Args:
        points_m: (N, 3) contacts [m].
        normals: (N, 3) outward unit normals.
        model: contact model.
        length_m: moment scale (the object's characteristic length).
        norm: ``L1`` or ``Linf``.
        edges: pyramid edges per cone (fewer for ``Linf`` when the sum grows past ``max_points``).
        max_points: largest number of points handed to Qhull.
    """
    from scipy.spatial import ConvexHull, QhullError

    if norm not in ("L1", "Linf"):
        raise ProblemError("norm", f"expected 'L1' or 'Linf', got {norm!r}", value=norm, allowed=("L1", "Linf"))
    n = len(points_m)
    if norm == "Linf" and model.effective_kind != "frictionless":
        while edges > 3 and (len(_cone_generators(model, edges)) + 1) ** n > max_points:
            edges -= 1
    W = primitive_wrenches(points_m, normals, model, length_m, edges)
    k = W.shape[1] // n
    if norm == "L1":
        pts = W.T
    else:
        pts = np.zeros((1, 6))
        for i in range(n):
            Wi = np.vstack([np.zeros((1, 6)), W[:, i * k : (i + 1) * k].T])  # normal force in [0, 1]
            pts = (pts[:, None, :] + Wi[None, :, :]).reshape(-1, 6)
    if np.linalg.matrix_rank(pts - pts.mean(axis=0), tol=1e-10) < 6:
        return 0.0
    try:
        hull = ConvexHull(pts)
    except QhullError:
        return 0.0
    offsets = -hull.equations[:, -1]  # distance from the origin to each facet (unit normals)
    return float(max(offsets.min(), 0.0))
