"""An MJCF hand simulated in its own MuJoCo model (graspopt.sim.own_model).

The Shadow hand of gymnasium-robotics grasps a 50 mm sphere with three fingertips; in the hand's own model (its
geoms, actuators, coupling tendons), its own position servos' controls hold the planned torques: at the returned
state MuJoCo's ``qfrc_actuator`` through the couplings is graspopt's coordinate torques, and the grasp holds the
task's load. A URDF hand has no model of its own to simulate.
"""

from __future__ import annotations

import numpy as np
import pytest

from graspopt import Problem
from graspopt.errors import SimulationError
from graspopt.model.presets import gymnasium_robotics_assets

mujoco = pytest.importorskip("mujoco")

from graspopt.sim import simulate  # noqa: E402
from graspopt.sim.own_model import PREFIX, build_own_scene, own_controls  # noqa: E402

needs_gym = pytest.mark.skipif(gymnasium_robotics_assets() is None, reason="graspopt[mjcf-hands]")


@pytest.fixture(scope="module")
def shadow(solved_once):
    problem = Problem.from_dict({
        "object": {"shape": "sphere", "radius": 0.025, "mass": 0.1},
        "contact": {"model": "soft", "mu": 0.8, "torsion": 0.005},
        "gripper": {"preset": "shadow_right", "fingers": ["th", "ff", "mf"]},
        "solve": {"contacts": 3},
    })  # fmt: skip
    res = solved_once(problem)
    assert res.status == "success", res.message
    return res, solved_once.solver.gripper(res.problem.gripper)


@needs_gym
def test_the_hand_s_own_servos_hold_the_planned_torques_and_the_grasp(shadow):
    res, g = shadow
    post, c = res.postures[0], res.contacts
    order = list(post.assignment)
    scene = build_own_scene(g, res.problem.object, res.problem.contact, post.base_transform, post.q,
                            contacts_m=c.points_m[order], normals=c.normals[order])  # fmt: skip
    m, d = scene.model, scene.data
    assert m.nu == 18 and "robot0:A_WRJ0" not in [m.actuator(a).name.removeprefix(PREFIX) for a in range(m.nu)]
    ctrl, notes = own_controls(scene, g, post.tau_Nm)
    assert notes == []  # every control within its range, every force within its own
    mujoco.mj_resetData(m, d)
    d.qpos[:] = scene.initial_qpos
    d.ctrl[:] = ctrl
    mujoco.mj_forward(m, d)
    full = g.full_model
    dofs = [int(m.joint(PREFIX + full.names[j]).dofadr[0]) for j in range(1, full.njoints)]
    rows = [full.joints[j].idx_q for j in range(1, full.njoints)]
    np.testing.assert_allclose(g.mimic_matrix[rows].T @ d.qfrc_actuator[dofs], post.tau_Nm, atol=1e-9)
    # a servo of its own on a joint: its setpoint is q + tau / kp (the hand's kp)
    for a in range(m.nu):
        name = m.joint(int(m.actuator_trnid[a, 0])).name.removeprefix(PREFIX) if m.actuator_trntype[a] == 0 else ""
        if name in g.joint_names and m.actuator_biastype[a]:
            j, kp = g.joint_names.index(name), -float(m.actuator_biasprm[a, 1])
            assert ctrl[a] == pytest.approx(post.q[j] + post.tau_Nm[j] / kp, abs=1e-9)
    report = simulate(res, gripper=g)  # an MJCF hand: its own model by default
    assert report.actuation == "own" and report.held, [t.to_dict()["max_displacement"] for t in report.trials]
    assert simulate(res, gripper=g, own_model=False).actuation == "torque"  # graspopt's scene of it
    assert report.notes[0].startswith("the hand's own MuJoCo model (reach.xml: 18 actuators")
    assert report.to_dict()["actuation"] == "own"


def test_a_urdf_hand_has_no_own_model(case_results):
    res, _, _ = case_results["case2_weight_only"]
    with pytest.raises(SimulationError, match="the hand's own model is an MJCF hand's"):
        simulate(res, own_model=True)


def test_the_own_scene_places_a_turned_root_and_finds_tips_on_welded_bodies(tmp_path):
    """The root's euler is dropped with its pose (the hand sits at the base pose: every site where Pinocchio puts
    it); a fingertip geom on a jointless child body is its link's (its patch's and its forces' body); the hand's
    own contact priority and margin do not mix into the problem's friction."""
    import pinocchio as pin
    from test_mjcf import HAND

    from graspopt.hands.gripper import Gripper
    from graspopt.rotations import rotation_rpy

    xml = HAND.replace('<geom type="sphere" size="0.006" pos="0 0 0.02"/>',
                       '<body name="a_pad" pos="0 0 0.02"><geom name="pad" type="sphere" size="0.006" priority="2" '
                       'friction="3 0.1 0.01" margin="0.002"/></body>')  # fmt: skip
    path = tmp_path / "hand.xml"
    path.write_text(xml)
    problem = Problem.from_dict({"object": {"shape": "sphere", "radius": 0.02, "mass": 0.1},
                                 "gripper": {"mjcf": str(path), "fingertips": ["a_end", "b_end"]}})  # fmt: skip
    g = Gripper.from_spec(problem.gripper)
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = rotation_rpy(np.array([0.2, -0.4, 0.7])), [0.05, -0.03, 0.08]
    q = (g.lower + g.upper) / 2
    scene = build_own_scene(g, problem.object, problem.contact, T, q)
    m, d = scene.model, scene.data
    pin.framesForwardKinematics(g.full_model, g.full_data, g.model_q(q))
    for s in ("a_end", "b_end"):
        oMf = g.full_data.oMf[g.full_model.getFrameId(s)]
        np.testing.assert_allclose(d.site_xpos[m.site(PREFIX + s).id], T[:3, :3] @ oMf.translation + T[:3, 3],
                                   atol=1e-12)  # fmt: skip
    pad = m.geom(PREFIX + "pad").id
    assert m.body_weldid[m.geom_bodyid[pad]] == scene.tip_bodies[0]
    assert (m.geom_priority[pad], m.geom_margin[pad]) == (0, 0.0)
    # the object pressed onto the pad: its contact is fingertip a's, with the problem's friction
    d.qpos[scene.object_qpos : scene.object_qpos + 3] = d.geom_xpos[pad] + [0.0, 0.0, 0.0259]
    mujoco.mj_forward(m, d)
    mine = [d.contact[k] for k in range(d.ncon) if pad in (d.contact[k].geom1, d.contact[k].geom2)]
    assert mine and all(c.friction[0] == pytest.approx(problem.contact.mu) for c in mine)
