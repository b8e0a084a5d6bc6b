"""Wrench capability: what a grasp withstands under the hand's joint torque limits.

At a fixed posture, the capability along a direction ``d`` (a force direction,
or a 6-D wrench direction, normalised) is the largest ``alpha`` such that the
external wrench ``w0 + alpha d`` is held:

    maximise    alpha
    subject to  sum_i [f_i; p_i x f_i + t_i n_i] + w0 + alpha d = 0
                (f_i, t_i) in the contact model's shrunk cone
                |tau_j| <= tau_max_j,   tau = sum_i J_i^T [f_i; t_i n_i]

``w0`` is the problem's own external wrench (its weight and task force), so
``alpha`` is the force the grasp holds on top of the task. With the posture and
contacts fixed this is a convex program (a second-order cone program); graspopt
solves it with IPOPT on the polar cone form (regular at the apex, as in stage 1)
from a feasible start, and reports the binding constraint by its multiplier.

The literal reading of the paper's case 1, ``task.maximize_force``, chooses
contacts, forces and posture together to maximise ``alpha``
(:func:`synthesize_capability`).
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from .contacts import ContactModel
from .gripper import Gripper
from .multistart import IpoptSolver
from .result import PostureResult
from .synthesis import ContactSet

FloatArray = NDArray[np.float64]

__all__ = ["Capability", "CapabilitySolver", "direction_wrench", "plot_profile"]

log = logging.getLogger(__name__)

#: largest alpha searched, in units of the torque-derived force scale
_ALPHA_BOUND = 1e3


def direction_wrench(direction: Any) -> FloatArray:
    """A unit 6-D wrench direction from a 3-D force direction or a 6-D wrench."""
    d = np.asarray(direction, float).ravel()
    if d.shape not in ((3,), (6,)) or not np.all(np.isfinite(d)) or np.linalg.norm(d) == 0:
        raise ValueError(f"a direction is 3 (force) or 6 (wrench) finite numbers, not all zero; got {direction!r}")
    if d.shape == (3,):
        d = np.concatenate([d, np.zeros(3)])
    return np.asarray(d / np.linalg.norm(d))


@dataclass
class Capability:
    """The capability of one grasp along one direction.

    Attributes:
        direction: unit 6-D wrench direction (force part first).
        alpha: the largest magnitude held on top of ``w0`` [N, or N and N m].
        limiting: the binding constraint: ``joint NAME`` or ``cone of contact K``.
        active: every constraint active at the optimum, binding first.
        forces_N: (N, 3) contact forces at the limit.
        torsions_Nm: (N,) torsions at the limit.
        torques_Nm: joint torques at the limit, by name.
        status: ``success`` or ``failed``.
        solve_time: [s].
    """

    direction: FloatArray
    alpha: float
    limiting: str
    active: list[str]
    forces_N: FloatArray
    torsions_Nm: FloatArray
    torques_Nm: dict[str, float]
    status: str = "success"
    solve_time: float = 0.0
    extra: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """The result file's ``capability`` block."""
        is_force = bool(np.allclose(self.direction[3:], 0.0))
        out: dict[str, Any] = {
            "direction": (self.direction[:3] if is_force else self.direction).tolist(),
            "alpha": self.alpha,
            "limiting": self.limiting,
            "active": list(self.active),
            "forces": self.forces_N.tolist(),
            "torsions": self.torsions_Nm.tolist(),
            "torques": dict(self.torques_Nm),
            "status": self.status,
            "time_s": self.solve_time,
        }
        out.update(self.extra)
        return out


class _CapabilityProblem:
    """The fixed-posture capability NLP of one (N, contact model, nq), built once."""

    def __init__(self, n: int, model: ContactModel, nq: int, form: str = "squared") -> None:
        self.n, self.nq, self.model, self.form = n, nq, model, form
        nz = model.n_polar if form == "polar" else model.n_vars
        Z = ca.SX.sym("z", nz, n)
        alpha = ca.SX.sym("alpha")
        P = ca.SX.sym("P", 3, n)
        Nr = ca.SX.sym("N", 3, n)
        J = ca.SX.sym("J", 6 * nq, n)  # column i: J_i (6 x nq) column-major
        tau_max = ca.SX.sym("tau_max", nq)
        w0, d = ca.SX.sym("w0", 6), ca.SX.sym("d", 6)
        mu, gam, F_s = ca.SX.sym("mu"), ca.SX.sym("gam"), ca.SX.sym("F_s")
        g, lb, ub = [], [], []
        fsum, msum, tau = ca.SX.zeros(3), ca.SX.zeros(3), ca.SX.zeros(nq)
        forces, torsions = [], []
        for i in range(n):
            if form == "polar":
                f_hat, t_hat, cons = model.casadi_polar(Z[:, i], Nr[:, i], mu, gam)
            else:
                f_hat, t_hat = model.casadi_wrench(Z[:, i], Nr[:, i])
                cons = [(c, 0.0, ca.inf) for c in model.casadi_cone(Z[:, i], Nr[:, i], mu, gam)]
            f, t = F_s * f_hat, F_s * t_hat
            forces.append(f)
            torsions.append(t)
            for expr, lo, hi in cons:
                g.append(expr)
                lb.append(lo)
                ub.append(hi)
            fsum += f
            msum += ca.cross(P[:, i], f) + t * Nr[:, i]
            Ji = ca.reshape(J[:, i], 6, nq)
            tau += Ji.T @ ca.vertcat(f, t * Nr[:, i])
        g += [(fsum + w0[0:3] + alpha * F_s * d[0:3]) / F_s, (msum + w0[3:6] + alpha * F_s * d[3:6]) / F_s]
        lb += [0.0] * 6
        ub += [0.0] * 6
        g.append(tau / tau_max)
        lb += [-1.0] * nq
        ub += [1.0] * nq
        x = ca.vertcat(ca.vec(Z), alpha)
        p = ca.vertcat(ca.vec(P), ca.vec(Nr), ca.vec(J), tau_max, w0, d, mu, gam, F_s)
        reg = 1e-10 * ca.sumsqr(Z[1:, :]) if nz > 1 and form == "polar" else 0
        self.solver = IpoptSolver(
            f"capability_{n}_{model.effective_kind}", x, p, -alpha + reg, ca.vertcat(*g), np.array(lb), np.array(ub)
        )
        self.nz = nz
        self._unpack = ca.Function("cap_unpack", [x, p], [ca.horzcat(*forces), ca.horzcat(*torsions), tau])
        self.lbx = np.concatenate([np.full(nz * n, -np.inf), [-_ALPHA_BOUND]])
        self.ubx = np.concatenate([np.full(nz * n, np.inf), [_ALPHA_BOUND]])


class CapabilitySolver:
    """Capability at fixed postures, its CasADi problems cached."""

    def __init__(self) -> None:
        self._problems: dict[tuple[Any, ...], _CapabilityProblem] = {}

    def _problem(self, n: int, model: ContactModel, nq: int, form: str) -> _CapabilityProblem:
        key = (n, model.effective_kind, model.limit_surface, nq, form)
        if key not in self._problems:
            self._problems[key] = _CapabilityProblem(n, model, nq, form)
        return self._problems[key]

    def solve(
        self,
        points_m: FloatArray,
        normals: FloatArray,
        jacobians: list[FloatArray],
        tau_max_Nm: FloatArray,
        joint_names: list[str],
        model: ContactModel,
        w0: FloatArray,
        direction: Any,
        start_forces_N: FloatArray | None = None,
        start_torsions_Nm: FloatArray | None = None,
        length_m: float = 0.05,
    ) -> Capability:
        """The capability of a grasp given its fingertip Jacobians (contact order).

        Args:
            points_m: (N, 3) contact points.
            normals: (N, 3) outward normals.
            jacobians: N world LOCAL_WORLD_ALIGNED Jacobians (6 x nq) of the
                fingertip on each contact.
            tau_max_Nm: (nq,) joint torque limits.
            joint_names: names of the nq joints.
            model: contact model (its shrunk cones are used).
            w0: the wrench that acts besides the one being maximised.
            direction: 3-D force direction or 6-D wrench direction.
            start_forces_N: a feasible start (e.g. the stage-1 forces), else zero.
            start_torsions_Nm: its torsions.
            length_m: a length to scale the torque-derived force scale.
        """
        t0 = time.perf_counter()
        d = direction_wrench(direction)
        n, nq = len(points_m), len(tau_max_Nm)
        lever = max(float(np.abs(np.concatenate([J[:3] for J in jacobians], axis=1)).max()), 1e-6)
        F_s = float(np.max(tau_max_Nm)) / lever
        gam = model.torsion_eff_m
        f0 = np.zeros((n, 3)) if start_forces_N is None else start_forces_N
        t0_ = np.zeros(n) if start_torsions_Nm is None else start_torsions_Nm
        x_vars = model.to_contact_variables(f0, t0_, normals)
        # the squared cone form first (no flat directions); where it leaves a contact unloaded
        # (the squared cone is degenerate at its apex, answers there are off by ~sqrt(tol)),
        # again without that contact; then the polar form from the best answer.
        # Every answer is checked in numpy; the largest alpha that passes wins.
        best: tuple[float, FloatArray, FloatArray, FloatArray, bool] | None = None
        squared_forces = np.zeros((n, 3))
        for form in ("squared", "squared-pruned", "polar"):
            keep = np.arange(n)
            if form == "squared-pruned":
                fn = -np.sum((best[1] if best is not None else squared_forces) * normals, axis=1)
                keep = np.flatnonzero(fn > 1e-6 * max(float(fn.max()), 1e-12))
                if len(keep) in (0, n):
                    continue
                if len(keep) == 1:  # one loaded contact: equilibrium alone fixes its wrench and alpha
                    single = _single_contact(points_m, normals, jacobians, keep[0], model, w0, d)
                    if single is not None:
                        forces, torsions, alpha = single
                        tau = sum(
                            J.T @ np.concatenate([f, t * nn])
                            for J, f, t, nn in zip(jacobians, forces, torsions, normals, strict=True)
                        )
                        if _holds(points_m, normals, forces, torsions, tau, tau_max_Nm, model, w0 + alpha * d) and (
                            best is None or alpha > best[0]
                        ):
                            best = (alpha, forces, torsions, np.asarray(tau), True)
                    continue
            prob = self._problem(len(keep), model, nq, "polar" if form == "polar" else "squared")
            p = np.concatenate(
                [
                    points_m[keep].ravel(),
                    normals[keep].ravel(),
                    np.concatenate([jacobians[k].ravel(order="F") for k in keep]),
                    tau_max_Nm,
                    w0,
                    d,
                    [model.mu_eff, gam, F_s],
                ]
            )
            xk = x_vars[keep] / F_s
            z0 = model.to_polar(xk, normals[keep], model.mu_eff, gam) if form == "polar" else xk
            out = prob.solver.solve(
                np.concatenate([z0.ravel(), [best[0] / F_s if best else 0.0]]), p, prob.lbx, prob.ubx
            )
            F, T, tau_v = (np.asarray(v) for v in prob._unpack(out.x, p))
            forces, torsions = np.zeros((n, 3)), np.zeros(n)
            forces[keep], torsions[keep], tau = F.T, T.ravel(), tau_v.ravel()
            if form == "squared":
                squared_forces = forces
            alpha = float(out.x[-1]) * F_s
            ok = out.converged and _holds(points_m, normals, forces, torsions, tau, tau_max_Nm, model, w0 + alpha * d)
            if ok and (best is None or alpha > best[0]):
                best = (alpha, forces, torsions, tau, True)
            if best is not None:
                x_vars = model.to_contact_variables(best[1], best[2], normals)
            elif form == "squared":  # unverified, but the best start the polar form can have
                x_vars = model.to_contact_variables(forces, torsions, normals)
        if best is None:
            best = (float("nan"), np.zeros((n, 3)), np.zeros(n), np.zeros(nq), False)
        alpha, forces, torsions, tau, found = best
        active = _active_constraints(forces, torsions, normals, tau, tau_max_Nm, joint_names, model) if found else []
        status = "success" if found else "failed"
        if found and abs(alpha) >= _ALPHA_BOUND * F_s * (1 - 1e-9):
            active.insert(0, "no joint or cone limits this direction within the search bound")
        return Capability(
            direction=d,
            alpha=alpha,
            limiting=active[0] if active else "none",
            active=active,
            forces_N=forces,
            torsions_Nm=torsions,
            torques_Nm={name: float(v) for name, v in zip(joint_names, tau, strict=True)},
            status=status,
            solve_time=time.perf_counter() - t0,
        )

    def at_posture(
        self,
        gripper: Gripper,
        contacts: ContactSet,
        posture: PostureResult,
        model: ContactModel,
        w0: FloatArray,
        direction: Any,
    ) -> Capability:
        """The capability of a contact set held at a stage-2 posture (URDF effort limits)."""
        q = np.array([posture.joints[j] for j in gripper.joint_names])
        Js = gripper.pin_jacobians(posture.base_transform, q)
        by_contact: list[FloatArray] = [np.zeros((6, gripper.nq))] * contacts.n_contacts
        for tip, k in enumerate(posture.assignment):
            by_contact[k] = Js[tip]
        return self.solve(
            contacts.points_m,
            contacts.normals,
            by_contact,
            gripper.effort,
            gripper.joint_names,
            model,
            w0,
            direction,
            contacts.forces_N,
            contacts.torsions_Nm,
        )

    def profile(
        self,
        gripper: Gripper,
        contacts: ContactSet,
        posture: PostureResult,
        model: ContactModel,
        w0: FloatArray,
        plane: tuple[Any, Any] = ((0.0, 1.0, 0.0), (0.0, 0.0, 1.0)),
        n: int = 72,
    ) -> tuple[FloatArray, FloatArray, list[str]]:
        """Capability over force directions ``cos(a) e1 + sin(a) e2`` in a plane.

        Returns:
            ``(angles [rad], alpha [N], limiting)`` over ``n`` directions.
        """
        e1, e2 = np.asarray(plane[0], float), np.asarray(plane[1], float)
        angles = np.linspace(0.0, 2 * math.pi, n, endpoint=False)
        alphas, limits = [], []
        for a in angles:
            cap = self.at_posture(gripper, contacts, posture, model, w0, math.cos(a) * e1 + math.sin(a) * e2)
            alphas.append(cap.alpha if cap.status == "success" else float("nan"))
            limits.append(cap.limiting)
        return angles, np.array(alphas), limits


def _single_contact(
    points: FloatArray,
    normals: FloatArray,
    jacobians: list[FloatArray],
    k: int,
    model: ContactModel,
    w0: FloatArray,
    d: FloatArray,
) -> tuple[FloatArray, FloatArray, float] | None:
    """Forces, torsions and alpha when contact ``k`` alone holds ``w0 + alpha d`` (least squares)."""
    p, nn = points[k], normals[k]
    cols = [np.concatenate([e, np.cross(p, e)]) for e in np.eye(3)]
    if model.effective_kind == "soft":
        cols.append(np.concatenate([np.zeros(3), nn]))
    A = np.column_stack([*cols, d])
    z, *_ = np.linalg.lstsq(A, -w0, rcond=None)
    if np.linalg.norm(A @ z + w0) > 1e-9 * max(1.0, float(np.linalg.norm(w0))):
        return None
    forces, torsions = np.zeros_like(points), np.zeros(len(points))
    forces[k] = z[:3]
    if model.effective_kind == "soft":
        torsions[k] = z[3]
    return forces, torsions, float(z[-1])


def _holds(
    points: FloatArray,
    normals: FloatArray,
    forces: FloatArray,
    torsions: FloatArray,
    tau: FloatArray,
    tau_max: FloatArray,
    model: ContactModel,
    wrench: FloatArray,
) -> bool:
    """Plain-numpy check that contact forces hold ``wrench`` within cones and torque limits."""
    scale = max(1.0, float(np.abs(forces).max(initial=0.0)))
    resid = np.concatenate(
        [forces.sum(0) + wrench[:3], (np.cross(points, forces) + torsions[:, None] * normals).sum(0) + wrench[3:]]
    )
    return bool(
        np.linalg.norm(resid) <= 1e-7 * scale
        and model.cone_violation(forces, torsions, normals).max(initial=0.0) <= 1e-7 * scale
        and np.all(np.abs(tau) <= tau_max * (1 + 1e-7))
    )


def _active_constraints(
    forces: FloatArray,
    torsions: FloatArray,
    normals: FloatArray,
    tau: FloatArray,
    tau_max: FloatArray,
    joint_names: list[str],
    model: ContactModel,
) -> list[str]:
    """Active torque limits and cones, the most binding first (by relative slack)."""
    items: list[tuple[float, str]] = []
    for j, name in enumerate(joint_names):
        slack = 1.0 - abs(tau[j]) / tau_max[j]
        if slack < 1e-6:
            items.append((slack, f"joint {name}"))
    margin = model.friction_margin(forces, torsions, normals)
    shrink = 1.0 - 1.0 / model.safety  # the shrunk cone's boundary, as a margin to the true cone
    for i in range(len(forces)):
        fn = -float(forces[i] @ normals[i])
        slack = (margin[i] - shrink) if model.effective_kind != "frictionless" else fn
        if fn <= 1e-9 * max(1.0, float(np.abs(forces).max())):
            items.append((-1.0 + slack, f"contact {i} loses contact (normal force 0)"))
        elif model.effective_kind != "frictionless" and slack < 1e-6:
            items.append((slack, f"cone of contact {i}"))
    items.sort(key=lambda t: t[0])
    return [name for _, name in items]


def plot_profile(
    angles: FloatArray,
    curves: dict[str, FloatArray],
    path: Any,
    title: str = "",
    axes: tuple[str, str] = ("Y", "Z"),
) -> Any:
    """A polar plot of capability profiles (alpha against direction), saved as PNG.

    Args:
        angles: directions [rad], measured from the first axis towards the second.
        curves: label -> alpha [N] at each angle.
        path: the PNG file.
        title: plot title.
        axes: names of the plane's two axes.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(5.4, 5.4), dpi=110)
    ax = fig.add_subplot(projection="polar")
    colors = ["#d62728", "#1f77b4", "#2ca02c", "#9467bd"]
    for k, (label, alphas) in enumerate(curves.items()):
        a = np.append(angles, angles[0])
        r = np.maximum(np.nan_to_num(np.append(alphas, alphas[0])), 0.0)  # 0: not even w0 is held
        ax.plot(a, r, color=colors[k % 4], lw=2, label=label)
        ax.fill(a, r, color=colors[k % 4], alpha=0.12)
    ax.set_ylim(bottom=0.0)
    ax.set_xticks([0, math.pi / 2, math.pi, 3 * math.pi / 2])
    ax.set_xticklabels([f"+{axes[0]}", f"+{axes[1]}", f"-{axes[0]}", f"-{axes[1]}"])
    ax.set_title(title or "largest extra force held [N]", fontsize=10)
    ax.legend(loc="lower center", bbox_to_anchor=(0.5, -0.16), fontsize=8, frameon=False)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


class CoupledCapabilityProblem:
    """Capability synthesis: contacts, forces and posture chosen together to maximise ``alpha``.

    One NLP of (gripper, object kind, contact model, stability), built once:
    the stage-1 constraints (:func:`graspopt.synthesis.contact_block`) with the
    external wrench ``w0 + alpha d``, the stage-2 constraints
    (:func:`graspopt.posture.reach_constraints`) with the fingertip of finger
    ``i`` on contact ``i``, and ``|tau_j| <= tau_max_j`` with
    ``tau = sum_i J_i^T [f_i; t_i n_i]``. Maximises ``alpha``.
    """

    def __init__(
        self, gripper: Gripper, shape_cls: type[Any], n_shape_par: int, model: ContactModel, stability: str
    ) -> None:
        from .posture import _TRANSLATION_BOUND, reach_constraints
        from .synthesis import contact_block

        n, nq = len(gripper.tip_ids), gripper.nq
        self.n, self.nq, self.model, self.gripper = n, nq, model, gripper
        b = contact_block(shape_cls, n_shape_par, n, model, stability, "cartesian")
        self.block = b
        alpha = ca.SX.sym("alpha")
        w0, d = ca.SX.sym("w0", 6), ca.SX.sym("d", 6)  # both scaled as stage 1 scales its wrench
        xb, q = ca.SX.sym("xb", 6), ca.SX.sym("q", nq)
        L, clearance, floor, F_s = ca.SX.sym("L"), ca.SX.sym("clear"), ca.SX.sym("floor"), ca.SX.sym("F_s")
        tau_max = ca.SX.sym("tau_max", nq)
        G = gripper.size_m
        g1 = ca.substitute(ca.vertcat(*b.g), b.w, w0 + alpha * d)
        base = ca.vertcat(G * xb[0:3], xb[3:6])
        targets = L * ca.horzcat(*b.pts)
        tip_err, clear, manip = reach_constraints(gripper, shape_cls, base, q, targets, b.sp, L, clearance)
        W = ca.vertcat(
            F_s * ca.horzcat(*b.forces),
            F_s * L * ca.horzcat(*[t * nn for t, nn in zip(b.torsions, b.nrms, strict=True)]),
        )
        tau = gripper.torques(base, q, W) / tau_max
        g = ca.vertcat(g1, tip_err, clear, manip - floor, tau)
        ns = clear.numel()
        lbg = np.concatenate([b.lb, np.zeros(3 * n), np.zeros(ns), np.zeros(n), -np.ones(nq)])
        ubg = np.concatenate([b.ub, np.zeros(3 * n), np.full(ns, np.inf), np.full(n, np.inf), np.ones(nq)])
        x = ca.vertcat(ca.vec(b.C), ca.vec(b.Z), ca.vec(b.Lam), xb, q, alpha)
        p = ca.vertcat(w0, d, b.mu, b.gam, b.dmin, b.sp, ca.vec(b.pp), L, clearance, floor, F_s, tau_max)
        reg = 1e-10 * ca.sumsqr(b.Z[1:, :]) if model.n_polar > 1 else 0
        self.solver = IpoptSolver(
            f"capsyn_{gripper.name}_{shape_cls.kind}", x, p, -alpha + reg, g, lbg, ubg, {"ipopt.max_iter": 300}
        )
        self._unpack = ca.Function(
            "capsyn_unpack", [x, p], [ca.horzcat(*b.pts), ca.horzcat(*b.forces), ca.horzcat(*b.torsions)]
        )
        lo_c, hi_c = b.coordinate_bounds("cartesian")
        nc = (3 + model.n_polar) * n + b.Lam.numel()
        self.nc = nc
        self.lbx = np.concatenate(
            [
                np.tile(lo_c, n),
                np.full(nc - 3 * n, -np.inf),
                [-_TRANSLATION_BOUND] * 3,
                [-2 * math.pi, -math.pi / 2, -2 * math.pi],
                gripper.lower,
                [-_ALPHA_BOUND],
            ]
        )
        self.ubx = np.concatenate(
            [
                np.tile(hi_c, n),
                np.full(nc - 3 * n, np.inf),
                [_TRANSLATION_BOUND] * 3,
                [2 * math.pi, math.pi / 2, 2 * math.pi],
                gripper.upper,
                [_ALPHA_BOUND],
            ]
        )
