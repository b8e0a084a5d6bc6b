"""Grasp quality: force closure, Ferrari-Canny epsilon, cone margins.

Everything here is independent of the synthesis constraints: cones are
discretised into their edge generators (inscribed polyhedral cones, so every
test is conservative) and the questions are answered by linear programs
(scipy's HiGHS) and convex hulls (scipy's Qhull).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import linprog

from ..errors import ProblemError
from ..model.contact import ContactModel

FloatArray = NDArray[np.float64]

__all__ = ["ForceClosure", "ferrari_canny", "force_closure", "grasp_matrix", "primitive_wrenches"]


def _tangent_basis(n: FloatArray) -> tuple[FloatArray, FloatArray]:
    a = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    t1 = np.cross(n, a)
    t1 /= np.linalg.norm(t1)
    return t1, np.cross(n, t1)


def grasp_matrix(points_m: FloatArray, normals: FloatArray, model: ContactModel, length_m: float = 1.0) -> FloatArray:
    """The grasp matrix G (6 x N n_vars): object wrench = G @ contact variables.

    Moments are divided by ``length_m`` (torque units of [N] when ``length_m``
    is the object's characteristic length) so that G's singular values compare.
    """
    B = model.wrench_basis(np.asarray(points_m) / length_m, np.asarray(normals))
    return np.concatenate(list(B), axis=1)


def primitive_wrenches(
    points_m: FloatArray, normals: FloatArray, model: ContactModel, length_m: float, edges: int = 8
) -> FloatArray:
    """Edge generators of every contact's (true, unshrunk) wrench cone.

    Each contact's cone is replaced by the inscribed pyramid with ``edges``
    edges of unit normal force; a soft contact's edges carry a torsion of
    ``+-torsion`` each. Moments are divided by ``length_m``.

    Returns:
        (6, K) wrenches on the object, forces in [N] per unit normal force.
    """
    cols = []
    kind = model.effective_kind
    for p, n in zip(np.asarray(points_m, float), np.asarray(normals, float), strict=True):
        if kind == "frictionless":
            fs = [-n]
        else:
            t1, t2 = _tangent_basis(n)
            ang = 2.0 * math.pi * np.arange(edges) / edges
            fs = [-n + model.mu * (math.cos(a) * t1 + math.sin(a) * t2) for a in ang]
        for f in fs:
            m = np.cross(p, f)
            if kind == "soft":
                for s in (1.0, -1.0):
                    cols.append(np.concatenate([f, (m + s * model.torsion_m * n) / length_m]))
            else:
                cols.append(np.concatenate([f, m / length_m]))
    return np.array(cols).T


@dataclass(frozen=True)
class ForceClosure:
    """The answer of :func:`force_closure`.

    Attributes:
        closed: the contacts positively span every wrench.
        rank: rank of the primitive wrench matrix (6 needed).
        sigma_min: smallest singular value of G (moments over L).
        reason: why not, when not closed.
    """

    closed: bool
    rank: int
    sigma_min: float
    reason: str


def force_closure(
    points_m: FloatArray, normals: FloatArray, model: ContactModel, length_m: float, edges: int = 8
) -> ForceClosure:
    """Independent force-closure test.

    The grasp is force closure iff the primitive wrenches ``W`` (edge
    generators of the inscribed friction pyramids) positively span R^6: ``W`` has
    rank 6 and ``W a = 0`` has a solution with every ``a >= 1`` (an internal
    force strictly inside every cone). Solved as a linear program.

    Args:
        points_m: (N, 3) contact points [m].
        normals: (N, 3) outward unit normals.
        model: contact model (its true ``mu`` and ``torsion`` are used).
        length_m: characteristic length to scale moments.
        edges: pyramid edges per cone.
    """
    W = primitive_wrenches(points_m, normals, model, length_m, edges)
    G = grasp_matrix(points_m, normals, model, length_m)
    sv = np.linalg.svd(G, compute_uv=False)
    sigma_min = float(sv[5]) if len(sv) >= 6 else 0.0
    rank = int(np.linalg.matrix_rank(W, tol=1e-9 * max(1.0, float(np.abs(W).max()))))
    if rank < 6:
        return ForceClosure(False, rank, sigma_min, f"the contact wrenches span only {rank} of 6 dimensions")
    k = W.shape[1]
    res = linprog(np.ones(k), A_eq=W, b_eq=np.zeros(6), bounds=[(1.0, None)] * k, method="highs")
    if res.status == 0:
        return ForceClosure(True, rank, sigma_min, "")
    return ForceClosure(False, rank, sigma_min, "no internal force lies strictly inside every friction cone")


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
    per = 2 if model.effective_kind == "soft" else 1
    if norm == "Linf" and model.effective_kind != "frictionless":
        while edges > 3 and (edges * per + 1) ** n > max_points:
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
