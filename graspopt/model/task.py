"""The task: what the grasp must withstand (paper stage 03).

External force and moment act on the object at its centre of mass, in the
world frame, together with its weight ``m * g``.

A **disturbance set** (``[task] disturbances``) lists further loads the grasp
must hold as well, each the whole load of one trial:

* ``"shake"``: six loads, each the task's own load with the weight turned to
  ``+x, -x, +y, -y, +z, -z`` of the object frame, of magnitude ``m |g|`` times
  ``disturbance_scale`` (or ``disturbance_force`` [N]: for a weightless object,
  or an absolute magnitude);
* a list of 6-vectors ``[Fx, Fy, Fz, Mx, My, Mz]`` (N, N m, object frame, about
  the centre of mass), each added to the task's own load (times ``disturbance_scale``).

Holding the listed loads covers their convex hull (the forces of a convex
combination of loads are the same combination of their forces, in the same
cones, within the same effort limits), not a ball of loads around them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import ProblemError
from .validate import ranged, ranged_vector

FloatArray = NDArray[np.float64]

__all__ = ["SHAKE_NAMES", "Task"]

#: the loads of ``disturbances = "shake"``, in order: the weight along each axis of the object frame
SHAKE_NAMES = ("+x", "-x", "+y", "-y", "+z", "-z")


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
        disturbances: ``"shake"``, a tuple of 6-vectors (object frame, about the COM, each added
            to the task's own load), or None (module docstring).
        disturbance_scale: multiplies the shake's magnitude, the weight (or the listed vectors); a
            ``disturbance_force_N`` is used as given.
        disturbance_force_N: the shake's magnitude [N] instead of the weight's (None: the weight).
    """

    force_N: FloatArray = field(default_factory=lambda: np.zeros(3))
    moment_Nm: FloatArray = field(default_factory=lambda: np.zeros(3))
    gravity_mps2: FloatArray = field(default_factory=lambda: np.array([0.0, 0.0, -9.81]))
    maximize_force: FloatArray | None = None
    disturbances: str | tuple[tuple[float, ...], ...] | None = None
    disturbance_scale: float = 1.0
    disturbance_force_N: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "force_N", ranged_vector("task.force", self.force_N))
        object.__setattr__(self, "moment_Nm", ranged_vector("task.moment", self.moment_Nm))
        object.__setattr__(self, "gravity_mps2", ranged_vector("task.gravity", self.gravity_mps2))
        if self.maximize_force is not None:
            d = ranged_vector("task.maximize_force", self.maximize_force)
            object.__setattr__(self, "maximize_force", d / np.linalg.norm(d))
        object.__setattr__(self, "disturbance_scale", ranged("task.disturbance_scale", self.disturbance_scale))
        if self.disturbance_force_N is not None:
            force = ranged("task.disturbance_force", self.disturbance_force_N)
            object.__setattr__(self, "disturbance_force_N", force)
        object.__setattr__(self, "disturbances", _disturbances(self.disturbances))
        if self.disturbances is None:
            return
        if self.maximize_force is not None:
            raise ProblemError(
                "task.disturbances",
                "a disturbance set and maximize_force cannot go together: capability synthesis asks for the "
                "largest load along one direction, a set for the loads it must hold",
            )
        if self.disturbance_force_N is not None and self.disturbances != "shake":
            raise ProblemError(
                "task.disturbance_force",
                'disturbance_force sets the magnitude of disturbances = "shake"; listed loads carry their own',
                value=self.disturbance_force_N,
            )

    @property
    def has_disturbances(self) -> bool:
        """A disturbance set is given."""
        return self.disturbances is not None

    def disturbance_loads(self, mass_kg: float) -> list[tuple[str, FloatArray]]:
        """The set's loads, in order: ``(name, [F; M])``, each the whole load of one trial (empty without a set).

        In this task's frame (the object frame once :meth:`Environment.task_in_object` turned it), about the
        centre of mass.

        Raises:
            ProblemError: a shake of a weightless object without ``disturbance_force``.
        """
        if self.disturbances is None:
            return []
        own = self.external_wrench(mass_kg)
        if self.disturbances != "shake":
            return [
                (f"load {k + 1}", own + self.disturbance_scale * np.asarray(v, float))
                for k, v in enumerate(self.disturbances)
            ]
        size = self.disturbance_force_N
        if size is None:
            size = self.disturbance_scale * mass_kg * float(np.linalg.norm(self.gravity_mps2))
        if not size > 0.0:
            raise ProblemError(
                "task.disturbance_force",
                "a shake of a weightless object needs its magnitude: set [task] disturbance_force [N]",
            )
        out = []
        for name in SHAKE_NAMES:
            w = np.concatenate([self.force_N, self.moment_Nm])
            w["xyz".index(name[1])] += size if name[0] == "+" else -size
            out.append((f"shake {name}", w))
        return out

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
        if self.disturbances is not None:
            d["disturbances"] = (
                self.disturbances if isinstance(self.disturbances, str) else [list(v) for v in self.disturbances]
            )
            d["disturbance_scale"] = self.disturbance_scale
            if self.disturbance_force_N is not None:
                d["disturbance_force"] = self.disturbance_force_N
        return d


def _disturbances(value: Any) -> str | tuple[tuple[float, ...], ...] | None:
    """``[task] disturbances``: None, ``"shake"`` or a non-empty list of 6-vectors (validated)."""
    if value is None:
        return None
    if isinstance(value, str):
        if value != "shake":
            raise ProblemError(
                "task.disturbances",
                f'expected "shake" or a list of [Fx, Fy, Fz, Mx, My, Mz], got {value!r}',
                value=value,
                allowed=("shake",),
            )
        return value
    if not isinstance(value, (list, tuple)) or not value:
        raise ProblemError(
            "task.disturbances", f'expected "shake" or a non-empty list of 6-vectors, got {value!r}', value=value
        )
    out = []
    for k, v in enumerate(value):
        if isinstance(v, (str, bytes, dict)) or not hasattr(v, "__len__") or len(v) != 6:
            raise ProblemError(f"task.disturbances[{k}]", f"expected 6 numbers [N, N m], got {v!r}", value=v)
        f = ranged_vector(f"task.disturbances[{k}][0:3]", list(v[:3]), 3, "task.force")
        m = ranged_vector(f"task.disturbances[{k}][3:6]", list(v[3:]), 3, "task.moment")
        out.append(tuple(float(x) for x in (*f, *m)))
    return tuple(out)
