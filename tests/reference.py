"""Independent reference solutions (cvxpy + Clarabel or SCS), for the tests only."""

from __future__ import annotations

from dataclasses import dataclass

import cvxpy as cp
import numpy as np

from graspopt import ContactModel


def convex_forces(
    points: np.ndarray, normals: np.ndarray, model: ContactModel, w_ext: np.ndarray, L: float
) -> tuple[np.ndarray, np.ndarray, float]:
    """The fixed-contact least-force problem as an SOCP, solved by Clarabel.

    min sum ||f_i||^2 + (t_i/L)^2  s.t. equilibrium, ||f_t|| <= mu' f_n, |t| <= gamma' f_n.

    Returns:
        forces (N, 3), torsions (N,), objective.
    """
    n = len(points)
    f = cp.Variable((n, 3))
    t = cp.Variable(n)
    kind = model.effective_kind
    mu, gam = model.mu_eff, model.torsion_eff_m
    cons = []
    force_sum = 0
    moment_sum = 0
    for i in range(n):
        ni = normals[i]
        fn = -ni @ f[i]
        ft = f[i] + fn * ni
        cons.append(fn >= 0)
        if kind == "frictionless":
            cons.append(ft == 0)
        else:
            if kind == "soft" and model.limit_surface == "elliptic":
                cons.append(cp.SOC(fn, cp.hstack([ft / mu, cp.reshape(t[i] / gam, (1,), order="C")])))
            else:
                cons.append(cp.SOC(mu * fn, ft))
        if kind == "soft":
            if model.limit_surface == "decoupled":
                cons += [t[i] <= gam * fn, -t[i] <= gam * fn]
        else:
            cons.append(t[i] == 0)
        force_sum = force_sum + f[i]
        moment_sum = (
            moment_sum
            + cp.hstack(
                [
                    points[i, 1] * f[i, 2] - points[i, 2] * f[i, 1],
                    points[i, 2] * f[i, 0] - points[i, 0] * f[i, 2],
                    points[i, 0] * f[i, 1] - points[i, 1] * f[i, 0],
                ]
            )
            + t[i] * ni
        )
    cons += [force_sum + w_ext[:3] == 0, moment_sum + w_ext[3:] == 0]
    prob = cp.Problem(cp.Minimize(cp.sum_squares(f) + cp.sum_squares(t / L)), cons)
    for tol in (1e-11, 1e-10, 1e-9):  # as tight as Clarabel certifies
        prob.solve(solver=cp.CLARABEL, tol_gap_abs=tol, tol_gap_rel=tol, tol_feas=tol, max_iter=500)
        if prob.status == cp.OPTIMAL:
            break
    assert prob.status == cp.OPTIMAL, prob.status
    return np.asarray(f.value), np.asarray(t.value), float(prob.value)


# -- wrench capability at a fixed posture (cvxpy + SCS, from the URDF and the result JSON) -------------------------


@dataclass
class ReferenceCapability:
    """The reference optimum of the fixed-posture capability SOCP.

    Attributes:
        alpha: the largest magnitude held along the direction on top of ``w0``.
        status: cvxpy's status.
        forces: (N, 3) contact forces on the object at the optimum [N].
        torsions: (N,) torsions [N m].
        tau: (nq,) joint torques by Pinocchio's Jacobians [N m].
        joint_names: the URDF's joints, in Pinocchio's order.
        effort: (nq,) the effort limits used [N m].
        normals: (N, 3) outward unit normals.
        mu: (N,) friction coefficients used (``mu / safety``, relaxed where asked).
        gamma: (N,) torsion coefficients used [m].
    """

    alpha: float
    status: str
    forces: np.ndarray
    torsions: np.ndarray
    tau: np.ndarray
    joint_names: list[str]
    effort: np.ndarray
    normals: np.ndarray
    mu: np.ndarray
    gamma: np.ndarray

    def normal_force(self, k: int) -> float:
        return float(-self.normals[k] @ self.forces[k])

    def slack(self, name: str) -> float:
        """The relative slack of a constraint named as graspopt names it (0 = on its limit)."""
        words = name.split()
        if words[0] == "joint":
            j = self.joint_names.index(words[1])
            return float(1.0 - abs(self.tau[j]) / self.effort[j])
        k = int(words[words.index("contact") + 1])
        f, n, fn = self.forces[k], self.normals[k], self.normal_force(k)
        scale = max(float(np.linalg.norm(f)), 1e-12)
        if name.startswith("cone of contact"):
            return float(self.mu[k] * fn - np.linalg.norm(f + fn * n)) / scale
        if name.startswith("torsion limit of contact"):
            return float(self.gamma[k] * fn - abs(self.torsions[k])) / max(self.gamma[k] * scale, 1e-300)
        if "loses contact" in name:
            return fn / scale
        raise AssertionError(f"unknown constraint name {name!r}")


def pinocchio_tip_jacobians(res_json: dict, posture: dict) -> tuple[list[np.ndarray], list[str], np.ndarray]:
    """World-frame 6 x nq fingertip Jacobians at a posture of the result JSON, by Pinocchio alone.

    Returns:
        Jacobians in fingertip order, joint names, URDF effort limits.
    """
    import pinocchio as pin

    prob = res_json["problem"]
    model = pin.buildModelFromUrdf(prob["gripper"]["urdf"])
    data = model.createData()
    names = [model.names[j] for j in range(1, model.njoints)]
    q = np.array([posture["joints"][n] for n in names])
    pin.computeJointJacobians(model, data, q)
    pin.framesForwardKinematics(model, data, q)
    R = np.array(posture["base_transform"])[:3, :3]
    out = []
    for tip in prob["gripper"]["fingertips"]:
        J = pin.getFrameJacobian(model, data, model.getFrameId(tip), pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        out.append(np.vstack([R @ J[:3], R @ J[3:]]))
    return out, names, np.asarray(model.effortLimit, float).copy()


def _solve_scs(prob: cp.Problem) -> None:
    """SCS at the tightest tolerance it certifies (1e-9, else 1e-8)."""
    for eps in (1e-9, 1e-8):
        prob.solve(solver=cp.SCS, eps_abs=eps, eps_rel=eps, max_iters=200_000, acceleration_lookback=0)
        if prob.status in (cp.OPTIMAL, cp.INFEASIBLE, cp.UNBOUNDED):
            return


def reference_capability(
    res_json: dict,
    posture: dict,
    direction: np.ndarray,
    w0: np.ndarray | None = None,
    relax: dict[str, float] | None = None,
    effort: np.ndarray | None = None,
) -> ReferenceCapability:
    """max alpha s.t. the contacts hold ``w0 + alpha d`` within the cones and ``|tau| <= effort``, by cvxpy + SCS.

    Everything comes from the result JSON (contacts, contact model, the task's external
    wrench) and the URDF (Pinocchio Jacobians at the posture): no graspopt code.

    Args:
        res_json: a result file's contents.
        posture: one of its ``postures``.
        direction: unit 6-D wrench direction.
        w0: the wrench acting besides (default: the JSON's ``external_wrench``).
        relax: constraint name (graspopt's naming) -> factor > 1 applied to its limit.
        effort: joint effort limits to use instead of the URDF's (0 or inf: no limit).
    """
    relax = relax or {}
    c = res_json["problem"]["contact"]
    kind, ellip = c["model"], c.get("limit_surface") == "elliptic"
    contacts = res_json["contacts"]
    n = len(contacts)
    P = np.array([ci["point"] for ci in contacts])
    N = np.array([ci["normal"] for ci in contacts])
    mu = np.array([c["mu"] / c["safety"] * relax.get(f"cone of contact {k}", 1.0) for k in range(n)])
    gam = np.array([c["torsion"] / c["safety"] * relax.get(f"torsion limit of contact {k}", 1.0) for k in range(n)])
    Js, names, urdf_effort = pinocchio_tip_jacobians(res_json, posture)
    tau_max = np.array(urdf_effort if effort is None else effort, float)
    tau_max *= np.array([relax.get(f"joint {nm}", 1.0) for nm in names])
    f, t, alpha = cp.Variable((n, 3)), cp.Variable(n), cp.Variable()
    cons = []
    for k in range(n):
        fn = -N[k] @ f[k]
        ft = f[k] + fn * N[k]
        if kind == "frictionless":
            cons += [fn >= 0, ft == 0]
        elif kind == "soft" and ellip:
            cons.append(cp.SOC(fn, cp.hstack([ft / mu[k], cp.reshape(t[k] / gam[k], (1,), order="C")])))
        else:
            cons.append(cp.SOC(mu[k] * fn, ft))
        if kind == "soft" and not ellip:
            cons += [t[k] <= gam[k] * fn, -t[k] <= gam[k] * fn]
        elif kind != "soft":
            cons.append(t[k] == 0)
    moments = cp.multiply(cp.reshape(t, (n, 1), order="C"), N)
    tau = 0
    for tip, k in enumerate(posture["assignment"]):
        tau = tau + Js[tip][:3].T @ f[k] + Js[tip][3:].T @ moments[k]
    # sum_k p_k x f_k via the skew matrices of the points
    cross = sum(np.array([[0, -p[2], p[1]], [p[2], 0, -p[0]], [-p[1], p[0], 0]]) @ f[k] for k, p in enumerate(P))
    w = (np.array(res_json["external_wrench"], float) if w0 is None else np.asarray(w0, float)) + alpha * direction
    cons += [cp.sum(f, axis=0) + w[:3] == 0, cross + cp.sum(moments, axis=0) + w[3:] == 0]
    limited = np.isfinite(tau_max) & (tau_max > 0)  # an effort of 0 or inf is no limit
    if limited.any():
        idx = np.flatnonzero(limited)
        cons.append(cp.abs(tau[idx]) <= tau_max[idx])
    prob = cp.Problem(cp.Maximize(alpha), cons)
    _solve_scs(prob)
    if prob.status != cp.OPTIMAL:
        nan = np.full(n, np.nan)
        forces, tau_nan = np.full((n, 3), np.nan), np.full(len(names), np.nan)
        return ReferenceCapability(float("nan"), prob.status, forces, nan, tau_nan, names, tau_max, N, mu, gam)
    fv, tv = np.asarray(f.value), np.asarray(t.value)
    tau_v = sum(Js[tip].T @ np.concatenate([fv[k], tv[k] * N[k]]) for tip, k in enumerate(posture["assignment"]))
    return ReferenceCapability(float(alpha.value), prob.status, fv, tv, np.asarray(tau_v), names, tau_max, N, mu, gam)
