"""What a posture must hold besides the task: the disturbance set and the hold mode, as stage 2 reads them.

:class:`HoldSpec` is the problem's ``[task] disturbances`` turned into the object
frame (each load the whole wrench of one trial, about the centre of mass) with
``[solve] hold``; :class:`~graspopt.model.problem.Problem` gives it to stage 2 in
``PostureOptions.hold``, so every posture any path verifies is checked against
the whole set (:mod:`graspopt.stage2.hold`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .task import Task

FloatArray = NDArray[np.float64]

__all__ = ["HoldSpec"]


@dataclass(frozen=True)
class HoldSpec:
    """A disturbance set and how the hand holds it.

    Attributes:
        mode: ``passive`` or ``reactive`` (``[solve] hold``).
        names: the loads' names, in the set's order.
        loads: per load, ``[F; M]`` [N, N m], object frame, about the centre of mass: the whole load.
        task_wrench: the task's own load, the same way.
    """

    mode: str
    names: tuple[str, ...]
    loads: tuple[tuple[float, ...], ...]
    task_wrench: tuple[float, ...]

    @classmethod
    def of(cls, task_in_object: Task, mass_kg: float, mode: str) -> HoldSpec | None:
        """The spec of a task already turned into the object frame (None without a disturbance set)."""
        loads = task_in_object.disturbance_loads(mass_kg)
        if not loads:
            return None
        own = task_in_object.external_wrench(mass_kg)
        return cls(
            mode,
            tuple(name for name, _ in loads),
            tuple(tuple(float(x) for x in w) for _, w in loads),
            tuple(float(x) for x in own),
        )

    def wrenches(self) -> list[tuple[str, FloatArray]]:
        """``(name, [F; M])`` per load, as arrays."""
        return [(n, np.array(w, float)) for n, w in zip(self.names, self.loads, strict=True)]
