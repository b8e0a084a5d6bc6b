"""Stage 1: where to touch and how hard (contact synthesis).

:mod:`~graspopt.stage1.nlp` the CasADi problem, :mod:`~graspopt.stage1.cones` the
cones as the optimisers pose them, :mod:`~graspopt.stage1.surrogate` DE's cheap
surrogate, :mod:`~graspopt.stage1.symmetry` the canonical member of a family,
:mod:`~graspopt.stage1.forces` the exact forces at fixed contacts (Clarabel's SOCP,
then :mod:`~graspopt.stage1.kkt` Newton on its KKT conditions),
:mod:`~graspopt.stage1.infeasible` and :mod:`~graspopt.stage1.certificates` what
backs an ``infeasible`` answer, :mod:`~graspopt.stage1.synthesizer` the solve.
"""

from .nlp import ContactBlock, Stage1Problem, contact_block
from .synthesizer import ContactSynthesizer, Stage1Result, polish

__all__ = ["ContactBlock", "ContactSynthesizer", "Stage1Problem", "Stage1Result", "contact_block", "polish"]
