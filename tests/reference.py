"""Independent reference solutions (cvxpy + Clarabel), for the tests only."""

from __future__ import annotations

import cvxpy as cp
import numpy as np

from graspopt import ContactModel


def convex_forces(
    points: np.ndarray, normals: np.ndarray, model: ContactModel, w_ext: np.ndarray, L: float
) -> tuple[np.ndarray, np.ndarray, float]:
    """The fixed-contact least-force problem as an SOCP, solved by Clarabel.

    min sum ||f_i||^2 + (t_i/L)^2  s.t. equilibrium, ||f_t|| <= mu' f_n, |t| <= gamma' f_n.

    Returns:
        forces (N, 3), torsions (N,), objective.
    """
    n = len(points)
    f = cp.Variable((n, 3))
    t = cp.Variable(n)
    kind = model.effective_kind
    mu, gam = model.mu_eff, model.torsion_eff_m
    cons = []
    force_sum = 0
    moment_sum = 0
    for i in range(n):
        ni = normals[i]
        fn = -ni @ f[i]
        ft = f[i] + fn * ni
        cons.append(fn >= 0)
        if kind == "frictionless":
            cons.append(ft == 0)
        else:
            if kind == "soft" and model.limit_surface == "elliptic":
                cons.append(cp.SOC(fn, cp.hstack([ft / mu, cp.reshape(t[i] / gam, (1,), order="C")])))
            else:
                cons.append(cp.SOC(mu * fn, ft))
        if kind == "soft":
            if model.limit_surface == "decoupled":
                cons += [t[i] <= gam * fn, -t[i] <= gam * fn]
        else:
            cons.append(t[i] == 0)
        force_sum = force_sum + f[i]
        moment_sum = (
            moment_sum
            + cp.hstack(
                [
                    points[i, 1] * f[i, 2] - points[i, 2] * f[i, 1],
                    points[i, 2] * f[i, 0] - points[i, 0] * f[i, 2],
                    points[i, 0] * f[i, 1] - points[i, 1] * f[i, 0],
                ]
            )
            + t[i] * ni
        )
    cons += [force_sum + w_ext[:3] == 0, moment_sum + w_ext[3:] == 0]
    prob = cp.Problem(cp.Minimize(cp.sum_squares(f) + cp.sum_squares(t / L)), cons)
    for tol in (1e-11, 1e-10, 1e-9):  # as tight as Clarabel certifies
        prob.solve(solver=cp.CLARABEL, tol_gap_abs=tol, tol_gap_rel=tol, tol_feas=tol, max_iter=500)
        if prob.status == cp.OPTIMAL:
            break
    assert prob.status == cp.OPTIMAL, prob.status
    return np.asarray(f.value), np.asarray(t.value), float(prob.value)
