"""One hand posture reaching a contact set (stage 2)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..rotations import pose_from_zyx, zyx_from_matrix

FloatArray = NDArray[np.float64]

__all__ = ["PostureResult"]


@dataclass(eq=False)
class PostureResult:
    """A posture: the hand's base pose, its joint angles and torques.

    The base is kept as a position and ZYX Euler angles (the optimiser's
    parametrisation, ``world_R_base = Rz(yaw) Ry(pitch) Rx(roll)``) and given as a
    4x4 too; joints as ``q`` in the model's order with their names.

    Attributes:
        joint_names: the hand's joints, in the model's order.
        q: (nq,) joint angles [rad] (or [m] for prismatic joints).
        base_position_m: (3,) the URDF root link's origin in the world [m].
        base_zyx_rad: (3,) its orientation as (yaw, pitch, roll) [rad].
        tau_Nm: (nq,) joint torques ``tau = sum_i J_i^T [f_i; m_i]`` [N m].
        effort_Nm: (nq,) the effort limits the torques answer to [N m].
        assignment: contact index of each fingertip, in fingertip order.
        fingertip_error_m: largest fingertip-to-contact distance [m] (Pinocchio).
        clearance_m: smallest distance from the object to any part that must not touch it [m].
        manipulability: per finger, normalised.
        objective: the stage-2 objective's value.
        time_s: solve time [s].
    """

    joint_names: tuple[str, ...]
    q: FloatArray
    base_position_m: FloatArray
    base_zyx_rad: FloatArray
    tau_Nm: FloatArray
    effort_Nm: FloatArray
    assignment: list[int]
    fingertip_error_m: float
    clearance_m: float
    manipulability: list[float]
    objective: float = 0.0
    time_s: float = 0.0

    @classmethod
    def from_transform(cls, base_transform: FloatArray, **fields: Any) -> PostureResult:
        """A posture whose base is given as a 4x4 ``world_T_base``."""
        T = np.asarray(base_transform, float)
        return cls(base_position_m=T[:3, 3].copy(), base_zyx_rad=zyx_from_matrix(T[:3, :3]), **fields)

    @property
    def base_transform(self) -> FloatArray:
        """4x4 ``world_T_base`` of the URDF root link."""
        return pose_from_zyx(self.base_position_m, self.base_zyx_rad)

    @property
    def base_vector(self) -> FloatArray:
        """``[x, y, z, yaw, pitch, roll]``, the optimiser's base variables."""
        return np.concatenate([self.base_position_m, self.base_zyx_rad])

    @property
    def joints(self) -> dict[str, float]:
        """Joint angles by name."""
        return {n: float(v) for n, v in zip(self.joint_names, self.q, strict=True)}

    @property
    def torques(self) -> dict[str, float]:
        """Joint torques by name [N m]."""
        return {n: float(v) for n, v in zip(self.joint_names, self.tau_Nm, strict=True)}

    @property
    def max_abs_torque(self) -> float:
        """``max_j |tau_j|`` [N m]."""
        return float(np.max(np.abs(self.tau_Nm), initial=0.0))

    @property
    def effort_use(self) -> FloatArray:
        """``|tau_j| / effort_j`` per joint: at most 1 within the limits."""
        return np.asarray(np.abs(self.tau_Nm) / np.maximum(self.effort_Nm, 1e-300))

    @property
    def within_effort(self) -> bool:
        """Every joint torque within its effort limit (relative tolerance 1e-6)."""
        return bool(np.all(np.abs(self.tau_Nm) <= self.effort_Nm * (1 + 1e-6)))

    def to_dict(self) -> dict[str, Any]:
        """The result file's posture entry."""
        return {
            "base_transform": self.base_transform.tolist(),
            "base_position": self.base_position_m.tolist(),
            "base_zyx": self.base_zyx_rad.tolist(),
            "q": self.q.tolist(),
            "joints": self.joints,
            "torques": self.torques,
            "effort": dict(zip(self.joint_names, self.effort_Nm.tolist(), strict=True)),
            "max_abs_torque": self.max_abs_torque,
            "max_effort_use": float(np.max(self.effort_use, initial=0.0)),
            "assignment": list(self.assignment),
            "fingertip_error": self.fingertip_error_m,
            "clearance": self.clearance_m,
            "manipulability": list(self.manipulability),
            "objective": self.objective,
            "time_s": self.time_s,
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> PostureResult:
        """The inverse of :meth:`to_dict`."""
        names = tuple(d["joints"])
        return cls(
            joint_names=names,
            q=np.array(d["q"], float),
            base_position_m=np.array(d["base_position"], float),
            base_zyx_rad=np.array(d["base_zyx"], float),
            tau_Nm=np.array([d["torques"][n] for n in names], float),
            effort_Nm=np.array([d["effort"][n] for n in names], float),
            assignment=[int(a) for a in d["assignment"]],
            fingertip_error_m=float(d["fingertip_error"]),
            clearance_m=float(d["clearance"]),
            manipulability=[float(v) for v in d["manipulability"]],
            objective=float(d["objective"]),
            time_s=float(d["time_s"]),
        )
