"""Stage 2 (paper stages 11-17): how the gripper reaches the contacts.

The NLP is :mod:`graspopt.stage2.nlp`. Solve: differential evolution over the
base pose and joints on the NLP's own functions as a penalty surrogate
(vectorised by CasADi's ``map``), its first population fitted to the contacts
(:mod:`graspopt.stage2.seeding`), then IPOPT from ``K`` distinct members, for
every fingertip-to-contact assignment. Every posture IPOPT returns is
re-verified by :mod:`graspopt.checks.posture` (Pinocchio and coal alone).

When no posture holds the contacts within the effort limits, stage 2 solves
again with the limits as a report only: if that finds a posture, the answer
says which joints would need how much torque (``over_effort``).
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..checks.posture import EFFORT_RTOL, check_posture
from ..model.options import PostureOptions
from ..multistart import de_population, select_distinct
from ..objects.shapes import Shape
from ..results.contact_set import ContactSet
from ..results.posture import PostureResult
from ..rotations import pose_from_zyx, zyx_from_matrix
from .gripper import Gripper
from .nlp import PostureProblem, inverse_limits
from .seeding import aligned_seeds, base_frame_tips

FloatArray = NDArray[np.float64]

__all__ = ["PostureSolver", "Stage2Result", "verify_posture"]

log = logging.getLogger(__name__)

#: Pinocchio's prismatic joint models (the others stage 2 supports are revolute)
PRISMATIC = frozenset({"JointModelPX", "JointModelPY", "JointModelPZ", "JointModelPrismaticUnaligned"})


@dataclass
class Stage2Result:
    """Postures for one contact set.

    Attributes:
        postures: verified postures, best first.
        message: why there are none, when there are none.
        reason_code: ``too_far_apart``, ``over_effort`` or ``no_posture`` when there are none.
        solve_time: wall time [s].
        build_time: time spent building CasADi problems in this call [s].
        outcomes: IPOPT statuses.
    """

    postures: list[PostureResult]
    message: str
    solve_time: float
    build_time: float = 0.0
    reason_code: str = ""
    outcomes: list[str] = field(default_factory=list)


def verify_posture(
    gripper: Gripper,
    shape: Shape,
    base: FloatArray,
    q_raw: FloatArray,
    order: list[int],
    contacts: ContactSet,
    options: PostureOptions,
) -> PostureResult | None:
    """Re-check a posture with Pinocchio and coal only; the posture, or None if it fails.

    ``base`` is ``[x, y, z, yaw, pitch, roll]``; fingertip ``i`` touches contact ``order[i]``.
    """
    q = np.clip(q_raw, gripper.lower, gripper.upper)
    T = pose_from_zyx(base[:3], base[3:6])
    limits = inverse_limits(gripper, options)
    effort = np.where(limits > 0, 1.0 / np.where(limits > 0, limits, 1.0), np.inf)
    chk = check_posture(
        gripper,
        shape,
        T,
        q,
        gripper.tip_targets(contacts.points_m[order], contacts.normals[order]),
        contacts.wrenches[order],
        points_m=contacts.points_m[order],
        manipulability_floor=options.manipulability_floor,
        effort_Nm=effort if options.torque_limits else None,
    )
    if np.any(np.abs(q_raw - q) > 1e-9):
        chk.problems.append("joint limit exceeded")
    if chk.problems:
        log.info("stage 2 posture rejected: %s", "; ".join(chk.problems))
        return None
    tau = chk.tau_Nm
    obj = float(np.abs(tau).max()) if options.objective == "max_torque" else float(np.sum(tau**2))
    return PostureResult(
        joint_names=tuple(gripper.joint_names),
        q=q,
        base_position_m=np.asarray(base[:3], float).copy(),
        base_zyx_rad=zyx_from_matrix(T[:3, :3]),  # the same rotation, its angles in scipy's canonical range
        tau_Nm=tau,
        effort_Nm=np.asarray(gripper.effort, float),
        assignment=list(order),
        fingertip_error_m=chk.fingertip_error_m,
        clearance_m=chk.clearance_m,
        manipulability=chk.manipulability,
        objective=obj,
        **gripper.posture_details(T, q, contacts.wrenches[order], contacts.points_m[order]),
    )


@dataclass
class _Attempt:
    """One stage-2 solve of one contact set: what every start shares."""

    gripper: Gripper
    shape: Shape
    contacts: ContactSet
    options: PostureOptions
    nlp: PostureProblem
    found: list[PostureResult] = field(default_factory=list)
    outcomes: list[str] = field(default_factory=list)

    def parameters(self, order: list[int]) -> FloatArray:
        c = self.contacts
        pts = c.points_m[order]
        targets = self.gripper.tip_targets(pts, c.normals[order])
        return self.nlp.parameters(self.shape, targets, c.wrenches[order], self.options, pts)

    def start(self, x0: FloatArray, p: FloatArray, order: list[int]) -> PostureResult | None:
        """One IPOPT start from ``x0 = [t/G, yaw, pitch, roll, q]``; the verified posture or None."""
        nlp = self.nlp
        out = nlp.solver.solve(nlp.start_vector(x0, p), p, nlp.lbx, nlp.ubx)
        self.outcomes.append(out.status)
        if not out.converged:
            return None
        base = np.concatenate([out.x[0:3] * nlp.G, out.x[3:6]])
        post = verify_posture(
            self.gripper, self.shape, base, out.x[6 : 6 + self.gripper.nq], order, self.contacts, self.options
        )
        if post is not None:
            post.time_s = out.solve_time
            self.found.append(post)
        return post

    def bounds(self) -> tuple[FloatArray, FloatArray]:
        """DE's search box: the base within reach of the object, joints within their limits."""
        G, g = self.nlp.G, self.gripper
        reach = (self.shape.characteristic_length + G) / G * 1.5
        lo = np.concatenate([[-reach] * 3, [-math.pi, -math.pi / 2, -math.pi], g.lower])
        hi = np.concatenate([[reach] * 3, [math.pi, math.pi / 2, math.pi], g.upper])
        return lo, hi

    def assignment(self, a: int, order: list[int]) -> None:
        """DE, then IPOPT multistart, for fingertip ``i`` on contact ``order[i]``."""
        options, nlp = self.options, self.nlp
        p = self.parameters(order)
        lo, hi = self.bounds()
        fitted = np.clip(
            aligned_seeds(
                self.gripper,
                self.gripper.tip_targets(self.contacts.points_m[order], self.contacts.normals[order]),
                nlp.G,
                options.seed + a,
            ),
            lo,
            hi,
        )
        size = options.de.popsize * len(lo)
        init = fitted[np.argsort(nlp.surrogate(fitted, p), kind="stable")[:size]]
        members, _ = de_population(
            lambda u: nlp.surrogate(lo + u * (hi - lo), p),
            len(lo),
            options.seed + a,
            options.de,
            init=(init - lo) / (hi - lo),
        )
        cand = list(lo + members * (hi - lo))
        best_here: list[float] = []
        for k in select_distinct(cand, lambda x, y: float(np.abs(x - y).max()), 0.3, options.starts):
            if options.agree and sum(1 for v in best_here if v <= min(best_here) * (1 + 1e-6)) >= options.agree:
                break
            post = self.start(cand[k], p, order)
            if post is not None:
                best_here.append(post.objective)

    def distinct(self) -> list[PostureResult]:
        out: list[PostureResult] = []
        for r in sorted(self.found, key=lambda r: r.objective):
            if not any(_same_posture(r, d) for d in out):
                out.append(r)
        return out[: self.options.max_postures]


class PostureSolver:
    """Stage 2 with its CasADi problems cached per (gripper, object kind, objective)."""

    def __init__(self) -> None:
        self._problems: dict[tuple[Any, ...], PostureProblem] = {}
        self._span: dict[int, float] = {}

    def problem(self, gripper: Gripper, shape: Shape, objective: str) -> tuple[PostureProblem, float]:
        """The (cached) NLP and the time spent building it now."""
        key = (id(gripper), type(shape), objective)
        if key not in self._problems:
            self._problems[key] = PostureProblem(gripper, type(shape), len(shape.unit_params()), objective)
            return self._problems[key], self._problems[key].build_time
        return self._problems[key], 0.0

    def max_span_m(self, gripper: Gripper) -> float:
        """Largest fingertip-to-fingertip distance of the hand, by sampling its joint space."""
        if id(gripper) not in self._span:
            qs = np.random.default_rng(0).uniform(gripper.lower, gripper.upper, (4000, gripper.nq))
            B = base_frame_tips(gripper, qs)
            n = B.shape[1]
            pairs = [(i, j) for i in range(n) for j in range(i + 1, n)]
            self._span[id(gripper)] = max(float(np.linalg.norm(B[:, i] - B[:, j], axis=1).max()) for i, j in pairs)
        return self._span[id(gripper)]

    def solve(
        self,
        gripper: Gripper,
        shape: Shape,
        contacts: ContactSet,
        options: PostureOptions,
        warm_start: PostureResult | None = None,
    ) -> Stage2Result:
        """Postures that put the fingertips on ``contacts`` with the least torque.

        Args:
            gripper: the gripper.
            shape: the object.
            contacts: the stage-1 contact set.
            options: how to pose and solve.
            warm_start: a previous posture (same gripper) to start IPOPT from;
                when that start gives a verified posture, DE and the other starts
                are skipped (planning loops).
        """
        t0 = time.perf_counter()
        n = len(gripper.tip_ids)
        if contacts.n_contacts != n:
            msg = f"{contacts.n_contacts} contacts but the gripper has {n} fingertips"
            return Stage2Result([], msg, 0.0, reason_code="no_posture")
        too_far = self._too_far_apart(gripper, contacts)
        if too_far:
            return Stage2Result([], too_far, time.perf_counter() - t0, reason_code="too_far_apart")
        nlp, build = self.problem(gripper, shape, options.objective)
        attempt = _Attempt(gripper, shape, contacts, options, nlp)
        if warm_start is not None and len(warm_start.assignment) == n:
            order = list(warm_start.assignment)
            x0 = np.concatenate([warm_start.base_position_m / nlp.G, warm_start.base_zyx_rad, warm_start.q])
            if attempt.start(x0, attempt.parameters(order), order) is not None:
                return Stage2Result(attempt.found, "", time.perf_counter() - t0, build, outcomes=attempt.outcomes)
        for a, perm in enumerate(gripper.assignments()):
            attempt.assignment(a, list(perm))
        postures = attempt.distinct()
        if postures:
            return Stage2Result(postures, "", time.perf_counter() - t0, build, outcomes=attempt.outcomes)
        code, msg, postures = self._why_none(attempt)
        return Stage2Result(postures, msg, time.perf_counter() - t0, build, code, attempt.outcomes)

    def _too_far_apart(self, gripper: Gripper, contacts: ContactSet) -> str:
        pts, n = contacts.points_m, contacts.n_contacts
        sep = max(float(np.linalg.norm(pts[i] - pts[j])) for i in range(n) for j in range(i + 1, n))
        span = self.max_span_m(gripper)
        if sep <= span * (1 + 1e-6):
            return ""
        return (
            f"the contacts are {sep:.3f} m apart but the fingertips of {gripper.name} span at most {span:.3f} m: "
            "the object is too large for the hand"
        )

    def _why_none(self, attempt: _Attempt) -> tuple[str, str, list[PostureResult]]:
        """Why no posture verified: ``(reason_code, message, [])``, over the effort limits or out of reach.

        With the limits on, and unless no posture could exceed them
        (:func:`_torque_bound_Nm`), stage 2 is solved again with them as a report only.
        Postures it finds within the limits (IPOPT missed them with the limits
        on) are the answer: ``("", "", postures)``.
        """
        options, gripper = attempt.options, attempt.gripper
        limited = inverse_limits(gripper, options) > 0
        limit = np.where(limited, np.asarray(gripper.effort, float) * options.effort_fraction, np.inf)
        if options.torque_limits and np.any(_torque_bound_Nm(gripper, attempt.contacts) > limit):
            free = self.solve(gripper, attempt.shape, attempt.contacts, replace(options, torque_limits=False))
            within = [r for r in free.postures if np.all(np.abs(r.tau_Nm) <= limit * (1 + EFFORT_RTOL))]
            if within:
                return "", "", within
            if free.postures:
                return "over_effort", _over_effort_message(free.postures, limit), []
        tried = f"IPOPT from {len(attempt.outcomes)} starts: {', '.join(sorted(set(attempt.outcomes)))}"
        return (
            "no_posture",
            (
                "no posture puts the fingertips on the contacts within the joint limits, clearance and manipulability "
                f"floor ({tried})"
            ),
            [],
        )


def _torque_bound_Nm(gripper: Gripper, contacts: ContactSet) -> FloatArray:
    """An upper bound of each ``|tau_j|`` over every posture and assignment [N m].

    A fingertip at most ``L`` (its chain's length from the root) from any joint's
    axis, with the largest contact force ``f`` and moment ``m``, loads a revolute
    joint by at most ``f L + m`` and a prismatic one by at most ``f``.
    """
    model = gripper.model
    f = float(np.linalg.norm(contacts.wrenches[:, :3], axis=1).max())
    m = float(np.linalg.norm(contacts.wrenches[:, 3:], axis=1).max())
    prismatic = {model.joints[k].idx_q for k in range(1, model.njoints) if model.joints[k].shortname() in PRISMATIC}
    bound = np.zeros(gripper.nq)
    # a coupled actuator carries each coupled joint's torque times its multiplier; a sphere tip's
    # contact lies its radius beyond the tip frame
    gain = max([1.0, *(abs(mj.multiplier) for mj in gripper.mimic)])
    for fid, joints, radius in zip(gripper.tip_ids, gripper.finger_joints, gripper.tip_radii, strict=True):
        frame = model.frames[fid]
        chain = (
            float(radius)
            + float(np.linalg.norm(frame.placement.translation))
            + sum(
                float(np.linalg.norm(model.jointPlacements[k].translation))
                for k in model.supports[frame.parentJoint]
                if k > 0
            )
        )
        for j in joints:
            bound[j] += gain * (f if j in prismatic else f * chain + m)
    return bound


def _over_effort_message(postures: list[PostureResult], limit_Nm: FloatArray) -> str:
    """The joints over their limit, and the torque each needs, at the posture that overloads its joints least."""
    best = min(postures, key=lambda r: float(np.max(np.abs(r.tau_Nm) / limit_Nm)))
    use = np.abs(best.tau_Nm) / limit_Nm
    over = [int(j) for j in np.argsort(-use, kind="stable") if use[j] > 1 + EFFORT_RTOL]
    needs = ", ".join(
        f"joint {best.joint_names[j]} would need {abs(best.tau_Nm[j]):.4g} N m > {limit_Nm[j]:.4g} N m" for j in over
    )
    return (
        "no posture holds the contact forces within the joint effort limits: at the least-overloaded posture "
        f"found without them, {needs}"
    )


def _same_posture(a: PostureResult, b: PostureResult) -> bool:
    return (
        a.assignment == b.assignment
        and float(np.abs(a.base_transform - b.base_transform).max()) < 1e-4
        and float(np.abs(a.q - b.q).max()) < 1e-4
    )
