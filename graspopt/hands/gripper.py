"""Grippers: a URDF loaded by Pinocchio, its limits, fingertips, coupled joints and collision model.

Pinocchio parses the URDF and is the kinematics reference: the ``pin_*``
methods compute fingertip positions, Jacobians and torques with Pinocchio
alone (the verifier's numbers); the optimisers use the CasADi functions of
:class:`~graspopt.hands.kinematics.HandKinematics` built from the same model.

The URDF first goes through :func:`~graspopt.model.hand.prepare_urdf`: its
``package://`` meshes are resolved (a missing package or mesh is named) and,
given a root link, the subtree under it is the hand. The hand's base (that root
link) floats in the world with 6 DOF (paper stage 14); its pose is a 4x4
``world_T_base``.

**Coupled joints.** Pinocchio reads ``<mimic>`` itself
(``buildModelFromXML(..., mimic=True)``): a mimic joint has no coordinate of its
own, ``q_mimic = multiplier * q_master + offset``. So ``q`` (``nq`` entries, named
by :attr:`Gripper.joint_names`) holds one coordinate per actuator, and a
Jacobian's column of an actuator sums the columns of the joints it drives: the
torques ``J^T w`` are the **actuator** torques, the ones the effort limits (of
the actuated joints) constrain. :meth:`Gripper.model_q` gives the angle of every
joint of the model and :meth:`Gripper.pin_joint_torques` every joint's own
torque, both from a second Pinocchio model without the coupling.

**Fingertips** (:class:`~graspopt.model.hand.FingertipSpec`): every fingertip
becomes a Pinocchio frame at its reference point (a frame's own origin, a
sphere tip's centre, a declared point, a pad's centre; an ellipsoid's centre, the
frame turned to its axes), so ``tip_ids`` are frames for every kind. A sphere
tip's centre is at ``contact + radius * n`` (:meth:`Gripper.tip_targets`), an
ellipsoid's at ``contact + R A^2 R^T n / |A R^T n|`` (:func:`ellipsoid_offset`,
``R`` its axes in the world at the posture), and the force acts at the contact:
pass the contact points to :meth:`Gripper.pin_torques` to get ``sum_i J_i(p_i)^T w_i``.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import itertools
import logging
import math
import os
import re
import sys
import tempfile
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from ..errors import FrameNotFound, GripperError, UnsupportedJoint, URDFError
from ..model.hand import (
    DEFAULT_DEFLECTION_RAD,
    DEFAULT_POINT_CONE_DEG,
    FingertipSpec,
    MimicJoint,
    PreparedURDF,
    as_fingertip,
    default_deflections,
    prepare_urdf,
)
from .collision import CollisionSample, hand_samples, near_hull, touch_extents_m
from .kinematics import SUPPORTED_JOINTS, HandKinematics, joint_axis

if TYPE_CHECKING:
    from ..model.options import PostureOptions
    from ..model.problem import GripperSpec
    from .mjcf import MjcfHand, TendonCoupling, TendonLimit

FloatArray = NDArray[np.float64]

__all__ = [
    "FACE_REACH_M",
    "FACE_TOL_M",
    "NORMAL_TOL_RAD",
    "Gripper",
    "ellipsoid_offset",
    "mesh_vertices",
    "torque_limits_Nm",
]

#: largest angle between a point's or pad's normal and the opposite of its contact's normal [rad]
#: (what :meth:`Gripper.contact_targets` measures; stage 2 and the result verification both hold to it)
NORMAL_TOL_RAD = 1e-6
#: how far from a declared point its link is tested against the point's plane (:attr:`Gripper.face_tips`) [m]
FACE_REACH_M = 0.03
#: how far above the point's plane its link may stand and the point still lie inside a flat face [m]
FACE_TOL_M = 1.8e-4
#: how far the object may reach through the plane of a face pressed tilted on its edge, in stage 2's rows [m]
#: (the verification allows twice this: on a curved surface of radius r the face touches within sqrt(8e-6 r) of
#: the contact, 0.5 mm for r = 30 mm: a fingertip model's own tolerance, TIP_REACH_TOL_M)
FACE_GAP_M = 2e-6

log = logging.getLogger(__name__)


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


def _first_line(parser_output: list[str], exc: Exception) -> str:
    detail = " ".join(parser_output).strip().splitlines()
    return detail[0].strip() if detail else (str(exc).strip().splitlines() or [type(exc).__name__])[0]


def _load_models(prepared: PreparedURDF) -> tuple[pin.Model, pin.Model]:
    """``(model with the mimic coupling, model with every joint free)`` of a prepared URDF."""
    path = str(prepared.path)
    try:
        with _captured_stderr() as parser_output:
            full = pin.buildModelFromXML(prepared.xml)
            model = pin.buildModelFromXML(prepared.xml, mimic=True) if prepared.mimic else pin.Model(full)
    except TypeError:  # a Pinocchio without mimic support (before 3.4)
        raise UnsupportedJoint(
            f"gripper.urdf: mimic joints ({', '.join(m.name for m in prepared.mimic)}) need Pinocchio >= 3.4, "
            f"this is {pin.__version__}",
            joints=[m.name for m in prepared.mimic],
        ) from None
    except (RuntimeError, ValueError) as exc:
        first = _first_line(parser_output, exc)
        raise URDFError(f"gripper.urdf: cannot parse {path!r} as URDF ({first})", path=path) from None
    bad = [
        f"{full.names[j]} ({prepared.joints.get(full.names[j], '?')}: {full.joints[j].shortname()})"
        for j in range(1, full.njoints)
        if full.joints[j].nq != 1 or full.joints[j].nv != 1 or full.joints[j].shortname() not in SUPPORTED_JOINTS
    ]
    if bad:
        raise UnsupportedJoint(
            "gripper.urdf: only 1-DOF revolute and prismatic joints (and their mimics) are supported; "
            f"got {', '.join(bad)}",
            joints=[b.split(" ")[0] for b in bad],
        )
    if list(model.names) != list(full.names):  # pragma: no cover - Pinocchio orders both the same
        raise GripperError("gripper.urdf: Pinocchio ordered the coupled and free models differently")
    return model, full


def _tip_placement(model: pin.Model, tip: FingertipSpec) -> tuple[int, pin.SE3]:
    """``(parent frame id, tip placement in the parent joint's frame)`` of a fingertip."""
    names = [f.name for f in model.frames]
    if tip.frame:
        if not model.existFrame(tip.frame):
            raise FrameNotFound(tip.frame, names, field="gripper.fingertips")
        fid = model.getFrameId(tip.frame)
    else:
        links = [f.name for f in model.frames if f.type == pin.FrameType.BODY]
        if not model.existFrame(tip.link, pin.FrameType.BODY):
            raise GripperError(
                f"gripper.fingertips: link {tip.link!r} not found; links: {', '.join(sorted(links))}",
                field="gripper.fingertips",
            )
        fid = model.getFrameId(tip.link, pin.FrameType.BODY)
    return fid, model.frames[fid].placement * pin.SE3(tip.rotation, np.asarray(tip.point_m, float))


def mesh_vertices(gripper: Gripper, link: str) -> FloatArray:
    """(V, 3) vertices of a link's collision meshes in the link's frame (as Pinocchio loaded them) [m]."""
    fid = gripper.model.getFrameId(link, pin.FrameType.BODY)
    body = gripper.model.frames[fid]
    out = []
    for obj in gripper.geometry.geometryObjects:
        if obj.parentFrame == fid and hasattr(obj.geometry, "vertices"):
            M = body.placement.actInv(obj.placement)
            out.append(np.asarray(obj.geometry.vertices(), float) @ M.rotation.T + M.translation)
    return np.concatenate(out) if out else np.zeros((0, 3))


class Gripper:
    """A gripper from a URDF: Pinocchio model, limits, fingertips, coupled joints and collision model.

    Args:
        urdf_path: the URDF file.
        fingertips: the grasping fingertips, one per contact: frame names or
            :class:`~graspopt.model.hand.FingertipSpec`.
        sample_spacing_m: largest spacing of the collision spheres on boxes [m]; a
            fingertip's own spheres are left out only where they reach into its tip
            sphere or pad (:func:`~graspopt.hands.collision.hand_samples`).
        package_dirs: folders searched first for ``package://`` meshes.
        root_link: the link whose subtree is the hand (None: the URDF's root link).
        effort: effort limits by joint overriding the URDF's [N m] (actuated joints).
        stiffness: joint stiffnesses by joint [N m/rad] (actuated joints).
        assignment: the contact each fingertip takes (None: any).
        one_way: per coupled joint a tendon holds at one end of its play, the sign of the torque it can carry
            on it (+1 or -1; an MJCF hand's, :attr:`~graspopt.hands.mjcf.MjcfHand.one_way`).
        springs: per joint with a passive spring (coupled joints too), ``(stiffness, rest position)``
            [N m/rad, rad] ([N/m, m] prismatic; an MJCF hand's, :attr:`~graspopt.hands.mjcf.MjcfHand.springs`):
            its torque ``-k (q_j - q_ref)`` is in the statics (:meth:`spring_torques`).

    Raises:
        URDFError: missing or unparsable file, a missing package or mesh.
        FrameNotFound: a fingertip frame is not in the model (lists the valid ones).
        GripperError: an unknown link, root link or joint, a fingertip fixed to the root.
        UnsupportedJoint: joints with more than one DOF, a mimic of a joint outside the hand.
    """

    def __init__(
        self,
        urdf_path: str | Path,
        fingertips: Sequence[str | FingertipSpec],
        sample_spacing_m: float = 0.006,
        *,
        package_dirs: Sequence[str | Path] = (),
        root_link: str | None = None,
        effort: Mapping[str, float] | None = None,
        stiffness: Mapping[str, float] | None = None,
        assignment: Sequence[int] | None = None,
        one_way: Mapping[str, int] | None = None,
        springs: Mapping[str, tuple[float, float]] | None = None,
    ) -> None:
        self.prepared = prepare_urdf(urdf_path, package_dirs, root_link)
        self.urdf_path, self.urdf_xml, self.root_link = self.prepared.path, self.prepared.xml, self.prepared.root_link
        self.model, self.full_model = _load_models(self.prepared)
        #: the hand's name (the robot's, and the root link's for a hand cut out of it; an identifier)
        self.name = re.sub(r"\W+", "_", f"{self.model.name}_{self.root_link}" if self.prepared.cut else self.model.name)
        self.fingertips = tuple(geom_tips([as_fingertip(t) for t in fingertips], None))  # geom tips: from_spec
        self.fingertip_names = tuple(t.label for t in self.fingertips)
        self.tip_ids = self._tip_frames()
        self.data, self.full_data = self.model.createData(), self.full_model.createData()
        self._coordinates()
        #: the actuators' effort limits [N m] (the URDF's, overridden by ``effort``)
        self.effort: FloatArray = self._joint_values("gripper.effort", effort or {}, self.urdf_effort)
        self.stiffness: FloatArray | None = None
        if stiffness:
            self.stiffness = self._joint_values("gripper.stiffness", stiffness, np.full(self.nq, np.inf))
        self.assignment = None if assignment is None else tuple(int(a) for a in assignment)
        #: what loading approximated (an MJCF hand's couplings with play, tendons not modelled)
        self.notes: tuple[str, ...] = ()
        #: where :attr:`stiffness` came from
        self.stiffness_source = "[gripper] stiffness"
        #: (nq, 2) the setpoints ``q + tau / stiffness`` each joint's position servo can command (an MJCF hand's
        #: control ranges) [rad] ([m] prismatic); +-inf without one
        self.servo_range = np.tile([-math.inf, math.inf], (self.nq, 1))
        #: per joint a tendon holds at one end of its play (an MJCF hand's; the tendon's unactuated joint, a mimic
        #: or, where the coupling is inverted, its master), the only sign of torque the tendon carries on it
        self.one_way: dict[str, int] = dict(one_way or {})
        #: an MJCF hand's coupling tendons: the limit each rests on, and its joints, coefficients and limits
        #: (:class:`~graspopt.hands.mjcf.TendonCoupling`; set by from_spec)
        self.tendon_ends: dict[str, str] = {}
        self.tendons: dict[str, TendonCoupling] = {}
        #: an MJCF hand's own file (set by from_spec; None for a URDF hand)
        self.mjcf_source: Path | None = None
        #: an MJCF hand's limited tendons over several coordinates: joint-space inequalities (set by from_spec)
        self.tendon_limits: dict[str, TendonLimit] = {}
        unknown = sorted(set(self.one_way) - set(self.model_joint_names))
        if unknown:
            raise GripperError(f"gripper: one-way couplings of unknown joints {unknown}", field="gripper")
        #: per joint of the model (coupled ones included, in :attr:`model_joint_names` order): its spring's
        #: stiffness [N m/rad] ([N/m] prismatic; 0: none) and rest position [rad] ([m])
        self.spring_stiffness, self.spring_ref = self._springs(springs or {})
        self._fingers()
        self.geometry = self._geometry(pin.GeometryType.COLLISION)
        self.samples: list[CollisionSample] = hand_samples(
            self.model, self.geometry, self.tip_ids, self.tip_extents_m.tolist(), sample_spacing_m
        )

    @classmethod
    def from_spec(cls, spec: GripperSpec, tendon_ends: Mapping[str, str] | None = None, **kwargs: Any) -> Gripper:
        """The gripper a problem's ``[gripper]`` table describes (``kwargs``: the collision options).

        An MJCF hand (``[gripper] mjcf``) is written as URDF first (:func:`~graspopt.hands.mjcf.load_mjcf`):
        its actuators' efforts and position servos' stiffness are the defaults ``effort`` and ``stiffness``
        override joint by joint. ``tendon_ends`` overrides the spec's (``middle`` too: the relaxation of
        :meth:`graspopt.pipeline.GraspSolver.solve`'s search for the ends a grasp needs).
        """
        hand = None
        path: Path
        dirs: Sequence[str]
        root: str | None
        if spec.mjcf:
            from .mjcf import load_mjcf

            hand = load_mjcf(spec.mjcf, spec.root_link, {**dict(spec.tendon_ends), **dict(tendon_ends or {})})
            path, dirs, root = hand.urdf_path, (), hand.root_link
            effort, stiffness = {**hand.effort, **spec.effort_Nm}, {**hand.stiffness, **spec.stiffness_Nm_per_rad}
        else:
            path, dirs, root = spec.urdf_path, spec.package_dirs, spec.root_link
            effort, stiffness = spec.effort_Nm, spec.stiffness_Nm_per_rad
        tips = geom_tips(spec.fingertips, hand)
        gripper = cls(path, tips, package_dirs=dirs, root_link=root, effort=effort, stiffness=stiffness,
                      assignment=spec.assignment, one_way=hand.one_way if hand else None,
                      springs=hand.springs if hand else None, **kwargs)  # fmt: skip
        if hand is not None:
            gripper.notes, gripper.tendon_ends = hand.notes, hand.tendon_ends
            gripper.tendons, gripper.mjcf_source = hand.tendons, hand.source
            gripper.tendon_limits = hand.tendon_limits
            _servo_stiffness(gripper, stiffness, bool(spec.stiffness))
            for j, name in enumerate(gripper.joint_names):  # the servo's own range, where its own kp holds
                if name in hand.servo_range and name not in spec.stiffness_Nm_per_rad:
                    gripper.servo_range[j] = hand.servo_range[name]
        return gripper

    # -- loading ------------------------------------------------------------------------------
    def _tip_frames(self) -> list[int]:
        """Frame ids of the fingertips' reference points (frames added where a tip is not a frame's origin)."""
        if len(self.fingertips) < 2:
            raise GripperError(
                f"gripper.fingertips: need at least 2 fingertips, got {list(self.fingertip_names)}",
                field="gripper.fingertips",
            )
        ids = []
        for tip in self.fingertips:
            fid, placement = _tip_placement(self.model, tip)
            frame = self.model.frames[fid]
            if frame.parentJoint == 0:
                raise GripperError(
                    f"gripper.fingertips: fingertip {tip.label!r}{'' if tip.label == tip.where else f' ({tip.where})'} "
                    f"is fixed to the root link {self.root_link!r}: no joint moves it",
                    field="gripper.fingertips",
                )
            if tip.frame and not any(tip.point_m) and tip.rpy_rad is None:
                ids.append(fid)
                continue
            name = f"{tip.label}#tip"
            for model in (self.model, self.full_model):
                model.addFrame(pin.Frame(name, frame.parentJoint, fid, placement, pin.FrameType.OP_FRAME))
            ids.append(self.model.getFrameId(name))
        return ids

    def _coordinates(self) -> None:
        """Coordinates (one per actuator), their limits, and the coupling of every joint of the model."""
        m, full = self.model, self.full_model
        self.nq = m.nq
        coords = sorted((m.joints[j].idx_q, j) for j in range(1, m.njoints) if m.joints[j].nq > 0)
        #: the actuated joints, one per entry of q
        self.joint_names = [m.names[j] for _, j in coords]
        #: every joint of the model (coupled ones included), in the model's order
        self.model_joint_names = [m.names[j] for j in range(1, m.njoints)]
        masters = dict(zip(m.mimicking_joints, m.mimicked_joints, strict=True)) if self.prepared.mimic else {}
        #: per joint index j: (coordinate, multiplier, offset) with q_j = multiplier * q[coordinate] + offset
        self.coupling: list[tuple[int, float, float]] = [(-1, 0.0, 0.0)]
        mimic = []
        for j in range(1, m.njoints):
            if j in masters:
                jm = m.joints[j].extract()
                self.coupling.append((m.joints[masters[j]].idx_q, float(jm.scaling), float(jm.offset)))
                mimic.append(MimicJoint(m.names[j], m.names[masters[j]], float(jm.scaling), float(jm.offset)))
            else:
                self.coupling.append((m.joints[j].idx_q, 1.0, 0.0))
        self.mimic: tuple[MimicJoint, ...] = tuple(mimic)
        #: q_model = mimic_matrix @ q + mimic_offset (q_model in the free model's order)
        self.mimic_matrix = np.zeros((full.nq, self.nq))
        self.mimic_offset = np.zeros(full.nq)
        for j in range(1, full.njoints):
            c, s, b = self.coupling[j]
            self.mimic_matrix[full.joints[j].idx_q, c] = s
            self.mimic_offset[full.joints[j].idx_q] = b
        self.lower: FloatArray = np.asarray(m.lowerPositionLimit, float).copy()
        self.upper: FloatArray = np.asarray(m.upperPositionLimit, float).copy()
        self.urdf_effort: FloatArray = np.asarray(m.effortLimit, float).copy()
        self._mimic_limits()
        if self.mimic:
            self._check_coupling()
        unlimited = ~np.isfinite(self.lower) | ~np.isfinite(self.upper) | (self.lower >= self.upper)
        self.lower[unlimited], self.upper[unlimited] = -math.pi, math.pi

    def _check_coupling(self) -> None:
        """Pinocchio's coupled model against the free one through the mimic map, at a few configurations.

        Guards against Pinocchio versions or URDFs where its mimic support goes wrong
        (a mimic joint parsed before its master, an unaligned mimic axis).
        """
        rng = np.random.default_rng(0)
        data, full_data = self.model.createData(), self.full_model.createData()
        for _ in range(3):
            q = rng.uniform(-1.0, 1.0, self.nq)
            pin.framesForwardKinematics(self.model, data, q)
            pin.framesForwardKinematics(self.full_model, full_data, self.model_q(q))
            worst = max(
                float(np.abs(data.oMf[f].homogeneous - full_data.oMf[f].homogeneous).max())
                for f in range(self.model.nframes)
            )
            if worst > 1e-9:
                raise UnsupportedJoint(
                    f"gripper.urdf: Pinocchio {pin.__version__} couples the mimic joints of {self.model.name!r} "
                    f"wrongly (frames {worst:.3g} m apart from the uncoupled model); update Pinocchio",
                    joints=[mj.name for mj in self.mimic],
                )

    def _mimic_limits(self) -> None:
        """Narrow each actuator's range so that the joints it drives stay within their own limits."""
        full = self.full_model
        for j in range(1, full.njoints):
            c, s, b = self.coupling[j]
            lo, hi = (
                float(full.lowerPositionLimit[full.joints[j].idx_q]),
                float(full.upperPositionLimit[full.joints[j].idx_q]),
            )
            if s == 0.0 or not (math.isfinite(lo) and math.isfinite(hi)) or lo >= hi or (s, b) == (1.0, 0.0):
                continue
            a, z = sorted(((lo - b) / s, (hi - b) / s))
            if max(a, self.lower[c]) < min(z, self.upper[c]):
                self.lower[c], self.upper[c] = max(a, self.lower[c]), min(z, self.upper[c])

    def _springs(self, springs: Mapping[str, tuple[float, float]]) -> tuple[FloatArray, FloatArray]:
        """The springs' stiffness and rest position per joint of the model (:attr:`spring_stiffness`)."""
        k, ref = np.zeros(len(self.model_joint_names)), np.zeros(len(self.model_joint_names))
        for name, (stiffness, rest) in springs.items():
            if name not in self.model_joint_names:
                raise GripperError(
                    f"gripper: a spring on unknown joint {name!r}; the joints: {', '.join(self.model_joint_names)}",
                    field="gripper",
                )
            if not (math.isfinite(stiffness) and stiffness >= 0.0 and math.isfinite(rest)):
                raise GripperError(f"gripper: joint {name!r}'s spring ({stiffness!r}, {rest!r}) is not a finite "
                                   "stiffness >= 0 and a finite rest position", field="gripper")  # fmt: skip
            j = self.model_joint_names.index(name)
            k[j], ref[j] = float(stiffness), float(rest)
        return k, ref

    @property
    def has_springs(self) -> bool:
        """Whether any joint has a passive spring."""
        return bool(np.any(self.spring_stiffness))

    @property
    def springs_named(self) -> tuple[str, ...]:
        """The joints with a spring."""
        return tuple(n for n, k in zip(self.model_joint_names, self.spring_stiffness, strict=True) if k)

    def spring_joint_torques(self, q: FloatArray) -> FloatArray:
        """Every joint's torque against its spring, ``k (q_j - q_ref)`` (:attr:`model_joint_names` order) [N m].

        What the joint's actuator (or coupling) must add to the contacts' ``J^T w`` at posture ``q``: the
        spring itself pulls with ``-k (q_j - q_ref)``.
        """
        A, b = self.joint_map
        return np.asarray(self.spring_stiffness * (A @ np.asarray(q, float) + b - self.spring_ref))

    @functools.cached_property
    def joint_map(self) -> tuple[FloatArray, FloatArray]:
        """``(A, b)``: every joint's value (:attr:`model_joint_names` order) is ``A q + b`` (the couplings).

        The rows of :attr:`mimic_matrix` and :attr:`mimic_offset` in that order (``A`` is (joints, nq)); the
        joints' own torques reach the actuators as ``A^T``.
        """
        rows = [self.full_model.joints[j].idx_q for j in range(1, self.full_model.njoints)]
        return self.mimic_matrix[rows], self.mimic_offset[rows]

    def spring_torques(self, q: FloatArray) -> FloatArray:
        """(nq,) the actuator torques that hold the springs at posture ``q`` [N m] (zeros without springs).

        The joints' :meth:`spring_joint_torques` through the couplings (a coupled joint's adds, times its
        multiplier, to its actuator's).
        """
        if not self.has_springs:
            return np.zeros(self.nq)
        return np.asarray(self.joint_map[0].T @ self.spring_joint_torques(q))

    def tendon_lengths(self, q: FloatArray) -> FloatArray:
        """Each of :attr:`tendon_limits`' lengths ``sum_i c_i q_i`` at posture ``q`` (its joints coupled or not)."""
        A, b = self.joint_map
        return np.asarray(self.tendon_matrix @ (A @ np.asarray(q, float) + b))

    @functools.cached_property
    def tendon_matrix(self) -> FloatArray:
        """(tendons, joints of the model): each of :attr:`tendon_limits`' coefficients on :attr:`model_joint_names`."""
        C = np.zeros((len(self.tendon_limits), len(self.model_joint_names)))
        for t, limit in enumerate(self.tendon_limits.values()):
            for name, c in zip(limit.joints, limit.coefs, strict=True):
                C[t, self.model_joint_names.index(name)] += c
        return C

    def spring_torque_bound_Nm(self) -> FloatArray:
        """(nq,) an upper bound of each ``|spring_torques(q)|`` over the joint limits [N m] (zeros without springs).

        Each joint's ``k max |q_j - q_ref|`` over the range its coupling gives it, summed through the couplings'
        ``|multiplier|``.
        """
        if not self.has_springs:
            return np.zeros(self.nq)
        M, off = self.joint_map
        lo = np.minimum(M * self.lower, M * self.upper).sum(axis=1) + off
        hi = np.maximum(M * self.lower, M * self.upper).sum(axis=1) + off
        far = np.maximum(np.abs(lo - self.spring_ref), np.abs(hi - self.spring_ref))
        return np.asarray(np.abs(M).T @ (self.spring_stiffness * far))

    def one_way_spring_Nm(self, q: FloatArray) -> FloatArray:
        """Per joint of :attr:`one_way`, ``sign * k (q_j - q_ref)``: its spring's share of the signed own torque."""
        own = self.spring_joint_torques(q)
        return np.array([s * own[self.model_joint_names.index(n)] for n, s in self.one_way.items()], float)

    def _joint_values(self, field: str, values: Mapping[str, float], base: FloatArray) -> FloatArray:
        """``base`` with the given joints' values set (actuated joints only)."""
        out = np.asarray(base, float).copy()
        mimic = {mj.name: mj.master for mj in self.mimic}
        for name, v in values.items():
            if name in mimic:
                raise GripperError(
                    f"{field}: joint {name!r} is coupled to {mimic[name]!r} (mimic); give the value of {mimic[name]!r}",
                    field=field,
                )
            if name not in self.joint_names:
                raise GripperError(
                    f"{field}: joint {name!r} not found; joints: {', '.join(self.joint_names)}", field=field
                )
            out[self.joint_names.index(name)] = float(v)
        return out

    def _fingers(self) -> None:
        """Each finger's coordinates, reach and the hand's size."""
        m = self.model
        #: q indices of the joints that move each fingertip
        self.finger_joints: list[list[int]] = []
        for fid in self.tip_ids:
            j = m.frames[fid].parentJoint
            self.finger_joints.append(sorted({self.coupling[k][0] for k in m.supports[j] if k > 0}))
        self.reach_m = [self._chain_length(fid) for fid in self.tip_ids]
        #: per fingertip, the half angle [rad] within which a declared point's normal must oppose the contact's
        #: (:data:`~graspopt.model.hand.DEFAULT_POINT_CONE_DEG` on a finger of fewer than 3 joints); 0: exactly
        self.tip_cones_rad = np.array(
            [_normal_cone_rad(t, len(js)) for t, js in zip(self.fingertips, self.finger_joints, strict=True)]
        )
        self.size_m = max(self.reach_m) + max(
            float(np.linalg.norm(m.jointPlacements[fj0].translation))
            for fj0 in (m.supports[m.frames[f].parentJoint][1] for f in self.tip_ids)
        )
        #: per fingertip: radius [m], and for points and pads the outward normal, in-plane axes and size in its
        #: frame (a capsule: its segment's axis first)
        self.tip_radii = np.array([t.radius_m for t in self.fingertips])
        self.tip_normals_local = np.array(
            [t.normal if t.normal is not None else (0.0, 0.0, 0.0) for t in self.fingertips]
        )
        self.tip_axes_local = np.array([np.stack(_tip_axes(t)) for t in self.fingertips]).reshape(-1, 2, 3)
        self.tip_sizes = np.array([t.size_m if t.size_m is not None else (0.0, 0.0) for t in self.fingertips])
        #: per fingertip, how far its reference point may slide along each of its two axes [m]: a pad's half
        #: sides, a capsule's half segment (and 0), 0 for the other kinds
        self.tip_slides_m = np.array([_tip_slides(t) for t in self.fingertips]).reshape(-1, 2)
        #: per fingertip, an ellipsoid's semi-axes along its frame's axes [m] (zeros for the other kinds)
        self.tip_semi_axes = np.array(
            [t.radii_m if t.radii_m is not None else (0.0, 0.0, 0.0) for t in self.fingertips]
        )
        #: per fingertip, its extent about its reference point [m] (:func:`~graspopt.hands.collision.touch_extents_m`;
        #: an ellipsoid's largest semi-axis)
        self.tip_extents_m = touch_extents_m(
            np.maximum(self.tip_radii, self.tip_semi_axes.max(axis=1)), self.tip_sizes,
            np.array([t.length_m for t in self.fingertips]),
        )  # fmt: skip

    def _chain_length(self, fid: int) -> float:
        """Sum of the link offsets from the finger's first joint to the fingertip [m]."""
        j = self.model.frames[fid].parentJoint
        chain = [k for k in self.model.supports[j] if k > 0]
        length = float(np.linalg.norm(self.model.frames[fid].placement.translation))
        for k in chain[1:]:
            length += float(np.linalg.norm(self.model.jointPlacements[k].translation))
        return length

    def _geometry(self, kind: pin.GeometryType) -> pin.GeometryModel:
        try:
            with _captured_stderr() as parser_output:
                return pin.buildGeomFromUrdfString(self.model, self.urdf_xml, kind)
        except (RuntimeError, ValueError) as exc:
            first = _first_line(parser_output, exc)
            raise URDFError(f"gripper.urdf: cannot load the geometry of {str(self.urdf_path)!r} ({first})") from None

    def visual_geometry(self) -> pin.GeometryModel:
        """Pinocchio's visual geometry model of the hand (meshes resolved, the hand's subtree only)."""
        return self._geometry(pin.GeometryType.VISUAL)

    @functools.cached_property
    def kinematics(self) -> HandKinematics:
        """The CasADi kinematics, built on first use."""
        return HandKinematics(self)

    # -- the model's joints and the posture's extras -------------------------------------------------
    def model_q(self, q: FloatArray) -> FloatArray:
        """Every joint's angle (the free model's ``q``, coupled joints included) from the coordinates ``q``."""
        return np.asarray(self.mimic_matrix @ np.asarray(q, float) + self.mimic_offset)

    def joint_values(self, q: FloatArray) -> dict[str, float]:
        """Every joint's angle by name [rad] or [m], coupled joints included."""
        qm = self.model_q(q)
        full = self.full_model
        return {full.names[j]: float(qm[full.joints[j].idx_q]) for j in range(1, full.njoints)}

    def assignments(self) -> list[tuple[int, ...]]:
        """The fingertip-to-contact assignments stage 2 tries: the fixed one, or every permutation."""
        n = len(self.tip_ids)
        return [self.assignment] if self.assignment is not None else list(itertools.permutations(range(n)))

    def tip_targets(self, points_m: FloatArray, normals: FloatArray) -> FloatArray:
        """(N, 3) where each fingertip's reference point goes for contacts at ``points_m`` with outward ``normals``.

        A sphere tip's centre is ``p + radius * n``; the other kinds' points are the contact itself, an
        ellipsoid's too: its centre's offset from the contact depends on how the tip is turned, which stage 2's
        rows (:func:`~graspopt.stage2.nlp.reach_constraints`) and :meth:`contact_targets` add.
        """
        return np.asarray(points_m, float) + self.tip_radii[:, None] * np.asarray(normals, float)

    @functools.cached_property
    def ellipsoid_tips(self) -> list[int]:
        """The ellipsoid fingertips."""
        return [i for i, t in enumerate(self.fingertips) if t.kind == "ellipsoid"]

    @functools.cached_property
    def prismatic_joints(self) -> tuple[str, ...]:
        """The model's prismatic joints (coupled ones included): their coordinates are in [m], torques in [N]."""
        full = self.full_model
        return tuple(full.names[j] for j in range(1, full.njoints) if joint_axis(full.joints[j])[0] == "prismatic")

    @functools.cached_property
    def prismatic_mask(self) -> NDArray[np.bool_]:
        """(nq,) which actuated joints are prismatic."""
        return np.array([name in self.prismatic_joints for name in self.joint_names], bool)

    @functools.cached_property
    def slides(self) -> tuple[tuple[int, int, float], ...]:
        """The fingertips' slide variables: ``(tip, axis, half length [m])`` per pad side and capsule segment.

        Stage 2 puts the reference point of tip ``i`` at ``ref + s * half * axis_k`` (``s`` in [-1, 1], the axis
        :attr:`tip_axes_local` ``[i, k]``): where on a pad or along a capsule's segment the contact lies.
        """
        return tuple((i, k, float(h)) for i, row in enumerate(self.tip_slides_m) for k, h in enumerate(row) if h > 0)

    @property
    def oriented_tips(self) -> list[int]:
        """The fingertips with a surface normal (declared points and pads)."""
        return [i for i, t in enumerate(self.fingertips) if t.kind in ("point", "pad")]

    @functools.cached_property
    def tip_hulls(self) -> dict[int, FloatArray]:
        """Per declared point with a normal cone, its link's hull vertices within :data:`FACE_REACH_M` of it.

        (K, 3) in the fingertip's frame, relative to the point [m] (:func:`~graspopt.hands.collision.near_hull`);
        a link without collision geometry gives none.
        """
        out = {}
        for i in self.oriented_tips:
            if self.tip_cones_rad[i] > 0:
                hull = near_hull(self.model, self.geometry, self.tip_ids[i], FACE_REACH_M).reshape(-1, 3)
                if len(hull):
                    out[i] = hull
        return out

    @functools.cached_property
    def face_tips(self) -> frozenset[int]:
        """The declared points with a normal cone that lie on a flat face of their link (inside it or on its rim).

        Those whose link near them (:attr:`tip_hulls`) lies below the point's declared plane to
        :data:`FACE_TOL_M`: the face's plane separates the link from an object wholly above it. Tilted so far
        that its link crosses the contact's tangent plane, such a face presses on an edge or a corner of the
        object, where the contact's normal is the face's own (:func:`graspopt.checks.posture.face_normals`).
        """
        return frozenset(
            i for i, hull in self.tip_hulls.items() if float((hull @ self.tip_normals_local[i]).max()) <= FACE_TOL_M
        )

    def normal_problems(self, angle_rad: FloatArray) -> list[str]:
        """What is wrong with the tips' normals, given each one's angle to its contact's inward normal [rad].

        A point's or pad's normal must oppose the contact's within its cone (:attr:`tip_cones_rad`) plus
        :data:`NORMAL_TOL_RAD`.
        """
        out = []
        for i in self.oriented_tips:
            cone = float(self.tip_cones_rad[i])
            if angle_rad[i] > cone + NORMAL_TOL_RAD:
                within = f" (its cone: {math.degrees(cone):.3g} deg)" if cone > 0 else ""
                out.append(
                    f"fingertip {self.fingertip_names[i]}'s normal {angle_rad[i]:.3g} rad off the contact's{within}"
                )
        return out

    def contact_targets(
        self, base_T: FloatArray, q: FloatArray, points_m: FloatArray, normals: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        """Where each fingertip's reference point must be for its contact at a posture, by Pinocchio.

        A sphere tip's centre at ``p + r n``, an ellipsoid's at ``p`` plus :func:`ellipsoid_offset` of its
        axes at the posture, a frame or point at ``p``, and a pad's
        centre where the contact's projection on its plane, clipped to the pad's
        rectangle, puts it: the distance from the pad's centre to that target is the
        contact's distance from the pad. A capsule's centre goes where ``p + r n``
        less the contact's projection on its segment (clipped to the segment) puts
        it: at that target, the segment's point nearest the contact is ``p + r n``,
        so the capsule touches the contact with its surface normal along ``-n``
        (on its side, ``n`` is normal to the segment; on an end cap, it points
        away from the segment's other end).

        Args:
            base_T: 4x4 ``world_T_base``.
            q: (nq,) the actuated joints [rad] or [m].
            points_m: (N, 3) each fingertip's contact [m], in fingertip order.
            normals: (N, 3) their outward surface normals.

        Returns:
            ``(targets (N, 3) [m], angle (N,) [rad])``: the angle between a point's or pad's
            normal and the contact's inward normal (0 for the other kinds).
        """
        targets = self.tip_targets(points_m, normals)
        angle = np.zeros(len(targets))
        if not self.oriented_tips and not self.slides and not self.ellipsoid_tips:
            return targets, angle
        self.pin_forward(q)
        R, t = base_T[:3, :3], base_T[:3, 3]
        for i in self.ellipsoid_tips:  # its centre where its surface, turned as it is, touches with normal -n
            axes = R @ self.data.oMf[self.tip_ids[i]].rotation
            targets[i] = points_m[i] + ellipsoid_offset(axes, self.tip_semi_axes[i], normals[i])
        for i in self.oriented_tips:
            n_t = R @ self.data.oMf[self.tip_ids[i]].rotation @ self.tip_normals_local[i]
            angle[i] = math.atan2(float(np.linalg.norm(np.cross(n_t, -normals[i]))), float(n_t @ -normals[i]))
        for i, k, half in self.slides:
            M = self.data.oMf[self.tip_ids[i]]
            axis = R @ M.rotation @ self.tip_axes_local[i, k]
            d = points_m[i] - (R @ M.translation + t)
            targets[i] = targets[i] - float(np.clip(d @ axis, -half, half)) * axis
        return targets, angle

    def torque_range_at(self, q: FloatArray) -> tuple[FloatArray, FloatArray]:
        """``(lower, upper)``, each (nq,): the torques each joint can apply at posture ``q`` [N m] ([N] prismatic).

        Its effort both ways (+-inf for an effort of 0 or inf: no limit). Where a position servo with a control
        range drives it (:attr:`servo_range`), what the servo's setpoints reach from ``q``: ``stiffness * (lo -
        q)`` to ``stiffness * (hi - q)``.
        """
        effort = np.asarray(self.effort, float)
        effort = np.where(np.isfinite(effort) & (effort > 0), effort, np.inf)  # 0 or inf: no limit (as the URDF's)
        lower, upper = -effort, effort.copy()
        if self.stiffness is None or not np.isfinite(self.servo_range).any():
            return lower, upper
        ranged = np.all(np.isfinite(self.servo_range), axis=1)
        k, q = self.stiffness[ranged], np.asarray(q, float)[ranged]
        lower[ranged] = np.maximum(lower[ranged], k * (self.servo_range[ranged, 0] - q))
        upper[ranged] = np.minimum(upper[ranged], k * (self.servo_range[ranged, 1] - q))
        return lower, upper

    def setpoints(self, q: FloatArray, tau_Nm: FloatArray) -> FloatArray | None:
        """Position setpoints ``q + tau / K`` of a position-controlled hand (None without stiffness)."""
        if self.stiffness is None:
            return None
        return np.asarray(q, float) + np.asarray(tau_Nm, float) / self.stiffness

    def posture_details(
        self, base_T: FloatArray, q: FloatArray, wrenches: FloatArray, points_m: FloatArray | None = None
    ) -> dict[str, Any]:
        """The :class:`~graspopt.results.posture.PostureResult` fields about coupled joints and stiffness.

        ``{"mimic", "mimic_tau_Nm", "stiffness_Nm_per_rad", "prismatic", "tendons"}``: the couplings, each
        coupled joint's own torque (Pinocchio, free model), the stiffness per coordinate, the
        prismatic joints (whose "torques" are forces in [N]) and each coupling tendon's limit and force
        (:meth:`tendon_forces`).
        """
        tau = self.pin_joint_torques(base_T, q, wrenches, points_m) if self.mimic else np.zeros(0)
        return {  # a coupling tendon couples its joints as a mimic: no tendons without one
            "mimic": self.mimic,
            "mimic_tau_Nm": np.array([tau[self.model_joint_names.index(mj.name)] for mj in self.mimic]),
            "stiffness_Nm_per_rad": self.stiffness,
            "prismatic": self.prismatic_joints,
            "tendons": self.tendon_forces(tau) if self.tendons else {},
        }

    # -- numeric reference (Pinocchio) --------------------------------------------------------
    def pin_forward(self, q: FloatArray) -> None:
        """Run Pinocchio's kinematics at ``q`` (frames and Jacobians, in the base frame)."""
        pin.computeJointJacobians(self.model, self.data, q)
        pin.framesForwardKinematics(self.model, self.data, q)

    def pin_tip_positions(self, base_T: FloatArray, q: FloatArray) -> FloatArray:
        """(N, 3) fingertip reference points (sphere tips: their centres) in the world, by Pinocchio."""
        self.pin_forward(q)
        R, t = base_T[:3, :3], base_T[:3, 3]
        return np.array([R @ self.data.oMf[f].translation + t for f in self.tip_ids])

    def pin_tip_normals(self, base_T: FloatArray, q: FloatArray) -> FloatArray:
        """(N, 3) outward normals of point and pad tips in the world (zero rows for the other kinds)."""
        self.pin_forward(q)
        R = base_T[:3, :3]
        return np.array(
            [R @ self.data.oMf[f].rotation @ n for f, n in zip(self.tip_ids, self.tip_normals_local, strict=True)]
        )

    def pin_contact_points(self, base_T: FloatArray, q: FloatArray, normals: FloatArray) -> FloatArray:
        """(N, 3) where each tip touches an object whose outward normals there are ``normals``: ``centre - r n``.

        For sphere tips (and points, pads and frames: their reference points), an ellipsoid's centre less
        :func:`ellipsoid_offset`; a capsule's contact depends on where along its segment it lies, which the
        normal alone does not say (:meth:`contact_targets`).
        """
        normals = np.asarray(normals, float)
        points = self.pin_tip_positions(base_T, q) - self.tip_radii[:, None] * normals
        for i in self.ellipsoid_tips:
            axes = base_T[:3, :3] @ self.data.oMf[self.tip_ids[i]].rotation
            points[i] -= ellipsoid_offset(axes, self.tip_semi_axes[i], normals[i])
        return points

    def pin_jacobians(self, base_T: FloatArray, q: FloatArray, points_m: FloatArray | None = None) -> list[FloatArray]:
        """6 x nq LOCAL_WORLD_ALIGNED fingertip Jacobians in the world, by Pinocchio.

        With ``points_m`` (N, 3) in the world, the Jacobian of each point rigidly
        attached to its fingertip's link (the contact point of a sphere tip);
        without, of the tips' reference points.
        """
        self.pin_forward(q)
        return _world_jacobians(self.model, self.data, self.tip_ids, base_T, points_m)

    def pin_torques(
        self, base_T: FloatArray, q: FloatArray, wrenches: FloatArray, points_m: FloatArray | None = None
    ) -> FloatArray:
        """Actuator torques ``tau = sum_i J_i(p_i)^T w_i`` (plus :meth:`spring_torques`) by Pinocchio.

        ``wrenches`` (N, 6) = [f; m] per fingertip; ``points_m``: where each force acts (the contacts; default the
        tips' reference points).
        """
        Js = self.pin_jacobians(base_T, q, points_m)
        return np.asarray(sum(J.T @ w for J, w in zip(Js, wrenches, strict=True))) + self.spring_torques(q)

    def pin_joint_torques(
        self, base_T: FloatArray, q: FloatArray, wrenches: FloatArray, points_m: FloatArray | None = None
    ) -> FloatArray:
        """Every joint's own torque (coupled joints included, in :attr:`model_joint_names` order), by Pinocchio.

        Computed on the model without the coupling at :meth:`model_q`, the springs' torques
        (:meth:`spring_joint_torques`) included; the actuator torques are ``mimic_matrix.T @`` these.
        """
        full = self.full_model
        Js = self._free_jacobians(base_T, q, points_m)
        tau = sum((J.T @ np.asarray(w, float) for J, w in zip(Js, wrenches, strict=True)), np.zeros(full.nv))
        return np.array([tau[full.joints[j].idx_v] for j in range(1, full.njoints)]) + self.spring_joint_torques(q)

    def pin_one_way_rows(self, base_T: FloatArray, q: FloatArray, points_m: FloatArray) -> list[FloatArray]:
        """Per fingertip, ``(k, 6)``: ``sign * tau_own`` of each joint of :attr:`one_way` per unit of its wrench.

        The rows of the free model's Jacobian at the contact ``points_m[i]`` (Pinocchio), times the sign: the
        one-way couplings' torques are ``sum_i rows_i @ w_i`` (each must be >= 0).
        """
        full = self.full_model
        cols = [full.joints[full.getJointId(name)].idx_v for name in self.one_way]
        signs = np.array([float(s) for s in self.one_way.values()])
        return [signs[:, None] * J[:, cols].T for J in self._free_jacobians(base_T, q, points_m)]

    def _free_jacobians(self, base_T: FloatArray, q: FloatArray, points_m: FloatArray | None) -> list[FloatArray]:
        """Per fingertip, the 6 x nv Jacobian of the model without the coupling, at ``points_m`` (or its tip)."""
        full, data, qm = self.full_model, self.full_data, self.model_q(q)
        pin.computeJointJacobians(full, data, qm)
        pin.framesForwardKinematics(full, data, qm)
        fids = [full.getFrameId(self.model.frames[f].name) for f in self.tip_ids]
        return _world_jacobians(full, data, fids, base_T, points_m)

    def tendon_ends_for(
        self, base_T: FloatArray, q: FloatArray, wrenches: FloatArray, points_m: FloatArray
    ) -> dict[str, str]:
        """Per coupling tendon, the limit whose push carries its follower's own torque under ``wrenches``.

        The torques by Pinocchio, every joint free (:meth:`pin_joint_torques`); a follower the wrenches leave
        unloaded is left out (any end holds it).
        """
        own = self.pin_joint_torques(base_T, q, wrenches, points_m)
        tol = 1e-9 + 1e-6 * float(np.abs(own).max(initial=0.0))
        return {  # F c is the follower's torque, and F >= 0 pushes at the lower limit
            name: "lower" if force > 0 else "upper"
            for name, (_, force) in self.tendon_forces(own).items()
            if abs(force * self.tendons[name].follower_coef) > tol
        }

    def tendon_forces(self, own_Nm: FloatArray) -> dict[str, tuple[str, float]]:
        """Per coupling tendon, ``(the limit it rests on, its limit force F)`` that carries its follower's torque.

        ``own_Nm``: every joint's own torque (:meth:`pin_joint_torques`). ``F = tau_f / c`` (the follower's own
        torque over its coefficient in the tendon): >= 0 at the lower limit and <= 0 at the upper one when the
        coupling is loaded its way (:func:`~graspopt.checks.posture.coupling_problems`). In the tendon's force
        unit: [N] for a length in [m] (the Shadow hand's coefficients are [m/rad]), [N m] for a dimensionless
        tendon over revolute joints.
        """
        return {
            name: (self.tendon_ends[name], float(own_Nm[self.model_joint_names.index(t.follower)]) / t.follower_coef)
            for name, t in self.tendons.items()
        }

    def pin_manipulability(self, base_T: FloatArray, q: FloatArray) -> list[float]:
        """Normalised manipulability of each finger, from Pinocchio's Jacobians."""
        out = []
        for i, J in enumerate(self.pin_jacobians(base_T, q)):
            fj = self.finger_joints[i]
            Jv = J[:3, fj]
            A = Jv @ Jv.T if len(fj) >= 3 else Jv.T @ Jv
            out.append(math.sqrt(max(np.linalg.det(A), 0.0)) / self.reach_m[i] ** min(len(fj), 3))
        return out


def _world_jacobians(
    model: pin.Model, data: pin.Data, frames: Sequence[int], base_T: FloatArray, points_m: FloatArray | None
) -> list[FloatArray]:
    """6 x nv LOCAL_WORLD_ALIGNED Jacobians of ``frames`` in the world (kinematics already run), at ``points_m``.

    With ``points_m`` (N, 3), each point rigidly attached to its frame's link: ``v_p = v_o + w x (p - o)``.
    """
    R, t = base_T[:3, :3], base_T[:3, 3]
    out = []
    for i, f in enumerate(frames):
        J = pin.getFrameJacobian(model, data, f, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED).reshape(6, model.nv)
        Jv, Jw = R @ J[:3], R @ J[3:]
        if points_m is not None:
            Jv = Jv - pin.skew(np.asarray(points_m[i], float) - (R @ data.oMf[f].translation + t)) @ Jw
        out.append(np.vstack([Jv, Jw]))
    return out


def ellipsoid_offset(axes: FloatArray, semi_axes_m: FloatArray, normal: FloatArray) -> FloatArray:
    """From an ellipsoid's point of outward normal ``-normal`` to its centre: ``R A^2 R^T n / |A R^T n|`` [m].

    Args:
        axes: 3x3 ``R``, the ellipsoid's axes (columns) in the world.
        semi_axes_m: ``(a, b, c)`` along them [m] (``A = diag(a, b, c)``).
        normal: the object's outward unit normal ``n`` at the contact (the ellipsoid's is ``-n`` there).
    """
    A = np.asarray(semi_axes_m, float)
    local = A * (np.asarray(axes, float).T @ np.asarray(normal, float))
    return np.asarray(axes @ (A * local) / np.linalg.norm(local))


def geom_tips(tips: Sequence[FingertipSpec], hand: MjcfHand | None) -> list[FingertipSpec]:
    """The fingertips with each ``geom`` tip made the sphere, capsule or ellipsoid tip of its MJCF geom.

    Raises:
        GripperError: a geom tip on a URDF hand, a geom the hand does not have (the valid ones listed) or of
            another shape, or a ``frame`` or ``link`` that is not the geom's body.
    """
    out = []
    for tip in tips:
        if tip.kind != "geom":
            out.append(tip)
            continue
        field = "gripper.fingertips"
        if hand is None:
            raise GripperError(f"{field}: geom tip {tip.geom!r}: geoms name fingertips of MJCF hands only "
                               "(for a URDF, give radius, and axis and length for a capsule; radii and rpy for an "
                               "ellipsoid)", field=field)  # fmt: skip
        made = hand.tip_geoms.get(tip.geom)
        if made is None:
            kind = hand.geom_types.get(tip.geom)
            why = f"is a {kind}" if kind else "is not a geom of the hand"
            raise GripperError(f"{field}: geom {tip.geom!r} {why}; a geom tip is a sphere, capsule or ellipsoid: "
                               f"{', '.join(sorted(hand.tip_geoms)) or 'none'}", field=field)  # fmt: skip
        if (tip.frame or tip.link) not in ("", made.link):
            raise GripperError(f"{field}: geom {tip.geom!r} is on {made.link!r}, not {tip.frame or tip.link!r}",
                               field=field)  # fmt: skip
        out.append(dataclasses.replace(made, name=tip.label))
    return out


def _tip_axes(tip: FingertipSpec) -> tuple[FloatArray, FloatArray]:
    """A fingertip's two axes in its frame: a pad's (or point's) in-plane axes, a capsule's segment and 0."""
    if tip.normal is not None:
        return tip.pad_axes()
    if tip.kind == "capsule" and tip.axis is not None:
        return np.asarray(tip.axis, float), np.zeros(3)
    return np.zeros(3), np.zeros(3)


def _tip_slides(tip: FingertipSpec) -> tuple[float, float]:
    """How far a fingertip's reference point may slide along its two axes [m] (:attr:`Gripper.tip_slides_m`)."""
    if tip.kind == "pad" and tip.size_m is not None:
        return 0.5 * tip.size_m[0], 0.5 * tip.size_m[1]
    return 0.5 * tip.length_m, 0.0


def _servo_stiffness(gripper: Gripper, given: Mapping[str, float], by_user: bool) -> None:
    """An MJCF hand's stiffness: its servos' (and ``[gripper] stiffness``), the default for its motors.

    A motor has no position stiffness; it gets the default effort / deflection rather than rigid.
    """
    if gripper.stiffness is None:
        return
    default = np.asarray(gripper.effort, float) / default_deflections(gripper.prismatic_mask, gripper.nq)
    missing = np.array([n not in given for n in gripper.joint_names])
    gripper.stiffness = np.where(missing, default, gripper.stiffness)
    user = "; [gripper] stiffness where given" if by_user else ""
    motors = f"; the others effort / {DEFAULT_DEFLECTION_RAD:g} rad" if missing.any() else ""
    gripper.stiffness_source = f"the MJCF's position servos (kp gear^2){user}{motors}"


def _normal_cone_rad(tip: FingertipSpec, joints: int) -> float:
    """A tip's normal cone [rad]: a point's stated ``cone``, else the default on a finger of fewer than 3 joints."""
    if tip.kind != "point":
        return 0.0
    if tip.cone_deg is not None:
        return math.radians(tip.cone_deg)
    return math.radians(DEFAULT_POINT_CONE_DEG) if joints < 3 else 0.0


def torque_limits_Nm(gripper: Gripper, options: PostureOptions) -> FloatArray:
    """``effort_fraction * effort_j`` per joint [N m]; inf where there is no limit to enforce.

    A joint without a usable effort (0 or inf in the URDF), or every joint with
    ``torque_limits = false``, is unlimited.
    """
    effort = np.asarray(gripper.effort, float) * options.effort_fraction
    usable = np.isfinite(effort) & (effort > 0) & options.torque_limits
    return np.where(usable, effort, np.inf)
