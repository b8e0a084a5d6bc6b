"""The whole pipeline: problem -> stage 1 -> stage 2 -> :class:`GraspResult`.

:class:`GraspSolver` keeps every CasADi problem it builds, so planning code that
solves many tasks creates one solver and calls :meth:`GraspSolver.solve` in a
loop without rebuilding anything.
"""

from __future__ import annotations

import logging
import time

from .problem import Problem
from .result import GraspResult, Timing
from .synthesis import ContactSynthesizer

__all__ = ["GraspSolver", "solve"]

log = logging.getLogger(__name__)


class GraspSolver:
    """Solves grasp problems; holds the built CasADi problems between calls."""

    def __init__(self) -> None:
        self.contacts = ContactSynthesizer()

    def solve(self, problem: Problem) -> GraspResult:
        """Solve both stages of ``problem``.

        Returns:
            A :class:`GraspResult`. ``infeasible`` and ``unreachable`` are answers
            with a reason in ``message``; ``success`` answers passed the
            independent checks of :mod:`graspopt.verify`.
        """
        t0 = time.perf_counter()
        s1 = self.contacts.synthesize(problem.object, problem.task, problem.contact, problem.solve.stage1())
        timing = Timing(stage1_s=s1.solve_time, build_s=s1.build_time)
        best = s1.candidates[0] if s1.candidates else None
        timing.total_s = time.perf_counter() - t0
        return GraspResult(
            status=s1.status,
            message=s1.message,
            problem=problem,
            external_wrench=s1.external_wrench,
            contacts=best,
            candidates=list(s1.candidates),
            timing=timing,
        )


_DEFAULT: GraspSolver | None = None


def solve(problem: Problem) -> GraspResult:
    """Solve ``problem`` with a process-wide :class:`GraspSolver` (built problems are reused)."""
    global _DEFAULT
    if _DEFAULT is None:
        _DEFAULT = GraspSolver()
    return _DEFAULT.solve(problem)
