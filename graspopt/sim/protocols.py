"""Does the grasp hold? The returned torques, a weak posture servo, the load, in MuJoCo.

**Actuation.** Each actuated joint's motor commands the returned torque
``tau_j`` (``tau = J^T F`` at the contacts) plus a posture-holding PD,
``kp (q0 - q) - kd qdot``, capped on every joint at :data:`ServoOptions.share`
(a quarter) of the largest returned torque ``max_k |tau_k|``, so that the servo
cannot carry the load by itself (halved torques must fall); ``kp`` saturates the cap at
:data:`ServoOptions.saturation_rad` of error, ``kd = kp * damping_s``; the total
is clipped to the joint's effort. The hand's own weight is not simulated (the
scene has no gravity: its hand controller would compensate it).

**Loads.** The object's weight ``m g`` and the task's force and moment act at
its centre of mass (``xfrc_applied``), in the object frame; load and
feedforward torques ramp up together over ``ramp_s`` (the planned forces
balance the full load only). Protocols:

* ``task``: the task's own load for ``duration_s``;
* ``shake``: as BODex's benchmark, the weight along each of ``+-x, +-y,
  +-z`` in turn (one trial each from the returned state), with the returned
  torques.

A trial **holds** when the object's centre of mass moves less than
:data:`HOLD_DISPLACEMENT_M` (5 mm) and it turns less than
:data:`HOLD_ROTATION_DEG` (5 deg) at every step. Reported: the largest
displacement and rotation, the trace, and per fingertip the contact force
the simulation settles on (mean over the last 0.1 s) next to the planned one,
and how far its contact point settled from the planned one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .scene import SimScene, mujoco_module

FloatArray = NDArray[np.float64]

__all__ = ["HOLD_DISPLACEMENT_M", "HOLD_ROTATION_DEG", "Load", "ServoOptions", "Trial", "run_trial", "shake_loads"]

#: a trial holds when the object moves less than this [m] ...
HOLD_DISPLACEMENT_M = 5e-3
#: ... and turns less than this [deg]
HOLD_ROTATION_DEG = 5.0


@dataclass(frozen=True)
class ServoOptions:
    """The posture-holding PD (module docstring).

    Attributes:
        share: the servo's cap on every joint, as a share of the largest planned torque.
        saturation_rad: joint error [rad] (or [m]) at which the servo reaches its cap.
        damping_s: ``kd / kp`` [s].
        torque_scale: multiplies the returned torques (0.5: halved; a test that the torques carry the load).
    """

    share: float = 0.25
    saturation_rad: float = 0.02
    damping_s: float = 0.01
    torque_scale: float = 1.0


@dataclass(frozen=True)
class Load:
    """A load on the object at its centre of mass, object frame: ``[F; M]`` [N, N m], and its name."""

    name: str
    wrench: FloatArray


@dataclass
class Trial:
    """One simulated load: whether it held and how the object moved.

    Attributes:
        name: the load's name (``task``, ``shake +x`` ...).
        held: moved less than 5 mm and 5 deg throughout.
        max_displacement_m: the largest displacement of the centre of mass [m].
        max_rotation_deg: the largest rotation [deg].
        times_s: the trace's times [s].
        displacement_m: the displacement at those times [m].
        sim_forces_N: per fingertip, the force it applies on the object at the end (mean of the last 0.1 s).
        contact_offsets_m: per fingertip, how far its contact settled from the planned point (nan: no contact).
        poses: (len(times_s), 7) the object body's pose at those times, ``[x, y, z, qw, qx, qy, qz]`` (object frame).
    """

    name: str
    held: bool
    max_displacement_m: float
    max_rotation_deg: float
    times_s: FloatArray
    displacement_m: FloatArray
    sim_forces_N: FloatArray
    contact_offsets_m: FloatArray = field(default_factory=lambda: np.zeros(0))
    poses: FloatArray = field(default_factory=lambda: np.zeros((0, 7)))

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "held": self.held,
            "max_displacement": self.max_displacement_m,
            "max_rotation_deg": self.max_rotation_deg,
            "sim_forces": self.sim_forces_N.tolist(),
            "contact_offsets": [None if not math.isfinite(x) else x for x in self.contact_offsets_m.tolist()],
            "trace": {"t": self.times_s.tolist(), "displacement": self.displacement_m.tolist()},
        }


def shake_loads(weight_N: float) -> list[Load]:
    """The weight along each of ``+-x, +-y, +-z`` in turn (BODex's protocol)."""
    out = []
    for k, axis in enumerate("xyz"):
        for sign, s in ((1.0, "+"), (-1.0, "-")):
            w = np.zeros(6)
            w[k] = sign * weight_N
            out.append(Load(f"shake {s}{axis}", w))
    return out


def _rotation_deg(q0: FloatArray, q: FloatArray) -> float:
    """The angle between two unit quaternions (w, x, y, z) [deg]."""
    return math.degrees(2.0 * math.acos(min(1.0, abs(float(np.dot(q0, q))))))


def _tip_forces(mj: Any, scene: SimScene) -> tuple[FloatArray, FloatArray]:
    """Per fingertip: the force its link applies on the object (world) and its force-weighted contact point."""
    m, d = scene.model, scene.data
    n = len(scene.tip_bodies)
    forces, moments, weights = np.zeros((n, 3)), np.zeros((n, 3)), np.zeros(n)
    local = np.zeros(6)
    for k in range(d.ncon):
        c = d.contact[k]
        b1, b2 = int(m.geom_bodyid[c.geom1]), int(m.geom_bodyid[c.geom2])
        hand = b1 if b2 == scene.object_body else b2 if b1 == scene.object_body else -1
        if hand not in scene.tip_bodies:
            continue
        i = scene.tip_bodies.index(hand)
        mj.mj_contactForce(m, d, k, local)
        f = np.asarray(c.frame, float).reshape(3, 3).T @ local[:3]  # geom1 on geom2, world
        forces[i] += f if b2 == scene.object_body else -f
        w = max(float(local[0]), 0.0)
        moments[i] += w * np.asarray(c.pos, float)
        weights[i] += w
    points = np.full((n, 3), np.nan)
    ok = weights > 0
    points[ok] = moments[ok] / weights[ok, None]
    return forces, points


@dataclass
class _Servo:
    """The per-joint feedforward torques, PD gains and caps (module docstring)."""

    tau: FloatArray
    kp: FloatArray
    kd: FloatArray
    cap: FloatArray
    effort: FloatArray

    @classmethod
    def of(cls, tau_Nm: FloatArray, effort_Nm: FloatArray, options: ServoOptions) -> _Servo:
        tau = np.asarray(tau_Nm, float) * options.torque_scale
        cap = np.full(len(tau), options.share * float(np.abs(tau_Nm).max()))
        kp = cap / options.saturation_rad
        return cls(tau, kp, kp * options.damping_s, cap, np.asarray(effort_Nm, float))

    def command(self, s: float, q0: FloatArray, q: FloatArray, qd: FloatArray) -> FloatArray:
        pd = np.clip(self.kp * (q0 - q) - self.kd * qd, -self.cap, self.cap)
        return np.asarray(np.clip(s * self.tau + pd, -self.effort, self.effort))


def run_trial(
    scene: SimScene,
    load: Load,
    tau_Nm: FloatArray,
    effort_Nm: FloatArray,
    planned_points_m: FloatArray,
    servo: ServoOptions | None = None,
    duration_s: float = 1.0,
    ramp_s: float = 0.1,
) -> Trial:
    """Simulate one load from the scene's initial state (the scene's data is reset first)."""
    mj = mujoco_module()
    m, d = scene.model, scene.data
    mj.mj_resetData(m, d)
    d.qpos[:] = scene.initial_qpos
    mj.mj_forward(m, d)
    ctl = _Servo.of(tau_Nm, effort_Nm, servo or ServoOptions())
    q0 = d.qpos[scene.joint_qpos].copy()
    com0 = d.xipos[scene.object_body].copy()
    quat0 = d.xquat[scene.object_body].copy()
    steps = round(duration_s / m.opt.timestep)
    every = max(1, steps // 200)
    times, disp, poses = [], [], []
    worst_d, worst_r = 0.0, 0.0
    tail = max(1, round(0.1 / m.opt.timestep))
    f_sum = np.zeros((len(scene.tip_bodies), 3))
    p_sum, p_n = np.zeros((len(scene.tip_bodies), 3)), np.zeros(len(scene.tip_bodies))
    for k in range(steps):
        s = min(1.0, (k + 1) * m.opt.timestep / ramp_s)
        d.ctrl[scene.actuators] = ctl.command(s, q0, d.qpos[scene.joint_qpos], d.qvel[scene.joint_dof])
        d.xfrc_applied[scene.object_body] = s * np.asarray(load.wrench, float)
        mj.mj_step(m, d)
        dx = float(np.linalg.norm(d.xipos[scene.object_body] - com0))
        worst_d, worst_r = max(worst_d, dx), max(worst_r, _rotation_deg(quat0, d.xquat[scene.object_body]))
        if k % every == 0 or k == steps - 1:
            times.append((k + 1) * m.opt.timestep)
            disp.append(dx)
            poses.append(np.concatenate([d.xpos[scene.object_body], d.xquat[scene.object_body]]))
        if k >= steps - tail:
            f, p = _tip_forces(mj, scene)
            f_sum += f
            ok = np.isfinite(p[:, 0])
            p_sum[ok] += p[ok]
            p_n[ok] += 1
    points = np.where(p_n[:, None] > 0, p_sum / np.maximum(p_n, 1)[:, None], np.nan)
    offsets = np.linalg.norm(points - planned_points_m, axis=1)
    held = worst_d < HOLD_DISPLACEMENT_M and worst_r < HOLD_ROTATION_DEG
    trace = np.array(times), np.array(disp)
    return Trial(load.name, held, worst_d, worst_r, *trace, f_sum / tail, offsets, np.array(poses))
