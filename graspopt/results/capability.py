"""What a grasp withstands at a posture: the wrench capability along one direction."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

__all__ = ["Capability"]


@dataclass(eq=False)
class Capability:
    """The capability of one grasp along one direction.

    The grasp holds ``w0 + alpha * direction`` with every contact wrench in its
    (shrunk) cone and every joint torque within its effort limit.

    Attributes:
        direction: unit 6-D wrench direction (force part first).
        w0_wrench: the wrench acting besides (the task's own, weight included).
        alpha: the largest magnitude held on top of ``w0`` [N, or N and N m];
            NaN when the solve failed.
        active: every constraint active at the optimum, binding first, by its dual
            (``joint NAME``, ``cone of contact K``, ``contact K loses contact``).
        forces_N: (N, 3) contact forces at the limit.
        torsions_Nm: (N,) torsions at the limit.
        joint_names: the joints of ``tau_Nm``.
        tau_Nm: (nq,) joint torques at the limit.
        status: ``success`` or ``failed``.
        solver_status: the conic solver's own status.
        solve_time: [s].
        two_stage_alpha: for a capability-optimal grasp, what the two-stage grasp held.
        synthesis: ``""`` at a fixed posture, ``"coupled"`` for capability synthesis.
    """

    direction: FloatArray
    w0_wrench: FloatArray
    alpha: float
    active: list[str]
    forces_N: FloatArray
    torsions_Nm: FloatArray
    joint_names: tuple[str, ...]
    tau_Nm: FloatArray
    status: str = "success"
    solver_status: str = ""
    solve_time: float = 0.0
    two_stage_alpha: float | None = None
    synthesis: str = ""

    @property
    def limiting(self) -> str:
        """The binding constraint (the first of :attr:`active`), or ``none``."""
        return self.active[0] if self.active else "none"

    @property
    def held_wrench(self) -> FloatArray:
        """``w0 + alpha d``: the wrench held at the limit."""
        return np.asarray(self.w0_wrench + self.alpha * self.direction)

    @property
    def torques_Nm(self) -> dict[str, float]:
        """Joint torques at the limit, by name."""
        return {n: float(v) for n, v in zip(self.joint_names, self.tau_Nm, strict=True)}

    def to_dict(self) -> dict[str, Any]:
        """The result file's ``capability`` block."""
        is_force = not np.any(self.direction[3:])  # exactly: the held wrench is computed from what is written
        out: dict[str, Any] = {
            "direction": (self.direction[:3] if is_force else self.direction).tolist(),
            "w0": self.w0_wrench.tolist(),
            "alpha": self.alpha,
            "held_wrench": self.held_wrench.tolist(),
            "limiting": self.limiting,
            "active": list(self.active),
            "forces": self.forces_N.tolist(),
            "torsions": self.torsions_Nm.tolist(),
            "torques": self.torques_Nm,
            "status": self.status,
            "solver_status": self.solver_status,
            "time_s": self.solve_time,
        }
        if self.two_stage_alpha is not None:
            out["two_stage_alpha"] = self.two_stage_alpha
        if self.synthesis:
            out["synthesis"] = self.synthesis
        return out

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Capability:
        """The inverse of :meth:`to_dict`."""
        direction = np.array(d["direction"], float)
        if direction.shape == (3,):
            direction = np.concatenate([direction, np.zeros(3)])
        alpha = d["alpha"]
        return cls(
            direction=direction,
            w0_wrench=np.array(d["w0"], float),
            alpha=float("nan") if alpha is None else float(alpha),
            active=list(d["active"]),
            forces_N=np.array(d["forces"], float).reshape(-1, 3),
            torsions_Nm=np.array(d["torsions"], float),
            joint_names=tuple(d["torques"]),
            tau_Nm=np.array(list(d["torques"].values()), float),
            status=d["status"],
            solver_status=d.get("solver_status", ""),
            solve_time=float(d["time_s"]),
            two_stage_alpha=d.get("two_stage_alpha"),
            synthesis=d.get("synthesis", ""),
        )
