"""The posture verifier (graspopt.checks.posture) against independent numbers.

Clearance: analytic distances for simple known configurations (coal must be
exact), and a dense numpy grid of points filling each collision primitive of
the paper's gripper (no coal, no graspopt sampling). Torques: Pinocchio from
the URDF, written out here.
"""

from __future__ import annotations

import math

import coal
import numpy as np
import pinocchio as pin
import pytest
from scipy.spatial.transform import Rotation

from graspopt import Box, Sphere
from graspopt.checks.posture import check_posture, geometry_clearances, hand_clearance
from graspopt.stage2.gripper import Gripper

CASE1 = "case1_force_and_weight"
TIPS = ["finger_1_tip", "finger_2_tip"]


# -- independent geometry ------------------------------------------------------------------------------------
def _sdf(shape, p):
    """Signed distance of world points to a sphere or box at the origin, in numpy."""
    if isinstance(shape, Sphere):
        return np.linalg.norm(p, axis=1) - shape.radius_m
    q = np.abs(p) - shape.size_m / 2
    return np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(axis=1), 0.0)


def _filled(geom, step):
    """A grid of points filling a coal primitive, its surface, edges and corners included, in its own frame.

    Along a cylinder's axis the grid is ``step`` apart (a fingertip zone cuts it across); boxes, whose
    least distance lies on a vertex, an edge or a face, get a grid eight times coarser.
    """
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
        th = np.linspace(0, np.pi, 91)
        ph = np.linspace(0, 2 * np.pi, 180, endpoint=False)
        R, T, P = np.meshgrid(rho, th, ph, indexing="ij")
        return np.stack([R * np.sin(T) * np.cos(P), R * np.sin(T) * np.sin(P), R * np.cos(T)], -1).reshape(-1, 3)
    raise AssertionError(type(geom))


def _dense_clearances(urdf, shape, T, q, step=1e-4):
    """Per collision geometry: the least object distance over the grid points, less the fingertips' zones."""
    model = pin.buildModelFromUrdf(str(urdf))
    data = model.createData()
    geom = pin.buildGeomFromUrdf(model, str(urdf), pin.GeometryType.COLLISION)
    gdata = pin.GeometryData(geom)
    pin.framesForwardKinematics(model, data, q)
    pin.updateGeometryPlacements(model, data, geom, gdata)
    tip_frames = [model.getFrameId(t) for t in TIPS]
    tips = {model.frames[f].parentJoint: data.oMf[f].translation for f in tip_frames}
    radii = [g.geometry.radius for g in geom.geometryObjects if g.parentJoint in tips and hasattr(g.geometry, "radius")]
    excl = max(2 * max(radii), 0.004)  # the documented default: twice the distal links' radius
    out = {}
    for k, go in enumerate(geom.geometryObjects):
        pts = _filled(go.geometry, step) @ np.array(gdata.oMg[k].rotation).T + gdata.oMg[k].translation
        if go.parentJoint in tips:
            pts = pts[np.linalg.norm(pts - tips[go.parentJoint], axis=1) >= excl]
        out[go.name] = float(_sdf(shape, pts @ T[:3, :3].T + T[:3, 3]).min())
    return out


def _pose(R, t):
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    return T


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


def test_clearance_of_the_case_study_postures_matches_dense_sampling(case_results):
    res, gripper, _ = case_results[CASE1]
    shape = res.problem.object
    for post in res.postures:
        got = geometry_clearances(gripper, shape, post.base_transform, post.q)
        ref = _dense_clearances(gripper.urdf_path, shape, post.base_transform, post.q)
        assert got.keys() == ref.keys()
        for name, d in ref.items():
            assert got[name] == pytest.approx(d, abs=1e-4), name
        # the distal links' least distance lies on the zone's boundary, not on the sampled surface:
        # the verifier finds it (a surface-only sampler misses it by about 0.6 mm)
        assert min(got.values()) == pytest.approx(min(ref.values()), abs=1e-4)


def _placed(gripper, shape, q, Rw, direction, gap_m):
    """The base along ``direction`` from the object where the hand's clearance is ``gap_m`` (bisection)."""
    lo, hi = 0.0, 0.3
    for _ in range(40):
        s = (lo + hi) / 2
        if hand_clearance(gripper, shape, _pose(Rw, s * direction), q) < gap_m:
            lo = s
        else:
            hi = s
    return _pose(Rw, hi * direction)


@pytest.mark.parametrize("shape", [Sphere(0.04, 1.0), Box([0.06, 0.05, 0.04], 1.0)], ids=["sphere", "box"])
def test_clearance_near_an_object_matches_dense_sampling(case_results, shape):
    gripper = case_results[CASE1][1]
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


# -- check_posture's verdicts -----------------------------------------------------------------------------------
def _pin_torques(urdf, T, q, tips, wrenches):
    model = pin.buildModelFromUrdf(str(urdf))
    data = model.createData()
    pin.computeJointJacobians(model, data, q)
    pin.framesForwardKinematics(model, data, q)
    R = T[:3, :3]
    tau = np.zeros(model.nv)
    for tip, w in zip(tips, wrenches, strict=True):
        J = pin.getFrameJacobian(model, data, model.getFrameId(tip), pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        tau += np.vstack([R @ J[:3], R @ J[3:]]).T @ w
    return tau, [model.names[j] for j in range(1, model.njoints)], np.asarray(model.effortLimit)


def _check(gripper, res, post, wrenches, effort=True):
    c = res.contacts
    return check_posture(
        gripper,
        res.problem.object,
        post.base_transform,
        post.q,
        c.points_m[post.assignment],
        wrenches,
        manipulability_floor=0.05,
        effort_Nm=gripper.effort if effort else None,
    )


def test_a_palm_inside_the_object_is_rejected(case_results):
    res, gripper, _ = case_results[CASE1]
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


def test_the_case_study_postures_pass(case_results):
    res, gripper, _ = case_results[CASE1]
    for post in res.postures:
        chk = _check(gripper, res, post, res.contacts.wrenches[post.assignment])
        assert chk.ok, chk.problems
        assert chk.fingertip_error_m < 1e-6


def test_an_over_effort_posture_names_its_joints(case_results):
    res, gripper, _ = case_results[CASE1]
    post = res.postures[0]
    wrenches = 50.0 * res.contacts.wrenches[post.assignment]  # 500 N along +Y, the weight 50 times
    tau, names, effort = _pin_torques(gripper.urdf_path, post.base_transform, post.q, TIPS, wrenches)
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


def test_a_fingertip_off_its_contact_is_rejected(case_results):
    res, gripper, _ = case_results[CASE1]
    post = res.postures[0]
    c = res.contacts
    targets = c.points_m[post.assignment] + [[0.0, 0.0, 2e-6], [0.0, 0.0, 0.0]]
    chk = check_posture(
        gripper, res.problem.object, post.base_transform, post.q, targets, c.wrenches[post.assignment],
        manipulability_floor=0.05, effort_Nm=gripper.effort,
    )  # fmt: skip
    assert chk.fingertip_error_m == pytest.approx(2e-6, abs=1e-9)
    assert any("from its contact" in p for p in chk.problems)
