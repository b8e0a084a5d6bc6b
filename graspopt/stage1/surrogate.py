"""Stage 1's global sampler: a cheap, vectorised surrogate of the least-force problem for DE."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..model.contact import ContactModel
from ..model.options import Stage1Options
from ..objects.shapes import Shape

FloatArray = NDArray[np.float64]

__all__ = ["PENALTY", "internal_guess", "surrogate"]

#: penalty weight of constraint violations in the DE surrogate (cost units ~ 1)
PENALTY = 10.0


def _least_norm(G: FloatArray) -> Callable[[FloatArray], FloatArray]:
    """``r -> G^+ r`` for a stack of grasp matrices (M, 6, K), through the 6x6 normal equations."""
    GGt = G @ G.transpose(0, 2, 1)
    GGt += 1e-10 * np.trace(GGt, axis1=1, axis2=2)[:, None, None] * np.eye(6)
    GGt_inv = np.linalg.inv(GGt)

    def lstsq(r: FloatArray) -> FloatArray:
        return np.asarray(np.einsum("mji,mj->mi", G, np.einsum("mij,mj->mi", GGt_inv, r)))

    return lstsq


def internal_guess(
    model: ContactModel,
    P: FloatArray,
    nrm: FloatArray,
    G: FloatArray | None = None,
    lstsq: Callable[[FloatArray], FloatArray] | None = None,
) -> FloatArray:
    """A guess of the internal force at unit points ``P`` (M, N, 3) with normals ``nrm``: (M, N, n_vars).

    Every contact squeezes towards the contacts' centroid; the least-norm
    correction removes the net wrench. Scaled so that its normal parts sum to
    N, as the NLP's do (zero where a normal part is not positive: no such
    internal force near the guess).
    """
    m, n, _ = P.shape
    nv = model.n_vars
    if G is None or lstsq is None:
        G = model.wrench_basis(P, nrm).transpose(0, 2, 1, 3).reshape(m, 6, n * nv)
        lstsq = _least_norm(G)
    d = P.mean(axis=1, keepdims=True) - P
    d /= np.maximum(np.linalg.norm(d, axis=2, keepdims=True), 1e-12)
    if model.effective_kind == "frictionless":
        lam0 = np.ones((m, n, 1))
    elif model.effective_kind == "hard":
        lam0 = d
    else:
        lam0 = np.concatenate([d, np.zeros((m, n, 1))], axis=2)
    lam0_flat = lam0.reshape(m, n * nv)
    lam = lam0_flat - lstsq(np.einsum("mij,mj->mi", G, lam0_flat))
    f_l, _ = model.split(lam.reshape(m, n, nv), nrm)
    fn = -np.sum(f_l * nrm, axis=2)
    ok = fn.min(axis=1) > 1e-9
    lam *= np.where(ok, n / np.maximum(fn.sum(axis=1), 1e-9), 0.0)[:, None]
    return lam.reshape(m, n, nv)


def surrogate(
    shape: Shape, model: ContactModel, w_hat: FloatArray, options: Stage1Options, u: FloatArray
) -> tuple[FloatArray, dict[str, Any]]:
    """Surrogate cost of DE members ``u`` (M, N * coord_dim) in [0, 1], and the seeds they give.

    Per member: the contacts the sampler maps ``u`` to, the least-norm forces
    that hold the (unit) external wrench ``w_hat``, plus the least squeeze along
    an internal force that puts every contact in its cone (closed form per
    cone); constraint violations add penalties.

    Returns:
        ``(cost (M,), seeds)``, seeds with keys ``P`` (M, N, 3) unit points,
        ``patches`` (M, N), ``X`` (M, N, n_vars) contact variables and ``Lam``
        (M, N, n_vars) the internal force.
    """
    n, cd, L = options.n_contacts, shape.coord_dim, shape.characteristic_length
    m = len(u)
    pts, patches = shape.sample(u.reshape(m * n, cd))
    nrm = shape.normals(pts, patches).reshape(m, n, 3)
    P = (pts / L).reshape(m, n, 3)
    nv = model.n_vars
    B = model.wrench_basis(P, nrm)  # (m, n, 6, nv)
    G = B.transpose(0, 2, 1, 3).reshape(m, 6, n * nv)
    lstsq = _least_norm(G)
    xs = -lstsq(np.broadcast_to(w_hat, (m, 6)))
    eq_res = np.linalg.norm(np.einsum("mij,mj->mi", G, xs) + w_hat, axis=1)
    lam = internal_guess(model, P, nrm, G, lstsq).reshape(m, n * nv)
    f_l, _ = model.split(lam.reshape(m, n, nv), nrm)
    fn_min = (-np.sum(f_l * nrm, axis=2)).min(axis=1)

    s = model.min_squeeze(xs.reshape(m, n, nv), lam.reshape(m, n, nv), nrm, length_m=L).max(axis=1)
    bad = ~np.isfinite(s)
    s = np.where(bad, 0.0, s)
    X = xs + s[:, None] * lam
    cost = np.sum(X * X, axis=1)
    if np.any(bad):
        f0, t0 = model.split(X.reshape(m, n, nv), nrm)
        v0 = model.cone_violation(f0, t0, nrm, length_m=L).max(axis=1)
        cost += np.where(bad, PENALTY * (1.0 + v0), 0.0)
    cost += np.where(eq_res > 1e-8, PENALTY * (1.0 + eq_res), 0.0)
    if options.stability == "force_closure":
        fl, tl = model.split(lam.reshape(m, n, nv), nrm)
        fc_v = model.cone_violation(fl, tl, nrm, length_m=L).sum(axis=1)
        cost += PENALTY * (fc_v + np.where(fn_min > 1e-9, 0.0, 1.0))
    dmin = options.min_contact_distance_m / L
    if dmin > 0:
        for i in range(n):
            for j in range(i + 1, n):
                dij = np.linalg.norm(P[:, i] - P[:, j], axis=1)
                cost += PENALTY * np.maximum(0.0, dmin - dij) / dmin
    return cost, {"P": P, "patches": patches.reshape(m, n), "X": X.reshape(m, n, nv), "Lam": lam.reshape(m, n, nv)}


# -- polish and canonical form --------------------------------------------------------
