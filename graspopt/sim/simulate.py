"""``simulate(result)``: a returned grasp in MuJoCo under a protocol's loads (:mod:`graspopt.sim.protocols`).

The protocols (:data:`PROTOCOLS`), each trial from the returned state:

* ``task``: the task's own load (weight, force, moment) for 1 s;
* ``shake``: the weight along each of ``+x, -x, +y, -y, +z, -z`` in turn, with the task's plan;
* ``disturbances``: one trial per load of the result's own disturbance set (``[task] disturbances``), in
  its order and with its names, each with the posture's hold of that load (:attr:`PostureResult.hold`):
  a reactive hold feeds that load's torques forward (the torque model), a passive one holds its setpoints
  (the position model); each trial reports the load's planned forces next to the simulated ones;
* ``benchmark``: the grasp-dataset protocol (DexGraspBench, BODex) on any result: the hand
  position-controlled to a squeeze pose (a passive hold's setpoints, else ``q + tau / K``), a force of
  the object's weight ``m |g|`` (or ``[task] disturbance_force``) along each of ``+-x, +-y, +-z`` for
  2 s; a trial fails past 5 cm or 15 deg (:data:`~graspopt.sim.protocols.BENCHMARK`).

The default is ``disturbances`` when the result's problem has a disturbance set and the posture a
hold, else ``task``. A passive hold's posture is simulated with the position model under every
protocol; otherwise ``task`` and ``shake`` use the torque model with the posture's torques.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import console
from ..errors import SimulationError
from ..hands.gripper import Gripper
from ..holds import DEFAULT_STIFFNESS_RAD
from ..holds.stiffness import default_deflections, default_stiffness_text
from ..results.grasp import GraspResult
from ..results.posture import PostureResult
from .own_model import build_own_scene, own_controls
from .protocols import (
    BENCHMARK,
    Drive,
    Load,
    OwnDrive,
    PositionDrive,
    ServoOptions,
    TorqueDrive,
    Trial,
    TrialOptions,
    axis_loads,
    run_trial,
    shake_loads,
)
from .scene import SimOptions, SimScene, build_scene

FloatArray = NDArray[np.float64]

__all__ = ["DEFAULT_SQUEEZE_RAD", "PROTOCOLS", "SimReport", "default_protocol", "simulate"]

log = logging.getLogger(__name__)

#: the protocols :func:`simulate` runs
PROTOCOLS = ("task", "shake", "disturbances", "benchmark")
#: without a stiffness, a revolute joint's is its effort over this deflection [rad], as a passive hold's (a
#: prismatic joint's over :data:`~graspopt.holds.stiffness.DEFAULT_STIFFNESS_M`)
DEFAULT_SQUEEZE_RAD = DEFAULT_STIFFNESS_RAD


@dataclass
class SimReport:
    """What the simulation of one posture found.

    Attributes:
        posture: the posture's index in the result.
        protocol: one of :data:`PROTOCOLS`.
        trials: one per load, in the protocol's order.
        planned_forces_N: per fingertip, the force the task's plan has it apply on the object [N]
            (a trial's own load's are :attr:`Trial.planned_forces_N`).
        notes: what the scene approximated.
        time_s: wall time [s].
        actuation: ``torque`` (motors, feed-forward torques and the capped servo), ``position``
            (position actuators holding ``setpoints``) or ``own`` (an MJCF hand's own actuators,
            :mod:`graspopt.sim.own_model`).
        setpoints: (nq,) position: the joint setpoints [rad] ([m] prismatic); empty for torque.
        kp: (nq,) position: the actuators' stiffness [N m/rad] ([N/m]); empty for torque.
        kv: (nq,) position: their damping [N m s/rad] ([N s/m]); empty for torque.
    """

    posture: int
    protocol: str
    trials: list[Trial]
    planned_forces_N: FloatArray
    notes: list[str] = field(default_factory=list)
    time_s: float = 0.0
    actuation: str = "torque"
    setpoints: FloatArray = field(default_factory=lambda: np.zeros(0))
    kp: FloatArray = field(default_factory=lambda: np.zeros(0))
    kv: FloatArray = field(default_factory=lambda: np.zeros(0))

    @property
    def held(self) -> bool:
        """Every trial held."""
        return all(t.held for t in self.trials)

    def to_dict(self) -> dict[str, Any]:
        out = {
            "posture": self.posture,
            "protocol": self.protocol,
            "held": self.held,
            "held_rate": sum(t.held for t in self.trials) / max(len(self.trials), 1),
            "actuation": self.actuation,
            "planned_forces": self.planned_forces_N.tolist(),
            "trials": [t.to_dict() for t in self.trials],
            "notes": list(self.notes),
            "time_s": self.time_s,
        }
        if self.actuation == "position":
            out["position"] = {"setpoints": self.setpoints.tolist(), "kp": self.kp.tolist(), "kv": self.kv.tolist()}
        return out


@dataclass
class _Plan:
    """A protocol's trials at one posture: the loads, their drives, the scene's stiffness (None: motors)."""

    loads: list[Load]
    drives: list[Drive]
    options: TrialOptions = field(default_factory=TrialOptions)
    stiffness: FloatArray | None = None
    notes: list[str] = field(default_factory=list)


def default_protocol(result: GraspResult, posture: int = 0) -> str:
    """``disturbances`` when the result's problem has a disturbance set and the posture a hold, else ``task``."""
    post = result.postures[posture] if 0 <= posture < len(result.postures) else None
    has_set = result.problem.task.has_disturbances
    return "disturbances" if has_set and post is not None and post.hold is not None else "task"


def simulate(
    result: GraspResult,
    posture: int = 0,
    protocol: str | None = None,
    options: SimOptions | None = None,
    servo: ServoOptions | None = None,
    gripper: Gripper | None = None,
    own_model: bool | None = None,
) -> SimReport:
    """Simulate a returned grasp's posture under ``protocol`` (module docstring).

    Args:
        result: the solved result.
        posture: the posture's index in it.
        protocol: one of :data:`PROTOCOLS`; None: :func:`default_protocol`.
        options: the scene's settings.
        servo: the torque model's servo (unused by the position model).
        gripper: the result's hand, when already loaded.
        own_model: an MJCF hand in its own MuJoCo model, its own actuators holding each trial's planned
            torques (:mod:`graspopt.sim.own_model`), or graspopt's scene of the hand (False). None: the own
            model for an MJCF hand, graspopt's scene where that model cannot be simulated (the notes say why)
            and for a URDF hand.

    Raises:
        SimulationError: no posture to simulate, an unknown protocol, ``disturbances`` without a set or a
            hold, MuJoCo missing, or ``own_model`` for a URDF hand.
    """
    t0 = time.perf_counter()
    if protocol is not None and protocol not in PROTOCOLS:
        raise SimulationError(
            f"simulate: unknown protocol {protocol!r}; allowed: {', '.join(PROTOCOLS)}", what="protocol"
        )
    if result.contacts is None or not result.postures:
        raise SimulationError(f"simulate: the result ({result.status}) has no posture to simulate", what="posture")
    if not 0 <= posture < len(result.postures):
        raise SimulationError(
            f"simulate: posture {posture} out of range; the result has {len(result.postures)}", what="posture"
        )
    protocol = protocol or default_protocol(result, posture)
    problem, post, c = result.problem, result.postures[posture], result.contacts
    gripper = gripper or Gripper.from_spec(problem.gripper)
    plan = _plan(result, post, protocol, gripper, servo)
    order = list(post.assignment)
    points = c.points_m[order]
    scene, plan = _own_scene(result, post, gripper, plan, options, own_model)
    if scene is None:
        scene = build_scene(
            gripper, problem.object, problem.contact, post.base_transform, post.q, options, plan.stiffness, points,
            c.normals[order],
        )  # fmt: skip
    trials = _run(scene, plan, points, protocol)
    setpoints = plan.drives[0].setpoints if isinstance(plan.drives[0], PositionDrive) else np.zeros(0)
    return SimReport(
        posture,
        protocol,
        trials,
        c.forces_N[order],
        scene.notes + plan.notes,
        time.perf_counter() - t0,
        scene.actuation,
        np.asarray(setpoints, float),
        scene.kp,
        scene.kv,
    )


def _own_scene(
    result: GraspResult,
    post: PostureResult,
    gripper: Gripper,
    plan: _Plan,
    options: SimOptions | None,
    own_model: bool | None,
) -> tuple[SimScene | None, _Plan]:
    """The hand's own scene and the plan's drives in it (``own_model``, :func:`simulate`); None: graspopt's scene.

    Raises:
        SimulationError: ``own_model`` True for a hand the own model cannot simulate.
    """
    if own_model is False or (own_model is None and gripper.mjcf_source is None):
        return None, plan
    problem, c, order = result.problem, result.contacts, list(post.assignment)
    assert c is not None
    try:
        scene = build_own_scene(gripper, problem.object, problem.contact, post.base_transform, post.q, options,
                                c.points_m[order], c.normals[order])  # fmt: skip
        return scene, _own_drives(plan, scene, gripper, post)
    except SimulationError as exc:
        if own_model:
            raise
        plan.notes = [*plan.notes, f"graspopt's scene of the hand: its own model cannot be simulated ({exc})"]
        return None, plan


def _own_drives(plan: _Plan, scene: SimScene, gripper: Gripper, post: PostureResult) -> _Plan:
    """The plan's drives as the hand's own actuators' controls, each holding its trial's planned torques.

    A torque drive's are its feed-forward torques at the full load (the springs' with them), a position drive's
    ``K (setpoint - q)`` with the plan's stiffness ``K``: constant from the first step, as the position model's
    setpoints (the hand's own servos may lag a ramped squeeze behind the load).
    """
    drives: list[Drive] = []
    notes = list(plan.notes)
    for drive in plan.drives:
        if isinstance(drive, TorqueDrive):
            tau = drive.tau + (0.0 if drive.springs is None else drive.springs)
        else:
            assert isinstance(drive, PositionDrive) and plan.stiffness is not None
            tau = plan.stiffness * (np.asarray(drive.setpoints, float) - post.q)
        ctrl, more = own_controls(scene, gripper, tau)
        drives.append(OwnDrive(ctrl))
        notes += [n for n in more if n not in notes]
    return _Plan(plan.loads, drives, plan.options, None, notes)


def _run(scene: SimScene, plan: _Plan, planned_points_m: FloatArray, protocol: str) -> list[Trial]:
    """The plan's trials in turn, each logged (``graspopt -v``) and counted on the status line."""
    trials: list[Trial] = []
    n = len(plan.loads)
    with console.phase(log, f"simulation: {n} trial{'s' * (n != 1)} ({protocol})", n, "trials") as ph:
        for load, drive in zip(plan.loads, plan.drives, strict=True):
            t = run_trial(scene, load, drive, planned_points_m, plan.options)
            verdict = "holds" if t.held else "falls"
            log.info("  %s: %s, %.3f mm, %.3f deg", t.name, verdict, 1e3 * t.max_displacement_m, t.max_rotation_deg)
            trials.append(t)
            console.step()
        ph.outcome = f"{sum(t.held for t in trials)} of {n} held"
    return trials


def _plan(
    result: GraspResult, post: PostureResult, protocol: str, gripper: Gripper, servo: ServoOptions | None
) -> _Plan:
    """The protocol's loads and drives at the posture (module docstring)."""
    problem = result.problem
    mass = problem.object.mass_kg
    if protocol == "benchmark":
        return _benchmark(result, post, gripper)
    if protocol == "disturbances":
        return _disturbances(result, post, gripper, servo)
    assert result.contacts is not None
    if protocol == "task":
        task_forces = result.contacts.forces_N[list(post.assignment)]
        loads = [Load("task", problem.object_task().external_wrench(mass), task_forces)]
    else:
        loads = shake_loads(mass * float(np.linalg.norm(problem.task.gravity_mps2)))
    if post.hold is not None and post.hold.mode == "passive":
        stiffness, setpoints, notes = _passive(post, gripper)
        return _Plan(loads, [PositionDrive(setpoints)] * len(loads), stiffness=stiffness, notes=notes)
    springs = gripper.spring_torques(post.q)
    return _Plan(loads, [TorqueDrive.of(post.tau_Nm, gripper.effort, servo, springs)] * len(loads))


def _disturbances(result: GraspResult, post: PostureResult, gripper: Gripper, servo: ServoOptions | None) -> _Plan:
    """One trial per load of the result's own set, with the posture's hold of each.

    Raises:
        SimulationError: the problem has no set, the posture no hold, or the hold's loads are not the set's.
    """
    problem = result.problem
    if not problem.task.has_disturbances:
        raise SimulationError(
            "simulate: the disturbances protocol needs the result's problem to have a disturbance set "
            "([task] disturbances); try --protocol task, shake or benchmark",
            what="protocol",
        )
    hold = post.hold
    if hold is None:
        raise SimulationError(
            "simulate: the posture carries no hold of its disturbance set (posture.hold); try --protocol task, "
            "shake or benchmark",
            what="hold",
        )
    wrenches = problem.object_task().disturbance_loads(problem.object.mass_kg)
    if len(hold.loads) != len(wrenches):
        raise SimulationError(
            f"simulate: the posture's hold has {len(hold.loads)} loads, the problem's set {len(wrenches)}", what="hold"
        )
    loads = [Load(name, w, lh.forces_N) for (name, w), lh in zip(wrenches, hold.loads, strict=True)]
    if hold.mode == "passive":
        stiffness, setpoints, notes = _passive(post, gripper)
        return _Plan(loads, [PositionDrive(setpoints)] * len(loads), stiffness=stiffness, notes=notes)
    springs = gripper.spring_torques(post.q)
    return _Plan(loads, [TorqueDrive.of(lh.tau_Nm, gripper.effort, servo, springs) for lh in hold.loads])


def _passive(post: PostureResult, gripper: Gripper) -> tuple[FloatArray, FloatArray, list[str]]:
    """A passive hold's stiffness and setpoints (the default stiffness where it gives none), and notes.

    Raises:
        SimulationError: the hold has no setpoints.
    """
    hold = post.hold
    if hold is None or hold.setpoints is None:
        raise SimulationError("simulate: the posture's passive hold has no setpoints", what="hold")
    stiffness, notes = _stiffness(hold.stiffness_Nm_per_rad, gripper, "the passive hold")
    return stiffness, np.asarray(hold.setpoints, float), notes


def _stiffness(given: FloatArray | None, gripper: Gripper, source: str) -> tuple[FloatArray, list[str]]:
    """Per actuated joint: ``given`` where positive and finite, else the default (a passive hold's); notes."""
    prismatic = gripper.prismatic_mask
    effort = np.asarray(gripper.effort, float)
    default, text = effort / default_deflections(prismatic, len(effort)), default_stiffness_text(prismatic)
    if given is None:
        return default, [f"{source} gives no joint stiffness: the default {text}"]
    k = np.asarray(given, float)
    bad = ~(np.isfinite(k) & (k > 0.0))
    if not bad.any():
        return k, []
    names = ", ".join(n for n, b in zip(gripper.joint_names, bad, strict=True) if b)
    note = f"{source}: joints {names} rigid or without stiffness, simulated at {text}"
    return np.where(bad, default, k), [note]


def _benchmark(result: GraspResult, post: PostureResult, gripper: Gripper) -> _Plan:
    """The grasp-dataset protocol: the squeeze pose held, the weight (or ``disturbance_force``) along each axis.

    Raises:
        SimulationError: a weightless object without ``[task] disturbance_force``.
    """
    task, mass = result.problem.task, result.problem.object.mass_kg
    size = task.disturbance_force_N
    if size is None:
        size = mass * float(np.linalg.norm(task.gravity_mps2))
    if not size > 0.0:
        raise SimulationError(
            "simulate: the benchmark's force is the object's weight; a weightless object needs "
            "[task] disturbance_force [N]",
            what="protocol",
        )
    if post.hold is not None and post.hold.setpoints is not None:
        stiffness, setpoints, notes = _passive(post, gripper)
    else:
        stiffness, notes = _stiffness(post.stiffness_Nm_per_rad, gripper, "the posture")
        setpoints = post.q + post.tau_Nm / stiffness
    loads = axis_loads(size, "benchmark")
    return _Plan(loads, [PositionDrive(setpoints)] * len(loads), BENCHMARK, stiffness, notes)
