"""Stage 2's first DE population: random finger postures with the base fitted to the contacts."""

from __future__ import annotations

import functools
import math

import numpy as np
from numpy.typing import NDArray

from ..hands.gripper import Gripper
from ..rotations import rotation_about, rotation_between, zyx_from_matrix

FloatArray = NDArray[np.float64]

__all__ = ["aligned_seeds", "base_frame_tips", "random_postures", "rigid_fit_cost"]


def base_frame_tips(gripper: Gripper, qs: FloatArray) -> FloatArray:
    """(M, N, 3) fingertip positions in the base frame at joint vectors ``qs`` (M, nq)."""
    m = len(qs)
    fk = gripper.kinematics.fk_tips_compiled.map(m)
    tips = np.asarray(fk(np.tile(np.eye(4), (1, m)), qs.T))
    return tips.reshape(3, m, -1).transpose(1, 2, 0)


def _fit_rotations(B: FloatArray, targets: FloatArray, qs: FloatArray, n_turns: int) -> tuple[FloatArray, ...]:
    """Rotations taking each fingertip set ``B`` (M, N, 3) onto ``targets``: Kabsch, or two tips' segment turned."""
    n, m = targets.shape[0], len(B)
    bc = B.mean(axis=1)
    if n == 2:
        dp = targets[1] - targets[0]
        dp = dp / max(np.linalg.norm(dp), 1e-12)
        db = B[:, 1] - B[:, 0]
        db = db / np.maximum(np.linalg.norm(db, axis=1, keepdims=True), 1e-12)
        R0 = rotation_between(db, dp)
        turns = [
            rotation_about(dp, math.cos(t), math.sin(t)) for t in np.linspace(0, 2 * math.pi, n_turns, endpoint=False)
        ]
        Rs = np.concatenate([np.einsum("ij,mjk->mik", T, R0) for T in turns])
        return Rs, np.tile(qs, (n_turns, 1)), np.tile(bc, (n_turns, 1))
    H = np.einsum("mni,nj->mij", B - bc[:, None, :], targets - targets.mean(axis=0))
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(np.einsum("mij,mjk->mik", Vt.transpose(0, 2, 1), U.transpose(0, 2, 1))))
    D = np.zeros((m, 3, 3))
    D[:, 0, 0] = D[:, 1, 1] = 1.0
    D[:, 2, 2] = d
    return np.einsum("mji,mjk,mlk->mil", Vt, D, U), qs, bc


@functools.lru_cache(maxsize=16)
def random_postures(gripper: Gripper, seed: int, n_q: int) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``n_q`` joint vectors uniform within the limits, their fingertips in the base frame and distances apart.

    Drawn by ``numpy.random.default_rng(seed)`` and kept (read-only) for the next call
    with the same gripper and seed: a planner's loop re-solves one hand many times.

    Returns:
        ``(qs (n_q, nq), tips (n_q, N, 3), distances (n_q, N (N - 1) / 2))`` [rad, m, m].
    """
    qs = np.random.default_rng(seed).uniform(gripper.lower, gripper.upper, (n_q, gripper.nq))
    B = base_frame_tips(gripper, qs)
    iu = np.triu_indices(B.shape[1], 1)
    dist = np.linalg.norm(B[:, :, None, :] - B[:, None, :, :], axis=3)[:, iu[0], iu[1]]
    for a in (qs, B, dist):
        a.setflags(write=False)
    return qs, B, dist


def aligned_seeds(
    gripper: Gripper,
    targets: FloatArray,
    G: float,
    seed: int,
    n_q: int = 2000,
    n_keep: int = 160,
    n_turns: int = 8,
) -> FloatArray:
    """Random finger postures with the base placed to fit their fingertips to the contacts.

    For each random joint vector the fingertips' positions in the base frame
    are aligned to the contacts (Kabsch; with two fingertips, the segment is
    aligned and ``n_turns`` turns about it are tried), which puts the fingertips
    on or near their contacts.

    Args:
        gripper: the hand.
        targets: (N, 3) the contact of each fingertip [m].
        G: the hand's size [m] (the base translation is given over it).
        seed: seed of the random joint vectors (:func:`random_postures`).
        n_q: random joint vectors drawn.
        n_keep: those kept whose fingertip distances best match the contacts'.
        n_turns: turns about the segment for two fingertips.

    Returns:
        (M, 6 + nq) rows ``[t / G, yaw, pitch, roll, q]``.
    """
    qs, B, dist_b = random_postures(gripper, seed, n_q)
    iu = np.triu_indices(len(targets), 1)
    dist_p = np.linalg.norm(targets[:, None, :] - targets[None, :, :], axis=2)[iu]
    keep = np.argsort(np.abs(dist_b - dist_p).max(axis=1), kind="stable")[:n_keep]
    Rs, qs, bc = _fit_rotations(B[keep], targets, qs[keep], n_turns)
    t = targets.mean(axis=0) - np.einsum("mij,mj->mi", Rs, bc)
    return np.column_stack([t / G, zyx_from_matrix(Rs), qs])


def rigid_fit_cost(gripper: Gripper, targets: FloatArray, seed: int, n_q: int = 2000, n_keep: int = 40) -> float:
    """How well the hand fits the contacts rigidly: the least RMS distance of its fingertips from ``targets`` [m].

    Over the ``n_keep`` random postures (:func:`random_postures`) whose fingertip
    distances best match the targets', each with its base fitted as in
    :func:`aligned_seeds` (one turn about a two-fingertip segment). It ranks the
    fingertip-to-contact assignments of a hand with many fingers: the fingertip
    order is ``targets``' row order.
    """
    qs, B, dist_b = random_postures(gripper, seed, n_q)
    iu = np.triu_indices(len(targets), 1)
    dist_p = np.linalg.norm(targets[:, None, :] - targets[None, :, :], axis=2)[iu]
    keep = np.argsort(np.abs(dist_b - dist_p).max(axis=1), kind="stable")[:n_keep]
    Rs, _, bc = _fit_rotations(B[keep], targets, qs[keep], 1)
    t = targets.mean(axis=0) - np.einsum("mij,mj->mi", Rs, bc)
    fitted = np.einsum("mij,mnj->mni", Rs, B[keep]) + t[:, None, :]
    return float(np.sqrt(((fitted - targets) ** 2).sum(axis=2).mean(axis=1)).min())
