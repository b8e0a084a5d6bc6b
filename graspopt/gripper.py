"""Grippers: a URDF loaded by Pinocchio, and CasADi kinematics built from it.

Pinocchio parses the URDF and is the reference: the symbolic functions here
are built from its model (joint placements, joint types and axes, frames) and
tested against ``framesForwardKinematics`` / ``computeFrameJacobian``.

The gripper base (the URDF root link) floats in the world with 6 DOF (paper
stage 14): ``base = [x, y, z, yaw, pitch, roll]``, translation in [m] and ZYX
Euler angles in [rad], ``world_R_base = Rz(yaw) Ry(pitch) Rx(roll)``.

Collision model for the optimiser: every collision primitive of the URDF is
covered by spheres (sample centres with a radius) whose union contains it: a
sphere is itself; a cylinder or capsule is spheres along its axis, spaced by
about its radius ``r`` and of radius ``hypot(r, spacing / 2)``; a box is a grid of
spheres over its mid-plane (spacing ``sample_spacing_m``) of radius
``sqrt(h^2 + (s1/2)^2 + (s2/2)^2)``, ``h`` its smallest half extent; a mesh is its
bounding box. The distal link of each
finger may touch the object near its fingertip, so its samples within
``tip_exclusion_m`` of the fingertip frame are left out.
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import re
import sys
import tempfile
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from .errors import FrameNotFound, GripperError, UnsupportedJoint, URDFError

FloatArray = NDArray[np.float64]

__all__ = ["CollisionSample", "Gripper", "base_transform", "casadi_base_rotation"]

log = logging.getLogger(__name__)

_REVOLUTE = {"JointModelRX": (1.0, 0.0, 0.0), "JointModelRY": (0.0, 1.0, 0.0), "JointModelRZ": (0.0, 0.0, 1.0)}
_PRISMATIC = {"JointModelPX": (1.0, 0.0, 0.0), "JointModelPY": (0.0, 1.0, 0.0), "JointModelPZ": (0.0, 0.0, 1.0)}


@contextlib.contextmanager
def _captured_stderr() -> Iterator[list[str]]:
    """Capture what C++ code writes to file descriptor 2 (urdfdom prints its errors there)."""
    out: list[str] = []
    try:
        fd = sys.stderr.fileno()
    except (AttributeError, OSError, ValueError):  # no real stderr (e.g. captured by a test runner)
        yield out
        return
    sys.stderr.flush()
    saved = os.dup(fd)
    with tempfile.TemporaryFile(mode="w+b") as tmp:
        os.dup2(tmp.fileno(), fd)
        try:
            yield out
        finally:
            os.dup2(saved, fd)
            os.close(saved)
            tmp.seek(0)
            out.append(tmp.read().decode("utf-8", "replace"))


def _rot_zyx_np(yaw: float, pitch: float, roll: float) -> FloatArray:
    cz, sz, cy, sy, cx, sx = (
        math.cos(yaw),
        math.sin(yaw),
        math.cos(pitch),
        math.sin(pitch),
        math.cos(roll),
        math.sin(roll),
    )
    rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1.0]])
    ry = np.array([[cy, 0, sy], [0, 1.0, 0], [-sy, 0, cy]])
    rx = np.array([[1.0, 0, 0], [0, cx, -sx], [0, sx, cx]])
    return rz @ ry @ rx


def base_transform(base: Sequence[float] | FloatArray) -> FloatArray:
    """4x4 ``world_T_base`` of ``base = [x, y, z, yaw, pitch, roll]`` (ZYX Euler)."""
    T = np.eye(4)
    T[:3, :3] = _rot_zyx_np(float(base[3]), float(base[4]), float(base[5]))
    T[:3, 3] = np.asarray(base[:3], float)
    return T


def euler_zyx(R: FloatArray) -> tuple[float, float, float]:
    """(yaw, pitch, roll) of a rotation matrix, ``R = Rz Ry Rx``."""
    pitch = math.asin(max(-1.0, min(1.0, -float(R[2, 0]))))
    return math.atan2(float(R[1, 0]), float(R[0, 0])), pitch, math.atan2(float(R[2, 1]), float(R[2, 2]))


def casadi_base_rotation(yaw: ca.SX, pitch: ca.SX, roll: ca.SX) -> ca.SX:
    """``Rz(yaw) Ry(pitch) Rx(roll)`` as a CasADi 3x3."""
    cz, sz, cy, sy, cx, sx = ca.cos(yaw), ca.sin(yaw), ca.cos(pitch), ca.sin(pitch), ca.cos(roll), ca.sin(roll)
    rz = ca.vertcat(ca.horzcat(cz, -sz, 0), ca.horzcat(sz, cz, 0), ca.horzcat(0, 0, 1))
    ry = ca.vertcat(ca.horzcat(cy, 0, sy), ca.horzcat(0, 1, 0), ca.horzcat(-sy, 0, cy))
    rx = ca.vertcat(ca.horzcat(1, 0, 0), ca.horzcat(0, cx, -sx), ca.horzcat(0, sx, cx))
    return rz @ ry @ rx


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


@dataclass(frozen=True)
class CollisionSample:
    """One swept sphere of the optimiser's collision model.

    Attributes:
        joint: Pinocchio joint index the sphere moves with.
        point_m: centre in that joint's frame [m].
        radius_m: radius [m].
        geometry: name of the collision geometry it covers.
    """

    joint: int
    point_m: FloatArray
    radius_m: float
    geometry: str


class Gripper:
    """A gripper from a URDF: Pinocchio model, limits and CasADi kinematics.

    Args:
        urdf_path: the URDF file.
        fingertips: fingertip frame names, one per contact.
        sample_spacing_m: largest spacing of the swept spheres on boxes [m].
        tip_exclusion_m: radius around each fingertip frame inside which the
            distal link may touch the object [m]; default twice the distal
            link's collision radius.

    Raises:
        URDFError: missing or unparsable file.
        FrameNotFound: a fingertip frame is not in the model (lists the valid ones).
        UnsupportedJoint: mimic joints, or joints with more than one DOF.
    """

    def __init__(
        self,
        urdf_path: str | Path,
        fingertips: Sequence[str],
        sample_spacing_m: float = 0.006,
        tip_exclusion_m: float | None = None,
    ) -> None:
        path = Path(urdf_path)
        if not path.is_file():
            raise URDFError(f"gripper.urdf: URDF file {str(path)!r} does not exist")
        text = path.read_text(encoding="utf-8", errors="replace")
        mimic = re.findall(r'<joint\s+name="([^"]+)"[^>]*>(?:(?!</joint>).)*<mimic', text, re.S)
        if mimic:
            raise UnsupportedJoint(
                f"gripper.urdf: mimic joints are not supported ({', '.join(mimic)}): graspopt treats every joint as "
                "independently actuated; replace the coupling by independent joints"
            )
        try:
            with _captured_stderr() as parser_output:
                self.model = pin.buildModelFromUrdf(str(path))
        except (RuntimeError, ValueError) as exc:
            detail = " ".join(parser_output).strip().splitlines()
            first = detail[0].strip() if detail else (str(exc).strip().splitlines() or [type(exc).__name__])[0]
            raise URDFError(f"gripper.urdf: cannot parse {str(path)!r} as URDF ({first})") from None
        self.urdf_path = path.resolve()
        self.name = self.model.name
        self.data = self.model.createData()
        bad = [
            f"{self.model.names[j]} ({self.model.joints[j].shortname()})"
            for j in range(1, self.model.njoints)
            if self.model.joints[j].nq != 1 or self.model.joints[j].nv != 1
        ]
        if bad:
            raise UnsupportedJoint(
                f"gripper.urdf: only 1-DOF revolute and prismatic joints are supported; got {', '.join(bad)}"
            )
        for j in range(1, self.model.njoints):
            sn = self.model.joints[j].shortname()
            if (
                sn not in _REVOLUTE
                and sn not in _PRISMATIC
                and sn
                not in (
                    "JointModelRevoluteUnaligned",
                    "JointModelPrismaticUnaligned",
                )
            ):
                raise UnsupportedJoint(f"gripper.urdf: joint {self.model.names[j]} has unsupported type {sn}")
        frame_names = [f.name for f in self.model.frames]
        self.fingertips = tuple(fingertips)
        if len(self.fingertips) < 2:
            raise GripperError(f"gripper.fingertips: need at least 2 fingertip frames, got {list(self.fingertips)}")
        self.tip_ids: list[int] = []
        for tip in self.fingertips:
            if tip not in frame_names:
                raise FrameNotFound(tip, frame_names, field="gripper.fingertips")
            self.tip_ids.append(self.model.getFrameId(tip))
        self.nq = self.model.nq
        self.joint_names = [self.model.names[j] for j in range(1, self.model.njoints)]
        self.lower = np.asarray(self.model.lowerPositionLimit, float).copy()
        self.upper = np.asarray(self.model.upperPositionLimit, float).copy()
        self.effort = np.asarray(self.model.effortLimit, float).copy()
        unlimited = ~np.isfinite(self.lower) | ~np.isfinite(self.upper) | (self.lower >= self.upper)
        self.lower[unlimited], self.upper[unlimited] = -math.pi, math.pi
        #: q indices of the joints that move each fingertip
        self.finger_joints: list[list[int]] = []
        for fid in self.tip_ids:
            j = self.model.frames[fid].parentJoint
            self.finger_joints.append([self.model.joints[k].idx_q for k in self.model.supports[j] if k > 0])
        if any(not fj for fj in self.finger_joints):
            raise GripperError("gripper.fingertips: a fingertip frame is fixed to the root link (no joint moves it)")
        self.reach_m = [self._chain_length(fid) for fid in self.tip_ids]
        self.size_m = max(self.reach_m) + max(
            float(np.linalg.norm(self.model.jointPlacements[fj0].translation))
            for fj0 in (self.model.supports[self.model.frames[f].parentJoint][1] for f in self.tip_ids)
        )
        self.geometry = pin.buildGeomFromUrdf(self.model, str(path), pin.GeometryType.COLLISION)
        self.samples, self.tip_exclusion_m = self._collision_samples(sample_spacing_m, tip_exclusion_m)
        self._build_casadi()

    # -- description -----------------------------------------------------------------
    def _chain_length(self, fid: int) -> float:
        """Sum of the link offsets from the finger's first joint to the fingertip [m]."""
        j = self.model.frames[fid].parentJoint
        chain = [k for k in self.model.supports[j] if k > 0]
        length = float(np.linalg.norm(self.model.frames[fid].placement.translation))
        for k in chain[1:]:
            length += float(np.linalg.norm(self.model.jointPlacements[k].translation))
        return length

    def _collision_samples(self, spacing: float, tip_exclusion: float | None) -> tuple[list[CollisionSample], float]:
        import coal

        tip_joints = {self.model.frames[f].parentJoint for f in self.tip_ids}
        raw: list[CollisionSample] = []
        distal_radius = 0.0
        for obj in self.geometry.geometryObjects:
            g, M = obj.geometry, obj.placement
            pts: list[FloatArray]
            if isinstance(g, coal.Sphere):
                pts, r = [np.zeros(3)], float(g.radius)
            elif isinstance(g, (coal.Cylinder, coal.Capsule)):
                r, hl = float(g.radius), float(g.halfLength)
                n = max(2, math.ceil(2 * hl / max(r, 1e-6)) + 1)
                pts = [np.array([0.0, 0.0, z]) for z in np.linspace(-hl, hl, n)]
                distal_radius = max(distal_radius, r) if obj.parentJoint in tip_joints else distal_radius
                r = math.hypot(r, hl / (n - 1))  # spheres this big contain the cylinder between them
            else:
                if isinstance(g, coal.Box):
                    half = np.asarray(g.halfSide, float)
                    centre = np.zeros(3)
                else:
                    g.computeLocalAABB()
                    lo, hi = np.asarray(g.aabb_local.min_), np.asarray(g.aabb_local.max_)
                    half, centre = (hi - lo) / 2, (hi + lo) / 2
                    log.info("collision geometry %s: using its bounding box", obj.name)
                k = int(np.argmin(half))
                axes = [i for i in range(3) if i != k]
                counts = [max(2, math.ceil(2 * half[i] / spacing) + 1) for i in axes]
                grids = [np.linspace(-half[i], half[i], c) for i, c in zip(axes, counts, strict=True)]
                # spheres this big contain the box between the grid points
                r = math.sqrt(half[k] ** 2 + sum((half[i] / (c - 1)) ** 2 for i, c in zip(axes, counts, strict=True)))
                pts = []
                for a in grids[0]:
                    for b in grids[1]:
                        p = centre.copy()
                        p[axes[0]], p[axes[1]] = a, b
                        pts.append(p)
            for p in pts:
                raw.append(CollisionSample(int(obj.parentJoint), M.act(p), r, obj.name))
        excl = tip_exclusion if tip_exclusion is not None else max(2.0 * distal_radius, 0.004)
        keep = []
        for s in raw:
            near_tip = False
            for f in self.tip_ids:
                fr = self.model.frames[f]
                if fr.parentJoint == s.joint and np.linalg.norm(s.point_m - fr.placement.translation) < excl * (
                    1 - 1e-6
                ):
                    near_tip = True
            if not near_tip:
                keep.append(s)
        return keep, excl

    # -- symbolic kinematics ----------------------------------------------------------------
    def _build_casadi(self) -> None:
        base = ca.SX.sym("base", 6)
        q = ca.SX.sym("q", self.nq)
        R0 = casadi_base_rotation(base[3], base[4], base[5])
        p0 = base[0:3]
        Rs: list[ca.SX] = [R0]
        ps: list[ca.SX] = [p0]
        axes_w: list[ca.SX | None] = [None]
        kinds: list[str] = [""]
        for j in range(1, self.model.njoints):
            jm = self.model.joints[j]
            parent = self.model.parents[j]
            M = self.model.jointPlacements[j]
            Rp = Rs[parent] @ ca.DM(M.rotation)
            pp = ps[parent] + Rs[parent] @ ca.DM(M.translation)
            sn = jm.shortname()
            qi = q[jm.idx_q]
            if sn in _REVOLUTE or sn == "JointModelRevoluteUnaligned":
                axis = np.array(_REVOLUTE[sn]) if sn in _REVOLUTE else np.asarray(jm.extract().axis, float)
                Rj, pj, kind = Rp @ _axis_angle(axis, qi), pp, "revolute"
            else:
                axis = np.array(_PRISMATIC[sn]) if sn in _PRISMATIC else np.asarray(jm.extract().axis, float)
                Rj, pj, kind = Rp, pp + Rp @ ca.DM(axis) * qi, "prismatic"
            Rs.append(Rj)
            ps.append(pj)
            axes_w.append(Rp @ ca.DM(axis))  # the joint axis in the world (unchanged by its own motion)
            kinds.append(kind)
        tips, jacs = [], []
        for fid in self.tip_ids:
            fr = self.model.frames[fid]
            j = fr.parentJoint
            p_tip = ps[j] + Rs[j] @ ca.DM(fr.placement.translation)
            tips.append(p_tip)
            J = ca.SX.zeros(6, self.nq)
            for k in self.model.supports[j]:
                if k == 0:
                    continue
                a = axes_w[k]
                col = self.model.joints[k].idx_v
                if kinds[k] == "revolute":
                    J[0:3, col] = ca.cross(a, p_tip - ps[k])
                    J[3:6, col] = a
                else:
                    J[0:3, col] = a
            jacs.append(J)
        samples = [ps[s.joint] + Rs[s.joint] @ ca.DM(s.point_m) for s in self.samples]
        opts = {"cse": True}
        self.fk_tips = ca.Function("fk_tips", [base, q], [ca.horzcat(*tips)], ["base", "q"], ["tips"], opts)
        self.jacobians = ca.Function("jacobians", [base, q], [ca.horzcat(*jacs)], ["base", "q"], ["J"], opts)
        W = ca.SX.sym("W", 6, len(self.tip_ids))
        tau = sum((jacs[i].T @ W[:, i] for i in range(len(self.tip_ids))), ca.SX.zeros(self.nq))
        self.torques = ca.Function("torques", [base, q, W], [tau], ["base", "q", "W"], ["tau"], opts)
        self.sample_points = ca.Function(
            "samples", [base, q], [ca.horzcat(*samples) if samples else ca.SX(3, 0)], ["base", "q"], ["S"], opts
        )
        manips = []
        for i, fj in enumerate(self.finger_joints):
            Jv = jacs[i][0:3, fj]
            A = Jv @ Jv.T if len(fj) >= 3 else Jv.T @ Jv
            ell = max(self.reach_m[i], 1e-9)
            manips.append(ca.sqrt(ca.fmax(ca.det(A), 0.0) + 1e-30) / ell ** min(len(fj), 3))
        self.manipulability = ca.Function(
            "manipulability", [base, q], [ca.vertcat(*manips)], ["base", "q"], ["w"], opts
        )
        self.sample_radii = np.array([s.radius_m for s in self.samples])

    # -- numeric reference (Pinocchio) --------------------------------------------------------
    def pin_forward(self, base_T: FloatArray, q: FloatArray) -> None:
        """Run Pinocchio's kinematics at ``q`` (frames, Jacobians, geometry)."""
        pin.computeJointJacobians(self.model, self.data, q)
        pin.framesForwardKinematics(self.model, self.data, q)

    def pin_tip_positions(self, base_T: FloatArray, q: FloatArray) -> FloatArray:
        """(N, 3) fingertip positions in the world, by Pinocchio."""
        self.pin_forward(base_T, q)
        R, t = base_T[:3, :3], base_T[:3, 3]
        return np.array([R @ self.data.oMf[f].translation + t for f in self.tip_ids])

    def pin_jacobians(self, base_T: FloatArray, q: FloatArray) -> list[FloatArray]:
        """6 x nq LOCAL_WORLD_ALIGNED fingertip Jacobians in the world, by Pinocchio."""
        self.pin_forward(base_T, q)
        R = base_T[:3, :3]
        out = []
        for f in self.tip_ids:
            J = pin.getFrameJacobian(self.model, self.data, f, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
            out.append(np.vstack([R @ J[:3], R @ J[3:]]))
        return out

    def pin_torques(self, base_T: FloatArray, q: FloatArray, wrenches: FloatArray) -> FloatArray:
        """``tau = sum_i J_i^T w_i`` by Pinocchio; ``wrenches`` (N, 6) = [f; m] per fingertip."""
        return np.asarray(sum(J.T @ w for J, w in zip(self.pin_jacobians(base_T, q), wrenches, strict=True)))

    def pin_geometry_points(self, base_T: FloatArray, q: FloatArray, spacing_m: float = 0.0015) -> FloatArray:
        """Dense points on the surfaces of every collision geometry, in the world.

        Points of a distal link within ``tip_exclusion_m`` of its fingertip are
        left out. This is the independent check of the collision model.
        """
        import coal

        self.pin_forward(base_T, q)
        gdata = pin.GeometryData(self.geometry)
        pin.updateGeometryPlacements(self.model, self.data, self.geometry, gdata)
        R, t = base_T[:3, :3], base_T[:3, 3]
        tips = {self.model.frames[f].parentJoint: self.data.oMf[f].translation for f in self.tip_ids}
        out = []
        for k, obj in enumerate(self.geometry.geometryObjects):
            g = obj.geometry
            local = _surface_points(g, coal, spacing_m)
            M = gdata.oMg[k]
            pts = local @ M.rotation.T + M.translation
            if obj.parentJoint in tips:
                pts = pts[np.linalg.norm(pts - tips[obj.parentJoint], axis=1) >= self.tip_exclusion_m]
            out.append(pts @ R.T + t)
        return np.concatenate(out) if out else np.zeros((0, 3))

    def pin_manipulability(self, base_T: FloatArray, q: FloatArray) -> list[float]:
        """Normalised manipulability of each finger, from Pinocchio's Jacobians."""
        out = []
        for i, J in enumerate(self.pin_jacobians(base_T, q)):
            fj = self.finger_joints[i]
            Jv = J[:3, fj]
            A = Jv @ Jv.T if len(fj) >= 3 else Jv.T @ Jv
            out.append(math.sqrt(max(np.linalg.det(A), 0.0)) / self.reach_m[i] ** min(len(fj), 3))
        return out


def _surface_points(g: object, coal: object, spacing: float) -> FloatArray:
    """Points on the surface of a coal primitive in its own frame."""
    if isinstance(g, coal.Sphere):  # type: ignore[attr-defined]
        r = float(g.radius)
        n = max(20, int(4 * math.pi * r * r / spacing**2))
        i = np.arange(n) + 0.5
        phi, z = math.pi * (1 + 5**0.5) * i, 1 - 2 * i / n
        s = np.sqrt(1 - z * z)
        return r * np.stack([s * np.cos(phi), s * np.sin(phi), z], 1)
    if isinstance(g, (coal.Cylinder, coal.Capsule)):  # type: ignore[attr-defined]
        r, hl = float(g.radius), float(g.halfLength)
        na = max(12, int(2 * math.pi * r / spacing))
        nz = max(2, int(2 * hl / spacing) + 1)
        a = np.linspace(0, 2 * math.pi, na, endpoint=False)
        zs = np.linspace(-hl, hl, nz)
        side = np.array([[r * math.cos(t), r * math.sin(t), z] for z in zs for t in a])
        rings = [
            np.array([[rho * math.cos(t), rho * math.sin(t), s * hl] for t in a])
            for rho in np.linspace(0, r, max(2, int(r / spacing) + 1))
            for s in (-1.0, 1.0)
        ]
        return np.concatenate([side, *rings])
    if isinstance(g, coal.Box):  # type: ignore[attr-defined]
        half = np.asarray(g.halfSide, float)
    else:
        g.computeLocalAABB()  # type: ignore[attr-defined]
        half = (np.asarray(g.aabb_local.max_) - np.asarray(g.aabb_local.min_)) / 2  # type: ignore[attr-defined]
    pts = []
    for k in range(3):
        i1, i2 = (k + 1) % 3, (k + 2) % 3
        u = np.linspace(-half[i1], half[i1], max(2, int(2 * half[i1] / spacing) + 1))
        v = np.linspace(-half[i2], half[i2], max(2, int(2 * half[i2] / spacing) + 1))
        U, V = np.meshgrid(u, v)
        for sign in (-1.0, 1.0):
            P = np.zeros((U.size, 3))
            P[:, k], P[:, i1], P[:, i2] = sign * half[k], U.ravel(), V.ravel()
            pts.append(P)
    return np.concatenate(pts)
