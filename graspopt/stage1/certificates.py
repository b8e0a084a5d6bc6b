"""Infeasibility certificates that cover every placement of the contacts (``proof = "certificate"``).

Frictionless contacts on a box: a contact on face ``k`` (outward normal ``n_k``)
at point ``p`` applies ``f = -f_n n_k`` and the moment ``p x f = n_k x q`` with
``q = f_n p``. In the variables ``(f_n, q)`` the face becomes a polyhedral cone
(``q . n_k = h f_n`` on its plane, ``|q_j| <= h_j f_n`` within its edges) and
equilibrium is linear: for a given assignment of the N contacts to faces,
stage 1's constraints (without the contact distance) are a linear program.
Where every assignment's program is infeasible, no placement of the N
contacts exists, and Clarabel's Farkas certificates say so; each is checked in
numpy after the least-norm correction that makes ``A' z = 0`` exact. The
force-closure condition is a second program of the same form (an internal
force with every normal part at least 1), certified the same way.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from itertools import combinations_with_replacement

import clarabel
import numpy as np
from numpy.typing import NDArray

from ..conic import ConicProgram, solve_conic
from ..model.contact import ContactModel
from ..model.options import Stage1Options
from ..objects.shapes import Box, Shape
from ..rotations import skew

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

__all__ = ["BoxPlacements", "box_placements", "farkas_verified"]

#: the most face assignments enumerated (792 for 7 contacts; 12 would take 6188)
MAX_ASSIGNMENTS = 1000
#: the Farkas certificate's margin: ``b' z`` at most this (``z`` scaled to a largest component of 1)
_FARKAS_MARGIN = 1e-9
#: a verified certificate excludes every solution up to this size (unit coordinates: times the load)
_FARKAS_REACH = 1e12


def _face_program(box: Box, faces: tuple[int, ...], w_hat: FloatArray, floor: float) -> ConicProgram:
    """Feasibility LP of frictionless contacts on ``faces`` holding ``w_hat`` (closure: ``w_hat = 0``, ``floor = 1``).

    Variables per contact ``(f_n, q)`` in unit coordinates (lengths over L).
    """
    n = len(faces)
    h = box.half_m / box.characteristic_length
    eq_rows, eq_b, ineq_rows, ineq_b = [], [], [], []
    wrench = np.zeros((6, 4 * n))
    for i, k in enumerate(faces):
        axis, sign = divmod(k, 2)
        nrm = np.zeros(3)
        nrm[axis] = 1.0 if sign == 0 else -1.0
        c = 4 * i
        row = np.zeros(4 * n)
        row[c + 1 + axis], row[c] = 1.0, -nrm[axis] * h[axis]  # q on the face's plane
        eq_rows.append(row)
        eq_b.append(0.0)
        row = np.zeros(4 * n)
        row[c] = -1.0  # f_n >= floor
        ineq_rows.append(row)
        ineq_b.append(-floor)
        for j in ((axis + 1) % 3, (axis + 2) % 3):
            for s in (1.0, -1.0):  # s q_j - h_j f_n <= 0
                row = np.zeros(4 * n)
                row[c + 1 + j], row[c] = s, -h[j]
                ineq_rows.append(row)
                ineq_b.append(0.0)
        wrench[:3, c] = -nrm
        wrench[3:, c + 1 : c + 4] = skew(nrm)  # n x q
    A = np.vstack([wrench, *eq_rows, *ineq_rows])
    b = np.concatenate([-w_hat, eq_b, ineq_b])
    cones = [clarabel.ZeroConeT(6 + len(eq_rows)), clarabel.NonnegativeConeT(len(ineq_rows))]
    return ConicProgram(None, np.zeros(4 * n), A, b, cones)


def farkas_verified(prog: ConicProgram, z: FloatArray, n_zero: int) -> bool:
    """``z`` proves ``A x + s = b, s >= 0`` infeasible: ``A' z = 0``, ``z >= 0`` on the inequality rows, ``b' z < 0``.

    Then any solution gives ``b' z = z' A x + z' s >= 0``: a contradiction. The
    solver's ``z`` is first made exact: its support kept (the equality rows, the
    first ``n_zero``, and the inequality rows where it is positive), it is
    projected onto ``A' z = 0`` within that support (least norm), and the
    support shrinks while a component turns negative. What round-off leaves,
    ``|A' z|``, still excludes every solution ``x`` smaller than
    ``-b' z / |A' z|``: at least :data:`_FARKAS_REACH` times the force unit, or
    the certificate is refused.
    """
    if not np.all(np.isfinite(z)) or np.abs(z).max() == 0:
        return False
    z = z / np.abs(z).max()
    support = np.ones(len(z), dtype=bool)
    for _ in range(10):
        support[n_zero:] &= z[n_zero:] > 1e-12
        At = prog.A[support].T
        exact = np.zeros_like(z)
        exact[support] = z[support] - np.linalg.pinv(At, rcond=1e-12) @ (At @ z[support])
        z = exact
        if np.all(z[n_zero:] >= 0.0):
            break
    else:
        return False
    gap = float(prog.b @ z)
    residual = float(np.linalg.norm(prog.A.T @ z))
    return bool(np.all(z[n_zero:] >= 0.0)) and gap <= -_FARKAS_MARGIN and residual * _FARKAS_REACH <= -gap


@dataclass
class BoxPlacements:
    """What the face assignments of frictionless contacts on a box say.

    Attributes:
        certificate: ``(reason_code, reason)`` when every assignment is certified infeasible, else None.
        seeds: per feasible assignment, best first: ``(objective, unit points (N, 3), faces (N,),
            normal forces (N, 1) in the force unit)``, the least-force placement of its program.
        programs: how many programs were solved.
    """

    certificate: tuple[str, str] | None
    seeds: list[tuple[float, FloatArray, IntArray, FloatArray]] = field(default_factory=list)
    programs: int = 0


def _solve(prog: ConicProgram, n_zero: int) -> tuple[str, FloatArray]:
    """``("certified", _)``, ``("feasible", x)`` or ``("unknown", _)``; a stalled QP is retried as the bare LP."""
    for p in (prog, replace(prog, P=None)):
        sol = solve_conic(p)
        if sol.primal_infeasible and farkas_verified(p, sol.z, n_zero):
            return "certified", sol.x
        if sol.solved:
            return "feasible", sol.x
        if p.P is None:
            break
    return "unknown", sol.x


def _seed(box: Box, faces: tuple[int, ...], x: FloatArray) -> tuple[float, FloatArray, IntArray, FloatArray]:
    """The placement of a solved load program: points ``q / f_n`` (the face's centre where ``f_n`` is 0)."""
    L = box.characteristic_length
    v = x.reshape(len(faces), 4)
    fn = np.maximum(v[:, 0], 0.0)
    centre = np.zeros((len(faces), 3))
    for i, k in enumerate(faces):
        axis, sign = divmod(k, 2)
        centre[i, axis] = (1.0 if sign == 0 else -1.0) * box.half_m[axis] / L
    pts = np.where(fn[:, None] > 1e-9, v[:, 1:] / np.maximum(fn, 1e-300)[:, None], centre)
    patches = np.asarray(faces, dtype=np.int64)
    pts = box.project(pts * L, patches) / L
    return float(fn @ fn), pts, patches, fn[:, None]


def box_placements(
    shape: Shape, model: ContactModel, w_ext: FloatArray, options: Stage1Options, F_s: float
) -> BoxPlacements | None:
    """Every assignment of N frictionless contacts to a box's faces, each a convex program (None: not this case).

    The load program minimises ``sum f_n^2`` (stage 1's objective): a feasible
    one gives a least-force placement for that assignment (without the contact
    distance), a start for IPOPT; an infeasible one a Farkas certificate. With
    force closure asked for, the closure program of the assignment must be
    feasible too. When every assignment is certified infeasible, no placement
    exists: the certificate is an answer.

    Only up to :data:`MAX_ASSIGNMENTS` assignments (7 contacts) are enumerated.

    Args:
        shape: the object (only a :class:`Box` is enumerated).
        model: the contact model (only ``frictionless`` is enumerated).
        w_ext: the external wrench on the object at its COM.
        options: stage 1's options (N and the stability asked for).
        F_s: the force unit.
    """
    if not isinstance(shape, Box) or model.effective_kind != "frictionless":
        return None
    n, L = options.n_contacts, shape.characteristic_length
    if math.comb(n + 5, 5) > MAX_ASSIGNMENTS:
        return None
    w_hat = np.concatenate([w_ext[:3] / F_s, w_ext[3:] / (F_s * L)])
    fc = options.stability == "force_closure"
    seeds, programs, certified = [], 0, True
    for faces in combinations_with_replacement(range(6), n):
        load = _face_program(shape, faces, w_hat, 0.0)
        load.P = np.diag(np.tile([2.0, 0.0, 0.0, 0.0], n))
        state, x = _solve(load, 6 + n)
        programs += 1
        if state == "feasible" and fc:
            state = _solve(_face_program(shape, faces, np.zeros(6), 1.0), 6 + n)[0]
            programs += 1
        certified &= state == "certified"
        if state == "feasible":
            seeds.append(_seed(shape, faces, x))
    seeds.sort(key=lambda s: s[0])
    if not certified:
        return BoxPlacements(None, seeds, programs)
    what = "holds the load" + (" with force closure" if fc else "")
    reason = (
        f"no placement of {n} frictionless contacts on the box {what}: each of the "
        f"{math.comb(n + 5, 5)} ways to put them on its faces is a convex "
        "program that a Farkas certificate (Clarabel's, verified) proves infeasible"
    )
    return BoxPlacements(("no_placement", reason), [], programs)
