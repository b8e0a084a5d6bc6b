"""The whole pipeline: problem -> stage 1 -> stage 2 -> :class:`GraspResult`.

:class:`GraspSolver` keeps every CasADi problem and gripper it builds, so
planning code that solves many tasks creates one solver and calls
:meth:`GraspSolver.solve` in a loop without rebuilding anything.
"""

from __future__ import annotations

import logging
import time
from dataclasses import replace
from typing import Any

from . import console
from .capability.coupled import CapabilitySynthesizer
from .capability.fixed import CapabilitySolver
from .errors import ProblemError
from .grasps.search import HandFirst, HandFirstResult, distinct_from
from .hands.facing import check_normals_outward, check_opposable, check_points_on_links
from .hands.gripper import Gripper
from .model.problem import GripperSpec, Problem
from .objects.mesh import MeshShape
from .results.capability import Capability
from .results.grasp import Grasp, GraspResult, Timing
from .stage1.synthesizer import ContactSynthesizer, Stage1Result
from .stage2.hold import hold_posture, unheld_at_contacts
from .stage2.posture import ALL_ASSIGNMENTS_UP_TO, PostureSeed, PostureSolver
from .stage2.reach import CoupledReach

__all__ = ["GraspSolver", "solve"]

log = logging.getLogger(__name__)

#: stage-1 candidates a hand with more than ALL_ASSIGNMENTS_UP_TO fingertips tries in two stages before the coupled
#: fallback (each costs several assignments' searches; the fallback moves the contacts to where the hand reaches)
MANY_FINGER_CANDIDATES = 1
#: stage-1 candidates a mesh tries in two stages before the hand-first search (on a mesh most least-force
#: contact sets lie where no posture reaches; the hand-first candidates start where the hand touches)
MESH_CANDIDATES = 1


class GraspSolver:
    """Solves grasp problems; holds the built CasADi problems between calls."""

    def __init__(self) -> None:
        self.contacts = ContactSynthesizer()
        self.postures = PostureSolver()
        self.capability = CapabilitySolver()
        self.synthesis = CapabilitySynthesizer(self.capability)
        self.reach = CoupledReach()
        self.hand_first = HandFirst(self.postures, self.reach)
        self._grippers: dict[GripperSpec, Gripper] = {}
        self._relaxed: dict[GripperSpec, Gripper] = {}

    def gripper(self, spec: GripperSpec) -> Gripper:
        """The (cached) gripper of ``spec``.

        Raises:
            GripperError: a missing or broken URDF, unknown fingertip frames.
        """
        if spec not in self._grippers:
            self._grippers[spec] = Gripper.from_spec(spec)
        return self._grippers[spec]

    def solve(self, problem: Problem, warm_start: GraspResult | None = None) -> GraspResult:
        """Solve both stages of ``problem``.

        Stage 2 tries the stage-1 candidates best first and stops at the first
        one a posture reaches. ``warm_start``, a previous result for the same
        object, gripper and contact model, starts both stages from its answer
        (a planner re-solving for a changed task); where those starts verify,
        the global search is skipped.

        Returns:
            A :class:`GraspResult`. ``infeasible`` and ``unreachable`` are answers
            with a reason in ``message`` and ``reason_code``; ``success`` answers
            passed the independent checks of :mod:`graspopt.checks`.

        Raises:
            ProblemError: a passive hold (``[solve] hold``) of a hand with joint springs.
            GripperError: the gripper cannot be loaded, a point fingertip lies off its link
                (:func:`~graspopt.hands.facing.check_points_on_links`), a declared normal points into its link
                (:func:`~graspopt.hands.facing.check_normals_outward`), or two fingertips can never face each
                other enough for a grasp (:func:`~graspopt.hands.facing.check_opposable`), before any solving.
        """
        if problem.solve.posture or problem.task.maximize_force is not None:
            check_points_on_links(self.gripper(problem.gripper))
            check_normals_outward(self.gripper(problem.gripper))
            _check_passive_springs(problem, self.gripper(problem.gripper))
            if problem.solve.stage1.stability == "force_closure":  # an equilibrium may cradle the object
                check_opposable(self.gripper(problem.gripper), problem.contact.mu_eff)
        if problem.task.maximize_force is not None:
            with console.phase(log, "capability synthesis (task.maximize_force)") as ph:
                res = self.synthesis.synthesize(problem, self.gripper(problem.gripper), self._on_its_hand)
                ph.outcome = res.status
            return res
        return self._answer(problem, warm_start, other_ends=True)

    def _on_its_hand(self, problem: Problem) -> GraspResult:
        """:meth:`solve` on the problem's own hand, its tendons where it says.

        The capability synthesis' seeds, which it evaluates on that hand.
        """
        return self._answer(problem, None, other_ends=False)

    def _answer(self, problem: Problem, warm_start: GraspResult | None, other_ends: bool) -> GraspResult:
        """Both stages (:meth:`_solve`); ``other_ends``: then other tendon ends (:meth:`_other_tendon_ends`).

        A warm start whose hand rested its tendons on other ends than the problem's defaults (an answer of that
        search) is tried with those ends first.
        """
        with console.phase(log, f"solve ({problem.object.kind})", short="solve") as ph:
            res, tried, warm_ends = None, None, self._warm_ends(problem, warm_start) if other_ends else None
            if warm_ends is not None:
                tried = self._solve(warm_ends, warm_start)
                res = tried if tried.status == "success" else None
                if res is not None:
                    named = ", ".join(f"{t} {e}" for t, e in warm_ends.gripper.tendon_ends)
                    res.message = f"the hand's tendons rest on these limits: {named} (the warm start's)"
            if res is None:
                res = self._solve(problem, warm_start)
                if tried is not None:
                    self._spent(res, tried)
                if other_ends:  # not the warm start's ends again
                    res = self._other_tendon_ends(res, warm_ends.gripper.tendon_ends if warm_ends else ())
            if problem.solve.stage2.hold is not None and res.status in ("unreachable", "failed"):
                self._blame_the_set(res)
            ph.outcome = res.status + (f" [{res.reason_code}]" if res.reason_code else "")
        return res

    @staticmethod
    def _warm_ends(problem: Problem, warm_start: GraspResult | None) -> Problem | None:
        """``problem`` with the tendon ends of ``warm_start``'s hand, when it is this hand with other ends."""
        if warm_start is None or problem.gripper.tendon_ends or not warm_start.problem.gripper.tendon_ends:
            return None
        warm = warm_start.problem.gripper
        return replace(problem, gripper=warm) if replace(warm, tendon_ends=()) == problem.gripper else None

    def _other_tendon_ends(self, result: GraspResult, solved: tuple[tuple[str, str], ...] = ()) -> GraspResult:
        """When an MJCF hand's tendons at their default ends give no grasp: other ends, tried.

        ``solved``: tendon ends already solved (a warm start's, which gave no grasp): not solved again.

        A coupling tendon pushes its distal joint one way at each limit (:mod:`graspopt.hands.mjcf`); which
        limit a grasp rests it on depends on how the contacts load that joint. Two choices are tried, each a
        problem with ``[gripper] tendon_ends`` solved again, its answer the hand's own and verified like any
        other: every tendon at its other limit, then the limits a relaxed grasp loads the joints towards (the
        hand with every coupling in the middle of its play, free to carry torque either way: a relaxation, never
        an answer; :meth:`~graspopt.hands.gripper.Gripper.tendon_ends_for`).
        """
        problem, spec = result.problem, result.problem.gripper
        if result.status != "unreachable" or result.reason_code == "too_far_apart" or spec.tendon_ends:
            return result
        gripper = self.gripper(spec) if problem.solve.posture else None
        if gripper is None or not gripper.tendons:
            return result
        default, other = gripper.tendon_ends, {"lower": "upper", "upper": "lower"}
        tried: list[dict[str, str]] = []
        for k in range(2):
            if k == 0:  # every tendon at its other limit
                ends = {t: other.get(e, e) for t, e in default.items()}
            elif all(e == "middle" for e in default.values()):
                continue  # the relaxed hand is this one
            else:  # where a relaxed grasp loads them
                relaxed, loose = self._relaxed_ends(problem, gripper)
                self._spent(result, loose)
                ends = {**default, **relaxed}
            pinned = tuple(sorted((t, e) for t, e in ends.items() if e != "middle"))
            if ends == default or ends in tried or (solved and pinned == tuple(sorted(solved))):
                continue
            tried.append(ends)
            named = ", ".join(f"{t} {e}" for t, e in ends.items() if e != "middle")
            with console.phase(log, f"the tendons at {named}", short="tendons") as ph:
                answer = self._solve(replace(problem, gripper=replace(spec, tendon_ends=pinned)), None)
                ph.outcome = answer.status
            if answer.status == "success":
                self._spent(answer, result)  # the default ends' time, and the other tries'
                answer.message = f"the hand's tendons rest on these limits: {named} (at their default ends: "
                answer.message += f"{result.status}, {result.reason_code})"
                return answer
            self._spent(result, answer)
            result.message += f"; with its tendons at {named}: {answer.status} ({answer.reason_code})"
        return result

    def _relaxed_ends(self, problem: Problem, gripper: Gripper) -> tuple[dict[str, str], GraspResult]:
        """The tendon limits a grasp of the relaxed hand (every coupling free in its play) loads them towards.

        Returns:
            ``(the limits, by tendon; none without a grasp, the relaxed answer)``.
        """
        spec = problem.gripper
        if spec not in self._relaxed:
            self._relaxed[spec] = Gripper.from_spec(spec, {t: "middle" for t in gripper.tendons})
        with console.phase(log, "the tendons free in their play (which limits would a grasp rest them on?)",
                           short="tendons") as ph:  # fmt: skip
            plain = replace(problem, solve=replace(problem.solve, simulate=False))
            loose = self._solve(plain, None, self._relaxed[spec])
            ph.outcome = loose.status
        return self._needed_ends(loose, self._relaxed[spec]), loose

    @staticmethod
    def _spent(result: GraspResult, other: GraspResult) -> None:
        """``other``'s solve charged to ``result`` (a search its answer took): its builds, the rest stage 2's."""
        result.timing.build_s += other.timing.build_s
        result.timing.stage2_s += other.timing.total_s - other.timing.build_s
        result.timing.total_s += other.timing.total_s

    @staticmethod
    def _needed_ends(loose: GraspResult, relaxed: Gripper) -> dict[str, str]:
        """The tendon limits the relaxed grasp ``loose`` loads its distal joints towards (none without one)."""
        if loose.status != "success" or not loose.postures or loose.contacts is None:
            return {}
        post = loose.postures[0]
        c = loose.contacts.reordered(post.assignment)
        return relaxed.tendon_ends_for(post.base_transform, post.q, c.wrenches, c.points_m)

    def _blame_the_set(self, result: GraspResult) -> None:
        """When no grasp holds the set: whether the task alone has one, and which load that grasp cannot hold.

        Then the answer is ``unreachable`` with ``reason_code = "disturbance"`` naming the load and why
        (a joint's effort, the friction cones): the set, not the task, is what no grasp found holds.
        """
        if result.reason_code == "disturbance":
            return
        problem = result.problem
        plain = replace(
            problem, task=replace(problem.task, disturbances=None), solve=replace(problem.solve, simulate=False)
        )
        with console.phase(log, "the task without its disturbance set (which load is too much?)", short="diagnosis"):
            alone = self._solve(plain, None)
        result.timing.stage2_s += alone.timing.total_s
        result.timing.total_s += alone.timing.total_s
        if not (alone.found and alone.postures and alone.contacts is not None):
            return
        post, gripper = alone.postures[0], self.gripper(problem.gripper)
        report = hold_posture(
            gripper, post.base_transform, post.q, post.assignment, alone.contacts, problem.solve.stage2
        )
        miss = report.first_unheld()
        if miss is None:  # that grasp holds the set after all: it is the answer
            self._adopt(result, alone, post, report)
            return
        result.status, result.reason_code = "unreachable", "disturbance"
        result.message = (
            f"no grasp found holds the disturbance set; the task alone has a grasp, but at it {miss.name} "
            f"({', '.join(f'{x:.3g}' for x in miss.wrench)} N, N m) is not held: {miss.reason}; {result.message}"
        )

    @staticmethod
    def _adopt(result: GraspResult, alone: GraspResult, post: Any, report: Any) -> None:
        """The task-only grasp ``alone`` (its first posture), which holds every load of the set, as the answer."""
        post.hold = report
        if report.stiffness_Nm_per_rad is not None:
            post.stiffness_Nm_per_rad = report.stiffness_Nm_per_rad
        assert alone.contacts is not None
        source = alone.grasps[0].source if alone.grasps else "two-stage"
        result.status, result.reason_code, result.proof = "success", "", ""
        result.contacts, result.postures = alone.contacts, [post]
        result.grasps = [Grasp(alone.contacts, [post], source)]
        result.candidates = [alone.contacts, *result.candidates]
        result.message = "the search with the set found no grasp; the task's own grasp holds every load of it"

    def _solve(self, problem: Problem, warm_start: GraspResult | None, hand: Gripper | None = None) -> GraspResult:
        """Stage 1, then stage 2 over its candidates, then the simulation asked for (see :meth:`solve`).

        ``hand``: the gripper to pose instead of the problem's (the relaxation of :meth:`_other_tendon_ends`).
        """
        t0 = time.perf_counter()
        gripper = (hand or self.gripper(problem.gripper)) if problem.solve.posture else None
        early = self._mesh_hand_first(problem, gripper) if warm_start is None else None
        if early is not None and len(early.grasps) >= problem.solve.grasps:
            result = self._hand_first_answer(problem, early)
            self._simulate(result, gripper)
            result.timing.total_s = time.perf_counter() - t0
            result.timing.compiled = gripper is not None and self.postures.compiled(gripper)
            return result
        warm_c = warm_start.contacts if warm_start is not None else None
        s1_options, kind = problem.solve.stage1, problem.contact.effective_kind
        what = f"stage 1: {s1_options.n_contacts} {kind} contacts on the {problem.object.kind}"
        with console.phase(log, what, unit="IPOPT starts", short="stage 1") as ph:
            s1 = self.contacts.synthesize(
                problem.object, problem.object_task(), problem.contact, s1_options, warm_start=warm_c
            )
            ph.outcome = f"{s1.status} from {s1.starts} IPOPT start(s), {len(s1.candidates)} contact set(s)"
        result = GraspResult(
            status=s1.status,
            message=s1.message,
            problem=problem,
            reason_code=s1.reason_code,
            proof=s1.proof,
            contacts=s1.candidates[0] if s1.candidates else None,
            candidates=list(s1.candidates),
            timing=Timing(stage1_s=s1.solve_time, build_s=s1.build_time),
        )
        hf = early
        if hf is not None:
            self._charge(result, hf)
        if gripper is None:
            n, tips = problem.solve.stage1.n_contacts, len(problem.gripper.fingertips)
            why = f"{n} contacts, the gripper has {tips} fingertips" if n != tips else "[solve] posture = false"
            result.stage2_note = f"stage 2 skipped: {why}"
            self._contacts_hold_the_set(result)
        elif s1.found:
            warm_p = warm_start.postures[0] if warm_start is not None and warm_start.postures else None
            self._postures(result, gripper, s1, warm_p, hf)
        elif s1.status == "failed" or (hf is not None and hf.grasps):  # no proof against a grasp: the hand may find one
            if s1.status != "failed":
                log.warning("stage 1 says %s, yet the hand-first search verified a grasp: the grasp stands", s1.status)
            self._hand_first_only(result, gripper, hf)
        self._simulate(result, gripper)
        result.timing.total_s = time.perf_counter() - t0
        result.timing.compiled = gripper is not None and self.postures.compiled(gripper)
        return result

    @staticmethod
    def _contacts_hold_the_set(result: GraspResult) -> None:
        """Without stage 2: only the contact sets whose cones hold every load of the set stay (Clarabel per load)."""
        spec, problem = result.problem.solve.stage2.hold, result.problem
        if spec is None or not result.found:
            return
        misses = [unheld_at_contacts(problem.object, c, spec) for c in result.candidates]
        keep = [c for c, miss in zip(result.candidates, misses, strict=True) if not miss]
        if keep:
            result.candidates, result.contacts = keep, keep[0]
            return
        result.status, result.reason_code, result.contacts, result.candidates = "failed", "disturbance", None, []
        result.message = f"no contact set stage 1 found holds every load of the set: {misses[0]}"

    def _simulate(self, result: GraspResult, gripper: Gripper | None) -> None:
        """MuJoCo's check of the best grasp when ``[solve] simulate`` asks for it."""
        if not (result.problem.solve.simulate and gripper is not None and result.found and result.postures):
            return
        from .sim import simulate  # MuJoCo only when asked for (graspopt[sim])

        held = "the disturbance set" if result.postures[0].hold is not None else "the task's load"
        with console.phase(log, f"simulation (MuJoCo, {held})", short="simulation") as ph:
            result.simulation = simulate(result, gripper=gripper).to_dict()
            ph.outcome = "held" if result.simulation["held"] else "fell"
        if result.grasps:
            result.grasps[0].simulation = result.simulation

    def _mesh_hand_first(self, problem: Problem, gripper: Gripper | None) -> HandFirstResult | None:
        """On a mesh, the hand-first search before stage 1; None elsewhere.

        Most of stage 1's least-force contact sets on a mesh lie out of the hand's reach, so
        the search from where the hand touches runs first; when it finds the grasps asked
        for, stage 1 is not needed (a verified grasp also means no proof against one exists).
        """
        if gripper is None or not isinstance(problem.object, MeshShape):
            return None
        if problem.solve.stage1.n_contacts != len(problem.gripper.fingertips):
            return None
        return self.hand_first.solve(problem, gripper, problem.solve.grasps, [])

    @staticmethod
    def _charge(result: GraspResult, hf: HandFirstResult) -> None:
        """Add the hand-first search's time to ``result.timing`` (its builds apart)."""
        result.timing.stage2_s += hf.elapsed_s - hf.build_s
        result.timing.build_s += hf.build_s

    def _hand_first_answer(self, problem: Problem, hf: HandFirstResult) -> GraspResult:
        """The answer when the hand-first search alone found the grasps asked for (stage 1 not run)."""
        best = hf.grasps[0]
        why = "stage 1 not run: the search found the grasps asked for"
        result = GraspResult(
            status="success",
            message=f"{hf.summary()}: this grasp is {best.source}; {why}",
            problem=problem,
            contacts=best.contacts,
            candidates=[g.contacts for g in hf.grasps],
            postures=best.postures,
            grasps=hf.grasps,
        )
        self._charge(result, hf)
        return result

    def _postures(
        self, result: GraspResult, gripper: Gripper, s1: Stage1Result, warm_p: Any, early: HandFirstResult | None
    ) -> None:
        """Stage 2 over the candidates, then the hand-first search, then the coupled fallback.

        The two-stage path (the paper's) tries stage 1's candidates best first; each it
        reaches is a grasp. When it has fewer than ``[solve] grasps``, the hand-first search
        (:mod:`graspopt.grasps`) adds grasps from where the hand touches (on a mesh it runs first:
        most of stage 1's sets lie out of reach there); when neither found
        one, contacts, forces and posture are solved together from the two-stage attempts
        (:mod:`graspopt.stage2.reach`) before the answer is ``unreachable``. The grasps rank
        by stage 1's objective. A hand with more than three fingertips tries only the first
        :data:`MANY_FINGER_CANDIDATES` candidates in two stages, a mesh the first
        :data:`MESH_CANDIDATES`.
        """
        problem, wanted = result.problem, result.problem.solve.grasps
        mesh = isinstance(problem.object, MeshShape)
        grasps: list[Grasp] = []
        reasons: list[tuple[str, str]] = []
        attempts: list[tuple[Any, list[PostureSeed]]] = []
        note, hf_coupled = "", False
        hf_reasons: list[tuple[str, str]] = []
        for path in ("hand-first", "two-stage") if mesh else ("two-stage", "hand-first"):
            if len(grasps) >= wanted:
                break
            if path == "two-stage":
                grasps, reasons, attempts = self._two_stage(result, gripper, s1, warm_p, wanted, grasps)
                continue
            hf = early if early is not None else self._hand_first(result, gripper, wanted - len(grasps), grasps)
            grasps += [g for g in hf.grasps if distinct_from(g, grasps, problem.object.characteristic_length)]
            note, hf_coupled = hf.summary(), hf.coupled > 0
            hf_reasons = [("disturbance", f"hand-first: {u}") for u in hf.unheld[:1]]
        if not grasps:
            code, why = _main_reason(reasons + hf_reasons)
            tried = (
                f"{len(reasons)} of {len(s1.candidates)}" if len(reasons) < len(s1.candidates) else str(len(reasons))
            )
            two_stage = f"no posture of {gripper.name} reaches any of the {tried} stage-1 contact set(s) tried: {why}"
            two_stage += f"; {note}" if note else ""
            if self._coupled(result, gripper, attempts, two_stage, hand_first=not hf_coupled):
                result.grasps = [Grasp(result.contacts, result.postures, "coupled")]  # type: ignore[arg-type]
                return
            result.status, result.reason_code = "unreachable", code or "no_posture"
            result.message = f"{two_stage}; {result.message}" if result.message else two_stage
            return
        grasps.sort(key=lambda g: g.objective)
        best = grasps[0]
        result.grasps, result.contacts, result.postures = grasps, best.contacts, best.postures
        result.status, result.reason_code = "success", ""
        if not any(best.contacts is c for c in result.candidates):
            result.candidates = [best.contacts, *result.candidates]
        if best.source != "two-stage":
            tried = f"the best {len(reasons)} stage-1 contact set(s) are unreachable; " if reasons else ""
            result.message = f"{tried}{note}: this grasp is {best.source}" + (f"; {s1.message}" if s1.message else "")

    def _hand_first(self, result: GraspResult, gripper: Gripper, wanted: int, found: list[Grasp]) -> HandFirstResult:
        """The hand-first search for ``wanted`` more grasps than ``found``, its time in ``result.timing``."""
        hf = self.hand_first.solve(result.problem, gripper, wanted, found)
        self._charge(result, hf)
        return hf

    def _hand_first_only(self, result: GraspResult, gripper: Gripper, early: HandFirstResult | None) -> None:
        """When stage 1 found no contact set (without a proof), the hand-first search alone; else ``failed`` stays.

        ``early``: the search's result when it already ran (on a mesh, before stage 1).
        """
        hf = early if early is not None else self._hand_first(result, gripper, result.problem.solve.grasps, [])
        if not hf.grasps and hf.first_posed is not None and hf.answered:  # sets that hold the task: out of reach
            found = f"stage 1 found no contact set ({result.message})" if result.message else "stage 1 found none"
            result.status, result.reason_code, result.proof = (
                "unreachable",
                "disturbance" if hf.unheld else "no_posture",
                "",
            )
            result.contacts, result.candidates = hf.first_posed, [hf.first_posed]
            result.message = (
                f"{found}; the hand-first search's contact sets hold the task, but no posture of {gripper.name} "
                f"reaches them: {hf.summary()}" + (f"; {hf.unheld[0]}" if hf.unheld else "")
            )
            return
        if not hf.grasps:
            result.message = f"{result.message}; {hf.summary()}" if result.message else hf.summary()
            return
        best = hf.grasps[0]
        result.grasps, result.contacts, result.postures = hf.grasps, best.contacts, best.postures
        result.status, result.reason_code, result.proof = "success", "", ""
        result.candidates = [best.contacts, *result.candidates]
        result.message = f"stage 1 found no contact set ({result.message}); {hf.summary()}: this grasp is {best.source}"

    def _two_stage(
        self, result: GraspResult, gripper: Gripper, s1: Stage1Result, warm_p: Any, wanted: int, found: list[Grasp]
    ) -> tuple[list[Grasp], list[tuple[str, str]], list[tuple[Any, list[PostureSeed]]]]:
        """Stage 2 over stage 1's candidates: ``found`` and the grasps it reaches, why the others failed, attempts."""
        problem, timing = result.problem, result.timing
        reasons: list[tuple[str, str]] = []
        attempts: list[tuple[Any, list[PostureSeed]]] = []
        grasps = list(found)
        many = len(gripper.tip_ids) > ALL_ASSIGNMENTS_UP_TO
        keep = MANY_FINGER_CANDIDATES if many else MESH_CANDIDATES if isinstance(problem.object, MeshShape) else None
        pool = s1.candidates[:keep] if keep is not None else s1.candidates
        L = problem.object.characteristic_length
        spec = problem.solve.stage2.hold
        for k, cand in enumerate(pool):
            if len(grasps) >= wanted:
                break
            miss = "" if spec is None else unheld_at_contacts(problem.object, cand, spec)
            if miss:  # stage 1 chose these contacts for the task's own load; the set needs more
                reasons.append(("disturbance", f"stage-1 contact set {k + 1} cannot hold a load of the set: {miss}"))
                continue
            what = f"stage 2: candidate {k + 1} of {len(pool)}"
            with console.phase(log, what, short=f"stage 2 candidate {k + 1}/{len(pool)}") as ph:
                s2 = self.postures.solve(
                    gripper,
                    problem.object,
                    cand,
                    problem.solve.stage2,
                    warm_start=warm_p if k == 0 else None,
                    environment=problem.environment,
                )
                ph.outcome = f"{len(s2.postures)} posture(s)" if s2.postures else f"none [{s2.reason_code}]"
            timing.stage2_s += s2.solve_time - s2.build_time
            timing.build_s += s2.build_time
            if s2.postures:
                grasp = Grasp(cand, s2.postures, "two-stage")
                if distinct_from(grasp, grasps, L):
                    grasps.append(grasp)
                if k > 0 and len(grasps) == 1 and not found:
                    result.message = (
                        f"the best {k} stage-1 contact set(s) are unreachable; this is candidate {k + 1}"
                        + (f"; {s1.message}" if s1.message else "")
                    )
                continue
            reasons.append((s2.reason_code, s2.message))
            attempts.append((cand, s2.seeds))
        return grasps, reasons, attempts

    def _coupled(
        self, result: GraspResult, gripper: Gripper, attempts: list[Any], two_stage: str, hand_first: bool = True
    ) -> bool:
        """The coupled fallback; True when it found a grasp (then ``result`` holds it), else its note in the message."""
        problem, timing = result.problem, result.timing
        stage2, build = self.postures.problem(gripper, problem.object, problem.solve.stage2.objective)
        timing.build_s += build
        what = "coupled fallback: contacts, forces and posture together"
        with console.phase(log, what, unit="IPOPT starts", short="coupled fallback") as ph:
            fb = self.reach.solve(problem, gripper, stage2, attempts, hand_first=hand_first)
            ph.outcome = f"{'a grasp' if fb.contacts is not None else 'none'} from {fb.starts} start(s)"
        timing.build_s += fb.build_time
        timing.stage2_s += fb.solve_time - fb.build_time
        if fb.contacts is None or fb.posture is None:
            result.message = fb.message
            return False
        # the least-torque posture at the new contacts, started from the coupled one
        postures, elapsed = self.postures.least_torque_from(gripper, problem, fb.contacts, fb.posture)
        timing.stage2_s += elapsed
        result.status, result.reason_code = "success", ""
        result.contacts, result.postures = fb.contacts, postures
        result.candidates = [fb.contacts, *result.candidates]
        result.message = (
            f"{two_stage}; contacts, forces and posture solved together found this grasp ({fb.starts} coupled start(s))"
        )
        return True

    def capability_of(self, result: GraspResult, direction: Any, posture: int = 0) -> Capability:
        """Capability of a solved grasp at one of its postures along ``direction``.

        ``direction`` is a force direction (3) or a wrench direction (6); the
        grasp holds the task's external wrench plus ``alpha * direction``.

        Raises:
            ProblemError: the result has no posture.
        """
        if result.contacts is None or not result.postures:
            raise ProblemError("capability", f"capability needs a grasp with a posture; this result is {result.status}")
        gripper = self.gripper(result.problem.gripper)
        post, com = result.postures[posture], result.problem.object.com_m  # a force direction acts at the COM
        return self.capability.at_posture(gripper, result.contacts, post, result.external_wrench, direction, com)


def _main_reason(reasons: list[tuple[str, str]]) -> tuple[str, str]:
    """The ``(reason_code, message)`` of an ``unreachable`` answer: the set's or the effort's first, else the first."""
    for code in ("disturbance", "over_effort"):
        hit = next((r for r in reasons if r[0] == code), None)
        if hit is not None:
            return hit
    return reasons[0] if reasons else ("", "")


_DEFAULT: GraspSolver | None = None


def _check_passive_springs(problem: Problem, gripper: Gripper) -> None:
    """Raise when a passive hold is asked of a hand with joint springs (the passive model has none).

    Raises:
        ProblemError: ``solve.hold``, naming the springs.
    """
    hold = problem.solve.stage2.hold
    if problem.solve.posture and hold is not None and hold.mode == "passive" and gripper.has_springs:
        raise ProblemError(
            "solve.hold",
            f"a passive hold does not model joint springs, and this hand has them ({', '.join(gripper.springs_named)});"
            ' hold = "reactive" holds its loads with the springs in the statics',
        )


def solve(problem: Problem) -> GraspResult:
    """Solve ``problem`` with a process-wide :class:`GraspSolver` (built problems are reused)."""
    global _DEFAULT
    if _DEFAULT is None:
        _DEFAULT = GraspSolver()
    return _DEFAULT.solve(problem)
