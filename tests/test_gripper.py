"""Gripper loading: the URDF through Pinocchio, fingertips, limits, and bad hands refused."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from graspopt import FrameNotFound, ProblemError, UnsupportedJoint, URDFError
from graspopt.model import GripperSpec
from graspopt.stage2.gripper import Gripper
from graspopt.stage2.two_finger import PAPER_DIMENSIONS_M, two_finger_urdf

ROOT = Path(__file__).resolve().parents[1]
URDF = ROOT / "urdf" / "two_finger.urdf"
TIPS = ("finger_1_tip", "finger_2_tip")


@pytest.fixture(scope="module")
def gripper() -> Gripper:
    return Gripper(URDF, TIPS)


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


def test_mimic_and_continuous_joints_are_refused(tmp_path):
    text = URDF.read_text()
    mimic = text.replace(
        '<joint name="finger_2_joint_3" type="revolute">',
        '<joint name="finger_2_joint_3" type="revolute">\n    <mimic joint="finger_1_joint_3"/>',
    )
    (tmp_path / "m.urdf").write_text(mimic)
    with pytest.raises(UnsupportedJoint, match="mimic"):
        Gripper(tmp_path / "m.urdf", TIPS)
    cont = text.replace(
        '<joint name="finger_1_joint_1" type="revolute">', '<joint name="finger_1_joint_1" type="continuous">'
    )
    (tmp_path / "c.urdf").write_text(cont)
    with pytest.raises(UnsupportedJoint, match="finger_1_joint_1"):
        Gripper(tmp_path / "c.urdf", TIPS)


def test_mimic_detection_reads_the_xml_not_a_pattern(tmp_path):
    """Single quotes are found, a commented-out mimic is no joint."""
    text = URDF.read_text()
    quoted = text.replace(
        '<joint name="finger_2_joint_3" type="revolute">',
        "<joint name='finger_2_joint_3' type='revolute'>\n    <mimic joint='finger_1_joint_3'/>",
    )
    (tmp_path / "q.urdf").write_text(quoted)
    with pytest.raises(UnsupportedJoint) as exc:
        Gripper(tmp_path / "q.urdf", TIPS)
    assert exc.value.joints == ["finger_2_joint_3"]
    commented = text.replace(
        '<joint name="finger_2_joint_3" type="revolute">',
        '<joint name="finger_2_joint_3" type="revolute">\n    <!-- <mimic joint="finger_1_joint_3"/> -->',
    )
    (tmp_path / "c.urdf").write_text(commented)
    assert Gripper(tmp_path / "c.urdf", TIPS).nq == 6
