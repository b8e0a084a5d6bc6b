"""Symmetric optima: which member of a family of equal grasps stage 1 reports.

Where the object and its centre of mass are symmetric about the axis of the
external load through the COM (a sphere under any force at its centre) the
optimum is unique only up to a rotation about that axis. The reported member
has its contacts in the plane through the axis of the task force and gravity
when they span one, else the plane through the axis and the world axis least
aligned with it. The axis passes through the COM, wherever ``[object]
position`` or ``com`` put it; the external wrench stays about the object
frame's origin, as stage 1 poses it.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from ..model.task import Task
from ..objects.shapes import Shape
from ..results.contact_set import ContactSet
from ..rotations import cross, rotation_about

FloatArray = NDArray[np.float64]

__all__ = ["canonical", "symmetry"]


def symmetry(shape: Shape, task: Task, w_ext: FloatArray) -> tuple[FloatArray, FloatArray] | None:
    """(axis, plane normal) of the canonical member, where the optimum is a family.

    The object must be symmetric about the axis through its COM along the external
    force (:meth:`~graspopt.objects.shapes.Shape.symmetry_axes`), and the external
    moment about the COM parallel to it.

    Args:
        shape: the object.
        task: the task (its force and gravity choose the plane).
        w_ext: ``[F; M]`` the external wrench, moments about the object frame's origin.
    """
    F = w_ext[:3]
    M = w_ext[3:] - cross(shape.com_m, F)  # about the COM
    if np.linalg.norm(F) > 1e-12:
        a = F / np.linalg.norm(F)
    elif np.linalg.norm(M) > 1e-12:
        a = M / np.linalg.norm(M)
    else:
        return None
    f_norm, m_norm = float(np.linalg.norm(F)), float(np.linalg.norm(M))
    if np.linalg.norm(cross(F, a)) > 1e-9 * max(1.0, f_norm) or np.linalg.norm(cross(M, a)) > 1e-9 * max(1.0, m_norm):
        return None
    axes = shape.symmetry_axes()
    if axes is not None and not any(np.linalg.norm(cross(a, ax)) < 1e-9 for ax in axes):
        return None
    m = cross(task.force_N, task.gravity_mps2)
    if np.linalg.norm(m) <= 1e-9 * max(1e-12, np.linalg.norm(task.force_N) * np.linalg.norm(task.gravity_mps2)):
        e = np.eye(3)[int(np.argmin(np.abs(a)))]
        m = cross(a, e)
    return a, m / np.linalg.norm(m)


def ordered(cs: ContactSet, up: FloatArray) -> ContactSet:
    """The contacts sorted highest first along ``up``, then by coordinates (a stable order)."""
    keys = np.round(cs.points_m, 9)
    return cs.reordered(np.lexsort((keys[:, 2], keys[:, 1], keys[:, 0], -np.round(cs.points_m @ up, 9))))


def canonical(
    cs: ContactSet, sym: tuple[FloatArray, FloatArray] | None, up: FloatArray, com_m: FloatArray | None = None
) -> ContactSet:
    """The family's canonical member (see the module docstring), its contacts :func:`ordered`.

    Args:
        cs: a member of the family (moments about the object frame's origin).
        sym: :func:`symmetry`'s axis and plane normal, or None (no family: only ordered).
        up: the direction against gravity (the order of the contacts).
        com_m: the centre of mass [m], the point the axis passes through (default: the origin).
    """
    if sym is None:
        return ordered(cs, up)
    a, m = sym
    c = np.zeros(3) if com_m is None else np.asarray(com_m, float)
    P = cs.points_m - c
    perp = P - np.outer(P @ a, a)
    alpha, beta = perp @ m, cross(a, P) @ m
    Q = np.array([[alpha @ alpha, alpha @ beta], [alpha @ beta, beta @ beta]])
    _, vec = np.linalg.eigh(Q)
    best = None
    for sgn in (1.0, -1.0):
        cos, sin = sgn * vec[:, 0]
        R = rotation_about(a, cos, sin)
        d = c - R @ c  # the rotation about the axis through c: p -> R p + d
        internal = cs.internal
        if internal is not None and cs.model.effective_kind != "frictionless":
            # internal forces sum to zero: their moments turn with R alone
            internal = np.concatenate([internal[:, :3] @ R.T, internal[:, 3:]], axis=1)
        elif internal is not None and internal.shape[1] == 7:  # the span coefficients of the unit wrenches
            spans = _dual_turned(internal[:, 1:4], internal[:, 4:], R, d / cs.length_m)  # unit lengths p / L
            internal = np.concatenate([internal[:, :1], *spans], axis=1)
        y = cs.equilibrium_multiplier
        if y is not None:  # a wrench's multiplier turns as a twist: y -> [R y_f + d x R y_m; R y_m]
            y = np.concatenate(_dual_turned(y[None, :3], y[None, 3:], R, d), axis=1)[0]
        rot = ordered(
            replace(
                cs,
                points_m=cs.points_m @ R.T + d,
                normals=cs.normals @ R.T,
                forces_N=cs.forces_N @ R.T,
                internal=internal,
                equilibrium_multiplier=y,
            ),
            up,
        )
        u = cross(m, a)
        comp = (rot.points_m - c) @ u
        lead = comp[np.argmax(np.abs(comp) > 1e-9)] if np.any(np.abs(comp) > 1e-9) else 0.0
        if best is None or lead > 0:
            best = rot
            if lead > 0:
                break
    assert best is not None
    return best


def _dual_turned(
    force_part: FloatArray, moment_part: FloatArray, R: FloatArray, d: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Rows ``[v; w]`` dual to wrenches (paired ``f . v + m . w``) after the motion ``p -> R p + d``.

    A wrench about the origin turns as ``[R f; R m + d x R f]``; its dual, so that the
    pairing is kept, as ``[R v + d x R w; R w]``.
    """
    w = moment_part @ R.T
    return force_part @ R.T + cross(d, w), w
