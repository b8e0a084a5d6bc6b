"""Does the grasp hold in a physics engine? MuJoCo scenes of returned grasps (``pip install graspopt[sim]``).

:mod:`~graspopt.sim.scene` builds the scene with ``MjSpec`` from the geometry graspopt resolved (torque
motors, or position actuators for a passive hold and the benchmark), :mod:`~graspopt.sim.protocols`
runs one load with the torque or the position model, :mod:`~graspopt.sim.simulate` is the entry point
and its protocols (``task``, ``shake``, ``disturbances``, ``benchmark``).
"""

from .protocols import (
    BENCHMARK,
    BENCHMARK_DISPLACEMENT_M,
    BENCHMARK_DURATION_S,
    BENCHMARK_ROTATION_DEG,
    HOLD_DISPLACEMENT_M,
    HOLD_ROTATION_DEG,
    PositionDrive,
    ServoOptions,
    TorqueDrive,
    Trial,
    TrialOptions,
)
from .scene import ACTUATIONS, POSITION_DAMPING_RATIO, SimOptions, SimScene, build_scene
from .simulate import DEFAULT_SQUEEZE_RAD, PROTOCOLS, SimReport, default_protocol, simulate

__all__ = [
    "ACTUATIONS",
    "BENCHMARK",
    "BENCHMARK_DISPLACEMENT_M",
    "BENCHMARK_DURATION_S",
    "BENCHMARK_ROTATION_DEG",
    "DEFAULT_SQUEEZE_RAD",
    "HOLD_DISPLACEMENT_M",
    "HOLD_ROTATION_DEG",
    "POSITION_DAMPING_RATIO",
    "PROTOCOLS",
    "PositionDrive",
    "ServoOptions",
    "SimOptions",
    "SimReport",
    "SimScene",
    "TorqueDrive",
    "Trial",
    "TrialOptions",
    "build_scene",
    "default_protocol",
    "simulate",
]
