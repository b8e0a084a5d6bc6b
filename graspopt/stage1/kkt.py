"""The fixed-contact force problem's exact optimum: Newton's method on its KKT conditions at the active set.

An interior-point solver stops at a duality gap of ~1e-10, which fixes the
forces only to ~1e-5 of their size: the objective is quadratic, so its error is
the square of theirs. From such an answer the active set is plain: the contacts
left unloaded (at the apex of their cones) and the cone pieces each loaded
contact lies on. There the KKT conditions are smooth equations, and a few
Newton steps solve them to round-off. The result is kept only if it is a KKT
point of the whole problem: multipliers of the right sign, every other piece
satisfied, and each unloaded contact's condition on the equilibrium multiplier
(its dual cone, in closed form, :func:`dual_cone_margin`).

All in unit coordinates: variables ``x_i`` per contact (of
:meth:`ContactModel.wrench_basis`), objective ``sum ||x_i||^2``, equilibrium
``sum B_i x_i + w = 0``, cones as pieces ``||M x|| <= a . x`` or ``a . x >= 0``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..conic import tangent_basis
from ..model.contact import ContactModel

FloatArray = NDArray[np.float64]

__all__ = ["Piece", "cone_pieces", "dual_cone_margin", "refine"]

#: a cone piece is active at a loaded contact when its slack is below this share of the contact's variables
ACTIVE_SHARE = 1e-6
#: Newton stops when the KKT residual is below this (relative to the objective's gradient)
NEWTON_TOL = 1e-13
#: tolerance of the acceptance tests, relative to the objective's gradient
ACCEPT_TOL = 1e-9


@dataclass(frozen=True)
class Piece:
    """One piece of a contact's cone: ``||M x|| <= a . x`` (second-order), or ``a . x >= 0`` when ``M`` is None."""

    a: FloatArray
    M: FloatArray | None = None

    def slack(self, x: FloatArray) -> float:
        return float(self.a @ x - (0.0 if self.M is None else np.linalg.norm(self.M @ x)))

    def gradient(self, x: FloatArray) -> FloatArray:
        if self.M is None:
            return self.a
        Mx = self.M @ x
        return np.asarray(self.a - self.M.T @ Mx / max(float(np.linalg.norm(Mx)), 1e-300))

    def hessian(self, x: FloatArray) -> FloatArray:
        if self.M is None:
            return np.zeros((len(x), len(x)))
        Mx = self.M @ x
        r = max(float(np.linalg.norm(Mx)), 1e-300)
        u = self.M.T @ Mx
        return np.asarray(-(self.M.T @ self.M) / r + np.outer(u, u) / r**3)


def cone_pieces(unit: ContactModel, normal: FloatArray) -> list[Piece]:
    """A contact's shrunk cone as pieces (``unit``: torsions in the units of the torsion variable)."""
    kind, mu, gam = unit.effective_kind, unit.mu_eff, unit.torsion_eff_m
    if kind == "frictionless":
        return [Piece(np.array([1.0]))]
    t1, t2 = tangent_basis(normal)
    pad = [0.0] if kind == "soft" else []
    a = np.array([*(-normal), *pad])
    if kind == "soft" and unit.limit_surface == "elliptic":
        M = np.array([[*(t1 / mu), 0.0], [*(t2 / mu), 0.0], [0.0, 0.0, 0.0, 1.0 / gam]])
        return [Piece(a, M)]
    pieces = [Piece(mu * a, np.array([[*t1, *pad], [*t2, *pad]]))]
    if kind == "soft":
        pieces += [Piece(np.array([*(-gam * normal), -1.0])), Piece(np.array([*(-gam * normal), 1.0]))]
    return pieces


def dual_cone_margin(unit: ContactModel, normals: FloatArray, c: FloatArray) -> FloatArray:
    """``min c . x`` over each contact's cone with unit normal part: >= 0 iff ``c`` lies in the dual cone.

    Args:
        unit: the contact model (torsions in the units of ``c``'s last component).
        normals: (N, 3) outward unit normals.
        c: (N, n_vars) one linear functional of the contact variables per contact.
    """
    kind, mu, gam = unit.effective_kind, unit.mu_eff, unit.torsion_eff_m
    if kind == "frictionless":
        return np.asarray(c[:, 0])
    cf = c[:, :3]
    cn = -np.sum(cf * normals, axis=1)
    ct = np.linalg.norm(cf + cn[:, None] * normals, axis=1)
    if kind == "hard":
        return np.asarray(cn - mu * ct)
    if unit.limit_surface == "elliptic":
        return np.asarray(cn - np.hypot(mu * ct, gam * c[:, 3]))
    return np.asarray(cn - mu * ct - gam * np.abs(c[:, 3]))


@dataclass
class _ActiveSet:
    """The KKT equations of one active set: loaded contacts, their active pieces."""

    B: list[FloatArray]  # (6, nv) per loaded contact
    pieces: list[list[Piece]]  # active pieces per loaded contact
    w: FloatArray

    def residual(self, x: FloatArray, y: FloatArray, lam: FloatArray) -> tuple[FloatArray, FloatArray]:
        """``(F, J)``: the equations (stationarity, equilibrium, active pieces) and their Jacobian."""
        m, nv = x.shape
        nx, k = m * nv, len(lam)
        F = np.zeros(nx + 6 + k)
        J = np.zeros((nx + 6 + k, nx + 6 + k))
        F[nx : nx + 6] = sum(B @ xi for B, xi in zip(self.B, x, strict=True)) + self.w
        j = 0
        for i, (B, pcs) in enumerate(zip(self.B, self.pieces, strict=True)):
            r = slice(i * nv, (i + 1) * nv)
            F[r] = 2.0 * x[i] + B.T @ y
            J[r, r] = 2.0 * np.eye(nv)
            J[r, nx : nx + 6] = B.T
            J[nx : nx + 6, r] = B
            for pc in pcs:
                g = pc.gradient(x[i])
                F[r] -= lam[j] * g
                J[r, r] -= lam[j] * pc.hessian(x[i])
                J[r, nx + 6 + j] = -g
                J[nx + 6 + j, r] = g
                F[nx + 6 + j] = pc.slack(x[i])
                j += 1
        return F, J


def _multipliers(act: _ActiveSet, x: FloatArray, y: FloatArray) -> FloatArray:
    """Least-squares multipliers of the active pieces at ``(x, y)``."""
    nv = x.shape[1]
    cols = [(i, pc.gradient(x[i])) for i, pcs in enumerate(act.pieces) for pc in pcs]
    if not cols:
        return np.zeros(0)
    A = np.zeros((len(x) * nv, len(cols)))
    for j, (i, g) in enumerate(cols):
        A[i * nv : (i + 1) * nv, j] = g
    rhs = np.concatenate([2.0 * x[i] + act.B[i].T @ y for i in range(len(x))])
    return np.asarray(np.linalg.lstsq(A, rhs, rcond=None)[0])


def _newton(act: _ActiveSet, x: FloatArray, y: FloatArray, scale: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    lam = _multipliers(act, x, y)
    m, nv = x.shape
    for _ in range(8):
        F, J = act.residual(x, y, lam)
        if np.linalg.norm(F) <= NEWTON_TOL * scale:
            break
        step = np.linalg.lstsq(J, -F, rcond=None)[0]
        x = x + step[: m * nv].reshape(m, nv)
        y = y + step[m * nv : m * nv + 6]
        lam = lam + step[m * nv + 6 :]
    return x, y, lam


def refine(
    unit: ContactModel, B: FloatArray, normals: FloatArray, w: FloatArray, x: FloatArray, y: FloatArray
) -> tuple[FloatArray, FloatArray] | None:
    """The exact KKT point near a conic solver's answer ``(x, y)``, or None when Newton does not verify one.

    Args:
        unit: the contact model in unit coordinates (torsion coefficient over L).
        B: (N, 6, n_vars) the contacts' wrench bases (unit coordinates).
        normals: (N, 3) outward unit normals.
        w: (6,) the external wrench (unit coordinates).
        x: (N, n_vars) the solver's contact variables; exactly zero rows are the unloaded contacts.
        y: (6,) the solver's multiplier of the equilibrium rows (``2 x + B' y`` lies in the dual cones).

    Returns:
        ``(x, y)`` satisfying the KKT conditions to round-off, or None.
    """
    loaded = np.flatnonzero(np.any(x != 0.0, axis=1))
    if len(loaded) == 0:
        return None
    scale = 2.0 * float(np.abs(x).max()) + 1e-300
    pieces = []
    for i in loaded:
        size = float(np.linalg.norm(x[i]))
        pieces.append([pc for pc in cone_pieces(unit, normals[i]) if pc.slack(x[i]) <= ACTIVE_SHARE * size])
    act = _ActiveSet([B[i] for i in loaded], pieces, w)
    xl, y_new, lam = _newton(act, x[loaded].copy(), y.copy(), scale)
    F, _ = act.residual(xl, y_new, lam)
    out = np.zeros_like(x)
    out[loaded] = xl
    if not _is_kkt_point(unit, B, normals, out, y_new, lam, float(np.linalg.norm(F)), scale):
        return None
    return out, y_new


def _is_kkt_point(
    unit: ContactModel,
    B: FloatArray,
    normals: FloatArray,
    x: FloatArray,
    y: FloatArray,
    lam: FloatArray,
    residual: float,
    scale: float,
) -> bool:
    """The KKT conditions of the whole problem at ``(x, y, lam)``, to :data:`ACCEPT_TOL`."""
    if not (np.isfinite(residual) and residual <= ACCEPT_TOL * scale and np.all(lam >= -ACCEPT_TOL * scale)):
        return False
    xmax = float(np.abs(x).max())
    for i in range(len(x)):
        if any(pc.slack(x[i]) < -ACCEPT_TOL * xmax for pc in cone_pieces(unit, normals[i])):
            return False
    unloaded = np.flatnonzero(~np.any(x != 0.0, axis=1))
    if len(unloaded):
        c = np.einsum("kij,i->kj", B[unloaded], y)
        if dual_cone_margin(unit, normals[unloaded], c).min() < -ACCEPT_TOL * scale:
            return False
    return True
