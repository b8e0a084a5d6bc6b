"""Holds of a disturbance set at a fixed posture: reactive (per-load forces) and passive (one setpoint).

* :func:`reactive_hold`: a torque-controlled hand commands each load's own forces, the ones of
  least effort use (:mod:`graspopt.holds.reactive`);
* :func:`passive_hold`: a position-controlled hand gets one setpoint for the task and all the
  loads, which its stiffness shares (:mod:`graspopt.holds.passive`, by the stiffness model of
  :mod:`graspopt.holds.stiffness`).

Both take plain arrays (:class:`HoldInputs`) and return a :class:`~graspopt.results.hold.HoldReport`.
"""

from __future__ import annotations

from .passive import TASK_LOAD, passive_hold
from .reactive import NO_FORCES, reactive_hold
from .stiffness import (
    DEFAULT_STIFFNESS_RAD,
    HoldInputs,
    StiffnessModel,
    contact_compliance,
    default_contact_stiffness,
    grasp_matrix,
    hand_jacobian,
    inverse_stiffness,
    joint_stiffness,
    model_response,
    motion_problem,
)

__all__ = [
    "DEFAULT_STIFFNESS_RAD",
    "NO_FORCES",
    "TASK_LOAD",
    "HoldInputs",
    "StiffnessModel",
    "contact_compliance",
    "default_contact_stiffness",
    "grasp_matrix",
    "hand_jacobian",
    "inverse_stiffness",
    "joint_stiffness",
    "model_response",
    "motion_problem",
    "passive_hold",
    "reactive_hold",
]
