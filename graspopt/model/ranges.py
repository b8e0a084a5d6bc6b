"""The accepted range of every magnitude in a problem file, stated once.

Every checker (:func:`graspopt.model.validate.ranged` and
:func:`~graspopt.model.validate.ranged_vector`) reads :data:`RANGES`, and
docs/INTERFACE.md's table of accepted ranges lists each of its rows (a test
compares the two), so the documentation and the code cannot disagree. A value
outside its range is bad input (:class:`~graspopt.errors.ProblemError` naming
the field and the range: exit status 2); inside, graspopt gives an answer.

The ranges hold what a robotics engineer grasps, with room: objects from 0.1 mm
to 10 m and from a milligram to 100 t, forces up to 10 MN. Besides them, five
checks tie magnitudes together: :data:`MAX_CONTACT_LOAD_N`,
:data:`MAX_OFFSET_SIZES` and ``min_contact_distance`` at most the object's
extent (in :mod:`graspopt.model.problem`), :data:`MAX_RADII_RATIO` (in
:mod:`graspopt.objects.shapes`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["MAX_CONTACT_LOAD_N", "MAX_OFFSET_SIZES", "MAX_RADII_RATIO", "RANGES", "Range", "fmt"]


def fmt(x: float) -> str:
    """A range bound as the docs write it: ``10``, ``0.01``, ``1e-4``, ``1e7``, ``2147483647``, ``6.2832``."""
    if x != 0 and abs(math.log10(abs(x))) >= 4 and math.log10(abs(x)) % 1 == 0:
        return f"{'-' if x < 0 else ''}1e{round(math.log10(abs(x)))}"
    if x == int(x):
        return str(int(x))
    return f"{x:.5g}"


@dataclass(frozen=True)
class Range:
    """The accepted values of one problem-file key.

    Attributes:
        low: the smallest value accepted.
        high: the largest value accepted.
        unit: the unit (``m``, ``N``, ...; ``""`` for pure numbers).
        zero: 0 is also accepted (``torsion = 0``: no torsion), below ``low``.
        per: ``value`` (a number), ``component`` (each of a vector's) or ``magnitude`` (a vector's length).
        integer: an integer.
        also: a word also accepted (``"auto"``), for the docs and the messages.
    """

    low: float
    high: float
    unit: str = ""
    zero: bool = False
    per: str = "value"
    integer: bool = False
    also: str = ""

    def contains(self, value: float) -> bool:
        """Whether ``value`` is accepted."""
        return (self.low <= value <= self.high) or (self.zero and value == 0.0)

    @property
    def span(self) -> str:
        """The range without its unit, as the docs' table gives it (``1e-4 to 10``)."""
        span = f"{fmt(self.low)} to {fmt(self.high)}"
        if self.integer:
            span = f"an integer from {span}"
        elif self.low == 0.0 and self.per == "magnitude":
            span = f"at most {fmt(self.high)}"
        if self.zero:
            span = f"0, or {span}"
        if self.also:
            span = f"{span}, or {self.also}"
        if self.per == "component":
            return f"each component {span}"
        if self.per == "magnitude":
            return f"magnitude {span}"
        return span

    @property
    def text(self) -> str:
        """The range in words with its unit, as the error messages give it (``1e-4 to 10 m``)."""
        if not self.unit:
            return self.span
        if self.also:  # the unit goes with the numbers: '0 to 1e7 N, or "auto"'
            return self.span.replace(f", or {self.also}", f" {self.unit}, or {self.also}")
        return f"{self.span} {self.unit}"

    def row(self, key: str) -> str:
        """The docs' table row of ``key``: ``| `key` | unit | range |``."""
        return f"| `{key}` | {self.unit or '-'} | {self.span} |"


#: lengths of the object, the fingertips, the solve options [m]
LENGTH = Range(1e-4, 10.0, "m")
#: positions in the object frame [m]
POSITION = Range(-10.0, 10.0, "m", per="component")
#: positions in the robot's (world) frame [m]
WORLD_POSITION = Range(-100.0, 100.0, "m", per="component")
#: roll, pitch, yaw: within one turn either way (a value in degrees is refused)
ANGLE = Range(-2 * math.pi, 2 * math.pi, "rad", per="component")
#: counts of starts and kept answers
COUNT = Range(1, 1000, integer=True)

#: every magnitude of a problem file, by its key (``object.radius``); vectors per component or by magnitude
RANGES: dict[str, Range] = {
    # [object]
    "object.radius": LENGTH,
    "object.height": LENGTH,
    "object.radii": Range(1e-4, 10.0, "m", per="component"),
    "object.size": Range(1e-4, 10.0, "m", per="component"),
    "object.exponents": Range(0.1, 1.0, per="component"),
    "object.position": POSITION,
    "object.rpy": ANGLE,
    "object.com": POSITION,
    "object.mass": Range(1e-6, 1e5, "kg"),
    "object.weight": Range(1e-5, 1e7, "N"),
    "object.density": Range(0.1, 1e5, "kg/m^3"),
    "object.scale": Range(1e-6, 1e3),
    "object.file": Range(1e-4, 10.0, "m"),  # a mesh's size: the largest side of its bounding box, scaled
    # [task]
    "task.force": Range(0.0, 1e7, "N", per="magnitude"),
    "task.moment": Range(0.0, 1e8, "N m", per="magnitude"),
    "task.gravity": Range(0.0, 100.0, "m/s^2", per="magnitude"),
    "task.maximize_force": Range(1e-6, 1e7, per="magnitude"),
    "task.disturbance_scale": Range(1e-6, 1e3),
    "task.disturbance_force": Range(1e-6, 1e7, "N"),
    # [contact]
    "contact.mu": Range(0.01, 10.0, zero=True),
    "contact.torsion": Range(1e-4, 10.0, "m", zero=True),
    "contact.safety": Range(1.0, 10.0),
    # [gripper]
    "gripper.fingertips[i].radius": LENGTH,
    "gripper.fingertips[i].length": LENGTH,
    "gripper.fingertips[i].point": POSITION,
    "gripper.fingertips[i].size": Range(1e-4, 10.0, "m", per="component"),
    "gripper.fingertips[i].radii": Range(1e-4, 10.0, "m", per="component"),
    "gripper.fingertips[i].rpy": ANGLE,
    "gripper.effort": Range(1e-4, 1e5, "N m (prismatic: N)"),
    "gripper.stiffness": Range(1e-3, 1e7, "N m/rad (prismatic: N/m)"),
    # [solve]
    "solve.contacts": Range(2, 16, integer=True),
    "solve.seed": Range(0, 2**31 - 1, integer=True),
    "solve.starts": COUNT,
    "solve.candidates": Range(1, 100, integer=True),
    "solve.posture_starts": COUNT,
    "solve.postures": Range(1, 100, integer=True),
    "solve.grasps": Range(1, 64, integer=True),
    "solve.min_contact_distance": Range(0.0, 10.0, "m"),
    "solve.clearance": Range(0.0, 10.0, "m"),
    "solve.min_normal_force": Range(0.0, 1e7, "N", also='"auto"'),
    "solve.manipulability_floor": Range(0.0, 1.0),
    "solve.effort_fraction": Range(1e-3, 1.0),
    # [environment]
    "environment.world_T_object.position": WORLD_POSITION,
    "environment.world_T_object.rpy": ANGLE,
    "environment.table.point": WORLD_POSITION,
    "environment.approach.max_angle_deg": Range(0.0, 180.0, "deg"),
}

#: the contact forces a load calls for on its object, ``max(|F + m g|, |M_c| / L)`` (``M_c`` the moment
#: about the shape's centre, ``L`` its characteristic length), at most this [N]: the largest force and
#: the largest weight together; beyond it the round-off of the forces nears the checks' equilibrium
#: tolerance (1e-8 N; 2e7 N of load leaves ~2e-9 N)
MAX_CONTACT_LOAD_N = 2e7
#: a primitive (or a mesh) lies at most this many of its characteristic lengths from the object frame's
#: origin, and its centre of mass at most this many from the shape: farther, the unit coordinates lose the
#: digits the optimisers and the force-closure test need (stage 1 failed at 1.7e5, solved at 1e4); place a
#: far object with ``[environment] world_T_object``
MAX_OFFSET_SIZES = 1e3
#: an ellipsoid's or superquadric's largest radius at most this many times its smallest (IPOPT failed on
#: every start at 1e4, solved at 1e3; a box or cylinder takes any sizes in range)
MAX_RADII_RATIO = 1e3
