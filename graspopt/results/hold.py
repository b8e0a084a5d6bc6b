"""How one posture holds each load of a disturbance set (``[task] disturbances``).

A :class:`LoadHold` is one load's answer at the posture: the fingertips' forces
that hold it, the joint torques they need, how much of the effort that uses
and, for a passive hold, how far the object is predicted to move. A
:class:`HoldReport` gathers a posture's loads with what the hold shares: the
mode and, for a passive hold, the joint setpoints and both stiffnesses.

Frames and units: wrenches ``[F; M]`` in the object frame about the centre of
mass [N, N m]; forces on the object, per fingertip (fingertip order, as the
posture's torques) [N]; torques per actuator [N m] (prismatic: [N]).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

__all__ = ["HOLD_MODES", "ContactStiffness", "HoldReport", "LoadHold"]

#: the hold modes a report can have
HOLD_MODES = ("passive", "reactive")


@dataclass(frozen=True)
class ContactStiffness:
    """The contacts' stiffness of a passive hold's model (the same at every contact).

    Attributes:
        normal_N_per_m: along the contact normal.
        tangential_N_per_m: in the tangent plane.
        torsional_Nm_per_rad: about the normal (soft contacts).
    """

    normal_N_per_m: float
    tangential_N_per_m: float
    torsional_Nm_per_rad: float

    def to_dict(self) -> dict[str, float]:
        return {
            "normal": self.normal_N_per_m,
            "tangential": self.tangential_N_per_m,
            "torsional": self.torsional_Nm_per_rad,
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> ContactStiffness:
        return cls(float(d["normal"]), float(d["tangential"]), float(d["torsional"]))


@dataclass(eq=False)
class LoadHold:
    """One load of the set at one posture.

    Attributes:
        name: the load's name (``shake +x``, ``load 2`` ...).
        wrench: (6,) the whole load on the object in that trial, ``[F; M]`` [N, N m].
        forces_N: (N, 3) each fingertip's force on the object [N] (fingertip order).
        torsions_Nm: (N,) each fingertip's torsion about its contact normal [N m] (0 unless soft).
        tau_Nm: (nq,) the actuator torques those forces need, ``sum_i J_i^T [f_i; t_i n_i]``.
        max_effort_use: ``max_j |tau_j| / (effort_fraction * effort_j)``; at most 1 when held.
        held: the forces lie in their cones with the squeeze margin and the torques within effort.
        displacement_m: (6,) the object's predicted small motion under the load, ``[translation [m];
            rotation [rad]]`` (passive holds; zeros for reactive ones, whose hand does not yield).
        reason: why the load is not held (empty when held).
    """

    name: str
    wrench: FloatArray
    forces_N: FloatArray
    torsions_Nm: FloatArray
    tau_Nm: FloatArray
    max_effort_use: float
    held: bool
    displacement_m: FloatArray = field(default_factory=lambda: np.zeros(6))
    reason: str = ""

    def __post_init__(self) -> None:
        for name in ("wrench", "forces_N", "torsions_Nm", "tau_Nm", "displacement_m"):
            setattr(self, name, np.array(getattr(self, name), dtype=float, order="C"))

    @property
    def translation_m(self) -> float:
        """The predicted displacement of the centre of mass [m]."""
        return float(np.linalg.norm(self.displacement_m[:3]))

    @property
    def rotation_deg(self) -> float:
        """The predicted rotation [deg]."""
        return math.degrees(float(np.linalg.norm(self.displacement_m[3:])))

    def to_dict(self, joint_names: tuple[str, ...]) -> dict[str, Any]:
        """The result file's entry (``torques`` by actuator)."""
        return {
            "name": self.name,
            "wrench": self.wrench.tolist(),
            "forces": self.forces_N.tolist(),
            "torsions": self.torsions_Nm.tolist(),
            "torques": dict(zip(joint_names, self.tau_Nm.tolist(), strict=True)),
            "max_effort_use": _finite_or_none(self.max_effort_use),
            "displacement": self.translation_m,
            "rotation_deg": self.rotation_deg,
            "twist": self.displacement_m.tolist(),
            "held": self.held,
            "reason": self.reason,
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any], joint_names: tuple[str, ...]) -> LoadHold:
        use = d["max_effort_use"]
        return cls(
            name=str(d["name"]),
            wrench=np.array(d["wrench"], float),
            forces_N=np.array(d["forces"], float).reshape(-1, 3),
            torsions_Nm=np.array(d["torsions"], float),
            tau_Nm=np.array([float(d["torques"][n]) for n in joint_names]),
            max_effort_use=math.inf if use is None else float(use),
            held=bool(d["held"]),
            displacement_m=np.array(d.get("twist", np.zeros(6)), float),
            reason=str(d.get("reason", "")),
        )


@dataclass(eq=False)
class HoldReport:
    """How a posture holds its disturbance set.

    Attributes:
        mode: ``passive`` or ``reactive`` (:data:`HOLD_MODES`).
        loads: one per load of the set, in the set's order.
        setpoints: (nq,) passive: the joint setpoints ``q + delta`` of the position controller
            (None for reactive holds).
        stiffness_Nm_per_rad: (nq,) passive: the joint stiffness the model used (inf: a rigid joint, left out
            of the file's ``stiffness``; None for reactive).
        contact_stiffness: passive: the contacts' stiffness the model used.
        stiffness_source: passive: where the joint stiffness came from (``[gripper] stiffness``, or the
            default ``effort / 0.1 rad``).
    """

    mode: str
    loads: list[LoadHold]
    setpoints: FloatArray | None = None
    stiffness_Nm_per_rad: FloatArray | None = None
    contact_stiffness: ContactStiffness | None = None
    stiffness_source: str = ""

    @property
    def held(self) -> bool:
        """Every load held."""
        return all(load.held for load in self.loads)

    @property
    def max_effort_use(self) -> float:
        """The largest effort use over the loads."""
        return max((load.max_effort_use for load in self.loads), default=0.0)

    def first_unheld(self) -> LoadHold | None:
        """The first load not held (None when all are)."""
        return next((load for load in self.loads if not load.held), None)

    def to_dict(self, joint_names: tuple[str, ...]) -> dict[str, Any]:
        """The posture's ``hold`` entry (its loads go to the posture's ``disturbances``)."""
        out: dict[str, Any] = {
            "mode": self.mode,
            "held": self.held,
            "max_effort_use": _finite_or_none(self.max_effort_use),
        }
        if self.setpoints is not None:
            out["setpoints"] = dict(zip(joint_names, self.setpoints.tolist(), strict=True))
        if self.stiffness_Nm_per_rad is not None:  # a rigid joint (infinite stiffness) is left out
            k = self.stiffness_Nm_per_rad
            out["stiffness"] = {n: float(v) for n, v in zip(joint_names, k, strict=True) if math.isfinite(v)}
            out["stiffness_source"] = self.stiffness_source
        if self.contact_stiffness is not None:
            out["contact_stiffness"] = self.contact_stiffness.to_dict()
        return out

    @classmethod
    def from_dict(cls, d: dict[str, Any], loads: list[dict[str, Any]], joint_names: tuple[str, ...]) -> HoldReport:
        """The inverse of :meth:`to_dict`, with the posture's ``disturbances`` as ``loads``."""

        def per_joint(key: str, missing: float = math.nan) -> FloatArray | None:
            return None if key not in d else np.array([float(d[key].get(n, missing)) for n in joint_names])

        contact = d.get("contact_stiffness")
        return cls(
            mode=str(d["mode"]),
            loads=[LoadHold.from_dict(x, joint_names) for x in loads],
            setpoints=per_joint("setpoints"),
            stiffness_Nm_per_rad=per_joint("stiffness", math.inf),  # a joint left out is rigid
            contact_stiffness=None if contact is None else ContactStiffness.from_dict(contact),
            stiffness_source=str(d.get("stiffness_source", "")),
        )


def _finite_or_none(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None
