"""Symmetric optima: which member of a family of equal grasps stage 1 reports.

Where the object is symmetric about the axis of the external load (a sphere
under any central force) the optimum is unique only up to a rotation about
that axis. The reported member has its contacts in the plane of the task force
and gravity when they span one, else the plane through the axis and the world
axis least aligned with it.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from ..model.task import Task
from ..objects.shapes import Shape
from ..results.contact_set import ContactSet
from ..rotations import rotation_about

FloatArray = NDArray[np.float64]

__all__ = ["canonical", "symmetry"]


def symmetry(shape: Shape, task: Task, w_ext: FloatArray) -> tuple[FloatArray, FloatArray] | None:
    """(axis, plane normal) of the canonical member, where the optimum is a family.

    The object must be symmetric about the axis of the external force, and
    the external moment parallel to it.
    """
    F, M = w_ext[:3], w_ext[3:]
    if np.linalg.norm(F) > 1e-12:
        a = F / np.linalg.norm(F)
    elif np.linalg.norm(M) > 1e-12:
        a = M / np.linalg.norm(M)
    else:
        return None
    f_norm, m_norm = float(np.linalg.norm(F)), float(np.linalg.norm(M))
    if np.linalg.norm(np.cross(F, a)) > 1e-9 * max(1.0, f_norm) or np.linalg.norm(np.cross(M, a)) > 1e-9 * max(
        1.0, m_norm
    ):
        return None
    axes = shape.symmetry_axes()
    if axes is not None and not any(np.linalg.norm(np.cross(a, ax)) < 1e-9 for ax in axes):
        return None
    m = np.cross(task.force_N, task.gravity_mps2)
    if np.linalg.norm(m) <= 1e-9 * max(1e-12, np.linalg.norm(task.force_N) * np.linalg.norm(task.gravity_mps2)):
        e = np.eye(3)[int(np.argmin(np.abs(a)))]
        m = np.cross(a, e)
    return a, m / np.linalg.norm(m)


def ordered(cs: ContactSet, up: FloatArray) -> ContactSet:
    """The contacts sorted highest first along ``up``, then by coordinates (a stable order)."""
    keys = np.round(cs.points_m, 9)
    return cs.reordered(np.lexsort((keys[:, 2], keys[:, 1], keys[:, 0], -np.round(cs.points_m @ up, 9))))


def canonical(cs: ContactSet, sym: tuple[FloatArray, FloatArray] | None, up: FloatArray) -> ContactSet:
    """The family's canonical member (see the module docstring), its contacts :func:`ordered`."""
    if sym is None:
        return ordered(cs, up)
    a, m = sym
    P = cs.points_m
    perp = P - np.outer(P @ a, a)
    alpha, beta = perp @ m, np.cross(a, P) @ m
    Q = np.array([[alpha @ alpha, alpha @ beta], [alpha @ beta, beta @ beta]])
    _, vec = np.linalg.eigh(Q)
    best = None
    for sgn in (1.0, -1.0):
        c, s = sgn * vec[:, 0]
        R = rotation_about(a, c, s)
        internal = cs.internal
        if internal is not None and cs.model.effective_kind != "frictionless":
            internal = np.concatenate([internal[:, :3] @ R.T, internal[:, 3:]], axis=1)
        elif internal is not None and internal.shape[1] == 7:  # the span coefficients of the unit wrenches
            internal = np.concatenate([internal[:, :1], internal[:, 1:4] @ R.T, internal[:, 4:] @ R.T], axis=1)
        y = cs.equilibrium_multiplier
        if y is not None:  # a wrench's multiplier: both its parts turn with the contacts
            y = np.concatenate([R @ y[:3], R @ y[3:]])
        rot = ordered(
            replace(
                cs,
                points_m=P @ R.T,
                normals=cs.normals @ R.T,
                forces_N=cs.forces_N @ R.T,
                internal=internal,
                equilibrium_multiplier=y,
            ),
            up,
        )
        u = np.cross(m, a)
        comp = rot.points_m @ u
        lead = comp[np.argmax(np.abs(comp) > 1e-9)] if np.any(np.abs(comp) > 1e-9) else 0.0
        if best is None or lead > 0:
            best = rot
            if lead > 0:
                break
    assert best is not None
    return best
