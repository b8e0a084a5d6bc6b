"""Stage 2's NLP in CasADi: reach the contacts with the least joint torque, within the effort limits.

Variables: the base pose (translation over the hand size G + ZYX Euler angles)
and the joint angles. For a fixed assignment of fingertips to contacts:

    minimise    max_j |tau_j|          tau = sum_i J_i(q)^T [f_i; m_i]
    subject to  fingertip i at its contact             (3 equations each)
                URDF joint limits
                |tau_j| <= effort_fraction * effort_j  (when torque limits are on)
                every swept sphere of the collision model outside the object
                by the clearance (the distal links' near-tip spheres excepted)
                each finger's normalised manipulability >= a floor

``objective = "sum_squares"`` minimises ``sum_j tau_j^2`` instead; the default
breaks ties between postures of equal largest torque by a 1e-3-weighted sum of
squares. Torques are divided by ``F * G`` (largest contact force times the hand
size) and lengths by ``G``. Built once per (gripper, object kind, objective),
parametric in the contacts, their wrenches, the object size, the clearance, the
manipulability floor and the torque limits (a joint without a limit, or with
limits off, gets ``1 / limit = 0``: its row is always satisfied).
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from ..model.options import PostureOptions
from ..multistart import IpoptSolver
from ..objects.shapes import Shape
from ..objects.symbolic import symbolic
from .gripper import Gripper
from .kinematics import zyx_pose

FloatArray = NDArray[np.float64]

__all__ = ["TRANSLATION_BOUND", "PostureProblem", "inverse_limits", "reach_constraints"]

#: weight of the sum of squares that breaks ties in the max-torque objective
TIE_BREAK = 1e-3
#: IPOPT iterations of one stage-2 start (good seeds converge in 10-40)
MAX_ITER = 60
#: bound of the base translation in gripper sizes (the object is at the origin)
TRANSLATION_BOUND = 20.0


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

    Args:
        gripper: the hand.
        shape_cls: the object's kind.
        base: ``[x, y, z, yaw, pitch, roll]`` in [m] and [rad].
        q: joint angles.
        targets: (3, N) the contact of each fingertip [m].
        sp: the object's shape parameters over its characteristic length.
        L: the object's characteristic length [m].
        clearance: the collision spheres' least distance from the object [m].

    Returns:
        ``(tip_err, clear, manip)``: fingertip-minus-target over the gripper size
        (= 0), swept-sphere clearance margins over the gripper size (>= 0), and
        each finger's normalised manipulability (>= the floor).
    """
    G, kin, T = gripper.size_m, gripper.kinematics, zyx_pose(base)
    tip_err = ca.vec(kin.fk_tips(T, q) - targets) / G
    S = kin.sample_points(T, q)
    ns = S.size2()
    if ns:
        sdf = symbolic(shape_cls).signed_distance
        sd = ca.vertcat(*[L * sdf(S[:, k] / L, sp) for k in range(ns)])
        clear = (sd - ca.DM(kin.sample_radii) - clearance) / G
    else:
        clear = ca.SX(0, 1)
    return tip_err, clear, kin.manipulability(T, q)


def inverse_limits(gripper: Gripper, options: PostureOptions) -> FloatArray:
    """``1 / (effort_fraction * effort_j)`` per joint [1/(N m)]; 0 where there is no limit to enforce."""
    effort = np.asarray(gripper.effort, float) * options.effort_fraction
    usable = np.isfinite(effort) & (effort > 0) & options.torque_limits
    return np.where(usable, 1.0 / np.where(usable, effort, 1.0), 0.0)


class PostureProblem:
    """The stage-2 NLP of one (gripper, object kind, objective), built once."""

    def __init__(self, gripper: Gripper, shape_cls: type[Shape], n_shape_par: int, objective: str) -> None:
        self.gripper, self.objective = gripper, objective
        n, nq = len(gripper.tip_ids), gripper.nq
        self.n, self.nq, self.G = n, nq, gripper.size_m
        xb, q = ca.SX.sym("xb", 6), ca.SX.sym("q", nq)  # xb = [t / G, yaw, pitch, roll]
        s = ca.SX.sym("s", 1 if objective == "max_torque" else 0)
        targets, W, sp = ca.SX.sym("targets", 3, n), ca.SX.sym("W", 6, n), ca.SX.sym("sp", n_shape_par)
        P = ca.SX.sym("P", 3, n)  # the contact points, where the forces act
        L, clearance, floor, tau_s = ca.SX.sym("L"), ca.SX.sym("clear"), ca.SX.sym("floor"), ca.SX.sym("tau_s")
        inv_lim = ca.SX.sym("inv_lim", nq)
        base = ca.vertcat(self.G * xb[0:3], xb[3:6])
        tip_err, clear_g, manip = reach_constraints(gripper, shape_cls, base, q, targets, sp, L, clearance)
        tau = gripper.kinematics.torques_at(zyx_pose(base), q, W, P) / tau_s
        use = tau * tau_s * inv_lim  # |tau_j| / limit_j
        ns = clear_g.numel()
        g = [tip_err, clear_g, manip - floor, use]
        lb = [np.zeros(3 * n), np.zeros(ns), np.zeros(n), -np.ones(nq)]
        ub = [np.zeros(3 * n), np.full(ns, np.inf), np.full(n, np.inf), np.ones(nq)]
        if objective == "max_torque":
            f = s[0] + TIE_BREAK * ca.sumsqr(tau)
            g += [s - tau, s + tau]
            lb += [np.zeros(nq), np.zeros(nq)]
            ub += [np.full(nq, np.inf), np.full(nq, np.inf)]
        else:
            f = ca.sumsqr(tau)
        x = ca.vertcat(xb, q, s)
        p = ca.vertcat(ca.vec(targets), ca.vec(W), sp, L, clearance, floor, tau_s, inv_lim, ca.vec(P))
        self.nx = x.numel()
        self.solver = IpoptSolver(
            f"stage2_{gripper.name}_{shape_cls.kind}",
            x,
            p,
            f,
            ca.vertcat(*g),
            np.concatenate(lb),
            np.concatenate(ub),
            {"ipopt.max_iter": MAX_ITER, "ipopt.tol": 1e-8, "ipopt.constr_viol_tol": 1e-10},
        )
        # the penalty surrogate for DE, on the same functions
        pen = (
            100.0 * ca.sumsqr(tip_err)
            + 100.0 * ca.sumsqr(ca.fmin(clear_g, 0.0))
            + 10.0 * ca.sumsqr(ca.fmin(manip - floor, 0.0))
            + 10.0 * ca.sumsqr(ca.fmax(ca.fabs(use) - 1.0, 0.0))
            + ca.mmax(ca.fabs(tau))
        )
        self._surrogate = ca.Function("stage2_surrogate", [xb, q, p], [pen], {"cse": True})
        self._surrogate_maps: dict[int, ca.Function] = {}
        self._tau = ca.Function("tau", [xb, q, p], [tau])
        self.lbx = np.concatenate(
            [[-TRANSLATION_BOUND] * 3, [-2 * math.pi, -math.pi / 2, -2 * math.pi], gripper.lower, [0.0] * s.numel()]
        )
        self.ubx = np.concatenate(
            [[TRANSLATION_BOUND] * 3, [2 * math.pi, math.pi / 2, 2 * math.pi], gripper.upper, [np.inf] * s.numel()]
        )
        self.build_time = self.solver.build_time

    def parameters(
        self, shape: Shape, targets_m: FloatArray, wrenches: FloatArray, options: PostureOptions, points_m: FloatArray
    ) -> FloatArray:
        """Parameters: targets (N, 3) [m], wrenches (N, 6) [N, N m] in fingertip order."""
        F = max(float(np.abs(wrenches[:, :3]).max()), float(np.abs(wrenches[:, 3:]).max()) / self.G, 1e-9)
        return np.concatenate(
            [
                targets_m.ravel(),
                wrenches.ravel(),
                shape.unit_params(),
                [shape.characteristic_length, options.clearance_m, options.manipulability_floor, F * self.G],
                inverse_limits(self.gripper, options),
                points_m.ravel(),
            ]
        )

    def start_vector(self, x0: FloatArray, p: FloatArray) -> FloatArray:
        """A start ``[t/G, yaw, pitch, roll, q]`` completed with the epigraph variable."""
        if self.objective != "max_torque":
            return x0
        tau0 = np.asarray(self._tau(x0[:6], x0[6:], p)).ravel()
        return np.concatenate([x0, [np.abs(tau0).max()]])

    def surrogate(self, members: FloatArray, p: FloatArray) -> FloatArray:
        """Penalty cost of DE members (M, 6 + nq) given in bound coordinates."""
        m = len(members)
        if m not in self._surrogate_maps:
            self._surrogate_maps[m] = self._surrogate.map(m)
        out = self._surrogate_maps[m](members[:, :6].T, members[:, 6 : 6 + self.nq].T, np.tile(p[:, None], (1, m)))
        return np.asarray(out).ravel()
