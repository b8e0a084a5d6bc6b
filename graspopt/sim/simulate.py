"""``simulate(result)``: a returned grasp in MuJoCo under its task, or shaken (:mod:`graspopt.sim.protocols`)."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import SimulationError
from ..hands.gripper import Gripper
from ..results.grasp import GraspResult
from .protocols import Load, ServoOptions, Trial, run_trial, shake_loads
from .scene import SimOptions, build_scene

FloatArray = NDArray[np.float64]

__all__ = ["PROTOCOLS", "SimReport", "simulate"]

#: the protocols :func:`simulate` runs
PROTOCOLS = ("task", "shake")


@dataclass
class SimReport:
    """What the simulation of one posture found.

    Attributes:
        posture: the posture's index in the result.
        protocol: ``task`` or ``shake``.
        trials: one per load.
        planned_forces_N: per fingertip, the force the plan has it apply on the object.
        notes: what the scene approximated.
        time_s: wall time [s].
    """

    posture: int
    protocol: str
    trials: list[Trial]
    planned_forces_N: FloatArray
    notes: list[str] = field(default_factory=list)
    time_s: float = 0.0

    @property
    def held(self) -> bool:
        """Every trial held."""
        return all(t.held for t in self.trials)

    def to_dict(self) -> dict[str, Any]:
        return {
            "posture": self.posture,
            "protocol": self.protocol,
            "held": self.held,
            "held_rate": sum(t.held for t in self.trials) / max(len(self.trials), 1),
            "planned_forces": self.planned_forces_N.tolist(),
            "trials": [t.to_dict() for t in self.trials],
            "notes": list(self.notes),
            "time_s": self.time_s,
        }


def simulate(
    result: GraspResult,
    posture: int = 0,
    protocol: str = "task",
    options: SimOptions | None = None,
    servo: ServoOptions | None = None,
    gripper: Gripper | None = None,
) -> SimReport:
    """Simulate a returned grasp's posture under ``protocol`` (``task`` or ``shake``).

    Raises:
        SimulationError: no posture to simulate, an unknown protocol, or MuJoCo missing.
    """
    t0 = time.perf_counter()
    if protocol not in PROTOCOLS:
        raise SimulationError(
            f"simulate: unknown protocol {protocol!r}; allowed: {', '.join(PROTOCOLS)}", what="protocol"
        )
    if result.contacts is None or not result.postures:
        raise SimulationError(f"simulate: the result ({result.status}) has no posture to simulate", what="posture")
    if not 0 <= posture < len(result.postures):
        raise SimulationError(
            f"simulate: posture {posture} out of range; the result has {len(result.postures)}", what="posture"
        )
    problem, post, c = result.problem, result.postures[posture], result.contacts
    gripper = gripper or Gripper.from_spec(problem.gripper)
    scene = build_scene(gripper, problem.object, problem.contact, post.base_transform, post.q, options)
    order = list(post.assignment)
    held_wrench = problem.object_task().external_wrench(problem.object.mass_kg)  # at the centre of mass
    if protocol == "task":
        loads = [Load("task", held_wrench)]
    else:
        loads = shake_loads(problem.object.mass_kg * float(np.linalg.norm(problem.task.gravity_mps2)))
    trials = [run_trial(scene, load, post.tau_Nm, gripper.effort, c.points_m[order], servo) for load in loads]
    return SimReport(posture, protocol, trials, c.forces_N[order], scene.notes, time.perf_counter() - t0)
