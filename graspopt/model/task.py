"""The task: what the grasp must withstand (paper stage 03).

External force and moment act on the object at its centre of mass, in the
world frame, together with its weight ``m * g``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .validate import ranged_vector

FloatArray = NDArray[np.float64]

__all__ = ["Task"]


@dataclass(frozen=True)
class Task:
    """External load on the object at its COM, world frame.

    Attributes:
        force_N: external force [N] (without the weight).
        moment_Nm: external moment about the COM [N m].
        gravity_mps2: gravitational acceleration [m/s^2].
        maximize_force: a direction (normalised); when set, the task asks for the largest
            external force along it that the grasp can hold (capability
            synthesis) and ``force_N`` is the force acting besides it.
    """

    force_N: FloatArray = field(default_factory=lambda: np.zeros(3))
    moment_Nm: FloatArray = field(default_factory=lambda: np.zeros(3))
    gravity_mps2: FloatArray = field(default_factory=lambda: np.array([0.0, 0.0, -9.81]))
    maximize_force: FloatArray | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "force_N", ranged_vector("task.force", self.force_N))
        object.__setattr__(self, "moment_Nm", ranged_vector("task.moment", self.moment_Nm))
        object.__setattr__(self, "gravity_mps2", ranged_vector("task.gravity", self.gravity_mps2))
        if self.maximize_force is not None:
            d = ranged_vector("task.maximize_force", self.maximize_force)
            object.__setattr__(self, "maximize_force", d / np.linalg.norm(d))

    def external_wrench(self, mass_kg: float) -> FloatArray:
        """``[F_ext + m g ; M_ext]``: total external wrench on the object at its COM."""
        return np.concatenate([self.force_N + mass_kg * self.gravity_mps2, self.moment_Nm])

    def to_dict(self) -> dict[str, Any]:
        """The ``[task]`` table as understood."""
        d: dict[str, Any] = {
            "force": self.force_N.tolist(),
            "moment": self.moment_Nm.tolist(),
            "gravity": self.gravity_mps2.tolist(),
        }
        if self.maximize_force is not None:
            d["maximize_force"] = self.maximize_force.tolist()
        return d
