"""An MJCF hand simulated in its own MuJoCo model: its geoms, joints, actuators, tendons and equalities.

graspopt's own scene (:mod:`graspopt.sim.scene`) rebuilds a hand from the model it
planned with. An MJCF hand has a MuJoCo model of its own, and this scene uses it:
MuJoCo reads the hand's file, the subtree of its ``root_link`` is attached to the
world at the returned base pose (the root's own joints, and the actuators,
tendons, equalities and sensors that reach outside the subtree, left out), and the
object is the scene's (:func:`~graspopt.sim.scene.add_object`, its contact
patches, the problem's friction). The hand's geoms collide with the object only.

Its actuators hold the plan's torques at the posture (:func:`own_controls`): the
actuator forces ``F`` of least norm whose generalised forces, through the hand's
couplings, are graspopt's coordinate torques ``tau`` (the springs' included), and
each actuator's control the one that gives its force at rest
(``gain ctrl + bias(length)``: a position servo's setpoint ``length + F / kp``,
``q + tau / kp`` for a servo of its own on a joint; a motor's ``F / gain``). The
controls are constant over a trial, from its first step (the position model's
way: a hand's own servos may lag a ramped squeeze behind the load): the servos'
own stiffness and damping resist what moves the object. A joint's limit margin
in the file is dropped (a joint planned at its limit stays there). Actuators with
activation dynamics that do not settle to their control (an integrator) or gains
other than fixed are refused.
"""

from __future__ import annotations

import contextlib
import logging
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import SimulationError
from ..hands.gripper import Gripper
from ..hands.mjcf import subtree
from ..model.contact import ContactModel
from ..objects.shapes import Shape
from .scene import (
    SimOptions,
    SimScene,
    add_object,
    contact_parameters,
    hand_against_object,
    mujoco_module,
    new_spec,
    overlap_notes,
    patch_filters,
    patch_vertices,
    posed_data,
    quat_wxyz,
)

FloatArray = NDArray[np.float64]

__all__ = ["OWN", "PREFIX", "build_own_scene", "own_controls"]

log = logging.getLogger(__name__)

#: the actuation of a scene in the hand's own model (its controls: :func:`own_controls`)
OWN = "own"
#: the hand's elements' names in the scene
PREFIX = "hand/"
#: a geom of a fingertip's link this near its contact patch touches it [m]
TOUCH_M = 1e-3


def build_own_scene(
    gripper: Gripper,
    shape: Shape,
    contact: ContactModel,
    base_T: FloatArray,
    q: FloatArray,
    options: SimOptions | None = None,
    contacts_m: FloatArray | None = None,
    normals: FloatArray | None = None,
) -> SimScene:
    """The scene of one posture with the hand's own MuJoCo model (module docstring); ``base_T``: ``object_T_base``.

    Raises:
        SimulationError: not an MJCF hand, MuJoCo missing, or the scene does not compile.
    """
    mj, options = mujoco_module(), options or SimOptions()
    if gripper.mjcf_source is None:
        raise SimulationError("simulation: the hand's own model is an MJCF hand's; this hand is a URDF", what="model")
    hand = mj.MjSpec.from_file(str(gripper.mjcf_source))
    left_out = _prune(mj, hand, gripper.root_link)
    spec = new_spec(mj, options, implicit=True)
    T = np.asarray(base_T, float)
    frame = spec.worldbody.add_frame(pos=T[:3, 3].tolist(), quat=quat_wxyz(T[:3, :3]))
    root = hand.body(gripper.root_link)
    root.pos, root.quat = [0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]  # the root's frame is the hand's base
    root.alt.type = mj.mjtOrientation.mjORIENTATION_QUAT  # an euler, axisangle, xyaxes or zaxis would win over quat
    _take_settings(hand, spec)
    frame.attach_body(root, PREFIX, "")
    patches = patch_vertices(shape, contacts_m, normals)
    notes = add_object(mj, spec, shape, options, patches)
    try:
        model = spec.compile()
    except ValueError as exc:
        raise SimulationError(f"simulation: MuJoCo cannot compile the hand's own scene ({exc})", what="scene") from None
    object_body = model.body("object").id
    object_geoms = [g for g in range(model.ngeom) if model.geom_bodyid[g] == object_body]
    hand_against_object(model, [g for g in range(model.ngeom) if model.geom_bodyid[g] != object_body])
    model.jnt_margin[:] = 0.0  # a joint planned at its limit is there (a file's margin would push it back)
    contact_parameters(model, contact, options, object_geoms)
    scene = _scene(mj, model, gripper, q, object_body)
    if contacts_m is not None and any(model.geom(g).name.startswith("patch_") for g in object_geoms):
        patch_filters(model, object_geoms, _touching(mj, scene, object_geoms))
    what = f"the hand's own MuJoCo model ({gripper.mjcf_source.name}: {model.nu} actuators, {model.ntendon} tendons, "
    notes = [f"{what}{model.neq} equalities){left_out}", *notes]
    scene.notes = overlap_notes(model, scene.data, object_body, notes)
    return scene


def _take_settings(hand: Any, spec: Any) -> None:
    """The scene's options and sizes in the hand's spec: the scene keeps its own, and attaching then warns of none.

    (MuJoCo writes each attach conflict to ``MUJOCO_LOG.TXT`` in the working folder.)
    """
    for name in (a for a in dir(spec.option) if not a.startswith("_")):
        with contextlib.suppress(AttributeError, TypeError):  # read-only fields and methods
            setattr(hand.option, name, getattr(spec.option, name))
    for name in (a for a in dir(spec) if a.startswith(("nuser_", "njmax", "nconmax", "nstack", "memory"))):
        with contextlib.suppress(AttributeError, TypeError):
            setattr(hand, name, getattr(spec, name))


def _prune(mj: Any, hand: Any, root: str) -> str:
    """Leave out of ``hand`` the root's own joints and what reaches outside the root's subtree; a note on them."""
    m = hand.compile()
    bodies = set(subtree(m, m.body(root).id))
    joints = {j for j in range(m.njnt) if m.jnt_bodyid[j] in bodies and m.jnt_bodyid[j] != m.body(root).id}
    sites = {s for s in range(m.nsite) if m.site_bodyid[s] in bodies}
    tendons = {t for t in range(m.ntendon) if _tendon_inside(mj, m, t, joints, sites, bodies)}
    gone = [f"joint {m.joint(j).name}" for j in range(m.njnt) if m.jnt_bodyid[j] == m.body(root).id]
    for j in list(hand.body(root).joints):
        hand.delete(j)
    drop = [a for a in range(m.nu) if not _actuator_inside(mj, m, a, joints, tendons, sites)]
    gone += [f"actuator {m.actuator(a).name or a}" for a in drop]
    for a in sorted(drop, reverse=True):
        hand.delete(hand.actuators[a])
    for e in sorted((e for e in range(m.neq) if not _equality_inside(mj, m, e, joints, bodies, tendons)), reverse=True):
        gone.append(f"equality {m.equality(e).name or e}")
        hand.delete(hand.equalities[e])
    for t in sorted(set(range(m.ntendon)) - tendons, reverse=True):
        hand.delete(hand.tendons[t])
    for sensor in list(hand.sensors):
        hand.delete(sensor)
    for exclude in list(hand.excludes):
        hand.delete(exclude)
    for pair in list(hand.pairs):
        hand.delete(pair)
    return f"; left out, outside the hand below {root}: {', '.join(gone)}" if gone else ""


def _tendon_inside(mj: Any, m: Any, t: int, joints: set[int], sites: set[int], bodies: set[int]) -> bool:
    W = mj.mjtWrap
    for w in range(int(m.tendon_adr[t]), int(m.tendon_adr[t]) + int(m.tendon_num[t])):
        kind, obj = int(m.wrap_type[w]), int(m.wrap_objid[w])
        if kind == int(W.mjWRAP_JOINT) and obj not in joints:
            return False
        if kind == int(W.mjWRAP_SITE) and obj not in sites:
            return False
        if kind in (int(W.mjWRAP_SPHERE), int(W.mjWRAP_CYLINDER)) and int(m.geom_bodyid[obj]) not in bodies:
            return False
    return True


def _actuator_inside(mj: Any, m: Any, a: int, joints: set[int], tendons: set[int], sites: set[int]) -> bool:
    kind, obj = int(m.actuator_trntype[a]), int(m.actuator_trnid[a, 0])
    T = mj.mjtTrn
    if kind in (int(T.mjTRN_JOINT), int(T.mjTRN_JOINTINPARENT)):
        return obj in joints
    if kind == int(T.mjTRN_TENDON):
        return obj in tendons
    return kind == int(T.mjTRN_SITE) and obj in sites


def _equality_inside(mj: Any, m: Any, e: int, joints: set[int], bodies: set[int], tendons: set[int]) -> bool:
    kind, a, b = int(m.eq_type[e]), int(m.eq_obj1id[e]), int(m.eq_obj2id[e])
    E = mj.mjtEq
    if kind == int(E.mjEQ_JOINT):
        return a in joints and (b < 0 or b in joints)
    if kind == int(E.mjEQ_TENDON):
        return a in tendons and (b < 0 or b in tendons)
    if kind in (int(E.mjEQ_CONNECT), int(E.mjEQ_WELD)):
        return a in bodies and (b in bodies or b == 0)
    return False


def _scene(mj: Any, model: Any, gripper: Gripper, q: FloatArray, object_body: int) -> SimScene:
    """The compiled scene at the posture, with its addresses (every actuator the hand's own)."""
    data, obj_adr, joint_qpos, joint_dof = posed_data(mj, model, gripper, q, PREFIX)
    hand = [b for b in range(model.nbody) if model.body(b).name.startswith(PREFIX)]
    tips = [_tip_body(model, gripper, fid) for fid in gripper.tip_ids]
    return SimScene(
        model, data, joint_qpos, joint_dof, np.arange(model.nu, dtype=np.int64), object_body, obj_adr, hand, tips,
        data.qpos.copy(), [], OWN,
    )  # fmt: skip


def _tip_body(model: Any, gripper: Gripper, fid: int) -> int:
    """The scene's body that carries fingertip frame ``fid``: the body of the joint that moves it.

    Its geoms may sit on bodies welded to it (children without joints, which Pinocchio merges into its link):
    :func:`_touching` and the trials' tip forces take every body whose ``body_weldid`` is this one.
    """
    joint = gripper.model.names[gripper.model.frames[fid].parentJoint]
    return int(model.body_weldid[model.jnt_bodyid[model.joint(PREFIX + joint).id]])


def _touching(mj: Any, scene: SimScene, object_geoms: list[int]) -> list[list[int]]:
    """Per fingertip, its link's geoms within :data:`TOUCH_M` of its contact patch (else the nearest one)."""
    m, d = scene.model, scene.data
    out = []
    for i, body in enumerate(scene.tip_bodies):
        patch = next(g for g in object_geoms if m.geom(g).name == f"patch_{i}")
        own = [
            g
            for g in range(m.ngeom)
            if m.body_weldid[m.geom_bodyid[g]] == body and (m.geom_contype[g] or m.geom_conaffinity[g])
        ]
        gaps = {g: float(mj.mj_geomDistance(m, d, g, patch, 0.05, None)) for g in own}
        near = [g for g, gap in gaps.items() if gap <= TOUCH_M]
        out.append(near or ([min(gaps, key=lambda g: gaps[g])] if gaps else []))
    return out


def own_controls(scene: SimScene, gripper: Gripper, tau_Nm: FloatArray) -> tuple[FloatArray, list[str]]:
    """The hand's own actuators' controls that hold the coordinate torques ``tau_Nm`` at the scene's posture.

    Returns:
        ``(ctrl (nu,), notes)``: the notes name controls clipped to their range and forces beyond theirs.

    Raises:
        SimulationError: an actuator this cannot set (not a fixed gain, activation that does not settle to its
            control), or torques the actuators cannot deliver through the couplings.
    """
    mj, m, d = mujoco_module(), scene.model, scene.data
    mj.mj_resetData(m, d)
    d.qpos[:] = scene.initial_qpos
    mj.mj_forward(m, d)
    moment = np.zeros((m.nu, m.nv))
    for a in range(m.nu):
        adr, nnz = int(d.moment_rowadr[a]), int(d.moment_rownnz[a])
        moment[a, d.moment_colind[adr : adr + nnz]] = d.actuator_moment[adr : adr + nnz]
    dofs = [int(m.joint(PREFIX + name).dofadr[0]) for name in gripper.model_joint_names]
    A = gripper.joint_map[0].T @ moment[:, dofs].T  # coordinate torque per unit actuator force
    tau = np.asarray(tau_Nm, float)
    force = np.linalg.lstsq(A, tau, rcond=None)[0]
    gap = float(np.abs(A @ force - tau).max(initial=0.0))
    if gap > 1e-6 * max(1.0, float(np.abs(tau).max(initial=0.0))):
        raise SimulationError(
            f"simulation: the hand's own actuators cannot deliver the planned torques ({gap:.3g} N m short)",
            what="actuators",
        )
    return _controls(mj, m, d, force)


def _controls(mj: Any, m: Any, d: Any, force: FloatArray) -> tuple[FloatArray, list[str]]:
    """Each actuator's control for its force at rest (``gain ctrl + b0 + b1 length``), clipped to its range."""
    ctrl, notes = np.zeros(m.nu), []
    for a in range(m.nu):
        name = m.actuator(a).name or str(a)
        if int(m.actuator_gaintype[a]) != int(mj.mjtGain.mjGAIN_FIXED) or int(m.actuator_dyntype[a]) not in (
            int(mj.mjtDyn.mjDYN_NONE), int(mj.mjtDyn.mjDYN_FILTER), int(mj.mjtDyn.mjDYN_FILTEREXACT),
        ):  # fmt: skip
            raise SimulationError(
                f"simulation: actuator {name}: only fixed gains and filters are set", what="actuators"
            )
        lo, hi = m.actuator_forcerange[a]
        if m.actuator_forcelimited[a] and not lo - 1e-9 <= force[a] <= hi + 1e-9:
            notes.append(f"actuator {name} needs {force[a]:.4g}, beyond its force range [{lo:.4g}, {hi:.4g}]")
        bias = 0.0
        if int(m.actuator_biastype[a]) == int(mj.mjtBias.mjBIAS_AFFINE):
            bias = float(m.actuator_biasprm[a, 0] + m.actuator_biasprm[a, 1] * d.actuator_length[a])
        ctrl[a] = (force[a] - bias) / float(m.actuator_gainprm[a, 0])
        lo, hi = m.actuator_ctrlrange[a]
        if m.actuator_ctrllimited[a] and not lo - 1e-9 <= ctrl[a] <= hi + 1e-9:
            notes.append(f"actuator {name}'s control {ctrl[a]:.4g} clipped to [{lo:.4g}, {hi:.4g}]")
            ctrl[a] = float(np.clip(ctrl[a], lo, hi))
    return ctrl, notes
