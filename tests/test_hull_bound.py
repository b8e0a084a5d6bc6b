"""The convex hull's lower bound of a mesh's signed distance, and the least distance it prunes.

The verifier skips the points of a hand geometry whose hull bound cannot beat the
least signed distance found so far; the answer must be that of querying every point.
The reference is trimesh's signed distance on the same file (its own parser and
proximity code), and a brute force over every point.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh

from graspopt import Problem
from graspopt.checks.posture import least_signed_distance

EXAMPLES = Path(__file__).resolve().parents[1] / "examples" / "meshes"


@pytest.fixture(scope="module")
def mug():
    """The example mug as graspopt's object (metres) and as trimesh reads it."""
    path = EXAMPLES / "mug.stl"
    problem = Problem.from_dict({"object": {"shape": "mesh", "file": str(path), "units": "mm", "mass": 0.2}})
    mesh = trimesh.load(str(path), force="mesh")
    mesh.apply_scale(1e-3)
    return problem.object, mesh


def _cloud(shape, rng: np.random.Generator, n: int) -> np.ndarray:
    lo, hi = shape.bounds_m()
    pad = 0.3 * (hi - lo)
    return rng.uniform(lo - pad, hi + pad, (n, 3))


def test_the_hull_planes_bound_the_signed_distance_from_below(mug):
    shape, mesh = mug
    pts = _cloud(shape, np.random.default_rng(0), 3000)
    planes = shape.hull_planes
    bound = (pts @ planes[:, :3].T + planes[:, 3]).max(axis=1)
    reference = -trimesh.proximity.signed_distance(mesh, pts)  # trimesh: positive inside
    assert np.all(bound <= reference + 1e-5)  # trimesh's distances agree with graspopt's to a few micrometres
    assert np.all(bound <= shape.signed_distance(pts) + 1e-12)
    outside_hull = bound > 0
    assert outside_hull.sum() > 300 and (~outside_hull).sum() > 300  # both kinds of points were tried


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_the_pruned_least_distance_is_that_of_every_point(mug, seed):
    shape, _ = mug
    rng = np.random.default_rng(seed)
    # a patch of points sweeping through the wall (the way a finger's surface points do) and a cloud around
    centre = shape.com_m + rng.normal(size=3) * 0.01
    pts = np.concatenate([centre + rng.normal(size=(800, 3)) * 0.004, _cloud(shape, rng, 2000)])
    every = shape.signed_distance(pts)
    least, where = least_signed_distance(shape, pts)
    assert least == pytest.approx(float(every.min()), abs=1e-12)
    assert float(shape.signed_distance(where[None, :])[0]) == pytest.approx(least, abs=1e-12)
