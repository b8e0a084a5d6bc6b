"""The posture verifier (graspopt.checks.posture) against independent numbers.

Clearance: analytic distances for simple known configurations (coal must be
exact), and dense numpy points on each collision geometry of the hand (grids
filling the primitives, points on the triangles Pinocchio loaded for meshes;
no coal, no graspopt sampling). Torques: Pinocchio from the URDF, written out
here. The case studies run with the paper's hand as bundled (round fingertips:
sphere tips of the link radius at the tip frames).
"""

from __future__ import annotations

import functools
import math

import coal
import numpy as np
import pinocchio as pin
import pytest
from scipy.spatial.transform import Rotation

from graspopt import Box, Cylinder, Ellipsoid, Sphere, Superquadric
from graspopt.checks.posture import (
    FINGER_ENTRY_TOL_M,
    HAND_ENTRY_TOL_M,
    check_posture,
    finger_distances,
    geometry_clearances,
    geometry_distances,
    hand_clearance,
    touch_depths,
)
from graspopt.hands.gripper import Gripper
from graspopt.hands.two_finger import two_finger_urdf
from graspopt.model.hand import FingertipSpec, example_robot_data_dir
from graspopt.model.problem import Problem
from graspopt.objects.placed import place

CASE1 = "case1_force_and_weight"
TIPS = ["finger_1_tip", "finger_2_tip"]
LINK_RADIUS_M = 0.003
ROUND_TIPS = tuple({"frame": t, "radius": LINK_RADIUS_M} for t in TIPS)
#: the case studies' stage-1 optima [N^2] (the paper's hand does not enter stage 1)
STAGE1_OPTIMA = {"case1_force_and_weight": 69.4908, "case2_weight_only": 13.8982}

needs_hands = pytest.mark.skipif(example_robot_data_dir() is None, reason="example-robot-data is not installed")


@pytest.fixture(scope="module")
def cases(case_results):
    """Both case studies with the bundled, round-tipped paper hand (the session's): name -> (GraspResult, Gripper)."""
    out = {}
    for name, (res, gripper, _) in case_results.items():
        assert res.status == "success", res.message
        assert [t.to_value() for t in res.problem.gripper.fingertips] == list(ROUND_TIPS)  # the premise
        out[name] = (res, gripper)
    return out


# -- independent geometry ------------------------------------------------------------------------------------
def _sdf(shape, p):
    """Signed distance of world points to a sphere or box at the origin, in numpy."""
    if isinstance(shape, Sphere):
        return np.linalg.norm(p, axis=1) - shape.radius_m
    q = np.abs(p) - shape.size_m / 2
    return np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(axis=1), 0.0)


def _filled(geom, step):
    """A grid of points filling a coal primitive, its surface, edges and corners included, in its own frame."""
    if isinstance(geom, coal.Box):
        h = np.asarray(geom.halfSide)
        axes = [np.linspace(-v, v, max(3, math.ceil(2 * v / (8 * step)) + 1)) for v in h]
        return np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    if isinstance(geom, coal.Cylinder):
        r, hl = geom.radius, geom.halfLength
        rho = np.linspace(0, r, 7)
        a = np.linspace(0, 2 * np.pi, 180, endpoint=False)
        z = np.linspace(-hl, hl, math.ceil(2 * hl / step) + 1)
        R, A, Z = np.meshgrid(rho, a, z, indexing="ij")
        return np.stack([R * np.cos(A), R * np.sin(A), Z], -1).reshape(-1, 3)
    if isinstance(geom, coal.Sphere):
        rho = np.linspace(0, geom.radius, 5)
        th = np.linspace(0, np.pi, 181)
        ph = np.linspace(0, 2 * np.pi, 360, endpoint=False)
        R, T, P = np.meshgrid(rho, th, ph, indexing="ij")
        return np.stack([R * np.sin(T) * np.cos(P), R * np.sin(T) * np.sin(P), R * np.cos(T)], -1).reshape(-1, 3)
    raise AssertionError(type(geom))


def _triangles(geom):
    V = np.asarray(geom.vertices())
    F = np.array([[t[0], t[1], t[2]] for t in (geom.tri_indices(i) for i in range(geom.num_tris))])
    return V[F]


def _mesh_dense_min(shape, tri, n=24):
    """The least object distance over a mesh's surface: its vertices, then a barycentric grid (n per edge) on
    the triangles that come within 3 mm of the least vertex value."""
    v = _sdf(shape, tri.reshape(-1, 3)).reshape(-1, 3)
    near = tri[v.min(axis=1) < v.min() + 0.003]
    i, j = np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij")
    ok = i + j <= n
    a, b = (i[ok] / n)[None, :, None], (j[ok] / n)[None, :, None]
    pts = near[:, None, 0] + a * (near[:, None, 1] - near[:, None, 0]) + b * (near[:, None, 2] - near[:, None, 0])
    return min(float(v.min()), float(_sdf(shape, pts.reshape(-1, 3)).min()))


def _placed_geometry(urdf, q):
    """The URDF's collision geometry placed at ``q`` by Pinocchio alone (base frame)."""
    model = pin.buildModelFromUrdf(str(urdf))
    data = model.createData()
    geom = pin.buildGeomFromUrdf(model, str(urdf), pin.GeometryType.COLLISION)
    gdata = pin.GeometryData(geom)
    pin.framesForwardKinematics(model, data, q)
    pin.updateGeometryPlacements(model, data, geom, gdata)
    return geom, gdata


def _dense_clearances(urdf, shape, T, q, step=1e-4):
    """Per collision geometry: the least object distance over the grid points filling it."""
    geom, gdata = _placed_geometry(urdf, q)
    out = {}
    for k, go in enumerate(geom.geometryObjects):
        pts = _filled(go.geometry, step) @ np.array(gdata.oMg[k].rotation).T + gdata.oMg[k].translation
        out[go.name] = float(_sdf(shape, pts @ T[:3, :3].T + T[:3, 3]).min())
    return out


def _coal_clearances(urdf, shape, T, q):
    """coal's signed distance of every collision geometry of the URDF to a sphere or box object, written out here."""
    geom, gdata = _placed_geometry(urdf, q)
    target = coal.Sphere(shape.radius_m) if isinstance(shape, Sphere) else coal.Box(*shape.size_m)
    world = pin.SE3(T[:3, :3], T[:3, 3])
    out = {}
    for k, go in enumerate(geom.geometryObjects):
        M = world * gdata.oMg[k]
        req, res = coal.DistanceRequest(), coal.DistanceResult()
        req.enable_signed_distance = True
        out[go.name] = coal.distance(
            go.geometry, coal.Transform3s(M.rotation, M.translation), target, coal.Transform3s(), req, res
        )
    return out


def _round(frame):
    """The round-tipped hand's fingertip: a sphere of the link radius centred on the tip frame."""
    return FingertipSpec(kind="sphere", frame=frame, radius_m=LINK_RADIUS_M)


def _box_surface(h, step):
    """A grid ``step`` apart on the faces of a box of half extents ``h`` (edges and corners included)."""
    out = []
    for k in range(3):
        i, j = (k + 1) % 3, (k + 2) % 3
        U, V = np.meshgrid(*[np.linspace(-h[a], h[a], math.ceil(2 * h[a] / step) + 1) for a in (i, j)])
        for sign in (-1.0, 1.0):
            P = np.zeros((U.size, 3))
            P[:, k], P[:, i], P[:, j] = sign * h[k], U.ravel(), V.ravel()
            out.append(P)
    return np.concatenate(out)


def _pose(R, t):
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    return T


@functools.cache
def _paper_hand(tip: str) -> str:
    import tempfile
    from pathlib import Path

    path = Path(tempfile.mkdtemp()) / f"two_finger_{tip}.urdf"
    path.write_text(two_finger_urdf(tip=tip))
    return str(path)


# -- a hand made for known distances --------------------------------------------------------------------------
def _probe_urdf(palm_geometry: str) -> str:
    """Two small fingers above a palm whose collision geometry is given."""
    fingers = "".join(
        f"""
  <joint name="j{i}" type="revolute"><parent link="palm"/><child link="f{i}"/>
    <origin xyz="{x} 0 0.02"/><axis xyz="0 1 0"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
  <link name="f{i}"><collision><origin xyz="0 0 0.01"/><geometry><cylinder radius="0.002" length="0.02"/></geometry>
    </collision></link>
  <joint name="t{i}" type="fixed"><parent link="f{i}"/><child link="finger_{i}_tip"/><origin xyz="0 0 0.02"/></joint>
  <link name="finger_{i}_tip"/>"""
        for i, x in ((1, 0.02), (2, -0.02))
    )
    return f"""<?xml version="1.0"?>
<robot name="probe">
  <link name="palm"><collision><geometry>{palm_geometry}</geometry></collision></link>{fingers}
</robot>
"""


@pytest.fixture(scope="module")
def probes(tmp_path_factory):
    d = tmp_path_factory.mktemp("probe")
    out = {}
    for name, xml in (("sphere", '<sphere radius="0.01"/>'), ("box", '<box size="0.04 0.02 0.01"/>')):
        path = d / f"{name}.urdf"
        path.write_text(_probe_urdf(xml))
        out[name] = Gripper(path, TIPS)
    return out


KNOWN = [
    # palm, object, palm centre in the world (before the random rotation about the object), distance
    ("sphere", Sphere(0.05, 1.0), [0.0, 0.0, 0.05 + 0.01 + 0.0023], 0.0023),
    ("sphere", Sphere(0.05, 1.0), [0.0, 0.0, 0.05 + 0.01 - 0.0017], -0.0017),
    ("box", Sphere(0.05, 1.0), [0.0, 0.0, 0.05 + 0.005 + 0.0031], 0.0031),
    ("sphere", Box([0.1, 0.08, 0.06], 1.0), [0.02, -0.01, 0.03 + 0.01 + 0.0042], 0.0042),
    # near the box's corner, along its diagonal
    ("sphere", Box([0.1, 0.08, 0.06], 1.0), np.array([0.05, 0.04, 0.03]) + (0.01 + 0.003) / math.sqrt(3), 0.003),
]


@pytest.mark.parametrize(("palm", "shape", "centre", "distance"), KNOWN)
def test_coal_clearance_is_exact_for_known_configurations(probes, palm, shape, centre, distance):
    gripper = probes[palm]
    rotations = Rotation.random(4, random_state=3).as_matrix() if isinstance(shape, Sphere) else [np.eye(3)]
    for Rw in rotations:
        # the whole scene turned about the object's centre: the distance cannot change
        T = _pose(Rw, Rw @ np.asarray(centre, float))
        got = geometry_clearances(gripper, shape, T, np.zeros(2))
        assert got["palm_0"] == pytest.approx(distance, abs=1e-9)
        assert hand_clearance(gripper, shape, T, np.zeros(2)) == pytest.approx(distance, abs=1e-9)


def test_an_object_wholly_inside_a_primitive_link_is_found(probes):
    """A 4 mm sphere inside the probe's 40 x 20 x 10 mm palm box: coal's signed distance is its depth."""
    gripper = probes["box"]
    centre = np.array([0.006, -0.002, 0.001])  # the object's centre, in the palm's frame
    T = _pose(np.eye(3), -centre)
    # to get out, the sphere moves 5 - 1 = 4 mm along z (the nearest face), plus its radius
    expected = -(0.005 - 0.001 + 0.004)
    (palm,) = [g for g in geometry_distances(gripper, Sphere(0.004, 0.1), T, np.zeros(2)) if g.name == "palm_0"]
    assert palm.distance_m == pytest.approx(expected, abs=1e-9)


def test_a_primitive_link_wholly_inside_the_object_is_found(probes):
    """The probe's 10 mm palm ball wholly inside a 50 mm sphere, centres 5 mm apart: coal's signed distance is
    the translation that separates the two balls, -(R + r - 5 mm)."""
    gripper = probes["sphere"]
    T = _pose(np.eye(3), [0.0, 0.005, 0.0])
    (palm,) = [g for g in geometry_distances(gripper, Sphere(0.05, 0.1), T, np.zeros(2)) if g.name == "palm_0"]
    assert palm.distance_m == pytest.approx(-(0.05 + 0.01 - 0.005), abs=1e-9)


# -- the paper's hand with round fingertips -----------------------------------------------------------------------
def test_round_tip_case_studies_keep_every_part_out_of_the_object(cases):
    """At every returned posture: coal on the URDF's own collision geometry (nothing of graspopt), the tip
    spheres' surfaces on their contacts, and stage 1 as before."""
    for name, (res, gripper) in cases.items():
        c = res.contacts
        assert c.objective == pytest.approx(STAGE1_OPTIMA[name], abs=1e-4)
        model = pin.buildModelFromUrdf(str(gripper.urdf_path))
        data = model.createData()
        for post in res.postures:
            d = _coal_clearances(gripper.urdf_path, res.problem.object, post.base_transform, post.q)
            assert min(d.values()) >= -HAND_ENTRY_TOL_M, (name, d)
            assert min(d.values()) >= -1e-6  # in fact they only touch
            pin.framesForwardKinematics(model, data, post.q)
            T = post.base_transform
            for tip, k in zip(TIPS, post.assignment, strict=True):
                centre = T[:3, :3] @ data.oMf[model.getFrameId(tip)].translation + T[:3, 3]
                np.testing.assert_allclose(centre, c.points_m[k] + LINK_RADIUS_M * c.normals[k], atol=1e-6)


def test_clearance_of_the_case_study_postures_matches_dense_sampling(cases):
    res, gripper = cases[CASE1]
    shape = res.problem.object
    for post in res.postures:
        got = geometry_clearances(gripper, shape, post.base_transform, post.q)
        ref = _dense_clearances(gripper.urdf_path, shape, post.base_transform, post.q)
        assert got.keys() == ref.keys()
        for name, d in ref.items():
            assert got[name] == pytest.approx(d, abs=1e-4), name


def _placed(gripper, shape, q, Rw, direction, gap_m):
    """The base along ``direction`` from the object where the hand's clearance is ``gap_m`` (bisection)."""
    lo, hi = 0.0, 0.3
    for _ in range(28):
        s = (lo + hi) / 2
        if hand_clearance(gripper, shape, _pose(Rw, s * direction), q) < gap_m:
            lo = s
        else:
            hi = s
    return _pose(Rw, hi * direction)


@pytest.mark.parametrize("shape", [Sphere(0.04, 1.0), Box([0.06, 0.05, 0.04], 1.0)], ids=["sphere", "box"])
def test_clearance_near_an_object_matches_dense_sampling(cases, shape):
    gripper = cases[CASE1][1]
    rng = np.random.default_rng(11)
    for _ in range(3):
        q = rng.uniform(gripper.lower, gripper.upper)
        Rw = Rotation.random(random_state=rng).as_matrix()
        direction = rng.standard_normal(3)
        T = _placed(gripper, shape, q, Rw, direction / np.linalg.norm(direction), 0.002)
        got = geometry_clearances(gripper, shape, T, q)
        ref = _dense_clearances(gripper.urdf_path, shape, T, q)
        for name, d in ref.items():
            assert got[name] == pytest.approx(d, abs=1e-4), name


@pytest.mark.parametrize("tilt_deg", [0.0, 30.0])
def test_the_flat_tip_enters_a_tilted_contact_and_the_round_one_does_not(tilt_deg):
    """Finger 1's distal link on the top face of a small box, tilted by theta from its normal: the flat
    disc's rim enters by r sin(theta); the round tip, its sphere on the face, does not enter."""
    theta = math.radians(tilt_deg)
    shape = Box([0.012, 0.012, 0.012], 0.1)
    q = np.array([0.0, 0.0, 0.0, 0.0, -1.2, 0.0])  # finger 2 swung away
    # the tip frame's z (along the link, outwards) into the face, tilted about y
    R_tip = Rotation.from_euler("y", math.pi + theta).as_matrix()
    for tip, lift in (("flat", 0.0), ("round", LINK_RADIUS_M)):
        g = Gripper(_paper_hand(tip), TIPS if tip == "flat" else [_round(t) for t in TIPS])
        g.pin_forward(q)
        base_T_tip = g.data.oMf[g.tip_ids[0]].homogeneous
        world_T_tip = _pose(R_tip, [0.0, 0.0, 0.006 + lift])
        T = world_T_tip @ np.linalg.inv(base_T_tip)
        depth = touch_depths(g, shape, T, q)[0]
        expected = LINK_RADIUS_M * math.sin(theta) if tip == "flat" else 0.0
        assert depth == pytest.approx(expected, abs=1e-9), tip
        chk = check_posture(
            g, shape, T, q, g.pin_tip_positions(T, q), np.zeros((2, 6)), manipulability_floor=0.0, effort_Nm=None
        )
        entered = any("'s link" in p for p in chk.problems)
        assert entered == (expected > 5e-4), chk.problems


# -- meshes ------------------------------------------------------------------------------------------------------
@functools.cache
def _preset(name):
    spec = Problem.from_dict(
        {"object": {"shape": "sphere", "radius": 0.03, "mass": 0.1}, "gripper": {"preset": name}}
    ).gripper
    return Gripper.from_spec(spec)


@needs_hands
@pytest.mark.parametrize("name", ["dex3_left", "allegro_right"])
@pytest.mark.parametrize("gap_m", [0.003, 0.0004, -0.0004, -0.003])
def test_link_distances_match_dense_sampling(name, gap_m, rng):
    """Objects placed next to (or into) single links: graspopt's distance vs dense points on the link's
    surface (the triangles Pinocchio loaded for a mesh; a fine grid on an Allegro box), within 0.1 mm.

    A box link entering a box object is the exception: coal's penetration depth (the least translation
    that separates them) may exceed the depth of the link's deepest point."""
    g = _preset(name)
    q = (g.lower + g.upper) / 2
    gdata = pin.GeometryData(g.geometry)
    g.pin_forward(q)
    pin.updateGeometryPlacements(g.model, g.data, g.geometry, gdata)
    picked = [
        k for k, o in enumerate(g.geometry.geometryObjects) if isinstance(o.geometry, (coal.BVHModelOBBRSS, coal.Box))
    ]
    for k in picked[:: max(1, len(picked) // 3)]:
        obj, M = g.geometry.geometryObjects[k], gdata.oMg[k]
        if isinstance(obj.geometry, coal.Box):
            surf = _box_surface(np.asarray(obj.geometry.halfSide), 2.5e-4) @ M.rotation.T + M.translation
        else:
            surf = _triangles(obj.geometry) @ M.rotation.T + M.translation
        out = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
        far = surf.reshape(-1, 3)[np.argmax(surf.reshape(-1, 3) @ out)]
        R = Rotation.align_vectors([[0.0, 0.0, -1.0]], [out])[0].as_matrix()  # the link's far side faces down
        for shape in (Sphere(0.02, 0.1), Box([0.03, 0.04, 0.05], 0.1)):
            # the link's far point gap_m above the object's top, a little off its axis
            top = shape.radius_m if isinstance(shape, Sphere) else shape.size_m[2] / 2
            T = _pose(R, np.array([0.0015, -0.001, top + gap_m]) - R @ far)
            got = {d.name: d.distance_m for d in geometry_distances(g, shape, T, q)}[obj.name]
            world = surf @ T[:3, :3].T + T[:3, 3]
            ref = _mesh_dense_min(shape, world) if surf.ndim == 3 else float(_sdf(shape, world).min())
            if surf.ndim == 3 or gap_m > 0 or isinstance(shape, Sphere):
                assert got == pytest.approx(ref, abs=1e-4), (obj.name, type(shape).__name__)
            else:  # a box into a box: coal's penetration depth, never less than the deepest point's
                assert got <= ref + 1e-9, (obj.name, type(shape).__name__)
            if surf.ndim == 3:  # the least over the triangles: no sample on them is lower
                assert got <= ref + 2e-6


@needs_hands
def test_an_object_wholly_inside_a_mesh_link_is_found():
    """A 2 mm sphere at a point inside a closed Dex3 mesh (by ray parity here): coal's distance is positive,
    the verifier finds it inside, as deep as the object's own centre."""
    g = _preset("dex3_left")
    q = np.zeros(g.nq)
    k = next(i for i, o in enumerate(g.geometry.geometryObjects) if o.name == "left_hand_index_0_link_0")
    obj = g.geometry.geometryObjects[k]
    tri = _triangles(obj.geometry)
    V = tri.reshape(-1, 3)
    # a point inside: the middle of the first interval of a ray through the mesh along x
    y, z = np.median(V[:, 1]), np.median(V[:, 2])
    hits = []
    for a, b, c in tri:
        M = np.column_stack([b - a, c - a, [-1.0, 0.0, 0.0]])
        if abs(np.linalg.det(M)) < 1e-18:
            continue
        u, v, t = np.linalg.solve(M, np.array([0.0, y, z]) - a)
        if u >= 0 and v >= 0 and u + v <= 1:
            hits.append(t)
    hits = sorted(hits)
    assert len(hits) >= 2 and len(hits) % 2 == 0
    inside_local = np.array([(hits[0] + hits[1]) / 2, y, z])
    gdata = pin.GeometryData(g.geometry)
    g.pin_forward(q)
    pin.updateGeometryPlacements(g.model, g.data, g.geometry, gdata)
    p = gdata.oMg[k].act(inside_local)
    shape = Sphere(0.002, 0.01)
    T = _pose(np.eye(3), -p)
    (d,) = [x for x in geometry_distances(g, shape, T, q) if x.name == obj.name]
    assert d.inside and d.distance_m == pytest.approx(-0.002, abs=1e-12)
    chk = check_posture(
        g, shape, T, q, g.pin_tip_positions(T, q), np.zeros((3, 6)), manipulability_floor=0.0, effort_Nm=None
    )
    assert any("inside the object" in x for x in chk.problems)
    # the other way round: the whole link inside a large sphere whose centre is 40 mm off it
    big = Sphere(0.12, 0.1)
    T = _pose(np.eye(3), -p - [0.0, 0.0, 0.04])
    (d,) = [x for x in geometry_distances(g, big, T, q) if x.name == obj.name]
    world = tri @ (T[:3, :3] @ gdata.oMg[k].rotation).T + (T[:3, :3] @ gdata.oMg[k].translation + T[:3, 3])
    assert not d.inside
    assert d.distance_m == pytest.approx(_mesh_dense_min(big, world), abs=1e-4)
    assert d.distance_m < -0.05


# -- fingers against fingers -------------------------------------------------------------------------------------
def test_fingers_passing_through_each_other_are_found():
    """Both fingers of the round-tipped hand curled to meet: the tip spheres overlap by 2 r - |c1 - c2|."""
    g = Gripper(_paper_hand("round"), [_round(t) for t in TIPS])

    def posture(b):
        return np.array([0.0, 1.2, b, 0.0, 1.2, b])

    def gap(b):
        P = g.pin_tip_positions(np.eye(4), posture(b))
        return float(np.linalg.norm(P[0] - P[1]))

    lo, hi = -0.6, -0.2  # the tips cross between these (both curl towards the palm centre)
    assert gap(lo) > 0.004 > gap(hi) or gap(lo) < 0.004 < gap(hi)
    for _ in range(60):
        mid = (lo + hi) / 2
        if (gap(mid) > 0.004) == (gap(lo) > 0.004):
            lo = mid
        else:
            hi = mid
    q = posture((lo + hi) / 2)
    centres = g.pin_tip_positions(np.eye(4), q)
    overlap = 2 * LINK_RADIUS_M - float(np.linalg.norm(centres[0] - centres[1]))
    assert overlap == pytest.approx(0.002, abs=1e-9)
    pairs = {(a, b): d for a, b, d in finger_distances(g, q)}
    assert pairs[("finger_1_distal_1", "finger_2_distal_1")] == pytest.approx(-overlap, abs=1e-9)
    shape = Sphere(0.01, 0.1)
    T = _pose(np.eye(3), [0.0, 0.0, -0.2])  # the object far away
    chk = check_posture(
        g, shape, T, q, g.pin_tip_positions(T, q), np.zeros((2, 6)), manipulability_floor=0.0, effort_Nm=None
    )
    assert any("fingers pass through each other" in p for p in chk.problems), chk.problems
    assert chk.finger_clearance_m <= -overlap + 1e-9


def test_the_case_study_fingers_keep_apart(cases):
    for res, gripper in cases.values():
        for post in res.postures:
            assert min(d for _, _, d in finger_distances(gripper, post.q)) > FINGER_ENTRY_TOL_M


# -- check_posture's verdicts -----------------------------------------------------------------------------------
def _pin_torques(urdf, T, q, tips, wrenches, points):
    """tau = sum_i J_i(p_i)^T w_i with each force at its contact point ``p_i`` (Pinocchio)."""
    model = pin.buildModelFromUrdf(str(urdf))
    data = model.createData()
    pin.computeJointJacobians(model, data, q)
    pin.framesForwardKinematics(model, data, q)
    R, t = T[:3, :3], T[:3, 3]
    tau = np.zeros(model.nv)
    for tip, w, p in zip(tips, wrenches, points, strict=True):
        fid = model.getFrameId(tip)
        J = pin.getFrameJacobian(model, data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        Jv, Jw = R @ J[:3], R @ J[3:]
        Jv = Jv - pin.skew(p - (R @ data.oMf[fid].translation + t)) @ Jw
        tau += np.vstack([Jv, Jw]).T @ w
    return tau, [model.names[j] for j in range(1, model.njoints)], np.asarray(model.effortLimit)


def _check(gripper, res, post, wrenches, effort=True, targets=None):
    c = res.contacts
    k = post.assignment
    return check_posture(
        gripper,
        res.problem.object,
        post.base_transform,
        post.q,
        gripper.tip_targets(c.points_m[k], c.normals[k]) if targets is None else targets,
        wrenches,
        manipulability_floor=0.05,
        effort_Nm=gripper.effort if effort else None,
        points_m=c.points_m[k],
    )


def test_a_palm_inside_the_object_is_rejected(cases):
    res, gripper = cases[CASE1]
    R_obj = res.problem.object.radius_m
    depth = 0.002
    # fingers straight up (q = 0), the palm's lower face (6 mm below the base) 2 mm inside the sphere
    T = _pose(np.eye(3), [0.0, 0.0, R_obj + 0.006 - depth])
    chk = check_posture(
        gripper, res.problem.object, T, np.zeros(gripper.nq), np.zeros((2, 3)), np.zeros((2, 6)),
        manipulability_floor=0.0, effort_Nm=gripper.effort,
    )  # fmt: skip
    assert not chk.ok
    assert chk.clearance_m == pytest.approx(-depth, abs=1e-6)
    assert any("inside the object" in p for p in chk.problems), chk.problems


def test_the_case_study_postures_pass(cases):
    for res, gripper in cases.values():
        for post in res.postures:
            chk = _check(gripper, res, post, res.contacts.wrenches[post.assignment])
            assert chk.ok, chk.problems
            assert chk.fingertip_error_m < 1e-6
            assert chk.clearance_m > 0 and max(chk.touch_m) < 1e-9
            tau, _, _ = _pin_torques(
                gripper.urdf_path, post.base_transform, post.q, TIPS,
                res.contacts.wrenches[post.assignment], res.contacts.points_m[post.assignment],
            )  # fmt: skip
            np.testing.assert_allclose(chk.tau_Nm, tau, atol=1e-12)
            np.testing.assert_allclose(post.tau_Nm, tau, atol=1e-9)


def test_an_over_effort_posture_names_its_joints(cases):
    res, gripper = cases[CASE1]
    post = res.postures[0]
    wrenches = 50.0 * res.contacts.wrenches[post.assignment]  # the case's forces 50 times
    points = res.contacts.points_m[post.assignment]
    tau, names, effort = _pin_torques(gripper.urdf_path, post.base_transform, post.q, TIPS, wrenches, points)
    over = {n for n, t, e in zip(names, tau, effort, strict=True) if abs(t) > e}
    assert over  # the premise: these forces overload the hand here
    chk = _check(gripper, res, post, wrenches)
    assert not chk.ok
    assert np.abs(chk.tau_Nm - tau).max() < 1e-9
    named = {}
    for p in chk.problems:
        if p.startswith("joint "):
            name, rest = p[len("joint ") :].split(" needs ")
            named[name] = float(rest.split(" N m")[0])
    assert set(named) == over
    for n, t in named.items():
        assert t == pytest.approx(abs(tau[names.index(n)]), rel=1e-3)
    # with the limits as a report only, the same torques pass
    assert _check(gripper, res, post, wrenches, effort=False).ok


def test_a_fingertip_off_its_contact_is_rejected(cases):
    res, gripper = cases[CASE1]
    post = res.postures[0]
    c = res.contacts
    k = post.assignment
    targets = gripper.tip_targets(c.points_m[k], c.normals[k]) + np.array([[0.0, 0.0, 2e-6], [0.0, 0.0, 0.0]])
    chk = _check(gripper, res, post, c.wrenches[k], targets=targets)
    assert chk.fingertip_error_m == pytest.approx(2e-6, abs=1e-9)
    assert any("from its contact" in p for p in chk.problems)


@pytest.mark.parametrize(
    "shape",
    [
        Sphere(0.03, 0.1),
        Box([0.04, 0.06, 0.08], 0.1),
        place(Box([0.04, 0.06, 0.08], 0.1), [0.01, 0.02, -0.03], [0.4, -0.2, 1.0]),
        place(Cylinder(0.02, 0.07, 0.1), [0.0, -0.01, 0.02], [1.2, 0.3, 0.0]),
        Ellipsoid([0.03, 0.02, 0.05], 0.1),
    ],
    ids=lambda s: s.kind,
)
def test_lowest_m_is_the_symbolic_lowest_and_never_above_the_surface(shape, rng):
    """The numeric support function against the CasADi one, and against the surface's own points."""
    import casadi as ca

    from graspopt.checks.posture import lowest_m
    from graspopt.objects.symbolic import symbolic

    d, sp = ca.SX.sym("d", 3), ca.SX.sym("sp", len(shape.unit_params()))
    f = ca.Function("low", [d, sp], [symbolic(shape).lowest(d, sp)])
    pts, _ = shape.sample(rng.uniform(size=(20000, shape.coord_dim)))
    for u in rng.normal(size=(10, 3)):
        u /= np.linalg.norm(u)
        exact = lowest_m(shape, u)
        smooth = float(f(u, shape.unit_params())) * shape.characteristic_length  # errs low by its smoothing
        assert exact - 5e-5 * shape.characteristic_length <= smooth <= exact + 1e-12
        assert exact <= float((pts @ u).min()) + 1e-12


def test_lowest_m_of_a_mesh_is_its_least_vertex_and_a_superquadric_has_none():
    import trimesh

    from graspopt.checks.posture import lowest_m
    from graspopt.objects.mesh import mesh_from_trimesh

    tm = trimesh.creation.icosphere(2, 0.03)
    u = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    assert lowest_m(mesh_from_trimesh(tm, mass_kg=0.1), u) == pytest.approx(float((tm.vertices @ u).min()))
    assert lowest_m(Superquadric([0.03, 0.02, 0.04], [0.5, 0.5], 0.1), u) is None


@pytest.mark.parametrize("kind", ["box", "capsule"])
def test_a_mesh_s_casadi_lowest_is_its_hull_s_support(kind, rng):
    """Stage 2's support function of a mesh against trimesh's vertices: exact on a turned box mesh (8 hull
    vertices); on a capsule of 1000 hull vertices (64 kept) never below the least vertex by more than its
    smoothing, and, kept near a contact, exact along the directions whose lowest vertex lies within 3 mm of it."""
    import casadi as ca
    import trimesh

    from graspopt.checks.posture import lowest_m
    from graspopt.objects.mesh import mesh_from_trimesh
    from graspopt.objects.symbolic import symbolic

    if kind == "box":
        tm = trimesh.creation.box(extents=[0.04, 0.05, 0.03])
        T = trimesh.transformations.random_rotation_matrix(rng.uniform(size=3))
        T[:3, 3] = [0.02, -0.01, 0.03]
        tm.apply_transform(T)
    else:
        tm = trimesh.creation.capsule(height=0.05, radius=0.02, count=[32, 32])
    mesh, V = mesh_from_trimesh(tm, mass_kg=0.1), np.asarray(tm.vertices)
    contact = V[int(np.argmin(V @ [1.0, 0.2, 0.1]))]
    d, sp = ca.SX.sym("d", 3), ca.SX.sym("sp", len(mesh.unit_params()))
    f = ca.Function("low", [d, sp], [symbolic(mesh).lowest(d, sp)])
    L, near_seen = mesh.characteristic_length, 0
    d0 = np.array([1.0, 0.2, 0.1]) / np.linalg.norm([1.0, 0.2, 0.1])
    for u in np.concatenate([rng.normal(size=(100, 3)), d0 + 0.1 * rng.normal(size=(100, 3))]):
        u /= np.linalg.norm(u)
        exact = float((V @ u).min())
        assert lowest_m(mesh, u) == pytest.approx(exact, abs=1e-12)
        smooth, near = (float(f(u, p)) * L for p in (mesh.unit_params(), mesh.unit_params_near(contact[None, :])))
        assert smooth >= exact - 5e-5 * L and near >= exact - 5e-5 * L
        if kind == "box":
            assert smooth <= exact + 1e-12 and near <= exact + 1e-12
        elif np.linalg.norm(V[int(np.argmin(V @ u))] - contact) <= 3e-3:
            near_seen += 1
            assert near <= exact + 1e-12
    assert kind == "box" or near_seen >= 20
