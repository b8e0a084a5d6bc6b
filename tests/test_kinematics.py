"""The CasADi kinematics against Pinocchio at random configurations (positions, rotations, Jacobians, torques)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from conftest import PAPER_TIPS, PAPER_URDF

from graspopt.hands.kinematics import zyx_pose
from graspopt.rotations import pose_from_zyx

URDF, TIPS = PAPER_URDF, PAPER_TIPS


def test_symbolic_kinematics_match_pinocchio_at_random_configurations(gripper, rng):
    ff = pin.buildModelFromUrdf(str(URDF), pin.JointModelFreeFlyer())
    fd = ff.createData()
    for _ in range(150):
        base = np.concatenate([rng.uniform(-0.2, 0.2, 3), rng.uniform(-np.pi, np.pi, 3)])
        q = rng.uniform(gripper.lower, gripper.upper)
        T = pose_from_zyx(base[:3], base[3:])
        qff = np.concatenate([T[:3, 3], pin.Quaternion(T[:3, :3]).coeffs(), q])
        pin.computeJointJacobians(ff, fd, qff)
        pin.framesForwardKinematics(ff, fd, qff)
        P = np.asarray(gripper.kinematics.fk_tips(T, q))
        J = np.asarray(gripper.kinematics.jacobians(T, q))
        R = np.asarray(gripper.kinematics.tip_rotations(T, q))
        W = rng.standard_normal((6, 2))
        tau = np.asarray(gripper.kinematics.torques(T, q, W)).ravel()
        tau_ref = np.zeros(6)
        for i, name in enumerate(TIPS):
            fid = ff.getFrameId(name)
            np.testing.assert_allclose(P[:, i], fd.oMf[fid].translation, atol=1e-12)
            np.testing.assert_allclose(R[:, 3 * i : 3 * i + 3], fd.oMf[fid].rotation, atol=1e-12)
            Jref = pin.getFrameJacobian(ff, fd, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[:, 6:]
            np.testing.assert_allclose(J[:, 6 * i : 6 * i + 6], Jref, atol=1e-12)
            tau_ref += Jref.T @ W[:, i]
        np.testing.assert_allclose(tau, tau_ref, atol=1e-12)


def test_collision_samples_move_with_their_links(gripper, rng):
    base = np.array([0.01, -0.02, 0.03, 0.3, -0.2, 0.1])
    q = rng.uniform(gripper.lower, gripper.upper)
    S = np.asarray(gripper.kinematics.sample_points(pose_from_zyx(base[:3], base[3:]), q)).T
    T = pose_from_zyx(base[:3], base[3:])
    data = gripper.model.createData()
    pin.forwardKinematics(gripper.model, data, q)
    for s, p in zip(gripper.samples, S, strict=True):
        ref = T[:3, :3] @ data.oMi[s.joint].act(s.point_m) + T[:3, 3]
        np.testing.assert_allclose(p, ref, atol=1e-12)


def test_casadi_zyx_pose_matches_scipy(rng):
    import casadi as ca

    b = ca.SX.sym("b", 6)
    f = ca.Function("T", [b], [zyx_pose(b)])
    for _ in range(50):
        base = np.concatenate([rng.uniform(-1, 1, 3), rng.uniform(-3, 3, 3)])
        np.testing.assert_allclose(np.asarray(f(base)), pose_from_zyx(base[:3], base[3:]), atol=1e-12)
