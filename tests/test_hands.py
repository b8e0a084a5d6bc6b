"""Hands from their URDFs: presets, coupled joints, sphere tips and pads, hands cut out of robots, package paths.

Every number is checked against Pinocchio run on the original URDF file (the
whole robot for a hand cut out of one), with the ``<mimic>`` couplings read from
the XML here, not through graspopt's loader.
"""

from __future__ import annotations

import functools
import shutil
import xml.etree.ElementTree as ET
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin
import pytest

from graspopt import GripperError, Problem, ProblemError, URDFError
from graspopt.hands.collision import touch_cones
from graspopt.hands.gripper import Gripper
from graspopt.model.hand import FingertipSpec, example_robot_data_dir
from graspopt.model.presets import PRESETS, hands_table
from graspopt.results.posture import PostureResult
from graspopt.rotations import pose_from_zyx

ROBOTS = example_robot_data_dir()
pytestmark = pytest.mark.skipif(ROBOTS is None, reason="example-robot-data (graspopt[hands]) is not installed")

#: coordinates (actuators) and joints of the model of each preset
SIZES = {
    "allegro_right": (16, 16),
    "allegro_left": (16, 16),
    "panda_hand": (1, 2),
    "dex3_left": (7, 7),
    "dex3_right": (7, 7),
    "baxter_gripper": (1, 2),
    "two_finger": (6, 6),
    "shadow_right": (18, 22),
    "adroit_right": (22, 22),
}


def spec(table: dict):
    return Problem.from_dict({"object": {"shape": "sphere", "radius": 0.03, "mass": 0.1}, "gripper": table}).gripper


@functools.cache
def hand(name: str) -> Gripper:
    return Gripper.from_spec(spec({"preset": name}))


@functools.cache
def robot(path: Path) -> tuple[pin.Model, dict[str, tuple[str, float, float]]]:
    """Pinocchio's model of the whole URDF (no coupling) and its ``<mimic>`` elements read here."""
    root = ET.parse(path).getroot()
    mimic = {
        j.get("name"): (m.get("joint"), float(m.get("multiplier", 1)), float(m.get("offset", 0)))
        for j in root.findall("joint")
        if (m := j.find("mimic")) is not None
    }
    return pin.buildModelFromUrdf(str(path)), mimic


def reference(g: Gripper, T, q, rng, points=None, wrenches=None):
    """``(tips (N, 3), per-joint torques {name: N m})`` in the hand's world, from Pinocchio on the original URDF.

    The robot's other joints take random values: only the hand's root link's frame matters.
    """
    model, mimic = robot(g.urdf_path)
    model = pin.Model(model)
    qr = pin.randomConfiguration(
        model, np.maximum(model.lowerPositionLimit, -3), np.minimum(model.upperPositionLimit, 3)
    )
    values = dict(zip(g.joint_names, q, strict=True))
    values.update({n: k * values[m] + b for n, (m, k, b) in mimic.items() if m in values})
    for name, v in values.items():
        qr[model.joints[model.getJointId(name)].idx_q] = v
    data = model.createData()
    pin.framesForwardKinematics(model, data, qr)
    hand_T = pin.SE3(T[:3, :3], T[:3, 3]) * data.oMf[model.getFrameId(g.root_link, pin.FrameType.BODY)].inverse()
    tips, fids = [], []
    for i, tip in enumerate(g.fingertips):
        body = model.getFrameId(tip.frame) if tip.frame else model.getFrameId(tip.link, pin.FrameType.BODY)
        o = data.oMf[body].act(np.asarray(tip.point_m))
        tips.append(hand_T.act(o))
        if points is not None:  # a frame at the contact point, on the tip's link: Pinocchio's own Jacobian there
            local = data.oMf[body].actInv(hand_T.actInv(points[i]))
            frame = model.frames[body]
            placement = frame.placement * pin.SE3(np.eye(3), local)
            fids.append(model.addFrame(pin.Frame(f"contact_{i}", frame.parentJoint, body, placement, pin.OP_FRAME)))
    if points is None:
        return np.array(tips), None
    data = model.createData()
    pin.computeJointJacobians(model, data, qr)
    pin.framesForwardKinematics(model, data, qr)
    tau = np.zeros(model.nv)
    R = hand_T.rotation.T  # hand world -> robot world
    for fid, w in zip(fids, wrenches, strict=True):
        J = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED).reshape(6, -1)
        tau += J.T @ np.concatenate([R @ w[:3], R @ w[3:]])
    return np.array(tips), {n: float(tau[model.joints[model.getJointId(n)].idx_v]) for n in g.model_joint_names}


def test_every_preset_loads_with_its_fingertips():
    table = hands_table()
    assert set(SIZES) <= set(PRESETS)
    for name, p in PRESETS.items():
        g = hand(name)
        assert (g.nq, len(g.model_joint_names)) == SIZES[name], name
        assert g.fingertip_names == tuple(t.label for t in p.fingertips)
        assert all(len(fj) > 0 for fj in g.finger_joints)
        assert name in table and all(t.label in table for t in p.fingertips)
    assert [m.name for m in hand("panda_hand").mimic] == ["panda_finger_joint2"]
    assert [(m.master, m.multiplier) for m in hand("baxter_gripper").mimic] == [("l_gripper_l_finger_joint", -1.0)]


@pytest.mark.parametrize("name", sorted(n for n in SIZES if not PRESETS[n].mjcf))  # MJCF: tests/test_mjcf.py
def test_kinematics_and_torques_match_pinocchio_on_the_original_urdf(name):
    """Tips by HandKinematics and Pinocchio's reference methods vs the original URDF; torques at contact points.

    For Dex3 (cut out of the G1 humanoid), Panda and Baxter (cut out of their
    arms' URDFs) the reference is the whole robot, its fingertips taken relative
    to the hand's root link: the cut hand is the same hand.
    """
    g, rng = hand(name), np.random.default_rng(7)
    kin, n = g.kinematics, len(g.tip_ids)
    for _ in range(6):
        base = np.concatenate([rng.uniform(-0.2, 0.2, 3), rng.uniform(-np.pi, np.pi, 3)])
        T, q = pose_from_zyx(base[:3], base[3:]), rng.uniform(g.lower, g.upper)
        tips = np.asarray(kin.fk_tips(T, q)).T
        P = tips + rng.normal(scale=0.02, size=(n, 3))
        W = rng.normal(size=(n, 6))
        ref_tips, ref_tau = reference(g, T, q, rng, P, W)
        np.testing.assert_allclose(tips, ref_tips, atol=1e-12)
        np.testing.assert_allclose(g.pin_tip_positions(T, q), ref_tips, atol=1e-12)
        actuators = {a: ref_tau[a] for a in g.joint_names}
        for mj in g.mimic:  # a coupled joint's torque adds to its actuator's, times its multiplier
            actuators[mj.master] += mj.multiplier * ref_tau[mj.name]
        expected = np.array([actuators[a] for a in g.joint_names])
        np.testing.assert_allclose(np.asarray(kin.torques_at(T, q, W.T, P.T)).ravel(), expected, atol=1e-12)
        np.testing.assert_allclose(g.pin_torques(T, q, W, P), expected, atol=1e-12)
        np.testing.assert_allclose(
            g.pin_joint_torques(T, q, W, P), [ref_tau[j] for j in g.model_joint_names], atol=1e-12
        )
        J = np.asarray(kin.jacobians_at(T, q, P.T))
        for i, Jp in enumerate(g.pin_jacobians(T, q, P)):
            np.testing.assert_allclose(J[:, i * g.nq : (i + 1) * g.nq], Jp, atol=1e-12)


def test_results_keep_every_joint_and_sum_the_coupled_torques():
    g, rng = hand("baxter_gripper"), np.random.default_rng(3)
    T, q = pose_from_zyx([0.01, 0.02, 0.03], [0.3, -0.2, 0.1]), np.array([0.012])
    P = g.pin_tip_positions(T, q)
    W = rng.normal(size=(2, 6))
    _, ref_tau = reference(g, T, q, rng, P, W)
    tau = g.pin_torques(T, q, W, P)
    post = PostureResult.from_transform(
        T,
        joint_names=tuple(g.joint_names),
        q=q,
        tau_Nm=tau,
        effort_Nm=g.effort,
        assignment=[0, 1],
        fingertip_error_m=0.0,
        clearance_m=0.001,
        manipulability=[1.0, 1.0],
        **g.posture_details(T, q, W, P),
    )
    assert post.joints == pytest.approx({"l_gripper_l_finger_joint": 0.012, "l_gripper_r_finger_joint": -0.012})
    assert post.torques == pytest.approx(ref_tau, abs=1e-12)
    left, right = ref_tau["l_gripper_l_finger_joint"], ref_tau["l_gripper_r_finger_joint"]
    assert post.actuator_torques == pytest.approx({"l_gripper_l_finger_joint": left - right}, abs=1e-12)
    d = post.to_dict()
    assert d["mimic"] == {
        "l_gripper_r_finger_joint": {"joint": "l_gripper_l_finger_joint", "multiplier": -1.0, "offset": 0.0}
    }
    assert PostureResult.from_dict(d).to_dict() == d


def test_sphere_tips_are_the_urdf_collision_spheres_and_touch_with_their_surface():
    g = hand("allegro_right")
    T, q = pose_from_zyx([0.0, 0.0, 0.1], [0.1, 0.2, 0.3]), (g.lower + g.upper) / 2
    centres = g.pin_tip_positions(T, q)
    gdata = pin.GeometryData(g.geometry)
    pin.updateGeometryPlacements(g.model, g.data, g.geometry, gdata, q)
    for tip, c in zip(g.fingertips, centres, strict=True):
        k = next(
            k
            for k, o in enumerate(g.geometry.geometryObjects)
            if isinstance(o.geometry, coal.Sphere) and tip.frame in o.name
        )
        sphere = g.geometry.geometryObjects[k].geometry
        assert tip.radius_m == pytest.approx(sphere.radius, abs=1e-12)
        np.testing.assert_allclose(T[:3, :3] @ gdata.oMg[k].translation + T[:3, 3], c, atol=1e-12)
    normals = np.random.default_rng(0).normal(size=(4, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    contacts = g.pin_contact_points(T, q, normals)
    np.testing.assert_allclose(np.linalg.norm(contacts - centres, axis=1), 0.012, atol=1e-15)
    np.testing.assert_allclose(g.tip_targets(contacts, normals), centres, atol=1e-15)


@pytest.mark.parametrize("side", ["left", "right"])
def test_dex3_tip_spheres_match_their_palmar_sides(side):
    """The preset's sphere is the distal mesh's palmar side: within 10 degrees of the palmar normal (tilted 10
    degrees to the end) the mesh's support function, from trimesh's hull of the STL, stays within 0.45 mm of
    the sphere's; graspopt's touch cone lies about there (its axis within 15 degrees) and spans at least 10 degrees."""
    trimesh = pytest.importorskip("trimesh")
    g = hand(f"dex3_{side}")
    s = 1.0 if side == "left" else -1.0
    cones = touch_cones(g.model, g.geometry, g.tip_ids, [float(r) for r in g.tip_radii])
    for tip, fid, cone in zip(g.fingertips, g.tip_ids, cones, strict=True):
        axis, palm = (
            (np.array([0.0, -s, 0.0]), np.array([1.0, 0, 0]))
            if tip.name == "thumb"
            else (np.array([1.0, 0, 0]), np.array([0.0, -s, 0.0]))
        )
        u0 = np.cos(np.radians(80)) * axis + np.sin(np.radians(80)) * palm
        hull = trimesh.load(ROBOTS / "g1_description" / "meshes" / f"{tip.link}.STL").convex_hull.vertices
        U = np.random.default_rng(0).normal(size=(20000, 3))
        U /= np.linalg.norm(U, axis=1, keepdims=True)
        U = U[U @ u0 >= np.cos(np.radians(10))]
        gap = (U @ hull.T).max(axis=1) - U @ np.asarray(tip.point_m) - tip.radius_m
        assert np.abs(gap).max() <= 4.5e-4, tip.name
        cone_axis = np.asarray(g.model.frames[fid].placement.rotation) @ cone.axis
        assert np.degrees(np.arccos(cone.cos_half_angle)) >= 10.0
        assert np.degrees(np.arccos(np.clip(cone_axis @ u0, -1, 1))) <= 15.0, tip.name


@pytest.mark.parametrize("side", ["left", "right"])
def test_dex3_s_other_tips_lie_on_its_meshes_and_fingers_picks_them(side):
    """The knuckle-edge and thumb-pad points (``other_tips``) lie on their links' STL meshes (trimesh, to 0.01 mm),
    each normal pointing out of the mesh there; ``fingers`` picks them, and a ``fingertips`` list of one's own
    does not offer them."""
    trimesh = pytest.importorskip("trimesh")
    preset = PRESETS[f"dex3_{side}"]
    assert [t.name for t in preset.other_tips] == ["thumb_pad", "index_edge", "middle_edge"]
    for tip in preset.other_tips:
        mesh = trimesh.load(ROBOTS / "g1_description" / "meshes" / f"{tip.link}.STL")
        p, n = np.asarray(tip.point_m), np.asarray(tip.normal)
        assert float(np.abs(trimesh.proximity.signed_distance(mesh, [p])[0])) <= 1e-5, tip.name
        inside = mesh.contains([p - 2e-3 * n, p + 2e-3 * n])
        assert inside[0] and not inside[1], tip.name  # behind the point the link, in front of it the object
    table = {"preset": f"dex3_{side}", "fingers": ["thumb_pad", "index_edge", "middle_edge"]}
    assert [t.name for t in spec(table).fingertips] == ["thumb_pad", "index_edge", "middle_edge"]
    own = {**table, "fingertips": [t.to_value() for t in preset.fingertips]}
    with pytest.raises(ProblemError, match=r"no fingertip 'thumb_pad'; fingertips: thumb, index, middle"):
        spec(own)


@pytest.mark.parametrize(("name", "gap_m"), [("panda_hand", (0.0, 0.08)), ("baxter_gripper", (0.016, 0.057666))])
def test_pads_lie_on_their_collision_boxes_facing_each_other(name, gap_m):
    g = hand(name)
    for q, gap in zip((g.lower, g.upper), gap_m, strict=True):
        P, N = g.pin_tip_positions(np.eye(4), q), g.pin_tip_normals(np.eye(4), q)
        np.testing.assert_allclose(N[0], -N[1], atol=1e-12)
        assert float((P[1] - P[0]) @ N[0]) == pytest.approx(gap, abs=1e-4)
        gdata = pin.GeometryData(g.geometry)
        pin.updateGeometryPlacements(g.model, g.data, g.geometry, gdata, q)
        for f, p, n in zip(g.tip_ids, P, N, strict=True):  # on a box's face: 1 mm out along n is 1 mm clear of it
            probe, at = coal.Sphere(1e-9), coal.Transform3s(np.eye(3), p + 0.001 * n)
            d = []
            for k, obj in enumerate(g.geometry.geometryObjects):
                if isinstance(obj.geometry, coal.Box) and obj.parentJoint == g.model.frames[f].parentJoint:
                    tf = coal.Transform3s(gdata.oMg[k].rotation, gdata.oMg[k].translation)
                    d.append(coal.distance(obj.geometry, tf, probe, at, coal.DistanceRequest(), coal.DistanceResult()))
            assert min(d) == pytest.approx(0.001, abs=2e-6)


def test_effort_overrides_and_stiffness_reach_the_gripper_and_the_setpoints():
    s = spec({"preset": "allegro_right", "effort": {"joint_1.0": 0.7}, "stiffness": {"joint_1.0": 2.0}})
    g = Gripper.from_spec(s)
    k = g.joint_names.index("joint_1.0")
    assert g.effort[k] == 0.7 and np.all(np.delete(g.effort, k) == 15.0)  # the URDF says 15 N m a joint
    q, tau = (g.lower + g.upper) / 2, np.linspace(-0.1, 0.1, g.nq)
    setpoints = g.setpoints(q, tau)
    assert setpoints[k] == pytest.approx(q[k] + tau[k] / 2.0) and np.all(np.delete(setpoints - q, k) == 0.0)
    with pytest.raises(GripperError, match="coupled to 'panda_finger_joint1'"):
        Gripper.from_spec(spec({"preset": "panda_hand", "effort": {"panda_finger_joint2": 20.0}}))
    assert Gripper.from_spec(spec({"preset": "panda_hand", "effort": {"panda_finger_joint1": 20.0}})).effort == [20.0]
    g2 = Gripper.from_spec(spec({"preset": "two_finger", "assignment": [1, 0]}))
    assert g2.assignments() == [(1, 0)]


def test_package_uris_resolve_with_and_without_package_dirs(tmp_path):
    """A hand in a ROS-style workspace: found from the folders above its URDF, or through package_dirs."""
    src = ROBOTS / "allegro_hand_description"
    pkg = tmp_path / "ws" / "my_hand"
    shutil.copytree(src / "meshes", pkg / "meshes")
    text = (src / "urdf" / "allegro_right_hand.urdf").read_text()
    text = text.replace("package://example-robot-data/robots/allegro_hand_description/", "package://my_hand/")
    (pkg / "urdf").mkdir()
    (pkg / "urdf" / "hand.urdf").write_text(text)
    tips = [FingertipSpec(kind="sphere", frame="link_3.0_tip", radius_m=0.012), "link_7.0_tip"]
    inside = Gripper(pkg / "urdf" / "hand.urdf", tips)
    assert str(pkg / "meshes") in inside.urdf_xml
    (tmp_path / "elsewhere").mkdir()
    (tmp_path / "elsewhere" / "hand.urdf").write_text(text)
    with pytest.raises(URDFError, match="package 'my_hand'") as exc:
        Gripper(tmp_path / "elsewhere" / "hand.urdf", tips)
    assert exc.value.field == "gripper.package_dirs"
    outside = Gripper(tmp_path / "elsewhere" / "hand.urdf", tips, package_dirs=[tmp_path / "ws"])
    assert len(outside.geometry.geometryObjects) == len(inside.geometry.geometryObjects)
    (pkg / "meshes" / "link_3.0.STL").unlink()
    with pytest.raises(URDFError, match=r"mesh 'package://my_hand/meshes/link_3.0.STL' of link 'link_3.0'"):
        Gripper(pkg / "urdf" / "hand.urdf", tips)
