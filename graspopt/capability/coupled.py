"""Capability synthesis: contacts, forces and posture chosen together to maximise the force held.

The literal reading of the paper's case 1 (``task.maximize_force = d``): the
largest external force along ``d`` the grasp holds on top of the task, with
the contacts, the forces and the posture all free. One CasADi NLP of (gripper,
object kind, contact model, stability), built once: the stage-1 constraints
(:func:`graspopt.stage1.nlp.contact_block`) with the external wrench
``w0 + alpha d``, the stage-2 constraints (:func:`graspopt.stage2.nlp.reach_constraints`)
with fingertip ``i`` on contact ``i``, and ``|tau_j| <= tau_max_j``; maximise
``alpha``. It is started from the two-stage grasps of the task and of the task
with extra force along ``d``; each seed's capability at its own posture (the
convex program of :mod:`graspopt.capability.fixed`) is a lower bound, so the
answer is never below the best seed.

The answer is reported at its limit: the forces that hold ``w0 + alpha d`` and
their torques, built and verified by the same functions as every other answer.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from ..errors import SolverError
from ..hands.gripper import Gripper
from ..hands.kinematics import zyx_pose
from ..model.contact import ContactModel
from ..model.environment import ENV_PARAMS
from ..model.problem import Problem
from ..model.ranges import RANGES
from ..multistart import IpoptSolver
from ..objects.shapes import Shape
from ..results.capability import Capability
from ..results.contact_set import ContactSet
from ..results.grasp import GraspResult
from ..results.posture import PostureResult
from ..stage1.cones import closure_coefficients, n_polar, to_polar
from ..stage1.nlp import contact_block, contact_bounds
from ..stage2.nlp import one_way_rows, posture_bounds, reach_constraints, servo_rows, slide_offsets
from ..stage2.posture import verify_posture
from ..stage2.reach import verified_coupled_answer
from .fixed import CapabilitySolver, direction_wrench

FloatArray = NDArray[np.float64]

__all__ = ["CapabilitySynthesizer", "CoupledCapabilityProblem"]

log = logging.getLogger(__name__)

#: the coupled NLP's bound on |alpha|, in units of its force scale (largest effort / hand size)
ALPHA_BOUND = 1e3
#: an alpha above -this [N] is "holds no extra force", not "falls short"
_ZERO_N = 1e-6


@dataclass(frozen=True)
class _Layout:
    """Where each part of the coupled problem's variables lies: ``[C, Z, Lam, xb, q, slide, alpha]``."""

    n: int
    nz: int
    n_lam: int
    nq: int
    n_slide: int = 0

    @property
    def contacts_end(self) -> int:
        return 3 * self.n + self.nz * self.n + self.n_lam

    def pack(
        self,
        pts_hat: FloatArray,
        z: FloatArray,
        lam: FloatArray | None,
        xb: FloatArray,
        q: FloatArray,
        a: float,
        slide: FloatArray | None = None,
    ) -> FloatArray:
        parts = [pts_hat.ravel(), z.ravel()]
        if self.n_lam:
            parts.append((lam if lam is not None else np.ones(self.n_lam)).ravel())
        slide = np.zeros(self.n_slide) if slide is None else np.asarray(slide, float).ravel()
        return np.concatenate([*parts, xb, q, slide, [a]])

    def base_and_q(self, x: FloatArray, G: float) -> tuple[FloatArray, FloatArray]:
        """``[x, y, z, yaw, pitch, roll]`` [m, rad] and the joint angles."""
        o = self.contacts_end
        return np.concatenate([x[o : o + 3] * G, x[o + 3 : o + 6]]), x[o + 6 : o + 6 + self.nq]


class CoupledCapabilityProblem:
    """The coupled NLP (see the module docstring), with its own variable layout."""

    def __init__(
        self, gripper: Gripper, shape_cls: type[Shape], n_shape_par: int, model: ContactModel, stability: str
    ) -> None:
        n, nq = len(gripper.tip_ids), gripper.nq
        self.n, self.nq, self.model, self.gripper = n, nq, model, gripper
        b = contact_block(shape_cls, n_shape_par, n, model, stability, "cartesian")
        n_slide = len(gripper.slides)
        self.layout = _Layout(n, n_polar(model), b.Lam.numel(), nq, n_slide)
        alpha = ca.SX.sym("alpha")
        w0, d = ca.SX.sym("w0", 6), ca.SX.sym("d", 6)  # both scaled as stage 1 scales its wrench
        xb, q, slide = ca.SX.sym("xb", 6), ca.SX.sym("q", nq), ca.SX.sym("slide", n_slide)
        L, clearance, floor, F_s = ca.SX.sym("L"), ca.SX.sym("clear"), ca.SX.sym("floor"), ca.SX.sym("F_s")
        tau_max, env = ca.SX.sym("tau_max", nq), ca.SX.sym("env", ENV_PARAMS)
        G = gripper.size_m
        g1 = ca.substitute(ca.vertcat(*b.g), b.w, w0 + alpha * d)
        base = ca.vertcat(G * xb[0:3], xb[3:6])
        contacts_m = L * ca.horzcat(*b.pts)  # where the forces act; a sphere tip's centre sits r out along n
        targets = contacts_m + ca.horzcat(*[float(r) * nn for r, nn in zip(gripper.tip_radii, b.nrms, strict=True)])
        normals = ca.horzcat(*b.nrms)
        reach = reach_constraints(gripper, shape_cls, base, q, targets, b.sp, L, clearance, normals, slide, env)
        W = ca.vertcat(
            F_s * ca.horzcat(*b.forces),
            F_s * L * ca.horzcat(*[t * nn for t, nn in zip(b.torsions, b.nrms, strict=True)]),
        )
        tau = gripper.kinematics.torques_at(zyx_pose(base), q, W, contacts_m) / tau_max
        held = one_way_rows(gripper, base, q, W, contacts_m) / (F_s * G)  # >= 0 (one-way couplings)
        servo = servo_rows(gripper, q, tau * tau_max)
        g_r, lb_r, ub_r = reach.constraints(floor)
        g = ca.vertcat(g1, g_r, tau, held, servo.g)
        lbg = np.concatenate([b.lb, lb_r, -np.ones(nq), np.zeros(held.numel()), servo.lower])
        ubg = np.concatenate([b.ub, ub_r, np.ones(nq), np.full(held.numel(), np.inf), servo.upper])
        x = ca.vertcat(ca.vec(b.C), ca.vec(b.Z), ca.vec(b.Lam), xb, q, slide, alpha)
        p = ca.vertcat(
            w0, d, b.mu, b.gam, b.dmin, b.sp, ca.vec(b.pp), L, clearance, floor, F_s, tau_max, b.mu_fc, b.gam_fc, env
        )
        reg = 1e-10 * ca.sumsqr(b.Z[1:, :]) if self.layout.nz > 1 else 0
        self.solver = IpoptSolver(
            f"capsyn_{gripper.name}_{shape_cls.kind}", x, p, -alpha + reg, g, lbg, ubg, {"ipopt.max_iter": 300}
        )
        self._unpack = ca.Function(
            "capsyn_unpack", [x, p], [ca.horzcat(*b.pts), ca.horzcat(*b.forces), ca.horzcat(*b.torsions)]
        )
        Pc = ca.SX.sym("Pc", 3, n)
        self._slide = ca.Function("capsyn_slide", [xb, q, Pc], [slide_offsets(gripper, base, q, Pc)])
        nc = self.layout.contacts_end
        lo, hi = posture_bounds(gripper)
        self.lbx = np.concatenate([[-1.2] * (3 * n), np.full(nc - 3 * n, -np.inf), lo, [-ALPHA_BOUND]])
        self.ubx = np.concatenate([[1.2] * (3 * n), np.full(nc - 3 * n, np.inf), hi, [ALPHA_BOUND]])

    def slide_start(self, xb: FloatArray, q: FloatArray, points_m: FloatArray) -> FloatArray:
        """Where the contacts (N, 3) project on the pads and capsules at a posture (the slides' start)."""
        return np.asarray(self._slide(xb, q, points_m.T)).ravel()

    def unpack(self, x: FloatArray, p: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Unit points (N, 3), unit forces (N, 3), unit torsions (N,)."""
        P, F, T = (np.asarray(v) for v in self._unpack(x, p))
        return P.T, F.T, T.ravel()


def _held(alpha: float) -> str:
    """What a capability means in words; never "holds" a negative force."""
    if alpha >= -_ZERO_N:
        return f"holds {max(alpha, 0.0):.6g} N"
    return f"falls {-alpha:.6g} N short of the task"


def _summarised(answer: GraspResult, d3: Any) -> GraspResult:
    """The answer's message (every active constraint named) and, when it cannot even hold the task, its status.

    A negative alpha (possible when stage 2 only reports torques,
    ``torque_limits = false``) means no grasp found holds the task within the
    effort limits: the answer is ``unreachable`` (``over_effort``).
    """
    cap = answer.capability
    assert cap is not None and cap.two_stage_alpha is not None
    along = f"along {np.round(np.asarray(d3, float), 6).tolist()}"
    limits = ", ".join(cap.active) or "none"
    if cap.alpha >= -_ZERO_N:
        answer.message = (
            f"the grasp {_held(cap.alpha)} {along} on top of the task "
            f"(two-stage grasp: {_held(cap.two_stage_alpha)}); limited by {limits}"
        )
        return answer
    answer.status, answer.reason_code = "unreachable", "over_effort"
    answer.message = (
        f"no grasp found holds the task within the joint effort limits: the best {_held(cap.alpha)} {along} "
        f"(two-stage grasp: {_held(cap.two_stage_alpha)}); limited by {limits}"
    )
    return answer


@dataclass(frozen=True)
class _Seed:
    contacts: ContactSet
    posture: PostureResult
    capability: Capability


class CapabilitySynthesizer:
    """``task.maximize_force``, its coupled NLPs cached per (gripper, object kind, model, stability)."""

    def __init__(self, fixed: CapabilitySolver) -> None:
        self.fixed = fixed
        self._problems: dict[tuple[Any, ...], CoupledCapabilityProblem] = {}

    def problem(self, gripper: Gripper, problem: Problem) -> tuple[CoupledCapabilityProblem, float]:
        """The (cached) coupled NLP and the time spent building it now."""
        shape, model, stability = problem.object, problem.contact, problem.solve.stage1.stability
        key = (id(gripper), type(shape), model.effective_kind, model.limit_surface, stability)
        if key not in self._problems:
            self._problems[key] = CoupledCapabilityProblem(
                gripper, type(shape), len(shape.unit_params()), model, stability
            )
            return self._problems[key], self._problems[key].solver.build_time
        return self._problems[key], 0.0

    def synthesize(
        self, problem: Problem, gripper: Gripper, two_stage: Callable[[Problem], GraspResult]
    ) -> GraspResult:
        """Contacts, forces and posture chosen together to maximise the force along ``task.maximize_force``.

        Args:
            problem: a problem with ``task.maximize_force`` set.
            gripper: its hand.
            two_stage: solves a problem in two stages (the seeds).
        """
        t0 = time.perf_counter()
        d3 = problem.object_task().maximize_force  # the object frame's
        world_d3 = problem.task.maximize_force
        assert d3 is not None and world_d3 is not None
        com = problem.object.com_m
        d = direction_wrench(d3, com)  # a unit force at the centre of mass: alpha in N
        base = replace(problem, task=replace(problem.task, maximize_force=None))
        first = two_stage(base)
        if not first.found:
            first.message = f"no two-stage grasp of the task to start from: {first.message}"
            return replace(first, problem=problem)
        w0 = first.external_wrench
        seeds = self._seeds(gripper, first, w0, d3, com)
        first_alpha = max((s.capability.alpha for s in seeds), default=0.0)
        timing = first.timing
        # two-stage grasps of the task with extra force along d: a ladder from what the first grasp
        # holds and from the task's own load (a grasp made for more force usually holds more)
        load = float(np.linalg.norm(w0[:3]))
        for extra in sorted({e for e in (0.5 * first_alpha, first_alpha, load, 2 * load) if e > 0}):
            if np.linalg.norm(base.task.force_N + extra * world_d3) > RANGES["task.force"].high:
                continue  # beyond the forces a task may ask for (graspopt.model.ranges)
            task = replace(base.task, force_N=base.task.force_N + extra * world_d3)
            r = two_stage(replace(base, task=task))
            timing.stage1_s, timing.stage2_s = (
                timing.stage1_s + r.timing.stage1_s,
                timing.stage2_s + r.timing.stage2_s,
            )
            seeds += self._seeds(gripper, r, w0, d3, com) if r.found else []
        two_stage_alpha = max((s.capability.alpha for s in seeds), default=0.0)  # the best two-stage grasp tried
        if not seeds:
            msg = "no posture of the two-stage grasps holds any extra force along the direction"
            return replace(first, problem=problem, status="unreachable", message=msg, reason_code="no_capability")
        nlp, build = self.problem(gripper, problem)
        timing.build_s += build
        t_c = time.perf_counter()
        best = max(seeds, key=lambda s: s.capability.alpha)
        for seed in sorted(seeds, key=lambda s: -s.capability.alpha)[:4]:
            found = self._coupled(nlp, problem, gripper, seed, w0, d)
            if found is not None and found.capability.alpha > best.capability.alpha + 1e-9:
                best = found
        timing.stage2_s += time.perf_counter() - t_c
        answer = self._at_limit(problem, gripper, best, two_stage_alpha)
        timing.total_s = time.perf_counter() - t0
        answer.timing = timing
        return _summarised(answer, world_d3)

    def _seeds(
        self, gripper: Gripper, res: GraspResult, w0: FloatArray, d3: FloatArray, com_m: FloatArray
    ) -> list[_Seed]:
        out = []
        for post in res.postures:
            assert res.contacts is not None
            cap = self.fixed.at_posture(gripper, res.contacts, post, w0, d3, com_m)
            if cap.status == "success":
                out.append(_Seed(res.contacts, post, cap))
        return out

    def _coupled(
        self,
        nlp: CoupledCapabilityProblem,
        problem: Problem,
        gripper: Gripper,
        seed: _Seed,
        w0: FloatArray,
        d: FloatArray,
    ) -> _Seed | None:
        """One coupled IPOPT solve from a seed, polished and verified; None when it fails a check."""
        shape, model = problem.object, problem.contact
        L, G = shape.characteristic_length, gripper.size_m
        F_s = float(gripper.effort.max()) / G
        cs, post, cap = seed.contacts.reordered(seed.posture.assignment), seed.posture, seed.capability
        order = post.assignment
        x_vars = model.to_contact_variables(cap.forces_N[order] / F_s, cap.torsions_Nm[order] / (F_s * L), cs.normals)
        z0 = to_polar(model, x_vars, cs.normals, model.mu_eff, model.torsion_eff_m / L)
        xb = np.concatenate([post.base_position_m / G, post.base_zyx_rad])
        slide0 = nlp.slide_start(xb, post.q, cs.points_m)
        x0 = nlp.layout.pack(cs.points_m / L, z0, cs.internal, xb, post.q, cap.alpha / F_s, slide0)
        scale = np.array([F_s] * 3 + [F_s * L] * 3)
        mu_fc, gam_fc_m = closure_coefficients(model)
        s1 = problem.solve.stage1
        p = np.concatenate(
            [
                w0 / scale,
                d / scale * F_s,
                [model.mu_eff, model.torsion_eff_m / L, s1.min_contact_distance_m / L],
                shape.unit_params_near(cs.points_m),
                *[shape.patch_params(int(k)) for k in cs.patches],
                [L, problem.solve.stage2.clearance_m, problem.solve.stage2.manipulability_floor, F_s],
                gripper.effort,
                [mu_fc, gam_fc_m / L],
                problem.environment.parameters(L),
            ]
        )
        out = nlp.solver.solve(x0, p, *contact_bounds(shape, nlp.n, nlp.lbx, nlp.ubx))
        alpha = float(out.x[-1]) * F_s
        if not out.converged or not math.isfinite(alpha):
            return None
        base, q = nlp.layout.base_and_q(out.x, G)
        answer = verified_coupled_answer(
            problem, gripper, nlp.unpack(out.x, p), cs.patches, F_s, w0 + alpha * d, base, q
        )
        if answer is None:
            return None
        found, verified = answer
        return _Seed(found, verified, self.fixed.at_posture(gripper, found, verified, w0, d[:3], shape.com_m))

    def _at_limit(self, problem: Problem, gripper: Gripper, best: _Seed, two_stage_alpha: float) -> GraspResult:
        """The grasp reported at its limit: the forces holding ``w0 + alpha d``, their posture and torques."""
        cap = replace(best.capability, two_stage_alpha=two_stage_alpha, synthesis="coupled")
        limit = best.contacts.with_forces(cap.forces_N, cap.torsions_Nm, cap.held_wrench)
        post = verify_posture(
            gripper,
            problem.object,
            best.posture.base_vector,
            best.posture.q,
            best.posture.assignment,
            limit,
            replace(problem.solve.stage2, effort_fraction=1.0),
            problem.environment,
        )
        if post is None:
            raise SolverError("the capability program's forces do not verify at their posture", solver="clarabel")
        return GraspResult("success", "", problem, contacts=limit, candidates=[limit], postures=[post], capability=cap)
