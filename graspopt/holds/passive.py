"""Passive holds: one joint setpoint for the task and every load of the set (a position-controlled hand).

The hand touches the object at ``q_touch`` and is commanded to ``q_touch + delta``;
by the stiffness model (:mod:`graspopt.holds.stiffness`) a load ``w`` is then held
by the contact variables ``x = A delta + B w``: ``A delta`` the squeeze the setpoint
makes (an internal force), ``B w`` the load shared in proportion to stiffness. One
SOCP chooses ``delta`` for the task's own load ``w0`` and every load ``w_l`` of the set:

    minimise    s  (+ a tiny regularisation of delta)
    subject to  A delta + B w_l in the shrunk cones, f_n >= min_normal_N   (l = 0, 1, ...)
                |Jc^T (A delta + B w_l)|_j <= s * effort_limit_j            (finite limits)

In unit coordinates: forces over the largest load's force unit, and ``delta_j`` over
``1 / |A_j|`` (the offset of joint ``j`` that makes a unit force), which is also the
regularisation's metric (two rounds, as :mod:`graspopt.holds.reactive`: the least ``s``
changes by at most 1e-9 of itself). The part of ``delta`` that squeezes nothing (it moves
the object rigidly, or moves no contact) is 0. Scaling every joint's stiffness (and the
default contact stiffness with it) by ``k`` leaves the forces alone and scales ``delta``
by ``1 / k``.

A load the contacts do not resist at all (outside the range of the grasp matrix: it
moves the object along a free motion, e.g. a moment about the line of two hard contacts)
is not held and does not constrain ``delta``. The task's own load must be held too: if it
is not, no load of the set is.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import clarabel
import numpy as np
from numpy.typing import NDArray

from ..conic import ConicSolution, cone_rows, floor_rows
from ..results.hold import ContactStiffness, HoldReport, LoadHold
from .reactive import (
    HELD_TOL,
    cones_hold,
    effort_reason,
    effort_use,
    force_unit,
    least_effort,
    unheld_load,
    variable_units,
)
from .stiffness import RANGE_TOL, HoldInputs, StiffnessModel, default_contact_stiffness

FloatArray = NDArray[np.float64]

__all__ = ["TASK_LOAD", "passive_hold"]

log = logging.getLogger(__name__)

#: how reasons name the task's own load
TASK_LOAD = "the task's own load"


@dataclass(frozen=True)
class _Setup:
    """The unit coordinates of the passive program: ``x_hat = M dhat + X0[l]``, ``delta = D dhat``."""

    inputs: HoldInputs
    model: StiffnessModel
    F_s: float
    Dx: FloatArray  # (m,) physical size of a unit contact variable
    D: FloatArray  # (nq,) the offset unit of each joint [rad]
    M: FloatArray  # (m, nq) unit contact variables per unit offset


def passive_hold(
    inputs: HoldInputs,
    loads: list[tuple[str, FloatArray]],
    task_wrench: FloatArray,
    Kq: FloatArray,
    contact: ContactStiffness | None,
    q_touch: FloatArray,
    stiffness_source: str = "",
) -> HoldReport:
    """How one setpoint of a position-controlled hand holds the task and each load (mode ``passive``).

    Args:
        inputs: the posture at its contacts.
        loads: ``(name, [F; M])`` per load of the set [N, N m], object frame, about the centre of mass.
        task_wrench: ``[F; M]`` the task's own load, held by the same setpoint.
        Kq: (nq,) joint stiffness [N m/rad] (inf: rigid; :func:`~graspopt.holds.stiffness.joint_stiffness`).
        contact: the contacts' stiffness (None: :func:`~graspopt.holds.stiffness.default_contact_stiffness`).
        q_touch: (nq,) the posture, where the fingertips touch the object with no force [rad].
        stiffness_source: where ``Kq`` came from (the report's ``stiffness_source``).

    Returns:
        A :class:`HoldReport` (mode ``passive``): setpoints ``q_touch + delta``, both stiffnesses and per
        load its forces, torsions, torques, effort use, predicted twist and whether it is held.
    """
    Kq = np.asarray(Kq, float)
    contact = contact or default_contact_stiffness(inputs, Kq)
    sm = StiffnessModel.build(inputs, Kq, contact)
    named = [(TASK_LOAD, np.asarray(task_wrench, float))] + [(n, np.asarray(w, float)) for n, w in loads]
    resisted = [k for k, (_, w) in enumerate(named) if sm.range_share(w) <= RANGE_TOL]
    setup = _setup(inputs, sm, [named[k][1] for k in resisted])
    sol = _solve(setup, [named[k][1] for k in resisted])
    report = HoldReport("passive", [], np.asarray(q_touch, float).copy(), Kq.copy(), contact, stiffness_source)
    if sol.solved and np.all(np.isfinite(sol.x)):
        dhat = sol.x[: inputs.nq]
        delta = setup.D * (np.linalg.pinv(setup.M, rcond=1e-10) @ (setup.M @ dhat))  # without what squeezes nothing
        report.setpoints = np.asarray(q_touch, float) + delta
        held = [_load(setup, n, w, delta, k in resisted) for k, (n, w) in enumerate(named)]
    else:  # every load not held; the free ones say so, the others which load no setpoint holds
        why = _why_not(setup, named, resisted, sol)
        zero = np.zeros(inputs.nq)
        held = [
            unheld_load(inputs, n, w, why(k)) if k in resisted else _load(setup, n, w, zero, False)
            for k, (n, w) in enumerate(named)
        ]
    own = held[0]
    if not own.held:  # the setpoint must hold the task at rest too
        for h in held[1:]:
            h.held, h.reason = False, h.reason or f"{TASK_LOAD} is not held: {own.reason}"
    report.loads = held[1:]
    return report


def _setup(inputs: HoldInputs, sm: StiffnessModel, wrenches: list[FloatArray]) -> _Setup:
    """Unit coordinates for the loads ``wrenches``: the force unit, each joint's offset unit."""
    L = inputs.length
    F_s = force_unit(wrenches, L, inputs.min_normal_N)
    Dx = variable_units(inputs.model, len(inputs.normals), F_s, L)
    A_hat = sm.A / Dx[:, None]  # unit contact variables per rad
    col = np.linalg.norm(A_hat, axis=0)
    moves = col > 1e-12 * float(col.max(initial=0.0))  # a joint that squeezes nothing keeps the unit 1 rad
    D = 1.0 / np.where(moves, col, 1.0)
    return _Setup(inputs, sm, F_s, Dx, D, A_hat * D[None, :])


def _solve(setup: _Setup, wrenches: list[FloatArray]) -> ConicSolution:
    """The passive program over the loads ``wrenches``, in Clarabel's form (module docstring)."""
    inputs, sm = setup.inputs, setup.model
    unit = inputs.model.in_units_of(inputs.length)
    rows = cone_rows(unit, inputs.normals)
    F = floor_rows(inputs.model, inputs.normals)
    T = sm.Jc.T * setup.Dx[None, :]
    floor = inputs.min_normal_N / setup.F_s
    blocks: list[FloatArray] = []
    rhs: list[FloatArray] = []
    cones: list[Any] = []
    torques: list[tuple[FloatArray, FloatArray]] = []
    for w in wrenches:
        x0 = (sm.B @ w) / setup.Dx
        blocks.append(rows.A @ setup.M)
        rhs.append(-rows.A @ x0)
        cones += rows.cones
        if floor > 0.0:
            blocks.append(F @ setup.M)
            rhs.append(-floor - F @ x0)
            cones.append(clarabel.NonnegativeConeT(len(F)))
        torques.append((T @ setup.M, T @ x0))
    if not blocks:  # no load to hold: the least offset, 0
        return ConicSolution("Solved", np.zeros(inputs.nq + 1), np.zeros(0), np.zeros(0))
    return least_effort(np.vstack(blocks), np.concatenate(rhs), cones, torques, inputs.effort_limit_Nm)


def _load(setup: _Setup, name: str, w: FloatArray, delta: FloatArray, resisted: bool) -> LoadHold:
    """One load at the setpoint offset ``delta``: forces, torques, use, twist, held or why not."""
    inputs, sm = setup.inputs, setup.model
    n, nv = len(inputs.normals), inputs.model.n_vars
    if not resisted:
        share = sm.range_share(w)
        return unheld_load(
            inputs,
            name,
            w,
            f"the contacts do not resist it: it moves the object freely ({share:.3g} of it outside the range "
            f"of the grasp matrix, {sm.free_motions} free motion(s))",
        )
    x = sm.forces(delta, w)
    forces, torsions = inputs.model.split(x.reshape(n, nv), inputs.normals)
    tau = sm.torques(x)
    use, joint = effort_use(tau, inputs.effort_limit_Nm)
    reason = "" if use <= 1.0 + HELD_TOL else effort_reason(inputs, tau, use, joint)
    if not cones_hold(inputs, forces, torsions, setup.F_s):
        reason = reason or "its forces leave the friction cones (numerically)"
    return LoadHold(name, w, forces, torsions, tau, use, not reason, sm.displacement(delta, w), reason)


def _why_not(
    setup: _Setup, named: list[tuple[str, FloatArray]], resisted: list[int], sol: ConicSolution
) -> Callable[[int], str]:
    """Per load index, the reason of an unsolved program: the first load no setpoint holds alone, or together."""
    if not sol.primal_infeasible:
        log.warning("passive hold: Clarabel did not solve (%s)", sol.status)
        return lambda k: f"the setpoint program did not solve (Clarabel: {sol.status})"
    culprit = next((k for k in resisted if _solve(setup, [named[k][1]]).primal_infeasible), None)
    if culprit is None:
        return lambda k: (
            f"no one setpoint holds {TASK_LOAD} and every load of the set together in the friction cones "
            "at these contacts (each alone is held)"
        )
    what = named[culprit][0]

    def why(k: int) -> str:
        if k == culprit:
            return "no setpoint holds it in the friction cones at these contacts, at this stiffness"
        return f"no setpoint holds {what} in the friction cones at these contacts, at this stiffness"

    return why
