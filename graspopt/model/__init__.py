"""The model layer: what a grasp problem is, validated, with no solver behind it.

Problems, tasks, contact models, options and the paper's case studies. Nothing
here imports CasADi or a stage; the stages import this.
"""

from .cases import CASE_STUDIES, case_study
from .contact import LIMIT_SURFACES, MODELS, ContactModel
from .hand import FingertipSpec, MimicJoint
from .options import CHARTS, POSTURE_OBJECTIVES, STABILITIES, DESettings, PostureOptions, SolveOptions, Stage1Options
from .presets import PRESETS, hands_table
from .problem import BUNDLED_GRIPPERS, GripperSpec, Problem, load_problem
from .task import Task

__all__ = [
    "BUNDLED_GRIPPERS",
    "CASE_STUDIES",
    "CHARTS",
    "LIMIT_SURFACES",
    "MODELS",
    "POSTURE_OBJECTIVES",
    "PRESETS",
    "STABILITIES",
    "ContactModel",
    "DESettings",
    "FingertipSpec",
    "GripperSpec",
    "MimicJoint",
    "PostureOptions",
    "Problem",
    "SolveOptions",
    "Stage1Options",
    "Task",
    "case_study",
    "hands_table",
    "load_problem",
]
