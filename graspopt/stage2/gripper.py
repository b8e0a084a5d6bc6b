"""Grippers: a URDF loaded by Pinocchio, its limits, fingertips and collision model.

Pinocchio parses the URDF and is the kinematics reference: the ``pin_*``
methods compute fingertip positions, Jacobians and torques with Pinocchio
alone (the verifier's numbers); the optimisers use the CasADi functions of
:class:`~graspopt.stage2.kinematics.HandKinematics` built from the same model.

The gripper base (the URDF root link) floats in the world with 6 DOF (paper
stage 14); its pose is a 4x4 ``world_T_base``.
"""

from __future__ import annotations

import contextlib
import functools
import logging
import math
import os
import sys
import tempfile
import xml.etree.ElementTree as ET
from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from ..errors import FrameNotFound, GripperError, UnsupportedJoint, URDFError
from .collision import CollisionSample, collision_samples
from .kinematics import SUPPORTED_JOINTS, HandKinematics

FloatArray = NDArray[np.float64]

__all__ = ["Gripper"]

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


def mimic_joints(path: Path) -> list[str]:
    """Names of the joints that carry a ``<mimic>`` element (an XML parse: comments are not joints)."""
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise URDFError(f"gripper.urdf: cannot parse {str(path)!r} as XML ({exc})", path=str(path)) from None
    return [j.get("name", "?") for j in root.iter("joint") if j.find("mimic") is not None]


def _load_model(path: Path) -> pin.Model:
    if not path.is_file():
        raise URDFError(f"gripper.urdf: URDF file {str(path)!r} does not exist", path=str(path))
    mimic = mimic_joints(path)
    if mimic:
        raise UnsupportedJoint(
            f"gripper.urdf: mimic joints are not supported ({', '.join(mimic)}): graspopt treats every joint as "
            "independently actuated; replace the coupling by independent joints",
            joints=mimic,
        )
    try:
        with _captured_stderr() as parser_output:
            model = pin.buildModelFromUrdf(str(path))
    except (RuntimeError, ValueError) as exc:
        detail = " ".join(parser_output).strip().splitlines()
        first = detail[0].strip() if detail else (str(exc).strip().splitlines() or [type(exc).__name__])[0]
        raise URDFError(f"gripper.urdf: cannot parse {str(path)!r} as URDF ({first})", path=str(path)) from None
    bad = [
        f"{model.names[j]} ({model.joints[j].shortname()})"
        for j in range(1, model.njoints)
        if model.joints[j].nq != 1 or model.joints[j].nv != 1 or model.joints[j].shortname() not in SUPPORTED_JOINTS
    ]
    if bad:
        raise UnsupportedJoint(
            f"gripper.urdf: only 1-DOF revolute and prismatic joints are supported; got {', '.join(bad)}",
            joints=[b.split(" ")[0] for b in bad],
        )
    return model


class Gripper:
    """A gripper from a URDF: Pinocchio model, limits, fingertips and collision model.

    Args:
        urdf_path: the URDF file.
        fingertips: fingertip frame names, one per contact.
        sample_spacing_m: largest spacing of the collision spheres on boxes [m].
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
        self.model = _load_model(path)
        self.urdf_path = path.resolve()
        self.name = self.model.name
        self.data = self.model.createData()
        self.fingertips = tuple(fingertips)
        self.tip_ids = self._tip_frames()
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
            raise GripperError(
                "gripper.fingertips: a fingertip frame is fixed to the root link (no joint moves it)",
                field="gripper.fingertips",
            )
        self.reach_m = [self._chain_length(fid) for fid in self.tip_ids]
        self.size_m = max(self.reach_m) + max(
            float(np.linalg.norm(self.model.jointPlacements[fj0].translation))
            for fj0 in (self.model.supports[self.model.frames[f].parentJoint][1] for f in self.tip_ids)
        )
        self.geometry = pin.buildGeomFromUrdf(self.model, str(path), pin.GeometryType.COLLISION)
        tips = [(self.model.frames[f].parentJoint, self.model.frames[f].placement.translation) for f in self.tip_ids]
        self.samples: list[CollisionSample]
        self.samples, self.tip_exclusion_m = collision_samples(self.geometry, tips, sample_spacing_m, tip_exclusion_m)

    def _tip_frames(self) -> list[int]:
        if len(self.fingertips) < 2:
            raise GripperError(
                f"gripper.fingertips: need at least 2 fingertip frames, got {list(self.fingertips)}",
                field="gripper.fingertips",
            )
        names = [f.name for f in self.model.frames]
        for tip in self.fingertips:
            if tip not in names:
                raise FrameNotFound(tip, names, field="gripper.fingertips")
        return [self.model.getFrameId(tip) for tip in self.fingertips]

    def _chain_length(self, fid: int) -> float:
        """Sum of the link offsets from the finger's first joint to the fingertip [m]."""
        j = self.model.frames[fid].parentJoint
        chain = [k for k in self.model.supports[j] if k > 0]
        length = float(np.linalg.norm(self.model.frames[fid].placement.translation))
        for k in chain[1:]:
            length += float(np.linalg.norm(self.model.jointPlacements[k].translation))
        return length

    @functools.cached_property
    def kinematics(self) -> HandKinematics:
        """The CasADi kinematics, built on first use."""
        return HandKinematics(self)

    # -- numeric reference (Pinocchio) --------------------------------------------------------
    def pin_forward(self, q: FloatArray) -> None:
        """Run Pinocchio's kinematics at ``q`` (frames and Jacobians, in the base frame)."""
        pin.computeJointJacobians(self.model, self.data, q)
        pin.framesForwardKinematics(self.model, self.data, q)

    def pin_tip_positions(self, base_T: FloatArray, q: FloatArray) -> FloatArray:
        """(N, 3) fingertip positions in the world, by Pinocchio."""
        self.pin_forward(q)
        R, t = base_T[:3, :3], base_T[:3, 3]
        return np.array([R @ self.data.oMf[f].translation + t for f in self.tip_ids])

    def pin_jacobians(self, base_T: FloatArray, q: FloatArray) -> list[FloatArray]:
        """6 x nq LOCAL_WORLD_ALIGNED fingertip Jacobians in the world, by Pinocchio."""
        self.pin_forward(q)
        R = base_T[:3, :3]
        out = []
        for f in self.tip_ids:
            J = pin.getFrameJacobian(self.model, self.data, f, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
            out.append(np.vstack([R @ J[:3], R @ J[3:]]))
        return out

    def pin_torques(self, base_T: FloatArray, q: FloatArray, wrenches: FloatArray) -> FloatArray:
        """``tau = sum_i J_i^T w_i`` by Pinocchio; ``wrenches`` (N, 6) = [f; m] per fingertip."""
        return np.asarray(sum(J.T @ w for J, w in zip(self.pin_jacobians(base_T, q), wrenches, strict=True)))

    def pin_manipulability(self, base_T: FloatArray, q: FloatArray) -> list[float]:
        """Normalised manipulability of each finger, from Pinocchio's Jacobians."""
        out = []
        for i, J in enumerate(self.pin_jacobians(base_T, q)):
            fj = self.finger_joints[i]
            Jv = J[:3, fj]
            A = Jv @ Jv.T if len(fj) >= 3 else Jv.T @ Jv
            out.append(math.sqrt(max(np.linalg.det(A), 0.0)) / self.reach_m[i] ** min(len(fj), 3))
        return out
