"""Capsule fingertips: the contact anywhere on the capsule's surface, its side or an end cap.

The hand is a parallel jaw written here: finger ``a`` ends in an 8 mm sphere,
finger ``b`` in a capsule of radius 8 mm along x whose segment runs from x = -12
to +18 mm (centre +3 mm). The fingers are rigid along x relative to each other,
so on a sphere the capsule can touch only opposite the sphere tip, at x = 0: on
the middle third of its segment (``s = -0.2``), where neither end cap is.
"""

from __future__ import annotations

import functools
import math
import tempfile
from pathlib import Path

import numpy as np
import pytest

from graspopt import GraspResult, GraspSolver, Problem, ProblemError
from graspopt.hands.gripper import Gripper
from graspopt.results.verify import ResultRefused

RADIUS_M, CENTRE_X_M, HALF_M = 0.008, 0.003, 0.015

_LINK = """
  <link name="{name}">
    <inertial><mass value="0.05"/><inertia ixx="1e-5" iyy="1e-5" izz="1e-5" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><origin xyz="0 0 0.011"/><geometry><box size="0.008 0.008 0.022"/></geometry></collision>
    {tip}
  </link>
  <joint name="j_{name}" type="prismatic">
    <parent link="palm"/><child link="{name}"/><origin xyz="0 0 0.005"/><axis xyz="0 1 0"/>
    <limit lower="{lo}" upper="{hi}" effort="20" velocity="1"/>
  </joint>"""
_SPHERE = '<collision><origin xyz="0 0 0.03"/><geometry><sphere radius="0.008"/></geometry></collision>'
_CAPSULE = (
    '<collision><origin xyz="0.003 0 0.03" rpy="0 1.5707963267948966 0"/>'
    '<geometry><cylinder radius="0.008" length="0.03"/></geometry></collision>'
    '<collision><origin xyz="-0.012 0 0.03"/><geometry><sphere radius="0.008"/></geometry></collision>'
    '<collision><origin xyz="0.018 0 0.03"/><geometry><sphere radius="0.008"/></geometry></collision>'
)


@functools.cache
def jaw_urdf(capsule_radius_m: float = RADIUS_M) -> str:
    """The jaw's URDF file (see the module docstring), its capsule's collision geometry of that radius."""
    palm = """
  <link name="palm">
    <inertial><mass value="0.2"/><inertia ixx="1e-4" iyy="1e-4" izz="1e-4" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><geometry><box size="0.06 0.02 0.01"/></geometry></collision>
  </link>"""
    a = _LINK.format(name="a", tip=_SPHERE, lo=-0.06, hi=0.0)
    b = _LINK.format(name="b", tip=_CAPSULE.replace('"0.008"', f'"{capsule_radius_m}"'), lo=0.0, hi=0.06)
    path = Path(tempfile.mkdtemp()) / "capsule_jaw.urdf"
    path.write_text(f'<?xml version="1.0"?>\n<robot name="capsule_jaw">{palm}{a}{b}\n</robot>\n')
    return str(path)


TIPS = [
    {"name": "a", "link": "a", "point": [0, 0, 0.03], "radius": RADIUS_M},
    {"name": "b", "link": "b", "point": [CENTRE_X_M, 0, 0.03], "radius": RADIUS_M, "axis": [1, 0, 0],
     "length": 2 * HALF_M},
]  # fmt: skip


def _problem(**solve) -> Problem:
    return Problem.from_dict({
        "object": {"shape": "sphere", "radius": 0.015, "mass": 0.05},
        "contact": {"model": "soft", "mu": 0.8, "torsion": 0.004},
        "gripper": {"urdf": jaw_urdf(), "fingertips": TIPS},
        "solve": {"contacts": 2, **solve},
    })  # fmt: skip


def test_a_capsule_tip_is_parsed_and_bad_ones_are_named():
    g = Gripper.from_spec(_problem().gripper)
    assert [t.kind for t in g.fingertips] == ["sphere", "capsule"]
    assert g.slides == ((1, 0, HALF_M),)
    np.testing.assert_allclose(g.tip_extents_m, [RADIUS_M, RADIUS_M + HALF_M])
    back = Problem.from_dict(_problem().to_dict())
    assert back.gripper.fingertips == _problem().gripper.fingertips
    for bad, field in (
        ({"axis": [1, 0, 0]}, "length"),  # an axis without a length
        ({"length": 0.03}, "axis"),  # a length without an axis
        ({"normal": [0, 1, 0], "axis": [1, 0, 0], "length": 0.03}, "normal"),
    ):
        tip = {"name": "b", "link": "b", "radius": RADIUS_M, **bad}
        with pytest.raises(ProblemError, match=field):
            Problem.from_dict({**_problem().to_dict(), "gripper": {"urdf": jaw_urdf(), "fingertips": [TIPS[0], tip]}})
    with pytest.raises(ProblemError, match="length"):
        Problem.from_dict({**_problem().to_dict(), "gripper": {"urdf": jaw_urdf(), "fingertips": [
            TIPS[0], {"link": "b", "length": 0.03}]}})  # fmt: skip


@pytest.mark.parametrize(
    ("x_m", "normal", "touches"),
    [
        (0.0, (0.0, -1.0, 0.0), True),  # the side, s = -0.2
        (0.0, (0.0, -math.sqrt(0.5), math.sqrt(0.5)), True),  # the side, around its axis
        (0.0, (math.sqrt(0.5), -math.sqrt(0.5), 0.0), False),  # tilted off the side: the capsule would enter
        (0.018, (-math.sqrt(0.5), -math.sqrt(0.5), 0.0), True),  # the +x end cap, facing away from the segment
        (0.018, (math.sqrt(0.5), -math.sqrt(0.5), 0.0), False),  # the +x end, facing back along the segment
    ],
)
def test_a_capsule_touches_on_its_side_or_an_end_cap_facing_away(x_m, normal, touches):
    """The verifier's target for a capsule (Pinocchio): met exactly where the capsule's surface has normal -n."""
    g = Gripper.from_spec(_problem().gripper)
    q = np.array([-0.02, 0.02])
    n = np.asarray(normal)
    centre = g.pin_tip_positions(np.eye(4), q)[1]  # the capsule's centre: (0.003, 0.02, 0.035)
    on_axis = centre + np.array([x_m - CENTRE_X_M, 0.0, 0.0])
    contact = on_axis - RADIUS_M * n  # a point of the capsule's sphere about that axis point
    targets, angle = g.contact_targets(np.eye(4), q, np.array([[0.0, -0.02, 0.035], contact]), np.stack([-n, n]))
    error = float(np.linalg.norm(targets[1] - centre))
    assert angle[1] == 0.0
    assert (error < 1e-12) == touches, error
    if not touches:
        assert error > 1e-3


def test_the_only_reachable_contact_is_on_the_capsule_s_middle_third():
    res = GraspSolver().solve(_problem())
    assert res.status == "success", res.message
    back = GraspResult.from_json(res.to_dict())  # every claim recomputed from the file
    assert back.status == "success"
    post = res.postures[0]
    cs = res.contacts.reordered(post.assignment)
    g = Gripper.from_spec(res.problem.gripper)
    base_T = post.base_transform
    centre = g.pin_tip_positions(base_T, post.q)[1]  # also runs Pinocchio's kinematics at q
    axis = base_T[:3, :3] @ g.data.oMf[g.tip_ids[1]].rotation @ g.tip_axes_local[1, 0]
    p, n = cs.points_m[1], cs.normals[1]
    s = float((p + RADIUS_M * n - centre) @ axis) / HALF_M
    assert abs(s - (-0.2)) < 0.02, s  # opposite the sphere tip: inside the middle third, off both caps
    assert abs(float(n @ axis)) < 1e-4  # on the side: the contact normal is normal to the segment
    np.testing.assert_allclose(np.linalg.norm(p + RADIUS_M * n - (centre + s * HALF_M * axis)), 0.0, atol=1e-6)


def test_a_tip_model_that_stands_off_its_link_is_refused():
    """The capsule is the link's collision geometry: its contacts lie on the link. A capsule 4 mm fatter than the
    link (a fit that stands proud of it, beyond TIP_REACH_TOL_M) touches where the hand does not: refused."""
    from graspopt.checks.posture import reach_problems, tip_reach_m

    q = np.array([-0.02, 0.02])
    for radius, off in ((RADIUS_M, 0.0), (RADIUS_M + 0.004, 0.004)):
        tips = [TIPS[0], {**TIPS[1], "radius": radius}]
        table = {**_problem().to_dict(), "gripper": {"urdf": jaw_urdf(), "fingertips": tips}}
        g = Gripper.from_spec(Problem.from_dict(table).gripper)
        centre = g.pin_tip_positions(np.eye(4), q)[1]
        contacts = np.array([[0.0, -0.02 + RADIUS_M, 0.035], centre + np.array([-0.003, -radius, 0.0])])
        np.testing.assert_allclose(tip_reach_m(g, np.eye(4), q, contacts), [0.0, off], atol=1e-9)
        problems = reach_problems(g, np.eye(4), q, contacts)
        assert (problems == []) == (off == 0.0), problems


def test_a_file_whose_contact_is_off_the_hand_is_refused():
    """Solved with a capsule link 4 mm fatter, then given the jaw's own URDF (a file that went through other
    hands): the tip's model still reaches every contact, the link does not, and from_json refuses the file."""
    fat = RADIUS_M + 0.004
    tips = [TIPS[0], {**TIPS[1], "radius": fat}]
    problem = Problem.from_dict({**_problem().to_dict(), "gripper": {"urdf": jaw_urdf(fat), "fingertips": tips}})
    res = GraspSolver().solve(problem)
    assert res.status == "success", res.message
    data = res.to_dict()
    data["problem"]["gripper"]["urdf"] = jaw_urdf()
    with pytest.raises(ResultRefused) as err:
        GraspResult.from_json(data)
    failed = {c.name: c.detail for c in err.value.verification.failed}
    assert failed and all(k.endswith(".mechanism") for k in failed), failed  # that claim alone, of every posture
    assert "fingertip b's link stands 0.004 m off its contact" in failed["postures[0].mechanism"]
