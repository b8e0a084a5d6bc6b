"""Gripper loading: the URDF through Pinocchio, fingertips, limits, and bad hands refused."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from conftest import PAPER_TIPS, PAPER_URDF

from graspopt import FrameNotFound, GripperError, ProblemError, UnsupportedJoint, URDFError
from graspopt.hands.gripper import Gripper
from graspopt.hands.two_finger import PAPER_DIMENSIONS_M, two_finger_urdf
from graspopt.model import GripperSpec
from graspopt.model.hand import FingertipSpec

URDF, TIPS = PAPER_URDF, PAPER_TIPS


def test_shipped_urdf_is_the_generator_output():
    assert URDF.read_text() == two_finger_urdf()
    assert GripperSpec().urdf_path.read_text() == URDF.read_text()


def test_paper_dimensions(gripper):
    m = gripper.model
    l1, l2, l3 = PAPER_DIMENSIONS_M
    p1 = m.jointPlacements[m.getJointId("finger_1_joint_1")].translation
    p2 = m.jointPlacements[m.getJointId("finger_2_joint_1")].translation
    np.testing.assert_allclose(p1, [l1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(p2, [-l1, 0, 0], atol=1e-12)
    assert np.linalg.norm(p1 - p2) == pytest.approx(2 * l1)
    # joint 2 and 3 parallel to the palm, joint 1 about its normal; links l2 and l3
    q = np.zeros(6)
    data = m.createData()
    pin.framesForwardKinematics(m, data, q)
    np.testing.assert_allclose(data.oMf[m.getFrameId("finger_1_tip")].translation, [l1, 0, l2 + l3], atol=1e-12)
    assert gripper.reach_m == pytest.approx([l2 + l3, l2 + l3])
    assert np.all(gripper.effort > 0) and np.all(gripper.lower < gripper.upper)


def test_scaled_gripper(tmp_path):
    f = tmp_path / "big.urdf"
    f.write_text(two_finger_urdf(0.06, 0.04, 0.03, link_radius=0.005))
    g = Gripper(f, TIPS)
    assert g.reach_m == pytest.approx([0.07, 0.07])
    with pytest.raises(ProblemError, match=r"gripper\.l2"):
        two_finger_urdf(l2=-0.01)


def test_missing_and_broken_urdf(tmp_path):
    with pytest.raises(URDFError, match="does not exist"):
        Gripper(tmp_path / "nope.urdf", TIPS)
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot name='x'><link name='a'>")
    with pytest.raises(URDFError, match="cannot parse"):
        Gripper(bad, TIPS)


def test_unknown_fingertip_lists_valid_frames():
    with pytest.raises(FrameNotFound) as exc:
        Gripper(URDF, ("finger_1_tip", "thumb_tip"))
    assert "thumb_tip" in str(exc.value) and "finger_2_tip" in str(exc.value)
    assert "finger_1_tip" in exc.value.valid


def test_mimic_joints_are_coupled_and_continuous_joints_refused(tmp_path):
    text = URDF.read_text()
    mimic = text.replace(
        '<joint name="finger_2_joint_3" type="revolute">',
        '<joint name="finger_2_joint_3" type="revolute">\n    <mimic joint="finger_1_joint_3" multiplier="-0.5"/>',
    )
    (tmp_path / "m.urdf").write_text(mimic)
    g = Gripper(tmp_path / "m.urdf", TIPS)
    assert g.nq == 5 and "finger_2_joint_3" not in g.joint_names and len(g.model_joint_names) == 6
    assert [(m.name, m.master, m.multiplier, m.offset) for m in g.mimic] == [
        ("finger_2_joint_3", "finger_1_joint_3", -0.5, 0.0)
    ]
    q = np.linspace(-0.5, 0.5, 5)
    values = g.joint_values(q)
    assert values["finger_2_joint_3"] == pytest.approx(-0.5 * values["finger_1_joint_3"], abs=1e-15)
    cont = text.replace(
        '<joint name="finger_1_joint_1" type="revolute">', '<joint name="finger_1_joint_1" type="continuous">'
    )
    (tmp_path / "c.urdf").write_text(cont)
    with pytest.raises(UnsupportedJoint, match="finger_1_joint_1"):
        Gripper(tmp_path / "c.urdf", TIPS)


def test_mimic_is_read_from_the_xml_not_a_pattern(tmp_path):
    """Single quotes are read, a commented-out mimic couples nothing; a master outside the hand is refused."""
    text = URDF.read_text()
    quoted = text.replace(
        '<joint name="finger_2_joint_3" type="revolute">',
        "<joint name='finger_2_joint_3' type='revolute'>\n    <mimic joint='finger_1_joint_3'/>",
    )
    (tmp_path / "q.urdf").write_text(quoted)
    assert [m.name for m in Gripper(tmp_path / "q.urdf", TIPS).mimic] == ["finger_2_joint_3"]
    commented = text.replace(
        '<joint name="finger_2_joint_3" type="revolute">',
        '<joint name="finger_2_joint_3" type="revolute">\n    <!-- <mimic joint="finger_1_joint_3"/> -->',
    )
    (tmp_path / "c.urdf").write_text(commented)
    assert Gripper(tmp_path / "c.urdf", TIPS).nq == 6
    outside = text.replace(
        '<joint name="finger_2_joint_3" type="revolute">',
        '<joint name="finger_2_joint_3" type="revolute">\n    <mimic joint="finger_1_joint_2"/>',
    )
    (tmp_path / "o.urdf").write_text(outside)
    with pytest.raises(UnsupportedJoint, match="not part of the hand") as exc:
        Gripper(tmp_path / "o.urdf", ["finger_2_tip", "finger_2_distal"], root_link="finger_2_base")
    assert exc.value.joints == ["finger_2_joint_3"]


def test_fingertip_fixed_to_the_root_and_unknown_links_are_named():
    with pytest.raises(GripperError, match=r"'palm'.*fixed to the root link"):
        Gripper(URDF, ("finger_1_tip", "palm"))
    with pytest.raises(GripperError, match="link 'thumb' not found"):
        Gripper(URDF, ("finger_1_tip", FingertipSpec(kind="point", link="thumb", normal=(0.0, 0.0, 1.0))))
    with pytest.raises(GripperError, match="root_link: link 'wrist' not found"):
        Gripper(URDF, TIPS, root_link="wrist")
    with pytest.raises(GripperError, match=r"gripper\.effort: joint 'thumb_joint' not found"):
        Gripper(URDF, TIPS, effort={"thumb_joint": 1.0})


def test_the_paper_hand_is_unchanged_by_the_new_loader():
    """The bundled hand through the prepared URDF: the same model as Pinocchio's own parse of the file."""
    g = Gripper(URDF, TIPS)
    ref = pin.buildModelFromUrdf(str(URDF))
    assert g.nq == ref.nq == 6 and g.joint_names == [ref.names[j] for j in range(1, ref.njoints)]
    assert g.tip_ids == [ref.getFrameId(t) for t in TIPS]
    np.testing.assert_array_equal(g.effort, ref.effortLimit)
    np.testing.assert_array_equal(g.mimic_matrix, np.eye(6))
    assert g.mimic == () and g.stiffness is None and g.assignments() == [(0, 1), (1, 0)]
    q = np.linspace(-1, 1, 6)
    data = ref.createData()
    pin.framesForwardKinematics(ref, data, q)
    np.testing.assert_array_equal(
        g.pin_tip_positions(np.eye(4), q), [data.oMf[ref.getFrameId(t)].translation for t in TIPS]
    )
