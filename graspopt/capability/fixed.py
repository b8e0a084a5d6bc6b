"""Wrench capability at a fixed posture: what a grasp withstands under the hand's joint torque limits.

At a fixed posture, the capability along a direction ``d`` (a force direction,
a unit force acting at the centre of mass ``c``: ``d = [u; c x u]`` about the
object frame's origin, so ``alpha`` is in N; or a 6-D wrench direction,
normalised) is the largest ``alpha`` such that the external wrench
``w0 + alpha d`` is held:

    maximise    alpha
    subject to  sum_i [f_i; p_i x f_i + t_i n_i] + w0 + alpha d = 0
                (f_i, t_i) in the contact model's shrunk cone
                |tau_j| <= tau_max_j,   tau = sum_i J_i^T [f_i; t_i n_i] + tau_s

(``tau_s`` the torques that hold the hand's joint springs at the posture,
:meth:`~graspopt.hands.gripper.Gripper.spring_torques`; zero without springs.)

``w0`` is the problem's own external wrench (its weight and task force), so
``alpha`` is the force the grasp holds on top of the task. With the posture and
contacts fixed this is a second-order cone program; graspopt solves it with
Clarabel (:mod:`graspopt.conic`) and names the binding constraints by their
duals: every torque limit or cone whose dual is non-zero is active, the largest
dual (the largest gain in alpha per unit of relaxation) first.

A joint whose effort is 0 or not finite has no limit (as in stage 2). The
program has no bound on ``alpha``: when nothing limits the direction Clarabel
certifies it unbounded (``status = "unbounded"``, ``alpha = inf``), and when no
multiple of the direction lets the grasp hold ``w0`` it certifies it
infeasible (``status = "infeasible"``, ``alpha = nan``); either way
:attr:`Capability.active` says so in words and nothing is raised.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from typing import Any

import clarabel
import numpy as np
from numpy.typing import NDArray

from ..checks.posture import face_normals, tilted_faces
from ..conic import ConeRows, ConicProgram, ConicSolution, cone_rows, solve_conic
from ..errors import ProblemError
from ..hands.gripper import Gripper
from ..results.capability import Capability
from ..results.contact_set import ContactSet
from ..results.posture import PostureResult
from ..rotations import cross

FloatArray = NDArray[np.float64]

__all__ = ["CapabilitySolver", "capability", "direction_wrench"]

#: an elasticity below this share of the largest is not active (raised to 1e3 x the solve tolerance)
_DUAL_TOL = 1e-7
#: ``active`` of an answer that is not an optimum
UNBOUNDED = "unbounded: no joint torque limit or contact cone limits this direction"
INFEASIBLE = "infeasible: no force along this direction, of either sign, lets the grasp hold w0 within its limits"


def direction_wrench(direction: Any, com_m: Any = None) -> FloatArray:
    """A 6-D wrench direction about the object frame's origin from a 3-D force direction or a 6-D wrench.

    Args:
        direction: a force direction (3), which becomes the unit force ``u`` acting at
            ``com_m``: ``[u; com_m x u]`` (so its multiple is in N); or a wrench (6), normalised.
        com_m: where a force direction acts (the object's centre of mass) [m]; default the origin.

    Raises:
        ProblemError: not 3 or 6 finite numbers, or all zero.
    """
    d = np.asarray(direction, float).ravel()
    if d.shape not in ((3,), (6,)) or not np.all(np.isfinite(d)) or np.linalg.norm(d) == 0:
        raise ProblemError(
            "direction",
            f"a direction is 3 (force) or 6 (wrench) finite numbers, not all zero; got {direction!r}",
            value=direction,
            allowed="3 or 6 finite numbers, not all zero",
        )
    if d.shape == (3,):
        u = d / np.linalg.norm(d)
        return np.concatenate([u, cross(np.zeros(3) if com_m is None else np.asarray(com_m, float), u)])
    return np.asarray(d / np.linalg.norm(d))


def _wrench(w0: Any) -> FloatArray:
    """``w0`` as 6 finite numbers.

    Raises:
        ProblemError: anything else.
    """
    w = np.asarray(w0, float).ravel()
    if w.shape != (6,) or not np.all(np.isfinite(w)):
        message = f"w0 is a wrench [F; M] of 6 finite numbers; got {w0!r}"
        raise ProblemError("w0", message, value=w0, allowed="6 finite numbers")
    return w


@dataclass(frozen=True)
class _Layout:
    """The capability program's rows: 6 of equilibrium, ``+-tau_j / tau_max_j <= 1`` per limited joint, the cones."""

    limited: NDArray[np.intp]  # indices of the joints with a limit
    cones: ConeRows
    torque_map: FloatArray  # nq x (n n_vars): tau [N m] per unit contact variable [N, N m]
    F_s: float  # the force scale of the variables y = x / F_s [N]

    @property
    def r_tau(self) -> int:
        return 6


def _force_scale(jacobians: list[FloatArray], tau_max: FloatArray, w0: FloatArray) -> float:
    """A force of the size the limits allow: the largest effort over the largest lever arm, else ``|w0|``."""
    if tau_max.size:
        lever = max(float(np.abs(np.concatenate([J[:3] for J in jacobians], axis=1)).max()), 1e-6)
        return float(np.max(tau_max)) / lever
    return max(float(np.linalg.norm(w0[:3])), 1.0)


def _program(
    contacts: ContactSet,
    jacobians: list[FloatArray],
    tau_max: FloatArray,
    w0: FloatArray,
    d: FloatArray,
    tau_min: FloatArray | None = None,
    one_way: list[FloatArray] | None = None,
    one_way_Nm: FloatArray | None = None,
) -> tuple[ConicProgram, _Layout]:
    """The SOCP in scaled variables ``[y, a] = [x, alpha] / F_s``; maximise ``a``.

    The torques within ``[tau_min, tau_max]`` on the limited joints (``tau_min`` None: ``-tau_max``), and with
    ``one_way`` (per contact, k x 6: each one-way coupling's signed own-torque row) every ``sign tau_own >= 0``,
    ``one_way_Nm`` (k,) the signed own torques at zero force (the springs').
    """
    model, n = contacts.model, contacts.n_contacts
    B = np.concatenate(list(model.wrench_basis(contacts.points_m, contacts.normals)), axis=1)  # 6 x n nv
    # joint torques of the contact variables: tau = sum_i J_i^T [f_i; t_i n_i] (the wrench at the fingertip)
    local = model.wrench_basis(np.zeros_like(contacts.points_m), contacts.normals)  # n x 6 x nv
    torque_map = np.concatenate([jacobians[i].T @ local[i] for i in range(n)], axis=1)
    if tau_min is None:  # symmetric limits, 0 or inf no limit: the range [-tau_max, tau_max]
        tau_max = np.where(np.isfinite(tau_max) & (tau_max > 0), tau_max, np.inf)
        tau_min = -tau_max
    # each side finite (a side may be 0 or cross it: a servo at its range's end); rows of unit size
    tau_min = np.asarray(tau_min, float)
    limited = np.flatnonzero(np.isfinite(tau_max) & np.isfinite(tau_min))
    size = np.maximum(np.maximum(np.abs(tau_max[limited]), np.abs(tau_min[limited])), 1e-12)
    upper, lower = tau_max[limited] / size, -tau_min[limited] / size
    F_s = _force_scale(jacobians, size, w0)
    T = torque_map[limited] / size[:, None] * F_s  # rows: tau_j / size_j per unit y
    cones = cone_rows(model, contacts.normals)
    pad = np.zeros((len(T), 1))
    held, held_b = np.zeros((0, T.shape[1])), np.zeros(0)  # sign tau_own >= 0: -held y <= held_b
    if one_way is not None and len(one_way) and one_way[0].shape[0]:
        held = np.concatenate([one_way[i] @ local[i] for i in range(n)], axis=1)
        at_zero = np.zeros(len(held)) if one_way_Nm is None else np.asarray(one_way_Nm, float)
        size_held = np.maximum(np.maximum(np.abs(held).max(axis=1), np.abs(at_zero) / F_s), 1e-12)
        held = held / size_held[:, None]
        held_b = at_zero / (size_held * F_s)
    A = np.vstack(
        [
            np.column_stack([B, d]),  # B y + a d = -w0 / F_s
            np.hstack([T, pad]),
            np.hstack([-T, pad]),
            np.hstack([-held, np.zeros((len(held), 1))]),
            np.column_stack([cones.A, np.zeros(len(cones.A))]),
        ]
    )
    b = np.concatenate([-w0 / F_s, upper, lower, held_b, np.zeros(len(cones.A))])
    kinds = [clarabel.ZeroConeT(6), clarabel.NonnegativeConeT(2 * len(T) + len(held)), *cones.cones]
    q = np.zeros(A.shape[1])
    q[-1] = -1.0
    return ConicProgram(None, q, A, b, kinds), _Layout(limited, cones, torque_map, F_s)


def capability(
    contacts: ContactSet,
    jacobians: list[FloatArray],
    tau_max_Nm: FloatArray,
    joint_names: list[str] | tuple[str, ...],
    w0: Any,
    direction: Any,
    com_m: Any = None,
    tau_min_Nm: FloatArray | None = None,
    one_way: list[FloatArray] | None = None,
    one_way_Nm: FloatArray | None = None,
) -> Capability:
    """The largest ``alpha`` held along ``direction`` on top of ``w0`` (see the module docstring).

    Args:
        contacts: the contacts (their forces are not used: the program chooses them).
        jacobians: per contact, the 6 x nq Jacobian of the fingertip touching it (zeros if none).
        tau_max_Nm: (nq,) joint torque limits (0 or inf: no limit).
        joint_names: names of the nq joints.
        w0: the wrench that acts besides the one being maximised.
        direction: 3-D force direction or 6-D wrench direction (:func:`direction_wrench`).
        com_m: where a force direction acts: the object's centre of mass [m] (default the origin).
        tau_min_Nm: (nq,) the least torques of the limited joints (None: ``-tau_max_Nm``; a position servo
            near the end of its range holds less one way, :meth:`~graspopt.hands.gripper.Gripper.torque_range_at`).
        one_way: per contact, ``(k, 6)`` the signed rows of each one-way coupling's own torque in the fingertip's
            wrench (:meth:`~graspopt.hands.gripper.Gripper.pin_one_way_rows`): each must stay >= 0.
        one_way_Nm: (k,) those signed own torques at zero force (the springs',
            :meth:`~graspopt.hands.gripper.Gripper.one_way_spring_Nm`; None: zero).

    Raises:
        ProblemError: ``direction`` or ``w0`` is not a valid wrench.
    """
    t0 = time.perf_counter()
    d, w = direction_wrench(direction, com_m), _wrench(w0)
    tau_max = np.asarray(tau_max_Nm, float)
    prog, layout = _program(contacts, jacobians, tau_max, w, d, tau_min_Nm, one_way, one_way_Nm)
    sol = solve_conic(prog)
    names = tuple(joint_names)
    if not sol.solved:
        alpha, status, active = _unsolved(sol)
        n, t = contacts.n_contacts, time.perf_counter() - t0
        return Capability(
            d, w, alpha, active, np.zeros((n, 3)), np.zeros(n), names, np.zeros(len(names)), status, sol.status, t
        )
    model, F_s = contacts.model, layout.F_s
    x = sol.x[:-1] * F_s
    forces, torsions = model.split(x.reshape(contacts.n_contacts, model.n_vars), contacts.normals)
    return Capability(
        d, w, float(sol.x[-1]) * F_s, _active(sol, layout, names), forces, torsions, names,
        layout.torque_map @ x, "success", sol.status, time.perf_counter() - t0,
    )  # fmt: skip


def _unsolved(sol: ConicSolution) -> tuple[float, str, list[str]]:
    """``(alpha, status, active)`` of a program Clarabel did not solve to an optimum."""
    if sol.dual_infeasible:
        return math.inf, "unbounded", [UNBOUNDED]
    if sol.primal_infeasible:
        return math.nan, "infeasible", [INFEASIBLE]
    return math.nan, "failed", [f"failed: Clarabel stopped with {sol.status}"]


def _active(sol: ConicSolution, layout: _Layout, joint_names: tuple[str, ...]) -> list[str]:
    """The limits with a non-zero dual, ranked by the elasticity of alpha to each.

    A limit's elasticity is the gain in alpha per relative relaxation of it (its
    dual times its size): ``z_j`` for a torque row ``|tau_j| / tau_max_j <= 1``,
    ``z_0 s_0`` for a friction cone (``s_0 = mu f_n``) and the pair's dual sum
    times ``gamma f_n`` for a torsion limit. A contact whose cone is at its apex
    (normal force 0) at a non-zero dual (it would have to pull) is listed after them.
    """
    z, slack, m = sol.z, sol.s, len(layout.limited)
    r = layout.r_tau
    items = [(float(max(z[r + k], z[r + m + k])), f"joint {joint_names[j]}") for k, j in enumerate(layout.limited)]
    apex: list[tuple[float, str]] = []
    row = r + 2 * m
    s_max = max(1.0, float(np.abs(slack).max(initial=0.0)))
    for (i, what), cone in zip(layout.cones.owner, layout.cones.cones, strict=True):
        dim = int(cone.dim)
        zc, sc = z[row : row + dim], slack[row : row + dim]
        row += dim
        if what == "torsion":
            items.append((float(zc.sum() * sc.sum() / 2), f"torsion limit of contact {i}"))
        elif sc[0] <= 1e-7 * s_max:
            apex.append((float(np.linalg.norm(zc)), f"contact {i} loses contact (normal force 0)"))
        elif dim > 1:
            items.append((float(zc[0] * sc[0]), f"cone of contact {i}"))
    top = max((v for v, _ in items + apex), default=0.0)
    floor = max(_DUAL_TOL, 1e3 * sol.tol) * top
    ranked = [name for v, name in sorted(items, key=lambda t: -t[0]) if v > floor]
    return ranked + [name for v, name in sorted(apex, key=lambda t: -t[0]) if v > floor]


class CapabilitySolver:
    """Capability of grasps at their postures (URDF effort limits)."""

    def at_posture(
        self,
        gripper: Gripper,
        contacts: ContactSet,
        posture: PostureResult,
        w0: FloatArray,
        direction: Any,
        com_m: Any = None,
    ) -> Capability:
        """The capability of a contact set held at a stage-2 posture (a force direction acting at ``com_m``).

        A fingertip's face pressed tilted on an edge of the object takes its cone about the face's own normal
        (:func:`~graspopt.checks.posture.face_normals`): the contact's normal there.
        """
        order = list(posture.assignment)
        cone = face_normals(gripper, posture.base_transform, posture.q, contacts.normals[order])
        if tilted_faces(cone, contacts.normals[order]):
            normals = contacts.normals.copy()
            normals[order] = cone
            contacts = replace(contacts, normals=normals)
        Js = gripper.pin_jacobians(posture.base_transform, posture.q, contacts.points_m[posture.assignment])
        by_contact: list[FloatArray] = [np.zeros((6, gripper.nq))] * contacts.n_contacts
        for tip, k in enumerate(posture.assignment):
            by_contact[k] = Js[tip]
        lower, upper = gripper.torque_range_at(posture.q)
        springs = gripper.spring_torques(posture.q)  # the contacts' torques may use what the springs leave
        one_way = None
        if gripper.one_way:
            rows = gripper.pin_one_way_rows(posture.base_transform, posture.q, contacts.points_m[posture.assignment])
            one_way = [np.zeros((len(gripper.one_way), 6))] * contacts.n_contacts
            for tip, k in enumerate(posture.assignment):
                one_way[k] = rows[tip]
        cap = capability(contacts, by_contact, upper - springs, gripper.joint_names, w0, direction, com_m,
                         lower - springs, one_way, gripper.one_way_spring_Nm(posture.q))  # fmt: skip
        cap.tau_Nm = cap.tau_Nm + springs
        return cap

    def profile(
        self,
        gripper: Gripper,
        contacts: ContactSet,
        posture: PostureResult,
        w0: FloatArray,
        plane: tuple[Any, Any] = ((0.0, 1.0, 0.0), (0.0, 0.0, 1.0)),
        n: int = 72,
        com_m: Any = None,
    ) -> tuple[FloatArray, FloatArray, list[str]]:
        """Capability over force directions ``cos(a) e1 + sin(a) e2`` in a plane, acting at ``com_m``.

        Returns:
            ``(angles [rad], alpha [N], limiting)`` over ``n`` directions.
        """
        e1, e2 = np.asarray(plane[0], float), np.asarray(plane[1], float)
        angles = np.linspace(0.0, 2 * math.pi, n, endpoint=False)
        alphas, limits = [], []
        for a in angles:
            cap = self.at_posture(gripper, contacts, posture, w0, math.cos(a) * e1 + math.sin(a) * e2, com_m)
            alphas.append(cap.alpha if cap.status == "success" else float("nan"))
            limits.append(cap.limiting)
        return angles, np.array(alphas), limits
