"""Real hands grasping: Allegro, Panda, Dex3 and Baxter presets, every success re-verified from the result JSON.

The verification reads only the result file and the original URDF: Pinocchio
on the whole robot's URDF (a hand cut out of a robot is placed by its root
link), the ``<mimic>`` couplings read from the XML here, the fingertips' surfaces
(sphere centres, pads' rectangles and normals) from the problem's own fingertip
tables, the torques ``J(p)^T w`` of Pinocchio's Jacobians at the contact points,
coal's distances on the URDF's collision geometry, and equilibrium and friction
in numpy. Each case is solved once for the session, by the session's solver (tests/conftest.py: test_sim.py
simulates two of these answers).
"""

from __future__ import annotations

import functools
import itertools
import json
import math
import xml.etree.ElementTree as ET

import coal
import numpy as np
import pinocchio as pin
import pytest
from scipy.optimize import minimize

from graspopt import GraspResult, Problem
from graspopt.model.hand import example_robot_data_dir
from graspopt.stage2.span import fingertip_spans

ROBOTS = example_robot_data_dir()
pytestmark = pytest.mark.skipif(ROBOTS is None, reason="example-robot-data (graspopt[hands]) is not installed")

CONTACT = {"model": "soft", "mu": 0.9, "torsion": 0.005, "safety": 1.25}
SPHERE45 = {"shape": "sphere", "radius": 0.045, "weight": 3.0}
SPHERE30 = {"shape": "sphere", "radius": 0.03, "weight": 3.0}

#: the Allegro's thumb and index (their span is checked below)
ALLEGRO_PINCH = {"preset": "allegro_right", "fingers": ["thumb", "index"]}
#: name -> (object, gripper table, contacts). The Allegro grasps with three fingers (no two-finger pinch: two
#: fingertips are the Panda's, Baxter's and Dex3's thumb-index grasps; four and five fingers are the Shadow hand's
#: in tests/test_mjcf.py, and the Allegro's four in ``benchmarks/hands.py``)
CASES = {
    "allegro_3": (SPHERE45, {"preset": "allegro_right", "fingers": ["thumb", "index", "middle"]}, 3),
    "panda_box": ({"shape": "box", "size": [0.05, 0.06, 0.07], "weight": 3.0}, {"preset": "panda_hand"}, 2),
    "panda_cylinder": (
        {"shape": "cylinder", "radius": 0.025, "height": 0.07, "weight": 3.0},
        {"preset": "panda_hand"},
        2,
    ),
    # stage 1 puts the contacts on the 50 x 60 faces, 100 mm apart: farther than the jaw opens
    "panda_tall_box": ({"shape": "box", "size": [0.05, 0.06, 0.1], "weight": 3.0}, {"preset": "panda_hand"}, 2),
    "dex3_2": (SPHERE30, {"preset": "dex3_right", "fingers": ["thumb", "index"]}, 2),
    # a ball wider than the palmar tips reach (issue 23): it rests on the knuckles' inner edges
    "dex3_3_60mm": (
        {"shape": "sphere", "radius": 0.03, "weight": 3.0},
        {"preset": "dex3_right", "fingers": ["thumb_pad", "index_edge", "middle_edge"]},
        3,
    ),
    "baxter_box": ({"shape": "box", "size": [0.04, 0.03, 0.05], "weight": 3.0}, {"preset": "baxter_gripper"}, 2),
    # every face pair at least 90 mm apart: beyond the Panda's pads
    "panda_too_big": ({"shape": "box", "size": [0.09, 0.1, 0.11], "weight": 3.0}, {"preset": "panda_hand"}, 2),
}
SUCCESSES = [n for n in CASES if n != "panda_too_big"]
FINGERTIP_TOL_M, NORMAL_TOL_RAD = 1e-6, 1e-6


def problem(name: str) -> Problem:
    obj, gripper, n = CASES[name]
    return Problem.from_dict({"object": obj, "contact": CONTACT, "gripper": gripper, "solve": {"contacts": n}})


class Solved:
    """Each case solved once, on first use, by the session's solver (``solved_once`` in tests/conftest.py)."""

    def __init__(self, once) -> None:
        self.once, self.solver = once, once.solver

    @functools.cache  # noqa: B019 - one instance per module
    def __getitem__(self, name: str) -> dict:
        return json.loads(self.once(problem(name)).to_json())

    def touch_zones(self, name: str) -> bool:
        """Whether the hand's collision model has the fingertips' touch zones (tagged by finger)."""
        g = self.solver.gripper(problem(name).gripper)
        return any(getattr(s, "finger", None) is not None for s in g.samples)


@pytest.fixture(scope="module")
def solved(solved_once) -> Solved:
    return Solved(solved_once)


# -- the independent reference ----------------------------------------------------------------------------
@functools.cache
def robot(urdf: str) -> tuple[pin.Model, dict[str, tuple[str, float, float]], dict[str, float]]:
    """Pinocchio's model of the whole URDF (no coupling), its ``<mimic>`` elements and effort limits read here."""
    root = ET.parse(urdf).getroot()
    mimic, effort = {}, {}
    for j in root.findall("joint"):
        if (m := j.find("mimic")) is not None:
            mimic[j.get("name")] = (m.get("joint"), float(m.get("multiplier", 1)), float(m.get("offset", 0)))
        if (lim := j.find("limit")) is not None and lim.get("effort") is not None:
            effort[j.get("name")] = float(lim.get("effort"))
    return pin.buildModelFromUrdf(urdf), mimic, effort


def pad_axes(normal, axis) -> tuple[np.ndarray, np.ndarray]:
    """A pad's sides as the problem file defines them: ``u`` along ``axis`` made orthogonal to ``n``, ``v = n x u``."""
    n, a = np.asarray(normal, float), np.asarray(axis, float)
    u = a - (a @ n) * n
    u /= np.linalg.norm(u)
    return u, np.cross(n, u)


def placed(js: dict, post: dict):
    """Pinocchio's model and data at the posture, and the hand root's placement in the result's world."""
    g = js["problem"]["gripper"]
    model, mimic, _ = robot(g["urdf"])
    q = pin.neutral(model)
    joints = post["joints"]
    for name, (master, k, b) in mimic.items():
        if name in joints:
            assert joints[name] == pytest.approx(k * joints[master] + b, abs=1e-12), name
    for name, v in joints.items():
        q[model.joints[model.getJointId(name)].idx_q] = v
    data = model.createData()
    pin.computeJointJacobians(model, data, q)
    pin.framesForwardKinematics(model, data, q)
    root = g.get("root_link") or model.frames[1].name
    world = pin.SE3(np.asarray(post["base_transform"])[:3, :3], np.asarray(post["base_transform"])[:3, 3])
    return model, data, world * data.oMf[model.getFrameId(root, pin.FrameType.BODY)].inverse()


def verify(js: dict) -> list[np.ndarray]:
    """Every posture of a success: fingertip surfaces on their contacts, torques, effort limits, no penetration."""
    assert js["status"] == "success", js["message"]
    _verify_forces(js)
    for post in js["postures"]:
        _verify_clearance(js, post)
    return [_verify_posture(js, post) for post in js["postures"]]


@functools.cache
def collision_geometry(urdf: str) -> pin.GeometryModel:
    assert ROBOTS is not None
    model, _, _ = robot(urdf)
    return pin.buildGeomFromUrdf(model, urdf, pin.COLLISION, package_dirs=[str(ROBOTS.parent.parent)])


def _object(obj: dict):
    if obj["shape"] == "sphere":
        return coal.Sphere(obj["radius"])
    if obj["shape"] == "box":
        return coal.Box(*obj["size"])
    return coal.Cylinder(obj["radius"], obj["height"])


def _sdf(obj: dict, p: np.ndarray) -> np.ndarray:
    if obj["shape"] == "sphere":
        return np.linalg.norm(p, axis=1) - obj["radius"]
    if obj["shape"] == "box":
        q = np.abs(p) - np.asarray(obj["size"]) / 2
    else:
        q = np.stack([np.hypot(p[:, 0], p[:, 1]) - obj["radius"], np.abs(p[:, 2]) - obj["height"] / 2], axis=1)
    return np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(axis=1), 0.0)


def _distance(a, Ma: pin.SE3, b, Mb: pin.SE3) -> float:
    req, res = coal.DistanceRequest(), coal.DistanceResult()
    req.enable_signed_distance = True
    Ta, Tb = coal.Transform3s(Ma.rotation, Ma.translation), coal.Transform3s(Mb.rotation, Mb.translation)
    return float(coal.distance(a, Ta, b, Tb, req, res))


def _depth(go, M: pin.SE3, obj: dict, obj_M: pin.SE3) -> float:
    """Signed distance of a collision geometry from the object: coal's (meshes in contact: dense points on them)."""
    d = _distance(go.geometry, M, _object(obj), obj_M)
    if d > 0 or not hasattr(go.geometry, "tri_indices"):
        return d
    V = np.asarray(go.geometry.vertices(), float)
    F = np.array([[t[0], t[1], t[2]] for t in map(go.geometry.tri_indices, range(go.geometry.num_tris))], dtype=int)
    w = np.array([(a, b, 8 - a - b) for a in range(9) for b in range(9 - a)], float) / 8
    P = np.einsum("kt,ntd->nkd", w, V[F]).reshape(-1, 3)  # barycentric points on every triangle
    local = obj_M.actInv(M)
    return float(_sdf(obj, P @ local.rotation.T + local.translation).min())


def _verify_clearance(js: dict, post: dict) -> None:
    """coal on the URDF's collision geometry: the hand 0.2 mm at most inside the object (a fingertip's own
    link 0.5 mm), and geometries of different fingers 0.2 mm at most into each other (unless they already
    overlap at the mid-range posture: the hand's construction)."""
    g, obj = js["problem"]["gripper"], js["problem"]["object"]
    model, data, hand_T = placed(js, post)
    geom = collision_geometry(g["urdf"])
    root = model.getFrameId(g.get("root_link") or model.frames[1].name, pin.FrameType.BODY)
    j0 = model.frames[root].parentJoint

    def in_hand(fid: int) -> bool:
        while fid > 0 and fid != root:
            fid = model.frames[fid].parentFrame
        return fid == root

    tips = []
    for tip in g["fingertips"]:
        tip = {"frame": tip} if isinstance(tip, str) else tip
        tips.append(model.frames[model.getFrameId(tip.get("frame") or tip["link"])].parentJoint)
    hand = [k for k, go in enumerate(geom.geometryObjects) if in_hand(go.parentFrame)]
    assert len({geom.geometryObjects[k].parentJoint for k in hand}) > len(tips)  # the palm and every finger
    gdata = pin.GeometryData(geom)
    pin.updateGeometryPlacements(model, data, geom, gdata)
    obj_M = hand_T.inverse()  # the object (at the result's origin) in the robot's world
    for k in hand:
        go = geom.geometryObjects[k]
        allowed = 5e-4 if go.parentJoint in tips else 2e-4
        assert _depth(go, gdata.oMg[k], obj, obj_M) >= -allowed - 1e-9, go.name

    def branch(j: int) -> int:
        s = list(model.supports[j])
        return s[s.index(j0) + 1] if j != j0 and j0 in s else 0

    mid = pin.neutral(model)
    mid_data = model.createData()
    for name in post["joints"]:
        jm = model.joints[model.getJointId(name)]
        mid[jm.idx_q] = 0.5 * (model.lowerPositionLimit[jm.idx_q] + model.upperPositionLimit[jm.idx_q])
    mid_g = pin.GeometryData(geom)
    pin.updateGeometryPlacements(model, mid_data, geom, mid_g, mid)
    for a, b in itertools.combinations(hand, 2):
        ga, gb = geom.geometryObjects[a], geom.geometryObjects[b]
        if 0 in (branch(ga.parentJoint), branch(gb.parentJoint)) or branch(ga.parentJoint) == branch(gb.parentJoint):
            continue
        if _distance(ga.geometry, mid_g.oMg[a], gb.geometry, mid_g.oMg[b]) < 0:
            continue
        assert _distance(ga.geometry, gdata.oMg[a], gb.geometry, gdata.oMg[b]) >= -2e-4 - 1e-9, (ga.name, gb.name)


def _verify_forces(js: dict) -> None:
    """Equilibrium with the object's weight alone, friction cones (mu / safety), contacts on the object."""
    obj, cs = js["problem"]["object"], js["contacts"]
    w_ext = np.array([0.0, 0.0, -obj["weight"] if "weight" in obj else -9.81 * obj["mass"], 0.0, 0.0, 0.0])
    np.testing.assert_allclose(js["external_wrench"], w_ext, atol=1e-9)
    P = np.array([c["point"] for c in cs])
    F, M = np.array([c["force"] for c in cs]), np.array([c["moment"] for c in cs])
    total = np.concatenate([F.sum(axis=0), np.cross(P, F).sum(axis=0) + M.sum(axis=0)]) + w_ext
    assert np.abs(total).max() < 1e-8, total
    mu = CONTACT["mu"] / CONTACT["safety"]
    for c in cs:
        n, f = np.asarray(c["normal"]), np.asarray(c["force"])
        fn = -f @ n
        assert fn >= -1e-9 and np.linalg.norm(f + fn * n) <= mu * fn + 1e-8, c
        assert np.linalg.norm(np.cross(c["moment"], n)) < 1e-12  # soft: a moment about the normal only
    if obj["shape"] == "sphere":
        np.testing.assert_allclose(np.linalg.norm(P, axis=1), obj["radius"], atol=1e-9)
        np.testing.assert_allclose(np.array([c["normal"] for c in cs]), P / obj["radius"], atol=1e-9)


def _verify_posture(js: dict, post: dict) -> np.ndarray:
    g, cs = js["problem"]["gripper"], js["contacts"]
    model, data, hand_T = placed(js, post)
    _, mimic, urdf_effort = robot(g["urdf"])
    R = hand_T.rotation.T  # the result's world -> the robot's world
    tau = np.zeros(model.nv)
    for i, tip in enumerate(g["fingertips"]):
        tip = {"frame": tip} if isinstance(tip, str) else tip
        body = model.getFrameId(tip["frame"]) if "frame" in tip else model.getFrameId(tip["link"], pin.BODY)
        M = hand_T * data.oMf[body]
        c = cs[post["assignment"][i]]
        p, n = np.asarray(c["point"]), np.asarray(c["normal"])
        ref = M.act(np.asarray(tip.get("point", [0.0, 0.0, 0.0]), float))
        if "radius" in tip:  # the sphere's surface touches the contact: its centre r out along the normal
            assert np.linalg.norm(ref - (p + tip["radius"] * n)) <= FINGERTIP_TOL_M
        elif "size" in tip:  # the contact on the pad's rectangle, the pad's normal against the object's
            n_t = M.rotation @ np.asarray(tip["normal"], float)
            assert math.atan2(np.linalg.norm(np.cross(n_t, -n)), n_t @ -n) <= NORMAL_TOL_RAD
            u, v = (M.rotation @ a for a in pad_axes(tip["normal"], tip.get("axis", [1.0, 0.0, 0.0])))
            d = p - ref
            assert abs(d @ n_t) <= FINGERTIP_TOL_M
            assert abs(d @ u) <= tip["size"][0] / 2 + FINGERTIP_TOL_M and abs(d @ v) <= tip["size"][1] / 2 + 1e-6
        else:
            assert np.linalg.norm(ref - p) <= FINGERTIP_TOL_M
        # the force acts at the contact point, a point of the fingertip's link
        J = pin.getFrameJacobian(model, data, body, pin.LOCAL_WORLD_ALIGNED)
        Jv = J[:3] - pin.skew(R @ (p - hand_T.translation) - data.oMf[body].translation) @ J[3:]
        tau += Jv.T @ (R @ np.asarray(c["force"])) + J[3:].T @ (R @ np.asarray(c["moment"]))
    own = {name: tau[model.joints[model.getJointId(name)].idx_v] for name in post["joints"]}
    for name, t in own.items():
        assert post["torques"][name] == pytest.approx(t, abs=1e-9), name
    actuators = {name: t for name, t in own.items() if name not in mimic}
    for name, (master, k, _) in mimic.items():
        if name in own:
            actuators[master] += k * own[name]
    for name, t in actuators.items():
        limit = dict(g.get("effort", {})).get(name, urdf_effort[name])
        assert abs(t) <= limit * (1 + 1e-6), (name, t, limit)
        if "actuator_torques" in post:
            assert post["actuator_torques"][name] == pytest.approx(t, abs=1e-9)
    return np.array(list(actuators.values()))


# -- the cases -------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", SUCCESSES)
def test_the_hand_holds_the_object_and_every_posture_verifies(solved, name):
    js = solved[name]
    if js["status"] != "success" and not solved.touch_zones(name):
        pytest.xfail("the gripper's collision model has no fingertip touch zones yet (hands/collision, gripper.py)")
    assert verify(js)


def test_panda_fallback_puts_the_jaw_on_faces_it_opens_around(solved):
    js = solved["panda_tall_box"]
    if js["status"] != "success" and not solved.touch_zones("panda_tall_box"):
        pytest.xfail("the gripper's collision model has no fingertip touch zones yet (hands/collision, gripper.py)")
    assert "hand-first" in js["message"] or "solved together" in js["message"]  # stage 1's sets are out of reach
    assert js["grasps"][0]["source"] in ("hand-first", "coupled")
    P = np.array([c["point"] for c in js["contacts"]])
    assert np.linalg.norm(P[0] - P[1]) <= 0.08 + 0.001  # the 50 or 60 mm faces, within the jaw's opening


def test_too_big_for_the_panda_is_unreachable_and_a_dense_search_agrees(solved):
    """No two points of the box's surface within the pads' reach are a force-closure pair (two soft contacts)."""
    js = solved["panda_too_big"]
    assert js["status"] == "unreachable" and js["reason_code"] == "too_far_apart"
    assert "too large for the hand" in js["message"] and "solved together" in js["message"]
    g = js["problem"]["gripper"]
    model, _, _ = robot(g["urdf"])
    opening = 2 * model.upperPositionLimit[model.joints[model.getJointId("panda_finger_joint1")].idx_q]
    w, h = g["fingertips"][0]["size"]
    reach = math.sqrt((opening + 4e-5) ** 2 + w**2 + h**2)  # opposite corners of the open pads
    half = np.asarray(js["problem"]["object"]["size"]) / 2
    pts, nrm = [], []
    for axis, sign in itertools.product(range(3), (-1.0, 1.0)):
        others = [k for k in range(3) if k != axis]
        grid = np.meshgrid(*(np.linspace(-half[k], half[k], 21) for k in others))
        P = np.zeros((grid[0].size, 3))
        P[:, axis], P[:, others[0]], P[:, others[1]] = sign * half[axis], grid[0].ravel(), grid[1].ravel()
        pts.append(P)
        nrm.append(np.tile(sign * np.eye(3)[axis], (len(P), 1)))
    P, N = np.concatenate(pts), np.concatenate(nrm)
    d = P[None, :, :] - P[:, None, :]
    dist = np.linalg.norm(d, axis=2)
    cos_cone = math.cos(math.atan(CONTACT["mu"]))  # the true cones: wider than the shrunk ones stage 1 uses
    with np.errstate(invalid="ignore", divide="ignore"):
        inside_i = np.einsum("ijk,ik->ij", d, -N) / dist > cos_cone  # p_j - p_i within contact i's cone
    closure = inside_i & inside_i.T & (dist <= reach) & (dist > 0)
    assert not closure.any()
    assert (dist <= reach).any()  # the search had pairs within reach to look at


def test_spans_match_a_denser_search_with_pinocchio(solved):
    """Allegro thumb-index: the span NLP against 20000 random postures refined by L-BFGS-B on Pinocchio's FK."""
    pinch = Problem.from_dict({"object": SPHERE45, "gripper": ALLEGRO_PINCH, "solve": {"contacts": 2}})
    gripper = solved.solver.gripper(pinch.gripper)
    span = fingertip_spans(gripper)[0, 1]
    model, _, _ = robot(str(gripper.urdf_path))
    data = model.createData()
    tips = [model.getFrameId(f) for f in ("link_15.0_tip", "link_3.0_tip")]
    names = [f"joint_{k}.0" for k in (0, 1, 2, 3, 12, 13, 14, 15)]  # the index's and the thumb's
    idx = [model.joints[model.getJointId(n)].idx_q for n in names]
    lo, hi = model.lowerPositionLimit[idx], model.upperPositionLimit[idx]

    def dist(x):
        q = pin.neutral(model)
        q[idx] = x
        pin.framesForwardKinematics(model, data, q)
        return float(np.linalg.norm(data.oMf[tips[0]].translation - data.oMf[tips[1]].translation))

    rng = np.random.default_rng(3)
    X = rng.uniform(lo, hi, (20000, len(idx)))
    best = sorted(X, key=lambda x: -dist(x))[:5]
    refined = max(-minimize(lambda x: -dist(x), x0, bounds=list(zip(lo, hi, strict=True))).fun for x0 in best)
    assert span >= refined - 1e-6
    assert span == pytest.approx(refined, abs=2e-4)
    assert 0.275 < span < 0.29  # the 281 mm, not the 244 mm of 4000 samples


def test_panda_span_is_its_opening_across_the_pads(solved):
    gripper = solved.solver.gripper(problem("panda_box").gripper)
    w, h = 0.0175, 0.0185
    # the pads lie 0.02 mm inside their fingers' frames, which open 0 to 40 mm each
    assert fingertip_spans(gripper)[0, 1] == pytest.approx(math.sqrt((0.08 - 4e-5) ** 2 + w**2 + h**2), abs=1e-9)


def test_prismatic_joints_report_forces_in_newtons(solved):
    """The Panda's jaw is prismatic: the result lists those joints, and the table gives m and N, never N m."""
    from graspopt.cli import format_table

    js = solved["panda_box"]
    assert js["status"] == "success", js["message"]
    post = js["postures"][0]
    assert set(post["prismatic"]) == {"panda_finger_joint1", "panda_finger_joint2"}
    table = format_table(GraspResult.from_json(js))
    torque_lines = [ln for ln in table.splitlines() if ln.strip().startswith("torques")]
    assert torque_lines and all("N m" not in ln and ln.rstrip().endswith(" N") for ln in torque_lines)
    assert "max |f|" in table and "max |tau|" not in table
    revolute = solved["allegro_3"]["postures"][0]
    assert "prismatic" not in revolute
