"""Passive holds: one joint setpoint for the task and every load of the set (a position-controlled hand).

The hand touches the object at ``q_touch`` and is commanded to ``q_touch + delta``;
by the stiffness model (:mod:`graspopt.holds.stiffness`) a load ``w`` is then held
by the contact variables ``x = A delta + B w``: ``A delta`` the squeeze the setpoint
makes (an internal force), ``B w`` the load shared in proportion to stiffness. One
SOCP chooses ``delta`` for the task's own load ``w0`` and every load ``w_l`` of the set:

    minimise    s  (+ a tiny regularisation of delta)
    subject to  A delta + B w_l in the shrunk cones with (1 - rho) f_n, f_n >= min_normal_N   (l = 0, 1, ...)
                |Jc^T (A delta + B w_l)|_j <= s * effort_limit_j            (finite limits)
                |u_l|_translation <= 1.5 mm, |u_l|_rotation <= 3 deg        (the object's predicted motion)

``rho`` = :data:`NORMAL_MARGIN`: every load stays held with 15 % less normal force at every
contact (its tangential force and torsion as predicted). The model's forces are an estimate:
on the asset-library meshes of ``benchmarks/disturbances.py`` MuJoCo settled on normal forces
up to 20-30 % below them (the paper's hand on mesh 004: 1.1-1.3 N for 1.5 N), which the
friction cones' safety factor alone (1.25) did not cover: there, 0.10 still dropped a load,
0.15 held every load of those grasps, and 0.25 left the paper's case 2 at half its shake
without a setpoint.

``u_l = Kg^-1 (G C^-1 Jc delta + w_l)``: the model is linear about the touch, so a
setpoint whose loads move the object further is not trusted
(:func:`~graspopt.holds.stiffness.motion_problem`), and a load is held only within them.

In unit coordinates: forces over the largest load's force unit, and ``delta_j`` over
``1 / |A_j|`` (the offset of joint ``j`` that makes a unit force), which is also the
regularisation's metric (two rounds, as :mod:`graspopt.holds.reactive`: the least ``s``
changes by at most 1e-9 of itself). The part of ``delta`` that neither squeezes nor moves
the object is 0 (and, where every motion stays within its bounds without it, also the
part that only moves the object rigidly). While the motion bounds are slack, scaling every
joint's stiffness (and the default contact stiffness with it) by ``k`` leaves the forces
alone and scales ``delta`` by ``1 / k``; the bounds are absolute, so they bind a soft hand.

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
from ..errors import ProblemError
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
from .stiffness import (
    MAX_ROTATION_DEG,
    MAX_TRANSLATION_M,
    MOTION_RANGE,
    RANGE_TOL,
    HoldInputs,
    StiffnessModel,
    default_contact_stiffness,
    motion_problem,
)

FloatArray = NDArray[np.float64]

__all__ = ["NORMAL_MARGIN", "TASK_LOAD", "passive_hold"]

log = logging.getLogger(__name__)

#: how reasons name the task's own load
TASK_LOAD = "the task's own load"
#: a passive hold holds every load with this share less normal force at every contact (module docstring)
NORMAL_MARGIN = 0.15
#: the reason when no setpoint keeps every load's predicted motion within the model's range together
_OUT_OF_RANGE = (
    f"no one setpoint holds the task's own load and every load of the set with the object's predicted motion "
    f"within {MOTION_RANGE}"
)
#: per twist component, its bound: translation [m], rotation [rad]
_BOUNDS = np.array([MAX_TRANSLATION_M] * 3 + [np.radians(MAX_ROTATION_DEG)] * 3)


@dataclass(frozen=True)
class _Setup:
    """The unit coordinates of the passive program: ``x_hat = M dhat + X0[l]``, ``delta = D dhat``."""

    inputs: HoldInputs
    model: StiffnessModel
    F_s: float
    Dx: FloatArray  # (m,) physical size of a unit contact variable
    D: FloatArray  # (nq,) the offset unit of each joint [rad]
    M: FloatArray  # (m, nq) unit contact variables per unit offset
    U: FloatArray  # (6, nq) the object's twist per unit offset [m, rad]
    normal_margin: float  # the share of normal force every load is held without


def passive_hold(
    inputs: HoldInputs,
    loads: list[tuple[str, FloatArray]],
    task_wrench: FloatArray,
    Kq: FloatArray,
    contact: ContactStiffness | None,
    q_touch: FloatArray,
    stiffness_source: str = "",
    normal_margin: float = NORMAL_MARGIN,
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
        normal_margin: every load held with this share less normal force at every contact (module docstring).

    Returns:
        A :class:`HoldReport` (mode ``passive``): setpoints ``q_touch + delta``, both stiffnesses and per
        load its forces, torsions, torques, effort use, predicted twist and whether it is held.

    Raises:
        ProblemError: ``solve.hold``, a hand with joint springs (``inputs.spring_Nm`` not zero).
    """
    if np.any(inputs.springs):
        raise ProblemError("solve.hold", "a passive hold does not model joint springs (their torques and stiffness "
                           "act beside the servos'); hold = \"reactive\" holds such a hand's loads")  # fmt: skip
    Kq = np.asarray(Kq, float)
    contact = contact or default_contact_stiffness(inputs, Kq)
    sm = StiffnessModel.build(inputs, Kq, contact)
    named = [(TASK_LOAD, np.asarray(task_wrench, float))] + [(n, np.asarray(w, float)) for n, w in loads]
    resisted = [k for k, (_, w) in enumerate(named) if sm.range_share(w) <= RANGE_TOL]
    wrenches = [named[k][1] for k in resisted]
    setup = _setup(inputs, sm, wrenches, normal_margin)
    sol = _solve(setup, wrenches)
    out_of_range = sol.primal_infeasible
    if out_of_range:  # within the model's range no setpoint holds them: the best setpoint says why
        free = _solve(setup, wrenches, bounded=False)
        sol = free if free.solved else sol
    report = HoldReport("passive", [], np.asarray(q_touch, float).copy(), Kq.copy(), contact, stiffness_source)
    if sol.solved and np.all(np.isfinite(sol.x)):
        delta = _offset(setup, sol.x[: inputs.nq], wrenches)
        report.setpoints = np.asarray(q_touch, float) + delta
        held = [_load(setup, n, w, delta, k in resisted) for k, (n, w) in enumerate(named)]
        if out_of_range and all(h.held for h in held):  # infeasible within Clarabel's tolerance: none trusted
            for h in held:
                h.held, h.reason = False, _OUT_OF_RANGE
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


def _setup(inputs: HoldInputs, sm: StiffnessModel, wrenches: list[FloatArray], normal_margin: float) -> _Setup:
    """Unit coordinates for the loads ``wrenches``: the force unit, each joint's offset unit."""
    L = inputs.length
    F_s = force_unit(wrenches, L, inputs.min_normal_N)
    Dx = variable_units(inputs.model, len(inputs.normals), F_s, L)
    A_hat = sm.A / Dx[:, None]  # unit contact variables per rad
    col = np.linalg.norm(A_hat, axis=0)
    moves = col > 1e-12 * float(col.max(initial=0.0))  # a joint that squeezes nothing keeps the unit 1 rad
    D = 1.0 / np.where(moves, col, 1.0)
    return _Setup(inputs, sm, F_s, Dx, D, A_hat * D[None, :], sm.motion_per_offset() * D[None, :], normal_margin)


def _offset(setup: _Setup, dhat: FloatArray, wrenches: list[FloatArray]) -> FloatArray:
    """The setpoint offset [rad] of the program's answer, without the part that squeezes nothing.

    That part only moves the object rigidly (or moves no contact): where every load's motion stays within
    the bounds without it, it is 0 (the least offset of those forces); else only what moves no contact and
    no object is dropped, so the bounded motions stay as solved.
    """
    least = np.linalg.pinv(setup.M, rcond=1e-10) @ (setup.M @ dhat)
    delta = setup.D * least
    if all(not motion_problem(setup.model.displacement(delta, w)) for w in wrenches):
        return delta
    E = np.vstack([setup.M, setup.U / _BOUNDS[:, None]])
    return setup.D * (np.linalg.pinv(E, rcond=1e-10) @ (E @ dhat))


def _motion_rows(setup: _Setup, w: FloatArray) -> tuple[list[FloatArray], list[FloatArray], list[Any]]:
    """The load's predicted translation and rotation within their bounds: two second-order cones over ``dhat``.

    ``|U_t dhat + u0_t| <= T`` in Clarabel's form ``b - A dhat in SOC``: ``A = [0; U_t / T]``,
    ``b = [1; -u0_t / T]`` (and the same for the rotation, in rad).
    """
    u0 = setup.model.Kg_inv @ w
    zero = np.zeros((1, setup.inputs.nq))
    blocks, rhs = [], []
    for rows in (slice(0, 3), slice(3, 6)):
        blocks.append(np.vstack([zero, setup.U[rows] / _BOUNDS[rows, None]]))
        rhs.append(np.concatenate([[1.0], -u0[rows] / _BOUNDS[rows]]))
    return blocks, rhs, [clarabel.SecondOrderConeT(4), clarabel.SecondOrderConeT(4)]


def _solve(setup: _Setup, wrenches: list[FloatArray], bounded: bool = True) -> ConicSolution:
    """The passive program over the loads ``wrenches``, in Clarabel's form (module docstring).

    ``bounded=False``: without the motion bounds (only to say why no setpoint within them holds the loads).
    """
    inputs, sm = setup.inputs, setup.model
    unit = inputs.model.in_units_of(inputs.length)
    F = floor_rows(inputs.model, inputs.normals)
    # the cones hold x with (1 - rho) of each normal force: x + rho f_n n = (I - rho F^T F) x (F x = -f_n)
    rows = cone_rows(unit, inputs.normals)
    cone = rows.A @ (np.eye(F.shape[1]) - setup.normal_margin * F.T @ F)
    T = sm.Jc.T * setup.Dx[None, :]
    floor = inputs.min_normal_N / setup.F_s
    blocks: list[FloatArray] = []
    rhs: list[FloatArray] = []
    cones: list[Any] = []
    torques: list[tuple[FloatArray, FloatArray]] = []
    for w in wrenches:
        x0 = (sm.B @ w) / setup.Dx
        blocks.append(cone @ setup.M)
        rhs.append(-cone @ x0)
        cones += rows.cones
        if floor > 0.0:
            blocks.append(F @ setup.M)
            rhs.append(-floor - F @ x0)
            cones.append(clarabel.NonnegativeConeT(len(F)))
        torques.append((T @ setup.M, T @ x0))
        if bounded:
            motion = _motion_rows(setup, w)
            blocks += motion[0]
            rhs += motion[1]
            cones += motion[2]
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
    twist = sm.displacement(delta, w)
    reason = reason or motion_problem(twist)
    return LoadHold(name, w, forces, torsions, tau, use, not reason, twist, reason)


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

    within = f"with the object's predicted motion within {MOTION_RANGE}"

    def why(k: int) -> str:
        if k == culprit:
            return f"no setpoint holds it in the friction cones at these contacts, at this stiffness, {within}"
        return f"no setpoint holds {what} in the friction cones at these contacts, at this stiffness, {within}"

    return why
