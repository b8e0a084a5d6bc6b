"""The force problem at fixed contacts: a convex SOCP, solved exactly by Clarabel.

With the contacts fixed, stage 1's problem in the forces alone is

    minimise    sum_i ||f_i||^2 + (t_i / L)^2
    subject to  sum_i B_i x_i + w = 0       (equilibrium)
                x_i in K_i                  (the shrunk cones of the contact model)
                -n_i . f_i >= f_min         (the squeeze margin, ``[solve] min_normal_force``)

a second-order cone program: Clarabel (through :mod:`graspopt.conic`) certifies
its optimum or its infeasibility. Stage 1 returns these forces, so they are the
exact optimum at the contacts it returns, not IPOPT's approximation of them
(whose polar cone variables are free, so barely determined, at unloaded
contacts). The program is posed in unit coordinates: forces over a force scale
``F_s``, torsions over ``F_s L`` and moments over ``L``.
"""

from __future__ import annotations

from dataclasses import dataclass

import clarabel
import numpy as np
from numpy.typing import NDArray

from ..conic import ConeRows, ConicProgram, cone_rows, floor_rows, solve_conic
from ..model.contact import ContactModel
from .kkt import dual_cone_margin, refine

FloatArray = NDArray[np.float64]

__all__ = ["FORCE_STATUSES", "MIN_FORCE_SCALE_N", "ForceOptimum", "force_scale", "least_forces"]

#: what :attr:`ForceOptimum.status` can be
FORCE_STATUSES = ("optimal", "infeasible", "unsolved")
#: Clarabel's gap and feasibility tolerance for the force problem (unit coordinates)
CONIC_TOL = 1e-10
#: contacts carrying at most this share of the most loaded one's wrench are tried unloaded
APEX_SHARE = 1e-3
#: tolerance of the dual-cone condition of an unloaded contact, relative to the objective's gradient
DUAL_TOL = 1e-9


#: stage 1's least force unit [N]: a load below it (even 1e-300 N) is posed in this unit, where IPOPT's
#: arithmetic does not underflow (in units of 1e-6 N, 1e-200 N of load ended every start Restoration_Failed)
MIN_FORCE_SCALE_N = 1e-200


def _size(v: FloatArray) -> float:
    """The Euclidean norm, without underflow (a vector of 1e-200 components is not 0)."""
    size = float(np.linalg.norm(v))
    big = float(np.abs(v).max(initial=0.0))
    return size if size >= big else big * float(np.linalg.norm(v / big))


def force_scale(w: FloatArray, L: float, min_normal_N: float = 0.0, least_N: float = 1e-6) -> float:
    """The force unit of the optimisers' problems [N]: the external wrench's size (moments over L), or the squeeze.

    Args:
        w: ``[F; M]`` the external wrench.
        L: the object's characteristic length [m].
        min_normal_N: the squeeze margin, which counts: 1e7 N of squeeze on a 10 N load is posed in
            units of 1e7 N, not as a floor of 1e6 units (which Clarabel read as infeasible).
        least_N: the unit of a load smaller than it (stage 1: :data:`MIN_FORCE_SCALE_N`).
    """
    w = np.asarray(w, float)
    return max(_size(w[:3]), _size(w[3:]) / L, float(min_normal_N), least_N)


@dataclass(frozen=True)
class ForceOptimum:
    """The least forces at fixed contacts.

    Attributes:
        status: ``optimal`` (Clarabel certified the optimum), ``infeasible``
            (Clarabel certified that no forces in the cones hold the wrench at
            these contacts) or ``unsolved`` (neither: a numerical failure).
        solver_status: Clarabel's own status (``Solved``, ``PrimalInfeasible``, ...).
        forces_N: (N, 3) the optimal forces on the object [N] (``optimal`` only, else NaN).
        torsions_Nm: (N,) the optimal torsions [N m].
        multiplier: (6,) the multiplier ``y`` of the equilibrium rows ``sum f + F = 0`` [N] and
            ``sum p x f + t n + M = 0`` [N/m], the KKT certificate: ``z_i = 2 D x_i + B_i' y`` (``x_i``
            the contact variables, ``B_i`` their wrench basis, ``D = diag(1, 1, 1, 1/L^2)``) lies in
            the dual cone of contact i and is orthogonal to ``x_i``; ``-y`` is the gradient of the
            optimal objective with respect to the held wrench.
        refined: the optimum was solved to round-off by Newton's method on its KKT conditions
            (:mod:`graspopt.stage1.kkt`); False: Clarabel's answer, to its tolerance (~1e-5 of the forces).
    """

    status: str
    solver_status: str
    forces_N: FloatArray
    torsions_Nm: FloatArray
    multiplier: FloatArray
    refined: bool = False

    @property
    def optimal(self) -> bool:
        return self.status == "optimal"


def least_forces(
    model: ContactModel,
    points_m: FloatArray,
    normals: FloatArray,
    w_ext: FloatArray,
    length_m: float,
    min_normal_N: float = 0.0,
    also_normals: FloatArray | None = None,
) -> ForceOptimum:
    """Solve the force problem at fixed contacts (see the module docstring).

    Where some contacts carry (almost) nothing, the optimum usually leaves them
    unloaded, at the apex of their cones, which an interior-point solver
    approaches only as the square root of its tolerance (~1e-5 of the load):
    the problem is solved again without them, and their zero loads are kept
    when the KKT conditions of the full problem hold at the result (their cone
    condition on the equilibrium multiplier, in closed form). The optimum is
    returned in exact equilibrium: the loaded contacts' forces get the
    least-norm correction of their residual (~1e-10 of the forces).

    Args:
        model: the contact model (its shrunk cones are used).
        points_m: (N, 3) contact points [m].
        normals: (N, 3) outward unit normals.
        w_ext: ``[F; M]`` the external wrench on the object at its COM.
        length_m: the object's characteristic length L (scales the torsions in the objective).
        min_normal_N: the squeeze margin: every contact's normal force at least this [N]. With a
            margin no contact is unloaded and the KKT polish (which knows only the cones) is not
            used: the forces are Clarabel's, to its tolerance, in exact equilibrium.
        also_normals: (N, 3) per contact a second outward normal whose cone its force must lie in too
            (a flat fingertip face pressed tilted on an edge of the object: the face's normal); rows equal
            to ``normals`` add nothing. With second cones the KKT polish is not used either.
    """
    L = float(length_m)
    F_s = force_scale(w_ext, L, min_normal_N, MIN_FORCE_SCALE_N)
    n, nv = len(points_m), model.n_vars
    P_hat, N = np.asarray(points_m, float) / L, np.asarray(normals, float)
    w_hat = np.concatenate([w_ext[:3] / F_s, w_ext[3:] / (F_s * L)])
    unit = model.in_units_of(L)
    floor = float(min_normal_N) / F_s
    extra = _second_cones(unit, N, also_normals)
    sol = solve_conic(_unit_program(unit, P_hat, N, w_hat, floor, extra), tol=CONIC_TOL)
    nan_f, nan_t, nan_y = np.full((n, 3), np.nan), np.full(n, np.nan), np.full(6, np.nan)
    if sol.primal_infeasible:
        return ForceOptimum("infeasible", sol.status, nan_f, nan_t, nan_y)
    if not sol.solved or not np.all(np.isfinite(sol.x)):
        return ForceOptimum("unsolved", sol.status, nan_f, nan_t, nan_y)
    if floor > 0.0 or extra is not None:
        x, y, exact = sol.x.reshape(n, nv).copy(), sol.z[:6], None
    else:
        x, y = _without_unloaded(unit, P_hat, N, w_hat, sol.x.reshape(n, nv), sol.z[:6])
        exact = refine(unit, unit.wrench_basis(P_hat, N), N, w_hat, x, y)
    if exact is not None:
        x, y = exact
    x[:, :3] *= F_s
    if nv == 4:
        x[:, 3] *= F_s * L
    f, t = _in_equilibrium(model, np.asarray(points_m, float), N, w_ext, x)
    multiplier = np.concatenate([y[:3] * F_s, y[3:] * F_s / L])
    return ForceOptimum("optimal", sol.status, f, t, multiplier, exact is not None)


def _second_cones(unit: ContactModel, normals: FloatArray, also: FloatArray | None) -> ConeRows | None:
    """The cone rows about ``also`` of the contacts whose second normal differs from their own; None if none.

    A frictionless contact's variable is its push along its own normal: a second normal gives it no rows.
    """
    if also is None or unit.effective_kind == "frictionless":
        return None
    differ = np.linalg.norm(np.asarray(also, float) - normals, axis=1) > 1e-12
    if not differ.any():
        return None
    rows = cone_rows(unit, np.where(differ[:, None], also, normals))
    per_cone = [k for k, (i, _) in enumerate(rows.owner) if differ[i]]
    sizes = [int(c.dim) for c in rows.cones]
    starts = np.concatenate([[0], np.cumsum(sizes)])
    picked = np.concatenate([np.arange(starts[k], starts[k + 1]) for k in per_cone])
    return ConeRows(rows.A[picked], [rows.cones[k] for k in per_cone], [rows.owner[k] for k in per_cone])


def _unit_program(
    unit: ContactModel,
    points_hat: FloatArray,
    normals: FloatArray,
    w_hat: FloatArray,
    floor: float = 0.0,
    extra: ConeRows | None = None,
) -> ConicProgram:
    """The SOCP in unit coordinates (``unit``: the model with its torsion coefficient over L).

    ``floor > 0`` adds ``f_n,i = -n_i . f_i >= floor`` for every contact (unit forces); ``extra`` more cone
    rows (:func:`_second_cones`).
    """
    n, nv = len(points_hat), unit.n_vars
    G = np.concatenate(list(unit.wrench_basis(points_hat, normals)), axis=1)
    rows = cone_rows(unit, normals)
    if extra is not None:
        rows = ConeRows(np.vstack([rows.A, extra.A]), [*rows.cones, *extra.cones], [*rows.owner, *extra.owner])
    A, b, cones = [G, rows.A], [-w_hat, np.zeros(len(rows.A))], [clarabel.ZeroConeT(6), *rows.cones]
    if floor > 0.0:  # s = -n . f - floor >= 0, i.e. A = n (on f), b = -floor
        A.append(floor_rows(unit, normals))
        b.append(np.full(n, -floor))
        cones.append(clarabel.NonnegativeConeT(n))
    return ConicProgram(2.0 * np.eye(n * nv), np.zeros(n * nv), np.vstack(A), np.concatenate(b), cones)


def _without_unloaded(
    unit: ContactModel, P_hat: FloatArray, N: FloatArray, w_hat: FloatArray, x: FloatArray, y: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Contacts that carry almost nothing set to exactly nothing, where that is the optimum (unit coordinates)."""
    size = np.linalg.norm(x, axis=1)
    small = size <= APEX_SHARE * size.max()
    if not small.any():
        return x.copy(), y
    keep = ~small
    sol = solve_conic(_unit_program(unit, P_hat[keep], N[keep], w_hat), tol=CONIC_TOL)
    if not sol.solved or not np.all(np.isfinite(sol.x)):
        return x.copy(), y
    y_red = sol.z[:6]
    B = unit.wrench_basis(P_hat[small], N[small])  # (k, 6, n_vars)
    c = np.einsum("kij,i->kj", B, y_red)
    scale = 2.0 * float(np.abs(sol.x).max(initial=0.0)) + 1e-12  # the size of the objective's gradient
    if dual_cone_margin(unit, N[small], c).min() < -DUAL_TOL * scale:
        return x.copy(), y
    out = np.zeros_like(x)
    out[keep] = sol.x.reshape(-1, x.shape[1])
    return out, y_red


def _in_equilibrium(
    model: ContactModel, points_m: FloatArray, N: FloatArray, w_ext: FloatArray, x: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """The least-norm correction of the loaded contacts' variables to exact equilibrium; (forces, torsions)."""
    n, nv = x.shape
    loaded = np.repeat(np.any(x != 0.0, axis=1), nv)
    G = np.concatenate(list(model.wrench_basis(points_m, N)), axis=1)
    xv = x.ravel().copy()
    Gl = G[:, loaded]
    xv[loaded] -= np.linalg.pinv(Gl, rcond=1e-12) @ (G @ xv + w_ext)
    return model.split(xv.reshape(n, nv), N)
