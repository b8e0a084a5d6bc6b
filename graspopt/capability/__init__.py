"""What a grasp withstands under the hand's joint torque limits.

:mod:`~graspopt.capability.fixed` the capability at a fixed posture (a
second-order cone program, Clarabel), :mod:`~graspopt.capability.coupled`
capability synthesis (contacts, forces and posture together, ``task.maximize_force``),
:mod:`~graspopt.capability.profile` the polar plot.
"""

from .coupled import CapabilitySynthesizer, CoupledCapabilityProblem
from .fixed import CapabilitySolver, capability, direction_wrench

__all__ = ["CapabilitySolver", "CapabilitySynthesizer", "CoupledCapabilityProblem", "capability", "direction_wrench"]
