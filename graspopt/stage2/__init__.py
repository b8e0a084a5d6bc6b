"""Stage 2: how the hand gets there (posture synthesis).

:mod:`~graspopt.stage2.gripper` the URDF through Pinocchio,
:mod:`~graspopt.stage2.kinematics` its CasADi kinematics,
:mod:`~graspopt.stage2.collision` the optimiser's collision spheres,
:mod:`~graspopt.stage2.two_finger` the paper's hand,
:mod:`~graspopt.stage2.nlp` the problem, :mod:`~graspopt.stage2.seeding` its
first population, :mod:`~graspopt.stage2.posture` the solve.
"""

from .gripper import Gripper
from .kinematics import HandKinematics
from .nlp import PostureProblem, reach_constraints
from .posture import PostureSolver, Stage2Result, verify_posture
from .two_finger import two_finger_urdf

__all__ = [
    "Gripper",
    "HandKinematics",
    "PostureProblem",
    "PostureSolver",
    "Stage2Result",
    "reach_constraints",
    "two_finger_urdf",
    "verify_posture",
]
