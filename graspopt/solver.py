"""The whole pipeline: problem -> stage 1 -> stage 2 -> :class:`GraspResult`.

:class:`GraspSolver` keeps every CasADi problem and gripper it builds, so
planning code that solves many tasks creates one solver and calls
:meth:`GraspSolver.solve` in a loop without rebuilding anything.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import replace
from typing import Any

import numpy as np

from .capability import Capability, CapabilitySolver, CoupledCapabilityProblem, direction_wrench
from .gripper import Gripper, euler_zyx
from .posture import PostureOptions, PostureSolver
from .problem import GripperSpec, Problem
from .result import GraspResult, PostureResult, Timing
from .synthesis import ContactSet, ContactSynthesizer
from .verify import check_contact_set

__all__ = ["GraspSolver", "solve"]

log = logging.getLogger(__name__)


class GraspSolver:
    """Solves grasp problems; holds the built CasADi problems between calls."""

    def __init__(self) -> None:
        self.contacts = ContactSynthesizer()
        self.postures = PostureSolver()
        self.capability = CapabilitySolver()
        self._grippers: dict[tuple[str, tuple[str, ...]], Gripper] = {}
        self._coupled: dict[tuple[Any, ...], CoupledCapabilityProblem] = {}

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

    def solve(self, problem: Problem, warm_start: GraspResult | None = None) -> GraspResult:
        """Solve both stages of ``problem``.

        Stage 2 tries the stage-1 candidates best first and stops at the first
        one a posture reaches. ``warm_start``, a previous result for the same
        object, gripper and contact model, starts both stages from its answer
        (a planner re-solving for a changed task); where those starts verify,
        the global search is skipped.

        Returns:
            A :class:`GraspResult`. ``infeasible`` and ``unreachable`` are answers
            with a reason in ``message``; ``success`` answers passed the
            independent checks of :mod:`graspopt.verify` and Pinocchio.

        Raises:
            GripperError: the gripper cannot be loaded (before any solving).
        """
        if problem.task.maximize_force is not None:
            return self._maximize_force(problem)
        t0 = time.perf_counter()
        gripper = self.gripper(problem.gripper) if problem.solve.posture else None
        warm_c = warm_start.contacts if warm_start is not None else None
        s1 = self.contacts.synthesize(
            problem.object, problem.task, problem.contact, problem.solve.stage1(), warm_start=warm_c
        )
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
            warm_p = warm_start.postures[0] if warm_start is not None and warm_start.postures else None
            for k, cand in enumerate(s1.candidates):
                s2 = self.postures.solve(gripper, problem.object, cand, opts, warm_start=warm_p if k == 0 else None)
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

    # -- wrench capability -----------------------------------------------------------------
    def capability_of(self, result: GraspResult, direction: Any, posture: int = 0) -> Capability:
        """Capability of a solved grasp at one of its postures along ``direction``.

        ``direction`` is a force direction (3) or a wrench direction (6); the
        grasp holds ``result.external_wrench + alpha * direction``.
        """
        if result.contacts is None or not result.postures:
            raise ValueError(f"capability needs a grasp with a posture; this result is {result.status}")
        gripper = self.gripper(result.problem.gripper)
        return self.capability.at_posture(
            gripper,
            result.contacts,
            result.postures[posture],
            result.problem.contact,
            result.external_wrench,
            direction,
        )

    def _maximize_force(self, problem: Problem) -> GraspResult:
        """``task.maximize_force``: contacts, forces and posture chosen together to maximise alpha.

        Seeds: the two-stage grasps of the task and of the task with extra force
        along the direction; each seed's capability (convex, at its posture) is
        a lower bound, and the coupled NLP starts from every seed. The answer
        is never below the best seed's capability.
        """
        t0 = time.perf_counter()
        d3 = problem.task.maximize_force
        assert d3 is not None
        d = direction_wrench(d3)
        base_task = replace(problem.task, maximize_force=None)
        gripper = self.gripper(problem.gripper)
        first = self.solve(replace(problem, task=base_task))
        timing = first.timing
        if not first.found:
            first.message = f"no two-stage grasp of the task to start from: {first.message}"
            return first
        seeds: list[tuple[ContactSet, PostureResult, Capability]] = []

        def add_seeds(res: GraspResult) -> None:
            for post in res.postures:
                assert res.contacts is not None
                cap = self.capability.at_posture(gripper, res.contacts, post, problem.contact, first.external_wrench, d)
                if cap.status == "success":
                    seeds.append((res.contacts, post, cap))

        add_seeds(first)
        two_stage_alpha = max((s[2].alpha for s in seeds), default=0.0)
        for frac in (0.5, 1.0):
            extra = frac * two_stage_alpha
            if extra <= 0:
                continue
            r = self.solve(replace(problem, task=replace(base_task, force_N=base_task.force_N + extra * d[:3])))
            timing.stage1_s += r.timing.stage1_s
            timing.stage2_s += r.timing.stage2_s
            if r.found:
                add_seeds(r)
        if not seeds:
            first.message = "no posture of the two-stage grasps holds any extra force along the direction"
            return first
        seeds.sort(key=lambda s: -s[2].alpha)
        shape, model = problem.object, problem.contact
        key = (
            str(gripper.urdf_path),
            gripper.fingertips,
            type(shape),
            model.effective_kind,
            model.limit_surface,
            problem.solve.stability,
        )
        if key not in self._coupled:
            self._coupled[key] = CoupledCapabilityProblem(
                gripper, type(shape), len(shape.unit_params()), model, problem.solve.stability
            )
            timing.build_s += self._coupled[key].solver.build_time
        nlp = self._coupled[key]
        L = shape.characteristic_length
        G = gripper.size_m
        F_s = float(gripper.effort.max()) / G
        w0 = first.external_wrench
        scale = np.array([F_s] * 3 + [F_s * L] * 3)
        popts = self.posture_options(problem)
        best: tuple[float, ContactSet, PostureResult] | None = None
        t_c = time.perf_counter()
        for contacts, post, cap in seeds[:4]:
            order = post.assignment
            pts = contacts.points_m[order]
            patches = contacts.patches[order]
            nrm = contacts.normals[order]
            x_vars = model.to_contact_variables(cap.forces_N[order] / F_s, cap.torsions_Nm[order] / (F_s * L), nrm)
            z0 = model.to_polar(x_vars, nrm, model.mu_eff, model.torsion_eff_m / L)
            lam = contacts.internal[order] if contacts.internal is not None else np.ones((len(pts), model.n_vars))
            T = post.base_transform
            xb = np.concatenate([T[:3, 3] / G, euler_zyx(T[:3, :3])])
            q = np.array([post.joints[j] for j in gripper.joint_names])
            parts = [(pts / L).ravel(), z0.ravel()]
            if problem.solve.stability == "force_closure":
                parts.append(lam.ravel())
            x0 = np.concatenate([*parts, xb, q, [cap.alpha / F_s]])
            pp = [shape.patch_params(int(k)) for k in patches]
            p = np.concatenate(
                [
                    w0 / scale,
                    d / scale * F_s,
                    [model.mu_eff, model.torsion_eff_m / L, problem.solve.min_contact_distance_m / L],
                    shape.unit_params(),
                    *pp,
                    [L, problem.solve.clearance_m, problem.solve.manipulability_floor, F_s],
                    gripper.effort,
                ]
            )
            out = nlp.solver.solve(x0, p, nlp.lbx, nlp.ubx)
            candidates = [(cap.alpha, contacts, post)]
            if out.converged:
                found = self._coupled_answer(nlp, out.x, p, problem, gripper, patches, w0, d, F_s, popts)
                if found is not None:
                    candidates.append(found)
            for cand in candidates:
                if best is None or cand[0] > best[0] + 1e-9:
                    best = cand
        assert best is not None
        _, contacts, post = best
        cap = self.capability.at_posture(gripper, contacts, post, model, w0, d)
        held = w0 + cap.alpha * d
        # report the grasp at its limit: the forces that hold w0 + alpha d, and their torques
        limit = replace(contacts, forces_N=cap.forces_N, torsions_Nm=cap.torsions_Nm)
        q = np.array([post.joints[j] for j in gripper.joint_names])
        wrench = np.concatenate([limit.forces_N, limit.moments_Nm], axis=1)[post.assignment]
        tau = gripper.pin_torques(post.base_transform, q, wrench)
        post = replace(
            post,
            torques={n: float(v) for n, v in zip(gripper.joint_names, tau, strict=True)},
            objective=float(np.abs(tau).max()),
        )
        cap.extra = {"two_stage_alpha": two_stage_alpha, "synthesis": "coupled"}
        timing.stage2_s += time.perf_counter() - t_c
        timing.total_s = time.perf_counter() - t0
        return GraspResult(
            status="success",
            message=f"the grasp holds {cap.alpha:.6g} N along {np.round(d3, 6).tolist()} on top of the task "
            f"(two-stage grasp: {two_stage_alpha:.6g} N); limited by {cap.limiting}",
            problem=problem,
            external_wrench=held,
            contacts=limit,
            candidates=[limit],
            postures=[post],
            capability=cap.to_dict(),
            timing=timing,
        )

    def _coupled_answer(
        self,
        nlp: CoupledCapabilityProblem,
        x: np.ndarray,
        p: np.ndarray,
        problem: Problem,
        gripper: Gripper,
        patches: np.ndarray,
        w0: np.ndarray,
        d: np.ndarray,
        F_s: float,
        popts: Any,
    ) -> tuple[float, ContactSet, PostureResult] | None:
        """Polish and verify a coupled solution; None when it fails a check."""
        shape, model = problem.object, problem.contact
        L, G = shape.characteristic_length, gripper.size_m
        n = nlp.n
        alpha = float(x[-1]) * F_s
        P_hat, F_hat, T_hat = (np.asarray(v) for v in nlp._unpack(x, p))
        w_ext = w0 + alpha * d
        cs = self.contacts.polish(shape, model, w_ext, P_hat.T, F_hat.T, T_hat.ravel(), patches, F_s)
        chk = check_contact_set(
            shape,
            model,
            w_ext,
            cs,
            min_distance_m=problem.solve.min_contact_distance_m,
            require_force_closure=problem.solve.stability == "force_closure",
        )
        if not chk.ok:
            log.info("coupled capability answer rejected: %s", "; ".join(chk.problems))
            return None
        cs.objective = float(np.sum(cs.forces_N**2) + np.sum((cs.torsions_Nm / L) ** 2))
        cs.equilibrium_residual = chk.equilibrium_residual
        cs.force_closure = chk.force_closure
        off = nlp.nc
        base = np.concatenate([x[off : off + 3] * G, x[off + 3 : off + 6]])
        q = x[off + 6 : off + 6 + gripper.nq]
        wrench = np.concatenate([cs.forces_N, cs.moments_Nm], axis=1)
        post = self.postures.verify(
            gripper, shape, base, q, list(range(n)), wrench, cs.points_m, popts, tau_max=gripper.effort
        )
        if post is None:
            return None
        if math.isnan(alpha):
            return None
        return alpha, cs, post


_DEFAULT: GraspSolver | None = None


def solve(problem: Problem) -> GraspResult:
    """Solve ``problem`` with a process-wide :class:`GraspSolver` (built problems are reused)."""
    global _DEFAULT
    if _DEFAULT is None:
        _DEFAULT = GraspSolver()
    return _DEFAULT.solve(problem)
