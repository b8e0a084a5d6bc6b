"""The whole pipeline: problem -> stage 1 -> stage 2 -> :class:`GraspResult`.

:class:`GraspSolver` keeps every CasADi problem and gripper it builds, so
planning code that solves many tasks creates one solver and calls
:meth:`GraspSolver.solve` in a loop without rebuilding anything.
"""

from __future__ import annotations

import logging
import time

from .gripper import Gripper
from .posture import PostureOptions, PostureSolver
from .problem import GripperSpec, Problem
from .result import GraspResult, Timing
from .synthesis import ContactSynthesizer

__all__ = ["GraspSolver", "solve"]

log = logging.getLogger(__name__)


class GraspSolver:
    """Solves grasp problems; holds the built CasADi problems between calls."""

    def __init__(self) -> None:
        self.contacts = ContactSynthesizer()
        self.postures = PostureSolver()
        self._grippers: dict[tuple[str, tuple[str, ...]], Gripper] = {}

    def gripper(self, spec: GripperSpec) -> Gripper:
        """The (cached) gripper of ``spec``.

        Raises:
            GripperError: a missing or broken URDF, unknown fingertip frames.
        """
        key = (str(spec.urdf_path), spec.fingertips)
        if key not in self._grippers:
            self._grippers[key] = Gripper(spec.urdf_path, spec.fingertips)
        return self._grippers[key]

    @staticmethod
    def posture_options(problem: Problem) -> PostureOptions:
        """The stage-2 options of ``problem``."""
        s = problem.solve
        return PostureOptions(
            objective=s.posture_objective,
            starts=s.posture_starts,
            max_postures=s.postures,
            clearance_m=s.clearance_m,
            manipulability_floor=s.manipulability_floor,
            seed=s.seed,
        )

    def solve(self, problem: Problem) -> GraspResult:
        """Solve both stages of ``problem``.

        Stage 2 tries the stage-1 candidates best first and stops at the first
        one a posture reaches.

        Returns:
            A :class:`GraspResult`. ``infeasible`` and ``unreachable`` are answers
            with a reason in ``message``; ``success`` answers passed the
            independent checks of :mod:`graspopt.verify` and Pinocchio.

        Raises:
            GripperError: the gripper cannot be loaded (before any solving).
        """
        t0 = time.perf_counter()
        gripper = self.gripper(problem.gripper) if problem.solve.posture else None
        s1 = self.contacts.synthesize(problem.object, problem.task, problem.contact, problem.solve.stage1())
        timing = Timing(stage1_s=s1.solve_time, build_s=s1.build_time)
        result = GraspResult(
            status=s1.status,
            message=s1.message,
            problem=problem,
            external_wrench=s1.external_wrench,
            contacts=s1.candidates[0] if s1.candidates else None,
            candidates=list(s1.candidates),
            timing=timing,
        )
        if s1.found and gripper is not None:
            reasons = []
            opts = self.posture_options(problem)
            for k, cand in enumerate(s1.candidates):
                s2 = self.postures.solve(gripper, problem.object, cand, opts)
                timing.stage2_s += s2.solve_time - s2.build_time
                timing.build_s += s2.build_time
                if s2.postures:
                    result.contacts, result.postures = cand, s2.postures
                    if k > 0:
                        result.message = (
                            f"the best {k} stage-1 contact set(s) are unreachable; this is candidate {k + 1}"
                            + (f"; {s1.message}" if s1.message else "")
                        )
                    break
                reasons.append(s2.message)
            else:
                result.status = "unreachable"
                result.message = (
                    f"no posture of {gripper.name} reaches any of the {len(s1.candidates)} stage-1 contact set(s): "
                    + reasons[0]
                )
        timing.total_s = time.perf_counter() - t0
        return result


_DEFAULT: GraspSolver | None = None


def solve(problem: Problem) -> GraspResult:
    """Solve ``problem`` with a process-wide :class:`GraspSolver` (built problems are reused)."""
    global _DEFAULT
    if _DEFAULT is None:
        _DEFAULT = GraspSolver()
    return _DEFAULT.solve(problem)
