"""Grasps that start from the hand: antipodal pairs and closing fingers made into verified grasps.

See :mod:`graspopt.grasps.candidates` (where the hand could touch) and
:mod:`graspopt.grasps.search` (forces, posture and checks of each candidate).
"""

from .candidates import Candidate, antipodal_candidates, closing_candidates, pad_candidates, tip_gap_range_m
from .search import HandFirst, HandFirstResult, distinct_from

__all__ = [
    "Candidate",
    "HandFirst",
    "HandFirstResult",
    "antipodal_candidates",
    "closing_candidates",
    "distinct_from",
    "pad_candidates",
    "tip_gap_range_m",
]
