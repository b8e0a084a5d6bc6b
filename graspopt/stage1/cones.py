"""The contact models' cones in CasADi, as the optimisers pose them.

The applied forces use the polar form ``f = f_n (-n + mu v)``, ``v . n = 0``,
``||v||^2 <= 1`` (torsion ``t = gamma f_n tau``, ``|tau| <= 1``, or
``||v||^2 + tau^2 <= 1`` for the elliptic limit surface): the exact cone, regular
at its apex, where a least-force optimum often leaves a contact unloaded and the
squared form loses its constraint qualification (IPOPT then stops with cone
errors of ``sqrt(tol)`` ~ 1e-5 N). The internal forces of the force-closure
test use the squared form ``mu^2 f_n^2 - ||f_t||^2 >= 0`` (their normal parts
are at least 5 % of their mean, away from the apex), with the coefficients of
:func:`closure_coefficients`. See :mod:`graspopt.model.contact` for the
models themselves.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from ..model.contact import ContactModel

FloatArray = NDArray[np.float64]

__all__ = [
    "CLOSURE_SAFETY",
    "casadi_cone",
    "casadi_polar",
    "casadi_wrench",
    "closure_coefficients",
    "n_polar",
    "to_polar",
]

#: the internal force of the NLP's force-closure condition lies in the cones of mu / max(safety, 1.01)
CLOSURE_SAFETY = 1.01

#: one constraint: (expression, lower bound, upper bound)
Constraint = tuple[ca.SX, float, float]


def casadi_wrench(model: ContactModel, x: ca.SX, normal: ca.SX) -> tuple[ca.SX, ca.SX]:
    """Contact variables -> (force 3x1, torsion scalar) as CasADi expressions."""
    if model.effective_kind == "frictionless":
        return -x[0] * normal, ca.SX(0)
    return x[0:3], (x[3] if model.effective_kind == "soft" else ca.SX(0))


def n_polar(model: ContactModel) -> int:
    """Optimiser variables per applied contact wrench in polar form: 1 (f_n), 4 (f_n, v) or 5 (f_n, v, tau)."""
    return {"frictionless": 1, "hard": 4, "soft": 5}[model.effective_kind]


def casadi_polar(
    model: ContactModel, z: ca.SX, normal: ca.SX, mu: ca.SX, gamma: ca.SX
) -> tuple[ca.SX, ca.SX, list[Constraint]]:
    """Applied wrench from polar variables ``z = (f_n, v, tau)``.

    Returns:
        ``(force, torsion, constraints)``, each constraint ``(expr, lo, hi)``.
    """
    fn = z[0]
    cons: list[Constraint] = [(fn, 0.0, ca.inf)]
    if model.effective_kind == "frictionless":
        return -fn * normal, ca.SX(0), cons
    v = z[1:4]
    f = fn * (-normal + mu * v)
    cons.append((ca.dot(v, normal), 0.0, 0.0))
    if model.effective_kind == "hard":
        cons.append((1.0 - ca.sumsqr(v), 0.0, ca.inf))
        return f, ca.SX(0), cons
    tau = z[4]
    if model.limit_surface == "elliptic":
        cons.append((1.0 - ca.sumsqr(v) - tau * tau, 0.0, ca.inf))
    else:
        cons.append((1.0 - ca.sumsqr(v), 0.0, ca.inf))
        cons.append((tau, -1.0, 1.0))
    return f, gamma * fn * tau, cons


def to_polar(model: ContactModel, x: FloatArray, normals: FloatArray, mu: float, gamma: float) -> FloatArray:
    """Contact variables (..., n_vars) -> polar variables (..., n_polar), clipped into the cone: a start."""
    f, t = model.split(x, normals)
    fn = np.maximum(-np.sum(f * normals, axis=-1), 0.0)
    if model.effective_kind == "frictionless":
        return fn[..., None]
    safe = np.maximum(fn, 1e-12)
    v = (f + fn[..., None] * normals) / (mu * safe[..., None])
    nv = np.linalg.norm(v, axis=-1, keepdims=True)
    v = np.where(nv > 1.0, v / np.maximum(nv, 1e-300), v)
    parts = [fn[..., None], v]
    if model.effective_kind == "soft":
        parts.append(np.clip(t / (gamma * safe), -1.0, 1.0)[..., None])
    return np.concatenate(parts, axis=-1)


def closure_coefficients(model: ContactModel) -> tuple[float, float]:
    """``(mu, torsion [m])`` of the cones the NLP's force-closure internal force must lie in.

    The true coefficients over ``max(safety, CLOSURE_SAFETY)``: the model's own
    shrunk cones where its safety is at least 1.01 (then the grasp's force
    closure is as robust as its forces), else cones 1 % inside the true ones. A
    force-closure condition in the true cones themselves would admit an
    internal force on their surface, which is the boundary of force closure,
    not force closure: at safety 1 the least-force optimum sits there. The
    independent test (:func:`graspopt.checks.quality.force_closure`) asks for an
    internal force inside ``mu / 1.005``, so every answer passes it with room to
    spare.
    """
    s = max(model.safety, CLOSURE_SAFETY)
    if model.effective_kind == "frictionless":
        return 0.0, 0.0
    return model.mu / s, (model.torsion_m / s if model.effective_kind == "soft" else 0.0)


def casadi_cone(model: ContactModel, x: ca.SX, normal: ca.SX, mu: ca.SX, gamma: ca.SX) -> list[ca.SX]:
    """Squared-form cone constraints, each ``>= 0``, for contact variables ``x``.

    ``mu`` and ``gamma`` are the (shrunk) coefficients, possibly parameters;
    ``gamma`` is in the same length unit as the torsion variable's moment arm.
    """
    if model.effective_kind == "frictionless":
        return [x[0]]
    f = x[0:3]
    fn = -ca.dot(normal, f)
    ft2 = ca.sumsqr(f) - fn * fn
    if model.effective_kind == "hard":
        return [fn, mu * mu * fn * fn - ft2]
    t = x[3]
    if model.limit_surface == "elliptic":
        return [fn, fn * fn - ft2 / (mu * mu) - t * t / (gamma * gamma)]
    return [fn, mu * mu * fn * fn - ft2, gamma * fn - t, gamma * fn + t]
