"""One hand posture reaching a contact set (stage 2)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..model.hand import MimicJoint
from ..rotations import pose_from_zyx, zyx_from_matrix
from .hold import HoldReport

FloatArray = NDArray[np.float64]

__all__ = ["PostureResult"]


@dataclass(eq=False)
class PostureResult:
    """A posture: the hand's base pose, its joint angles and torques.

    The base is kept as a position and ZYX Euler angles (the optimiser's
    parametrisation, ``world_R_base = Rz(yaw) Ry(pitch) Rx(roll)``) and given as a
    4x4 too; joints as ``q`` in the model's order with their names.

    A hand with coupled (mimic) joints has one coordinate per actuator: ``q``,
    ``tau_Nm`` and ``effort_Nm`` are per actuator (a coupled joint's torque is
    summed into its actuator's, times its multiplier), while :attr:`joints` and
    :attr:`torques` give every joint of the model, coupled ones included, and
    :attr:`actuator_torques` the actuators'. Without coupled joints the two
    coincide.

    Attributes:
        joint_names: the hand's actuated joints (one per coordinate), in the model's order.
        q: (nq,) joint angles [rad] (or [m] for prismatic joints).
        base_position_m: (3,) the URDF root link's origin in the world [m].
        base_zyx_rad: (3,) its orientation as (yaw, pitch, roll) [rad].
        tau_Nm: (nq,) actuator torques ``tau = sum_i J_i(p_i)^T [f_i; m_i]`` [N m].
        effort_Nm: (nq,) the effort limits the torques answer to [N m].
        assignment: contact index of each fingertip, in fingertip order.
        fingertip_error_m: largest fingertip-to-contact distance [m] (Pinocchio).
        clearance_m: smallest distance from the object to any part that must not touch it [m].
        manipulability: per finger, normalised.
        objective: the stage-2 objective's value.
        time_s: solve time [s].
        mimic: the hand's coupled joints (``q_j = multiplier * q_master + offset``).
        mimic_tau_Nm: each coupled joint's own torque [N m], in ``mimic`` order.
        stiffness_Nm_per_rad: (nq,) the actuators' stiffness (inf: rigid), or None
            for a torque-controlled hand; gives :attr:`setpoints`.
        prismatic: the hand's prismatic joints (coupled ones included): their coordinate is
            in [m], their "torque" and effort are forces in [N] (a stiffness in [N/m]).
        hold: how the posture holds the task's disturbance set (None without one); a passive
            hold's setpoints are :attr:`setpoints`.
        tendons: an MJCF hand's coupling tendons, by name: ``(the limit it rests on, its limit force)``, the
            force >= 0 at the lower limit and <= 0 at the upper one (in the tendon's force unit: [N] for a length
            in [m]; :meth:`~graspopt.hands.gripper.Gripper.tendon_forces`).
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
    mimic: tuple[MimicJoint, ...] = ()
    mimic_tau_Nm: FloatArray = field(default_factory=lambda: np.zeros(0))
    stiffness_Nm_per_rad: FloatArray | None = None
    prismatic: tuple[str, ...] = ()
    hold: HoldReport | None = None
    tendons: dict[str, tuple[str, float]] = field(default_factory=dict)

    def unit(self, joint: str) -> tuple[str, str]:
        """``(coordinate unit, torque unit)`` of a joint: ``("m", "N")`` prismatic, ``("rad", "N m")`` revolute."""
        return ("m", "N") if joint in self.prismatic else ("rad", "N m")

    def __post_init__(self) -> None:
        # own C-ordered copies (as ContactSet's): figures computed from them do not depend on a solver's layout
        for name in ("q", "base_position_m", "base_zyx_rad", "tau_Nm", "effort_Nm", "mimic_tau_Nm"):
            setattr(self, name, np.array(getattr(self, name), dtype=float, order="C"))
        if self.stiffness_Nm_per_rad is not None:
            self.stiffness_Nm_per_rad = np.array(self.stiffness_Nm_per_rad, dtype=float, order="C")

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
        """Every joint's angle by name, coupled joints included (after the actuated ones)."""
        out = {n: float(v) for n, v in zip(self.joint_names, self.q, strict=True)}
        for mj in self.mimic:
            out[mj.name] = mj.multiplier * out[mj.master] + mj.offset
        return out

    @property
    def torques(self) -> dict[str, float]:
        """Every joint's own torque by name [N m], coupled joints included (after the actuated ones).

        An actuator's own joint carries its actuator torque less what the joints coupled to it take.
        """
        out = self.actuator_torques
        for mj, tau in zip(self.mimic, self.mimic_tau_Nm, strict=True):
            out[mj.master] -= mj.multiplier * float(tau)
        out.update({mj.name: float(tau) for mj, tau in zip(self.mimic, self.mimic_tau_Nm, strict=True)})
        return out

    @property
    def actuator_torques(self) -> dict[str, float]:
        """The actuators' torques by name [N m]: ``tau_Nm``, a coupled joint's torque summed into its actuator's."""
        return {n: float(v) for n, v in zip(self.joint_names, self.tau_Nm, strict=True)}

    @property
    def setpoints(self) -> dict[str, float] | None:
        """Position setpoints of a position-controlled hand, by actuator (None without stiffness).

        A passive hold's own (:attr:`HoldReport.setpoints`, chosen for every load of the set);
        else ``q + tau / K``.
        """
        if self.hold is not None and self.hold.setpoints is not None:
            return {n: float(v) for n, v in zip(self.joint_names, self.hold.setpoints, strict=True)}
        if self.stiffness_Nm_per_rad is None:
            return None
        sp = self.q + self.tau_Nm / self.stiffness_Nm_per_rad
        return {n: float(v) for n, v in zip(self.joint_names, sp, strict=True)}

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
        """The result file's posture entry.

        ``joints`` and ``torques`` name every joint of the model; a hand with
        coupled joints adds ``mimic`` (each coupled joint's actuator, multiplier
        and offset) and ``actuator_torques``; a stiffness adds ``stiffness`` and
        ``setpoints`` (per actuator).
        """
        out: dict[str, Any] = {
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
        if self.mimic:
            out["mimic"] = {mj.name: mj.to_dict() for mj in self.mimic}
            out["actuator_torques"] = self.actuator_torques
        if self.stiffness_Nm_per_rad is not None:
            k = self.stiffness_Nm_per_rad
            out["stiffness"] = {n: float(v) for n, v in zip(self.joint_names, k, strict=True) if np.isfinite(v)}
            out["setpoints"] = self.setpoints
        if self.prismatic:
            out["prismatic"] = list(self.prismatic)
        if self.tendons:
            out["tendons"] = {t: {"limit": limit, "force": force} for t, (limit, force) in self.tendons.items()}
        if self.hold is not None:
            out["hold"] = self.hold.to_dict(self.joint_names)
            out["disturbances"] = [load.to_dict(self.joint_names) for load in self.hold.loads]
        return out

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> PostureResult:
        """The inverse of :meth:`to_dict` (an effort or a clearance written as ``null``: infinite)."""
        mimic = tuple(
            MimicJoint(name, m["joint"], float(m["multiplier"]), float(m["offset"]))
            for name, m in d.get("mimic", {}).items()
        )
        coupled = {mj.name for mj in mimic}
        names = tuple(n for n in d["joints"] if n not in coupled)
        tau = d.get("actuator_torques", d["torques"])
        stiffness = None
        if "stiffness" in d:
            stiffness = np.array([float(d["stiffness"].get(n, np.inf)) for n in names])
        return cls(
            joint_names=names,
            q=np.array(d["q"], float),
            base_position_m=np.array(d["base_position"], float),
            base_zyx_rad=np.array(d["base_zyx"], float),
            tau_Nm=np.array([tau[n] for n in names], float),
            effort_Nm=np.array([_infinite_if_null(d["effort"][n]) for n in names], float),
            assignment=[int(a) for a in d["assignment"]],
            fingertip_error_m=float(d["fingertip_error"]),
            clearance_m=_infinite_if_null(d["clearance"]),
            manipulability=[float(v) for v in d["manipulability"]],
            objective=float(d["objective"]),
            time_s=float(d["time_s"]),
            mimic=mimic,
            mimic_tau_Nm=np.array([float(d["torques"][mj.name]) for mj in mimic]),
            stiffness_Nm_per_rad=stiffness,
            prismatic=tuple(str(n) for n in d.get("prismatic", ())),
            hold=None if "hold" not in d else HoldReport.from_dict(d["hold"], d.get("disturbances", []), names),
            tendons={str(t): (str(v["limit"]), float(v["force"])) for t, v in d.get("tendons", {}).items()},
        )


def _infinite_if_null(value: Any) -> float:
    """A figure the file wrote as ``null`` (JSON has no infinity) read back as infinity."""
    return math.inf if value is None else float(value)
