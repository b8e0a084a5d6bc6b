"""What graspopt answers: contact sets, postures, capability and the whole result, with its JSON.

Results keep their data and compute their residuals, margins and quality from
it; :meth:`GraspResult.from_json` reads a result file back and verifies it
(:mod:`graspopt.results.verify`: every claim of its status recomputed from its
own problem, a :class:`Verification` of :class:`Claim` s).
"""

from .capability import Capability
from .contact_set import ContactSet
from .grasp import FORMAT, REASON_CODES, STATUSES, GraspResult, Timing, to_jsonable
from .posture import PostureResult
from .verify import Claim, ResultRefused, Verification

__all__ = [
    "FORMAT",
    "REASON_CODES",
    "STATUSES",
    "Capability",
    "Claim",
    "ContactSet",
    "GraspResult",
    "PostureResult",
    "ResultRefused",
    "Timing",
    "Verification",
    "to_jsonable",
]
