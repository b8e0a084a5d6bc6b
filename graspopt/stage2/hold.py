"""The disturbance set at a posture and at fixed contacts: what stage 2 and the hand-first search ask of it.

* :func:`hold_posture`: how a verified posture holds every load of the problem's set
  (:class:`~graspopt.model.disturbances.HoldSpec`), reactive or passive
  (:mod:`graspopt.holds`), from Pinocchio's Jacobians at the contacts;
  :func:`~graspopt.stage2.posture.verify_posture` rejects a posture that does not hold them all.
* :func:`unheld_at_contacts`: the first load of the set that no forces in the contacts'
  (shrunk) cones hold, with the squeeze margin, whatever the hand: a contact set that fails it
  is dropped before any posture is solved (stage 1's answer to the set at fixed contacts, by Clarabel).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ..hands.gripper import Gripper, torque_limits_Nm
from ..model.disturbances import HoldSpec
from ..model.options import PostureOptions
from ..objects.shapes import Shape
from ..results.contact_set import ContactSet
from ..results.hold import HoldReport
from ..stage1.forces import least_forces

FloatArray = NDArray[np.float64]

__all__ = ["hold_posture", "set_forces", "unheld_at_contacts"]


def hold_posture(
    gripper: Gripper,
    base_T: FloatArray,
    q: FloatArray,
    order: list[int],
    contacts: ContactSet,
    options: PostureOptions,
) -> HoldReport:
    """How the posture ``(base_T, q)`` (fingertip ``i`` on contact ``order[i]``) holds ``options.hold``'s set.

    The effort limits are stage 2's (``effort_fraction * effort``; none with ``torque_limits = false``), the
    squeeze margin the contact set's own (:attr:`ContactSet.normal_floor_N`).
    """
    from ..holds import HoldInputs, joint_stiffness, passive_hold, reactive_hold

    spec = options.hold
    assert spec is not None
    points, normals = contacts.points_m[order], contacts.normals[order]
    inputs = HoldInputs(
        model=contacts.model,
        points_m=points,
        normals=normals,
        jacobians=gripper.pin_jacobians(base_T, q, points),
        com_m=contacts.com_m,
        effort_limit_Nm=torque_limits_Nm(gripper, options),
        min_normal_N=contacts.normal_floor_N,
        joint_names=tuple(gripper.joint_names),
        spring_Nm=gripper.spring_torques(q),
    )
    if spec.mode == "reactive":
        report = reactive_hold(inputs, spec.wrenches())
    else:
        stiffness, source = joint_stiffness(
            np.asarray(gripper.effort, float), gripper.stiffness, gripper.prismatic_mask, gripper.stiffness_source
        )
        report = passive_hold(inputs, spec.wrenches(), np.array(spec.task_wrench), stiffness, None, q, source)
    _one_way_loads(gripper, base_T, q, points, normals, report)
    return report


def _one_way_loads(
    gripper: Gripper, base_T: FloatArray, q: FloatArray, points: FloatArray, normals: FloatArray, report: HoldReport
) -> None:
    """A load whose forces need a one-way coupling's torque the wrong way is not held (its reason says which)."""
    if not gripper.one_way:
        return
    from ..checks.posture import coupling_problems

    for load in report.loads:
        wrenches = np.concatenate([load.forces_N, load.torsions_Nm[:, None] * normals], axis=1)
        bad = coupling_problems(gripper, base_T, q, wrenches, points)
        if bad and load.held:
            load.held, load.reason = False, bad[0]


def unheld_at_contacts(shape: Shape, contacts: ContactSet, spec: HoldSpec) -> str:
    """The first load of ``spec`` that no forces in the contacts' cones hold (its name and why), or ``""``."""
    return set_forces(shape, contacts, spec)[0]


def set_forces(shape: Shape, contacts: ContactSet, spec: HoldSpec) -> tuple[str, float]:
    """``(unheld, worst)``: the first load no forces in the cones hold, and the worst load's least forces.

    ``unheld`` is ``""`` when every load is held; ``worst`` is the largest over the loads of the least
    ``sum ||f_i||^2 + (t_i / L)^2`` [N^2] (stage 1's objective over the set, at these contacts; inf with an
    unheld load).
    """
    worst, L = 0.0, shape.characteristic_length
    for name, w in spec.wrenches():
        opt = least_forces(
            contacts.model,
            contacts.points_m,
            contacts.normals,
            shape.wrench_about_origin(w),
            L,
            contacts.normal_floor_N,
        )
        if not opt.optimal:
            why = f"{name} ({', '.join(f'{x:.3g}' for x in w)} N, N m): no forces in the contacts' cones hold it"
            return why, float("inf")
        worst = max(worst, float(np.sum(opt.forces_N**2) + np.sum((opt.torsions_Nm / L) ** 2)))
    return "", worst
