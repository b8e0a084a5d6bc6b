"""Grasps that start from the hand: candidates (:mod:`graspopt.grasps.candidates`) made into verified grasps.

For each candidate, best first:

1. **forces** at its contacts: the least forces that hold the task with the squeeze
   margin (:func:`graspopt.stage1.forces.least_forces`, Clarabel), checked as
   every stage-1 answer is (:func:`graspopt.checks.contacts.check_contact_set`:
   equilibrium, cones, surface, force closure); a candidate whose contacts cannot
   hold the task is dropped here, before any posture is solved;
2. **posture** with the fingertips on those contacts: stage 2's NLP from the
   candidate's own postures and those fitted to its contacts
   (:meth:`graspopt.stage2.posture.PostureSolver.from_seeds`, no DE), verified by
   Pinocchio and coal;
3. where no posture reaches them exactly (a flat pad needs the surface normal
   opposite its own), **contacts, forces and posture together** from there
   (:meth:`graspopt.stage2.reach.CoupledReach.from_starts`), which moves the
   contacts to where the hand touches.

What verifies is a :class:`~graspopt.results.grasp.Grasp` (``source = "hand-first"``
from step 2, ``"coupled"`` from step 3). Grasps are distinct when some contact
lies :data:`DISTINCT_L` of the object's size from the other's (in any order of the
fingertips) or the hand's base lies :data:`DISTINCT_BASE_M` or
:data:`DISTINCT_ROT_DEG` away. The search stops once it has the grasps asked for,
or has tried :data:`MAX_CANDIDATES` candidates in step 2 and :data:`MAX_COUPLED`
in step 3 (:data:`MANY_CANDIDATES` and :data:`MANY_COUPLED` with more than three
fingertips; each grasp asked for beyond the first adds :data:`PER_EXTRA_GRASP` to
the candidates sampled, ranked and posed, and one to those coupled); no wall-clock
limit, so the same problem gives the same grasps on any machine, and it draws its
samples with its own seed (:data:`SEARCH_SEED`), so its answer is the same for every
``[solve] seed``.
"""

from __future__ import annotations

import logging
import math
import time
from collections import OrderedDict
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import console
from ..checks.contacts import check_contact_set
from ..checks.posture import face_normals, tilted_faces
from ..hands.gripper import Gripper
from ..model.options import PostureOptions
from ..model.problem import Problem
from ..multistart import INFEASIBLE_STATUSES
from ..objects.shapes import Shape
from ..objects.symbolic import symbolic
from ..results.contact_set import ContactSet
from ..results.grasp import Grasp
from ..results.posture import PostureResult
from ..rotations import pose_from_zyx
from ..stage1.forces import least_forces
from ..stage2.hand_rows import inner_face_tips
from ..stage2.hold import set_forces
from ..stage2.posture import PostureSolver, verify_posture
from ..stage2.reach import CoupledReach
from .candidates import Candidate, antipodal_candidates, closing_candidates, edge_candidates, pad_candidates

FloatArray = NDArray[np.float64]

__all__ = ["DISTINCT_BASE_M", "DISTINCT_L", "DISTINCT_ROT_DEG", "HandFirst", "HandFirstResult", "distinct_from"]

log = logging.getLogger(__name__)

#: the seed of the search's samples and fitted postures, whatever ``[solve] seed`` is: an object the search
#: grasps gets a grasp for every seed (the same one; ``[solve] grasps`` asks for more)
SEARCH_SEED = 0
#: candidates sampled, and tried in step 2 at most
POOL, MAX_CANDIDATES = 32, 6
#: per antipodal pair, its variants on the object's edges for fingertips inside flat faces (ranked before it)
EDGE_VARIANTS = 3
#: stage 2's refused postures at a candidate whose forces are solved again for its flat faces' tilt, at most
FACE_REFITS = 2
#: candidates tried in step 3 (contacts, forces and posture together) at most
MAX_COUPLED = 3
#: the same two limits for a hand with more than three fingertips (each start costs several times more)
MANY_CANDIDATES, MANY_COUPLED = 3, 1
#: candidates whose forces hold that are ranked by stage 2's surrogate (in the sampler's order)
RANKED = 24
#: for each grasp asked for beyond the first: this many more candidates sampled, ranked and posed (one more coupled)
PER_EXTRA_GRASP = 2
#: with a disturbance set, candidates whose surrogate is within this factor of the best (or below
#: SET_COST_FLOOR) come first, each group ranked by its worst load's least forces (a grasp that holds every
#: load with little force also has the margin a passive hold needs)
SET_COST_BAND, SET_COST_FLOOR = 10.0, 1e-3
#: IPOPT statuses that are answers (converged, or a local proof of infeasibility), not solver failures; a start
#: ended as stalled (multistart.STALLED) is not one, as an iteration limit is not: fewer answered starts can
#: leave ``failed`` where a proof would have given ``unreachable``, never the other way
ANSWERED = frozenset({"Solve_Succeeded", *INFEASIBLE_STATUSES})
#: objects whose candidates the search keeps (a planning loop's new task on the same object samples no more)
SAMPLED_KEPT = 4
#: stage-2 IPOPT starts per candidate; per candidate on the object's edges (a face that turns about the edge: a
#: narrow set of postures), and candidates posed for a hand with fingertips inside flat faces
STARTS_PER_CANDIDATE, EDGE_STARTS, EDGE_CANDIDATES = 2, 4, 10
#: grasps differ when a contact moved this share of L, or the base this far [m] or this much [deg]
DISTINCT_L, DISTINCT_BASE_M, DISTINCT_ROT_DEG = 0.15, 0.01, 15.0


@dataclass
class HandFirstResult:
    """What the hand-first search found.

    Attributes:
        grasps: verified grasps, best (least stage-1 objective) first.
        tried: candidates whose forces held (posed in step 2).
        sampled: candidates sampled.
        coupled: candidates tried in step 3.
        build_s: time spent building CasADi problems [s].
        elapsed_s: the search's wall time, builds included [s].
        notes: why candidates were dropped, counted.
        unheld: with a disturbance set, why candidates failed it: the load their contacts' cones
            cannot hold, or that no posture reaching them held.
        first_posed: the first candidate's contact set posed in step 2 (its forces hold the task), or None.
        answered: step 2's IPOPT runs that ended converged or locally infeasible (not a solver failure).
    """

    grasps: list[Grasp] = field(default_factory=list)
    build_s: float = 0.0
    elapsed_s: float = 0.0
    tried: int = 0
    sampled: int = 0
    coupled: int = 0
    notes: dict[str, int] = field(default_factory=dict)
    unheld: list[str] = field(default_factory=list)
    first_posed: ContactSet | None = None
    answered: int = 0

    def summary(self) -> str:
        """One line: what was sampled, tried and found."""
        why = ", ".join(f"{v} {k}" for k, v in sorted(self.notes.items()))
        return (
            f"{self.sampled} hand-first candidate(s), {self.tried} posed, {self.coupled} solved with their contacts "
            f"free: {len(self.grasps)} grasp(s)" + (f" ({why})" if why else "")
        )


def _presses_edges(shape: Shape, gripper: Gripper) -> bool:
    """Whether a fingertip inside a flat face may press on this object's edges: stage 2 has its support function.

    (:func:`~graspopt.stage2.hand_rows.inner_face_tips`; a superquadric has no CasADi one, and its inner faces
    stay flat on it.)
    """
    return bool(inner_face_tips(gripper)) and symbolic(shape).lowest is not None


def _with_edges(shape: Shape, gripper: Gripper, pairs: list[Candidate]) -> list[Candidate]:
    """Each antipodal pair after :data:`EDGE_VARIANTS` of it on the object's edges (fingertips inside flat faces).

    Such a fingertip lies flat on a face of the object at few openings: its pair's variants on the edges come
    first.
    """
    out: list[Candidate] = []
    for c in pairs:
        out += [*edge_candidates(shape, gripper, [c], EDGE_VARIANTS), c]
    return out


def _unseeded(problem: Problem) -> PostureOptions:
    """Stage 2's options with the search's own seed (the search does not depend on ``[solve] seed``)."""
    return replace(problem.solve.stage2, seed=SEARCH_SEED)


def distinct_from(grasp: Grasp, others: list[Grasp], length_m: float) -> bool:
    """Whether ``grasp`` differs from every one of ``others`` (see the module docstring)."""
    return all(_differ(grasp, o, length_m) for o in others)


def _differ(a: Grasp, b: Grasp, length_m: float) -> bool:
    pa, pb = a.contacts.points_m, b.contacts.points_m
    if len(pa) != len(pb):
        return True
    order = np.argmin(np.linalg.norm(pa[:, None] - pb[None], axis=2), axis=1)
    if float(np.linalg.norm(pa - pb[order], axis=1).max()) > DISTINCT_L * length_m:
        return True
    if not a.postures or not b.postures:
        return False
    Ta, Tb = a.postures[0].base_transform, b.postures[0].base_transform
    cos = (np.trace(Ta[:3, :3].T @ Tb[:3, :3]) - 1.0) / 2.0
    angle = math.degrees(math.acos(float(np.clip(cos, -1.0, 1.0))))
    return bool(np.linalg.norm(Ta[:3, 3] - Tb[:3, 3]) > DISTINCT_BASE_M or angle > DISTINCT_ROT_DEG)


class HandFirst:
    """The hand-first search (module docstring), on the pipeline's stage-2 solvers (their NLPs shared)."""

    def __init__(self, postures: PostureSolver, reach: CoupledReach) -> None:
        self.postures, self.reach = postures, reach
        self._sampled: OrderedDict[tuple[Any, ...], tuple[Shape, list[Candidate]]] = OrderedDict()

    def candidates(self, problem: Problem, gripper: Gripper) -> list[Candidate]:
        """The candidates of ``problem`` for ``gripper``, best first (antipodal pairs for two fingertips).

        They depend on the object, the hand and the contact model only, not on the task: the
        last :data:`SAMPLED_KEPT` objects' candidates are kept, so a planning loop that solves
        new tasks on the same object samples once.
        """
        shape, s1, model = problem.object, problem.solve.stage1, problem.contact
        pool = POOL + PER_EXTRA_GRASP * (problem.solve.grasps - 1)
        key = (id(shape), id(gripper), model.effective_kind, model.mu_eff, s1.min_contact_distance_m, pool)
        kept = self._sampled.get(key)
        if kept is not None and kept[0] is shape:
            self._sampled.move_to_end(key)
            return kept[1]
        cands = self._sample(problem, gripper, pool)
        self._sampled[key] = (shape, cands)
        while len(self._sampled) > SAMPLED_KEPT:
            self._sampled.popitem(last=False)
        return cands

    @staticmethod
    def _sample(problem: Problem, gripper: Gripper, pool: int) -> list[Candidate]:
        shape, s1 = problem.object, problem.solve.stage1
        if len(gripper.tip_ids) == 2 and all(t.kind == "pad" for t in gripper.fingertips):
            return pad_candidates(shape, gripper, SEARCH_SEED, s1.min_contact_distance_m, pool)
        if len(gripper.tip_ids) == 2:
            mu = problem.contact.mu_eff if problem.contact.effective_kind != "frictionless" else 0.0
            pairs = antipodal_candidates(shape, gripper, mu, SEARCH_SEED, s1.min_contact_distance_m, pool)
            return _with_edges(shape, gripper, pairs) if _presses_edges(shape, gripper) else pairs
        return closing_candidates(shape, gripper, SEARCH_SEED, s1.min_contact_distance_m, pool)

    def solve(self, problem: Problem, gripper: Gripper, wanted: int, found: list[Grasp]) -> HandFirstResult:
        """Up to ``wanted`` verified grasps distinct from ``found`` and from each other.

        Args:
            problem: the problem (its object, task, contact model and options).
            gripper: its hand.
            wanted: grasps asked for.
            found: grasps already found (by the two-stage path): the new ones differ from them.
        """
        t0 = time.perf_counter()
        res = HandFirstResult()
        _, res.build_s = self.postures.problem(gripper, problem.object, problem.solve.stage2.objective)
        cands = self.candidates(problem, gripper)
        res.sampled = len(cands)
        extra = PER_EXTRA_GRASP * (wanted - 1)  # more grasps asked for: more candidates ranked, posed and coupled
        ranked = self._reachable_first(problem, gripper, cands, res, RANKED + extra)
        many = len(gripper.tip_ids) > 3
        posed: list[tuple[ContactSet, Candidate, list[FloatArray]]] = []
        with console.phase(log, "hand-first: posing the candidates", unit="candidates", short="hand-first") as ph:
            edges = _presses_edges(problem.object, gripper)
            n_posed = MANY_CANDIDATES if many else (EDGE_CANDIDATES if edges else MAX_CANDIDATES)
            for cs, cand in ranked[: n_posed + extra]:
                if len(res.grasps) >= wanted:
                    break
                res.tried += 1
                res.first_posed = res.first_posed or cs
                console.step()
                post, seeds, refused = self._pose(problem, gripper, cs, cand, res)
                if post is None and refused and inner_face_tips(gripper):
                    cs, post = self._face_forces(problem, gripper, cs, refused, res)
                if post is not None:
                    self._keep(Grasp(cs, post, "hand-first"), found, res, problem)
                else:
                    posed.append((cs, cand, seeds))
            ph.outcome = res.summary()
        if len(res.grasps) < wanted and posed:
            n_coupled = (MANY_COUPLED if many else MAX_COUPLED) + (wanted - 1)
            self._coupled(problem, gripper, posed[:n_coupled], wanted, found, res)
        res.grasps.sort(key=lambda g: g.objective)
        res.elapsed_s = time.perf_counter() - t0
        return res

    def _reachable_first(
        self, problem: Problem, gripper: Gripper, cands: list[Candidate], res: HandFirstResult, n_ranked: int
    ) -> list[tuple[ContactSet, Candidate]]:
        """The first ``n_ranked`` candidates whose contacts hold the task, the nearest to a reaching posture first.

        Ranked by stage 2's penalty surrogate at the best of the candidate's own and fitted postures
        (:meth:`~graspopt.stage2.posture.PostureSolver.seed_cost`: the fingertips' distance from the
        contacts, collisions, torques), the sampler's own rank breaking ties.
        """
        scored: list[tuple[float, int, ContactSet, Candidate]] = []
        worst: list[float] = []
        for rank, cand in enumerate(cands):
            if len(scored) >= n_ranked:
                break
            cs = self._forces(problem, cand, res, worst)
            if cs is not None:
                cost = self.postures.seed_cost(
                    gripper, problem.object, cs, _unseeded(problem), cand.seeds, problem.environment
                )
                scored.append((cost, rank, cs, cand))
        if worst:  # a disturbance set: among those the hand nearly reaches, the least worst-load forces first
            band = max(SET_COST_BAND * min(s[0] for s in scored), SET_COST_FLOOR)
            order = sorted(range(len(scored)), key=lambda k: (scored[k][0] > band, worst[k], scored[k][0], k))
            return [(scored[k][2], scored[k][3]) for k in order]
        scored.sort(key=lambda s: (s[0], s[1]))
        return [(cs, cand) for _, _, cs, cand in scored]

    def _face_forces(
        self, problem: Problem, gripper: Gripper, cs: ContactSet, refused: list[FloatArray], res: HandFirstResult
    ) -> tuple[ContactSet, list[PostureResult] | None]:
        """Where stage 2 reached the contacts with a fingertip's flat face tilted on an edge, forces for that tilt.

        A posture stage 2 converged to but the verification refused (``refused``) may press a face on an
        edge of the object at a tilt the least forces' cones did not know: the forces solved again in the cones
        of both the object's and the faces' normals there (:func:`~graspopt.checks.posture.face_normals`), and
        the posture verified with them. The contact set and the posture, or ``cs`` and None.
        """
        G, nq = gripper.size_m, gripper.nq
        order = list(range(len(gripper.tip_ids)))
        for x in refused[:FACE_REFITS]:
            base, q = np.concatenate([x[:3] * G, x[3:6]]), x[6 : 6 + nq]
            faces = face_normals(gripper, pose_from_zyx(base[:3], base[3:6]), q, cs.normals)
            if not tilted_faces(faces, cs.normals):  # no face tilted: the same forces, refused again
                continue
            refit = self._forces_at(problem, cs.points_m, cs.normals, cs.patches, res, also_normals=faces)
            if refit is None:
                continue
            post = verify_posture(
                gripper, problem.object, base, q, order, refit, _unseeded(problem), problem.environment
            )
            if post is not None:
                return refit, [post]
        return cs, None

    def _forces(
        self, problem: Problem, cand: Candidate, res: HandFirstResult, worst: list[float] | None = None
    ) -> ContactSet | None:
        """The candidate's contact set with the least forces that hold the task, checked; None when none do."""
        return self._forces_at(problem, cand.points_m, cand.normals, cand.patches, res, worst)

    def _forces_at(
        self,
        problem: Problem,
        points_m: FloatArray,
        normals: FloatArray,
        patches: NDArray[np.int64],
        res: HandFirstResult,
        worst: list[float] | None = None,
        also_normals: FloatArray | None = None,
    ) -> ContactSet | None:
        """The least forces at these contacts that hold the task (in the cones of ``also_normals`` too), checked."""
        shape, model, s1 = problem.object, problem.contact, problem.solve.stage1
        w_ext = problem.external_wrench()
        floor = s1.normal_floor_N(w_ext)
        L = shape.characteristic_length
        opt = least_forces(model, points_m, normals, w_ext, L, floor, also_normals=also_normals)
        if not opt.optimal:
            res.notes["cannot hold the task"] = res.notes.get("cannot hold the task", 0) + 1
            return None
        cs = ContactSet(
            np.array(points_m, float),
            np.array(normals, float),
            opt.forces_N,
            opt.torsions_Nm,
            np.array(patches, np.int64),
            model,
            np.asarray(w_ext, float),
            shape.characteristic_length,
            force_status="optimal" if also_normals is None else "",  # second cones: not the one-cone optimum
            equilibrium_multiplier=opt.multiplier if also_normals is None else None,
            normal_floor_N=floor,
            com_m=shape.com_m,
        )
        chk = check_contact_set(
            shape,
            model,
            w_ext,
            cs,
            min_distance_m=s1.min_contact_distance_m,
            require_force_closure=s1.stability == "force_closure",
            min_normal_N=floor,
        )
        if not chk.ok:
            res.notes["failed the contact checks"] = res.notes.get("failed the contact checks", 0) + 1
            log.info("hand-first candidate rejected: %s", "; ".join(chk.problems))
            return None
        spec = problem.solve.stage2.hold
        if spec is None:
            return cs
        miss, most = set_forces(shape, cs, spec)
        if miss:
            res.notes["cannot hold a load of the set"] = res.notes.get("cannot hold a load of the set", 0) + 1
            res.unheld.append(miss)
            return None
        if worst is not None:
            worst.append(most)
        return cs

    def _pose(
        self, problem: Problem, gripper: Gripper, cs: ContactSet, cand: Candidate, res: HandFirstResult
    ) -> tuple[list[PostureResult] | None, list[FloatArray], list[FloatArray]]:
        """Stage 2 at the candidate's contacts from its own and fitted postures.

        Returns:
            The postures (None), the closest seeds, and the converged postures the verification refused.
        """
        s2 = self.postures.from_seeds(
            gripper,
            problem.object,
            cs,
            _unseeded(problem),
            cand.seeds,
            EDGE_STARTS if cand.kind == "edge" else STARTS_PER_CANDIDATE,
            environment=problem.environment,
        )
        res.build_s += s2.build_time
        res.answered += sum(o in ANSWERED for o in s2.outcomes)
        if s2.reason_code == "disturbance":
            res.unheld.append(s2.message)
        return (s2.postures or None), [s.x for s in s2.seeds], s2.refused

    def _coupled(
        self,
        problem: Problem,
        gripper: Gripper,
        posed: list[tuple[ContactSet, Candidate, list[FloatArray]]],
        wanted: int,
        found: list[Grasp],
        res: HandFirstResult,
    ) -> None:
        """Step 3 from the candidates stage 2 came closest on (their best seed each)."""
        starts = [(cs, seeds[0]) for cs, _, seeds in posed if seeds]
        what = "hand-first: contacts, forces and posture together"
        with console.phase(log, what, unit="IPOPT starts", short="hand-first coupled") as ph:
            for cs, x in starts:
                if len(res.grasps) >= wanted:
                    break
                res.coupled += 1
                out = self.reach.from_starts(problem, gripper, [(cs, x)])
                res.build_s += out.build_time
                if out.contacts is not None and out.posture is not None:
                    postures, _ = self.postures.least_torque_from(gripper, problem, out.contacts, out.posture)
                    self._keep(Grasp(out.contacts, postures, "coupled"), found, res, problem)
            ph.outcome = f"{res.coupled} start(s), {len(res.grasps)} grasp(s) in all"

    @staticmethod
    def _keep(grasp: Grasp, found: list[Grasp], res: HandFirstResult, problem: Problem) -> None:
        """Add ``grasp`` unless it repeats one already found."""
        L = problem.object.characteristic_length
        if distinct_from(grasp, found + res.grasps, L):
            res.grasps.append(grasp)
        else:
            res.notes["repeated a grasp"] = res.notes.get("repeated a grasp", 0) + 1
