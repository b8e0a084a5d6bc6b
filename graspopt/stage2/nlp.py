"""Stage 2's NLP in CasADi: reach the contacts with the least joint torque, within the effort limits.

Variables: the base pose (translation over the hand size G + ZYX Euler angles),
the joint angles and the fingertips' slides (:attr:`~graspopt.hands.gripper.Gripper.slides`):
for each flat pad, where on the pad the contact lies (two in-plane coordinates over
the pad's half sides, in [-1, 1]), for each capsule, where along its segment (one,
over its half length). For a fixed assignment of fingertips to contacts:

    minimise    max_j |tau_j|          tau = sum_i J_i(q, p_i)^T [f_i; m_i]  (J at the contact p_i)
    subject to  fingertip i on its contact             (3 equations each, see below)
                a point's or pad's normal opposite the contact normal
                URDF joint limits
                |tau_j| <= effort_fraction * effort_j  (when torque limits are on)
                every swept sphere of the collision model outside the object
                by the clearance (a fingertip's own spheres in its touch zone excepted)
                a sphere or point tip's contact within its touch cone, fingers apart
                (:mod:`graspopt.stage2.hand_rows`)
                each finger's normalised manipulability >= a floor

"On its contact", by fingertip kind (:mod:`graspopt.model.hand`): a frame or a
declared point at the contact; a sphere tip's centre at ``p + r n``, an
ellipsoid's at ``p + R A^2 R^T n / |A R^T n|`` (``R`` its axes at the posture:
the point of its surface whose outward normal is ``-n``); a pad's
point ``c + a u + b v`` at the contact, with ``|a| <= w / 2``, ``|b| <= h / 2``;
a capsule's segment point ``c + s h u`` (``|s| <= 1``, ``h`` half its length) at
``p + r n``, touching with its side or an end cap: with ``d = u . n``,
``(1 + s) d <= 0`` and ``(1 - s) d >= 0``, so that ``d = 0`` on the side and an end
cap's contact faces away from the segment (the complementarity of the segment's
nearest point; the result verifier checks the nearest point itself).
A point's or pad's normal ``n_t`` opposes the contact's outward normal ``n``
through ``u . n = v . n = 0`` (its in-plane axes) and ``n_t . n <= 0``: two
equations, not three, so that the constraint Jacobian keeps full rank. A declared
point with a normal cone (:attr:`~graspopt.hands.gripper.Gripper.tip_cones_rad`:
by default on a finger of fewer than 3 joints, which could not meet two
equations more per contact) has the one row ``n_t . n <= -cos(cone)`` instead.

On a mesh IPOPT takes a limited-memory (L-BFGS) Hessian: the exact one, over
every pair of the hand's spheres and the mesh's cover spheres, took 80 % of each
iteration and most of the build, while the quasi-Newton iterations reach the same
verified postures in about as many iterations (``benchmarks/wild.py``).

A hand with more than :data:`PER_LINK_ABOVE` collision spheres gets one
clearance row per link, the soft minimum of its spheres' margins (never above
the least one): IPOPT's iterations cost what its rows do.

``objective = "sum_squares"`` minimises ``sum_j tau_j^2`` instead; the default
breaks ties between postures of equal largest torque by a 1e-3-weighted sum of
squares. Torques are divided by ``F * G`` (largest contact force times the hand
size) and lengths by ``G``. Built once per (gripper, object kind, objective),
parametric in the contacts, their normals and wrenches, the object size, the
clearance, the manipulability floor and the torque limits (a joint without a
limit, or with limits off, gets ``1 / limit = 0``: its row is always satisfied).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from ..compiled import compiled
from ..errors import GripperError
from ..hands.gripper import Gripper, torque_limits_Nm
from ..hands.kinematics import zyx_pose
from ..model.contact import ContactModel
from ..model.environment import ENV_PARAMS, Environment
from ..model.options import PostureOptions
from ..multistart import IpoptSolver, StallRule
from ..objects.shapes import Shape
from ..objects.symbolic import soft_min, symbolic
from .hand_rows import finger_rows, inner_face_tips, plane_rows, plane_spheres, touch_rows

FloatArray = NDArray[np.float64]

__all__ = [
    "TRANSLATION_BOUND",
    "PostureProblem",
    "Reach",
    "ServoRows",
    "ellipsoid_offset",
    "inverse_limits",
    "one_way_rows",
    "posture_bounds",
    "reach_constraints",
    "servo_rows",
    "slide_offsets",
    "tendon_rows",
    "torque_limits_Nm",
]

#: weight of the sum of squares that breaks ties in the max-torque objective
TIE_BREAK = 1e-3
#: IPOPT iterations of one stage-2 start (good seeds converge in 10-40)
MAX_ITER = 60
#: a start on a primitive that at its 40th iteration or later has violated a row by over 1e-3 at each of its last
#: eleven iterates is ended (``benchmarks/stalls.py``: no start that converged was that far by then)
STALL = StallRule(after=40, violation=1e-3, window=10)
#: none on a mesh: its quasi-Newton iterates wander far and come back (``benchmarks/stalls.py --meshes``), so its
#: starts run to MESH_MAX_ITER
MESH_STALL: StallRule | None = None
#: IPOPT iterations of one start on a mesh, whose NLP takes a quasi-Newton (L-BFGS) Hessian: its exact one,
#: over the hand's spheres and the mesh's cover spheres, cost 80 % of each iteration and most of the build
MESH_MAX_ITER = 100
#: bound of the base translation in gripper sizes (the object is at the origin)
TRANSLATION_BOUND = 20.0
#: hands with more collision spheres than this get one (soft-min) clearance row per link
PER_LINK_ABOVE = 150
#: the soft minimum's length scale 1 / beta [m]
SOFTMIN_M = 2e-4


def _ipopt_options(shape_cls: type[Shape]) -> dict[str, object]:
    """IPOPT's options of stage 2: exact Hessians on primitives, L-BFGS on meshes (:data:`MESH_MAX_ITER`)."""
    out: dict[str, object] = {"ipopt.max_iter": MAX_ITER, "ipopt.tol": 1e-8, "ipopt.constr_viol_tol": 1e-10}
    if shape_cls.kind == "mesh":
        out.update({"ipopt.hessian_approximation": "limited-memory", "ipopt.max_iter": MESH_MAX_ITER})
    return out


@dataclass
class Reach:
    """Stage 2's constraint expressions (see the module docstring), shared with the coupled problems.

    Attributes:
        tip_err: (3N) fingertip minus target over the gripper size (= 0).
        align: (2 per point or pad without a normal cone) the tip's in-plane axes along the contact normal (= 0).
        facing: (1 per point or pad) the tip's normal along the contact normal (plus ``cos(cone)`` with a
            normal cone), (2 per capsule)
            ``(1 + s) d`` and ``-(1 - s) d`` (<= 0).
        clear: swept-sphere clearance margins over the gripper size (>= 0).
        touch: per touch cone, how far the contact's direction lies inside it, and per coned point the least
            height of its link's hull vertices over the tangent plane (>= 0, a soft minimum:
            :func:`~graspopt.stage2.hand_rows.touch_rows`, :func:`~graspopt.stage2.hand_rows.plane_rows`).
        fingers: per pair of enclosing spheres on different fingers, their gap (>= 0,
            :func:`~graspopt.stage2.hand_rows.finger_rows`).
        manip: each finger's normalised manipulability (>= the floor).
        env: the table's margins and the approach cone's (>= 0, :func:`environment_rows`).
        tendons: per limited tendon over several coordinates (an MJCF hand's), its length above its lower limit
            and below its upper one, over the sum of its coefficients (>= 0, :func:`tendon_rows`).
    """

    tip_err: ca.SX
    align: ca.SX
    facing: ca.SX
    clear: ca.SX
    touch: ca.SX
    fingers: ca.SX
    manip: ca.SX
    env: ca.SX
    tendons: ca.SX

    def constraints(self, floor: ca.SX) -> tuple[ca.SX, FloatArray, FloatArray]:
        """``(g, lbg, ubg)`` of every reach row."""
        eq = self.tip_err.numel() + self.align.numel()
        n_f = self.facing.numel()
        ineq = sum(e.numel() for e in (self.clear, self.touch, self.fingers, self.manip, self.env, self.tendons))
        g = ca.vertcat(
            self.tip_err, self.align, self.facing, self.clear, self.touch, self.fingers, self.manip - floor, self.env,
            self.tendons,
        )  # fmt: skip
        lb = np.concatenate([np.zeros(eq), np.full(n_f, -np.inf), np.zeros(ineq)])
        ub = np.concatenate([np.zeros(eq + n_f), np.full(ineq, np.inf)])
        return g, lb, ub

    def penalty(self, floor: ca.SX) -> ca.SX:
        """The violation of every row, squared and weighted (the DE surrogate's part)."""
        return (
            100.0 * (ca.sumsqr(self.tip_err) + ca.sumsqr(self.align) + ca.sumsqr(ca.fmax(self.facing, 0.0)))
            + 100.0 * ca.sumsqr(ca.fmin(ca.vertcat(self.clear, self.fingers, self.env, self.tendons), 0.0))
            + 10.0 * ca.sumsqr(ca.fmin(self.touch, 0.0))
            + 10.0 * ca.sumsqr(ca.fmin(self.manip - floor, 0.0))
        )


def reach_constraints(
    gripper: Gripper,
    shape_cls: type[Shape],
    base: ca.SX,
    q: ca.SX,
    targets: ca.SX,
    sp: ca.SX,
    L: ca.SX,
    clearance: ca.SX,
    normals: ca.SX | None = None,
    slide: ca.SX | None = None,
    env: ca.SX | None = None,
) -> Reach:
    """Stage 2's constraint expressions, shared with the coupled problems.

    Args:
        gripper: the hand.
        shape_cls: the object's kind.
        base: ``[x, y, z, yaw, pitch, roll]`` in [m] and [rad].
        q: joint angles.
        targets: (3, N) where each fingertip's reference point goes [m]
            (:meth:`~graspopt.hands.gripper.Gripper.tip_targets`: the contact, a
            sphere tip's centre ``p + r n``).
        sp: the object's shape parameters over its characteristic length.
        L: the object's characteristic length [m].
        clearance: the collision spheres' least distance from the object [m].
        normals: (3, N) the contacts' outward normals (needed with points, pads and capsules).
        slide: (one per :attr:`~graspopt.hands.gripper.Gripper.slides`) where on each pad or capsule
            the contact lies, over its half sides (None: at their centres).
        env: the environment's parameters (:meth:`~graspopt.model.environment.Environment.parameters`);
            None: no table, any approach.

    Returns:
        The :class:`Reach` rows.
    """
    G, kin, T = gripper.size_m, gripper.kinematics, zyx_pose(base)
    tips = kin.fk_tips(T, q)
    align, facing = [], []
    if gripper.oriented_tips or gripper.slides:
        if normals is None:
            raise GripperError("stage 2: fingertips with a normal or a slide (points, pads, capsules) need normals")
        nt, uv = kin.tip_normals(T, q), kin.tip_axes(T, q)
        for i in gripper.oriented_tips:
            cone = float(gripper.tip_cones_rad[i])
            if cone > 0:  # within its cone: n_t . n <= -cos(cone), one row
                facing.append(ca.dot(nt[:, i], normals[:, i]) + math.cos(cone))
                continue
            align += [ca.dot(uv[:, 2 * i], normals[:, i]), ca.dot(uv[:, 2 * i + 1], normals[:, i])]
            facing.append(ca.dot(nt[:, i], normals[:, i]))
        cols = [tips[:, i] for i in range(tips.size2())]
        for j, (i, k, half) in enumerate(gripper.slides):
            sj = slide[j] if slide is not None else 0.0
            cols[i] = cols[i] + half * sj * uv[:, 2 * i + k]
            if gripper.fingertips[i].kind == "capsule":  # its side (d = 0) or an end cap facing away
                d = ca.dot(uv[:, 2 * i], normals[:, i])
                facing += [(1 + sj) * d, -(1 - sj) * d]
        tips = ca.horzcat(*cols)
    if gripper.ellipsoid_tips:  # an ellipsoid's centre sits R A^2 R^T n / |A R^T n| out from its contact
        if normals is None:
            raise GripperError("stage 2: ellipsoid fingertips need the contacts' normals")
        R_all, cols = kin.tip_rotations(T, q), [tips[:, i] for i in range(tips.size2())]
        for i in gripper.ellipsoid_tips:
            cols[i] = cols[i] - ellipsoid_offset(R_all[:, 3 * i : 3 * i + 3], gripper.tip_semi_axes[i], normals[:, i])
        tips = ca.horzcat(*cols)
    tip_err = ca.vec(tips - targets) / G
    S = kin.sample_points(T, q)
    return Reach(
        tip_err,
        ca.vertcat(*align),
        ca.vertcat(*facing),
        _clearance_rows(gripper, shape_cls, S, sp, L, clearance, _contact_planes(gripper, targets, normals)),
        _touch(gripper, kin.tip_rotations(T, q), normals, targets, _lowest_of(shape_cls, sp, L)),
        finger_rows(gripper, S),
        kin.manipulability(T, q),
        environment_rows(gripper, T, S, L, env) if env is not None else ca.SX(0, 1),
        tendon_rows(gripper, q),
    )


def face_cone_rows(
    gripper: Gripper, base: ca.SX, q: ca.SX, forces: list[ca.SX], torsions: list[ca.SX], model: ContactModel,
    mu: ca.SX, gam: ca.SX,
) -> ca.SX:  # fmt: skip
    """Per fingertip inside a flat face, its force in the cone about the face's own normal ``n_t`` (>= 0).

    The rows of each of :func:`~graspopt.stage2.hand_rows.inner_face_tips`: ``f . n_t`` and ``mu^2 (f . n_t)^2 -
    |f_t|^2`` (an elliptic soft contact: ``(f . n_t)^2 - |f_t|^2 / mu^2 - t^2 / gam^2``; a decoupled one also
    ``gam f . n_t -+ t``), ``f_t`` the force's part across ``n_t``; none for frictionless contacts.

    Tilted against the object, such a face presses on its edge, where the contact's normal is the face's
    (:func:`graspopt.checks.posture.face_cone_problems` checks the same). ``forces`` and ``torsions`` per
    fingertip, in any consistent scale; ``mu`` and ``gam`` the cone's coefficients in that scale.
    """
    faces = sorted(inner_face_tips(gripper))
    kind = model.effective_kind
    if not faces or kind == "frictionless":  # a frictionless push along the object's normal: untilted or refused
        return ca.SX(0, 1)
    nt = gripper.kinematics.tip_normals(zyx_pose(base), q)
    rows = []
    for i in faces:
        f, n = forces[i], nt[:, i]
        fn = ca.dot(f, n)
        ft2 = ca.sumsqr(f) - fn * fn
        if kind == "soft" and model.limit_surface == "elliptic":
            rows += [fn, fn * fn - ft2 / (mu * mu) - torsions[i] ** 2 / (gam * gam)]
            continue
        rows += [fn, mu * mu * fn * fn - ft2]
        if kind == "soft":  # decoupled: the torsion within gam f_n either way
            rows += [gam * fn - torsions[i], gam * fn + torsions[i]]
    return ca.vertcat(*rows)


def tendon_rows(gripper: Gripper, q: ca.SX) -> ca.SX:
    """Per limited tendon over several coordinates, ``(L - lower) / s`` and ``(upper - L) / s`` (>= 0).

    ``L = C (A q + b)`` its length (:attr:`~graspopt.hands.gripper.Gripper.tendon_matrix`, the couplings'
    :attr:`~graspopt.hands.gripper.Gripper.joint_map`), ``s`` the sum of its coefficients' sizes: the rows in
    radians of its joints.
    """
    if not gripper.tendon_limits:
        return ca.SX(0, 1)
    C, (A, b) = gripper.tendon_matrix, gripper.joint_map
    L = ca.DM(C @ A) @ q + ca.DM(C @ b)
    lo = np.array([t.lower for t in gripper.tendon_limits.values()])
    hi = np.array([t.upper for t in gripper.tendon_limits.values()])
    s = ca.DM(np.maximum(np.abs(C).sum(axis=1), 1e-12))
    return ca.vertcat((L - ca.DM(lo)) / s, (ca.DM(hi) - L) / s)


def ellipsoid_offset(axes: ca.SX, semi_axes_m: FloatArray, normal: ca.SX) -> ca.SX:
    """From an ellipsoid's point of outward normal ``-n`` to its centre, ``R A^2 R^T n / |A R^T n|`` (CasADi).

    :func:`graspopt.hands.gripper.ellipsoid_offset`'s expression: ``axes`` the 3x3 ``R``, ``semi_axes_m`` the
    diagonal of ``A`` [m], ``normal`` the object's outward normal.
    """
    A = ca.DM(np.asarray(semi_axes_m, float))
    local = A * (axes.T @ normal)
    return axes @ (A * local) / ca.sqrt(ca.sumsqr(local))


def _touch(
    gripper: Gripper,
    R_tips: ca.SX,
    normals: ca.SX | None,
    points: ca.SX | None = None,
    lowest: Callable[[ca.SX], ca.SX] | None = None,
) -> ca.SX:
    """The touch-cone rows and the coned points' tangent-plane rows (>= 0; none without normals)."""
    if normals is None:
        return ca.SX(0, 1)
    return ca.vertcat(touch_rows(gripper, R_tips, normals), plane_rows(gripper, R_tips, normals, points, lowest))


def _lowest_of(shape_cls: type[Shape], sp: ca.SX, L: ca.SX) -> Callable[[ca.SX], ca.SX] | None:
    """A world direction ``d`` -> ``min d . x`` over the object [m] (its CasADi map); None where it has none."""
    low = symbolic(shape_cls).lowest
    if low is None:
        return None
    return lambda d: L * low(d, sp)


def environment_rows(gripper: Gripper, T: ca.SX, S: ca.SX, L: ca.SX, env: ca.SX) -> ca.SX:
    """The table's and the approach's rows (>= 0), over the hand size.

    ``env = [n, d / L, a, h, cos, table_on, approach_on]``
    (:meth:`~graspopt.model.environment.Environment.parameters`): every collision sphere above the table
    ``n . s - d - r >= 0`` (a soft minimum per link, as the clearance rows), and the hand's approach axis
    ``(R_base h) . a >= cos``. A row whose flag is 0 is the constant 1.
    """
    G = gripper.size_m
    rows = []
    if S.size2():
        n, d = env[0:3], L * env[3]
        heights = ca.vertcat(*[ca.dot(n, S[:, k]) - d for k in range(S.size2())])
        margins = heights - ca.DM(gripper.kinematics.sample_radii)
        rows.append(env[11] * _per_link(gripper, margins) / G + (1 - env[11]))
    rows.append(env[12] * (ca.dot(T[0:3, 0:3] @ env[7:10], env[4:7]) - env[10]) + (1 - env[12]))
    return ca.vertcat(*rows)


def _per_link(gripper: Gripper, d: ca.SX, samples: list[int] | None = None) -> ca.SX:
    """Per-sphere margins, or their soft minimum per link when there are more than :data:`PER_LINK_ABOVE`.

    ``samples``: which of ``gripper.samples`` the margins ``d`` are of (None: all, in order).
    """
    if d.numel() <= PER_LINK_ABOVE:
        return d
    rows = []
    chosen = range(len(gripper.samples)) if samples is None else samples
    joints = np.array([gripper.samples[k].joint for k in chosen])
    for j in np.unique(joints):
        rows.append(soft_min(d[[int(k) for k in np.flatnonzero(joints == j)]], SOFTMIN_M))
    return ca.vertcat(*rows)


def _contact_planes(gripper: Gripper, targets: ca.SX, normals: ca.SX | None) -> tuple[ca.SX, ca.SX] | None:
    """Each contact's point ``p = target - r n`` and outward normal (3, N): its tangent plane; None without normals."""
    if normals is None:
        return None
    radii = ca.DM(np.asarray(gripper.tip_radii, float)).T
    return targets - ca.repmat(radii, 3, 1) * normals, normals


def _clearance_rows(
    gripper: Gripper,
    shape_cls: type[Shape],
    S: ca.SX,
    sp: ca.SX,
    L: ca.SX,
    clearance: ca.SX,
    planes: tuple[ca.SX, ca.SX] | None = None,
) -> ca.SX:
    """The collision spheres' margins ``(sd - r - clearance) / G``: one row per sphere, or per link (soft-min).

    A hand with more than :data:`PER_LINK_ABOVE` spheres gets one row per link:
    the soft minimum ``m - log(sum_k exp(-beta (d_k - m))) / beta`` of its
    spheres' margins ``d_k`` (``m`` their minimum, ``1 / beta`` =
    :data:`SOFTMIN_M`), never above the least margin, so that the rows are
    conservative; they are far fewer, which is what IPOPT's iterations cost.

    With ``planes`` (each contact's point and outward normal), a sphere carried by
    grasping finger ``i`` reads the larger of the object model's distance and its
    height above contact ``i``'s tangent plane. Both are lower bounds on the true
    distance of a convex object, so the row stays conservative there, and near its
    own contact the finger sees the surface itself rather than a mesh's sphere model,
    which stands out of the surface by millimetres (a flat pad could never touch).
    On a non-convex object the plane may hide another part of it: the re-check by
    coal on the real geometry still rejects any posture that enters it.
    """
    kin, G = gripper.kinematics, gripper.size_m
    ns = S.size2()
    if not ns:
        return ca.SX(0, 1)
    sdf = symbolic(shape_cls).signed_distance
    held = plane_spheres(gripper)  # a coned point's link near it: the tangent-plane rows hold it
    kept = [k for k in range(ns) if k not in held]
    if not kept:
        return ca.SX(0, 1)
    dist = []
    for k in kept:
        d = L * sdf(S[:, k] / L, sp)
        finger = gripper.samples[k].finger
        if planes is not None and finger is not None:
            P, nrm = planes
            d = ca.fmax(d, ca.dot(nrm[:, finger], S[:, k] - P[:, finger]))
        dist.append(d)
    d = ca.vertcat(*dist) - ca.DM(np.asarray(kin.sample_radii, float)[kept]) - clearance
    return _per_link(gripper, d, kept) / G


def slide_offsets(gripper: Gripper, base: ca.SX, q: ca.SX, points: ca.SX) -> ca.SX:
    """(one per slide) where the contacts ``points`` (3, N) project on the pads and capsules, clipped to [-1, 1]."""
    if not gripper.slides:
        return ca.SX(0, 1)
    kin, T = gripper.kinematics, zyx_pose(base)
    tips, uv = kin.fk_tips(T, q), kin.tip_axes(T, q)
    out = [ca.dot(points[:, i] - tips[:, i], uv[:, 2 * i + k]) / half for i, k, half in gripper.slides]
    return ca.fmin(ca.fmax(ca.vertcat(*out), -1.0), 1.0)


@dataclass
class ServoRows:
    """Rows ``lower <= g <= upper``: each servo's setpoint ``q + tau / K`` within its control range [rad] ([m])."""

    g: ca.SX
    lower: FloatArray
    upper: FloatArray

    def penalty(self) -> ca.SX:
        """The rows' violation, squared and weighted (the DE surrogate's part)."""
        lo, hi = ca.DM(self.lower), ca.DM(self.upper)
        return 10.0 * ca.sumsqr(ca.fmax(lo - self.g, 0.0) + ca.fmax(self.g - hi, 0.0))


def servo_rows(gripper: Gripper, q: ca.SX, tau_Nm: ca.SX) -> ServoRows:
    """The setpoint rows of the joints whose position servo has a control range (:attr:`Gripper.servo_range`).

    An MJCF hand's servo reaches only the setpoints its control range allows
    (:func:`graspopt.checks.posture.servo_problems` checks the same).
    """
    if gripper.stiffness is None:
        return ServoRows(ca.SX(0, 1), np.zeros(0), np.zeros(0))
    ranged = [j for j in range(gripper.nq) if np.isfinite(gripper.servo_range[j]).all()]
    ranged = [j for j in ranged if np.isfinite(gripper.stiffness[j]) and gripper.stiffness[j] > 0]
    g = ca.vertcat(*[q[j] + tau_Nm[j] / float(gripper.stiffness[j]) for j in ranged]) if ranged else ca.SX(0, 1)
    return ServoRows(g, gripper.servo_range[ranged, 0].copy(), gripper.servo_range[ranged, 1].copy())


def one_way_rows(gripper: Gripper, base: ca.SX, q: ca.SX, W: ca.SX, P: ca.SX) -> ca.SX:
    """Per one-way coupling (:attr:`~graspopt.hands.gripper.Gripper.one_way`), ``sign * tau_own`` (>= 0) [N m].

    A tendon that holds its joint at one end of its play carries torque on it one way only: the joint's own
    torque from the wrenches ``W`` at the points ``P`` must have that sign.
    """
    if not gripper.one_way:
        return ca.SX(0, 1)
    signs = ca.DM([float(s) for s in gripper.one_way.values()])
    return signs * gripper.kinematics.one_way_torques_at(zyx_pose(base), q, W, P)


def inverse_limits(gripper: Gripper, options: PostureOptions) -> FloatArray:
    """``1 / torque_limits_Nm`` per joint [1/(N m)], the NLP's parameter: 0 where there is no limit to enforce."""
    return 1.0 / torque_limits_Nm(gripper, options)


def posture_bounds(gripper: Gripper) -> tuple[FloatArray, FloatArray]:
    """Bounds of ``[t / G, yaw, pitch, roll, q, slide]``."""
    m = len(gripper.slides)
    lo = np.concatenate([[-TRANSLATION_BOUND] * 3, [-2 * math.pi, -math.pi / 2, -2 * math.pi], gripper.lower])
    hi = np.concatenate([[TRANSLATION_BOUND] * 3, [2 * math.pi, math.pi / 2, 2 * math.pi], gripper.upper])
    return np.concatenate([lo, -np.ones(m)]), np.concatenate([hi, np.ones(m)])


class PostureProblem:
    """The stage-2 NLP of one (gripper, object kind, objective), built once.

    Variables ``x = [t / G, yaw, pitch, roll, q, slide, s]`` (``slide``: two per flat
    pad, one per capsule, ``s``: the epigraph variable of ``max_torque``); parameters from
    :meth:`parameters`.
    """

    def __init__(self, gripper: Gripper, shape_cls: type[Shape], n_shape_par: int, objective: str) -> None:
        self.gripper, self.objective = gripper, objective
        n, nq = len(gripper.tip_ids), gripper.nq
        self.n, self.nq, self.G = n, nq, gripper.size_m
        self.n_slide = len(gripper.slides)
        xb, q, slide = ca.SX.sym("xb", 6), ca.SX.sym("q", nq), ca.SX.sym("slide", self.n_slide)
        s = ca.SX.sym("s", 1 if objective == "max_torque" else 0)
        targets, W, sp = ca.SX.sym("targets", 3, n), ca.SX.sym("W", 6, n), ca.SX.sym("sp", n_shape_par)
        P, nrm = ca.SX.sym("P", 3, n), ca.SX.sym("nrm", 3, n)  # the contact points (where the forces act), normals
        L, clearance, floor, tau_s = ca.SX.sym("L"), ca.SX.sym("clear"), ca.SX.sym("floor"), ca.SX.sym("tau_s")
        inv_lim, env = ca.SX.sym("inv_lim", nq), ca.SX.sym("env", ENV_PARAMS)
        base = ca.vertcat(self.G * xb[0:3], xb[3:6])
        reach = reach_constraints(gripper, shape_cls, base, q, targets, sp, L, clearance, nrm, slide, env)
        tau = gripper.kinematics.torques_at(zyx_pose(base), q, W, P) / tau_s
        use = tau * tau_s * inv_lim  # |tau_j| / limit_j
        held = one_way_rows(gripper, base, q, W, P) / tau_s  # >= 0: what each one-way coupling carries
        servo = servo_rows(gripper, q, tau * tau_s)
        g_r, lb_r, ub_r = reach.constraints(floor)
        g = [g_r, use, held, servo.g]
        lb = [lb_r, -np.ones(nq), np.zeros(held.numel()), servo.lower]
        ub = [ub_r, np.ones(nq), np.full(held.numel(), np.inf), servo.upper]
        if objective == "max_torque":
            f = s[0] + TIE_BREAK * ca.sumsqr(tau)
            g += [s - tau, s + tau]
            lb += [np.zeros(nq), np.zeros(nq)]
            ub += [np.full(nq, np.inf), np.full(nq, np.inf)]
        else:
            f = ca.sumsqr(tau)
        x = ca.vertcat(xb, q, slide, s)
        p = ca.vertcat(ca.vec(targets), ca.vec(W), sp, L, clearance, floor, tau_s, inv_lim, ca.vec(P), ca.vec(nrm), env)
        self.nx = x.numel()
        self.solver = IpoptSolver(
            f"stage2_{gripper.name}_{shape_cls.kind}",
            x,
            p,
            f,
            ca.vertcat(*g),
            np.concatenate(lb),
            np.concatenate(ub),
            _ipopt_options(shape_cls),
            MESH_STALL if shape_cls.kind == "mesh" else STALL,
        )
        # the penalty surrogate for DE, on the same functions (the contact at the pad's or capsule's centre)
        pen = reach.penalty(floor)
        if self.n_slide:
            pen = ca.substitute(pen, slide, ca.DM.zeros(self.n_slide))
        pen += 10.0 * ca.sumsqr(ca.fmax(ca.fabs(use) - 1.0, 0.0)) + ca.mmax(ca.fabs(tau))
        pen += 10.0 * ca.sumsqr(ca.fmin(held, 0.0)) + servo.penalty()
        #: DE's surrogate, compiled in the background where a C compiler is (:mod:`graspopt.compiled`)
        self._surrogate = compiled(ca.Function("stage2_surrogate", [xb, q, p], [pen]))
        self._surrogate_maps: dict[tuple[int, bool], ca.Function] = {}
        self._tau = ca.Function("tau", [xb, q, p], [tau])
        self._slide = ca.Function("slide_start", [xb, q, p], [slide_offsets(gripper, base, q, P)])
        lo, hi = posture_bounds(gripper)
        self.lbx = np.concatenate([lo, [0.0] * s.numel()])
        self.ubx = np.concatenate([hi, [np.inf] * s.numel()])
        self.build_time = self.solver.build_time

    @property
    def compiled(self) -> bool:
        """Whether DE's surrogate runs as compiled code now (its library built: :mod:`graspopt.compiled`)."""
        return self._surrogate.is_compiled

    def parameters(
        self,
        shape: Shape,
        targets_m: FloatArray,
        wrenches: FloatArray,
        options: PostureOptions,
        points_m: FloatArray,
        normals: FloatArray | None = None,
        environment: Environment | None = None,
    ) -> FloatArray:
        """Parameters, in fingertip order.

        Args:
            shape: the object.
            targets_m: (N, 3) where each fingertip's reference point goes [m].
            wrenches: (N, 6) the contact wrenches [N, N m].
            options: stage 2's options.
            points_m: (N, 3) the contacts, where the forces act [m].
            normals: (N, 3) the contacts' outward normals (default: the object's at ``points_m``).
            environment: a table and an approach cone (default: none).
        """
        if normals is None:  # the contacts lie on the object: its normals there
            normals = shape.normals(points_m, shape.patch_of(points_m))
        F = max(float(np.abs(wrenches[:, :3]).max()), float(np.abs(wrenches[:, 3:]).max()) / self.G, 1e-9)
        return np.concatenate(
            [
                targets_m.ravel(),
                wrenches.ravel(),
                shape.unit_params_near(points_m),
                [shape.characteristic_length, options.clearance_m, options.manipulability_floor, F * self.G],
                inverse_limits(self.gripper, options),
                points_m.ravel(),
                np.asarray(normals, float).ravel(),
                (environment or Environment()).parameters(shape.characteristic_length),
            ]
        )

    def start_vector(self, x0: FloatArray, p: FloatArray) -> FloatArray:
        """A start ``[t/G, yaw, pitch, roll, q]`` completed with the slides and the epigraph variable.

        A slide's start is where the contact projects on its pad or capsule at ``x0`` (within it).
        """
        x0 = np.asarray(x0, float)
        k = 6 + self.nq
        if len(x0) == k and self.n_slide:
            x0 = np.concatenate([x0, np.asarray(self._slide(x0[:6], x0[6:k], p)).ravel()])
        if self.objective != "max_torque":
            return x0
        tau0 = np.asarray(self._tau(x0[:6], x0[6:k], p)).ravel()
        return np.concatenate([x0, [np.abs(tau0).max()]])

    def surrogate(self, members: FloatArray, p: FloatArray) -> FloatArray:
        """Penalty cost of DE members (M, 6 + nq) given in bound coordinates."""
        m, fn = len(members), self._surrogate.function  # compiled once its library is ready: the same values
        key = (m, fn is self._surrogate.interpreted)
        if key not in self._surrogate_maps:
            self._surrogate_maps[key] = fn.map(m)
        out = self._surrogate_maps[key](members[:, :6].T, members[:, 6 : 6 + self.nq].T, np.tile(p[:, None], (1, m)))
        return np.asarray(out).ravel()
