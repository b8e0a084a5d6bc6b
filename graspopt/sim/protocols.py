"""Does the grasp hold? The hand's actuators, the load, in MuJoCo.

**Two actuation models** (the scene's, :mod:`graspopt.sim.scene`):

* *torque* (:class:`TorqueDrive`; a reactive hold, or a result without a hold):
  each actuated joint's motor commands the planned torque ``tau_j`` (``tau = J^T
  F`` at the contacts; per load for a reactive hold) fed forward, plus a
  posture-holding PD ``kp (q0 - q) - kd qdot``, capped on every joint at
  :data:`ServoOptions.share` (a quarter) of the largest planned torque ``max_k
  |tau_k|``, so that the servo cannot carry the load by itself (halved torques
  must fall); ``kp`` saturates the cap at :data:`ServoOptions.saturation_rad` of
  error, ``kd = kp * damping_s``; the total is clipped to the joint's effort.
* *position* (:class:`PositionDrive`; a passive hold, and the benchmark):
  MuJoCo position actuators, ``kp`` the joint stiffness, critically damped
  ``kv``, the force within ``+-effort``, the control the joint setpoints (the
  squeeze pose), constant; no feed-forward torque and no servo besides.

The hand's own weight is not simulated (the scene has no gravity: its hand
controller would compensate it).

**Loads.** A wrench ``[F; M]`` at the object's centre of mass
(``xfrc_applied``), in the object frame, ramping up over ``ramp_s`` (with the
feed-forward torques of the torque model: the planned forces balance the full
load only). The protocols (:mod:`graspopt.sim.simulate`) choose the loads;
each trial starts from the returned state.

A trial **holds** when the object's centre of mass moves less than
:data:`HOLD_DISPLACEMENT_M` (5 mm) and it turns less than
:data:`HOLD_ROTATION_DEG` (5 deg) at every step; the benchmark's bounds are
:data:`BENCHMARK_DISPLACEMENT_M` (5 cm) and :data:`BENCHMARK_ROTATION_DEG`
(15 deg) over :data:`BENCHMARK_DURATION_S` (2 s) (:data:`BENCHMARK`). Reported:
the largest displacement and rotation, the trace, and per fingertip the contact
force the simulation settles on (mean over the last 0.1 s) next to the planned
one, and how far its contact point settled from the planned one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import SimulationError
from .scene import SimScene, mujoco_module

FloatArray = NDArray[np.float64]

__all__ = [
    "BENCHMARK",
    "BENCHMARK_DISPLACEMENT_M",
    "BENCHMARK_DURATION_S",
    "BENCHMARK_ROTATION_DEG",
    "HOLD_DISPLACEMENT_M",
    "HOLD_ROTATION_DEG",
    "Drive",
    "Load",
    "OwnDrive",
    "PositionDrive",
    "ServoOptions",
    "TorqueDrive",
    "Trial",
    "TrialOptions",
    "axis_loads",
    "run_trial",
    "shake_loads",
]

#: a trial holds when the object moves less than this [m] ...
HOLD_DISPLACEMENT_M = 5e-3
#: ... and turns less than this [deg]
HOLD_ROTATION_DEG = 5.0
#: the grasp-dataset benchmark (DexGraspBench, BODex): a trial fails when the object moves more than this [m] ...
BENCHMARK_DISPLACEMENT_M = 0.05
#: ... or turns more than this [deg] ...
BENCHMARK_ROTATION_DEG = 15.0
#: ... within this long under its force [s]
BENCHMARK_DURATION_S = 2.0


@dataclass(frozen=True)
class ServoOptions:
    """The torque model's posture-holding PD (module docstring).

    Attributes:
        share: the servo's cap on every joint, as a share of the largest planned torque.
        saturation_rad: joint error [rad] (or [m]) at which the servo reaches its cap.
        damping_s: ``kd / kp`` [s].
        torque_scale: multiplies the planned torques (0.5: halved; a test that the torques carry the load).
    """

    share: float = 0.25
    saturation_rad: float = 0.02
    damping_s: float = 0.01
    torque_scale: float = 1.0


@dataclass(frozen=True)
class TrialOptions:
    """How long a trial lasts and when it holds.

    Attributes:
        duration_s: the trial's length [s].
        ramp_s: the load (and the torque model's feed-forward torques) ramps up over this long [s].
        max_displacement_m: the trial holds while the centre of mass moves less than this [m] ...
        max_rotation_deg: ... and the object turns less than this [deg].
    """

    duration_s: float = 1.0
    ramp_s: float = 0.1
    max_displacement_m: float = HOLD_DISPLACEMENT_M
    max_rotation_deg: float = HOLD_ROTATION_DEG


#: the benchmark's trials: 2 s each, failed past 5 cm or 15 deg
BENCHMARK = TrialOptions(BENCHMARK_DURATION_S, 0.1, BENCHMARK_DISPLACEMENT_M, BENCHMARK_ROTATION_DEG)


@dataclass(frozen=True)
class Load:
    """A load on the object at its centre of mass, object frame: ``[F; M]`` [N, N m], and its name.

    Attributes:
        name: the trial's name (``task``, ``shake +x`` ...).
        wrench: (6,) ``[F; M]`` [N, N m].
        planned_forces_N: (N, 3) the forces the plan has the fingertips apply on the object under this load
            [N] (fingertip order), or None when the plan does not answer this load.
    """

    name: str
    wrench: FloatArray
    planned_forces_N: FloatArray | None = None


@dataclass
class Trial:
    """One simulated load: whether it held and how the object moved.

    Attributes:
        name: the load's name (``task``, ``shake +x`` ...).
        held: moved less than ``bound_displacement_m`` and ``bound_rotation_deg`` throughout.
        max_displacement_m: the largest displacement of the centre of mass [m].
        max_rotation_deg: the largest rotation [deg].
        times_s: the trace's times [s].
        displacement_m: the displacement at those times [m].
        sim_forces_N: per fingertip, the force it applies on the object at the end (mean of the last 0.1 s).
        contact_offsets_m: per fingertip, how far its contact settled from the planned point (nan: no contact).
        poses: (len(times_s), 7) the object body's pose at those times, ``[x, y, z, qw, qx, qy, qz]`` (object frame).
        planned_forces_N: (N, 3) the load's planned forces per fingertip [N] (empty: the plan does not answer
            this load; the report's ``planned_forces_N`` are the task's).
        bound_displacement_m: the displacement it had to stay under [m].
        bound_rotation_deg: the rotation it had to stay under [deg].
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
    planned_forces_N: FloatArray = field(default_factory=lambda: np.zeros((0, 3)))
    bound_displacement_m: float = HOLD_DISPLACEMENT_M
    bound_rotation_deg: float = HOLD_ROTATION_DEG

    def to_dict(self) -> dict[str, Any]:
        out = {
            "name": self.name,
            "held": self.held,
            "max_displacement": self.max_displacement_m,
            "max_rotation_deg": self.max_rotation_deg,
            "sim_forces": self.sim_forces_N.tolist(),
            "contact_offsets": [None if not math.isfinite(x) else x for x in self.contact_offsets_m.tolist()],
            "bounds": {"displacement": self.bound_displacement_m, "rotation_deg": self.bound_rotation_deg},
            "trace": {"t": self.times_s.tolist(), "displacement": self.displacement_m.tolist()},
        }
        if len(self.planned_forces_N):
            out["planned_forces"] = self.planned_forces_N.tolist()
        return out


def axis_loads(size_N: float, prefix: str) -> list[Load]:
    """A force of ``size_N`` [N] along each of ``+x, -x, +y, -y, +z, -z`` of the object frame in turn."""
    out = []
    for k, axis in enumerate("xyz"):
        for sign, s in ((1.0, "+"), (-1.0, "-")):
            w = np.zeros(6)
            w[k] = sign * size_N
            out.append(Load(f"{prefix} {s}{axis}", w))
    return out


def shake_loads(weight_N: float) -> list[Load]:
    """The weight along each of ``+-x, +-y, +-z`` in turn (BODex's protocol)."""
    return axis_loads(weight_N, "shake")


@dataclass
class TorqueDrive:
    """The torque model: feed-forward torques and the capped posture PD (module docstring).

    Attributes:
        tau: (nq,) the contacts' feed-forward torques at the full load [N m] ([N] prismatic), the springs' apart.
        kp: (nq,) the PD's stiffness [N m/rad].
        kd: (nq,) its damping [N m s/rad].
        cap: (nq,) the PD's cap [N m].
        effort: (nq,) the joints' effort limits [N m].
        springs: (nq,) the part of the planned torques that holds the hand's joint springs at the posture, fed
            in full from the start (the ramp and ``torque_scale`` act on the rest, the contacts'); None: none.
    """

    tau: FloatArray
    kp: FloatArray
    kd: FloatArray
    cap: FloatArray
    effort: FloatArray
    springs: FloatArray | None = None
    actuation = "torque"

    @classmethod
    def of(
        cls,
        tau_Nm: FloatArray,
        effort_Nm: FloatArray,
        options: ServoOptions | None = None,
        springs_Nm: FloatArray | None = None,
    ) -> TorqueDrive:
        """The drive feeding ``tau_Nm`` forward, its servo capped at a share of the contacts' ``max |tau|``.

        ``springs_Nm``: the part of ``tau_Nm`` that holds the joint springs (:attr:`springs`).
        """
        options = options or ServoOptions()
        springs = np.zeros(len(tau_Nm)) if springs_Nm is None else np.asarray(springs_Nm, float)
        tau = (np.asarray(tau_Nm, float) - springs) * options.torque_scale
        cap = np.full(len(tau), options.share * float(np.abs(np.asarray(tau_Nm, float) - springs).max()))
        kp = cap / options.saturation_rad
        return cls(tau, kp, kp * options.damping_s, cap, np.asarray(effort_Nm, float), springs)

    def command(self, s: float, q0: FloatArray, q: FloatArray, qd: FloatArray) -> FloatArray:
        """The motors' torques [N m] at ramp ``s`` in [0, 1], posture ``q0``, joints ``q`` [rad], ``qd`` [rad/s]."""
        pd = np.clip(self.kp * (q0 - q) - self.kd * qd, -self.cap, self.cap)
        held = 0.0 if self.springs is None else self.springs
        return np.asarray(np.clip(held + s * self.tau + pd, -self.effort, self.effort))


@dataclass
class PositionDrive:
    """The position model: constant joint setpoints (the scene's actuators hold them, module docstring).

    Attributes:
        setpoints: (nq,) the joint setpoints [rad] ([m] prismatic).
    """

    setpoints: FloatArray
    actuation = "position"

    def command(self, s: float, q0: FloatArray, q: FloatArray, qd: FloatArray) -> FloatArray:
        """The setpoints, whatever the ramp and the state."""
        return np.asarray(self.setpoints, float)


@dataclass
class OwnDrive:
    """An MJCF hand's own actuators: constant controls (:func:`graspopt.sim.own_model.own_controls`).

    Attributes:
        ctrl: (nu,) every actuator's control, in the hand's own units (a position servo's setpoint).
    """

    ctrl: FloatArray
    actuation = "own"

    def command(self, s: float, q0: FloatArray, q: FloatArray, qd: FloatArray) -> FloatArray:
        """The controls, whatever the ramp and the state (the actuators' own dynamics answer the state)."""
        return np.asarray(self.ctrl, float)


#: a trial's actuators' command
Drive = TorqueDrive | PositionDrive | OwnDrive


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
        # a geom's rigid body: a body welded to its parent (an MJCF fingertip's jointless child) counts as it
        b1, b2 = (int(m.body_weldid[m.geom_bodyid[g]]) for g in (c.geom1, c.geom2))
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


class _Record:
    """What a trial keeps of the object's motion: the worst case, a trace of ~200 samples, the last 0.1 s."""

    def __init__(self, scene: SimScene, steps: int) -> None:
        d, b, n = scene.data, scene.object_body, len(scene.tip_bodies)
        self.com0, self.quat0 = d.xipos[b].copy(), d.xquat[b].copy()
        self.steps, self.every = steps, max(1, steps // 200)
        self.tail = min(steps, max(1, round(0.1 / scene.model.opt.timestep)))
        self.worst_d = self.worst_r = 0.0
        self.times: list[float] = []
        self.disp: list[float] = []
        self.poses: list[FloatArray] = []
        self.f_sum, self.p_sum, self.p_n = np.zeros((n, 3)), np.zeros((n, 3)), np.zeros(n)

    def add(self, mj: Any, scene: SimScene, k: int) -> None:
        """After step ``k`` (0-based)."""
        d, b = scene.data, scene.object_body
        dx = float(np.linalg.norm(d.xipos[b] - self.com0))
        self.worst_d, self.worst_r = max(self.worst_d, dx), max(self.worst_r, _rotation_deg(self.quat0, d.xquat[b]))
        if k % self.every == 0 or k == self.steps - 1:
            self.times.append((k + 1) * scene.model.opt.timestep)
            self.disp.append(dx)
            self.poses.append(np.concatenate([d.xpos[b], d.xquat[b]]))
        if k >= self.steps - self.tail:
            f, p = _tip_forces(mj, scene)
            self.f_sum += f
            ok = np.isfinite(p[:, 0])
            self.p_sum[ok] += p[ok]
            self.p_n[ok] += 1

    def trial(self, load: Load, planned_points_m: FloatArray, options: TrialOptions) -> Trial:
        """The trial's report."""
        points = np.where(self.p_n[:, None] > 0, self.p_sum / np.maximum(self.p_n, 1)[:, None], np.nan)
        offsets = np.linalg.norm(points - planned_points_m, axis=1)
        held = self.worst_d < options.max_displacement_m and self.worst_r < options.max_rotation_deg
        trace = np.array(self.times), np.array(self.disp)
        planned = np.zeros((0, 3)) if load.planned_forces_N is None else np.asarray(load.planned_forces_N, float)
        return Trial(
            load.name,
            held,
            self.worst_d,
            self.worst_r,
            *trace,
            self.f_sum / self.tail,
            offsets,
            np.array(self.poses),
            planned,
            options.max_displacement_m,
            options.max_rotation_deg,
        )


def run_trial(
    scene: SimScene, load: Load, drive: Drive, planned_points_m: FloatArray, options: TrialOptions | None = None
) -> Trial:
    """Simulate one load from the scene's initial state (the scene's data is reset first).

    Args:
        scene: the posture's scene; its actuators must be the drive's (``torque`` or ``position``).
        load: the load at the centre of mass, object frame [N, N m].
        drive: the actuators' command.
        planned_points_m: (N, 3) the planned contact points (fingertip order, object frame) [m].
        options: the trial's length and bounds (default: 1 s, 5 mm, 5 deg).

    Raises:
        SimulationError: the drive does not fit the scene's actuators.
    """
    if drive.actuation != scene.actuation:
        raise SimulationError(
            f"simulation: a {drive.actuation} drive on a scene with {scene.actuation} actuators", what="actuation"
        )
    options = options or TrialOptions()
    mj = mujoco_module()
    m, d = scene.model, scene.data
    mj.mj_resetData(m, d)
    d.qpos[:] = scene.initial_qpos
    mj.mj_forward(m, d)
    q0 = d.qpos[scene.joint_qpos].copy()
    steps = round(options.duration_s / m.opt.timestep)
    record = _Record(scene, steps)
    wrench = np.asarray(load.wrench, float)
    for k in range(steps):
        s = min(1.0, (k + 1) * m.opt.timestep / options.ramp_s)
        d.ctrl[scene.actuators] = drive.command(s, q0, d.qpos[scene.joint_qpos], d.qvel[scene.joint_dof])
        d.xfrc_applied[scene.object_body] = s * wrench
        mj.mj_step(m, d)
        record.add(mj, scene, k)
    return record.trial(load, planned_points_m, options)
