"""Wrench capability at a fixed posture: what a grasp withstands under the hand's joint torque limits.

At a fixed posture, the capability along a direction ``d`` (a force direction,
or a 6-D wrench direction, normalised) is the largest ``alpha`` such that the
external wrench ``w0 + alpha d`` is held:

    maximise    alpha
    subject to  sum_i [f_i; p_i x f_i + t_i n_i] + w0 + alpha d = 0
                (f_i, t_i) in the contact model's shrunk cone
                |tau_j| <= tau_max_j,   tau = sum_i J_i^T [f_i; t_i n_i]

``w0`` is the problem's own external wrench (its weight and task force), so
``alpha`` is the force the grasp holds on top of the task. With the posture and
contacts fixed this is a second-order cone program; graspopt solves it with
Clarabel (:mod:`graspopt.conic`) and names the binding constraints by their
duals: every torque limit or cone whose dual is non-zero is active, the largest
dual (the largest gain in alpha per unit of relaxation) first.
"""

from __future__ import annotations

import math
import time
from typing import Any

import clarabel
import numpy as np
from numpy.typing import NDArray

from ..conic import ConeRows, ConicProgram, cone_rows, solve_conic
from ..errors import ProblemError
from ..results.capability import Capability
from ..results.contact_set import ContactSet
from ..results.posture import PostureResult
from ..stage2.gripper import Gripper

FloatArray = NDArray[np.float64]

__all__ = ["ALPHA_BOUND", "CapabilitySolver", "capability", "direction_wrench"]

#: largest |alpha| searched, in units of the torque-derived force scale
ALPHA_BOUND = 1e3
#: a dual below this (relative to the largest) is not active
_DUAL_TOL = 1e-7


def direction_wrench(direction: Any) -> FloatArray:
    """A unit 6-D wrench direction from a 3-D force direction or a 6-D wrench.

    Raises:
        ProblemError: not 3 or 6 finite numbers, or all zero.
    """
    d = np.asarray(direction, float).ravel()
    if d.shape not in ((3,), (6,)) or not np.all(np.isfinite(d)) or np.linalg.norm(d) == 0:
        raise ProblemError(
            "direction", f"a direction is 3 (force) or 6 (wrench) finite numbers, not all zero; got {direction!r}"
        )
    if d.shape == (3,):
        d = np.concatenate([d, np.zeros(3)])
    return np.asarray(d / np.linalg.norm(d))


def _program(
    contacts: ContactSet, jacobians: list[FloatArray], tau_max: FloatArray, w0: FloatArray, d: FloatArray, F_s: float
) -> tuple[ConicProgram, ConeRows, int, FloatArray]:
    """The SOCP in scaled variables ``y = x / F_s``, ``a = alpha / F_s``; returns it and its row layout."""
    model, n = contacts.model, contacts.n_contacts
    nv = model.n_vars
    B = np.concatenate(list(model.wrench_basis(contacts.points_m, contacts.normals)), axis=1)  # 6 x n nv
    # joint torques of the contact variables: tau = sum_i J_i^T [f_i; t_i n_i] (the wrench at the fingertip)
    local = model.wrench_basis(np.zeros_like(contacts.points_m), contacts.normals)  # n x 6 x nv
    T = np.concatenate([jacobians[i].T @ local[i] for i in range(n)], axis=1)
    T = T / tau_max[:, None] * F_s  # rows: tau_j / tau_max_j per unit y
    cones = cone_rows(model, contacts.normals)
    nx = n * nv + 1
    eq = np.column_stack([B, d])  # B y + a d = -w0 / F_s
    A = np.vstack(
        [
            eq,
            np.column_stack([T, np.zeros(len(T))]),
            np.column_stack([-T, np.zeros(len(T))]),
            np.column_stack([cones.A, np.zeros(len(cones.A))]),
            np.eye(1, nx, nx - 1),
            -np.eye(1, nx, nx - 1),
        ]
    )
    b = np.concatenate([-w0 / F_s, np.ones(2 * len(T)), np.zeros(len(cones.A)), [ALPHA_BOUND, ALPHA_BOUND]])
    kinds = [clarabel.ZeroConeT(6), clarabel.NonnegativeConeT(2 * len(T)), *cones.cones, clarabel.NonnegativeConeT(2)]
    q = np.zeros(nx)
    q[-1] = -1.0
    return ConicProgram(None, q, A, b, kinds), cones, 6, T


def capability(
    contacts: ContactSet,
    jacobians: list[FloatArray],
    tau_max_Nm: FloatArray,
    joint_names: list[str] | tuple[str, ...],
    w0: FloatArray,
    direction: Any,
) -> Capability:
    """The largest ``alpha`` held along ``direction`` on top of ``w0`` (see the module docstring).

    Args:
        contacts: the contacts (their forces are not used: the program chooses them).
        jacobians: per contact, the 6 x nq Jacobian of the fingertip touching it (zeros if none).
        tau_max_Nm: (nq,) joint torque limits.
        joint_names: names of the nq joints.
        w0: the wrench that acts besides the one being maximised.
        direction: 3-D force direction or 6-D wrench direction.
    """
    t0 = time.perf_counter()
    d = direction_wrench(direction)
    model, n, nq = contacts.model, contacts.n_contacts, len(tau_max_Nm)
    lever = max(float(np.abs(np.concatenate([J[:3] for J in jacobians], axis=1)).max()), 1e-6)
    F_s = float(np.max(tau_max_Nm)) / lever
    prog, cones, r_tau, T = _program(contacts, jacobians, np.asarray(tau_max_Nm, float), w0, d, F_s)
    sol = solve_conic(prog)
    w0 = np.asarray(w0, float)
    if not sol.solved:
        status = "infeasible" if "Infeasible" in sol.status else "failed"
        nan = float("nan")
        return Capability(
            d, w0, nan, [], np.zeros((n, 3)), np.zeros(n), tuple(joint_names), np.zeros(nq), status, sol.status,
            time.perf_counter() - t0,
        )
    y, alpha = sol.x[:-1], float(sol.x[-1]) * F_s
    forces, torsions = model.split(y.reshape(n, model.n_vars) * F_s, contacts.normals)
    tau = (T @ y) * np.asarray(tau_max_Nm, float)
    active = _active(sol.z, sol.s, r_tau, cones, joint_names)
    if abs(alpha) >= ALPHA_BOUND * F_s * (1 - 1e-6):
        active.insert(0, "no joint or cone limits this direction within the search bound")
    return Capability(
        d, w0, alpha, active, forces, torsions, tuple(joint_names), tau, "success", sol.status, time.perf_counter() - t0
    )


def _active(
    z: FloatArray,
    slack: FloatArray,
    r_tau: int,
    cones: ConeRows,
    joint_names: list[str] | tuple[str, ...],
) -> list[str]:
    """The limits with a non-zero dual, ranked by the elasticity of alpha to each.

    A limit's elasticity is the gain in alpha per relative relaxation of it (its
    dual times its size): ``z_j`` for a torque row ``|tau_j| / tau_max_j <= 1``,
    ``z_0 s_0`` for a friction cone (``s_0 = mu f_n``) and the pair's dual sum
    times ``gamma f_n`` for a torsion limit. A contact whose normal force is zero
    at a non-zero dual (it would have to pull) is listed after them.
    """
    nq = len(joint_names)
    items: list[tuple[float, str]] = []
    for j in range(nq):
        items.append((float(max(z[r_tau + j], z[r_tau + nq + j])), f"joint {joint_names[j]}"))
    lost: list[str] = []
    row = r_tau + 2 * nq
    for (i, what), cone in zip(cones.owner, cones.cones, strict=True):
        dim = int(cone.dim)
        zc, sc = z[row : row + dim], slack[row : row + dim]
        row += dim
        if what == "torsion":
            items.append((float(zc.sum() * sc.sum() / 2), f"torsion limit of contact {i}"))
            continue
        if float(np.linalg.norm(zc)) > 1e-9 and sc[0] <= 1e-9 * max(1.0, float(np.abs(slack).max())):
            lost.append(f"contact {i} loses contact (normal force 0)")
        elif dim > 1:
            items.append((float(zc[0] * sc[0]), f"cone of contact {i}"))
    top = max((v for v, _ in items), default=0.0)
    ranked = [name for v, name in sorted(items, key=lambda t: -t[0]) if v > max(_DUAL_TOL * top, 1e-12)]
    return ranked + lost


class CapabilitySolver:
    """Capability of grasps at their postures (URDF effort limits)."""

    def at_posture(
        self, gripper: Gripper, contacts: ContactSet, posture: PostureResult, w0: FloatArray, direction: Any
    ) -> Capability:
        """The capability of a contact set held at a stage-2 posture."""
        Js = gripper.pin_jacobians(posture.base_transform, posture.q)
        by_contact: list[FloatArray] = [np.zeros((6, gripper.nq))] * contacts.n_contacts
        for tip, k in enumerate(posture.assignment):
            by_contact[k] = Js[tip]
        return capability(contacts, by_contact, gripper.effort, gripper.joint_names, w0, direction)

    def profile(
        self,
        gripper: Gripper,
        contacts: ContactSet,
        posture: PostureResult,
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
            cap = self.at_posture(gripper, contacts, posture, w0, math.cos(a) * e1 + math.sin(a) * e2)
            alphas.append(cap.alpha if cap.status == "success" else float("nan"))
            limits.append(cap.limiting)
        return angles, np.array(alphas), limits
