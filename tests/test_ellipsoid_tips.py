"""Ellipsoid fingertips: the contact anywhere on the ellipsoid, where its outward normal opposes the object's.

The closed form ``c - R A^2 R^T n / |A R^T n|`` is checked against the surface point found by brute force (the
densest of a parametric grid whose normal is ``-n``), in numpy and CasADi alike. The hand is a parallel jaw in
MJCF written here: finger ``a`` ends in an 8 mm sphere geom, finger ``b`` in an ellipsoid geom of semi-axes
12, 7 and 5 mm turned off the jaw's axes, so its contact lies off the line through its centre along the
normal. MuJoCo reads the file; the grasp is verified from its file and held in MuJoCo.
"""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from graspopt import GraspResult, GraspSolver, Problem, ProblemError
from graspopt.errors import GripperError
from graspopt.hands.gripper import Gripper, ellipsoid_offset
from graspopt.model.hand import FingertipSpec
from graspopt.results.verify import ResultRefused
from graspopt.rotations import rotation_rpy
from graspopt.stage2.nlp import ellipsoid_offset as ellipsoid_offset_sx

mujoco = pytest.importorskip("mujoco")

SEMI_AXES_M = (0.012, 0.007, 0.005)
JAW = f"""
<mujoco>
  <compiler angle="radian"/>
  <worldbody>
    <body name="palm">
      <geom type="box" size="0.03 0.005 0.01"/>
      <body name="a" pos="0 0 0.005">
        <joint name="ja" type="slide" axis="0 1 0" range="-0.06 0"/>
        <geom type="box" size="0.004 0.004 0.011" pos="0 0 0.011"/>
        <geom name="tip_a" type="sphere" size="0.008" pos="0 0 0.03"/>
      </body>
      <body name="b" pos="0 0 0.005">
        <joint name="jb" type="slide" axis="0 1 0" range="0 0.06"/>
        <geom type="box" size="0.004 0.004 0.011" pos="0 0 0.011"/>
        <geom name="tip_b" type="ellipsoid" size="{" ".join(map(str, SEMI_AXES_M))}" pos="0 0 0.03" euler="0.4 0 0.5"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor joint="ja" ctrllimited="true" ctrlrange="-20 20"/>
    <motor joint="jb" ctrllimited="true" ctrlrange="-20 20"/>
  </actuator>
</mujoco>
"""


@pytest.fixture(scope="module")
def jaw_xml(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("ellipsoid") / "jaw.xml"
    path.write_text(JAW)
    return path


def _problem(jaw_xml: Path, tips=None) -> Problem:
    return Problem.from_dict({
        "object": {"shape": "sphere", "radius": 0.02, "mass": 0.05},
        "contact": {"model": "soft", "mu": 0.8, "torsion": 0.005},
        "gripper": {"mjcf": str(jaw_xml), "fingertips": tips or [{"geom": "tip_a"}, {"geom": "tip_b"}]},
        "solve": {"contacts": 2},
    })  # fmt: skip


def test_the_closed_form_is_the_surface_point_whose_normal_opposes_the_contact_s():
    """Against the grid point of largest ``-n . x`` (the support point in ``-n``), to the grid's resolution."""
    rng = np.random.default_rng(2)
    u, v = np.meshgrid(np.linspace(0, np.pi, 801), np.linspace(0, 2 * np.pi, 1601), indexing="ij")
    unit = np.stack([np.sin(u) * np.cos(v), np.sin(u) * np.sin(v), np.cos(u)], axis=-1).reshape(-1, 3)
    n_sx, R_sx = ca.SX.sym("n", 3), ca.SX.sym("R", 3, 3)
    for _ in range(5):
        A = rng.uniform(0.003, 0.02, 3)
        R = rotation_rpy(rng.uniform(-np.pi, np.pi, 3))
        n = rng.normal(size=3)
        n /= np.linalg.norm(n)
        surface = (unit * A) @ R.T  # about the centre
        brute = surface[int(np.argmax(surface @ -n))]
        offset = ellipsoid_offset(R, A, n)
        assert np.linalg.norm(-offset - brute) < 2e-2 * A.max()  # the grid's spacing: about 0.4 deg
        local = R.T @ -offset / A
        assert np.linalg.norm(local) == pytest.approx(1.0, abs=1e-12)  # on the surface
        normal = R @ (local / A)
        assert normal / np.linalg.norm(normal) @ -n == pytest.approx(1.0, abs=1e-12)  # its normal is -n there
        f = ca.Function("off", [R_sx, n_sx], [ellipsoid_offset_sx(R_sx, A, n_sx)])
        np.testing.assert_allclose(np.asarray(f(R, n)).ravel(), offset, atol=1e-15)


def test_an_ellipsoid_tip_is_parsed_and_bad_ones_are_named(jaw_xml):
    g = Gripper.from_spec(_problem(jaw_xml).gripper)
    tip = g.fingertips[1]
    assert tip.kind == "ellipsoid" and tip.radii_m == SEMI_AXES_M and tip.link == "b"
    assert g.ellipsoid_tips == [1] and g.tip_extents_m[1] == pytest.approx(max(SEMI_AXES_M))
    m = mujoco.MjModel.from_xml_path(str(jaw_xml))
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    g.pin_forward(np.zeros(g.nq))  # the tip frame's axes are the geom's (the palm at the world's origin)
    np.testing.assert_allclose(g.data.oMf[g.tip_ids[1]].rotation, d.geom("tip_b").xmat.reshape(3, 3), atol=1e-12)
    again = FingertipSpec.parse("t", tip.to_value())
    assert again == tip
    for bad, field in (
        ({"link": "b", "radii": [0.01, 0.01]}, "t.radii"),
        ({"link": "b", "rpy": [0, 0, 0]}, "t.radii"),
        ({"link": "b", "radii": [0.01, 0.01, 0.01], "radius": 0.01}, "t.radius"),
        ({"link": "b", "radii": [0.01, 0.0, 0.01]}, "t.radii[1]"),
        ({"link": "b", "radii": [0.01, 0.01, 0.01], "rpy": [0, 9, 0]}, "t.rpy[1]"),
    ):
        with pytest.raises(ProblemError) as err:
            FingertipSpec.parse("t", bad)
        assert err.value.field == field, err.value
    with pytest.raises(GripperError, match="a geom tip is a sphere, capsule or ellipsoid"):
        Gripper.from_spec(_problem(jaw_xml, [{"geom": "tip_a"}, {"geom": "nope"}]).gripper)


def test_an_ellipsoid_geom_tip_grasps_verified_on_its_surface_and_held_in_mujoco(jaw_xml):
    """The contact lies on the ellipsoid where its normal is ``-n``, off the normal line through its centre; the
    file verifies, and with that contact slid along the surface it is refused."""
    from graspopt.sim import simulate

    solver = GraspSolver()
    res = solver.solve(_problem(jaw_xml))
    assert res.status == "success", res.message
    g, post, c = solver.gripper(res.problem.gripper), res.postures[0], res.contacts
    T, i = post.base_transform, 1
    k = post.assignment[i]
    g.pin_forward(post.q)
    M = g.data.oMf[g.tip_ids[i]]
    R, centre = T[:3, :3] @ M.rotation, T[:3, :3] @ M.translation + T[:3, 3]
    p, n = c.points_m[k], c.normals[k]
    local = R.T @ (p - centre) / np.asarray(SEMI_AXES_M)
    assert np.linalg.norm(local) == pytest.approx(1.0, abs=1e-5)
    normal = R @ (local / np.asarray(SEMI_AXES_M))
    assert normal / np.linalg.norm(normal) @ -n > np.cos(1e-3)
    off_line = np.linalg.norm(np.cross(centre - p, n))
    assert off_line > 1e-3  # the ellipsoid touches 1 mm or more beside its centre's normal line
    assert GraspResult.from_json(res.to_dict()).status == "success"
    assert simulate(res, gripper=g).held
    data = res.to_dict()
    data["problem"]["gripper"]["fingertips"] = [
        {"geom": "tip_a"},
        {"link": "b", "point": [0, 0, 0.03], "radii": list(SEMI_AXES_M)},
    ]  # fmt: skip  (not turned)
    with pytest.raises(ResultRefused, match=r"postures\[0\]\.fingertip_error"):
        GraspResult.from_json(data)
