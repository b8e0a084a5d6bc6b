"""graspopt: model-based grasp synthesis.

Stage 1 finds where fingertips should touch an object and how hard they should
push; stage 2 finds the gripper posture that puts them there with the least
joint torque. See DESIGN.md in the repository for the formulation.
"""

from .contacts import ContactModel
from .errors import FrameNotFound, GraspoptError, GripperError, ProblemError, SolverError, UnsupportedJoint, URDFError
from .objects import Box, Cylinder, Ellipsoid, Shape, Sphere, Superquadric, make_shape
from .problem import GripperSpec, Problem, SolveOptions, load_problem
from .result import GraspResult, PostureResult
from .solver import GraspSolver, solve
from .synthesis import ContactSet, ContactSynthesizer, Stage1Options, Stage1Result
from .task import Task

__version__ = "0.1.0"

__all__ = [
    "Box",
    "ContactModel",
    "ContactSet",
    "ContactSynthesizer",
    "Cylinder",
    "Ellipsoid",
    "FrameNotFound",
    "GraspResult",
    "GraspSolver",
    "GraspoptError",
    "GripperError",
    "GripperSpec",
    "PostureResult",
    "Problem",
    "ProblemError",
    "Shape",
    "SolveOptions",
    "SolverError",
    "Sphere",
    "Stage1Options",
    "Stage1Result",
    "Superquadric",
    "Task",
    "URDFError",
    "UnsupportedJoint",
    "__version__",
    "load_problem",
    "make_shape",
    "solve",
]
