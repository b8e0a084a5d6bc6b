"""The paper's two case studies as problems (also in ``examples/`` as files).

A sphere of radius 0.05 m and weight 5 N, soft-finger contacts with
``mu = 0.9`` and torsion coefficient 0.005 m, grasped by the paper's
two-finger gripper. Case 1 adds an external force of 10 N along +Y; case 2 is
the weight alone.
"""

from __future__ import annotations

from typing import Any

from ..errors import ProblemError
from .problem import Problem

__all__ = ["CASE_STUDIES", "case_study"]

_BASE: dict[str, Any] = {
    "object": {"shape": "sphere", "radius": 0.05, "weight": 5.0},
    "contact": {"model": "soft", "mu": 0.9, "torsion": 0.005, "safety": 1.25, "limit_surface": "decoupled"},
    "gripper": {"urdf": "two_finger"},
}
#: the paper's formulation: decoupled soft-finger limits, no squeeze margin, no wrench ball
PAPER_SOLVE: dict[str, Any] = {"min_normal_force": 0.0, "wrench_margin": 0.0}

#: name -> (title, task table)
CASE_STUDIES: dict[str, tuple[str, dict[str, Any]]] = {
    "case1_force_and_weight": ("case 1: 10 N along +Y while lifting the weight", {"force": [0.0, 10.0, 0.0]}),
    "case2_weight_only": ("case 2: the weight alone", {"force": [0.0, 0.0, 0.0]}),
}


def case_study(name: str, **solve: Any) -> Problem:
    """The problem of case study ``name`` (a key of :data:`CASE_STUDIES`)."""
    if name not in CASE_STUDIES:
        raise ProblemError(
            "case",
            f"unknown case study {name!r}; known: {', '.join(CASE_STUDIES)}",
            value=name,
            allowed=tuple(CASE_STUDIES),
        )
    return Problem.from_dict({**_BASE, "task": CASE_STUDIES[name][1], "solve": {**PAPER_SOLVE, **solve}})
