"""The hand's span: how far apart each pair of fingertips can put its contacts, by optimisation.

For each pair of fingertips, the largest distance between where their contacts
can lie (a sphere tip's centre, a point, anywhere on a pad, anywhere on a
capsule's segment) over the joint limits: a small NLP per pair (maximise the
squared distance over ``q`` and the slides, :attr:`~graspopt.hands.gripper.Gripper.slides`),
started from the most distant of the cached random postures
(:func:`~graspopt.stage2.seeding.random_postures`; the two most distant with every
combination of the two tips' slide ends), and never below the best of those
samples; cached per gripper.

For a convex object a sphere or capsule tip's contacts are never farther apart than
its centre-line points (``c_i = p_i + r n_i`` and ``(p_1 - p_2) . (n_1 - n_2) >= 0``), so
contacts farther apart than the span of the fingertips taking them cannot be
reached (:func:`assignment_fits`). An ellipsoid's contact lies off the normal
through its centre, so a pair with one counts both tips' reach beyond their
regions.
"""

from __future__ import annotations

import functools
import itertools

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from ..hands.gripper import Gripper
from ..multistart import IpoptSolver, select_distinct
from .seeding import random_postures

FloatArray = NDArray[np.float64]

__all__ = ["SPAN_STARTS", "assignment_fits", "fingertip_spans"]

#: IPOPT starts of the span NLP per pair of fingertips
SPAN_STARTS = 8


class _SpanProblem:
    """max ``|sum_i c_i r_i(q, slide)|^2`` over the joint limits and the slides, ``r_i`` fingertip i's region."""

    def __init__(self, gripper: Gripper) -> None:
        n, nq, G = len(gripper.tip_ids), gripper.nq, gripper.size_m
        q, slide, c = ca.SX.sym("q", nq), ca.SX.sym("slide", len(gripper.slides)), ca.SX.sym("c", n)
        kin, T = gripper.kinematics, ca.DM.eye(4)
        tips, uv = kin.fk_tips(T, q), kin.tip_axes(T, q)
        cols = [tips[:, i] for i in range(n)]
        for j, (i, k, half) in enumerate(gripper.slides):
            cols[i] = cols[i] + half * slide[j] * uv[:, 2 * i + k]
        d = ca.horzcat(*cols) @ c
        x = ca.vertcat(q, slide)
        self.solver = IpoptSolver(
            f"span_{gripper.name}", x, c, -ca.sumsqr(d) / G**2, ca.SX(0, 1), np.zeros(0), np.zeros(0)
        )
        self.regions = ca.Function("regions", [x], [ca.horzcat(*cols)])
        self.lbx = np.concatenate([gripper.lower, -np.ones(slide.numel())])
        self.ubx = np.concatenate([gripper.upper, np.ones(slide.numel())])
        self.slide_tips, self.nq = [i for i, _, _ in gripper.slides], nq


def _slide_ends(sp: _SpanProblem, i: int, j: int) -> list[FloatArray]:
    """Every combination of the ends of fingertip ``i``'s and ``j``'s slides (the other slides at their centres)."""
    mine = [k for k, t in enumerate(sp.slide_tips) if t in (i, j)]
    out = []
    for signs in itertools.product((-1.0, 1.0), repeat=len(mine)):
        x = np.zeros(len(sp.slide_tips))
        x[mine] = signs
        out.append(x)
    return out


@functools.lru_cache(maxsize=32)
def fingertip_spans(gripper: Gripper) -> FloatArray:
    """(N, N) the largest distance between the contacts of each pair of fingertips over the joint limits [m].

    A sphere tip's region is its centre, a point its point, a pad its rectangle, a capsule its segment
    (see the module docstring); a pair with an ellipsoid tip adds both tips' reach from their regions (the
    ellipsoid's largest semi-axis, a sphere's radius): its contact need not lie along the normal from its
    centre. Cached per gripper (read-only).
    """
    n = len(gripper.tip_ids)
    sp = _SpanProblem(gripper)
    reach = np.maximum(gripper.tip_radii, gripper.tip_semi_axes.max(axis=1))  # a contact's distance from its region
    qs, _, dist = random_postures(gripper, 0, 2000)
    spans = np.zeros((n, n))
    for k, (i, j) in enumerate(itertools.combinations(range(n), 2)):
        c = np.zeros(n)
        c[i], c[j] = 1.0, -1.0
        ranked = list(np.argsort(-dist[:, k], kind="stable"))
        picks = select_distinct([qs[r] for r in ranked], lambda a, b: float(np.abs(a - b).max()), 0.2, SPAN_STARTS)
        best = 0.0
        corners = _slide_ends(sp, i, j)
        starts = [(ranked[m], c) for rank, m in enumerate(picks) for c in (corners if rank < 2 else corners[-1:])]
        for r, corner in starts:
            x0 = np.concatenate([qs[r], corner])
            out = sp.solver.solve(x0, c, sp.lbx, sp.ubx)
            x = np.clip(out.x, sp.lbx, sp.ubx) if np.all(np.isfinite(out.x)) else x0
            for cand in (x, x0):
                R = np.asarray(sp.regions(cand))
                best = max(best, float(np.linalg.norm(R[:, i] - R[:, j])))
        if {i, j} & set(gripper.ellipsoid_tips):  # its contact is up to its largest semi-axis off its centre
            best += float(reach[i] + reach[j])
        spans[i, j] = spans[j, i] = best
    spans.setflags(write=False)
    return spans


def assignment_fits(spans: FloatArray, points_m: FloatArray, order: tuple[int, ...] | list[int]) -> bool:
    """Whether no two contacts are farther apart than the span of the fingertips taking them."""
    n = len(order)
    return all(
        float(np.linalg.norm(points_m[order[i]] - points_m[order[j]])) <= spans[i, j] * (1 + 1e-6) + 1e-9
        for i in range(n)
        for j in range(i + 1, n)
    )
