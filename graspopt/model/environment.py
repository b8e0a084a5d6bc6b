"""Where the object is: its pose in the robot's (world) frame, a table, the hand's approach.

``[environment]`` in a problem file (all optional):

* ``world_T_object = { position = [x, y, z], rpy = [r, p, y] }`` (or a 4x4
  list of rows): the object's pose in the world (the robot's frame) [m, rad].
  The task's vectors (``[task]`` force, moment, gravity, ``maximize_force``)
  are given in the world and turned into the object frame, where graspopt
  solves; results keep the object frame and add the world's
  (:meth:`GraspResult.to_dict`, ``world``).
* ``table = { point = [...], normal = [...] }``: a support plane in the world
  that no part of the hand may cross (the normal points to the free side).
* ``approach = { axis = [...], max_angle_deg = 30, hand_axis = [0, 0, 1] }``:
  the hand's approach direction ``hand_axis`` (in the hand's base frame) must
  lie within ``max_angle_deg`` of ``axis`` (world).

Stage 2's NLPs take :meth:`Environment.parameters` (absent parts give rows
that always hold), so one built problem serves every environment.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import ProblemError
from ..rotations import rotation_rpy, rpy_from_rotation
from .task import Task
from .validate import check_keys, ranged, ranged_vector, vector

FloatArray = NDArray[np.float64]

__all__ = ["ENV_PARAMS", "ApproachCone", "Environment", "Plane", "environment_from_dict"]

#: length of :meth:`Environment.parameters`
ENV_PARAMS = 13
#: an absent table: a plane this far below the object [m] (unit lengths of the NLPs: far enough)
_FAR_M = 1e3


def _unit(field_name: str, value: Any) -> FloatArray:
    v = vector(field_name, value)
    if np.linalg.norm(v) == 0.0:
        raise ProblemError(field_name, "expected a non-zero direction, got [0, 0, 0]", value=v.tolist())
    return np.asarray(v / np.linalg.norm(v))


@dataclass(frozen=True)
class Plane:
    """A plane in the world: ``point_m`` on it, unit ``normal`` towards the free side."""

    point_m: FloatArray
    normal: FloatArray

    def to_dict(self) -> dict[str, Any]:
        return {"point": self.point_m.tolist(), "normal": self.normal.tolist()}


@dataclass(frozen=True)
class ApproachCone:
    """The hand's ``hand_axis`` (base frame) within ``max_angle_deg`` of ``axis`` (world)."""

    axis: FloatArray
    max_angle_deg: float
    hand_axis: FloatArray = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))

    def to_dict(self) -> dict[str, Any]:
        return {"axis": self.axis.tolist(), "max_angle_deg": self.max_angle_deg, "hand_axis": self.hand_axis.tolist()}


@dataclass(frozen=True)
class Environment:
    """The object's pose in the world, a table and an approach cone (see the module docstring)."""

    world_T_object: FloatArray = field(default_factory=lambda: np.eye(4))
    table: Plane | None = None
    approach: ApproachCone | None = None

    @property
    def placed(self) -> bool:
        """Whether the object frame differs from the world's."""
        return not np.allclose(self.world_T_object, np.eye(4), rtol=0.0, atol=0.0)

    def to_object(self, v_world: FloatArray) -> FloatArray:
        """A world direction in the object frame."""
        return np.asarray(self.world_T_object[:3, :3].T @ np.asarray(v_world, float))

    def task_in_object(self, task: Task) -> Task:
        """The task with its vectors turned from the world into the object frame."""
        if not self.placed:
            return task
        d = task.maximize_force
        return replace(
            task,
            force_N=self.to_object(task.force_N),
            moment_Nm=self.to_object(task.moment_Nm),
            gravity_mps2=self.to_object(task.gravity_mps2),
            maximize_force=None if d is None else self.to_object(d),
        )

    def parameters(self, length_m: float) -> FloatArray:
        """``[n, d / L, a, h, cos, table_on, approach_on]``: the table ``n . p >= d`` and the approach.

        In the object frame, ``d`` over ``L``. An absent part has its flag 0: the NLPs' rows are then the
        constant 1 (no gradient, so the solver's path is the one without them), and its numbers are a
        table far below and any direction.
        """
        R, t = self.world_T_object[:3, :3], self.world_T_object[:3, 3]
        n, d = np.array([0.0, 0.0, 1.0]), -_FAR_M
        if self.table is not None:
            n = R.T @ self.table.normal
            d = float(n @ (R.T @ (self.table.point_m - t)))
        a, h, c = np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.0, 1.0]), -2.0
        if self.approach is not None:
            a, h = R.T @ self.approach.axis, self.approach.hand_axis
            c = math.cos(math.radians(self.approach.max_angle_deg))
        flags = [float(self.table is not None), float(self.approach is not None)]
        return np.concatenate([n, [d / length_m], a, h, [c], flags])

    def to_dict(self) -> dict[str, Any]:
        """The ``[environment]`` table as understood."""
        out: dict[str, Any] = {}
        if self.placed:
            R = self.world_T_object[:3, :3]
            out["world_T_object"] = {
                "position": self.world_T_object[:3, 3].tolist(),
                "rpy": [float(a) for a in rpy_from_rotation(R)],
            }
        if self.table is not None:
            out["table"] = self.table.to_dict()
        if self.approach is not None:
            out["approach"] = self.approach.to_dict()
        return out


def _pose(value: Any) -> FloatArray:
    """``world_T_object`` from ``{position, rpy}`` or a 4x4 list of rows."""
    if isinstance(value, dict):
        check_keys("environment.world_T_object", value, ("position", "rpy"))
        T = np.eye(4)
        T[:3, :3] = rotation_rpy(ranged_vector("environment.world_T_object.rpy", value.get("rpy", [0.0, 0.0, 0.0])))
        T[:3, 3] = ranged_vector("environment.world_T_object.position", value.get("position", [0.0, 0.0, 0.0]))
        return T
    try:
        T = np.asarray(value, float)
    except (TypeError, ValueError):
        T = np.zeros((0, 0))
    R = T[:3, :3] if T.shape == (4, 4) else np.zeros((3, 3))
    if T.shape != (4, 4) or not np.allclose(R.T @ R, np.eye(3), atol=1e-9) or np.linalg.det(R) < 0:
        raise ProblemError(
            "environment.world_T_object",
            "expected { position = [...], rpy = [...] } or a 4x4 rigid transform (rows)",
            value=value,
        )
    ranged_vector("environment.world_T_object.position", T[:3, 3].tolist())  # its translation's range
    return T


def environment_from_dict(table: Any) -> Environment:
    """The ``[environment]`` table (see the module docstring).

    Raises:
        ProblemError: naming the bad key.
    """
    env = check_keys("environment", table, ("world_T_object", "table", "approach"))
    T = _pose(env["world_T_object"]) if "world_T_object" in env else np.eye(4)
    plane = None
    if "table" in env:
        t = check_keys("environment.table", env["table"], ("point", "normal"))
        plane = Plane(
            ranged_vector("environment.table.point", t.get("point", [0.0, 0.0, 0.0])),
            _unit("environment.table.normal", t.get("normal", [0.0, 0.0, 1.0])),
        )
    cone = None
    if "approach" in env:
        a = check_keys("environment.approach", env["approach"], ("axis", "max_angle_deg", "hand_axis"))
        if "axis" not in a:
            raise ProblemError("environment.approach.axis", "missing: the world direction the hand approaches along")
        angle = ranged("environment.approach.max_angle_deg", a.get("max_angle_deg", 30.0))
        cone = ApproachCone(
            _unit("environment.approach.axis", a["axis"]),
            angle,
            _unit("environment.approach.hand_axis", a.get("hand_axis", [0.0, 0.0, 1.0])),
        )
    return Environment(T, plane, cone)
