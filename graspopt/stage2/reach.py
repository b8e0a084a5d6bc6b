"""Contacts, forces and posture solved together: stage 2's fallback before answering ``unreachable``.

When stage 2 reaches none of stage 1's contact sets, the contacts may still be
reachable elsewhere on the object. One NLP (:class:`CoupledReachProblem`) holds
the stage-1 constraints of the task (:func:`graspopt.stage1.nlp.contact_block`),
the stage-2 reach constraints with fingertip ``i`` on contact ``i``
(:func:`graspopt.stage2.nlp.reach_constraints`: sphere tips, points, pads and
their normals, clearance, manipulability) and the torque limits at the contact
points, and minimises stage 1's least-force objective. Its starts
(:class:`CoupledReach`):

* **two-stage**: each stage-1 contact set, in the order of an assignment stage 2
  tried, with that attempt's best posture (least stage-2 penalty: DE's best
  member or where IPOPT stopped, :class:`~graspopt.stage2.posture.PostureSeed`);
* **hand-first**: the hand's cached random postures turned by the 24 rotations
  of the cube (the object's axes) and centred on the object, their fingertips
  projected on its surface; the best few per set of faces (patches), a quarter
  of the object's size apart, the base then refitted to those contacts by stage
  2's seeding. These reach faces stage 1 did
  not choose: a parallel jaw on a box's sides when stage 1 put its contacts on
  the top and bottom, farther apart than the jaw opens.

Starts are ranked by the stage-2 penalty surrogate (the same function for both
kinds, alternating between them); at most :data:`MAX_STARTS` run, each within
:data:`COUPLED_MAX_ITER` iterations, none once :data:`COUPLED_TOTAL_ITER` are
used, and no wall-clock limit (so the same problem and seed give the same answer
on a loaded machine); the first that verifies is the answer. The answer's
contacts are projected on their faces with the forces' least-norm correction
(:func:`graspopt.stage1.synthesizer.polish`) and pass the same checks as every
other answer (:func:`graspopt.checks.contacts.check_contact_set`,
:func:`graspopt.stage2.posture.verify_posture`).
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field, replace
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from .. import console
from ..checks.contacts import check_contact_set
from ..checks.posture import face_normals
from ..hands.gripper import Gripper
from ..hands.kinematics import zyx_pose
from ..model.contact import ContactModel
from ..model.environment import ENV_PARAMS
from ..model.problem import Problem
from ..multistart import IpoptSolver, StallRule
from ..objects.shapes import Shape
from ..results.contact_set import ContactSet
from ..results.posture import PostureResult
from ..rotations import pose_from_zyx
from ..stage1.cones import closure_coefficients, n_polar, to_polar
from ..stage1.forces import least_forces
from ..stage1.nlp import contact_block, contact_bounds, set_in_nlp
from ..stage1.synthesizer import force_scale, polish
from .nlp import (
    PostureProblem,
    face_cone_rows,
    inverse_limits,
    one_way_rows,
    posture_bounds,
    reach_constraints,
    servo_rows,
    slide_offsets,
)
from .posture import PostureSeed, verify_posture
from .seeding import aligned_seeds, random_postures

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

__all__ = [
    "MAX_STARTS",
    "CoupledReach",
    "CoupledReachProblem",
    "CoupledReachResult",
    "crowded",
    "verified_coupled_answer",
]

log = logging.getLogger(__name__)

#: coupled starts run at most (no wall-clock budget: the same problem and seed run the same starts on any
#: machine, however loaded; COUPLED_MAX_ITER bounds each, COUPLED_TOTAL_ITER all of them together)
MAX_STARTS = 6
#: IPOPT iterations of one coupled start
COUPLED_MAX_ITER = 150
#: a coupled start on a primitive that at its 80th iteration or later has violated a row by over 1e-3 at each of
#: its last eleven iterates is ended (``benchmarks/stalls.py``)
COUPLED_STALL = StallRule(after=80, violation=1e-3, window=10)
#: none on a mesh, whose coupled starts that converge late wander far first (``benchmarks/stalls.py --meshes``)
COUPLED_MESH_STALL: StallRule | None = None
#: IPOPT iterations of all the coupled starts together: no start begins once they are used up (about three
#: starts that run to their limit; a start that converges takes 20-60)
COUPLED_TOTAL_ITER = 450
#: random postures turned by the cube's rotations in the hand-first starts
HAND_FIRST_POSTURES = 48
#: hand-first starts kept, per set of faces and in all (least penalty first)
HAND_FIRST_KEPT = 3


@dataclass
class CoupledReachResult:
    """The coupled fallback's answer.

    Attributes:
        contacts: the verified contact set (None: none found).
        posture: its verified posture, fingertip ``i`` on contact ``i``.
        message: what was tried, when nothing verified.
        starts: coupled IPOPT starts run.
        iterations: their IPOPT iterations, all together.
        outcomes: their IPOPT statuses.
        solve_time: wall time [s].
        build_time: time spent building CasADi problems [s].
    """

    contacts: ContactSet | None
    posture: PostureResult | None
    message: str
    starts: int = 0
    iterations: int = 0
    outcomes: list[str] = field(default_factory=list)
    solve_time: float = 0.0
    build_time: float = 0.0


class CoupledReachProblem:
    """Stage 1's least force with stage 2's reach and torque limits: one NLP (see the module docstring).

    Variables ``[C (3 x N), Z (polar forces), Lam (internal forces), t / G, yaw, pitch, roll, q, slide]``.
    """

    def __init__(
        self,
        gripper: Gripper,
        shape_cls: type[Shape],
        n_shape_par: int,
        model: ContactModel,
        stability: str,
        extra_loads: int = 0,
    ) -> None:
        n, nq, G = len(gripper.tip_ids), gripper.nq, gripper.size_m
        self.n, self.nq, self.gripper, self.model, self.extra_loads = n, nq, gripper, model, extra_loads
        b = contact_block(shape_cls, n_shape_par, n, model, stability, "cartesian", extra_loads)
        self.nz, self.n_lam = n_polar(model), b.Lam.numel()
        xb, q, slide = ca.SX.sym("xb", 6), ca.SX.sym("q", nq), ca.SX.sym("slide", len(gripper.slides))
        L, clearance, floor, F_s = ca.SX.sym("L"), ca.SX.sym("clear"), ca.SX.sym("floor"), ca.SX.sym("F_s")
        inv_lim, env = ca.SX.sym("inv_lim", nq), ca.SX.sym("env", ENV_PARAMS)
        base = ca.vertcat(G * xb[0:3], xb[3:6])
        contacts_m = L * ca.horzcat(*b.pts)
        normals = ca.horzcat(*b.nrms)
        targets = contacts_m + ca.horzcat(*[float(r) * nn for r, nn in zip(gripper.tip_radii, b.nrms, strict=True)])
        reach = reach_constraints(gripper, shape_cls, base, q, targets, b.sp, L, clearance, normals, slide, env)

        def use_of(forces: list[ca.SX], torsions: list[ca.SX]) -> ca.SX:
            """``tau_j / limit_j`` of the wrenches ``[F_s f; F_s L t n]``, and the one-way couplings' rows (>= 0)."""
            W = ca.vertcat(
                F_s * ca.horzcat(*forces),
                F_s * L * ca.horzcat(*[t * nn for t, nn in zip(torsions, b.nrms, strict=True)]),
            )
            tau = gripper.kinematics.torques_at(zyx_pose(base), q, W, contacts_m)
            held = one_way_rows(gripper, base, q, W, contacts_m) / (F_s * G)  # >= 0 (one-way couplings)
            return ca.vertcat(tau * inv_lim, held, servo_rows(gripper, q, tau).g)

        # the task's load and, with a set, every load of it within the efforts at the one posture
        uses = [use_of(b.forces, b.torsions)] + [use_of(*ft) for ft in zip(b.load_forces, b.load_torsions, strict=True)]
        n_held, servo = len(gripper.one_way), servo_rows(gripper, q, ca.SX.zeros(nq))
        lb_use = np.concatenate([-np.ones(nq), np.zeros(n_held), servo.lower])
        ub_use = np.concatenate([np.ones(nq), np.full(n_held, np.inf), servo.upper])
        g_r, lb_r, ub_r = reach.constraints(floor)
        loads = [(b.forces, b.torsions), *zip(b.load_forces, b.load_torsions, strict=True)]
        faces = ca.vertcat(*[face_cone_rows(gripper, base, q, f, t, model, b.mu, b.gam) for f, t in loads])
        g = ca.vertcat(*b.g, g_r, faces, *uses)
        lbg = np.concatenate([b.lb, lb_r, np.zeros(faces.numel()), *[lb_use] * len(uses)])
        ubg = np.concatenate([b.ub, ub_r, np.full(faces.numel(), np.inf), *[ub_use] * len(uses)])
        x = ca.vertcat(ca.vec(b.C), ca.vec(b.Z), ca.vec(b.Lam), xb, q, slide, b.extra_x)
        p = ca.vertcat(b.w, b.mu, b.gam, b.dmin, b.sp, ca.vec(b.pp), L, clearance, floor, F_s, inv_lim)
        p = ca.vertcat(p, b.mu_fc, b.gam_fc, env, ca.vec(b.ws))
        self.solver = IpoptSolver(
            f"coupled_reach_{gripper.name}_{shape_cls.kind}" + (f"_set{extra_loads}" if extra_loads else ""),
            x,
            p,
            b.obj,
            g,
            lbg,
            ubg,
            {
                "ipopt.max_iter": COUPLED_MAX_ITER,
                "ipopt.tol": 1e-8,
                "ipopt.constr_viol_tol": 1e-10,
            },
            COUPLED_MESH_STALL if shape_cls.kind == "mesh" else COUPLED_STALL,
        )
        self._unpack = ca.Function("coupled_reach_unpack", [x, p], [ca.horzcat(*b.pts), ca.horzcat(*b.forces)])
        self._torsions = ca.Function("coupled_reach_torsions", [x, p], [ca.horzcat(*b.torsions)])
        Pc = ca.SX.sym("Pc", 3, n)
        self._slide = ca.Function("coupled_reach_slide", [xb, q, Pc], [slide_offsets(gripper, base, q, Pc)])
        self.contacts_end = 3 * n + self.nz * n + self.n_lam
        lo, hi = posture_bounds(gripper)
        nc = self.contacts_end
        n_extra = b.extra_x.numel()
        self.lbx = np.concatenate([[-1.2] * (3 * n), np.full(nc - 3 * n, -np.inf), lo, np.full(n_extra, -np.inf)])
        self.ubx = np.concatenate([[1.2] * (3 * n), np.full(nc - 3 * n, np.inf), hi, np.full(n_extra, np.inf)])
        self.build_time = self.solver.build_time

    def unpack(self, x: FloatArray, p: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Unit points (N, 3), unit forces (N, 3), unit torsions (N,)."""
        P, F = (np.asarray(v).T for v in self._unpack(x, p))
        return P, F, np.asarray(self._torsions(x, p)).ravel()

    def base_and_q(self, x: FloatArray) -> tuple[FloatArray, FloatArray]:
        """``[x, y, z, yaw, pitch, roll]`` [m, rad] and the joint angles of a solution."""
        o = self.contacts_end
        return np.concatenate([x[o : o + 3] * self.gripper.size_m, x[o + 3 : o + 6]]), x[o + 6 : o + 6 + self.nq]

    def start(self, contacts: ContactSet, lam: FloatArray | None, x_posture: FloatArray, F_s: float) -> FloatArray:
        """A start from contacts (fingertip ``i`` on contact ``i``), their forces, and ``[t/G, angles, q]``."""
        model, L = self.model, contacts.length_m
        x_vars = model.to_contact_variables(contacts.forces_N / F_s, contacts.torsions_Nm / (F_s * L), contacts.normals)
        z0 = to_polar(model, x_vars, contacts.normals, model.mu_eff, model.torsion_eff_m / L)
        parts = [contacts.points_m.ravel() / L, z0.ravel()]
        if self.n_lam:
            parts.append((lam if lam is not None else _internal_start(model, contacts)).ravel())
        xb, q = x_posture[:6], x_posture[6 : 6 + self.nq]
        slide = np.asarray(self._slide(xb, q, contacts.points_m.T)).ravel()
        extra = [np.tile(z0.ravel(), self.extra_loads), [1.0 + float(np.sum(z0**2))]] if self.extra_loads else []
        return np.concatenate([*parts, xb, q, slide, *extra])

    def bounds(self, shape: Shape) -> tuple[FloatArray, FloatArray]:
        """``(lbx, ubx)`` with the contacts' unit coordinates bounded by the shape's :meth:`~Shape.unit_box`."""
        return contact_bounds(shape, self.n, self.lbx, self.ubx)

    def parameters(self, problem: Problem, contacts: ContactSet, w_hat: FloatArray, F_s: float) -> FloatArray:
        """The parameter vector (``w_hat``: the task wrench over ``F_s`` and ``F_s L``; the set's loads alike).

        ``contacts`` are the start's: their patches, and their points, near which a mesh keeps its support vertices.
        """
        shape, model, s1, s2 = problem.object, problem.contact, problem.solve.stage1, problem.solve.stage2
        L = shape.characteristic_length
        mu_fc, gam_fc_m = closure_coefficients(model)
        loads = (
            []
            if not self.extra_loads or s2.hold is None
            else [shape.wrench_about_origin(w) for _, w in s2.hold.wrenches()]
        )
        extra = [np.concatenate([w[:3] / F_s, w[3:] / (F_s * L)]) for w in loads]
        return np.concatenate(
            [
                w_hat,
                [model.mu_eff, model.torsion_eff_m / L, s1.min_contact_distance_m / L],
                shape.unit_params_near(contacts.points_m),
                *[shape.patch_params(int(k)) for k in contacts.patches],
                [L, s2.clearance_m, s2.manipulability_floor, F_s],
                inverse_limits(self.gripper, s2),
                [mu_fc, gam_fc_m / L],
                problem.environment.parameters(L),
                *extra,
            ]
        ).astype(float)


def _internal_start(model: ContactModel, contacts: ContactSet) -> FloatArray:
    """An internal force: every contact squeezing towards the centroid, its net wrench removed (normal parts sum N)."""
    P, nrm, n = contacts.points_m / contacts.length_m, contacts.normals, contacts.n_contacts
    d = P.mean(axis=0) - P
    d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
    if model.effective_kind == "frictionless":
        lam0 = np.ones((n, 1))
    else:
        lam0 = d if model.effective_kind == "hard" else np.concatenate([d, np.zeros((n, 1))], axis=1)
    Gm = np.concatenate(list(model.wrench_basis(P, nrm)), axis=1)
    lam = lam0.ravel() - np.linalg.pinv(Gm, rcond=1e-10) @ (Gm @ lam0.ravel())
    f, _ = model.split(lam.reshape(n, -1), nrm)
    fn = -np.sum(f * nrm, axis=1)
    if fn.min() <= 1e-9:
        return np.ones((n, model.n_vars))
    return np.asarray(lam.reshape(n, -1) * (n / fn.sum()))


@dataclass(frozen=True)
class _Start:
    """One start of the coupled problem: fingertip ``i`` on ``contacts``' contact ``i``."""

    contacts: ContactSet
    x: FloatArray  # [t / G, yaw, pitch, roll, q]
    cost: float
    kind: str  # "two-stage" or "hand-first"


def _guess_forces(contacts_m: FloatArray, normals: FloatArray, w_ext: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Forces of a start: each contact pushing along its inward normal by an equal share of the load."""
    share = max(float(np.linalg.norm(w_ext[:3])), 1e-6) / len(contacts_m)
    return -share * np.asarray(normals, float), np.zeros(len(contacts_m))


class CoupledReach:
    """The fallback (see the module docstring), its NLPs cached per (gripper, object kind, contact model, stability)."""

    def __init__(self) -> None:
        self._problems: dict[tuple[Any, ...], CoupledReachProblem] = {}

    def problem(self, gripper: Gripper, problem: Problem) -> tuple[CoupledReachProblem, float]:
        """The (cached) coupled NLP and the time spent building it now."""
        shape, model, stability = problem.object, problem.contact, problem.solve.stage1.stability
        hold = problem.solve.stage2.hold
        extra = 0 if hold is None else set_in_nlp(model, len(gripper.tip_ids), len(hold.names))
        key = (id(gripper), type(shape), model.effective_kind, model.limit_surface, stability, extra)
        if key not in self._problems:
            with console.phase(log, "coupled fallback: building its CasADi problem"):
                self._problems[key] = CoupledReachProblem(
                    gripper, type(shape), len(shape.unit_params()), model, stability, extra
                )
            return self._problems[key], self._problems[key].build_time
        return self._problems[key], 0.0

    def solve(
        self,
        problem: Problem,
        gripper: Gripper,
        stage2: PostureProblem,
        attempts: list[tuple[ContactSet, list[PostureSeed]]],
        hand_first: bool = True,
    ) -> CoupledReachResult:
        """Contacts, forces and a posture for ``problem`` together, from the two-stage attempts and hand-first starts.

        Args:
            problem: the grasp problem (its task, contact model and options).
            gripper: the hand.
            stage2: stage 2's NLP of this hand and object (its penalty ranks the starts).
            attempts: each stage-1 contact set with the postures stage 2 came closest with.
            hand_first: add the hand-first starts (not when :mod:`graspopt.grasps` has searched from the hand).
        """
        t0 = time.perf_counter()
        nlp, build = self.problem(gripper, problem)
        starts = [
            _Start(cs.reordered(list(seed.order)), seed.x, seed.cost, "two-stage")
            for cs, seeds in attempts
            for seed in seeds
        ]
        if hand_first:
            starts += self._hand_first(problem, gripper, stage2)
        starts.sort(key=lambda s: s.cost)
        chosen = _interleaved(starts, MAX_STARTS)
        res = CoupledReachResult(None, None, "", build_time=build)
        for st in chosen:
            if res.iterations >= COUPLED_TOTAL_ITER:
                break
            found = self._run(nlp, problem, gripper, st, res)
            if found is not None:
                res.contacts, res.posture = found
                break
        res.solve_time = time.perf_counter() - t0
        if res.contacts is None:
            kinds = ", ".join(sorted({s.kind for s in chosen[: res.starts]})) or "none"
            res.message = (
                f"contacts, forces and posture solved together from {res.starts} start(s) ({kinds}) found no grasp "
                f"either (IPOPT: {', '.join(sorted(set(res.outcomes))) or 'not run'})"
            )
        return res

    def from_starts(
        self, problem: Problem, gripper: Gripper, starts: list[tuple[ContactSet, FloatArray]]
    ) -> CoupledReachResult:
        """The coupled NLP from given starts, in order, until one verifies (the hand-first search's step 3).

        Args:
            problem: the grasp problem.
            gripper: the hand.
            starts: each a contact set (fingertip ``i`` on contact ``i``) with a posture
                ``[t / G, yaw, pitch, roll, q]`` near it.
        """
        t0 = time.perf_counter()
        nlp, build = self.problem(gripper, problem)
        res = CoupledReachResult(None, None, "", build_time=build)
        for cs, x in starts:
            found = self._run(nlp, problem, gripper, _Start(cs, np.asarray(x, float), 0.0, "hand-first"), res)
            if found is not None:
                res.contacts, res.posture = found
                break
        res.solve_time = time.perf_counter() - t0
        if res.contacts is None:
            res.message = f"no grasp from {res.starts} coupled start(s) (IPOPT: {', '.join(sorted(set(res.outcomes)))})"
        return res

    def _hand_first(self, problem: Problem, gripper: Gripper, stage2: PostureProblem) -> list[_Start]:
        """Hand-first starts: postures placed around the object, their fingertips projected on its surface."""
        shape, s2 = problem.object, problem.solve.stage2
        qs, B, _ = random_postures(gripper, s2.seed, 2000)
        idx = np.linspace(0, len(qs) - 1, HAND_FIRST_POSTURES).astype(int)
        Bc = B[idx] - B[idx].mean(axis=1, keepdims=True)  # (M, N, 3), the fingertips about their centroid
        Rs = Rotation.create_group("O").as_matrix()
        tips = np.einsum("rij,mnj->rmni", Rs, Bc)
        n = tips.shape[2]
        flat = tips.reshape(-1, 3)
        patches = shape.patch_of(flat)
        pts = shape.project(flat, patches)
        nrm = shape.normals(pts, patches)
        radii = np.tile(gripper.tip_radii, len(flat) // n)
        err = np.linalg.norm(flat - (pts + radii[:, None] * nrm), axis=1).reshape(-1, n).sum(axis=1)
        L, d_min = shape.characteristic_length, problem.solve.stage1.min_contact_distance_m
        best: dict[tuple[int, ...], list[int]] = {}  # per set of faces, configurations apart from each other
        kept = 0
        for k in np.argsort(err, kind="stable"):
            P = pts[k * n : (k + 1) * n]
            key = tuple(int(v) for v in patches[k * n : (k + 1) * n])
            mine = best.setdefault(key, [])
            far = all(float(np.linalg.norm(P - pts[m * n : (m + 1) * n], axis=1).max()) > 0.25 * L for m in mine)
            if far and len(mine) < HAND_FIRST_KEPT and not crowded(P, d_min):
                mine.append(int(k))
                kept += 1
            if kept >= 4 * HAND_FIRST_KEPT:
                break
        w_ext = problem.external_wrench()
        out = []
        for key, k in ((key, k) for key, ks in best.items() for k in ks):
            sl = slice(k * n, (k + 1) * n)
            f, t = _guess_forces(pts[sl], nrm[sl], w_ext)
            cs = ContactSet(
                pts[sl],
                nrm[sl],
                f,
                t,
                np.array(key, dtype=np.int64),
                problem.contact,
                w_ext,
                shape.characteristic_length,
                com_m=shape.com_m,
            )
            x, cost = _fitted_posture(gripper, problem, stage2, cs)
            out.append(_Start(cs, x, cost, "hand-first"))
        return sorted(out, key=lambda s: s.cost)[:HAND_FIRST_KEPT]

    def _run(
        self, nlp: CoupledReachProblem, problem: Problem, gripper: Gripper, st: _Start, res: CoupledReachResult
    ) -> tuple[ContactSet, PostureResult] | None:
        """One coupled IPOPT start, polished and verified; None when it fails a check."""
        shape = problem.object
        L = shape.characteristic_length
        w_ext = problem.external_wrench()
        F_s = force_scale(w_ext, L)
        w_hat = np.concatenate([w_ext[:3] / F_s, w_ext[3:] / (F_s * L)])
        cs = st.contacts
        p = nlp.parameters(problem, cs, w_hat, F_s)
        out = nlp.solver.solve(nlp.start(cs, cs.internal, st.x, F_s), p, *nlp.bounds(shape))
        res.starts += 1
        res.iterations += out.iterations
        res.outcomes.append(out.status)
        console.step()
        if not out.converged:
            return None
        base, q = nlp.base_and_q(out.x)
        found = verified_coupled_answer(
            problem, gripper, nlp.unpack(out.x, p), cs.patches, F_s, w_ext, base, q, squeeze=True
        )
        if found is not None:
            found[1].time_s = out.solve_time
        return found


def verified_coupled_answer(
    problem: Problem,
    gripper: Gripper,
    unit_contacts: tuple[FloatArray, FloatArray, FloatArray],
    patches: IntArray,
    F_s: float,
    held_wrench: FloatArray,
    base: FloatArray,
    q: FloatArray,
    squeeze: bool = False,
) -> tuple[ContactSet, PostureResult] | None:
    """A coupled solve's contacts and posture, polished and verified; None when a check fails.

    Shared by every problem that chooses contacts, forces and posture together (this
    fallback and capability synthesis): the contacts polished (:func:`~graspopt.stage1.polish`)
    to hold ``held_wrench`` and checked by :func:`~graspopt.checks.contacts.check_contact_set`,
    the posture (fingertip ``i`` on contact ``i``) by :func:`~graspopt.stage2.posture.verify_posture`.

    Args:
        problem: the problem.
        gripper: its hand.
        unit_contacts: the NLP's unit points (N, 3), unit forces (N, 3) and unit torsions (N,).
        patches: (N,) the contacts' patches.
        F_s: the NLP's force unit [N].
        held_wrench: the wrench the forces must hold.
        base: ``[x, y, z, yaw, pitch, roll]``.
        q: the joint values.
        squeeze: the forces are the task's grasp: solved again at the polished contacts with the
            squeeze margin (``[solve] min_normal_force``), as stage 1's are.
    """
    shape, model, s1 = problem.object, problem.contact, problem.solve.stage1
    found = polish(shape, model, held_wrench, *unit_contacts, patches, F_s)
    floor = s1.normal_floor_N(held_wrench) if squeeze else 0.0
    if floor > 0.0:
        faces = face_normals(gripper, pose_from_zyx(base[:3], base[3:6]), q, found.normals)
        L = shape.characteristic_length
        opt = least_forces(model, found.points_m, found.normals, held_wrench, L, floor, also_normals=faces)
        if not opt.optimal:
            log.info("coupled answer rejected: no forces with the squeeze margin (%s)", opt.status)
            return None
        found = replace(found.with_forces(opt.forces_N, opt.torsions_Nm, held_wrench), normal_floor_N=floor)
    chk = check_contact_set(
        shape,
        model,
        held_wrench,
        found,
        min_distance_m=s1.min_contact_distance_m,
        require_force_closure=s1.stability == "force_closure",
        min_normal_N=floor,
    )
    if not chk.ok:
        log.info("coupled answer rejected: %s", "; ".join(chk.problems))
        return None
    order = list(range(len(patches)))
    post = verify_posture(gripper, shape, base, q, order, found, problem.solve.stage2, problem.environment)
    return None if post is None else (found, post)


def crowded(points_m: FloatArray, d_min_m: float) -> bool:
    """Whether two of the points lie closer than the minimum contact distance."""
    d = np.linalg.norm(points_m[:, None] - points_m[None, :], axis=2)
    return bool(np.any(d[np.triu_indices(len(points_m), 1)] < max(d_min_m, 1e-9)))


def _fitted_posture(
    gripper: Gripper, problem: Problem, stage2: PostureProblem, cs: ContactSet
) -> tuple[FloatArray, float]:
    """Stage 2's best seed for contacts ``cs`` (fingertip ``i`` on contact ``i``) and its penalty."""
    shape, options = problem.object, problem.solve.stage2
    targets = gripper.tip_targets(cs.points_m, cs.normals)
    fitted = aligned_seeds(gripper, targets, stage2.G, options.seed)
    p = stage2.parameters(shape, targets, cs.wrenches, options, cs.points_m, cs.normals, problem.environment)
    cost = stage2.surrogate(fitted, p)
    k = int(np.argmin(cost))
    return fitted[k], float(cost[k])


def _interleaved(starts: list[_Start], k: int) -> list[_Start]:
    """Up to ``k`` starts, best first, alternating between the kinds (each list already ranked)."""
    by_kind = [[s for s in starts if s.kind == kind] for kind in ("two-stage", "hand-first")]
    out: list[_Start] = []
    while len(out) < k and any(by_kind):
        for lst in by_kind:
            if lst and len(out) < k:
                out.append(lst.pop(0))
    return out
