"""Independent checks of answers, in plain numpy, scipy, Pinocchio and coal (no CasADi, no solver values).

:mod:`~graspopt.checks.contacts` checks a stage-1 answer, :mod:`~graspopt.checks.quality`
rates it (force closure: rank 6 and an internal force inside every cone; Ferrari-Canny epsilon). Every
``success`` graspopt reports has passed these checks.
"""

from .contacts import ContactCheck, check_contact_set, check_contacts, equilibrium_residual
from .quality import ForceClosure, ferrari_canny, force_closure, grasp_matrix, primitive_wrenches

__all__ = [
    "ContactCheck",
    "ForceClosure",
    "check_contact_set",
    "check_contacts",
    "equilibrium_residual",
    "ferrari_canny",
    "force_closure",
    "grasp_matrix",
    "primitive_wrenches",
]
