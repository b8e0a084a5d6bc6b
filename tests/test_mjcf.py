"""MJCF hands (graspopt.hands.mjcf): read by MuJoCo, written as URDF, checked against MuJoCo's own kinematics.

The reference is MuJoCo: every site's pose by ``mj_kinematics`` at random joint values (the couplings applied)
against Pinocchio's frames of the written URDF; efforts against the actuators' own numbers. A small synthetic
hand exercises what the Shadow hand does not (several joints in one body, an anchor off the body's origin, a
slide joint, a joint equality, ellipsoid and mesh geoms, a free object beside the hand); the Shadow hand of
gymnasium-robotics grasps a sphere with three fingertips, verified from its file and held in MuJoCo.
"""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

mujoco = pytest.importorskip("mujoco")

from graspopt import GraspSolver, Problem  # noqa: E402
from graspopt.capability.fixed import CapabilitySolver  # noqa: E402
from graspopt.checks.posture import coupling_problems, servo_problems  # noqa: E402
from graspopt.errors import GraspoptError, GripperError, ProblemError, UnsupportedJoint, URDFError  # noqa: E402
from graspopt.hands.gripper import Gripper  # noqa: E402
from graspopt.hands.mjcf import load_mjcf  # noqa: E402
from graspopt.model.presets import gymnasium_robotics_assets  # noqa: E402
from graspopt.results.grasp import GraspResult  # noqa: E402
from graspopt.sim import simulate  # noqa: E402

HAND = """
<mujoco>
  <compiler angle="radian"/>
  <asset><mesh name="tet" vertex="0 0 0  0.01 0 0  0 0.01 0  0 0 0.01"/></asset>
  <worldbody>
    <geom name="table" type="plane" size="1 1 0.1"/>
    <body name="palm" pos="0.1 0.2 0.3" euler="0.3 0.2 0.1">
      <geom type="box" size="0.03 0.01 0.02"/>
      <site name="palm_site" pos="0 0 0.01"/>
      <body name="a_base" pos="0.02 0 0.02">
        <joint name="a_yaw" type="hinge" axis="0 0 1" range="-0.5 0.5"/>
        <joint name="a_pitch" type="hinge" pos="0 0.004 0.003" axis="1 0 0" range="-0.2 1.4"/>
        <geom type="capsule" fromto="0 0 0 0 0 0.04" size="0.006"/>
        <body name="a_tip" pos="0 0 0.04">
          <joint name="a_distal" type="hinge" axis="1 0 0" range="0 1.4"/>
          <geom type="ellipsoid" size="0.006 0.005 0.008" pos="0 0 0.01"/>
          <geom type="sphere" size="0.006" pos="0 0 0.02"/>
          <site name="a_end" pos="0 0 0.026"/>
        </body>
      </body>
      <body name="b_base" pos="-0.02 0 0.02" quat="0.9 0.1 0.3 0.2">
        <joint name="b_slide" type="slide" axis="0 1 0" range="-0.01 0.03"/>
        <geom type="mesh" mesh="tet" contype="0" conaffinity="0"/>
        <geom type="cylinder" size="0.005 0.01" pos="0 0 0.015"/>
        <body name="b_tip" pos="0 0 0.03">
          <joint name="b_distal" type="hinge" axis="1 0 0" range="-0.3 1.2"/>
          <geom type="sphere" size="0.006" pos="0 0 0.01"/>
          <site name="b_end" pos="0 0 0.016"/>
        </body>
      </body>
    </body>
    <body name="object" pos="0.5 0 0.1"><freejoint/><geom type="sphere" size="0.03"/></body>
  </worldbody>
  <equality><joint joint1="b_distal" joint2="b_slide" polycoef="0.1 5 0 0 0"/></equality>
  <tendon>
    <fixed name="couple" limited="true" range="-0.0005 0.0005">
      <joint joint="a_distal" coef="0.01"/><joint joint="a_pitch" coef="-0.008"/>
    </fixed>
  </tendon>
  <actuator>
    <position name="m_yaw" joint="a_yaw" kp="2" forcelimited="true" forcerange="-0.7 0.7" gear="1.5"/>
    <position name="m_pitch" joint="a_pitch" kp="3" ctrllimited="true" ctrlrange="-0.2 1.4"/>
    <motor name="m_slide" joint="b_slide" gear="4" ctrllimited="true" ctrlrange="-2 3"/>
  </actuator>
</mujoco>
"""


@pytest.fixture(scope="module")
def hand_xml(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("mjcf") / "hand.xml"
    path.write_text(HAND)
    return path


def _site_errors(xml: Path, root: str | None, gripper: Gripper, trials: int = 20) -> float:
    """The largest difference of any site's pose (relative to the root body) between MuJoCo and Pinocchio."""
    m = mujoco.MjModel.from_xml_path(str(xml))
    d = mujoco.MjData(m)
    rng = np.random.default_rng(3)
    rb = m.body(gripper.root_link).id
    full, data = gripper.full_model, gripper.full_data
    worst = 0.0
    for _ in range(trials):
        q = rng.uniform(gripper.lower, gripper.upper)
        qf = gripper.model_q(q)  # every joint, the couplings applied
        mujoco.mj_resetData(m, d)
        for j in range(1, full.njoints):
            d.qpos[m.joint(full.names[j]).qposadr[0]] = qf[full.joints[j].idx_q]
        mujoco.mj_kinematics(m, d)
        pin.framesForwardKinematics(full, data, qf)
        R0, p0 = d.xmat[rb].reshape(3, 3), d.xpos[rb]
        for s in range(m.nsite):
            name = m.site(s).name
            if not full.existFrame(name):
                continue
            oMf = data.oMf[full.getFrameId(name)]
            worst = max(worst, float(np.abs(R0.T @ (d.site_xpos[s] - p0) - oMf.translation).max()))
            worst = max(worst, float(np.abs(R0.T @ d.site_xmat[s].reshape(3, 3) - oMf.rotation).max()))
    return worst


def _gripper(xml: Path, root: str | None = None, tips=("a_end", "b_end"), tendon_ends=None) -> Gripper:
    table = {"mjcf": str(xml), "fingertips": list(tips)}
    if root:
        table["root_link"] = root
    if tendon_ends:
        table["tendon_ends"] = tendon_ends
    problem = Problem.from_dict({"object": {"shape": "sphere", "radius": 0.02, "mass": 0.1}, "gripper": table})
    return Gripper.from_spec(problem.gripper)


def test_the_written_urdf_moves_like_mujoco_s_model(hand_xml):
    g = _gripper(hand_xml)  # the root found: the only top-level body with hand joints (the object is free)
    assert g.root_link == "palm"
    assert g.joint_names == ["a_yaw", "a_pitch", "b_slide"]  # a_distal and b_distal follow
    assert {(mm.name, mm.master) for mm in g.mimic} == {("a_distal", "a_pitch"), ("b_distal", "b_slide")}
    b = next(mm for mm in g.mimic if mm.name == "b_distal")
    assert (b.multiplier, b.offset) == pytest.approx((5.0, 0.1))
    assert _site_errors(hand_xml, None, g) < 1e-9
    assert "b_slide" in g.prismatic_joints
    assert any("tendon couple couples a_distal = 0.8 a_pitch" in n and "play" in n for n in g.notes)


def test_efforts_and_stiffness_come_from_the_actuators(hand_xml):
    g = _gripper(hand_xml)
    effort = dict(zip(g.joint_names, g.effort, strict=True))
    assert effort["a_yaw"] == pytest.approx(0.7 * 1.5)  # forcerange x gear
    assert effort["a_pitch"] == pytest.approx(3 * 1.6)  # kp x the control span
    assert effort["b_slide"] == pytest.approx(4 * 2)  # gear x the control, its range [-2, 3] by its smaller side
    assert any("m_slide" in n and "smaller side" in n for n in g.notes)
    assert g.stiffness is not None
    stiffness = dict(zip(g.joint_names, g.stiffness, strict=True))
    assert stiffness["a_yaw"] == pytest.approx(2 * 1.5**2) and stiffness["a_pitch"] == pytest.approx(3.0)
    assert stiffness["b_slide"] == pytest.approx(8 / 0.05)  # a motor: the default effort / 5 cm, not rigid
    assert "MJCF's position servos" in g.stiffness_source and "the others effort" in g.stiffness_source
    # a servo commands setpoints within its control range only: a torque needing one beyond is refused
    pitch = g.joint_names.index("a_pitch")
    assert tuple(g.servo_range[pitch]) == pytest.approx((-0.2, 1.4)) and np.isinf(g.servo_range[0]).all()
    q, tau = np.array([0.0, 1.3, 0.0]), np.zeros(3)
    assert servo_problems(g, q, tau) == []
    tau[pitch] = 1.0  # setpoint 1.3 + 1 / 3 > 1.4
    (problem,) = servo_problems(g, q, tau)
    assert "a_pitch's servo cannot command its torque" in problem and "[-0.2, 1.4]" in problem
    lower, upper = g.torque_range_at(q)  # what the capability programs allow at q: kp (lo - q) to kp (hi - q)
    assert (lower[pitch], upper[pitch]) == pytest.approx((3 * (-0.2 - 1.3), 3 * (1.4 - 1.3)))
    assert (lower[0], upper[0]) == pytest.approx((-0.7 * 1.5, 0.7 * 1.5))  # no control range: the effort
    over = Problem.from_dict({"object": {"shape": "sphere", "radius": 0.02, "mass": 0.1},
                              "gripper": {"mjcf": str(hand_xml), "fingertips": ["a_end", "b_end"],
                                          "effort": {"a_yaw": 0.5}}}).gripper  # fmt: skip
    assert Gripper.from_spec(over).effort[0] == pytest.approx(0.5)


def test_collision_geometry_is_the_colliding_geoms(hand_xml):
    """Capsule: a cylinder and two spheres; the visual-only mesh is left out of the collision model."""
    g = _gripper(hand_xml)
    kinds = sorted(type(o.geometry).__name__ for o in g.geometry.geometryObjects)
    assert kinds.count("Cylinder") == 2 and kinds.count("Sphere") == 4 and kinds.count("Box") == 1
    assert sum("Convex" in k or "BVH" in k for k in kinds) == 1  # the ellipsoid as a mesh; the tet is visual


def test_bad_mjcf_hands_are_named(hand_xml, tmp_path):
    with pytest.raises(GripperError, match="body 'nope' not in the MJCF"):
        _gripper(hand_xml, root="nope")
    broken = tmp_path / "broken.xml"
    broken.write_text("<mujoco><worldbody><body><joint type='hinge'/></worldbody></mujoco>")
    with pytest.raises(URDFError, match="MuJoCo cannot read"):
        load_mjcf(broken)
    with pytest.raises(URDFError, match="does not exist"):
        load_mjcf(tmp_path / "missing.xml")
    ball = tmp_path / "ball.xml"
    extra = '<body name="c" pos="0 0.02 0.02"><joint name="c_ball" type="ball"/><geom size="0.005"/></body>'
    ball.write_text(HAND.replace('<site name="palm_site" pos="0 0 0.01"/>', extra))
    with pytest.raises(UnsupportedJoint, match="c_ball"):
        load_mjcf(ball)
    loose = tmp_path / "loose.xml"
    motor = '<motor name="m_slide" joint="b_slide" gear="4" ctrllimited="true" ctrlrange="-2 3"/>'
    loose.write_text(HAND.replace(motor, ""))
    with pytest.raises(UnsupportedJoint, match=r"without an actuator or a coupling.*b_slide"):
        load_mjcf(loose)
    with pytest.raises(ProblemError, match="urdf or its mjcf, not both"):
        both = {"mjcf": str(hand_xml), "urdf": "two_finger", "fingertips": ["a", "b"]}
        Problem.from_dict({"object": {"shape": "sphere", "radius": 0.02, "mass": 0.1}, "gripper": both})


def test_reference_positions_couplings_of_actuated_joints_and_shared_names(hand_xml, tmp_path):
    """``ref`` (qpos0) folded into the origins and the equality; a follower's motor on its master; no clashes."""
    refs = tmp_path / "refs.xml"
    text = HAND.replace('name="a_yaw" type="hinge"', 'name="a_yaw" type="hinge" ref="0.2"')
    text = text.replace('name="b_slide" type="slide"', 'name="b_slide" type="slide" ref="0.004"')
    text = text.replace('name="b_distal" type="hinge"', 'name="b_distal" type="hinge" ref="-0.1"')
    text = text.replace("</actuator>", '<motor name="m_bd" joint="b_distal" gear="1" ctrllimited="true" '
                        'ctrlrange="-0.5 0.5"/></actuator>')  # fmt: skip
    refs.write_text(text)
    g = _gripper(refs)
    assert _site_errors(refs, None, g) < 1e-9
    b = next(mm for mm in g.mimic if mm.name == "b_distal")  # q_bd + 0.1 = 0.1 + 5 (q_bs - 0.004)
    assert (b.multiplier, b.offset) == pytest.approx((5.0, 0.1 - 0.1 - 5 * 0.004))
    effort = dict(zip(g.joint_names, g.effort, strict=True))
    assert effort["b_slide"] == pytest.approx(4 * 2 + 5 * 0.5)  # its motor and the follower's, through x5
    clash = tmp_path / "clash.xml"
    clash.write_text(HAND.replace('<site name="a_end"', '<site name="a_tip"'))
    with pytest.raises(GripperError, match=r"distinct names.*a_tip"):
        load_mjcf(clash)


JAW = """
<mujoco>
  <worldbody>
    <body name="hand">
      <geom type="box" size="0.02 0.02 0.01"/>
      <body name="left" pos="0 0.01 0.02">
        <joint name="f1" type="slide" axis="0 1 0" range="0 0.04"/>
        <geom type="box" size="0.005 0.005 0.02"/><site name="l_tip" pos="0 0 0.02"/>
      </body>
      <body name="right" pos="0 -0.01 0.02">
        <joint name="f2" type="slide" axis="0 -1 0" range="0 0.04"/>
        <geom type="box" size="0.005 0.005 0.02"/><site name="r_tip" pos="0 0 0.02"/>
      </body>
    </body>
  </worldbody>
  <tendon><fixed name="split"><joint joint="f1" coef="0.5"/><joint joint="f2" coef="0.5"/></fixed></tendon>
  EQUALITY
  <actuator>
    <general name="act" tendon="split" forcelimited="true" forcerange="-100 100" ctrlrange="0 255"
             gainprm="0.01568627451 0 0" biasprm="0 -100 -10" biastype="affine"/>
  </actuator>
</mujoco>
"""


def test_a_jaw_driven_through_a_tendon_with_its_follower_first(tmp_path):
    """The menagerie's way of writing a parallel jaw: one servo (``general``, affine, a rescaled control) on a
    tendon over both fingers, and a joint equality whose follower comes first in the tree (inverted, so that the
    URDF's mimic has its master first)."""
    xml = tmp_path / "jaw.xml"
    xml.write_text(JAW.replace("EQUALITY", '<equality><joint joint1="f1" joint2="f2"/></equality>'))
    g = _gripper(xml, "hand", ("l_tip", "r_tip"))
    assert g.joint_names == ["f1"] and [(mm.name, mm.master, mm.multiplier) for mm in g.mimic] == [("f2", "f1", 1.0)]
    assert _site_errors(xml, "hand", g) < 1e-9
    # the tendon's length per unit of f1: 0.5 + 0.5 x 1; the servo's kp is -biasprm[1] (not its gain)
    assert g.effort[0] == pytest.approx(100.0) and g.stiffness is not None and g.stiffness[0] == pytest.approx(100.0)
    assert any("through tendon split" in n for n in g.notes)
    xml.write_text(JAW.replace("EQUALITY", ""))  # the fingers independent: one actuator cannot hold both
    with pytest.raises(UnsupportedJoint, match=r"act on tendon split.*f1, f2"):
        load_mjcf(xml, "hand")


def test_loops_roots_without_joints_and_springs_are_named(hand_xml, tmp_path):
    """A connect (a four-bar linkage's) is refused, not dropped; a root with nothing below is refused at once; joint
    springs are the hand's, named in the notes."""
    loop = tmp_path / "loop.xml"
    loop.write_text(HAND.replace("</equality>", '<connect name="bar" body1="a_tip" body2="b_tip" anchor="0 0 0"/>'
                                 "</equality>"))  # fmt: skip
    with pytest.raises(UnsupportedJoint, match=r"bar \(connect: a closed loop"):
        load_mjcf(loop)
    with pytest.raises(GripperError, match="no hinge or slide joint below body 'a_tip'"):
        load_mjcf(hand_xml, "a_tip")
    sprung = tmp_path / "sprung.xml"
    sprung.write_text(HAND.replace('name="a_yaw" type="hinge"', 'name="a_yaw" type="hinge" stiffness="0.5"'))
    hand = load_mjcf(sprung)
    assert any("joint springs, in the statics" in n and "a_yaw" in n for n in hand.notes)
    assert hand.springs == {"a_yaw": (0.5, 0.0)}
    taut = tmp_path / "taut.xml"
    taut.write_text(HAND.replace('<fixed name="couple"', '<fixed name="couple" stiffness="3"'))
    assert any("tendon springs not in the statics" in n and "couple" in n for n in load_mjcf(taut).notes)


# -- the Shadow hand of gymnasium-robotics -------------------------------------------------------------------
ASSETS = gymnasium_robotics_assets()
needs_gym = pytest.mark.skipif(ASSETS is None, reason="gymnasium-robotics' assets (graspopt[mjcf-hands])")


@needs_gym
def test_every_hand_mjcf_of_gymnasium_robotics_loads_and_moves_like_mujoco():
    """Each file of envs/assets/hand (objects, targets and tables beside the hand) at the palm: 18 actuators."""
    assert ASSETS is not None
    files = sorted(p for p in (ASSETS / "hand").glob("*.xml") if "<worldbody>" in p.read_text())
    assert len(files) >= 7  # reach and the six manipulate scenes
    for xml in files:
        g = _gripper(xml, "robot0:palm", ("robot0:S_fftip", "robot0:S_thtip"))
        assert (g.nq, len(g.model_joint_names)) == (18, 22), xml.name
        assert _site_errors(xml, "robot0:palm", g, trials=5) < 1e-9, xml.name


@needs_gym
@pytest.mark.parametrize("fingers", [["th", "ff", "mf"], ["th", "ff", "mf", "rf", "lf"]], ids=["3", "5"])
def test_the_shadow_hand_holds_a_50_mm_sphere_with_three_and_five_fingertips(fingers):
    """Every coupled distal joint at an end of its tendon's play, its torque of the sign that end carries.

    With five fingertips no grasp rests the tendons at their default ends (the distal joints held flexed): the
    answer names the limits its grasp rests them on, and the file with those ends taken out is refused.
    """
    problem = Problem.from_dict({
        "object": {"shape": "sphere", "radius": 0.025, "mass": 0.1},
        "contact": {"model": "soft", "mu": 0.8, "torsion": 0.005},
        "gripper": {"preset": "shadow_right", "fingers": fingers},
        "solve": {"contacts": len(fingers)},
    })  # fmt: skip
    solver = GraspSolver()
    res = solver.solve(problem)
    assert res.status == "success", res.message
    back = GraspResult.from_json(res.to_dict())  # every claim recomputed from the file
    assert back.status == "success" and back.problem.gripper.mjcf
    g, post, c = solver.gripper(res.problem.gripper), res.postures[0], res.contacts
    assert set(post.tendons) == set(g.tendon_ends)  # each coupling tendon's limit and force, pushing its way
    assert all(force >= -1e-9 if limit == "lower" else force <= 1e-9 for limit, force in post.tendons.values())
    data = res.to_dict()
    tendon = sorted(post.tendons)[0]
    data["postures"][0]["tendons"][tendon]["force"] += 0.01
    with pytest.raises(GraspoptError, match=rf"tendon {tendon}'s force stored"):
        GraspResult.from_json(data)
    data["postures"][0]["tendons"][tendon] = 1.0  # not a table: a clear error, no traceback
    with pytest.raises(GraspoptError, match=rf"postures\[0\]\.tendons\.{tendon}"):
        GraspResult.from_json(data)
    data = res.to_dict()
    data["problem"]["gripper"].setdefault("tendon_ends", {})["robot0:T_nope"] = "upper"
    with pytest.raises(GraspoptError, match=r"does not describe its hand: .*'robot0:T_nope' is not a coupling"):
        GraspResult.from_json(data)  # refused, not left unverified
    if res.problem.gripper.tendon_ends:
        assert "tendons rest on these limits" in res.message
        again = solver.solve(problem, warm_start=res)  # a planner's re-solve starts at the answer's own ends
        assert again.status == "success" and again.problem.gripper.tendon_ends == res.problem.gripper.tendon_ends
        assert "at their default ends" not in again.message  # no search for them again
        data = res.to_dict()
        del data["problem"]["gripper"]["tendon_ends"]
        with pytest.raises(GraspoptError, match=r"postures\[0\]\.fingertip_error"):  # the joints elsewhere
            GraspResult.from_json(data)
    report = simulate(res, gripper=g)
    assert report.held, [t.to_dict()["max_displacement"] for t in report.trials]
    # what the grasp withstands pulling sideways: its forces load every tendon its own way, and it is less than
    # the same program that let the tendons push either way
    cap = CapabilitySolver().at_posture(g, c, post, res.external_wrench, (1.0, 0.0, 0.0))
    assert cap.status == "success", cap.solver_status
    W = np.concatenate([cap.forces_N, cap.torsions_Nm[:, None] * c.normals], axis=1)[post.assignment]
    assert coupling_problems(g, post.base_transform, post.q, W, c.points_m[post.assignment]) == []
    free = copy.copy(g)
    free.one_way = {}
    either_way = CapabilitySolver().at_posture(free, c, post, res.external_wrench, (1.0, 0.0, 0.0)).alpha
    assert cap.alpha <= either_way * (1 + 1e-6)


def test_geom_tips_are_the_hand_s_spheres_and_capsules_where_mujoco_puts_them(tmp_path):
    """``{ geom = ... }``: a capsule tip whose segment ends are MuJoCo's, a sphere tip; bad geoms are named."""
    xml = tmp_path / "named.xml"
    xml.write_text(
        HAND.replace('<geom type="capsule"', '<geom name="a_capsule" type="capsule"')
        .replace('<geom type="sphere" size="0.006" pos="0 0 0.02"/>', '<geom name="a_ball" type="sphere" '
                 'size="0.006" pos="0 0 0.02"/>')
        .replace('<geom type="box"', '<geom name="palm_box" type="box"')
    )  # fmt: skip
    g = _gripper(xml, tips=({"geom": "a_capsule", "name": "a"}, {"geom": "a_ball"}))
    assert [(t.kind, t.label, t.where) for t in g.fingertips] == [("capsule", "a", "a_base"),
                                                                  ("sphere", "a_ball", "a_tip")]  # fmt: skip
    np.testing.assert_allclose([g.tip_radii[0], g.tip_slides_m[0, 0], g.tip_radii[1]], [0.006, 0.02, 0.006])
    m = mujoco.MjModel.from_xml_path(str(xml))
    d = mujoco.MjData(m)
    rb, cap, ball = m.body("palm").id, m.geom("a_capsule").id, m.geom("a_ball").id
    for q in np.random.default_rng(5).uniform(g.lower, g.upper, (5, g.nq)):
        qf = g.model_q(q)
        for j in range(1, g.full_model.njoints):
            d.qpos[m.joint(g.full_model.names[j]).qposadr[0]] = qf[g.full_model.joints[j].idx_q]
        mujoco.mj_kinematics(m, d)
        R0, p0 = d.xmat[rb].reshape(3, 3), d.xpos[rb]
        tips = g.pin_tip_positions(np.eye(4), q)
        axis = g.data.oMf[g.tip_ids[0]].rotation @ g.tip_axes_local[0, 0]
        ends = [tips[0] + s * 0.02 * axis for s in (1, -1)]
        mj_axis = d.geom_xmat[cap].reshape(3, 3)[:, 2]
        mj_ends = [R0.T @ (d.geom_xpos[cap] + s * m.geom_size[cap][1] * mj_axis - p0) for s in (1, -1)]
        np.testing.assert_allclose(ends, mj_ends, atol=1e-9)
        np.testing.assert_allclose(tips[1], R0.T @ (d.geom_xpos[ball] - p0), atol=1e-9)
    for tip, match in (
        ({"geom": "nope"}, "not a geom of the hand.*a_ball, a_capsule"),
        ({"geom": "palm_box"}, "is a box"),
        ({"geom": "a_capsule", "link": "b_tip"}, "is on 'a_base', not 'b_tip'"),
    ):
        with pytest.raises(GripperError, match=match):
            _gripper(xml, tips=(tip, {"geom": "a_ball"}))
    with pytest.raises(ProblemError, match="radius"):
        _gripper(xml, tips=({"geom": "a_ball", "radius": 0.01}, "b_end"))


#: joint springs on an actuated hinge, a coupled hinge and an actuated slide (their rest off the postures)
SPRINGS = {"a_yaw": (0.3, 0.4), "a_distal": (0.05, -0.2), "b_slide": (20.0, 0.01)}


@pytest.mark.parametrize("springs", [False, True], ids=["rigid", "springs"])
def test_at_static_equilibrium_the_torques_are_mujoco_s_actuator_and_coupling_forces(tmp_path, springs):
    """Contact wrenches at the tips, every servo at graspopt's setpoint ``q + tau / K``: MuJoCo's own model is then
    in equilibrium (qacc = 0), its ``qfrc_actuator`` is graspopt's actuator torques and its ``qfrc_constraint`` on
    each coupled joint graspopt's coupled-joint torque (both couplings as stiff joint equalities: a tendon's play
    would leave the follower free). With joint springs too (their ``qfrc_passive``: the torques hold them)."""
    stiff = 'solref="0.0002 1" solimp="0.99999 0.99999 0.001 0.5 2"'
    xml = tmp_path / "coupled.xml"
    text = (
        HAND.replace('polycoef="0.1 5 0 0 0"/>', f'polycoef="0.1 5 0 0 0" {stiff}/>'
                     f'<joint joint1="a_distal" joint2="a_pitch" polycoef="0.2 0.8 0 0 0" {stiff}/>')
        .replace('<fixed name="couple"', '<fixed name="free"').replace('limited="true" range="-0.0005 0.0005"', "")
    )  # fmt: skip
    for name, (k, ref) in SPRINGS.items() if springs else ():
        text = text.replace(f'name="{name}" type=', f'name="{name}" stiffness="{k}" springref="{ref}" type=')
    xml.write_text(text)
    g = _gripper(xml)
    assert g.has_springs == springs and set(g.springs_named) == (set(SPRINGS) if springs else set())
    m = mujoco.MjModel.from_xml_path(str(xml))
    m.opt.gravity[:] = 0.0
    m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT  # the hand's own geoms touch at some postures
    d = mujoco.MjData(m)
    rng = np.random.default_rng(11)
    for _ in range(5):
        q = rng.uniform(0.7 * g.lower + 0.3 * g.upper, 0.3 * g.lower + 0.7 * g.upper)
        W = rng.normal(0, 0.02, (2, 6))
        mujoco.mj_resetData(m, d)
        qf = g.model_q(q)
        for j in range(1, g.full_model.njoints):
            d.qpos[m.joint(g.full_model.names[j]).qposadr[0]] = qf[g.full_model.joints[j].idx_q]
        mujoco.mj_kinematics(m, d)
        base_T = np.eye(4)
        base_T[:3, :3], base_T[:3, 3] = d.xmat[m.body("palm").id].reshape(3, 3), d.xpos[m.body("palm").id]
        P = g.pin_tip_positions(base_T, q)
        tau, own = g.pin_torques(base_T, q, W, P), g.pin_joint_torques(base_T, q, W, P)
        mujoco.mj_comPos(m, d)  # the Jacobians mj_applyFT takes
        applied = np.zeros(m.nv)
        for i, body in enumerate(("a_tip", "b_tip")):  # the object pushes back on the finger: -w
            mujoco.mj_applyFT(m, d, -W[i, :3], -W[i, 3:], P[i], m.body(body).id, applied)
        d.qfrc_applied[:] = applied
        setpoints = g.setpoints(q, tau)
        for a in range(m.nu):
            j = g.joint_names.index(m.joint(int(m.actuator_trnid[a, 0])).name)
            gear = float(m.actuator_gear[a, 0])
            d.ctrl[a] = gear * setpoints[j] if m.actuator_biastype[a] else tau[j] / gear  # a servo, a motor
        mujoco.mj_forward(m, d)
        assert (np.abs(d.qfrc_passive).max() > 1e-3) == springs  # the springs pull, comparable to the contacts
        total = d.qfrc_actuator + d.qfrc_constraint + d.qfrc_applied + d.qfrc_passive - d.qfrc_bias
        assert np.abs(total).max() < 1e-3 * np.abs(d.qfrc_applied).max(), total  # soft equalities: 1e-4 here
        for name, t in zip(g.model_joint_names, own, strict=True):
            dof = int(m.joint(name).dofadr[0])
            if name in g.joint_names:
                np.testing.assert_allclose(d.qfrc_actuator[dof], tau[g.joint_names.index(name)], atol=1e-9)
            else:  # a coupled joint: its equality carries its whole torque
                np.testing.assert_allclose(d.qfrc_constraint[dof], t, rtol=1e-3, atol=1e-7)


@pytest.mark.parametrize("end", ["lower", "upper"])
def test_a_tendon_with_play_holds_its_joint_at_one_end_and_carries_one_sign(hand_xml, end):
    """The ``couple`` tendon (+-0.05 rad of play on a_distal, whose range [0, 1.4] lies on its + side): by default
    a_distal is coupled where the tendon sits at its lower limit, pushing it positive; ``tendon_ends`` puts it at
    its upper limit, pushing it negative. A load that needs the other sign on it is refused (its tendon would
    slacken and the joint move across the play), and ``tendon_ends_for`` names the limit each load needs."""
    g = _gripper(hand_xml, tendon_ends={"couple": "upper"} if end == "upper" else None)
    sign = 1 if end == "lower" else -1
    assert g.one_way == {"a_distal": sign} and g.tendon_ends == {"couple": end}
    m = mujoco.MjModel.from_xml_path(str(hand_xml))
    d = mujoco.MjData(m)
    t = m.tendon("couple").id
    for q in np.random.default_rng(2).uniform(g.lower, g.upper, (5, g.nq)):
        qf = g.model_q(q)
        for j in range(1, g.full_model.njoints):
            d.qpos[m.joint(g.full_model.names[j]).qposadr[0]] = qf[g.full_model.joints[j].idx_q]
        mujoco.mj_kinematics(m, d)
        mujoco.mj_tendon(m, d)
        np.testing.assert_allclose(d.ten_length[t], m.tendon_range[t, 0 if end == "lower" else 1], atol=1e-12)
    q = (g.lower + g.upper) / 2
    P = g.pin_tip_positions(np.eye(4), q)
    own = g.pin_joint_torques(np.eye(4), q, np.array([[0, 0.1, 0, 0, 0, 0], [0.0] * 6]), P)
    flex = float(np.sign(own[g.model_joint_names.index("a_distal")]))
    W = np.array([[0, 0.1 * flex * sign, 0, 0, 0, 0], [0.0] * 6])  # a_distal's own torque of the end's sign
    assert coupling_problems(g, np.eye(4), q, W, P) == []
    assert g.tendon_ends_for(np.eye(4), q, W, P) == {"couple": end}
    assert g.tendon_ends_for(np.eye(4), q, -W, P) == {"couple": {"lower": "upper", "upper": "lower"}[end]}
    (problem,) = coupling_problems(g, np.eye(4), q, -W, P)
    assert "a_distal" in problem and f"only {'positive' if sign > 0 else 'negative'} torque" in problem


def test_tendon_ends_name_a_coupling_tendon_of_an_mjcf_hand(hand_xml, tmp_path):
    with pytest.raises(GripperError, match=r"'nope' is not a coupling tendon of the hand; its coupling tendons: "):
        _gripper(hand_xml, tendon_ends={"nope": "upper"})
    with pytest.raises(ProblemError, match=r"gripper.tendon_ends.couple: got 'slack'; allowed: lower, upper"):
        _gripper(hand_xml, tendon_ends={"couple": "slack"})
    with pytest.raises(ProblemError, match=r"each tendon once"):
        _gripper(hand_xml, tendon_ends=[["couple", "lower"], ["couple", "upper"]])
    hand = {"mjcf": str(hand_xml), "fingertips": ["a_end", "b_end"]}
    spec = Problem.from_dict({"object": {"shape": "sphere", "radius": 0.02, "mass": 0.1}, "gripper": hand}).gripper
    with pytest.raises(GripperError, match=r"a tendon rests on one of lower, upper, middle"):
        Gripper.from_spec(spec, {"couple": "slack"})
    # a joint equality on the tendon's joints couples them first: the tendon is no coupling tendon then
    both = tmp_path / "both.xml"
    both.write_text(HAND.replace('polycoef="0.1 5 0 0 0"/>', 'polycoef="0.1 5 0 0 0"/><joint joint1="a_distal" '
                                 'joint2="a_pitch" polycoef="0.2 0.8 0 0 0"/>'))  # fmt: skip
    assert _gripper(both).tendons == {} and _gripper(both).one_way == {}
    with pytest.raises(GripperError, match=r"'couple' is not a coupling tendon of the hand"):
        _gripper(both, tendon_ends={"couple": "upper"})
    with pytest.raises(ProblemError, match=r"only an MJCF hand"):
        Problem.from_dict({"object": {"shape": "sphere", "radius": 0.02, "mass": 0.1},
                           "gripper": {"tendon_ends": {"couple": "upper"}}})  # fmt: skip


def _shadow_at(m, d, g: Gripper, q, past_m: float = 1e-9) -> None:
    """MuJoCo's Shadow hand at graspopt's ``q``, each coupling tendon ``past_m`` beyond the limit it rests on
    (MuJoCo's limit pushes only past it), through its follower."""
    mujoco.mj_resetData(m, d)
    qf = g.model_q(q)
    for j in range(1, g.full_model.njoints):
        d.qpos[m.joint(g.full_model.names[j]).qposadr[0]] = qf[g.full_model.joints[j].idx_q]
    mujoco.mj_kinematics(m, d)
    mujoco.mj_tendon(m, d)
    for tendon, end in g.tendon_ends.items():
        t, joint = m.tendon(tendon).id, m.joint(g.tendons[tendon].follower)
        adr = int(m.tendon_adr[t])
        cf = next(m.wrap_prm[w] for w in range(adr, adr + m.tendon_num[t]) if m.wrap_objid[w] == joint.id)
        target = m.tendon_range[t, 0] - past_m if end == "lower" else m.tendon_range[t, 1] + past_m
        d.qpos[joint.qposadr[0]] += (target - d.ten_length[t]) / cf
    mujoco.mj_kinematics(m, d)
    mujoco.mj_comPos(m, d)
    mujoco.mj_tendon(m, d)
    mujoco.mj_transmission(m, d)


def _servo_controls(m, d, g: Gripper, q, tau) -> np.ndarray:
    """Each position servo's control that makes its force the torque ``tau`` of its coordinate (one actuator per
    coordinate: its length's derivative along the coordinate, by central differences)."""
    _shadow_at(m, d, g, q)
    length, ctrl, h = d.actuator_length.copy(), np.zeros(m.nu), 1e-7
    slopes = np.zeros((m.nu, g.nq))
    for j in range(g.nq):
        step = np.zeros(g.nq)
        step[j] = h
        _shadow_at(m, d, g, q + step)
        up = d.actuator_length.copy()
        _shadow_at(m, d, g, q - step)
        slopes[:, j] = (up - d.actuator_length) / (2 * h)
    for a in range(m.nu):
        drives = np.flatnonzero(np.abs(slopes[a]) > 1e-9)
        if not len(drives):
            continue  # the wrist's servos, outside the hand
        (on,) = drives
        force = tau[on] / slopes[a, on]
        ctrl[a] = (force - m.actuator_biasprm[a, 0] - m.actuator_biasprm[a, 1] * length[a]) / m.actuator_gainprm[a, 0]
    return ctrl


@needs_gym
def test_the_shadow_hand_s_tendons_carry_graspopt_s_coupled_torques_in_mujoco():
    """At random postures and fingertip wrenches, each coupling tendon at the limit the loads need
    (``tendon_ends_for``) and every servo at graspopt's torque: MuJoCo's own Shadow model is in equilibrium, its
    ``qfrc_actuator`` along each coordinate is graspopt's actuator torque and its ``qfrc_constraint`` on each
    distal joint (the tendon's limit) graspopt's torque on it, of the sign that limit pushes."""
    assert ASSETS is not None
    spec = Problem.from_dict({"object": {"shape": "sphere", "radius": 0.025, "mass": 0.1},
                              "gripper": {"preset": "shadow_right"}}).gripper  # fmt: skip
    plain = Gripper.from_spec(spec)
    m = mujoco.MjModel.from_xml_path(str(ASSETS / "hand" / "reach.xml"))
    m.opt.gravity[:] = 0.0
    m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    m.dof_frictionloss[:] = 0.0  # MuJoCo's dry friction (1e-3 N m) would carry part of the load
    for tendon in plain.tendon_ends:  # stiff limits, as stiff as the equalities above
        m.tendon_solref_lim[m.tendon(tendon).id] = [0.0002, 1.0]
        m.tendon_solimp_lim[m.tendon(tendon).id] = [0.99999, 0.99999, 0.001, 0.5, 2.0]
    d = mujoco.MjData(m)
    hand_dofs = [int(m.joint(n).dofadr[0]) for n in plain.model_joint_names]
    rng, seen = np.random.default_rng(5), set()
    for _ in range(3):
        q = rng.uniform(0.7 * plain.lower + 0.3 * plain.upper, 0.3 * plain.lower + 0.7 * plain.upper)
        W = rng.normal(0.0, 0.05, (5, 6))
        _shadow_at(m, d, plain, q)
        base_T = np.eye(4)
        palm = m.body("robot0:palm").id
        base_T[:3, :3], base_T[:3, 3] = d.xmat[palm].reshape(3, 3), d.xpos[palm]
        ends = plain.tendon_ends_for(base_T, q, W, plain.pin_tip_positions(base_T, q))
        g = Gripper.from_spec(spec, ends)
        seen |= set(ends.values())
        P = g.pin_tip_positions(base_T, q)
        tau, own = g.pin_torques(base_T, q, W, P), g.pin_joint_torques(base_T, q, W, P)
        assert coupling_problems(g, base_T, q, W, P) == []
        ctrl = _servo_controls(m, d, g, q, tau)
        _shadow_at(m, d, g, q)
        applied = np.zeros(m.nv)
        for i, f in enumerate(g.tip_ids):  # the object pushes back on the finger: -w
            body = m.body(g.full_model.frames[g.model.frames[f].parentFrame].name).id
            mujoco.mj_applyFT(m, d, -W[i, :3], -W[i, 3:], P[i], body, applied)
        d.qfrc_applied[:], d.ctrl[:] = applied, ctrl
        mujoco.mj_forward(m, d)
        total = d.qfrc_actuator + d.qfrc_constraint + d.qfrc_applied + d.qfrc_passive - d.qfrc_bias
        scale = np.abs(applied[hand_dofs]).max()
        assert np.abs(total[hand_dofs]).max() < 1e-2 * scale  # soft limits: about 4e-3 here
        rows = [g.full_model.joints[g.full_model.getJointId(n)].idx_q for n in g.model_joint_names]
        np.testing.assert_allclose(g.mimic_matrix[rows].T @ d.qfrc_actuator[hand_dofs], tau, atol=1e-9)
        forces = g.tendon_forces(own)
        for tendon, coupling in g.tendons.items():
            joint, coefficient = coupling.follower, coupling.follower_coef
            t = own[g.model_joint_names.index(joint)]
            carried = d.qfrc_constraint[int(m.joint(joint).dofadr[0])]
            np.testing.assert_allclose(carried, t, atol=1e-2 * scale)
            limit, force = forces[tendon]
            assert limit == g.tendon_ends[tendon] and force * coefficient == pytest.approx(t, rel=1e-12)
            assert (force >= 0.0) if limit == "lower" else (force <= 0.0)  # the limit pushes one way
    assert seen == {"lower", "upper"}


@needs_gym
def test_tendon_ends_a_warm_start_already_tried_are_not_solved_again():
    """The search after a failed warm start at other ends skips those ends (only the solves are counted here)."""
    problem = Problem.from_dict({
        "object": {"shape": "sphere", "radius": 0.025, "mass": 0.1},
        "gripper": {"preset": "shadow_right"},
        "solve": {"contacts": 5},
    })  # fmt: skip
    ends: list[tuple[tuple[str, str], ...]] = []

    class Counting(GraspSolver):
        def _solve(self, p, warm_start, hand=None):
            ends.append(p.gripper.tendon_ends)
            return GraspResult(status="unreachable", message="", problem=p, reason_code="no_posture")

    solver = Counting()
    upper = tuple(sorted((t, "upper") for t in solver.gripper(problem.gripper).tendons))
    unreachable = GraspResult(status="unreachable", message="", problem=problem, reason_code="no_posture")
    solver._other_tendon_ends(unreachable)
    assert upper in ends  # every tendon at its other limit: tried
    ends.clear()
    solver._other_tendon_ends(unreachable, upper)
    assert upper not in ends  # the warm start's: not again


# -- joint springs ---------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def sprung_shadow(tmp_path_factory) -> Path:
    """gymnasium-robotics' Shadow hand with a spring (0.02 N m/rad about 0.1 rad) on every finger joint (the coupled
    distal ones too), written by MuJoCo."""
    assert ASSETS is not None
    src = ASSETS / "hand" / "reach.xml"
    spec = mujoco.MjSpec.from_file(str(src))
    spec.meshdir = str((src.parent / spec.meshdir).resolve())
    spec.texturedir = str((src.parent / spec.texturedir).resolve())
    for joint in spec.joints:
        if joint.name.endswith(("J0", "J1", "J2", "J3")) and not joint.name.startswith("robot0:WR"):
            joint.stiffness = [0.02, 0.0, 0.0]
            joint.springref = 0.1
    path = tmp_path_factory.mktemp("sprung") / "sprung_shadow.xml"
    path.write_text(spec.to_xml())
    return path


@needs_gym
def test_joint_springs_are_in_the_statics_of_a_verified_grasp_held_in_mujoco(sprung_shadow):
    """A hand with springs on its finger joints: the answer's torques hold the contacts and the springs (in
    CasADi as in Pinocchio), the file verifies, the grasp holds in MuJoCo (whose joints have the springs), the
    capability's torques include the springs, and a passive hold, which has no springs, is refused."""
    from graspopt.model.presets import preset

    tips = [{"link": t.link, "point": list(t.point_m), "radius": t.radius_m, "name": t.name}
            for t in preset("shadow_right").fingertips[:3]]  # fmt: skip
    table = {
        "object": {"shape": "sphere", "radius": 0.025, "mass": 0.1},
        "contact": {"model": "soft", "mu": 0.8, "torsion": 0.005},
        "gripper": {"mjcf": str(sprung_shadow), "root_link": "robot0:palm", "fingertips": tips},
        "solve": {"contacts": 3},
    }
    solver = GraspSolver()
    res = solver.solve(Problem.from_dict(table))
    assert res.status == "success", res.message
    g, post, c = solver.gripper(res.problem.gripper), res.postures[0], res.contacts
    assert len(g.springs_named) == 20 and any("joint springs, in the statics" in n for n in g.notes)
    springs, o = g.spring_torques(post.q), post.assignment
    bound = g.spring_torque_bound_Nm()  # what stage 2's failure reasons count on: over the whole joint box
    box = np.random.default_rng(5).uniform(g.lower, g.upper, (200, g.nq))
    worst = np.max([np.abs(g.spring_torques(q)) for q in [*box, g.lower, g.upper]], axis=0)
    assert np.all(worst <= bound + 1e-12) and np.all(worst >= 0.5 * bound)
    assert np.abs(springs).max() > 0.3 * np.abs(post.tau_Nm).max()  # the springs matter here
    Js = g.pin_jacobians(post.base_transform, post.q, c.points_m[o])
    contact = sum(J.T @ w for J, w in zip(Js, c.wrenches[o], strict=True))
    np.testing.assert_allclose(post.tau_Nm, contact + springs, atol=1e-9)
    casadi = g.kinematics.torques_at(post.base_transform, post.q, c.wrenches[o].T, c.points_m[o].T)
    np.testing.assert_allclose(np.asarray(casadi).ravel(), post.tau_Nm, atol=1e-9)
    assert GraspResult.from_json(res.to_dict()).status == "success"
    assert simulate(res, gripper=g).held
    cap = CapabilitySolver().at_posture(g, c, post, res.external_wrench, (1.0, 0.0, 0.0))
    assert cap.status == "success", cap.solver_status
    W = np.concatenate([cap.forces_N, cap.torsions_Nm[:, None] * c.normals], axis=1)[o]
    tau = g.pin_torques(post.base_transform, post.q, W, c.points_m[o])
    np.testing.assert_allclose(cap.tau_Nm, tau, atol=1e-7)
    usable = np.isfinite(g.effort) & (g.effort > 0)
    assert np.all(np.abs(tau[usable]) <= g.effort[usable] * (1 + 1e-6))
    table["task"] = {"disturbances": "shake"}
    table["solve"] = {"contacts": 3, "hold": "passive"}
    with pytest.raises(ProblemError, match="passive hold does not model joint springs"):
        solver.solve(Problem.from_dict(table))


# -- tendon limits over several coordinates ---------------------------------------------------------------------
def test_a_limited_tendon_over_two_actuated_joints_is_a_joint_space_inequality(hand_xml, tmp_path):
    """A limited fixed tendon over two actuated joints (not a coupling) is a TendonLimit: its length is MuJoCo's
    ``ten_length`` at every posture (in numpy and in stage 2's CasADi rows), and a posture beyond it is refused."""
    import casadi as ca

    from graspopt.checks.posture import tendon_problems
    from graspopt.stage2.nlp import tendon_rows

    xml = tmp_path / "tendon.xml"
    xml.write_text(HAND.replace("</tendon>", '<fixed name="span" limited="true" range="-0.2 0.3"><joint joint="a_yaw" '
                                'coef="0.5"/><joint joint="a_pitch" coef="-0.25"/></fixed></tendon>'))  # fmt: skip
    hand = load_mjcf(xml)
    span = hand.tendon_limits["span"]
    assert span.joints == ("a_yaw", "a_pitch") and span.coefs == (0.5, -0.25)
    assert any("tendon limits as joint-space inequalities: span" in n for n in hand.notes)
    g = _gripper(xml)
    m = mujoco.MjModel.from_xml_path(str(xml))
    d = mujoco.MjData(m)
    q_sx = ca.SX.sym("q", g.nq)
    rows = ca.Function("rows", [q_sx], [tendon_rows(g, q_sx)])
    rng = np.random.default_rng(4)
    seen = set()
    for _ in range(40):
        q = rng.uniform(g.lower, g.upper)
        qf = g.model_q(q)
        for j in range(1, g.full_model.njoints):
            d.qpos[m.joint(g.full_model.names[j]).qposadr[0]] = qf[g.full_model.joints[j].idx_q]
        mujoco.mj_forward(m, d)
        length = float(d.ten_length[m.tendon("span").id])
        assert g.tendon_lengths(q)[0] == pytest.approx(length, abs=1e-12)
        np.testing.assert_allclose(np.asarray(rows(q)).ravel(), [(length + 0.2) / 0.75, (0.3 - length) / 0.75],
                                   atol=1e-12)  # fmt: skip
        inside = -0.2 <= length <= 0.3
        seen.add(inside)
        assert (tendon_problems(g, q) == []) == inside
    assert seen == {True, False}


@needs_gym
def test_the_adroit_hand_s_grasp_keeps_its_distal_tendons_in_range_and_holds_in_its_own_model():
    """The Adroit hand's distal tendons (T_*J1c: |0.00705 J0 - 0.00805 J1| <= 0.001, both joints actuated) are
    joint-space inequalities: its 3-finger grasp keeps every limited tendon of MuJoCo's own model in range at the
    returned posture, verifies from its file, and holds in the hand's own model (which has those tendons)."""
    assert ASSETS is not None
    path = ASSETS / "adroit_hand" / "adroit_relocate.xml"
    problem = Problem.from_dict({
        "object": {"shape": "sphere", "radius": 0.03, "mass": 0.1},
        "contact": {"model": "soft", "mu": 0.8, "torsion": 0.005},
        "gripper": {"preset": "adroit_right", "fingers": ["ff", "mf", "th"]},
        "solve": {"contacts": 3},
    })  # fmt: skip
    solver = GraspSolver()
    res = solver.solve(problem)
    assert res.status == "success", res.message
    g = solver.gripper(res.problem.gripper)
    assert {"T_FFJ1c", "T_MFJ1c", "T_RFJ1c", "T_LFJ1c"} <= set(g.tendon_limits)
    assert GraspResult.from_json(res.to_dict()).status == "success"
    m = mujoco.MjModel.from_xml_path(str(path))
    d = mujoco.MjData(m)
    for name, value in g.joint_values(res.postures[0].q).items():
        d.qpos[m.joint(name).qposadr[0]] = value
    mujoco.mj_forward(m, d)
    for t in (m.tendon(name).id for name in g.tendon_limits):
        lo, hi = m.tendon_range[t]
        assert lo - 1e-9 <= d.ten_length[t] <= hi + 1e-9, m.tendon(t).name
    assert simulate(res, gripper=g, own_model=True).held
