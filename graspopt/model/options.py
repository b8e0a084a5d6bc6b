"""How a problem is posed and solved: one options tree, validated in one place.

:class:`SolveOptions` is the problem file's ``[solve]`` table; it holds the
options of stage 1 (:class:`Stage1Options`) and stage 2
(:class:`PostureOptions`). Every field is validated in its dataclass, whether it
comes from a file or from code, and a bad one raises :class:`ProblemError`
naming the problem file's key (``solve.starts``).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import ProblemError
from .disturbances import HoldSpec
from .validate import boolean, choice, integer, number, ranged

__all__ = [
    "CHARTS",
    "HOLDS",
    "POSTURE_OBJECTIVES",
    "SOLVE_KEYS",
    "STABILITIES",
    "DESettings",
    "PostureOptions",
    "SolveOptions",
    "Stage1Options",
]

STABILITIES = ("force_closure", "equilibrium")
FloatArray = NDArray[np.float64]
#: ``min_normal_force = "auto"``: every contact carries at least this share of the external force's magnitude
AUTO_SQUEEZE = 0.2
CHARTS = ("cartesian", "spherical")
POSTURE_OBJECTIVES = ("max_torque", "sum_squares")
#: how a hand holds a disturbance set: one setpoint for all loads, or each load its own command
HOLDS = ("passive", "reactive")


@dataclass(frozen=True)
class DESettings:
    """Differential-evolution settings (scipy's names).

    Attributes:
        popsize: population multiplier (population = popsize * D).
        maxiter: generations.
        mutation: differential weight (range gives dithering).
        recombination: crossover probability.
    """

    popsize: int = 12
    maxiter: int = 40
    mutation: tuple[float, float] = (0.5, 1.0)
    recombination: float = 0.7

    def __post_init__(self) -> None:
        integer("solve.de.popsize", self.popsize, 1)
        integer("solve.de.maxiter", self.maxiter, 1)
        number("solve.de.recombination", self.recombination, 0.0, "in [0, 1]")


@dataclass(frozen=True)
class Stage1Options:
    """How stage 1 is posed and solved.

    Attributes:
        n_contacts: number of contacts N (>= 2).
        stability: ``force_closure`` (default) or ``equilibrium``.
        min_contact_distance_m: smallest distance between two contacts [m].
        chart: ``cartesian`` (chart-free, default) or ``spherical`` (smooth shapes).
        starts: number K of IPOPT starts seeded by DE.
        seed: random seed.
        de: differential-evolution settings; default by shape: a light search on
            one smooth patch (popsize 8, 20 generations), a wider one where the
            sampler also picks faces or caps (popsize 15, 40 generations).
        max_candidates: distinct local optima kept.
        agree: stop starting IPOPT once this many starts reached the best
            objective so far (0: run all ``starts``).
        epsilon_linf: also compute the L-infinity Ferrari-Canny epsilon of the
            best contact set (a 6-D hull of a Minkowski sum: ~0.1 s for two soft
            contacts); the L1 epsilon is always computed.
        min_normal_force: the squeeze margin, the least normal force every contact
            carries [N], or ``"auto"``: :data:`AUTO_SQUEEZE` of the external force
            (weight included), so that it scales with the load (:meth:`normal_floor_N`);
            0 is the paper's least-force formulation.
        wrench_margin: a ball of extra wrenches the grasp must also resist; only 0 (the
            squeeze margin is the margin graspopt builds).
    """

    n_contacts: int = 2
    stability: str = "force_closure"
    min_contact_distance_m: float = 0.01
    chart: str = "cartesian"
    starts: int = 4
    seed: int = 0
    de: DESettings | None = None
    max_candidates: int = 5
    agree: int = 2
    epsilon_linf: bool = False
    min_normal_force: float | str = "auto"
    wrench_margin: float = 0.0

    def __post_init__(self) -> None:
        if self.min_normal_force != "auto":
            object.__setattr__(self, "min_normal_force", ranged("solve.min_normal_force", self.min_normal_force))
        if number("solve.wrench_margin", self.wrench_margin, 0.0, ">= 0") != 0.0:
            raise ProblemError(
                "solve.wrench_margin",
                "only 0 is supported: the margin graspopt builds is the squeeze (min_normal_force)",
                value=self.wrench_margin,
            )
        ranged("solve.contacts", self.n_contacts)
        choice("solve.stability", self.stability, STABILITIES)
        choice("solve.coordinates", self.chart, CHARTS)
        object.__setattr__(
            self, "min_contact_distance_m", ranged("solve.min_contact_distance", self.min_contact_distance_m)
        )
        ranged("solve.starts", self.starts)
        ranged("solve.seed", self.seed)
        ranged("solve.candidates", self.max_candidates)
        integer("solve.agree", self.agree, 0)
        boolean("solve.epsilon_linf", self.epsilon_linf)

    def normal_floor_N(self, wrench: FloatArray) -> float:
        """The least normal force of every contact [N] under the external wrench ``[F; M]``.

        ``"auto"``: :data:`AUTO_SQUEEZE` of ``|F|`` (the weight included).
        """
        if self.min_normal_force == "auto":
            return AUTO_SQUEEZE * float(np.linalg.norm(np.asarray(wrench, float)[:3]))
        return float(self.min_normal_force)


@dataclass(frozen=True)
class PostureOptions:
    """How stage 2 is posed and solved.

    Attributes:
        objective: ``max_torque`` (default) or ``sum_squares``.
        starts: IPOPT starts per fingertip-to-contact assignment.
        max_postures: distinct postures kept.
        clearance_m: smallest distance of the collision spheres from the object [m].
        manipulability_floor: lower bound of each finger's normalised manipulability.
        torque_limits: ``|tau_j| <= effort_fraction * effort_j`` is a constraint
            (default); ``False`` reports the torques without limiting them.
        effort_fraction: the share of each URDF effort limit a posture may use,
            in (0, 1]: the torque safety margin (1: the rated effort itself).
        seed: random seed.
        de: differential-evolution settings.
        agree: per assignment, stop starting IPOPT once this many verified
            postures reached the best objective (0: run all ``starts``).
        hold: the disturbance set every posture must hold, and how (set by
            :class:`~graspopt.model.problem.Problem` from ``[task] disturbances`` and
            ``[solve] hold``; None without a set). Not a ``[solve]`` key of its own.
    """

    objective: str = "max_torque"
    starts: int = 4
    max_postures: int = 3
    clearance_m: float = 0.001
    manipulability_floor: float = 0.05
    torque_limits: bool = True
    effort_fraction: float = 1.0
    seed: int = 0
    de: DESettings = field(default_factory=lambda: DESettings(popsize=6, maxiter=10))
    agree: int = 2
    hold: HoldSpec | None = None

    def __post_init__(self) -> None:
        choice("solve.posture_objective", self.objective, POSTURE_OBJECTIVES)
        ranged("solve.posture_starts", self.starts)
        ranged("solve.postures", self.max_postures)
        object.__setattr__(self, "clearance_m", ranged("solve.clearance", self.clearance_m))
        object.__setattr__(
            self, "manipulability_floor", ranged("solve.manipulability_floor", self.manipulability_floor)
        )
        boolean("solve.torque_limits", self.torque_limits)
        object.__setattr__(self, "effort_fraction", ranged("solve.effort_fraction", self.effort_fraction))
        ranged("solve.seed", self.seed)
        integer("solve.agree", self.agree, 0)


#: the ``[solve]`` keys: file key -> (which options, attribute)
SOLVE_KEYS: dict[str, tuple[str, str]] = {
    "stability": ("stage1", "stability"),
    "min_contact_distance": ("stage1", "min_contact_distance_m"),
    "seed": ("both", "seed"),
    "contacts": ("stage1", "n_contacts"),
    "coordinates": ("stage1", "chart"),
    "starts": ("stage1", "starts"),
    "candidates": ("stage1", "max_candidates"),
    "epsilon_linf": ("stage1", "epsilon_linf"),
    "min_normal_force": ("stage1", "min_normal_force"),
    "wrench_margin": ("stage1", "wrench_margin"),
    "posture": ("solve", "posture"),
    "simulate": ("solve", "simulate"),
    "grasps": ("solve", "grasps"),
    "hold": ("solve", "hold"),
    "posture_objective": ("stage2", "objective"),
    "posture_starts": ("stage2", "starts"),
    "postures": ("stage2", "max_postures"),
    "clearance": ("stage2", "clearance_m"),
    "manipulability_floor": ("stage2", "manipulability_floor"),
    "torque_limits": ("stage2", "torque_limits"),
    "effort_fraction": ("stage2", "effort_fraction"),
}


@dataclass(frozen=True)
class SolveOptions:
    """The ``[solve]`` table: both stages' options and whether stage 2 runs.

    Attributes:
        stage1: stage-1 options.
        stage2: stage-2 options.
        posture: run stage 2 (needs N equal to the number of fingertips).
        simulate: simulate the best posture in MuJoCo under the task (``graspopt[sim]``;
            the result's ``simulation``).
        grasps: verified grasps wanted that differ in contacts and hand pose (the result's ``grasps``,
            best first; the top-level fields are the first's).
        hold: how the hand holds a disturbance set (``[task] disturbances``; else unused):
            ``passive`` (one joint setpoint of a position-controlled hand for every load, the default)
            or ``reactive`` (each load its own forces and torque command).
    """

    stage1: Stage1Options = field(default_factory=Stage1Options)
    stage2: PostureOptions = field(default_factory=PostureOptions)
    posture: bool = True
    simulate: bool = False
    grasps: int = 1
    hold: str = "passive"

    def __post_init__(self) -> None:
        boolean("solve.posture", self.posture)
        boolean("solve.simulate", self.simulate)
        ranged("solve.grasps", self.grasps)
        choice("solve.hold", self.hold, HOLDS)

    @property
    def seed(self) -> int:
        """The random seed of both stages."""
        return self.stage1.seed

    def with_seed(self, seed: int) -> SolveOptions:
        """The same options with another seed for both stages."""
        return replace(self, stage1=replace(self.stage1, seed=seed), stage2=replace(self.stage2, seed=seed))

    @classmethod
    def from_table(cls, table: dict[str, Any], n_contacts: int, posture: bool) -> SolveOptions:
        """Options from a ``[solve]`` table (keys of :data:`SOLVE_KEYS`, already checked).

        Args:
            table: the table.
            n_contacts: N when the table does not say.
            posture: whether stage 2 runs when the table does not say.
        """
        parts: dict[str, dict[str, Any]] = {"stage1": {"n_contacts": n_contacts}, "stage2": {}, "solve": {}}
        parts["solve"]["posture"] = posture
        for key, value in table.items():
            where, attr = SOLVE_KEYS[key]
            for part in ("stage1", "stage2") if where == "both" else (where,):
                parts[part][attr] = value
        return cls(Stage1Options(**parts["stage1"]), PostureOptions(**parts["stage2"]), **parts["solve"])

    def to_dict(self) -> dict[str, Any]:
        """The ``[solve]`` table as understood, every default filled in."""
        out: dict[str, Any] = {}
        for key, (where, attr) in SOLVE_KEYS.items():
            holder = {"stage1": self.stage1, "both": self.stage1, "stage2": self.stage2, "solve": self}[where]
            out[key] = getattr(holder, attr)
        return out
