"""One stage-1 answer: where the fingers touch and what wrenches they apply.

A :class:`ContactSet` keeps its data (points, normals, forces, torsions) and
the context they answer to (the contact model, the wrench they hold, the
object's length scale), and *computes* every residual, margin and quality
figure from them (qpsolvers' ``Solution``): no caller fills one in.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..checks.contacts import equilibrium_residual
from ..checks.quality import ferrari_canny, force_closure
from ..model.contact import ContactModel

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

__all__ = ["ContactSet"]


@dataclass(eq=False)
class ContactSet:
    """Contacts and the wrenches the fingers apply on the object (object frame = world frame).

    Attributes:
        points_m: (N, 3) contact points [m].
        normals: (N, 3) outward unit surface normals.
        forces_N: (N, 3) forces applied by the fingers on the object [N].
        torsions_Nm: (N,) torsions about the normals [N m] (soft fingers).
        patches: (N,) surface patch of each contact.
        model: the contact model the forces obey.
        held_wrench: ``[F; M]`` the forces hold, at the COM (the task's external
            wrench; for a capability-optimal grasp, the task plus the extra force).
        length_m: the object's characteristic length L (moments over L in quality figures).
        internal: (N, n_vars) an internal force of the force-closure condition (optimiser
            units, normal parts summing to N), kept for warm starts; not part of the result file.
        force_status: what backs the forces: ``optimal`` (the conic solver certified them the
            optimum of the fixed-contact problem at these contacts, stage 1's answers), ``""``
            (not stated: forces computed otherwise, or read back from a file).
        equilibrium_multiplier: with ``optimal`` forces, (6,) the multiplier ``y`` of the
            fixed-contact problem's equilibrium rows (force rows [N], moment rows [N/m]): the
            KKT certificate of the forces (``2 D x_i + B_i' y``, with ``x_i`` contact i's variables,
            ``B_i`` their wrench basis and ``D = diag(1, 1, 1, 1/L^2)``, lies in the dual cone of
            contact i and is orthogonal to ``x_i``; ``-y`` is the gradient of the optimal objective
            with respect to the held wrench); not part of the result file.
        normal_floor_N: the squeeze margin the forces were solved with: every contact's normal
            force at least this [N] (0: the least forces, the paper's).
        com_m: (3,) the object's centre of mass [m]: the quality figures (epsilon, sigma_min) take
            moments about it, so they do not depend on where the object frame's origin is.
    """

    points_m: FloatArray
    normals: FloatArray
    forces_N: FloatArray
    torsions_Nm: FloatArray
    patches: IntArray
    model: ContactModel
    held_wrench: FloatArray
    length_m: float
    internal: FloatArray | None = field(default=None, repr=False)
    force_status: str = ""
    equilibrium_multiplier: FloatArray | None = field(default=None, repr=False)
    normal_floor_N: float = 0.0
    com_m: FloatArray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        # own C-ordered copies: numpy's reductions (einsum, sums) round by memory layout, so figures computed
        # from a solver's strided views and from the same numbers read back from a file would differ in the last digit
        for name in ("points_m", "normals", "forces_N", "torsions_Nm", "held_wrench", "com_m"):
            setattr(self, name, np.array(getattr(self, name), dtype=float, order="C"))
        self.patches = np.array(self.patches, dtype=np.int64, order="C")

    @property
    def n_contacts(self) -> int:
        return len(self.points_m)

    @property
    def moments_Nm(self) -> FloatArray:
        """(N, 3) pure moments applied by the fingers: ``t_i n_i`` [N m]."""
        return np.asarray(self.torsions_Nm[:, None] * self.normals)

    @property
    def wrenches(self) -> FloatArray:
        """(N, 6) contact wrenches ``[f_i; t_i n_i]`` on the object."""
        return np.concatenate([self.forces_N, self.moments_Nm], axis=1)

    @property
    def objective(self) -> float:
        """Stage 1's objective ``sum ||f_i||^2 + (t_i / L)^2`` [N^2]."""
        return float(np.sum(self.forces_N**2) + np.sum((self.torsions_Nm / self.length_m) ** 2))

    @property
    def equilibrium_residual(self) -> float:
        """Norm of ``[sum f + F ; sum p x f + t n + M]`` for the held wrench."""
        return equilibrium_residual(self.points_m, self.forces_N, self.moments_Nm, self.held_wrench)

    @property
    def cone_violation(self) -> float:
        """The largest violation of a shrunk cone [N] (0 inside)."""
        v = self.model.cone_violation(self.forces_N, self.torsions_Nm, self.normals)
        return float(np.max(v, initial=0.0))

    @property
    def normal_forces_N(self) -> FloatArray:
        """(N,) each contact's normal force ``f_n = -n . f`` [N]."""
        return np.asarray(-np.einsum("ij,ij->i", self.forces_N, self.normals))

    @property
    def least_normal_force_N(self) -> float:
        """The smallest normal force of any contact [N]: the squeeze the grasp keeps (at least ``normal_floor_N``)."""
        return float(self.normal_forces_N.min(initial=np.inf))

    @property
    def friction_margin(self) -> FloatArray:
        """Per contact: 1 = pure push, 0 = on the true cone, negative outside."""
        return np.asarray(self.model.friction_margin(self.forces_N, self.torsions_Nm, self.normals))

    @functools.cached_property
    def _closure(self) -> Any:
        return force_closure(self.points_m - self.com_m, self.normals, self.model, self.length_m)

    @property
    def force_closure(self) -> bool:
        """The independent force-closure test's answer."""
        return bool(self._closure.closed)

    @property
    def sigma_min(self) -> float:
        """Smallest singular value of the grasp matrix (moments over L)."""
        return float(self._closure.sigma_min)

    @functools.cached_property
    def epsilon(self) -> float:
        """Ferrari-Canny epsilon over the L1 grasp wrench space (moments over L)."""
        return ferrari_canny(self.points_m - self.com_m, self.normals, self.model, self.length_m, "L1")

    @functools.cached_property
    def epsilon_linf(self) -> float:
        """Ferrari-Canny epsilon over the L-infinity grasp wrench space (slower: a Minkowski sum's hull)."""
        return ferrari_canny(
            self.points_m - self.com_m, self.normals, self.model, self.length_m, "Linf", max_points=6000
        )

    def with_forces(self, forces_N: FloatArray, torsions_Nm: FloatArray, held_wrench: FloatArray) -> ContactSet:
        """The same contacts with other forces holding another wrench (quality figures are recomputed)."""
        return ContactSet(
            self.points_m,
            self.normals,
            forces_N,
            torsions_Nm,
            self.patches,
            self.model,
            held_wrench,
            self.length_m,
            com_m=self.com_m,
        )

    def reordered(self, order: Any) -> ContactSet:
        """The contacts in another order."""
        o = np.asarray(order)
        return replace(
            self,
            points_m=self.points_m[o],
            normals=self.normals[o],
            forces_N=self.forces_N[o],
            torsions_Nm=self.torsions_Nm[o],
            patches=self.patches[o],
            internal=None if self.internal is None else self.internal[o],
        )
