"""Independent checks of answers, in plain numpy (no CasADi, no solver values).

Every ``success`` graspopt reports has passed these checks.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from ..model.contact import ContactModel
from ..objects.mesh import MeshShape
from ..objects.shapes import Shape
from ..rotations import cross
from .quality import force_closure

FloatArray = NDArray[np.float64]

__all__ = ["ContactCheck", "check_contact_set", "check_contacts", "equilibrium_residual", "inside_problems"]

#: tolerances of :func:`check_contacts`
EQUILIBRIUM_TOL = 1e-8  # norm of the residual wrench, [N] and [N m]
CONE_TOL = 1e-8  # [N]
SURFACE_TOL = 1e-9  # [m]
NORMAL_TOL = 1e-7  # largest component of a contact normal's difference from the surface normal


def equilibrium_residual(
    points_m: FloatArray, forces_N: FloatArray, moments_Nm: FloatArray, external_wrench: FloatArray
) -> float:
    """Norm of ``[sum f + F ; sum p x f + m + M]``."""
    r = np.concatenate(
        [
            forces_N.sum(0) + external_wrench[:3],
            (cross(points_m, forces_N) + moments_Nm).sum(0) + external_wrench[3:],
        ]
    )
    return float(np.linalg.norm(r))


@dataclass(frozen=True)
class ContactCheck:
    """Result of :func:`check_contacts`.

    Attributes:
        ok: every check passed.
        equilibrium_residual: norm of the residual wrench.
        cone_violation: the largest violation of a shrunk cone [N] (0 inside).
        surface_error_m: the largest distance of a contact from the surface.
        min_distance_m: the smallest distance between two contacts.
        force_closure: the independent force-closure test's answer.
        sigma_min: smallest singular value of the grasp matrix (moments over L).
        problems: what failed, in words.
    """

    ok: bool
    equilibrium_residual: float
    cone_violation: float
    surface_error_m: float
    min_distance_m: float
    force_closure: bool
    sigma_min: float = 0.0
    problems: list[str] = field(default_factory=list)


def check_contacts(
    shape: Shape,
    model: ContactModel,
    external_wrench: FloatArray,
    points_m: FloatArray,
    normals: FloatArray,
    forces_N: FloatArray,
    torsions_Nm: FloatArray,
    patches: NDArray[np.int64],
    *,
    min_distance_m: float,
    require_force_closure: bool,
    min_normal_N: float = 0.0,
) -> ContactCheck:
    """Check a stage-1 answer from its numbers alone.

    Equilibrium, shrunk cones, points on the surface (for a mesh, also on the
    outer boundary of its file's solid: :func:`inside_problems`), normals equal to the
    surface normals, pairwise distance, and (if asked) force closure by the
    independent test of :func:`~graspopt.checks.quality.force_closure` (exact
    cones, an internal force inside ``mu / 1.005`` verified in numpy), and
    every contact's normal force at least the squeeze margin ``min_normal_N``.
    """
    problems: list[str] = []
    res = equilibrium_residual(points_m, forces_N, torsions_Nm[:, None] * normals, external_wrench)
    if res > EQUILIBRIUM_TOL:
        problems.append(f"equilibrium residual {res:.3g} > {EQUILIBRIUM_TOL:g}")
    scale = max(1.0, float(np.abs(forces_N).max(initial=0.0)))
    viol = float(model.cone_violation(forces_N, torsions_Nm, normals).max(initial=0.0))
    if viol > CONE_TOL * scale:
        problems.append(f"cone violated by {viol:.3g} N")
    fn = -np.einsum("ij,ij->i", forces_N, normals)
    if min_normal_N > 0.0 and fn.min(initial=np.inf) < min_normal_N - CONE_TOL * scale:
        problems.append(f"a contact carries {fn.min():.4g} N < the squeeze margin {min_normal_N:.4g} N")
    surf = float(np.abs(shape.signed_distance(points_m)).max())
    if surf > SURFACE_TOL:
        problems.append(f"contact {surf:.3g} m off the surface")
    problems += inside_problems(shape, points_m, normals) or []
    n_true = shape.normals(points_m, patches)
    nerr = float(np.abs(n_true - normals).max())
    if nerr > NORMAL_TOL:
        problems.append(f"normal differs from the surface normal by {nerr:.3g}")
    n = len(points_m)
    dmin = min(
        (float(np.linalg.norm(points_m[i] - points_m[j])) for i in range(n) for j in range(i + 1, n)), default=np.inf
    )
    if dmin < min_distance_m - 1e-9:
        problems.append(f"contacts {dmin:.3g} m apart < {min_distance_m:g} m")
    fc = force_closure(points_m - shape.com_m, normals, model, shape.characteristic_length)
    if require_force_closure and not fc.closed:
        problems.append(f"not force closure by the independent test: {fc.reason}")
    return ContactCheck(not problems, res, viol, surf, dmin, fc.closed, fc.sigma_min, problems)


def inside_problems(shape: Shape, points_m: FloatArray, normals: FloatArray) -> list[str] | None:
    """Contacts inside the solid, by the object's own file: a mesh's contacts off the file's faces or inside it.

    A mesh made of several pieces, or with internal faces dropped or holes filled, is checked against the
    file's own geometry (:meth:`graspopt.objects.mesh.MeshShape.surface_problems`: every contact on the file's
    faces, and just outside it outside every closed piece by winding number). None when there is nothing
    to check (a primitive, or a mesh that is the file's own closed surface); else what fails (empty: none).
    """
    if not isinstance(shape, MeshShape) or shape.solid is None or shape.solid.exact:
        return None
    return shape.surface_problems(points_m, normals)


class _ContactSetLike(Protocol):
    points_m: FloatArray
    normals: FloatArray
    forces_N: FloatArray
    torsions_Nm: FloatArray
    patches: NDArray[np.int64]


def check_contact_set(
    shape: Shape,
    model: ContactModel,
    external_wrench: FloatArray,
    contacts: _ContactSetLike,
    *,
    min_distance_m: float,
    require_force_closure: bool,
    min_normal_N: float = 0.0,
) -> ContactCheck:
    """:func:`check_contacts` on a contact set's own arrays."""
    return check_contacts(
        shape,
        model,
        external_wrench,
        contacts.points_m,
        contacts.normals,
        contacts.forces_N,
        contacts.torsions_Nm,
        contacts.patches,
        min_distance_m=min_distance_m,
        require_force_closure=require_force_closure,
        min_normal_N=min_normal_N,
    )
