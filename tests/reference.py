"""Independent reference solutions (cvxpy + SCS, numpy KKT residuals), for the tests only."""

from __future__ import annotations

import warnings
from dataclasses import dataclass, replace

import cvxpy as cp
import numpy as np

from graspopt import ContactModel


def _socp(points: np.ndarray, normals: np.ndarray, model: ContactModel, w_ext: np.ndarray, L: float):
    """The fixed-contact least-force problem in cvxpy: (problem, f, t)."""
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
    return cp.Problem(cp.Minimize(cp.sum_squares(f) + cp.sum_squares(t / L)), cons), f, t


def convex_forces(
    points: np.ndarray, normals: np.ndarray, model: ContactModel, w_ext: np.ndarray, L: float
) -> tuple[np.ndarray, np.ndarray, float]:
    """The fixed-contact least-force problem as an SOCP, solved by SCS (graspopt itself uses Clarabel).

    min sum ||f_i||^2 + (t_i/L)^2  s.t. equilibrium, ||f_t|| <= mu' f_n, |t| <= gamma' f_n,
    posed in unit coordinates (forces over the load's size F_s, lengths over L) and
    solved by SCS at eps 1e-10 without acceleration (a first-order method: tight enough
    for the 1e-6 comparisons of the tests).

    Returns:
        forces (N, 3), torsions (N,), objective.
    """
    F_s = max(np.linalg.norm(w_ext[:3]), np.linalg.norm(w_ext[3:]) / L, 1e-6)
    w_hat = np.concatenate([w_ext[:3] / F_s, w_ext[3:] / (F_s * L)])
    unit = replace(model, torsion_m=model.torsion_m / L)
    prob, f, t = _socp(np.asarray(points) / L, np.asarray(normals), unit, w_hat, 1.0)
    for eps in (1e-10, 1e-9):
        with warnings.catch_warnings():  # "may be inaccurate": then the looser tolerance is tried
            warnings.simplefilter("ignore", UserWarning)
            prob.solve(solver=cp.SCS, eps_abs=eps, eps_rel=eps, max_iters=500_000, acceleration_lookback=0)
        if prob.status == cp.OPTIMAL:
            break
    assert prob.status == cp.OPTIMAL, prob.status
    forces, torsions = np.asarray(f.value) * F_s, np.asarray(t.value) * F_s * L
    return forces, torsions, float(np.sum(forces**2) + np.sum((torsions / L) ** 2))


# -- KKT conditions of the fixed-contact problem, in numpy ---------------------------------------------------------


@dataclass
class KKT:
    """Residuals of the KKT conditions of the fixed-contact least-force problem (unit coordinates, relative).

    With ``z_i = 2 x_i + B_i' y`` (``y`` the equilibrium multiplier), the conditions of
    min sum ||x_i||^2 s.t. sum B_i x_i + w = 0, x_i in K_i are: x_i in K_i, equilibrium
    (primal), z_i in the dual cone K_i* (dual), x_i . z_i = 0 (complementarity).

    Attributes:
        dual: the largest violation of ``z_i in K_i*`` (relative to the objective's gradient).
        complementarity: the largest ``|x_i . z_i|`` (relative to gradient times variables).
        primal: the largest violation of equilibrium and the cones (relative).
        fit: with a least-squares multiplier, the residual of the stationarity rows it was fitted to.
    """

    dual: float
    complementarity: float
    primal: float
    fit: float = 0.0

    def worst(self) -> float:
        return max(self.dual, self.complementarity, self.primal, self.fit)


def _frame(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    a = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.6 else np.array([0.0, 1.0, 0.0])
    t1 = np.cross(n, a)
    t1 /= np.linalg.norm(t1)
    return t1, np.cross(n, t1)


def _pieces(kind: str, ellip: bool, n: np.ndarray, mu: float, gam: float, nv: int):
    """Contact i's cone as pieces: ("soc", a, M) for ||M x|| <= a.x, ("lin", a) for a.x >= 0."""
    if kind == "frictionless":
        return [("lin", np.array([1.0]))]
    t1, t2 = _frame(n)
    pad = [0.0] if nv == 4 else []
    a = np.array([*(-n), *pad])
    if kind == "soft" and ellip:
        M = np.array([[*(t1 / mu), 0.0], [*(t2 / mu), 0.0], [0.0, 0.0, 0.0, 1.0 / gam]])
        return [("soc", a, M)]
    out = [("soc", mu * a, np.array([[*t1, *pad], [*t2, *pad]]))]
    if kind == "soft":
        out += [("lin", np.array([*(-gam * n), -1.0])), ("lin", np.array([*(-gam * n), 1.0]))]
    return out


def _dual_margin(kind: str, ellip: bool, n: np.ndarray, mu: float, gam: float, z: np.ndarray) -> float:
    """min over x in K_i with unit normal part of z.x (>= 0 iff z in K_i*), closed form."""
    if kind == "frictionless":
        return float(z[0])
    zf = z[:3]
    zn = -zf @ n
    zt = np.linalg.norm(zf - (zf @ n) * n)
    if kind == "hard":
        return float(zn - mu * zt)
    if ellip:
        return float(zn - np.hypot(mu * zt, gam * z[3]))
    return float(zn - mu * zt - gam * abs(z[3]))


def _unit_problem(points, normals, forces, torsions, model: ContactModel, w_ext, L: float):
    """(X (N, nv) unit variables, G list of (6, nv) unit wrench bases, w unit wrench, F_s, mu, gamma over L)."""
    kind = model.effective_kind
    nv = {"frictionless": 1, "hard": 3, "soft": 4}[kind]
    F_s = max(np.linalg.norm(w_ext[:3]), np.linalg.norm(w_ext[3:]) / L, 1e-6)
    w = np.concatenate([w_ext[:3] / F_s, w_ext[3:] / (F_s * L)])
    P, N = np.asarray(points) / L, np.asarray(normals)
    if kind == "frictionless":
        X = (-np.sum(forces * N, axis=1) / F_s)[:, None]
    else:
        X = forces / F_s if nv == 3 else np.column_stack([forces / F_s, torsions / (F_s * L)])
    G = []
    for p, nn in zip(P, N, strict=True):
        S = np.array([[0.0, -p[2], p[1]], [p[2], 0.0, -p[0]], [-p[1], p[0], 0.0]])
        if kind == "frictionless":
            G.append(np.concatenate([-nn, S @ -nn])[:, None])
        else:
            cols = np.vstack([np.eye(3), S])
            G.append(cols if nv == 3 else np.hstack([cols, np.concatenate([np.zeros(3), nn])[:, None]]))
    return X, G, w, F_s, model.mu / model.safety, model.torsion_m / model.safety / L


def _fitted_multiplier(X, G, N, kind, ellip, mu, gam, active_tol) -> tuple[np.ndarray, float]:
    """y by least squares from the stationarity rows of the loaded contacts (and their active pieces' multipliers)."""
    nv = X.shape[1]
    xmax = float(np.abs(X).max())
    cols_y, cols_l, rhs = [], [], []
    for i in range(len(X)):
        size = float(np.linalg.norm(X[i]))
        if size <= active_tol * xmax:
            continue  # at the apex: any multiplier of the dual cone
        dirs = []
        for pc in _pieces(kind, ellip, N[i], mu, gam, nv):
            if pc[0] == "lin":
                slack, d = float(pc[1] @ X[i]), pc[1]
            else:
                s1 = pc[2] @ X[i]
                slack = float(pc[1] @ X[i] - np.linalg.norm(s1))
                d = pc[1] - pc[2].T @ (s1 / max(np.linalg.norm(s1), 1e-300))
            if slack <= active_tol * size:
                dirs.append(d)
        cols_y.append(G[i].T)
        cols_l.append(dirs)
        rhs.append(-2.0 * X[i])
    n_lam = sum(len(d) for d in cols_l)
    A = np.zeros((nv * len(rhs), 6 + n_lam))
    k = 6
    for r, (Gt, dirs) in enumerate(zip(cols_y, cols_l, strict=True)):
        A[r * nv : (r + 1) * nv, :6] = Gt
        for d in dirs:
            A[r * nv : (r + 1) * nv, k] = -d
            k += 1
    b = np.concatenate(rhs)
    sol = np.linalg.lstsq(A, b, rcond=None)[0]
    return sol[:6], float(np.linalg.norm(A @ sol - b))


def kkt_residuals(
    points: np.ndarray,
    normals: np.ndarray,
    forces: np.ndarray,
    torsions: np.ndarray,
    model: ContactModel,
    w_ext: np.ndarray,
    L: float,
    multiplier: np.ndarray | None = None,
    active_tol: float = 1e-6,
) -> KKT:
    """KKT residuals of ``(forces, torsions)`` for min sum ||f||^2 + (t/L)^2 at fixed contacts, in numpy alone.

    In unit coordinates (forces over F_s, torsions over F_s L, points over L).
    The equilibrium multiplier ``y`` is the one given (``multiplier``, physical:
    force rows [N], moment rows [N/m]; e.g. a conic solver's) or, without one, a
    least-squares estimate from the stationarity rows of the loaded contacts (a
    cone piece whose slack is below ``active_tol`` of the contact's variables is
    active; complementarity fixes its multiplier's direction). Then every
    condition is checked for every contact, unloaded ones included.
    """
    kind, ellip = model.effective_kind, model.limit_surface == "elliptic"
    X, G, w, F_s, mu, gam = _unit_problem(points, normals, forces, torsions, model, w_ext, L)
    N = np.asarray(normals)
    nv = X.shape[1]
    scale = max(2.0 * float(np.abs(X).max()), 1e-12)
    fit = 0.0
    if multiplier is None:
        y, fit = _fitted_multiplier(X, G, N, kind, ellip, mu, gam, active_tol)
        fit /= scale
    else:
        y = np.concatenate([np.asarray(multiplier[:3]) / F_s, np.asarray(multiplier[3:]) * L / F_s])
    Z = [2.0 * X[i] + G[i].T @ y for i in range(len(X))]
    dual = max(-_dual_margin(kind, ellip, N[i], mu, gam, Z[i]) for i in range(len(X))) / scale
    comp = max(abs(float(X[i] @ Z[i])) for i in range(len(X))) / (scale * scale)
    cone = max(
        float(-(pc[1] @ X[i]) if pc[0] == "lin" else np.linalg.norm(pc[2] @ X[i]) - pc[1] @ X[i])
        for i in range(len(X))
        for pc in _pieces(kind, ellip, N[i], mu, gam, nv)
    ) / (scale / 2)
    eq = float(np.linalg.norm(sum(G[i] @ X[i] for i in range(len(X))) + w) / max(np.linalg.norm(w), 1e-12))
    return KKT(dual=max(dual, 0.0), complementarity=comp, primal=max(eq, cone, 0.0), fit=fit)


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
    """World-frame 6 x nq Jacobians of the contact points at a posture of the result JSON, by Pinocchio alone.

    Each fingertip's frame Jacobian (LOCAL_WORLD_ALIGNED) is shifted to its contact point, which a
    sphere tip touches its radius away from the frame: ``Jv_c = Jv_f - [p_c - p_f]x Jw``.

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
    T = np.array(posture["base_transform"])
    R, t = T[:3, :3], T[:3, 3]
    out = []
    for i, tip in enumerate(prob["gripper"]["fingertips"]):
        fid = model.getFrameId(tip if isinstance(tip, str) else tip["frame"])
        J = pin.getFrameJacobian(model, data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        Jv, Jw = R @ J[:3], R @ J[3:]
        r = np.array(res_json["contacts"][posture["assignment"][i]]["point"]) - (R @ data.oMf[fid].translation + t)
        out.append(np.vstack([Jv - np.cross(r, Jw.T).T, Jw]))
    return out, names, np.asarray(model.effortLimit, float).copy()


def _solve_scs(prob: cp.Problem) -> None:
    """SCS at the tightest tolerance it certifies (1e-9, else 1e-8, else 1e-7).

    Where SCS certifies none (seen on one relaxed capability program), cvxpy's own model of the
    problem goes to Clarabel: still independent of graspopt's conic rows and scaling.
    """
    for eps in (1e-9, 1e-8, 1e-7):
        prob.solve(solver=cp.SCS, eps_abs=eps, eps_rel=eps, max_iters=200_000, acceleration_lookback=0)
        if prob.status in (cp.OPTIMAL, cp.INFEASIBLE, cp.UNBOUNDED):
            return
    prob.solve(solver=cp.CLARABEL, tol_gap_abs=1e-10, tol_gap_rel=1e-10, tol_feas=1e-10)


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
