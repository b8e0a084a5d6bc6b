"""The hand's kinematics as CasADi functions, built once from its Pinocchio model.

As in adam, every function takes the base as a 4x4 ``world_T_base`` (a CasADi
SX/MX or a number) and the joint vector ``q``; how the base is parametrised is
the caller's choice (stage 2 uses a translation and ZYX Euler angles,
:func:`zyx_pose`). The functions are built from the model's joint placements,
joint types and axes and frames, and are tested against Pinocchio's
``framesForwardKinematics`` / ``computeFrameJacobian`` at random configurations.
Coupled (mimic) joints move with their actuator, ``q_j = multiplier * q[c] + offset``,
and their Jacobian columns add to the actuator's: torques are actuator torques.

* ``fk_tips(world_T_base, q) -> (3, N)`` (also ``tip_centres``) the fingertips'
  reference points in the world: a frame's origin, a sphere tip's centre (to be
  put at ``contact + radius * n``), a declared point, a pad's centre;
* ``jacobians(world_T_base, q) -> (6, N nq)`` the fingertips' LOCAL_WORLD_ALIGNED
  Jacobians at those points, side by side;
* ``torques(world_T_base, q, W) -> (nq,)`` ``tau = sum_i J_i^T W_i`` for contact
  wrenches ``W`` (6, N) applied at those points, plus the torques that hold the
  joints' springs (:meth:`~graspopt.hands.gripper.Gripper.spring_torques`; the
  same in every torque function);
* ``jacobians_at(world_T_base, q, P) -> (6, N nq)`` and ``torques_at(world_T_base,
  q, W, P) -> (nq,)`` the same with each force applied at ``P[:, i]`` (world), a
  point rigidly attached to fingertip ``i``'s link (a sphere tip's contact), and
  ``one_way_torques_at(world_T_base, q, W, P)`` the own torques of the joints of
  :attr:`~graspopt.hands.gripper.Gripper.one_way` (coupled joints a tendon holds);
* ``tip_normals(world_T_base, q) -> (3, N)`` the outward normals of point and
  pad tips in the world (zero columns for the other kinds), and
  ``tip_axes(world_T_base, q) -> (3, 2 N)`` the pads' in-plane axes ``u_i, v_i`` (a capsule's segment, 0);
* ``tip_rotations(world_T_base, q) -> (3, 3 N)`` each fingertip frame's
  rotation ``world_R_tip``, side by side (a direction ``d`` fixed in tip ``i``'s
  frame is ``R[:, 3i:3i+3] @ d`` in the world);
* ``sample_points(world_T_base, q) -> (3, S)`` the centres of the collision
  spheres (:mod:`graspopt.hands.collision`);
* ``manipulability(world_T_base, q) -> (N,)`` each finger's normalised
  ``sqrt(det(Jv Jv^T)) / reach^k``.
"""

from __future__ import annotations

import functools
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from ..compiled import Compiled, compiled

if TYPE_CHECKING:
    from .gripper import Gripper

FloatArray = NDArray[np.float64]

__all__ = ["HandKinematics", "zyx_pose", "zyx_rotation"]

_REVOLUTE = {"JointModelRX": (1.0, 0.0, 0.0), "JointModelRY": (0.0, 1.0, 0.0), "JointModelRZ": (0.0, 0.0, 1.0)}
_PRISMATIC = {"JointModelPX": (1.0, 0.0, 0.0), "JointModelPY": (0.0, 1.0, 0.0), "JointModelPZ": (0.0, 0.0, 1.0)}
#: Pinocchio joint types graspopt models (1-DOF revolute and prismatic)
SUPPORTED_JOINTS = frozenset({*_REVOLUTE, *_PRISMATIC, "JointModelRevoluteUnaligned", "JointModelPrismaticUnaligned"})


def zyx_rotation(yaw: ca.SX, pitch: ca.SX, roll: ca.SX) -> ca.SX:
    """``Rz(yaw) Ry(pitch) Rx(roll)`` as a CasADi 3x3."""
    cz, sz, cy, sy, cx, sx = ca.cos(yaw), ca.sin(yaw), ca.cos(pitch), ca.sin(pitch), ca.cos(roll), ca.sin(roll)
    rz = ca.vertcat(ca.horzcat(cz, -sz, 0), ca.horzcat(sz, cz, 0), ca.horzcat(0, 0, 1))
    ry = ca.vertcat(ca.horzcat(cy, 0, sy), ca.horzcat(0, 1, 0), ca.horzcat(-sy, 0, cy))
    rx = ca.vertcat(ca.horzcat(1, 0, 0), ca.horzcat(0, cx, -sx), ca.horzcat(0, sx, cx))
    return rz @ ry @ rx


def zyx_pose(base: ca.SX) -> ca.SX:
    """The 4x4 ``world_T_base`` of ``base = [x, y, z, yaw, pitch, roll]`` (CasADi)."""
    R = zyx_rotation(base[3], base[4], base[5])
    return ca.vertcat(ca.horzcat(R, base[0:3]), ca.DM([[0.0, 0.0, 0.0, 1.0]]))


def _axis_angle(axis: FloatArray, q: ca.SX) -> ca.SX:
    """Rodrigues rotation about a constant unit axis (CasADi)."""
    x, y, z = (float(a) for a in axis)
    c, s = ca.cos(q), ca.sin(q)
    C = 1 - c
    return ca.vertcat(
        ca.horzcat(c + x * x * C, x * y * C - z * s, x * z * C + y * s),
        ca.horzcat(y * x * C + z * s, c + y * y * C, y * z * C - x * s),
        ca.horzcat(z * x * C - y * s, z * y * C + x * s, c + z * z * C),
    )


def joint_axis(joint: object) -> tuple[str, FloatArray]:
    """(``revolute`` | ``prismatic``, unit axis in the joint frame) of a Pinocchio joint model."""
    sn = joint.shortname()  # type: ignore[attr-defined]
    if sn in _REVOLUTE:
        return "revolute", np.array(_REVOLUTE[sn])
    if sn in _PRISMATIC:
        return "prismatic", np.array(_PRISMATIC[sn])
    kind = "revolute" if sn == "JointModelRevoluteUnaligned" else "prismatic"
    return kind, np.asarray(joint.extract().axis, dtype=np.float64)  # type: ignore[attr-defined]


class HandKinematics:
    """The CasADi kinematics of a :class:`~graspopt.hands.gripper.Gripper` (see the module docstring)."""

    def __init__(self, gripper: Gripper) -> None:
        full = gripper.full_model
        T = ca.SX.sym("world_T_base", 4, 4)
        q = ca.SX.sym("q", gripper.nq)
        Rs: list[ca.SX] = [T[0:3, 0:3]]
        ps: list[ca.SX] = [T[0:3, 3]]
        axes_w: list[ca.SX | None] = [None]
        kinds: list[str] = [""]
        for j in range(1, full.njoints):
            parent, M = full.parents[j], full.jointPlacements[j]
            Rp = Rs[parent] @ ca.DM(M.rotation)
            pp = ps[parent] + Rs[parent] @ ca.DM(M.translation)
            kind, axis = joint_axis(full.joints[j])
            coord, scale, offset = gripper.coupling[j]
            qi = q[coord]
            if (scale, offset) != (1.0, 0.0):
                qi = scale * qi + offset  # a mimic joint
            if kind == "revolute":
                Rs.append(Rp @ _axis_angle(axis, qi))
                ps.append(pp)
            else:
                Rs.append(Rp)
                ps.append(pp + Rp @ ca.DM(axis) * qi)
            axes_w.append(Rp @ ca.DM(axis))  # the joint axis in the world (unchanged by its own motion)
            kinds.append(kind)
        self._frames = _Frames(gripper, Rs, ps, axes_w, kinds)
        tips = [self._frames.tip(i) for i in range(len(gripper.tip_ids))]
        jacs = [self._frames.jacobian(i, tips[i]) for i in range(len(gripper.tip_ids))]
        self._functions(gripper, T, q, ps, Rs, tips, jacs)

    def _functions(
        self,
        gripper: Gripper,
        T: ca.SX,
        q: ca.SX,
        ps: list[ca.SX],
        Rs: list[ca.SX],
        tips: list[ca.SX],
        jacs: list[ca.SX],
    ) -> None:
        n, opts = len(gripper.tip_ids), {"cse": True}
        samples = [ps[s.joint] + Rs[s.joint] @ ca.DM(s.point_m) for s in gripper.samples]
        self.fk_tips = ca.Function("fk_tips", [T, q], [ca.horzcat(*tips)], ["world_T_base", "q"], ["tips"], opts)
        self.tip_centres = self.fk_tips
        self.jacobians = ca.Function("jacobians", [T, q], [ca.horzcat(*jacs)], ["world_T_base", "q"], ["J"], opts)
        W = ca.SX.sym("W", 6, n)
        tau = sum((jacs[i].T @ W[:, i] for i in range(n)), _spring_torques(gripper, q))
        self.torques = ca.Function("torques", [T, q, W], [tau], ["world_T_base", "q", "W"], ["tau"], opts)
        self._at_points(gripper, T, q, W)
        S = ca.horzcat(*samples) if samples else ca.SX(3, 0)
        self.sample_points = ca.Function("samples", [T, q], [S], ["world_T_base", "q"], ["S"], opts)
        manips = []
        for i, fj in enumerate(gripper.finger_joints):
            Jv = jacs[i][0:3, fj]
            A = Jv @ Jv.T if len(fj) >= 3 else Jv.T @ Jv
            ell = max(gripper.reach_m[i], 1e-9)
            manips.append(ca.sqrt(ca.fmax(ca.det(A), 0.0) + 1e-30) / ell ** min(len(fj), 3))
        self.manipulability = ca.Function(
            "manipulability", [T, q], [ca.vertcat(*manips)], ["world_T_base", "q"], ["w"], opts
        )
        self.sample_radii = np.array([s.radius_m for s in gripper.samples])

    def _at_points(self, gripper: Gripper, T: ca.SX, q: ca.SX, W: ca.SX) -> None:
        """The functions of the contact points and the tips' surface directions."""
        n, opts = len(gripper.tip_ids), {"cse": True}
        P = ca.SX.sym("P", 3, n)
        jacs = [self._frames.jacobian(i, P[:, i]) for i in range(n)]
        self.jacobians_at = ca.Function(
            "jacobians_at", [T, q, P], [ca.horzcat(*jacs)], ["world_T_base", "q", "P"], ["J"], opts
        )
        tau = sum((jacs[i].T @ W[:, i] for i in range(n)), _spring_torques(gripper, q))
        self.torques_at = ca.Function("torques_at", [T, q, W, P], [tau], ["world_T_base", "q", "W", "P"], ["tau"], opts)
        springs = _spring_joint_torques(gripper, q)
        own = [
            self._frames.own_torque(gripper.full_model.getJointId(name), W, P)
            + springs[gripper.model_joint_names.index(name)]
            for name in gripper.one_way
        ]
        self.one_way_torques_at = ca.Function(
            "one_way_torques_at", [T, q, W, P], [ca.vertcat(*own) if own else ca.SX(0, 1)],
            ["world_T_base", "q", "W", "P"], ["tau"], opts,
        )  # fmt: skip
        normals = [self._frames.direction(i, gripper.tip_normals_local[i]) for i in range(n)]
        axes = [self._frames.direction(i, gripper.tip_axes_local[i, k]) for i in range(n) for k in range(2)]
        self.tip_normals = ca.Function(
            "tip_normals", [T, q], [ca.horzcat(*normals)], ["world_T_base", "q"], ["n"], opts
        )
        self.tip_axes = ca.Function("tip_axes", [T, q], [ca.horzcat(*axes)], ["world_T_base", "q"], ["uv"], opts)
        rots = [self._frames.rotation(i) for i in range(n)]
        self.tip_rotations = ca.Function(
            "tip_rotations", [T, q], [ca.horzcat(*rots) if rots else ca.SX(3, 0)], ["world_T_base", "q"], ["R"], opts
        )

    @functools.cached_property
    def _fk_tips_compiled(self) -> Compiled:
        return compiled(self.fk_tips)

    @property
    def fk_tips_compiled(self) -> ca.Function:
        """:attr:`fk_tips`, as compiled code once its library is ready (:mod:`graspopt.compiled`): the same values.

        For the thousands of random postures stage 2's seeding evaluates at once.
        """
        return self._fk_tips_compiled.function


def _spring_joint_torques(gripper: Gripper, q: ca.SX) -> ca.SX:
    """Every joint's torque against its spring (``Gripper.spring_joint_torques``, CasADi), model joint order."""
    A, b = gripper.joint_map
    return ca.DM(gripper.spring_stiffness) * (ca.DM(A) @ q + ca.DM(b) - ca.DM(gripper.spring_ref))


def _spring_torques(gripper: Gripper, q: ca.SX) -> ca.SX:
    """(nq,) the actuator torques that hold the springs (``Gripper.spring_torques``, CasADi; zeros without)."""
    if not gripper.has_springs:
        return ca.SX.zeros(gripper.nq)
    return ca.DM(gripper.joint_map[0].T) @ _spring_joint_torques(gripper, q)


class _Frames:
    """The joints' frames and axes in the world, for the fingertips' positions, directions and Jacobians."""

    def __init__(
        self, gripper: Gripper, Rs: list[ca.SX], ps: list[ca.SX], axes_w: list[ca.SX | None], kinds: list[str]
    ):
        self.gripper, self.Rs, self.ps, self.axes_w, self.kinds = gripper, Rs, ps, axes_w, kinds

    def _frame(self, i: int) -> tuple[int, object]:
        fr = self.gripper.model.frames[self.gripper.tip_ids[i]]
        return fr.parentJoint, fr.placement

    def tip(self, i: int) -> ca.SX:
        """Fingertip ``i``'s reference point in the world."""
        j, M = self._frame(i)
        return self.ps[j] + self.Rs[j] @ ca.DM(M.translation)  # type: ignore[attr-defined]

    def rotation(self, i: int) -> ca.SX:
        """Fingertip ``i``'s frame rotation ``world_R_tip``."""
        j, M = self._frame(i)
        return self.Rs[j] @ ca.DM(M.rotation)  # type: ignore[attr-defined]

    def direction(self, i: int, local: FloatArray) -> ca.SX:
        """A direction fixed in fingertip ``i``'s frame, in the world."""
        j, M = self._frame(i)
        return self.Rs[j] @ ca.DM(M.rotation @ np.asarray(local, float))  # type: ignore[attr-defined]

    def own_torque(self, k: int, W: ca.SX, P: ca.SX) -> ca.SX:
        """Joint ``k``'s own torque (the free model's, a coupled joint's too) from wrenches ``W`` at points ``P``."""
        out = ca.SX(0)
        for i in range(W.size2()):
            if k in self.gripper.full_model.supports[self._frame(i)[0]]:
                lin, ang = self._column(k, P[:, i])
                out += ca.dot(lin, W[0:3, i]) + ca.dot(ang, W[3:6, i])
        return out

    def _column(self, k: int, point: ca.SX) -> tuple[ca.SX, ca.SX]:
        """Joint ``k``'s own Jacobian column at ``point`` (world): ``(linear, angular)``."""
        a = self.axes_w[k]
        assert a is not None, "the root has no joint"
        if self.kinds[k] == "revolute":
            return ca.cross(a, point - self.ps[k]), a
        return a, ca.SX.zeros(3)

    def jacobian(self, i: int, point: ca.SX) -> ca.SX:
        """The 6 x nq Jacobian of ``point`` (world) rigidly attached to fingertip ``i``'s link.

        A coupled joint's column adds, times its multiplier, to its actuator's.
        """
        g = self.gripper
        j, _ = self._frame(i)
        J = ca.SX.zeros(6, g.nq)
        for k in g.full_model.supports[j]:
            if k == 0:
                continue
            col, scale, _ = g.coupling[k]
            lin, ang = self._column(k, point)
            if scale != 1.0:
                lin, ang = scale * lin, scale * ang
            if J[:, col].is_zero():
                J[0:3, col], J[3:6, col] = lin, ang
            else:
                J[0:3, col] += lin
                J[3:6, col] += ang
        return J
