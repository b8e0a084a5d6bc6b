"""Reactive holds: the hand commands each load's own contact forces (torque control), one SOCP per load.

At a fixed posture, each load ``w`` of the set is held by its own forces: with
contact variables ``x`` (:meth:`~graspopt.model.contact.ContactModel.wrench_basis`)

    minimise    s  (+ a tiny regularisation of the forces' squares)
    subject to  G x + w = 0                      (equilibrium about the centre of mass)
                x_i in K_i                       (the shrunk cones of the contact model)
                f_n,i >= min_normal_N            (the squeeze margin)
                |tau_j| <= s * effort_limit_j    (tau = Jc^T x, the finite limits)

so ``s`` is the largest effort use the load needs at its best (held when ``s <= 1``).
Loads decouple at a fixed posture, so each is its own program. Without any finite
limit the forces are the least (sum of squares) and the effort use is 0. Programs
are posed in unit coordinates (forces over a force unit ``F_s``, torsions over
``F_s L``, moments over ``L``, effort uses over their size at ``F_s``), so 1e-3 N and
1e5 N loads solve alike.

The regularisation is solved in two rounds: first with a weight of 1e-12 (unit
coordinates) to find the least ``s`` and a point ``x1`` of it, then with the weight
``1e-9 s / |x1|^2``: ``s`` grows by at most the weight times the least ``|x|^2`` at the
optimum (no more than ``|x1|^2``), so by about 1e-9 of itself (Clarabel's tolerance is
1e-10), and the forces are unique. The helpers here are shared with
:mod:`graspopt.holds.passive`.
"""

from __future__ import annotations

import logging
import math
from typing import Any

import clarabel
import numpy as np
from numpy.typing import NDArray

from ..conic import ConicProgram, ConicSolution, cone_rows, floor_rows, solve_conic
from ..model.contact import ContactModel
from ..results.hold import HoldReport, LoadHold
from .stiffness import HoldInputs, hand_jacobian

FloatArray = NDArray[np.float64]

__all__ = [
    "CONIC_TOL",
    "HELD_TOL",
    "MIN_FORCE_UNIT_N",
    "NO_FORCES",
    "cones_hold",
    "effort_reason",
    "effort_rows",
    "effort_use",
    "force_unit",
    "least_effort",
    "reactive_hold",
    "solve_least_effort",
    "unheld_load",
    "variable_units",
]

log = logging.getLogger(__name__)

#: Clarabel's gap and feasibility tolerance (unit coordinates)
CONIC_TOL = 1e-10
#: a load is held when its effort use is at most ``1 + HELD_TOL``
HELD_TOL = 1e-6
#: the first round's regularisation weight (unit coordinates)
FIRST_WEIGHT = 1e-12
#: the second round's regularisation changes the least effort use by at most this share of it
REG_SHARE = 1e-9
#: a force lies in its cone when it is outside by at most this share of the force unit [-]
CONE_TOL = 1e-6
#: the least force unit of a program [N]
MIN_FORCE_UNIT_N = 1e-9
#: the reason of a load no forces in the cones hold
NO_FORCES = "no forces in the friction cones hold it at these contacts"


def force_unit(wrenches: list[FloatArray], length_m: float, min_normal_N: float) -> float:
    """The force unit of a program [N]: the largest load's size (moments over L), or the squeeze margin.

    At least :data:`MIN_FORCE_UNIT_N`: a vanishing load (or none) is posed in that unit, where the setpoint
    offsets' unit (a joint's offset per unit force) does not overflow.
    """
    sizes = [min_normal_N, MIN_FORCE_UNIT_N]
    for w in wrenches:
        w = np.asarray(w, float)
        sizes += [float(np.abs(w[:3]).max()), float(np.abs(w[3:]).max()) / length_m]
    return max(sizes)


def variable_units(model: ContactModel, n: int, F_s: float, length_m: float) -> FloatArray:
    """The physical size of a unit contact variable, per variable: ``F_s`` for forces, ``F_s L`` for torsions."""
    unit = np.full(model.n_vars, F_s)
    if model.effective_kind == "soft":
        unit[3] = F_s * length_m
    return np.tile(unit, n)


def effort_rows(T: FloatArray, t0: FloatArray, limits: FloatArray) -> tuple[FloatArray, FloatArray, float]:
    """Rows ``|T z + t0|_j <= s sigma limit_j`` (finite limits) in Clarabel's form over ``[z, s]``.

    Args:
        T: (nq, nz) torques [N m] per unit variable.
        t0: (nq,) torques at ``z = 0`` [N m].
        limits: (nq,) effort limits [N m] (inf: none).

    Returns:
        ``(A, b, sigma)`` with ``b - A [z; s] >= 0`` (a :class:`clarabel.NonnegativeConeT`) and ``sigma``
        the effort use's unit: the largest use of a unit variable's torque, so that ``s`` is of order 1.
    """
    fin = np.isfinite(limits)
    Tf, t0f, lim = T[fin], t0[fin], limits[fin]
    per = np.linalg.norm(Tf, axis=1) / lim
    sigma = float(per.max(initial=0.0))
    sigma = sigma if sigma > 0.0 and math.isfinite(sigma) else 1.0
    c, c0 = Tf / (lim * sigma)[:, None], t0f / (lim * sigma)
    minus = -np.ones((len(lim), 1))
    A = np.vstack([np.hstack([c, minus]), np.hstack([-c, minus])])
    return A, np.concatenate([-c0, c0]), sigma


def solve_least_effort(A: FloatArray, b: FloatArray, cones: list[Any], has_s: bool) -> ConicSolution:
    """Minimise ``s`` (the last variable, when ``has_s``) plus the regularisation of the others' squares.

    Without ``s``: the least sum of squares. With: the two rounds of the module docstring.
    """
    nz = A.shape[1]
    reg = np.ones(nz)
    if not has_s:
        return solve_conic(ConicProgram(2.0 * np.diag(reg), np.zeros(nz), A, b, cones), tol=CONIC_TOL)
    reg[-1] = 0.0
    q = np.zeros(nz)
    q[-1] = 1.0
    first = solve_conic(ConicProgram(2.0 * FIRST_WEIGHT * np.diag(reg), q, A, b, cones), tol=CONIC_TOL)
    if not first.solved:
        return first
    s1, size = float(first.x[-1]), float(np.sum(reg * first.x**2))
    weight = REG_SHARE * max(s1, 1e-6) / max(size, 1e-12)
    second = solve_conic(ConicProgram(2.0 * weight * np.diag(reg), q, A, b, cones), tol=CONIC_TOL)
    return second if second.solved else first


def effort_use(tau: FloatArray, limits: FloatArray) -> tuple[float, int]:
    """``max_j |tau_j| / limit_j`` over the finite limits, and the joint of it (0 and -1 without limits)."""
    fin = np.flatnonzero(np.isfinite(limits))
    if len(fin) == 0:
        return 0.0, -1
    use = np.abs(tau[fin]) / limits[fin]
    k = int(np.argmax(use))
    return float(use[k]), int(fin[k])


def effort_reason(inputs: HoldInputs, tau: FloatArray, use: float, joint: int) -> str:
    """``needs 1.7x joint j's effort (|tau| = ... of its limit ...)`` (N m; prismatic joints N)."""
    lim = float(inputs.effort_limit_Nm[joint])
    return (
        f"needs {use:.3g}x joint {inputs.joint_label(joint)}'s effort "
        f"(|tau| = {abs(float(tau[joint])):.3g} of its limit {lim:.3g})"
    )


def cones_hold(inputs: HoldInputs, forces: FloatArray, torsions: FloatArray, F_s: float) -> bool:
    """Every contact's force in its shrunk cone with the squeeze margin, to :data:`CONE_TOL` of ``F_s``."""
    tol = CONE_TOL * F_s
    viol = inputs.model.cone_violation(forces, torsions, inputs.normals)
    fn = -np.sum(forces * inputs.normals, axis=1)
    return bool(np.all(viol <= tol) and np.all(fn >= inputs.min_normal_N - tol))


def unheld_load(inputs: HoldInputs, name: str, w: FloatArray, reason: str) -> LoadHold:
    """A load held by no forces: zero forces, the springs' torques alone, effort use inf, ``reason``."""
    n = len(inputs.points_m)
    return LoadHold(name, w, np.zeros((n, 3)), np.zeros(n), inputs.springs.copy(), math.inf, False, reason=reason)


def reactive_hold(inputs: HoldInputs, loads: list[tuple[str, FloatArray]]) -> HoldReport:
    """How the posture holds each load with forces of its own (mode ``reactive``).

    Args:
        inputs: the posture at its contacts.
        loads: ``(name, [F; M])`` per load [N, N m], object frame, about the centre of mass.

    Returns:
        A :class:`HoldReport` (mode ``reactive``): per load the forces of least effort use (the least
        forces without a finite limit), the torques, the use, held (``s <= 1 + 1e-6``), or why not.
    """
    Jc = hand_jacobian(inputs)
    out = [_reactive_load(inputs, Jc, name, np.asarray(w, float)) for name, w in loads]
    return HoldReport("reactive", out)


def least_effort(
    A0: FloatArray, b0: FloatArray, cones: list[Any], torques: list[tuple[FloatArray, FloatArray]], limits: FloatArray
) -> ConicSolution:
    """The least effort use subject to ``b0 - A0 z in cones``; the least ``|z|^2`` without a finite limit.

    Args:
        A0: constraint rows over the variables ``z``.
        b0: their right-hand sides.
        cones: their cones.
        torques: per load, ``(T, t0)``: its torques ``T z + t0`` [N m] (the same ``T`` for every load).
        limits: (nq,) effort limits [N m] (inf: none).

    Returns:
        Clarabel's answer over ``[z, s]`` (``[z]`` without a finite limit). Where Clarabel stalls on the
        effort program (a nearly infeasible load, whose forces would be huge), the answer of the least
        ``|z|^2`` instead: it certifies infeasibility, or forces that hold the load at some effort use.
    """
    if not np.any(np.isfinite(limits)):
        return solve_least_effort(A0, b0, cones, False)
    rows = [effort_rows(T, t0, limits) for T, t0 in torques]
    A = np.vstack([np.hstack([A0, np.zeros((len(A0), 1))]), *(E for E, _, _ in rows)])
    b = np.concatenate([b0, *(e for _, e, _ in rows)])
    sol = solve_least_effort(A, b, [*cones, *(clarabel.NonnegativeConeT(len(E)) for E, _, _ in rows)], True)
    if sol.solved or sol.primal_infeasible:
        return sol
    log.info("hold: the effort program did not solve (%s); the least forces instead", sol.status)
    least = solve_least_effort(A0, b0, cones, False)
    return least if least.solved or least.primal_infeasible else sol


def _reactive_load(inputs: HoldInputs, Jc: FloatArray, name: str, w: FloatArray) -> LoadHold:
    """One load's program (module docstring), solved and read back in physical units."""
    model, normals, L = inputs.model, inputs.normals, inputs.length
    unit = model.in_units_of(L)
    n, nv = len(normals), model.n_vars
    F_s = force_unit([w], L, inputs.min_normal_N)
    Dx = variable_units(model, n, F_s, L)
    w_hat = np.concatenate([w[:3] / F_s, w[3:] / (F_s * L)])
    G_hat = np.concatenate(list(unit.wrench_basis((inputs.points_m - inputs.com_m) / L, normals)), axis=1)
    rows = cone_rows(unit, normals)
    blocks, rhs = [G_hat, rows.A], [-w_hat, np.zeros(len(rows.A))]
    cones: list[Any] = [clarabel.ZeroConeT(6), *rows.cones]
    if inputs.min_normal_N > 0.0:
        blocks.append(floor_rows(model, normals))
        rhs.append(np.full(n, -inputs.min_normal_N / F_s))
        cones.append(clarabel.NonnegativeConeT(n))
    A0, b0 = np.vstack(blocks), np.concatenate(rhs)
    sol = least_effort(A0, b0, cones, [(Jc.T * Dx[None, :], inputs.springs)], inputs.effort_limit_Nm)
    if sol.primal_infeasible:
        return unheld_load(inputs, name, w, NO_FORCES)
    if not sol.solved or not np.all(np.isfinite(sol.x)):
        log.warning("reactive hold of %s: Clarabel did not solve (%s)", name, sol.status)
        return unheld_load(inputs, name, w, f"the force program did not solve (Clarabel: {sol.status})")
    x_hat = sol.x[: n * nv]  # (the effort program's s, when there is one, is recomputed from the forces)
    x_hat = x_hat - np.linalg.pinv(G_hat, rcond=1e-12) @ (G_hat @ x_hat + w_hat)  # exact equilibrium
    x = Dx * x_hat
    forces, torsions = model.split(x.reshape(n, nv), normals)
    tau = Jc.T @ x + inputs.springs  # the actuators' torques: the forces' and the springs'
    use, joint = effort_use(tau, inputs.effort_limit_Nm)
    reason = "" if use <= 1.0 + HELD_TOL else effort_reason(inputs, tau, use, joint)
    if not cones_hold(inputs, forces, torsions, F_s):
        reason = reason or f"its forces leave the friction cones by more than {CONE_TOL:g} of {F_s:.3g} N"
    return LoadHold(name, w, forces, torsions, tau, use, not reason, reason=reason)
