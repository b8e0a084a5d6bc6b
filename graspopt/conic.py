"""Contact cones as a conic program for Clarabel: the convex problems at fixed contacts.

With the contacts fixed, what the fingers can apply is a product of
second-order cones (and half-lines), so the force problems graspopt poses at
fixed contacts are second-order cone programs, solved here by Clarabel, an
interior-point conic solver that certifies optimality or infeasibility.

Contact variables follow :meth:`ContactModel.wrench_basis`: ``f_n``
(frictionless), ``f`` (hard), ``(f, t)`` (soft), per contact, side by side.
Clarabel's form is ``min 1/2 x'Px + q'x  s.t.  A x + s = b,  s in K``; this
module builds the cone rows ``A x + s = 0, s in K`` of the shrunk cones.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import clarabel
import numpy as np
from numpy.typing import NDArray

from .model.contact import ContactModel
from .rotations import cross

FloatArray = NDArray[np.float64]

__all__ = ["ConeRows", "ConicProgram", "cone_rows", "floor_rows", "solve_conic", "tangent_basis"]


def tangent_basis(n: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Two unit vectors that complete the unit normal ``n`` to an orthonormal frame."""
    a = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    t1 = cross(n, a)
    t1 /= np.linalg.norm(t1)
    return t1, cross(n, t1)


@dataclass
class ConeRows:
    """Cone constraints ``A x + s = 0, s in K`` over the contact variables.

    Attributes:
        A: the rows (dense, one block of columns per contact).
        cones: Clarabel cone types, in row order.
        owner: per cone, the contact it belongs to and what it is (``friction`` or ``torsion``).
    """

    A: FloatArray
    cones: list[Any]
    owner: list[tuple[int, str]] = field(default_factory=list)


def cone_rows(model: ContactModel, normals: FloatArray) -> ConeRows:
    """The shrunk cones of every contact (``mu/safety``, ``torsion/safety``), in [N] and [N m]."""
    n, nv = len(normals), model.n_vars
    kind, mu, gam = model.effective_kind, model.mu_eff, model.torsion_eff_m
    rows: list[FloatArray] = []
    cones: list[Any] = []
    owner: list[tuple[int, str]] = []

    def block(i: int, *r: FloatArray) -> None:
        for v in r:
            row = np.zeros(n * nv)
            row[i * nv : (i + 1) * nv] = v
            rows.append(row)

    for i, nrm in enumerate(normals):
        if kind == "frictionless":  # s = f_n >= 0
            block(i, np.array([-1.0]))
            cones.append(clarabel.NonnegativeConeT(1))
            owner.append((i, "friction"))
            continue
        t1, t2 = tangent_basis(nrm)
        pad = [0.0] if kind == "soft" else []
        fn_row = np.array([*(mu * nrm), *pad])  # s0 = -(row . x) = mu f_n
        if kind == "soft" and model.limit_surface == "elliptic":  # (f_n, f_t / mu, t / gam) in SOC(4)
            block(i, np.array([*nrm, 0.0]), np.array([*(-t1 / mu), 0.0]), np.array([*(-t2 / mu), 0.0]))
            block(i, np.array([0.0, 0.0, 0.0, -1.0 / gam]))
            cones.append(clarabel.SecondOrderConeT(4))
            owner.append((i, "friction"))
            continue
        block(i, fn_row, np.array([*(-t1), *pad]), np.array([*(-t2), *pad]))  # (mu f_n, f_t) in SOC(3)
        cones.append(clarabel.SecondOrderConeT(3))
        owner.append((i, "friction"))
        if kind == "soft":  # gam f_n -+ t >= 0
            block(i, np.array([*(gam * nrm), 1.0]), np.array([*(gam * nrm), -1.0]))
            cones.append(clarabel.NonnegativeConeT(2))
            owner.append((i, "torsion"))
    return ConeRows(np.array(rows), cones, owner)


@dataclass
class ConicProgram:
    """A conic program in Clarabel's form; see the module docstring.

    Attributes:
        P: quadratic cost (dense, symmetric), or None.
        q: linear cost.
        A: constraint rows.
        b: right-hand sides.
        cones: cone types in row order.
    """

    P: FloatArray | None
    q: FloatArray
    A: FloatArray
    b: FloatArray
    cones: list[Any]


@dataclass(frozen=True)
class ConicSolution:
    """Clarabel's answer.

    Attributes:
        status: Clarabel's status (``Solved``, ``AlmostSolved``, ``PrimalInfeasible``, ...).
        x: primal variables.
        z: dual variables, one per row.
        s: slacks, one per row.
        tol: the gap and feasibility tolerance the answer was asked for.
    """

    status: str
    x: FloatArray
    z: FloatArray
    s: FloatArray
    tol: float = 0.0

    @property
    def solved(self) -> bool:
        """An optimum: to ``tol`` (``Solved``) or to Clarabel's reduced tolerances (``AlmostSolved``)."""
        return self.status in ("Solved", "AlmostSolved")

    @property
    def primal_infeasible(self) -> bool:
        """Clarabel certified that no point meets the constraints."""
        return self.status in ("PrimalInfeasible", "AlmostPrimalInfeasible")

    @property
    def dual_infeasible(self) -> bool:
        """Clarabel certified a ray along which the cost decreases without bound (the problem is unbounded)."""
        return self.status in ("DualInfeasible", "AlmostDualInfeasible")


#: Clarabel statuses that are numerical stalls, not answers: worth a retry at a looser tolerance
_STALLS = ("AlmostSolved", "MaxIterations", "InsufficientProgress", "NumericalError")


def _csc(M: FloatArray) -> Any:
    """A dense matrix's nonzeros as a scipy CSC matrix, built from its index arrays (a third of scipy's own cost)."""
    import scipy.sparse as sp  # imported on first use: about 0.2 s

    nz = M.T != 0
    cols, rows = np.nonzero(nz)  # column by column, rows ascending
    indptr = np.concatenate([[0], np.cumsum(nz.sum(axis=1))])
    return sp.csc_matrix((M.T[cols, rows], rows, indptr), shape=M.shape)


def _clarabel(prog: ConicProgram, tol: float, max_iter: int) -> ConicSolution:
    nx = prog.A.shape[1]
    P = _csc(np.triu(prog.P) if prog.P is not None else np.zeros((nx, nx)))
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = tol
    settings.max_iter = max_iter
    sol = clarabel.DefaultSolver(P, prog.q, _csc(np.asarray(prog.A, float)), prog.b, prog.cones, settings).solve()
    x, z, s = (np.asarray(v, float) for v in (sol.x, sol.z, sol.s))
    return ConicSolution(str(sol.status), x, z, s, tol)


def solve_conic(prog: ConicProgram, tol: float = 1e-9, max_iter: int = 200) -> ConicSolution:
    """Solve with Clarabel at a tight tolerance (these are small programs).

    Near the optimum, a gap of 1e-10 can stall on round-off (Clarabel then
    answers ``AlmostSolved``, met only at its reduced tolerances, about 5e-5); a
    stall is retried at ``100 tol`` and the better of the two answers kept.
    Infeasibility certificates keep Clarabel's own tolerances.
    """
    first = _clarabel(prog, tol, max_iter)
    if first.status not in _STALLS:
        return first
    second = _clarabel(prog, 100 * tol, max_iter)
    return second if second.status == "Solved" or not first.solved else first


def floor_rows(model: ContactModel, normals: FloatArray) -> FloatArray:
    """``F`` (N x m): ``F x = -f_n`` per contact (the squeeze margin is ``-F x >= min_normal``)."""
    n, nv = len(normals), model.n_vars
    F = np.zeros((n, n * nv))
    for i, nrm in enumerate(normals):
        if model.effective_kind == "frictionless":  # the variable is f_n itself
            F[i, i * nv] = -1.0
        else:
            F[i, i * nv : i * nv + 3] = nrm
    return F
