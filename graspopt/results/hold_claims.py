"""The claims of a posture's hold of a disturbance set, recomputed from the file's own numbers.

For a problem with ``[task] disturbances``, every posture of an answer that found a
grasp must carry its hold (:class:`~graspopt.results.hold.HoldReport`), and the
verifier (:mod:`graspopt.results.verify`) recomputes, per load of the set:

* the load is the problem's own (names and wrenches, in order);
* equilibrium about the centre of mass of the stored forces with that load;
* the forces in the shrunk cones with the contact set's squeeze margin;
* the stored torques are ``J^T [f; t n]`` at the contacts by Pinocchio, their effort use
  as stored and, for a load claimed held, within the effort limits;
* passive holds: the stored forces are the stiffness model's ``A delta + B w``
  (:mod:`graspopt.holds.stiffness`) from the stored joint and contact stiffness and
  setpoints, and the stored twists its ``u``, within the model's range (1.5 mm, 3 deg)
  for the task's own load and every load claimed held.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from ..checks.contacts import equilibrium_residual
from .hold import ContactStiffness, HoldReport, LoadHold
from .posture import PostureResult

if TYPE_CHECKING:
    from ..hands.gripper import Gripper
    from .grasp import GraspResult
    from .verify import Claim

FloatArray = NDArray[np.float64]

__all__ = ["HOLD_RTOL", "contact_set_claims", "hold_claims"]

#: tolerance of a load's equilibrium, cones, torques and model forces, relative to the load's size (Clarabel's answers)
HOLD_RTOL = 1e-6


def hold_claims(name: str, post: PostureResult, result: GraspResult, gripper: Gripper) -> list[Claim]:
    """The hold's claims of one posture (none when the problem has no disturbance set)."""
    from .verify import Claim

    spec = result.problem.solve.stage2.hold
    field = f"{name}.disturbances"
    if spec is None:
        ok = post.hold is None
        return [] if ok else [Claim(f"{name}.hold", False, None, "absent", "a hold without a disturbance set", field)]
    hold = post.hold
    if hold is None or hold.mode != spec.mode or [ld.name for ld in hold.loads] != list(spec.names):
        got = "none" if hold is None else f"{hold.mode}: {[ld.name for ld in hold.loads]}"
        detail = f"expected the {spec.mode} hold of {list(spec.names)}, got {got}"
        return [Claim(f"{name}.hold", False, None, "the problem's set and [solve] hold", detail, field)]
    out = []
    for k, (load, (_, w)) in enumerate(zip(hold.loads, spec.wrenches(), strict=True)):
        out.append(_load_claim(f"{field}[{k}]", load, w, post, result, gripper))
    if hold.mode == "passive":
        out.append(_passive_claim(f"{name}.hold", post, result, gripper))
    return out


def contact_set_claims(result: GraspResult) -> list[Claim]:
    """A stage-1 answer without postures (stage 2 not run): its contacts hold every load of the set (Clarabel)."""
    from ..holds import HoldInputs, reactive_hold
    from .verify import Claim

    spec, c = result.problem.solve.stage2.hold, result.contacts
    if spec is None or c is None or result.postures or result.status != "success":
        return []
    no_hand = [np.zeros((6, 0))] * c.n_contacts
    inputs = HoldInputs(c.model, c.points_m, c.normals, no_hand, c.com_m, np.zeros(0), c.normal_floor_N)
    miss = reactive_hold(inputs, spec.wrenches()).first_unheld()
    detail = "" if miss is None else f"{miss.name}: {miss.reason}"
    limit = "every load of the set held in the contacts' cones"
    return [Claim("stage1.disturbances", miss is None, None, limit, detail, "contacts")]


def _load_claim(
    field: str, load: LoadHold, w: FloatArray, post: PostureResult, result: GraspResult, gripper: Gripper
) -> Claim:
    """One load: the problem's own, in equilibrium, in the cones, its torques ``J^T`` of its forces, held."""
    from ..checks.posture import EFFORT_RTOL, coupling_problems
    from .verify import Claim

    c = result.contacts
    assert c is not None
    o = post.assignment
    points, normals = c.points_m[o], c.normals[o]
    scale = max(1.0, float(np.abs(w).max()), float(np.abs(load.forces_N).max(initial=0.0)))
    tol = HOLD_RTOL * scale
    problems = []
    if float(np.abs(load.wrench - w).max()) > tol:
        problems.append(f"its wrench {load.wrench.tolist()} is not the problem's {w.tolist()}")
    moments = load.torsions_Nm[:, None] * normals
    com = result.problem.object.com_m
    res = equilibrium_residual(points - com, load.forces_N, moments, w)
    if res > tol:
        problems.append(f"equilibrium residual {res:.3g} N, N m > {tol:.3g}")
    model = result.problem.contact
    cone = float(model.cone_violation(load.forces_N, load.torsions_Nm, normals).max(initial=0.0))
    least = float(np.min(-np.sum(load.forces_N * normals, axis=1)))
    if cone > tol:
        problems.append(f"a force {cone:.3g} N outside its cone")
    if least < c.normal_floor_N - tol:
        problems.append(f"a normal force {least:.6g} N below the squeeze margin {c.normal_floor_N:.6g} N")
    wrenches = np.concatenate([load.forces_N, moments], axis=1)
    tau = gripper.pin_torques(post.base_transform, post.q, wrenches, points)
    gap = float(np.abs(tau - load.tau_Nm).max(initial=0.0))
    if gap > HOLD_RTOL * max(1.0, float(np.abs(tau).max(initial=0.0))):
        problems.append(f"its torques are {gap:.3g} N m from J^T w")
    use = _effort_use(tau, gripper, result)
    if abs(use - load.max_effort_use) > HOLD_RTOL * max(1.0, use):
        problems.append(f"effort use stored {load.max_effort_use:.6g}, recomputed {use:.6g}")
    if not load.held:
        problems.append(f"not held: {load.reason}")
    elif use > 1 + EFFORT_RTOL:
        problems.append(f"claimed held at {use:.4g} x the effort limits")
    problems += coupling_problems(gripper, post.base_transform, post.q, wrenches, points)
    detail = "; ".join(problems) or f"{load.name}: effort use {use:.3g}"
    return Claim(field, not problems, use, "held: equilibrium, cones, J^T f within effort", detail, field)


def _effort_use(tau: FloatArray, gripper: Gripper, result: GraspResult) -> float:
    """``max_j |tau_j| / (effort_fraction * effort_j)`` over the limited joints (0 when none is)."""
    from ..hands.gripper import torque_limits_Nm

    limit = torque_limits_Nm(gripper, result.problem.solve.stage2)
    usable = np.isfinite(limit) & (limit > 0)
    return float(np.max(np.abs(tau[usable]) / limit[usable], initial=0.0))


def _passive_claim(name: str, post: PostureResult, result: GraspResult, gripper: Gripper) -> Claim:
    """A passive hold: the hand's own stiffness, the model's forces at its setpoints, the task's load held too."""
    from ..holds import HoldInputs
    from ..holds.stiffness import (
        StiffnessModel,
        default_contact_stiffness,
        joint_stiffness,
        load_response,
        motion_problem,
    )
    from .verify import Claim

    hold = post.hold
    assert hold is not None and result.contacts is not None
    if hold.setpoints is None or hold.stiffness_Nm_per_rad is None or hold.contact_stiffness is None:
        return Claim(name, False, None, "setpoints and stiffness", "a passive hold without them", name)
    c, o = result.contacts, post.assignment
    J = gripper.pin_jacobians(post.base_transform, post.q, c.points_m[o])
    Kq, _ = joint_stiffness(np.asarray(gripper.effort, float), gripper.stiffness, gripper.prismatic_mask)
    inputs = HoldInputs(c.model, c.points_m[o], c.normals[o], J, c.com_m, np.zeros(gripper.nq), c.normal_floor_N)
    problems = _stiffness_problems(hold, Kq, default_contact_stiffness(inputs, Kq))
    delta, worst = hold.setpoints - post.q, 0.0
    sm = StiffnessModel.build(inputs, Kq, hold.contact_stiffness)  # the stored stiffness's model, built once
    for load in hold.loads:
        f, t, u = load_response(sm, inputs, delta, load.wrench)
        scale = max(1.0, float(np.abs(f).max(initial=0.0)))
        gap = max(float(np.abs(f - load.forces_N).max()), float(np.abs(t - load.torsions_Nm).max(initial=0.0)))
        worst = max(worst, gap / scale)
        if gap > HOLD_RTOL * scale:
            problems.append(f"{load.name}: stored forces {gap:.3g} N from the stiffness model's")
        problems += [f"{load.name}: {m}" for m in _motion_problems(u, load)]
    spec = result.problem.solve.stage2.hold
    assert spec is not None
    f0, t0, u0 = load_response(sm, inputs, delta, np.array(spec.task_wrench))
    problems += _task_load_problems(f0, t0, post, result, gripper)
    problems += [f"the task's own load: {m}" for m in [motion_problem(u0)] if m]
    limit = (
        f"<= {HOLD_RTOL:g} x |f| from A delta + B w, the hand's stiffness, the task's own load held, every "
        "predicted motion as stored and within the model's range"
    )
    return Claim(name, not problems, worst, limit, "; ".join(problems[:2]), name)


def _motion_problems(u: FloatArray, load: LoadHold) -> list[str]:
    """The stored twist is the model's, and within the model's range (a load claimed held)."""
    from ..holds.stiffness import motion_problem

    out = []
    gap = float(np.abs(u - load.displacement_m).max())
    if gap > HOLD_RTOL * max(1e-3, float(np.abs(u).max())):
        out.append(f"its stored twist is {gap:.3g} from the stiffness model's")
    beyond = motion_problem(u)
    if beyond and load.held:
        out.append(beyond)
    return out


def _stiffness_problems(hold: HoldReport, Kq: FloatArray, contact: ContactStiffness) -> list[str]:
    """Where the stored stiffnesses are not the hand's (``[gripper] stiffness`` or the default) and the default's."""
    stored = np.asarray(hold.stiffness_Nm_per_rad, float)
    same = np.isclose(stored, Kq, rtol=HOLD_RTOL, atol=0.0)
    out = [] if bool(np.all(same)) else [f"joint stiffness {stored.tolist()} is not the hand's {Kq.tolist()}"]
    assert hold.contact_stiffness is not None
    a, b = hold.contact_stiffness.to_dict(), contact.to_dict()
    if any(abs(a[k] - b[k]) > HOLD_RTOL * abs(b[k]) for k in b):
        out.append(f"contact stiffness {a} is not the model's {b}")
    return out


def _task_load_problems(
    f: FloatArray, t: FloatArray, post: PostureResult, result: GraspResult, gripper: Gripper
) -> list[str]:
    """The setpoints hold the task's own load as well: its model forces in the cones, its torques within effort."""
    from ..checks.posture import EFFORT_RTOL

    c = result.contacts
    assert c is not None
    o = post.assignment
    normals, scale = c.normals[o], max(1.0, float(np.abs(f).max(initial=0.0)))
    out = []
    if float(result.problem.contact.cone_violation(f, t, normals).max(initial=0.0)) > HOLD_RTOL * scale:
        out.append("the task's own load: a model force outside its cone")
    if float(np.min(-np.sum(f * normals, axis=1))) < c.normal_floor_N - HOLD_RTOL * scale:
        out.append("the task's own load: a normal force below the squeeze margin")
    tau = gripper.pin_torques(
        post.base_transform, post.q, np.concatenate([f, t[:, None] * normals], axis=1), c.points_m[o]
    )
    use = _effort_use(tau, gripper, result)
    if use > 1 + EFFORT_RTOL:
        out.append(f"the task's own load needs {use:.4g} x the effort limits")
    return out
