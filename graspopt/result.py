"""Result dataclasses and the result JSON (``"format": "graspopt.result/1"``).

The JSON layout is fixed by INTERFACE.md; fields may be added, never changed.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .problem import Problem
from .synthesis import ContactSet

__all__ = ["FORMAT", "GraspResult", "PostureResult", "Timing", "to_jsonable"]

FORMAT = "graspopt.result/1"
STATUSES = ("success", "infeasible", "unreachable", "failed")


def to_jsonable(value: Any) -> Any:
    """Numpy scalars and arrays -> plain Python (full-precision floats)."""
    if isinstance(value, dict):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [to_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return to_jsonable(value.tolist())
    if isinstance(value, (np.floating, float)):
        v = float(value)
        return v if math.isfinite(v) else None
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value


@dataclass
class Timing:
    """Wall times in [s]."""

    total_s: float = 0.0
    stage1_s: float = 0.0
    stage2_s: float = 0.0
    build_s: float = 0.0

    def to_dict(self) -> dict[str, float]:
        return {"total_s": self.total_s, "stage1_s": self.stage1_s, "stage2_s": self.stage2_s, "build_s": self.build_s}


@dataclass
class PostureResult:
    """One gripper posture reaching a contact set (stage 2).

    Attributes:
        base_transform: 4x4 pose of the URDF root link in the world.
        joints: joint angles [rad] by name.
        torques: actuated joint torques [N m] by name, ``tau = sum J^T [f; m]``.
        assignment: contact index of each fingertip, in fingertip order.
        fingertip_error_m: largest fingertip-to-contact distance [m].
        clearance_m: smallest distance from the object to any part that must not touch it [m].
        manipulability: per finger.
        time_s: solve time [s].
        objective: the stage-2 objective value.
    """

    base_transform: np.ndarray
    joints: dict[str, float]
    torques: dict[str, float]
    assignment: list[int]
    fingertip_error_m: float
    clearance_m: float
    manipulability: list[float]
    time_s: float
    objective: float = 0.0

    @property
    def max_abs_torque(self) -> float:
        return max((abs(v) for v in self.torques.values()), default=0.0)

    def to_dict(self) -> dict[str, Any]:
        return {
            "base_transform": self.base_transform.tolist(),
            "joints": dict(self.joints),
            "torques": dict(self.torques),
            "max_abs_torque": self.max_abs_torque,
            "assignment": list(self.assignment),
            "fingertip_error": self.fingertip_error_m,
            "clearance": self.clearance_m,
            "manipulability": list(self.manipulability),
            "objective": self.objective,
            "time_s": self.time_s,
        }


@dataclass
class GraspResult:
    """Everything graspopt answers about one problem.

    Attributes:
        status: ``success``, ``infeasible``, ``unreachable`` or ``failed``.
        message: why, for any status but success (on success, notes such as symmetry).
        problem: the problem as solved.
        external_wrench: ``[F + m g ; M]`` on the object at its COM.
        contacts: the best contact set (None when stage 1 found none).
        candidates: all distinct stage-1 contact sets, best first.
        postures: postures for the chosen contact set, best first.
        capability: the wrench-capability block, when asked for.
        timing: wall times.
        stage1_time_s: stage-1 solve time.
        epsilon: Ferrari-Canny epsilon of the best contact set, if computed.
    """

    status: str
    message: str
    problem: Problem
    external_wrench: np.ndarray
    contacts: ContactSet | None = None
    candidates: list[ContactSet] = field(default_factory=list)
    postures: list[PostureResult] = field(default_factory=list)
    capability: dict[str, Any] | None = None
    timing: Timing = field(default_factory=Timing)

    @property
    def found(self) -> bool:
        """True for ``success``."""
        return self.status == "success"

    def to_dict(self) -> dict[str, Any]:
        """The result file as a JSON-ready mapping (INTERFACE.md)."""
        shape, chart = self.problem.object, self.problem.solve.coordinates
        c = self.contacts
        stage1: dict[str, Any] = {
            "objective": c.objective if c else None,
            "equilibrium_residual": c.equilibrium_residual if c else None,
            "force_closure": c.force_closure if c else False,
            "epsilon": c.epsilon if c else None,
            "epsilon_linf": c.epsilon_linf if c else None,
            "sigma_min": c.sigma_min if c else None,
            "candidates": [
                {
                    "objective": k.objective,
                    "force_closure": k.force_closure,
                    "epsilon": k.epsilon,
                    "contacts": k.to_json(shape, chart),
                }
                for k in self.candidates
            ],
            "time_s": self.timing.stage1_s,
        }
        out: dict[str, Any] = {
            "format": FORMAT,
            "status": self.status,
            "message": self.message,
            "problem": self.problem.to_dict(),
            "external_wrench": self.external_wrench.tolist(),
            "contacts": c.to_json(shape, chart) if c else [],
            "stage1": stage1,
            "postures": [p.to_dict() for p in self.postures],
            "timing": self.timing.to_dict(),
        }
        if self.capability is not None:
            out["capability"] = self.capability
        return to_jsonable(out)

    def to_json(self, indent: int | None = 2) -> str:
        """The result file's text."""
        return json.dumps(self.to_dict(), indent=indent, allow_nan=False)

    def write_json(self, path: str | Path) -> None:
        """Write the result file."""
        Path(path).write_text(self.to_json() + "\n", encoding="utf-8")
