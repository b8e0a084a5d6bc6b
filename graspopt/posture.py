"""Stage 2 (paper stages 11-17): how the gripper reaches the contacts.

Variables: the base pose (translation + ZYX Euler angles) and the joint angles.
Default problem, for a fixed assignment of fingertips to contacts:

    minimise    max_j |tau_j|          tau = sum_i J_i(q)^T [f_i; m_i]
    subject to  fingertip i at its contact             (3 equations each)
                URDF joint limits
                every swept sphere of the collision model outside the object
                by the clearance (the distal links' near-tip spheres excepted)
                each finger's normalised manipulability >= a floor

``objective = "sum_squares"`` minimises ``sum_j tau_j^2`` instead; the default
breaks ties between postures of equal largest torque by a 1e-3-weighted sum of
squares. Torques are divided by ``F * G`` (largest contact force times the
gripper size) and lengths by ``G``. The CasADi problem is built once per
(gripper, object kind, objective) and is parametric in the contacts, their
wrenches, the object size, the clearance and the manipulability floor.

Solve: differential evolution over the base pose and joints with the same
functions as a penalty surrogate (vectorised by CasADi's ``map``), then IPOPT
from ``K`` distinct members, for every fingertip-to-contact assignment. Every
posture IPOPT returns is re-verified with Pinocchio alone (fingertips, torques,
limits, a dense clearance check on the URDF's collision geometry).
"""

from __future__ import annotations

import itertools
import logging
import math
import time
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from .gripper import Gripper, base_transform, euler_zyx
from .multistart import DESettings, IpoptSolver, de_population, select_distinct
from .objects import Shape
from .result import PostureResult
from .rotations import rotation_about, rotation_between
from .synthesis import ContactSet

FloatArray = NDArray[np.float64]

__all__ = ["PostureOptions", "PostureProblem", "PostureSolver", "Stage2Result"]

log = logging.getLogger(__name__)

#: weight of the sum of squares that breaks ties in the max-torque objective
_TIE_BREAK = 1e-3
#: IPOPT iterations of one stage-2 start (good seeds converge in 10-40)
_MAX_ITER = 60
#: bound of the base translation in gripper sizes (the object is at the origin)
_TRANSLATION_BOUND = 20.0
#: verification tolerances
FINGERTIP_TOL_M = 1e-6
LIMIT_TOL = 1e-9


@dataclass(frozen=True)
class PostureOptions:
    """How stage 2 is posed and solved.

    Attributes:
        objective: ``max_torque`` (default) or ``sum_squares``.
        starts: IPOPT starts per fingertip-to-contact assignment.
        max_postures: distinct postures kept.
        clearance_m: smallest distance of the collision spheres from the object [m].
        manipulability_floor: lower bound of each finger's normalised manipulability.
        seed: random seed.
        de: differential-evolution settings.
        agree: per assignment, stop starting IPOPT once this many verified
            postures reached the best objective (0: run all ``starts``).
    """

    objective: str = "max_torque"
    starts: int = 4
    max_postures: int = 3
    clearance_m: float = 0.001
    manipulability_floor: float = 0.05
    seed: int = 0
    de: DESettings = field(default_factory=lambda: DESettings(popsize=6, maxiter=10))
    agree: int = 1


@dataclass
class Stage2Result:
    """Postures for one contact set.

    Attributes:
        postures: verified postures, best first.
        message: why there are none, when there are none.
        solve_time: wall time [s].
        build_time: time spent building CasADi problems in this call [s].
        outcomes: IPOPT statuses.
    """

    postures: list[PostureResult]
    message: str
    solve_time: float
    build_time: float = 0.0
    outcomes: list[str] = field(default_factory=list)


def reach_constraints(
    gripper: Gripper,
    shape_cls: type[Shape],
    base: ca.SX,
    q: ca.SX,
    targets: ca.SX,
    sp: ca.SX,
    L: ca.SX,
    clearance: ca.SX,
) -> tuple[ca.SX, ca.SX, ca.SX]:
    """Stage 2's constraint expressions, shared with capability synthesis.

    Returns:
        ``(tip_err, clear, manip)``: fingertip-minus-target over the gripper size
        (= 0), swept-sphere clearance margins over the gripper size (>= 0), and
        each finger's normalised manipulability (>= the floor).
    """
    G = gripper.size_m
    tip_err = ca.vec(gripper.fk_tips(base, q) - targets) / G
    S = gripper.sample_points(base, q)
    ns = S.size2()
    if ns:
        sd = ca.vertcat(*[L * shape_cls.casadi_signed_distance(S[:, k] / L, sp) for k in range(ns)])
        clear = (sd - ca.DM(gripper.sample_radii) - clearance) / G
    else:
        clear = ca.SX(0, 1)
    return tip_err, clear, gripper.manipulability(base, q)


class PostureProblem:
    """The stage-2 NLP of one (gripper, object kind, objective), built once."""

    def __init__(self, gripper: Gripper, shape_cls: type[Shape], n_shape_par: int, objective: str) -> None:
        self.gripper, self.objective = gripper, objective
        n, nq = len(gripper.tip_ids), gripper.nq
        self.n, self.nq = n, nq
        G = gripper.size_m
        self.G = G
        xb = ca.SX.sym("xb", 6)  # [t / G, yaw, pitch, roll]
        q = ca.SX.sym("q", nq)
        s = ca.SX.sym("s", 1 if objective == "max_torque" else 0)
        targets = ca.SX.sym("targets", 3, n)
        W = ca.SX.sym("W", 6, n)
        sp = ca.SX.sym("sp", n_shape_par)
        L, clearance, floor, tau_s = ca.SX.sym("L"), ca.SX.sym("clear"), ca.SX.sym("floor"), ca.SX.sym("tau_s")
        base = ca.vertcat(G * xb[0:3], xb[3:6])
        tip_err, clear_g, manip = reach_constraints(gripper, shape_cls, base, q, targets, sp, L, clearance)
        ns = clear_g.numel()
        tau = gripper.torques(base, q, W) / tau_s
        g = [tip_err, clear_g, manip - floor]
        lb = [np.zeros(3 * n), np.zeros(ns), np.zeros(n)]
        ub = [np.zeros(3 * n), np.full(ns, np.inf), np.full(n, np.inf)]
        if objective == "max_torque":
            f = s[0] + _TIE_BREAK * ca.sumsqr(tau)
            g += [s - tau, s + tau]
            lb += [np.zeros(nq), np.zeros(nq)]
            ub += [np.full(nq, np.inf), np.full(nq, np.inf)]
        else:
            f = ca.sumsqr(tau)
        x = ca.vertcat(xb, q, s)
        p = ca.vertcat(ca.vec(targets), ca.vec(W), sp, L, clearance, floor, tau_s)
        self.nx = x.numel()
        self.solver = IpoptSolver(
            f"stage2_{gripper.name}_{shape_cls.kind}",
            x,
            p,
            f,
            ca.vertcat(*g),
            np.concatenate(lb),
            np.concatenate(ub),
            {"ipopt.max_iter": _MAX_ITER, "ipopt.tol": 1e-8, "ipopt.constr_viol_tol": 1e-10},
        )
        # the penalty surrogate for DE, on the same functions
        pen = (
            100.0 * ca.sumsqr(tip_err)
            + 100.0 * ca.sumsqr(ca.fmin(clear_g, 0.0))
            + 10.0 * ca.sumsqr(ca.fmin(manip - floor, 0.0))
            + ca.mmax(ca.fabs(tau))
        )
        self._surrogate = ca.Function("stage2_surrogate", [xb, q, p], [pen], {"cse": True})
        self._surrogate_maps: dict[int, ca.Function] = {}
        self._tau = ca.Function("tau", [xb, q, p], [tau])
        self.lbx = np.concatenate(
            [[-_TRANSLATION_BOUND] * 3, [-2 * math.pi, -math.pi / 2, -2 * math.pi], gripper.lower, [0.0] * s.numel()]
        )
        self.ubx = np.concatenate(
            [[_TRANSLATION_BOUND] * 3, [2 * math.pi, math.pi / 2, 2 * math.pi], gripper.upper, [np.inf] * s.numel()]
        )
        self.build_time = self.solver.build_time

    def parameters(
        self, shape: Shape, targets_m: FloatArray, wrenches: FloatArray, clearance_m: float, floor: float
    ) -> FloatArray:
        """Parameters: targets (N, 3) [m], wrenches (N, 6) [N, N m] in fingertip order."""
        F = max(float(np.abs(wrenches[:, :3]).max()), float(np.abs(wrenches[:, 3:]).max()) / self.G, 1e-9)
        return np.concatenate(
            [
                targets_m.ravel(),
                wrenches.ravel(),
                shape.unit_params(),
                [shape.characteristic_length, clearance_m, floor, F * self.G],
            ]
        )

    def surrogate(self, members: FloatArray, p: FloatArray) -> FloatArray:
        """Penalty cost of DE members (M, 6 + nq) given in bound coordinates."""
        m = len(members)
        if m not in self._surrogate_maps:
            self._surrogate_maps[m] = self._surrogate.map(m)
        out = self._surrogate_maps[m](members[:, :6].T, members[:, 6 : 6 + self.nq].T, np.tile(p[:, None], (1, m)))
        return np.asarray(out).ravel()


class PostureSolver:
    """Stage 2 with its CasADi problems cached per (gripper, object kind, objective)."""

    def __init__(self) -> None:
        self._problems: dict[tuple[Any, ...], PostureProblem] = {}
        self._span: dict[int, float] = {}

    def problem(self, gripper: Gripper, shape: Shape, objective: str) -> tuple[PostureProblem, float]:
        key = (id(gripper), type(shape), objective)
        if key not in self._problems:
            self._problems[key] = PostureProblem(gripper, type(shape), len(shape.unit_params()), objective)
            return self._problems[key], self._problems[key].build_time
        return self._problems[key], 0.0

    def max_span_m(self, gripper: Gripper) -> float:
        """Largest fingertip-to-fingertip distance of the hand, by sampling its joint space."""
        if id(gripper) not in self._span:
            rng = np.random.default_rng(0)
            qs = rng.uniform(gripper.lower, gripper.upper, (4000, gripper.nq))
            tips = np.asarray(gripper.fk_tips.map(len(qs))(np.zeros((6, len(qs))), qs.T)).reshape(3, len(qs), -1)
            n = tips.shape[2]
            span = 0.0
            for i in range(n):
                for j in range(i + 1, n):
                    span = max(span, float(np.linalg.norm(tips[:, :, i] - tips[:, :, j], axis=0).max()))
            self._span[id(gripper)] = span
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
            return Stage2Result([], f"{contacts.n_contacts} contacts but the gripper has {n} fingertips", 0.0)
        pts = contacts.points_m
        sep = max(float(np.linalg.norm(pts[i] - pts[j])) for i in range(n) for j in range(i + 1, n))
        span = self.max_span_m(gripper)
        if sep > span * (1 + 1e-6):
            return Stage2Result(
                [],
                f"the contacts are {sep:.3f} m apart but the fingertips of {gripper.name} span at most {span:.3f} m: "
                "the object is too large for the hand",
                time.perf_counter() - t0,
            )
        nlp, build = self.problem(gripper, shape, options.objective)
        wrench = np.concatenate([contacts.forces_N, contacts.moments_Nm], axis=1)
        G = nlp.G
        reach = (shape.characteristic_length + G) / G * 1.5
        lo = np.concatenate([[-reach] * 3, [-math.pi, -math.pi / 2, -math.pi], gripper.lower])
        hi = np.concatenate([[reach] * 3, [math.pi, math.pi / 2, math.pi], gripper.upper])
        found: list[PostureResult] = []
        outcomes: list[str] = []
        if warm_start is not None and len(warm_start.assignment) == n:
            order = list(warm_start.assignment)
            p = nlp.parameters(shape, pts[order], wrench[order], options.clearance_m, options.manipulability_floor)
            T = warm_start.base_transform
            x0 = np.concatenate(
                [T[:3, 3] / G, euler_zyx(T[:3, :3]), [warm_start.joints[j] for j in gripper.joint_names]]
            )
            post, status = self._start(gripper, shape, nlp, x0, p, order, wrench, pts, options)
            outcomes.append(status)
            if post is not None:
                return Stage2Result([post], "", time.perf_counter() - t0, build, outcomes)
        for a, perm in enumerate(itertools.permutations(range(n))):
            order = list(perm)  # fingertip i touches contact order[i]
            p = nlp.parameters(shape, pts[order], wrench[order], options.clearance_m, options.manipulability_floor)

            def cost(u: FloatArray, p: FloatArray = p) -> FloatArray:
                return nlp.surrogate(lo + u * (hi - lo), p)

            rng = np.random.default_rng(options.seed + a)
            seeds = self._aligned_seeds(gripper, nlp, pts[order], p, lo, hi, rng, options.de.popsize * len(lo))
            members, _ = de_population(cost, len(lo), options.seed + a, options.de, init=(seeds - lo) / (hi - lo))
            cand = list(lo + members * (hi - lo))
            pick = select_distinct(cand, lambda x, y: float(np.abs(x - y).max()), 0.3, options.starts)
            best_here: list[float] = []
            for k in pick:
                if options.agree and sum(1 for v in best_here if v <= min(best_here) * (1 + 1e-6)) >= options.agree:
                    break
                post, status = self._start(gripper, shape, nlp, cand[k], p, order, wrench, pts, options)
                outcomes.append(status)
                if post is not None:
                    found.append(post)
                    best_here.append(post.objective)
        found.sort(key=lambda r: r.objective)
        distinct: list[PostureResult] = []
        for r in found:
            if not any(_same_posture(r, d) for d in distinct):
                distinct.append(r)
        distinct = distinct[: options.max_postures]
        elapsed = time.perf_counter() - t0
        if distinct:
            return Stage2Result(distinct, "", elapsed, build, outcomes)
        return Stage2Result(
            [],
            "no posture puts the fingertips on the contacts within the joint limits, clearance and manipulability "
            f"floor (IPOPT from {len(outcomes)} starts: {', '.join(sorted(set(outcomes)))})",
            elapsed,
            build,
            outcomes,
        )

    def _start(
        self,
        gripper: Gripper,
        shape: Shape,
        nlp: PostureProblem,
        x0: FloatArray,
        p: FloatArray,
        order: list[int],
        wrench: FloatArray,
        pts: FloatArray,
        options: PostureOptions,
    ) -> tuple[PostureResult | None, str]:
        """One IPOPT start from ``x0 = [t/G, yaw, pitch, roll, q]``; the verified posture or None."""
        tau0 = np.asarray(nlp._tau(x0[:6], x0[6:], p)).ravel()
        z0 = np.concatenate([x0, [np.abs(tau0).max()]]) if options.objective == "max_torque" else x0
        out = nlp.solver.solve(z0, p, nlp.lbx, nlp.ubx)
        if not out.converged:
            return None, out.status
        base = np.concatenate([out.x[0:3] * nlp.G, out.x[3:6]])
        post = self.verify(gripper, shape, base, out.x[6 : 6 + gripper.nq], order, wrench[order], pts[order], options)
        if post is not None:
            post.time_s = out.solve_time
        return post, out.status

    @staticmethod
    def _aligned_seeds(
        gripper: Gripper,
        nlp: PostureProblem,
        targets: FloatArray,
        p: FloatArray,
        lo: FloatArray,
        hi: FloatArray,
        rng: np.random.Generator,
        size: int,
        n_q: int = 2000,
        n_keep: int = 160,
        n_turns: int = 8,
    ) -> FloatArray:
        """DE's first population: random finger postures with the base placed to fit them.

        For each random joint vector the fingertips' positions in the base frame
        are aligned to the contacts (Kabsch; with two fingertips, the segment is
        aligned and ``n_turns`` turns about it are tried), which puts the
        fingertips on or near their contacts; the ``size`` best by the surrogate
        are returned (rows in bound coordinates).
        """
        n = len(gripper.tip_ids)
        qs = rng.uniform(gripper.lower, gripper.upper, (n_q, gripper.nq))
        B = np.asarray(gripper.fk_tips.map(n_q)(np.zeros((6, n_q)), qs.T)).reshape(3, n_q, n).transpose(1, 2, 0)
        # keep the joint vectors whose fingertip distances best match the contacts' (a rigid fit is then close)
        iu = np.triu_indices(n, 1)
        dist_b = np.linalg.norm(B[:, :, None, :] - B[:, None, :, :], axis=3)[:, iu[0], iu[1]]
        dist_p = np.linalg.norm(targets[:, None, :] - targets[None, :, :], axis=2)[iu]
        keep = np.argsort(np.abs(dist_b - dist_p).max(axis=1), kind="stable")[:n_keep]
        qs, B = qs[keep], B[keep]
        n_q = len(keep)
        pc = targets.mean(axis=0)
        bc = B.mean(axis=1)
        if n == 2:
            dp = targets[1] - targets[0]
            dp = dp / max(np.linalg.norm(dp), 1e-12)
            db = B[:, 1] - B[:, 0]
            db = db / np.maximum(np.linalg.norm(db, axis=1, keepdims=True), 1e-12)
            R0 = rotation_between(db, dp)
            turns = [
                rotation_about(dp, math.cos(t), math.sin(t))
                for t in np.linspace(0, 2 * math.pi, n_turns, endpoint=False)
            ]
            Rs = np.concatenate([np.einsum("ij,mjk->mik", T, R0) for T in turns])
            qs = np.tile(qs, (n_turns, 1))
            bc = np.tile(bc, (n_turns, 1))
        else:
            H = np.einsum("mni,nj->mij", B - bc[:, None, :], targets - pc)
            U, _, Vt = np.linalg.svd(H)
            d = np.sign(np.linalg.det(np.einsum("mij,mjk->mik", Vt.transpose(0, 2, 1), U.transpose(0, 2, 1))))
            D = np.zeros((n_q, 3, 3))
            D[:, 0, 0] = D[:, 1, 1] = 1.0
            D[:, 2, 2] = d
            Rs = np.einsum("mji,mjk,mlk->mil", Vt, D, U)
        t = pc - np.einsum("mij,mj->mi", Rs, bc)
        yaw = np.arctan2(Rs[:, 1, 0], Rs[:, 0, 0])
        pitch = np.arcsin(np.clip(-Rs[:, 2, 0], -1.0, 1.0))
        roll = np.arctan2(Rs[:, 2, 1], Rs[:, 2, 2])
        X = np.clip(np.column_stack([t / nlp.G, yaw, pitch, roll, qs]), lo, hi)
        cost = nlp.surrogate(X, p)
        return np.asarray(X[np.argsort(cost, kind="stable")[:size]])

    @staticmethod
    def verify(
        gripper: Gripper,
        shape: Shape,
        base: FloatArray,
        q_raw: FloatArray,
        order: list[int],
        wrench: FloatArray,
        targets: FloatArray,
        options: PostureOptions,
        tau_max: FloatArray | None = None,
    ) -> PostureResult | None:
        """Re-check a posture with Pinocchio and numpy only; None if it fails.

        ``base`` is ``[x, y, z, yaw, pitch, roll]``; ``tau_max`` (optional) are
        torque limits the posture must respect.
        """
        q = np.clip(q_raw, gripper.lower, gripper.upper)
        T = base_transform(base)
        tips = gripper.pin_tip_positions(T, q)
        err = float(np.linalg.norm(tips - targets, axis=1).max())
        tau = gripper.pin_torques(T, q, wrench)
        pts = gripper.pin_geometry_points(T, q)
        clearance = float(shape.signed_distance(pts).min()) if len(pts) else math.inf
        manip = gripper.pin_manipulability(T, q)
        problems = []
        if err > FINGERTIP_TOL_M:
            problems.append(f"fingertip {err:.3g} m from its contact")
        if np.any(q_raw < gripper.lower - LIMIT_TOL) or np.any(q_raw > gripper.upper + LIMIT_TOL):
            problems.append("joint limit exceeded")
        if clearance < 0.0:
            problems.append(f"gripper {-clearance:.3g} m inside the object")
        if min(manip) < options.manipulability_floor - 1e-7:
            problems.append(f"manipulability {min(manip):.3g} below the floor")
        if tau_max is not None and np.any(np.abs(tau) > tau_max * (1 + 1e-6)):
            problems.append("a joint torque exceeds its limit")
        if problems:
            log.info("stage 2 posture rejected: %s", "; ".join(problems))
            return None
        obj = float(np.abs(tau).max()) if options.objective == "max_torque" else float(np.sum(tau**2))
        return PostureResult(
            base_transform=T,
            joints={name: float(v) for name, v in zip(gripper.joint_names, q, strict=True)},
            torques={name: float(v) for name, v in zip(gripper.joint_names, tau, strict=True)},
            assignment=list(order),
            fingertip_error_m=err,
            clearance_m=clearance,
            manipulability=manip,
            time_s=0.0,
            objective=obj,
        )


def _same_posture(a: PostureResult, b: PostureResult) -> bool:
    return (
        a.assignment == b.assignment
        and float(np.abs(a.base_transform - b.base_transform).max()) < 1e-4
        and max(abs(a.joints[k] - b.joints[k]) for k in a.joints) < 1e-4
    )
