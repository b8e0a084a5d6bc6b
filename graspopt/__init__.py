"""graspopt: model-based grasp synthesis.

Stage 1 finds where fingertips should touch an object and how hard they should
push; stage 2 finds the gripper posture that puts them there with the least
joint torque, within the actuators' limits. See docs/DESIGN.md in the
repository for the formulation and the layout:

* :mod:`graspopt.model` what a problem is (no solver behind it);
* :mod:`graspopt.objects` the shapes; :mod:`graspopt.results` the answers;
* :mod:`graspopt.stage1`, :mod:`graspopt.stage2`, :mod:`graspopt.capability` the solvers;
* :mod:`graspopt.checks` the independent verification;
* :mod:`graspopt.pipeline` the whole pipeline; :mod:`graspopt.viz` the viewer; :mod:`graspopt.cli` the command.
"""

from typing import TYPE_CHECKING, Any

__version__ = "0.2.0"

from .errors import (
    FrameNotFound,
    GraspoptError,
    GripperError,
    ProblemError,
    ResultError,
    SolverError,
    UnsupportedJoint,
    URDFError,
)
from .model import (
    ContactModel,
    DESettings,
    GripperSpec,
    PostureOptions,
    Problem,
    SolveOptions,
    Stage1Options,
    Task,
    case_study,
    load_problem,
)
from .objects import Box, Cylinder, Ellipsoid, Shape, Sphere, Superquadric, make_shape
from .results import Capability, ContactSet, GraspResult, PostureResult

if TYPE_CHECKING:
    from .pipeline import GraspSolver, solve
    from .stage1 import ContactSynthesizer, Stage1Result

#: names whose modules build on CasADi, imported on first use so that ``import graspopt.model`` stays light
_LAZY = {"GraspSolver": "pipeline", "solve": "pipeline", "ContactSynthesizer": "stage1", "Stage1Result": "stage1"}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module 'graspopt' has no attribute {name!r}")


__all__ = [
    "Box",
    "Capability",
    "ContactModel",
    "ContactSet",
    "ContactSynthesizer",
    "Cylinder",
    "DESettings",
    "Ellipsoid",
    "FrameNotFound",
    "GraspResult",
    "GraspSolver",
    "GraspoptError",
    "GripperError",
    "GripperSpec",
    "PostureOptions",
    "PostureResult",
    "Problem",
    "ProblemError",
    "ResultError",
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
    "case_study",
    "load_problem",
    "make_shape",
    "solve",
]
