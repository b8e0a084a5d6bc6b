"""Stage 2 (paper stages 11-17): how the gripper reaches the contacts.

The NLP is :mod:`graspopt.stage2.nlp`. Solve: differential evolution over the
base pose and joints on the NLP's own functions as a penalty surrogate
(vectorised by CasADi's ``map``), its first population fitted to the contacts
(:mod:`graspopt.stage2.seeding`), then IPOPT from ``K`` distinct members, for
every fingertip-to-contact assignment. Every posture IPOPT returns is
re-verified by :mod:`graspopt.checks.posture` (Pinocchio and coal alone).

Before solving, the contacts are compared with the hand's span between each
pair of fingertips (:mod:`graspopt.stage2.span`): assignments that would need
two fingertips farther apart than they open are skipped, and when none is left
the answer is ``too_far_apart``. With three fingertips or more, the others are
ranked by the stage-2 penalty of their best fitted seed (the hand placed rigidly
on the contacts, :func:`~graspopt.stage2.seeding.aligned_seeds`): those far
worse than the best (a fingertip order the hand could only take mirrored) are
skipped, and a hand with more than :data:`ALL_ASSIGNMENTS_UP_TO` fingertips
tries only the :data:`KEPT_ASSIGNMENTS` best, from :data:`MANY_FINGER_STARTS`
IPOPT start each.

When no posture holds the contacts within the effort limits, stage 2 solves
again with the limits as a report only: if that finds a posture, the answer
says which joints would need how much torque (``over_effort``). When none
verifies, the result carries the postures that came closest
(:class:`PostureSeed`): the coupled fallback (:mod:`graspopt.stage2.reach`)
starts from them.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import console
from ..checks.posture import EFFORT_RTOL, check_posture, face_cone_problems
from ..hands.gripper import Gripper
from ..model.environment import Environment
from ..model.options import PostureOptions
from ..model.problem import Problem
from ..multistart import de_population, select_distinct
from ..objects.shapes import Shape
from ..objects.symbolic import symbolic
from ..results.contact_set import ContactSet
from ..results.posture import PostureResult
from ..rotations import pose_from_zyx, zyx_from_matrix
from .hand_rows import FLAT_TILT_DEG, tilt_limits_rad
from .hold import hold_posture
from .nlp import PostureProblem, torque_limits_Nm
from .seeding import aligned_seeds, rigid_fit_cost
from .span import assignment_fits, fingertip_spans

FloatArray = NDArray[np.float64]

__all__ = [
    "ALL_ASSIGNMENTS_UP_TO",
    "KEPT_ASSIGNMENTS",
    "MANY_FINGER_STARTS",
    "PostureSeed",
    "PostureSolver",
    "Stage2Result",
    "verify_posture",
]

log = logging.getLogger(__name__)

#: Pinocchio's prismatic joint models (the others stage 2 supports are revolute)
PRISMATIC = frozenset({"JointModelPX", "JointModelPY", "JointModelPZ", "JointModelPrismaticUnaligned"})
#: hands with up to this many fingertips try every assignment; larger ones the best few by rigid fit
ALL_ASSIGNMENTS_UP_TO = 3
KEPT_ASSIGNMENTS = 3
#: IPOPT starts per assignment of a hand with more fingertips than that (its time goes to the coupled fallback)
MANY_FINGER_STARTS = 1
#: assignments whose best fitted seed's penalty exceeds this times the best one's are not tried
ASSIGNMENT_COST_RATIO = 3.0
#: postures that came closest kept per assignment, and in all, for the coupled fallback
SEEDS_PER_ASSIGNMENT = 2
SEEDS_KEPT = 4
#: random postures fitted to the contacts by :meth:`PostureSolver.from_seeds` (a hand-first candidate comes
#: with the hand near it, so fewer than DE's); a jaw (every joint prismatic) needs few: its fingers only open
FROM_SEEDS_FITTED, FROM_SEEDS_FITTED_JAW = 24, 2
#: postures fitted when :meth:`PostureSolver.seed_cost` only ranks a contact set (no IPOPT start follows)
SEED_COST_FITTED = 4


def fitted_postures(gripper: Gripper) -> int:
    """How many random postures :meth:`PostureSolver.from_seeds` fits (each turned 8 times with two fingertips)."""
    jaw = all(name in gripper.prismatic_joints for name in gripper.joint_names)
    return FROM_SEEDS_FITTED_JAW if jaw else FROM_SEEDS_FITTED


@dataclass(frozen=True)
class PostureSeed:
    """A posture stage 2 came close with (not verified): a start of the coupled fallback.

    Attributes:
        order: fingertip ``i`` takes contact ``order[i]``.
        x: ``[t / G, yaw, pitch, roll, q]``.
        cost: the stage-2 penalty surrogate there (the torque term and the constraint violations).
    """

    order: tuple[int, ...]
    x: FloatArray
    cost: float


@dataclass
class Stage2Result:
    """Postures for one contact set.

    Attributes:
        postures: verified postures, best first.
        message: why there are none, when there are none.
        reason_code: ``too_far_apart``, ``over_effort``, ``disturbance`` (postures reached the contacts but
            none held every load of the disturbance set) or ``no_posture`` when there are none.
        solve_time: wall time [s].
        build_time: time spent building CasADi problems in this call [s].
        outcomes: IPOPT statuses.
        seeds: when there are no postures, those that came closest, best first.
        refused: when there are no postures, those IPOPT converged to that the verification refused
            (``[t / G, yaw, pitch, roll, q]``), in the order they were found.
    """

    postures: list[PostureResult]
    message: str
    solve_time: float
    build_time: float = 0.0
    reason_code: str = ""
    outcomes: list[str] = field(default_factory=list)
    seeds: list[PostureSeed] = field(default_factory=list)
    refused: list[FloatArray] = field(default_factory=list)


def contact_targets(
    gripper: Gripper, base_T: FloatArray, q: FloatArray, points_m: FloatArray, normals: FloatArray
) -> tuple[FloatArray, list[str]]:
    """Each fingertip's target for its contact (:meth:`Gripper.contact_targets`), and what is wrong.

    A point's or pad's normal must oppose the contact's within its cone (:meth:`Gripper.normal_problems`).
    """
    targets, angle = gripper.contact_targets(base_T, q, points_m, normals)
    return targets, gripper.normal_problems(angle)


def verify_posture(
    gripper: Gripper,
    shape: Shape,
    base: FloatArray,
    q_raw: FloatArray,
    order: list[int],
    contacts: ContactSet,
    options: PostureOptions,
    environment: Environment | None = None,
    unheld: list[str] | None = None,
) -> PostureResult | None:
    """Re-check a posture with Pinocchio and coal only; the posture, or None if it fails.

    ``base`` is ``[x, y, z, yaw, pitch, roll]``; fingertip ``i`` touches contact ``order[i]``;
    ``environment`` adds its table and approach cone to the checks. With a disturbance set
    (``options.hold``) the posture must also hold every load of it (:func:`~graspopt.stage2.hold.hold_posture`,
    its report in :attr:`PostureResult.hold`); the first load one does not hold is appended to ``unheld``.
    """
    q = np.clip(q_raw, gripper.lower, gripper.upper)
    T = pose_from_zyx(base[:3], base[3:6])
    effort = torque_limits_Nm(gripper, options)
    points = contacts.points_m[order]
    targets, problems = contact_targets(gripper, T, q, points, contacts.normals[order])
    chk = check_posture(
        gripper,
        shape,
        T,
        q,
        targets,
        contacts.wrenches[order],
        points_m=points,
        manipulability_floor=options.manipulability_floor,
        effort_Nm=effort if options.torque_limits else None,
        environment=environment,
    )
    problems += chk.problems
    normals, forces, torsions = contacts.normals[order], contacts.forces_N[order], contacts.torsions_Nm[order]
    problems += face_cone_problems(
        gripper, shape, T, q, points, normals, forces, torsions, contacts.model, options.hold is not None
    )
    if np.any(np.abs(q_raw - q) > 1e-9):
        problems.append("joint limit exceeded")
    if problems:
        log.info("stage 2 posture rejected: %s", "; ".join(problems))
        return None
    report = None
    if options.hold is not None:
        report = hold_posture(gripper, T, q, order, contacts, options)
        miss = report.first_unheld()
        if miss is not None:
            log.info("stage 2 posture rejected: it does not hold %s: %s", miss.name, miss.reason)
            if unheld is not None:
                unheld.append(f"{miss.name}: {miss.reason}")
            return None
    tau = chk.tau_Nm
    obj = float(np.abs(tau).max()) if options.objective == "max_torque" else float(np.sum(tau**2))
    details = gripper.posture_details(T, q, contacts.wrenches[order], points)
    if report is not None and report.stiffness_Nm_per_rad is not None:
        details["stiffness_Nm_per_rad"] = report.stiffness_Nm_per_rad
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
        hold=report,
        **details,
    )


@dataclass
class _Attempt:
    """One stage-2 solve of one contact set: what every start shares."""

    gripper: Gripper
    shape: Shape
    contacts: ContactSet
    options: PostureOptions
    nlp: PostureProblem
    environment: Environment | None = None
    found: list[PostureResult] = field(default_factory=list)
    outcomes: list[str] = field(default_factory=list)
    unheld: list[str] = field(default_factory=list)
    seeds: list[PostureSeed] = field(default_factory=list)
    refused: list[FloatArray] = field(default_factory=list)
    _fitted: dict[tuple[int, ...], tuple[FloatArray, FloatArray]] = field(default_factory=dict)

    def targets(self, order: list[int]) -> FloatArray:
        c = self.contacts
        return self.gripper.tip_targets(c.points_m[order], c.normals[order])

    def parameters(self, order: list[int]) -> FloatArray:
        c = self.contacts
        return self.nlp.parameters(
            self.shape,
            self.targets(order),
            c.wrenches[order],
            self.options,
            c.points_m[order],
            c.normals[order],
            self.environment,
        )

    def start(self, x0: FloatArray, p: FloatArray, order: list[int]) -> PostureResult | None:
        """One IPOPT start from ``x0 = [t/G, yaw, pitch, roll, q]``; the verified posture or None."""
        nlp, k = self.nlp, 6 + self.gripper.nq
        out = nlp.solver.solve(nlp.start_vector(x0, p), p, nlp.lbx, nlp.ubx)
        self.outcomes.append(out.status)
        console.step()
        post = None
        if out.converged:
            base = np.concatenate([out.x[0:3] * nlp.G, out.x[3:6]])
            post = verify_posture(
                self.gripper,
                self.shape,
                base,
                out.x[6:k],
                order,
                self.contacts,
                self.options,
                self.environment,
                self.unheld,
            )
        log.debug(
            "stage 2 start, fingertips on %s: %s, %s", order, out.status,
            f"verified, objective {post.objective:.6g}" if post else "refused" if out.converged else "not converged",
        )  # fmt: skip
        if post is not None:
            post.time_s = out.solve_time
            self.found.append(post)
            return post
        if out.converged:
            self.refused.append(np.asarray(out.x[:k], float).copy())
        if np.all(np.isfinite(out.x)):
            x = np.clip(out.x[:k], nlp.lbx[:k], nlp.ubx[:k])
            self.seeds.append(PostureSeed(tuple(order), x, float(nlp.surrogate(x[None, :], p)[0])))
        return post

    def bounds(self) -> tuple[FloatArray, FloatArray]:
        """DE's search box: the base within reach of the object, joints within their limits."""
        G, g = self.nlp.G, self.gripper
        reach = (self.shape.characteristic_length + G) / G * 1.5
        lo = np.concatenate([[-reach] * 3, [-math.pi, -math.pi / 2, -math.pi], g.lower])
        hi = np.concatenate([[reach] * 3, [math.pi, math.pi / 2, math.pi], g.upper])
        return lo, hi

    def fitted(self, a: int, order: list[int], p: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Stage 2's fitted seeds for an assignment (clipped to DE's box) and their penalties (cached)."""
        key = tuple(order)
        if key not in self._fitted:
            lo, hi = self.bounds()
            seeds = np.clip(aligned_seeds(self.gripper, self.targets(order), self.nlp.G, self.options.seed + a), lo, hi)
            self._fitted[key] = (seeds, self.nlp.surrogate(seeds, p))
        return self._fitted[key]

    def assignment(self, a: int, order: list[int]) -> None:
        """DE, then IPOPT multistart, for fingertip ``i`` on contact ``order[i]``."""
        options, nlp = self.options, self.nlp
        p = self.parameters(order)
        lo, hi = self.bounds()
        fitted, cost = self.fitted(a, order, p)
        size = options.de.popsize * len(lo)
        init = fitted[np.argsort(cost, kind="stable")[:size]]
        members, energies = de_population(
            lambda u: nlp.surrogate(lo + u * (hi - lo), p),
            len(lo),
            options.seed + a,
            options.de,
            init=(init - lo) / (hi - lo),
        )
        cand = list(lo + members * (hi - lo))
        n_seeds = len(self.seeds)
        self.seeds.append(PostureSeed(tuple(order), cand[0], float(energies[0])))
        best_here: list[float] = []
        starts = options.starts if len(order) <= ALL_ASSIGNMENTS_UP_TO else min(options.starts, MANY_FINGER_STARTS)
        for k in select_distinct(cand, lambda x, y: float(np.abs(x - y).max()), 0.3, starts):
            if options.agree and sum(1 for v in best_here if v <= min(best_here) * (1 + 1e-6)) >= options.agree:
                break
            post = self.start(cand[k], p, order)
            if post is not None:
                best_here.append(post.objective)
        mine = sorted(self.seeds[n_seeds:], key=lambda s: s.cost)[:SEEDS_PER_ASSIGNMENT]
        self.seeds[n_seeds:] = mine

    def distinct(self) -> list[PostureResult]:
        out: list[PostureResult] = []
        for r in sorted(self.found, key=lambda r: r.objective):
            if not any(_same_posture(r, d) for d in out):
                out.append(r)
        return out[: self.options.max_postures]

    def best_seeds(self) -> list[PostureSeed]:
        return sorted(self.seeds, key=lambda s: s.cost)[:SEEDS_KEPT]


class PostureSolver:
    """Stage 2 with its CasADi problems cached per (gripper, object kind, objective)."""

    def __init__(self) -> None:
        self._problems: dict[tuple[Any, ...], PostureProblem] = {}

    def problem(self, gripper: Gripper, shape: Shape, objective: str) -> tuple[PostureProblem, float]:
        """The (cached) NLP and the time spent building it now."""
        key = (id(gripper), type(shape), objective)
        if key not in self._problems:
            with console.phase(log, f"stage 2: building the CasADi problem of {gripper.name}"):
                self._problems[key] = PostureProblem(gripper, type(shape), len(shape.unit_params()), objective)
            return self._problems[key], self._problems[key].build_time
        return self._problems[key], 0.0

    def compiled(self, gripper: Gripper) -> bool:
        """Whether every stage-2 problem built for ``gripper`` runs its DE surrogate compiled (none built: False)."""
        mine = [nlp.compiled for (gid, *_), nlp in self._problems.items() if gid == id(gripper)]
        return bool(mine) and all(mine)

    def max_span_m(self, gripper: Gripper) -> float:
        """Largest distance between the contacts of two fingertips of the hand (:func:`fingertip_spans`) [m]."""
        return float(fingertip_spans(gripper).max())

    @staticmethod
    def assignments(attempt: _Attempt) -> list[tuple[int, tuple[int, ...]]]:
        """The assignments worth trying, ``(index among gripper.assignments(), assignment)``, best first.

        Those that need two fingertips farther apart than they span are left
        out. With three fingertips or more, the rest are ranked by the stage-2
        penalty of their best fitted seed; those above :data:`ASSIGNMENT_COST_RATIO` times the best are left
        out (a fingertip order the hand can only take mirrored), and a hand with
        more than :data:`ALL_ASSIGNMENTS_UP_TO` fingertips keeps the
        :data:`KEPT_ASSIGNMENTS` best.
        """
        gripper, contacts = attempt.gripper, attempt.contacts
        spans = fingertip_spans(gripper)
        fits = [(a, o) for a, o in enumerate(gripper.assignments()) if assignment_fits(spans, contacts.points_m, o)]
        if len(gripper.tip_ids) <= 2 or len(fits) <= 1:
            return fits
        cost = [float(attempt.fitted(a, list(o), attempt.parameters(list(o)))[1].min()) for a, o in fits]
        ranked = [fits[k] for k in np.argsort(cost, kind="stable") if cost[k] <= ASSIGNMENT_COST_RATIO * min(cost)]
        return ranked if len(gripper.tip_ids) <= ALL_ASSIGNMENTS_UP_TO else ranked[:KEPT_ASSIGNMENTS]

    def solve(
        self,
        gripper: Gripper,
        shape: Shape,
        contacts: ContactSet,
        options: PostureOptions,
        warm_start: PostureResult | None = None,
        warm_only: bool = False,
        environment: Environment | None = None,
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
            warm_only: with a warm start, stop there (no postures when it does not verify).
            environment: a table and an approach cone the postures respect.
        """
        t0 = time.perf_counter()
        n = len(gripper.tip_ids)
        if contacts.n_contacts != n:
            msg = f"{contacts.n_contacts} contacts but the gripper has {n} fingertips"
            return Stage2Result([], msg, 0.0, reason_code="no_posture")
        nlp, build = self.problem(gripper, shape, options.objective)
        attempt = _Attempt(gripper, shape, contacts, options, nlp, environment)
        if warm_start is not None and len(warm_start.assignment) == n:
            order = _nearest_order(gripper, contacts, warm_start)
            x0 = np.concatenate([warm_start.base_position_m / nlp.G, warm_start.base_zyx_rad, warm_start.q])
            if attempt.start(x0, attempt.parameters(order), order) is not None or warm_only:
                return Stage2Result(attempt.found, "", time.perf_counter() - t0, build, outcomes=attempt.outcomes)
        orders = self.assignments(attempt)
        if not orders:
            return Stage2Result(
                [],
                self._too_far_apart(gripper, contacts),
                time.perf_counter() - t0,
                build,
                reason_code="too_far_apart",
                seeds=self._fitted_seeds(attempt),
            )
        for a, perm in orders:
            what, short = f"stage 2: fingertips on contacts {list(perm)}", f"fingertips on {list(perm)}"
            with console.phase(log, what, unit="IPOPT starts", short=short) as ph:
                n_found = len(attempt.found)
                attempt.assignment(a, list(perm))
                ph.outcome = f"{len(attempt.found) - n_found} verified posture(s)"
        postures = attempt.distinct()
        if postures:
            return Stage2Result(postures, "", time.perf_counter() - t0, build, outcomes=attempt.outcomes)
        code, msg, postures = self._why_none(attempt)
        seeds = attempt.best_seeds() if not postures else []
        return Stage2Result(postures, msg, time.perf_counter() - t0, build, code, attempt.outcomes, seeds)

    def from_seeds(
        self,
        gripper: Gripper,
        shape: Shape,
        contacts: ContactSet,
        options: PostureOptions,
        seeds: FloatArray,
        n_starts: int,
        environment: Environment | None = None,
    ) -> Stage2Result:
        """Stage 2 with fingertip ``i`` on contact ``i``, from given postures and those fitted to the contacts.

        No DE: the given ``seeds`` and the fitted ones (:func:`~graspopt.stage2.seeding.aligned_seeds`) are ranked
        by the penalty surrogate, and IPOPT runs from the ``n_starts`` best distinct ones until one verifies
        (a hand-first candidate: the hand already lies near its contacts).

        Args:
            gripper: the gripper.
            shape: the object.
            contacts: the contact set, in fingertip order.
            options: how to pose and solve.
            seeds: (M, 6 + nq) postures ``[t / G, yaw, pitch, roll, q]`` (M may be 0).
            n_starts: IPOPT starts at most.
            environment: a table and an approach cone the postures respect.

        Returns:
            The verified postures (at most one search's), or none with the closest seeds.
        """
        t0 = time.perf_counter()
        nlp, build = self.problem(gripper, shape, options.objective)
        attempt = _Attempt(gripper, shape, contacts, options, nlp, environment)
        order = list(range(len(gripper.tip_ids)))
        p = attempt.parameters(order)
        members, _ = self._seeds_ranked(attempt, p, seeds)
        ranked = list(members)
        for k in select_distinct(ranked, lambda a, b: float(np.abs(a - b).max()), 0.3, n_starts):
            if attempt.start(ranked[k], p, order) is not None:
                break
        postures = attempt.distinct()
        elapsed = time.perf_counter() - t0
        if postures:
            return Stage2Result(postures, "", elapsed, build, outcomes=attempt.outcomes)
        tried = ", ".join(sorted(set(attempt.outcomes))) or "not run"
        msg = f"no posture from {len(attempt.outcomes)} start(s) near the hand's own (IPOPT: {tried})"
        code = "no_posture"
        if attempt.unheld:
            code, msg = "disturbance", _unheld_message(attempt.unheld)
        return Stage2Result([], msg, elapsed, build, code, attempt.outcomes, attempt.best_seeds(), attempt.refused)

    def least_torque_from(
        self, gripper: Gripper, problem: Problem, contacts: ContactSet, posture: PostureResult
    ) -> tuple[list[PostureResult], float]:
        """The least-torque postures at ``contacts`` started from a verified ``posture`` (a coupled answer's).

        Returns:
            The postures (``[posture]`` when the warm start does not verify) and stage 2's time less builds [s].
        """
        s2 = self.solve(
            gripper,
            problem.object,
            contacts,
            problem.solve.stage2,
            warm_start=posture,
            warm_only=True,
            environment=problem.environment,
        )
        return s2.postures or [posture], s2.solve_time - s2.build_time

    def seed_cost(
        self,
        gripper: Gripper,
        shape: Shape,
        contacts: ContactSet,
        options: PostureOptions,
        seeds: FloatArray,
        environment: Environment | None = None,
    ) -> float:
        """The least penalty surrogate over ``seeds`` and the postures fitted to ``contacts``.

        How near the hand comes to a posture that reaches the contacts (fingertip ``i`` on
        contact ``i``) without solving: over the :data:`SEED_COST_FITTED` best-matching of
        the postures :meth:`from_seeds` fits (a subset of its starts: ranking needs fewer).
        """
        nlp, _ = self.problem(gripper, shape, options.objective)
        attempt = _Attempt(gripper, shape, contacts, options, nlp, environment)
        p = attempt.parameters(list(range(len(gripper.tip_ids))))
        _, cost = self._seeds_ranked(attempt, p, seeds, min(SEED_COST_FITTED, fitted_postures(gripper)))
        return float(cost[0])

    @staticmethod
    def _seeds_ranked(
        attempt: _Attempt, p: FloatArray, seeds: FloatArray, n_fitted: int | None = None
    ) -> tuple[FloatArray, FloatArray]:
        """The given seeds and ``n_fitted`` fitted ones (fingertip ``i`` on contact ``i``), least surrogate first.

        ``n_fitted`` random postures are fitted (:func:`fitted_postures` when None), each turned 8 times with two
        fingertips.
        """
        lo, hi = attempt.bounds()
        g, options = attempt.gripper, attempt.options
        n_keep = fitted_postures(g) if n_fitted is None else n_fitted
        fitted = aligned_seeds(
            g, attempt.targets(list(range(len(g.tip_ids)))), attempt.nlp.G, options.seed, n_keep=n_keep
        )
        given = np.clip(np.asarray(seeds, float).reshape(-1, len(lo)), lo, hi)
        members = np.concatenate([given, np.clip(fitted, lo, hi)])
        cost = attempt.nlp.surrogate(members, p)
        k = np.argsort(cost, kind="stable")
        return members[k], cost[k]

    @staticmethod
    def _fitted_seeds(attempt: _Attempt) -> list[PostureSeed]:
        """The best fitted seed of each of the assignments that fit best rigidly (contacts beyond the span)."""
        g, c, options = attempt.gripper, attempt.contacts, attempt.options
        cost = [
            rigid_fit_cost(g, g.tip_targets(c.points_m[list(o)], c.normals[list(o)]), options.seed)
            for o in g.assignments()
        ]
        out = []
        for k in np.argsort(cost, kind="stable")[:SEEDS_PER_ASSIGNMENT]:
            order = list(g.assignments()[k])
            seeds, pen = attempt.fitted(int(k), order, attempt.parameters(order))
            out.append(PostureSeed(tuple(order), seeds[int(np.argmin(pen))], float(pen.min())))
        return sorted(out, key=lambda s: s.cost)

    def _too_far_apart(self, gripper: Gripper, contacts: ContactSet) -> str:
        """Why no assignment fits: the pair of contacts farthest beyond its fingertips' span (best assignment)."""
        spans, pts = fingertip_spans(gripper), contacts.points_m
        n = len(gripper.tip_ids)
        worst: tuple[float, int, int, int, int] | None = None  # (excess, i, j, contact a, contact b)
        for order in gripper.assignments():
            excess = [
                (float(np.linalg.norm(pts[order[i]] - pts[order[j]])) - spans[i, j], i, j, order[i], order[j])
                for i in range(n)
                for j in range(i + 1, n)
            ]
            most = max(excess)
            if worst is None or most[0] < worst[0]:
                worst = most
        assert worst is not None
        _, i, j, ca_, cb = worst
        names = gripper.fingertip_names
        return (
            f"the contacts are {float(np.linalg.norm(pts[ca_] - pts[cb])):.3f} m apart but fingertips {names[i]} and "
            f"{names[j]} of {gripper.name} span at most {spans[i, j]:.3f} m (in the assignment of fingertips to "
            "contacts that comes closest): the object is too large for the hand"
        )

    def _why_none(self, attempt: _Attempt) -> tuple[str, str, list[PostureResult]]:
        """Why no posture verified: ``(reason_code, message, [])``, over the effort limits or out of reach.

        With the limits on, and unless no posture could exceed them
        (:func:`_torque_bound_Nm`), stage 2 is solved again with them as a report only.
        Postures it finds within the limits (IPOPT missed them with the limits
        on) are the answer: ``("", "", postures)``.
        """
        if attempt.unheld:  # postures reached the contacts: the set is why none verified
            return "disturbance", _unheld_message(attempt.unheld), []
        options, gripper = attempt.options, attempt.gripper
        limit = torque_limits_Nm(gripper, options)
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
                f"floor ({tried}){flat_note(gripper, attempt.shape)}"
            ),
            [],
        )


def flat_note(gripper: Gripper, shape: Shape | None = None) -> str:
    """Why a coned point inside a flat face of its link may reach nothing: ``"; ..."`` naming it, or ``""``.

    On an object without a support function in stage 2 (a superquadric: ``shape``), the note says that such a
    face is held flat on it.
    """
    flat = [(i, t) for i, t in tilt_limits_rad(gripper).items() if t < math.radians(FLAT_TILT_DEG)]
    if not flat:
        return ""
    names = ", ".join(f"{gripper.fingertip_names[i]} ({math.degrees(t):.2g} deg)" for i, t in flat)
    head = (
        f"; the declared point of {names} lies inside a flat face of its link, whose normal can turn only that far "
        "from the declared one before the face crosses the contact's tangent plane: a finger of fewer than 3 joints "
        "turns that face flat on the object at few openings"
    )
    if shape is not None and symbolic(shape).lowest is None:
        return head + (
            f", and on a {shape.kind} stage 2 holds it flat (no support function of the object to let it press "
            "tilted on an edge; a point on the face's edge touches tilted anywhere)"
        )
    return head + (
        ", and tilted the face touches only an edge or a corner of the object (which the solves with their contacts "
        "free look for, the force within the cones of both the object's and the face's normal; a point on the "
        "face's edge touches tilted anywhere)"
    )


def _nearest_order(gripper: Gripper, contacts: ContactSet, warm: PostureResult) -> list[int]:
    """The contact each fingertip of a warm posture takes: the assignment that puts the tips nearest their targets.

    A new task's contact set may list its contacts in another order than the warm posture's (a symmetric
    object's optimum is one of a family), so the warm posture's own assignment can send each tip across the
    object; the least sum of distances from the tips (Pinocchio, at the warm posture) to the targets they would
    take (:meth:`Gripper.tip_targets`) keeps each where it is. A hand with a fixed assignment keeps it.
    """
    from scipy.optimize import linear_sum_assignment

    own = list(warm.assignment)
    if gripper.assignment is not None or len(warm.q) != gripper.nq:  # a fixed assignment, or another hand's
        return own
    tips = gripper.pin_tip_positions(warm.base_transform, np.clip(warm.q, gripper.lower, gripper.upper))
    n = len(tips)
    on = zip(contacts.points_m, contacts.normals, strict=True)
    targets = np.stack([gripper.tip_targets(np.tile(p, (n, 1)), np.tile(nv, (n, 1))) for p, nv in on], axis=1)
    cost = np.linalg.norm(tips[:, None, :] - targets, axis=2)  # [i, j]: tip i to its target on contact j
    order = [int(c) for c in linear_sum_assignment(cost)[1]]  # its rows come sorted: tip i takes order[i]
    return order if cost[range(n), order].sum() < cost[range(n), own].sum() - 1e-9 else own  # ties: its own


def _torque_bound_Nm(gripper: Gripper, contacts: ContactSet) -> FloatArray:
    """An upper bound of each ``|tau_j|`` over every posture and assignment [N m].

    A fingertip at most ``L`` (its chain's length from the root) from any joint's
    axis, with the largest contact force ``f`` and moment ``m``, loads a revolute
    joint by at most ``f L + m`` and a prismatic one by at most ``f``; the joint
    springs add at most :meth:`~graspopt.hands.gripper.Gripper.spring_torque_bound_Nm`.
    """
    model = gripper.model
    f = float(np.linalg.norm(contacts.wrenches[:, :3], axis=1).max())
    m = float(np.linalg.norm(contacts.wrenches[:, 3:], axis=1).max())
    prismatic = {model.joints[k].idx_q for k in range(1, model.njoints) if model.joints[k].shortname() in PRISMATIC}
    bound = np.zeros(gripper.nq)
    # a coupled actuator carries each coupled joint's torque times its multiplier; a sphere tip's
    # contact lies its radius beyond the tip frame
    gain = max([1.0, *(abs(mj.multiplier) for mj in gripper.mimic)])
    # a contact lies within the tip's extent of its reference point (a pad's half diagonal, a capsule's r + h)
    beyond = gripper.tip_extents_m
    for fid, joints, radius in zip(gripper.tip_ids, gripper.finger_joints, beyond, strict=True):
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
    return bound + gripper.spring_torque_bound_Nm()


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


def _unheld_message(unheld: list[str]) -> str:
    """Why the postures that reached the contacts failed the disturbance set: the load most of them dropped."""
    names = [u.split(":", 1)[0] for u in unheld]
    worst = max(set(names), key=lambda n: (names.count(n), -names.index(n)))
    why = next(u for u in unheld if u.startswith(worst + ":"))
    return (
        f"{len(unheld)} posture(s) reached the contacts, but none holds every load of the disturbance set; "
        f"the load they fail most: {why}"
    )


def _same_posture(a: PostureResult, b: PostureResult) -> bool:
    return (
        a.assignment == b.assignment
        and float(np.abs(a.base_transform - b.base_transform).max()) < 1e-4
        and float(np.abs(a.q - b.q).max()) < 1e-4
    )
