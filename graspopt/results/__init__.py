"""What graspopt answers: contact sets, postures, capability and the whole result, with its JSON.

Results keep their data and compute their residuals, margins and quality from
it; :meth:`GraspResult.from_json` reads a result file back.
"""

from .capability import Capability
from .contact_set import ContactSet
from .grasp import FORMAT, REASON_CODES, STATUSES, GraspResult, Timing, to_jsonable
from .posture import PostureResult

__all__ = [
    "FORMAT",
    "REASON_CODES",
    "STATUSES",
    "Capability",
    "ContactSet",
    "GraspResult",
    "PostureResult",
    "Timing",
    "to_jsonable",
]
