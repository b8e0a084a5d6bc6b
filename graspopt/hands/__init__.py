"""The hand: a URDF through Pinocchio, its CasADi kinematics and its collision model.

One home for the hand, below the stages and the checks that use it:
:mod:`~graspopt.hands.gripper` loads the URDF (fingertips, coupled joints,
limits, collision geometry), :mod:`~graspopt.hands.kinematics` builds its CasADi
kinematics, :mod:`~graspopt.hands.collision` the optimiser's collision spheres
and :mod:`~graspopt.hands.two_finger` the paper's hand.
"""

from .gripper import Gripper
from .kinematics import HandKinematics
from .two_finger import two_finger_urdf

__all__ = ["Gripper", "HandKinematics", "two_finger_urdf"]
