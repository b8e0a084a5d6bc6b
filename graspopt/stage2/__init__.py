"""Stage 2: how the hand gets there (posture synthesis).

The hand itself (URDF, kinematics, collision model) is :mod:`graspopt.hands`;
:mod:`~graspopt.stage2.nlp` the problem, :mod:`~graspopt.stage2.seeding` its
first population, :mod:`~graspopt.stage2.posture` the solve.
"""

from ..hands import Gripper, HandKinematics, two_finger_urdf
from .nlp import PostureProblem, reach_constraints
from .posture import PostureSolver, Stage2Result, verify_posture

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
