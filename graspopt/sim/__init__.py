"""Does the grasp hold in a physics engine? MuJoCo scenes of returned grasps (``pip install graspopt[sim]``).

:mod:`~graspopt.sim.scene` builds the scene with ``MjSpec`` from the geometry graspopt resolved,
:mod:`~graspopt.sim.protocols` runs the loads with the returned torques and a weak posture servo,
:mod:`~graspopt.sim.simulate` is the entry point.
"""

from .protocols import HOLD_DISPLACEMENT_M, HOLD_ROTATION_DEG, ServoOptions, Trial
from .scene import SimOptions, SimScene, build_scene
from .simulate import PROTOCOLS, SimReport, simulate

__all__ = [
    "HOLD_DISPLACEMENT_M",
    "HOLD_ROTATION_DEG",
    "PROTOCOLS",
    "ServoOptions",
    "SimOptions",
    "SimReport",
    "SimScene",
    "Trial",
    "build_scene",
    "simulate",
]
