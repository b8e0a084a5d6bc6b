"""A primitive placed in the object frame: ``[object] position`` and ``rpy``.

A box on its edge or a lying cylinder is the primitive in its own frame
(centred, axes as in :mod:`graspopt.objects.shapes`) at the pose
``object_T_shape = (R, t)`` in the object frame, which stays the frame of the
results and of the task; gravity is not turned. The numeric maps move points
into the primitive's frame and its answers back; the CasADi maps
(:func:`graspopt.objects.symbolic.symbolic`) do the same with ``R`` and ``t``
among the shape's parameters, so one built problem serves every pose.

The centre of mass moves with the shape: ``com_m = R @ base.com_m + t`` (the
translation for a centred primitive, whose centre of mass is its centre) unless
``[object] com`` sets it afterwards (:mod:`graspopt.model.problem`).

Each primitive kind has its own placed class (:func:`placed_class`), so the
optimisers' caches, which are keyed by the shape's class, keep a placed box's
problem apart from a centred box's. These classes are made at run time, so a
placed shape pickles (and deep-copies) through :func:`placed_blank`, which finds
its class again from the primitive's.
"""

from __future__ import annotations

import functools
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from ..rotations import rotation_rpy, rpy_from_rotation
from .shapes import Shape

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

__all__ = ["PlacedShape", "place", "placed_blank", "placed_class"]


class PlacedShape(Shape):
    """A primitive ``base`` at ``object_T_shape = (rotation, translation_m)`` (see the module docstring)."""

    base_class: ClassVar[type[Shape]]

    def __init__(self, base: Shape, rotation: Any, translation_m: Any, rpy_rad: Any = None) -> None:
        super().__init__(base.mass_kg)
        self.base = base
        self.rotation = np.asarray(rotation, float).reshape(3, 3)
        self.translation_m = np.asarray(translation_m, float).reshape(3)
        #: the roll-pitch-yaw the rotation was made from [rad] (written back as given, so a problem file
        #: reads back to the same numbers), else computed from the rotation
        self.rpy_rad = rpy_from_rotation(self.rotation) if rpy_rad is None else np.asarray(rpy_rad, float).reshape(3)
        #: the centre of mass moves with the shape (``[object] com`` may set it afterwards)
        self.com_m = self.rotation @ base.com_m + self.translation_m

    def __reduce__(self) -> tuple[Any, ...]:
        """Pickle (and deep-copy) by the primitive's class: the placed class is made at run time."""
        return placed_blank, (self.base_class,), self.__dict__

    # -- the frame change ------------------------------------------------------
    def _local(self, points: FloatArray) -> FloatArray:
        return np.asarray((np.atleast_2d(np.asarray(points, float)) - self.translation_m) @ self.rotation)

    def _world(self, points: FloatArray) -> FloatArray:
        return np.asarray(np.atleast_2d(points) @ self.rotation.T + self.translation_m)

    # -- description ---------------------------------------------------------
    @property
    def characteristic_length(self) -> float:
        return self.base.characteristic_length

    def size_dict(self) -> dict[str, Any]:
        return self.base.size_dict()

    def to_dict(self) -> dict[str, Any]:
        return {
            **super().to_dict(),
            "position": self.translation_m.tolist(),
            "rpy": [float(a) for a in self.rpy_rad],
        }

    def unit_params(self) -> FloatArray:
        """``[R row by row (9), t / L (3), the primitive's own parameters]``."""
        L = self.characteristic_length
        return np.concatenate([self.rotation.ravel(), self.translation_m / L, self.base.unit_params()])

    @property
    def centre_m(self) -> FloatArray:
        """The primitive's centre in the object frame [m]: the translation."""
        return self.translation_m

    def centre_symmetry_axes(self) -> list[FloatArray] | None:
        """The primitive's axes of symmetry through its centre, turned into the object frame."""
        axes = self.base.centre_symmetry_axes()
        return None if axes is None else [self.rotation @ a for a in axes]

    def bounds_m(self) -> tuple[FloatArray, FloatArray]:
        lo, hi = self.base.bounds_m()
        corners = np.array([[a, b, c] for a in (lo[0], hi[0]) for b in (lo[1], hi[1]) for c in (lo[2], hi[2])])
        moved = self._world(corners)
        return moved.min(axis=0), moved.max(axis=0)

    @classmethod
    def n_ineq(cls) -> int:
        return cls.base_class.n_ineq()

    def patch_params(self, patch: int) -> FloatArray:
        return self.base.patch_params(patch)

    # -- numeric maps ------------------------------------------------------------
    def sample(self, u: FloatArray) -> tuple[FloatArray, IntArray]:
        pts, patches = self.base.sample(u)
        return self._world(pts), patches

    def normals(self, points: FloatArray, patches: IntArray) -> FloatArray:
        return np.asarray(self.base.normals(self._local(points), patches) @ self.rotation.T)

    def project(self, points: FloatArray, patches: IntArray) -> FloatArray:
        return self._world(self.base.project(self._local(points), patches))

    def patch_of(self, points: FloatArray) -> IntArray:
        return self.base.patch_of(self._local(points))

    def signed_distance(self, points: FloatArray) -> FloatArray:
        return self.base.signed_distance(self._local(points))

    def patch_name(self, patch: int) -> str:
        return self.base.patch_name(patch)

    def points_with_normal(self, normal: FloatArray) -> tuple[FloatArray, IntArray]:
        """The primitive's surface points whose outward normal is ``normal`` (object frame), if it says."""
        with_normal = getattr(self.base, "points_with_normal", None)
        if with_normal is None:
            return np.zeros((0, 3)), np.zeros(0, np.int64)
        pts, patches = with_normal(self.rotation.T @ np.asarray(normal, float))
        return self._world(pts).reshape(-1, 3), patches


@functools.cache
def placed_class(base_class: type[Shape]) -> type[PlacedShape]:
    """The placed class of a primitive class (one per kind; see the module docstring)."""
    attrs = {
        "base_class": base_class,
        "kind": base_class.kind,
        "n_patch_params": base_class.n_patch_params,
        "coord_dim": base_class.coord_dim,
        "__doc__": f"A {base_class.kind} placed in the object frame.",
    }
    return type(f"Placed{base_class.__name__}", (PlacedShape,), attrs)


def placed_blank(base_class: type[Shape]) -> PlacedShape:
    """An empty placed shape of ``base_class`` for unpickling (its state is set by :mod:`pickle`)."""
    cls = placed_class(base_class)
    return cls.__new__(cls)


def place(shape: Shape, position_m: Any = None, rpy_rad: Any = None) -> Shape:
    """``shape`` at ``position_m`` with roll-pitch-yaw ``rpy_rad`` in the object frame (itself when neither is set)."""
    if position_m is None and rpy_rad is None:
        return shape
    rpy = np.zeros(3) if rpy_rad is None else np.asarray(rpy_rad, float)
    t = np.zeros(3) if position_m is None else np.asarray(position_m, float)
    return placed_class(type(shape))(shape, rotation_rpy(rpy), t, rpy)
