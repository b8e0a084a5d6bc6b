"""The optimiser's collision model (graspopt.hands.collision) against independent numbers.

Covers: every point sampled here on a collision geometry's surface (numpy on the
triangles Pinocchio loaded, or on the primitives' analytic surfaces) lies in
some sphere. Finger tags: the samples a finger's joints move, by Pinocchio's
forward kinematics. Touch zones and touch cones: against the fingertips'
geometry, analytically for the paper's hand.
"""

from __future__ import annotations

import functools
import math

import coal
import numpy as np
import pinocchio as pin
import pytest

from graspopt import Problem
from graspopt.hands.collision import (
    MAX_MESH_SPHERES,
    collision_samples,
    hand_samples,
    mesh_triangles,
    sphere_cover,
    touch_cones,
    touch_extents_m,
)
from graspopt.hands.gripper import Gripper
from graspopt.hands.two_finger import two_finger_urdf
from graspopt.model.hand import example_robot_data_dir

needs_hands = pytest.mark.skipif(example_robot_data_dir() is None, reason="example-robot-data is not installed")


@functools.cache
def hand(name: str, fingers: tuple[str, ...] | None = None) -> Gripper:
    table: dict = {"preset": name}
    if fingers:
        table["fingers"] = list(fingers)
    spec = Problem.from_dict({"object": {"shape": "sphere", "radius": 0.03, "mass": 0.1}, "gripper": table}).gripper
    return Gripper.from_spec(spec)


def _samples(g: Gripper):
    return hand_samples(g.model, g.geometry, g.tip_ids, touch_extents_m(g.tip_radii, g.tip_sizes))


def _surface_points(geom, rng, n=20000):
    """Points on a coal shape's surface in its frame: random ones on a mesh's triangles and its vertices,
    or a grid on a primitive's faces, edges and caps."""
    if hasattr(geom, "tri_indices"):
        V, F = mesh_triangles(geom)
        tri = V[F]
        area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
        pick = rng.choice(len(tri), n, p=area / area.sum())
        a, b = rng.random(n), rng.random(n)
        flip = a + b > 1
        a[flip], b[flip] = 1 - a[flip], 1 - b[flip]
        t = tri[pick]
        return np.concatenate([t[:, 0] + a[:, None] * (t[:, 1] - t[:, 0]) + b[:, None] * (t[:, 2] - t[:, 0]), V])
    if isinstance(geom, coal.Box):
        h = np.asarray(geom.halfSide)
        g = np.stack(np.meshgrid(*[np.linspace(-v, v, 15) for v in h], indexing="ij"), -1).reshape(-1, 3)
        return g[np.any(np.isclose(np.abs(g), h), axis=1)]
    if isinstance(geom, coal.Sphere):
        d = rng.standard_normal((n, 3))
        return geom.radius * d / np.linalg.norm(d, axis=1, keepdims=True)
    if isinstance(geom, coal.Cylinder):
        r, hl = geom.radius, geom.halfLength
        a = rng.uniform(0, 2 * math.pi, n)
        z = np.concatenate([rng.uniform(-hl, hl, n - 200), np.full(100, -hl), np.full(100, hl)])
        return np.column_stack([r * np.cos(a), r * np.sin(a), z])
    raise AssertionError(type(geom))


def _uncovered(points, centres, radii):
    """The largest distance by which a point lies outside every sphere (<= 0: all covered)."""
    d = np.linalg.norm(points[:, None, :] - centres[None, :, :], axis=2) - radii[None, :]
    return float(d.min(axis=1).max())


@needs_hands
@pytest.mark.parametrize("name", ["dex3_left", "panda_hand", "allegro_right", "baxter_gripper"])
def test_sphere_covers_contain_every_surface_point(name, rng):
    g = hand(name)
    for obj in g.geometry.geometryObjects:
        centres, radii = sphere_cover(obj.geometry, 0.006)
        assert 1 <= len(centres) <= (MAX_MESH_SPHERES if hasattr(obj.geometry, "tri_indices") else 1000)
        assert _uncovered(_surface_points(obj.geometry, rng), centres, radii) <= 1e-12, obj.name


@needs_hands
def test_mesh_covers_fit_the_mesh_not_its_box():
    """Tens of spheres per mesh, none much larger than the mesh's own thickness; centres near the mesh."""
    g = hand("dex3_left")
    for obj in g.geometry.geometryObjects:
        if not hasattr(obj.geometry, "tri_indices"):
            continue
        V, _ = mesh_triangles(obj.geometry)
        centres, radii = sphere_cover(obj.geometry, 0.006)
        extent = np.ptp(V, axis=0)
        assert 10 <= len(centres) <= MAX_MESH_SPHERES
        # every sphere is within the mesh's box, and the cover's spheres are smaller than the box's half diagonal
        assert np.all(centres >= V.min(0) - 1e-9) and np.all(centres <= V.max(0) + 1e-9)
        assert radii.max() < 0.5 * np.linalg.norm(extent)
        # the centre of the bounding box is not a sample's (the former cover dropped it)
        assert np.linalg.norm(centres.mean(0) - V.mean(0)) < 0.25 * np.linalg.norm(extent)


def test_primitive_covers_contain_the_two_finger_hand(rng):
    g = Gripper(_urdf(), ["finger_1_tip", "finger_2_tip"])
    for obj in g.geometry.geometryObjects:
        centres, radii = sphere_cover(obj.geometry, 0.006)
        assert _uncovered(_surface_points(obj.geometry, rng), centres, radii) <= 1e-12, obj.name


@functools.cache
def _urdf(tip: str = "round") -> str:
    import tempfile
    from pathlib import Path

    path = Path(tempfile.mkdtemp()) / f"two_finger_{tip}.urdf"
    path.write_text(two_finger_urdf(tip=tip))
    return str(path)


@needs_hands
def test_samples_are_tagged_with_the_finger_that_moves_them(rng):
    """Move one finger's joints (Pinocchio FK): exactly the samples tagged with it, or its branch, move."""
    g = hand("allegro_right", ("thumb", "index"))
    samples = _samples(g)
    data = g.model.createData()
    q0 = (g.lower + g.upper) / 2

    def world(q):
        pin.forwardKinematics(g.model, data, q)
        return np.array([data.oMi[s.joint].act(s.point_m) for s in samples])

    base = world(q0)
    branches = {s.branch for s in samples}
    assert len(branches - {0}) == 4  # thumb, index, middle, ring: one branch each
    for b in branches - {0}:
        q = q0.copy()
        for j in range(1, g.model.njoints):
            if list(g.model.supports[j])[1] == b:
                q[g.model.joints[j].idx_q] += 0.3
        moved = np.linalg.norm(world(q) - base, axis=1) > 1e-9
        tagged = np.array([s.branch == b for s in samples])
        np.testing.assert_array_equal(moved, tagged)
        fingers = {s.finger for s, m in zip(samples, moved, strict=True) if m}
        assert len(fingers) == 1
        (finger,) = fingers
        if finger is None:  # a finger that does not grasp (middle, ring)
            assert not any(b in g.model.supports[g.model.frames[f].parentJoint] for f in g.tip_ids)
        else:
            assert b in g.model.supports[g.model.frames[g.tip_ids[finger]].parentJoint]
    assert {s.finger for s in samples if s.branch == 0} == {None}
    assert {s.finger for s in samples} == {None, 0, 1}


@pytest.mark.parametrize("tip", ["round", "flat"])
def test_touch_zones_leave_out_only_what_reaches_the_fingertip(tip):
    tips = (
        [{"frame": f"finger_{k}_tip", "radius": 0.003} for k in (1, 2)]
        if tip == "round"
        else ["finger_1_tip", "finger_2_tip"]
    )
    spec = Problem.from_dict(
        {
            "object": {"shape": "sphere", "radius": 0.03, "mass": 0.1},
            "gripper": {"urdf": _urdf(tip), "fingertips": tips},
        }
    ).gripper
    g = Gripper.from_spec(spec)
    samples = _samples(g)
    extents = touch_extents_m(g.tip_radii, g.tip_sizes)
    np.testing.assert_allclose(extents, 0.003 if tip == "round" else 0.0)
    everything = [
        (int(o.parentJoint), o.placement.act(c), r, o.name)
        for o in g.geometry.geometryObjects
        for c, r in zip(*sphere_cover(o.geometry, 0.006), strict=True)
    ]
    kept = {(s.geometry, tuple(np.round(s.point_m, 12))) for s in samples}
    for joint, c, r, name in everything:
        reaches = any(
            joint == g.model.frames[f].parentJoint
            and np.linalg.norm(c - g.model.frames[f].placement.translation) < e + r
            for f, e in zip(g.tip_ids, extents, strict=True)
        )
        assert ((name, tuple(np.round(c, 12))) in kept) == (not reaches), name
    # the round tip's own sphere is left out; the palm, knuckles and proximal links are whole
    assert not any(s.geometry.endswith("distal_1") for s in samples)
    for name in ("palm_0", "finger_1_base_0", "finger_1_proximal_0"):
        assert sum(s.geometry == name for s in samples) == sum(e[3] == name for e in everything)


def test_the_former_interface_still_gives_the_cover():
    g = Gripper(_urdf(), ["finger_1_tip", "finger_2_tip"])
    tips = [(g.model.frames[f].parentJoint, g.model.frames[f].placement.translation) for f in g.tip_ids]
    samples, excl = collision_samples(g.geometry, tips, 0.006, None)
    assert excl == pytest.approx(0.006)  # twice the distal cylinders' radius
    assert samples and all(s.finger is None and s.branch == 0 for s in samples)
    for s in samples:
        for j, p in tips:
            assert s.joint != j or np.linalg.norm(s.point_m - p) >= excl * (1 - 1e-6)


@pytest.mark.parametrize(("tip", "radius"), [("flat", 0.0), ("round", 0.003)])
def test_touch_cones_of_the_paper_hand(tip, radius):
    """Flat disc: the rim stays within the allowance a for tilts up to asin(a / r); round: the front
    hemisphere and a little beyond (the cylinder behind the sphere enters by l3 |u_z|)."""
    g = Gripper(_urdf(tip), ["finger_1_tip", "finger_2_tip"])
    a, r, l3 = 4e-4, 0.003, 0.015
    expected = math.asin(a / r) if tip == "flat" else math.pi / 2 + math.asin(a / l3)
    for cone in touch_cones(g.model, g.geometry, g.tip_ids, [radius, radius], allowance_m=a, directions=6000):
        assert cone.allowance_m == a
        got = math.acos(cone.cos_half_angle)
        spacing = math.sqrt(4 * math.pi / 6000)  # the directions' spacing
        assert got == pytest.approx(expected, abs=2 * spacing)
        assert abs(cone.axis[2]) > 0.97 and cone.axis[2] > 0  # along the distal link
