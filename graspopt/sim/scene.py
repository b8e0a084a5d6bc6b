"""A MuJoCo scene of a returned grasp, built with ``MjSpec`` from the geometry graspopt resolved.

MuJoCo's own URDF import does not fit these hands (it fuses the fixed tip
frames away, does not resolve ``package://``, reads no DAE, rejects some
inertias and ignores ``<mimic>``), so the scene is built from what graspopt
already loaded:

* **The hand**: one body per joint of Pinocchio's uncoupled model (its
  placement, inertia and 1-DOF hinge or slide with the URDF's range), its
  collision geometry as MuJoCo geoms (spheres, boxes, cylinders, capsules;
  meshes as MuJoCo meshes, which MuJoCo collides as their convex hulls). The
  hand's root body is fixed to the world at the returned base pose (the base
  held). A mimic joint is an equality constraint ``q_j = multiplier q_m +
  offset``; a joint spring (an MJCF hand's) is the joint's own ``stiffness``
  about its ``springref``; an MJCF hand's coupling tendon is the hand's own tendon instead
  (:class:`~graspopt.hands.mjcf.TendonCoupling`: its joints, coefficients and
  limits, the limit as stiff as the contacts), so the coupled joint moves across
  the play where its load turns the other way. The hand's parts do not collide with each other (the plan already
  keeps fingers apart), only with the object.
* **The actuators**, one per actuated joint, either *torque* motors limited to
  the joint's effort (the protocols command torques), or, given a stiffness,
  *position* actuators (a passive hold, the benchmark): ``kp`` the joint's
  stiffness [N m/rad] ([N/m] prismatic), ``kv = 2 zeta sqrt(kp M_jj)`` with
  ``M_jj`` the joint's own inertia at the posture (the diagonal of MuJoCo's
  joint-space mass matrix, armature included) and ``zeta`` =
  :data:`POSITION_DAMPING_RATIO` (critically damped for the joint alone), the
  force limited to ``+-effort``, the control the setpoint [rad] ([m]); such a
  scene integrates with MuJoCo's ``implicitfast`` (the actuator's damping
  implicit, stable for any ``kv``).
* **The object**: a free body with the problem's mass, centre of mass and
  inertia (of the solid, uniform density). Primitives are MuJoCo primitives
  (a placed one at its pose); a mesh is its convex pieces (CoACD, when
  installed and the mesh is not convex; else its hull, and the scene says so).
  CoACD's pieces approximate the surface (remeshed, their hulls bulging past
  concave parts: normals several degrees off and overlaps of a millimetre at
  the planned contacts), so at each planned contact the object's surface is
  the one the planner and the verifier use: a **contact patch**, a disk in the
  tangent plane at the contact, normal to the plan's normal there (the mesh's
  smoothed normal, :mod:`graspopt.objects.mesh`, which the verifier checks),
  :data:`PATCH_RADIUS_M` in radius and :data:`PATCH_DEPTH_M` deep. Each
  fingertip's touching geometry (its link's within :data:`TOUCH_GEOM_M` of its
  contact: a sphere tip, not the phalanx behind it) collides with its own patch
  only, the rest of the hand with the pieces only. A fingertip that rolls or
  slides off its patch sinks into the object: the trial then fails.
* **Contacts**: the problem's true friction (not divided by the safety
  factor): frictionless ``condim = 1``, hard fingers ``condim = 3``, soft
  fingers ``condim = 4`` with the torsion length as MuJoCo's torsional
  friction, elliptic friction cones, the object's geoms setting the pair's
  parameters (priority).

The scene works in the object frame (the returned base pose is in it); the
loads are applied by the protocols (:mod:`graspopt.sim.protocols`), so the
model's own gravity is off.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import Any

import coal
import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from .. import cache, console
from ..errors import SimulationError
from ..hands.gripper import Gripper
from ..hands.kinematics import joint_axis
from ..model.contact import ContactModel
from ..objects.mesh import MeshShape
from ..objects.placed import PlacedShape
from ..objects.shapes import Box, Cylinder, Shape, Sphere, Superquadric

FloatArray = NDArray[np.float64]

__all__ = [
    "ACTUATIONS",
    "PATCH_DEPTH_M",
    "POSITION_DAMPING_RATIO",
    "SimOptions",
    "SimScene",
    "add_object",
    "build_scene",
    "contact_parameters",
    "hand_against_object",
    "initial_overlap_m",
    "mujoco_module",
    "new_spec",
    "overlap_notes",
    "patch_filters",
    "patch_vertices",
    "posed_data",
    "quat_wxyz",
]

log = logging.getLogger(__name__)

_HAND_BITS, _OBJECT_BITS, _TIP_BITS = 1, 2, 4
#: a contact patch's depth under the mesh's surface [m] (module docstring) ...
PATCH_DEPTH_M = 1e-3
#: ... its radius [m] (small: the disk is flat, where the surface and the finger's link may curve away) ...
PATCH_RADIUS_M = 3e-3
#: ... and the sides of its polygon; a fingertip's geometry this near its contact touches its patch [m]
PATCH_SIDES = 24
TOUCH_GEOM_M = 1e-3
#: the scene's actuator models: torque motors, or position actuators (module docstring)
ACTUATIONS = ("torque", "position")
#: a position actuator's damping ratio with respect to its joint's own inertia (1: critical)
POSITION_DAMPING_RATIO = 1.0
#: CoACD's pieces by cache key, in memory (a mesh is simulated once per protocol; the cache folder keeps them too)
_PIECES: dict[str, list[tuple[FloatArray, NDArray[np.int64]]]] = {}


def mujoco_module() -> Any:
    """MuJoCo, or a clear error naming the extra that installs it."""
    try:
        import mujoco
    except ImportError as exc:
        raise SimulationError("simulation needs MuJoCo: pip install 'graspopt[sim]'", what="mujoco") from exc
    return mujoco


@dataclass(frozen=True)
class SimOptions:
    """How the scene is simulated (defaults justified in docs/SIMULATION.md).

    Attributes:
        timestep_s: MuJoCo's step [s].
        solref_s: contact stiffness time constant [s] (MuJoCo's ``solref[0]``; >= 2 timesteps).
        iterations: constraint solver iterations per step (Newton).
        friction_scale: multiplies the problem's friction coefficient (1: the true one).
        impratio: MuJoCo's ratio of frictional to normal constraint impedance (higher: less creep).
        noslip_iterations: MuJoCo's no-slip solver iterations (static friction without the soft model's creep).
        convex_pieces: at most this many convex pieces of a non-convex mesh (CoACD).
    """

    timestep_s: float = 5e-4
    solref_s: float = 4e-3
    iterations: int = 100
    friction_scale: float = 1.0
    convex_pieces: int = 16
    impratio: float = 10.0
    noslip_iterations: int = 20


#: a scene notes an initial overlap of the hand and the object deeper than this [m]
OVERLAP_NOTE_M = 2e-4


@dataclass
class SimScene:
    """A compiled scene: MuJoCo's model and data, and where the hand and the object sit in them.

    Attributes:
        model: ``mujoco.MjModel``.
        data: ``mujoco.MjData`` at the returned posture, the object at rest.
        joint_qpos: per actuated coordinate (``gripper.joint_names`` order), the qpos address of its joint.
        joint_dof: the same, dof addresses.
        actuators: per actuated coordinate, its actuator's index.
        object_body: the object's body id.
        object_qpos: the address of the object's free joint in qpos (position then quaternion).
        hand_bodies: body ids of the hand (the root first).
        tip_bodies: per fingertip, the body id of its link.
        initial_qpos: the state every trial starts from.
        notes: what the scene had to approximate (e.g. a non-convex mesh as its hull).
        actuation: ``torque`` (motors: the control is a torque [N m]) or ``position`` (the control is a
            setpoint [rad] or [m]), :data:`ACTUATIONS`.
        kp: (nq,) position actuators: the stiffness [N m/rad] ([N/m] prismatic); empty for motors.
        kv: (nq,) position actuators: the damping [N m s/rad] ([N s/m]); empty for motors.
    """

    model: Any
    data: Any
    joint_qpos: NDArray[np.int64]
    joint_dof: NDArray[np.int64]
    actuators: NDArray[np.int64]
    object_body: int
    object_qpos: int
    hand_bodies: list[int]
    tip_bodies: list[int]
    initial_qpos: FloatArray
    notes: list[str] = field(default_factory=list)
    actuation: str = "torque"
    kp: FloatArray = field(default_factory=lambda: np.zeros(0))
    kv: FloatArray = field(default_factory=lambda: np.zeros(0))


def quat_wxyz(R: FloatArray) -> list[float]:
    """MuJoCo's (w, x, y, z) quaternion of a rotation matrix."""
    q = pin.Quaternion(np.asarray(R, float))
    return [float(q.w), float(q.x), float(q.y), float(q.z)]


def _add_geom(mj: Any, spec: Any, body: Any, g: Any, M: pin.SE3, name: str) -> None:
    """A hand collision geometry (coal) as a MuJoCo geom at ``M`` in its body."""
    kw: dict[str, Any] = {"name": name, "pos": M.translation.tolist(), "quat": quat_wxyz(M.rotation)}
    kw.update(contype=_HAND_BITS, conaffinity=0, density=0.0)
    G = mj.mjtGeom
    if isinstance(g, coal.Sphere):
        body.add_geom(type=G.mjGEOM_SPHERE, size=[float(g.radius), 0, 0], **kw)
    elif isinstance(g, coal.Box):
        body.add_geom(type=G.mjGEOM_BOX, size=np.asarray(g.halfSide, float).tolist(), **kw)
    elif isinstance(g, coal.Cylinder):
        body.add_geom(type=G.mjGEOM_CYLINDER, size=[float(g.radius), float(g.halfLength), 0], **kw)
    elif isinstance(g, coal.Capsule):
        body.add_geom(type=G.mjGEOM_CAPSULE, size=[float(g.radius), float(g.halfLength), 0], **kw)
    elif hasattr(g, "tri_indices"):
        V = np.asarray(g.vertices(), float).reshape(-1, 3)
        F = np.array([[t[0], t[1], t[2]] for t in map(g.tri_indices, range(g.num_tris))], dtype=np.int32)
        spec.add_mesh(name=f"{name}_mesh", uservert=V.ravel().tolist(), userface=F.ravel().tolist())
        body.add_geom(type=G.mjGEOM_MESH, meshname=f"{name}_mesh", **kw)
    else:
        raise SimulationError(f"simulation: no MuJoCo geom for a coal {type(g).__name__} ({name})")


def _hand(mj: Any, spec: Any, gripper: Gripper, base_T: FloatArray) -> None:
    """The hand's bodies (one per Pinocchio joint), joints and geoms, its root fixed at ``base_T``."""
    full = gripper.full_model
    root = spec.worldbody.add_body(name="hand_root", pos=base_T[:3, 3].tolist(), quat=quat_wxyz(base_T[:3, :3]))
    root.mass, root.inertia = 1.0, [1e-3, 1e-3, 1e-3]
    bodies = [root]
    for j in range(1, full.njoints):
        M = full.jointPlacements[j]
        body = bodies[full.parents[j]].add_body(
            name=f"hand_{full.names[j]}", pos=M.translation.tolist(), quat=quat_wxyz(M.rotation)
        )
        link = full.inertias[j]
        body.mass = max(float(link.mass), 1e-4)
        body.ipos = np.asarray(link.lever, float).tolist()
        inertia = np.asarray(link.inertia, float)
        body.fullinertia = [inertia[0, 0], inertia[1, 1], inertia[2, 2], inertia[0, 1], inertia[0, 2], inertia[1, 2]]
        kind, axis = joint_axis(full.joints[j])
        k = full.joints[j].idx_q
        lo, hi = float(full.lowerPositionLimit[k]), float(full.upperPositionLimit[k])
        jtype = mj.mjtJoint.mjJNT_HINGE if kind == "revolute" else mj.mjtJoint.mjJNT_SLIDE
        limited = np.isfinite(lo) and np.isfinite(hi) and lo < hi
        body.add_joint(
            name=full.names[j],
            type=jtype,
            axis=axis.tolist(),
            range=[lo, hi] if limited else [0.0, 0.0],
            limited=mj.mjtLimited.mjLIMITED_TRUE if limited else mj.mjtLimited.mjLIMITED_FALSE,
            damping=1e-3,
            armature=1e-5,
            stiffness=float(gripper.spring_stiffness[j - 1]),  # the hand's own springs (MJCF), 0 without
            springref=float(gripper.spring_ref[j - 1]),
        )
        bodies.append(body)
    for k, obj in enumerate(gripper.geometry.geometryObjects):
        _add_geom(mj, spec, bodies[int(obj.parentJoint)], obj.geometry, obj.placement, f"hand_geom_{k}")


# -- the object ------------------------------------------------------------------------------------------------
def _solid_inertia(shape: Shape) -> tuple[FloatArray, FloatArray]:
    """The uniform solid's centroid and inertia about it (3x3, object frame) [m, kg m^2]."""
    m = shape.mass_kg
    if isinstance(shape, PlacedShape):
        c, inertia = _solid_inertia(shape.base)
        R = shape.rotation
        return R @ c + shape.translation_m, R @ inertia @ R.T
    if isinstance(shape, Sphere):
        return np.zeros(3), np.eye(3) * 0.4 * m * shape.radius_m**2
    if isinstance(shape, Box):
        a, b, c = shape.size_m
        return np.zeros(3), np.diag([b * b + c * c, a * a + c * c, a * a + b * b]) * m / 12.0
    if isinstance(shape, Cylinder):
        r, h = shape.radius_m, shape.height_m
        side = m * (3 * r * r + h * h) / 12.0
        return np.zeros(3), np.diag([side, side, 0.5 * m * r * r])
    tm = _surface_mesh(shape)
    return np.asarray(tm.center_mass, float), np.asarray(tm.moment_inertia, float) * m / float(tm.volume)


def _surface_mesh(shape: Shape) -> Any:
    """A closed triangle mesh of the object's surface (trimesh): the mesh itself, or a smooth shape's hull."""
    import trimesh

    if isinstance(shape, MeshShape):
        return trimesh.Trimesh(shape.vertices_m, shape.faces, process=False)
    u = np.random.default_rng(0).random((4000, shape.coord_dim))
    pts, _ = shape.sample(u)
    return trimesh.convex.convex_hull(pts)


def _object_geoms(
    mj: Any, spec: Any, body: Any, shape: Shape, options: SimOptions, patches: list[FloatArray]
) -> list[str]:
    """The object's collision geoms; returns notes on what was approximated."""
    G = mj.mjtGeom
    kw: dict[str, Any] = {"contype": _OBJECT_BITS, "conaffinity": _HAND_BITS, "density": 0.0, "priority": 1}
    base: Shape = shape.base if isinstance(shape, PlacedShape) else shape
    pose = (shape.rotation, shape.translation_m) if isinstance(shape, PlacedShape) else None
    if pose is not None:
        kw.update(pos=pose[1].tolist(), quat=quat_wxyz(pose[0]))
    if isinstance(base, Sphere):
        body.add_geom(name="object", type=G.mjGEOM_SPHERE, size=[base.radius_m, 0, 0], **kw)
    elif isinstance(base, Box):
        body.add_geom(name="object", type=G.mjGEOM_BOX, size=(base.size_m / 2).tolist(), **kw)
    elif isinstance(base, Cylinder):
        body.add_geom(name="object", type=G.mjGEOM_CYLINDER, size=[base.radius_m, base.height_m / 2, 0], **kw)
    elif isinstance(base, Superquadric) and np.all(base.exponents == 1.0):
        body.add_geom(name="object", type=G.mjGEOM_ELLIPSOID, size=base.radii_m.tolist(), **kw)
    else:
        return _mesh_pieces(mj, spec, body, base, options, kw, patches)
    return []


def _mesh_pieces(
    mj: Any, spec: Any, body: Any, shape: Shape, options: SimOptions, kw: dict[str, Any], patches: list[FloatArray]
) -> list[str]:
    """The object's mesh geoms: its convex pieces, and the contact patches of a mesh split by CoACD.

    The pieces are CoACD's for a non-convex mesh, else the hull (also of a superquadric's surface).
    """
    tm = _surface_mesh(shape)
    pieces = [(np.asarray(tm.vertices), np.asarray(tm.faces))]
    notes = []
    if isinstance(shape, MeshShape) and not tm.is_convex:
        try:
            pieces = _convex_pieces(np.asarray(tm.vertices), np.asarray(tm.faces), options.convex_pieces)
        except ImportError:
            notes.append("the mesh is not convex and CoACD is not installed: MuJoCo collides its convex hull")
            patches = []
    else:  # the pieces are the surface itself (a convex mesh, its hull): no patches
        patches = []
    for k, (V, F) in enumerate(pieces):
        name = f"object_piece_{k}"
        spec.add_mesh(name=name, uservert=V.ravel().tolist(), userface=F.astype(np.int32).ravel().tolist())
        body.add_geom(name=f"object_{k}", type=mj.mjtGeom.mjGEOM_MESH, meshname=name, **kw)
    for k, V in enumerate(patches):
        spec.add_mesh(name=f"object_patch_{k}", uservert=V.ravel().tolist())
        body.add_geom(name=f"patch_{k}", type=mj.mjtGeom.mjGEOM_MESH, meshname=f"object_patch_{k}", **kw)
    if patches:
        notes.append(
            f"at each planned contact the object's surface is its tangent plane there (a contact patch, which "
            f"alone the fingertip's touching part touches); elsewhere {len(pieces)} convex pieces (CoACD)"
        )
    return notes


def patch_vertices(shape: Shape, contacts_m: FloatArray | None, normals: FloatArray | None) -> list[FloatArray]:
    """Per planned contact, the vertices of its contact patch in the mesh's frame (module docstring).

    A patch is a disk in the tangent plane at the surface point nearest the contact, normal to ``normals`` (the
    plan's, which the verifier checks against the mesh's) or else to the mesh's smoothed normal at the nearest
    face (:meth:`~graspopt.objects.mesh.MeshShape.normals`), :data:`PATCH_RADIUS_M` wide, as a slab
    :data:`PATCH_DEPTH_M` deep. None for an object other than a mesh (the scene keeps them only where it splits
    the mesh into pieces).
    """
    from ..conic import tangent_basis

    base = shape.base if isinstance(shape, PlacedShape) else shape
    if contacts_m is None or not isinstance(base, MeshShape):
        return []
    points = np.asarray(contacts_m, float).reshape(-1, 3)
    outward = None if normals is None else np.asarray(normals, float).reshape(-1, 3)
    if isinstance(shape, PlacedShape):  # into the mesh's own frame
        points = (points - shape.translation_m) @ shape.rotation
        outward = None if outward is None else outward @ shape.rotation
    faces = base.patch_of(points)
    on = base.project(points, faces)
    outward = base.normals(on, faces) if outward is None else outward
    angles = np.linspace(0.0, 2.0 * np.pi, PATCH_SIDES, endpoint=False)
    out = []
    for c, n in zip(on, outward, strict=True):
        t1, t2 = tangent_basis(n)
        rim = c + PATCH_RADIUS_M * (np.cos(angles)[:, None] * t1 + np.sin(angles)[:, None] * t2)
        out.append(np.vstack([rim, rim - PATCH_DEPTH_M * n]))
    return out


def patch_filters(model: Any, object_geoms: list[int], touching: list[list[int]]) -> None:
    """With contact patches: each fingertip's touching geometry collides with its own patch only (module docstring).

    Args:
        model: the compiled scene.
        object_geoms: the object's geoms.
        touching: per fingertip, the ids of its geoms that touch its contact.
    """
    names = [model.geom(g).name for g in object_geoms]
    for i, geoms in enumerate(touching):
        for g in geoms:
            bits = int(model.geom_contype[g])
            model.geom_contype[g] = (bits if bits != _HAND_BITS else 0) | _tip_bit(i)
    for g, name in zip(object_geoms, names, strict=True):
        model.geom_conaffinity[g] = _tip_bit(int(name[6:])) if name.startswith("patch_") else _HAND_BITS
    for b in range(model.nbody):  # MuJoCo's broad phase filters bodies by their geoms' bits, set when compiled
        own = model.geom_bodyid == b
        model.body_contype[b] = np.bitwise_or.reduce(model.geom_contype[own], initial=0)
        model.body_conaffinity[b] = np.bitwise_or.reduce(model.geom_conaffinity[own], initial=0)


def _touching_geoms(gripper: Gripper, base_T: FloatArray, q: FloatArray, contacts_m: FloatArray) -> list[list[int]]:
    """Per fingertip, the part of it that touches its contact (a sphere tip, not the phalanx behind it).

    Its link's collision geometries within :data:`TOUCH_GEOM_M` of the contact (coal), else the nearest one.
    """
    gripper.pin_forward(np.asarray(q, float))
    objs = gripper.geometry.geometryObjects
    gdata = pin.GeometryData(gripper.geometry)
    pin.updateGeometryPlacements(gripper.model, gripper.data, gripper.geometry, gdata)
    world = pin.SE3(np.asarray(base_T, float)[:3, :3], np.asarray(base_T, float)[:3, 3])
    probe, out = coal.Sphere(1e-9), []
    for fid, p in zip(gripper.tip_ids, np.asarray(contacts_m, float), strict=True):
        joint = int(gripper.model.frames[fid].parentJoint)
        dist = {}
        for k, obj in enumerate(objs):
            if int(obj.parentJoint) != joint:
                continue
            M = world * gdata.oMg[k]
            req, res = coal.DistanceRequest(), coal.DistanceResult()
            dist[k] = coal.distance(obj.geometry, coal.Transform3s(M.rotation, M.translation), probe,
                                    coal.Transform3s(np.eye(3), p), req, res)  # fmt: skip
        near = [k for k, d in dist.items() if d <= TOUCH_GEOM_M]
        out.append(near or ([min(dist, key=lambda k: dist[k])] if dist else []))
    return out


def _tip_bit(i: int) -> int:
    """Fingertip ``i``'s collision bit, and its contact patch's (bits 2 to 31)."""
    if not 0 <= i < 30:
        raise SimulationError(f"simulation: at most 30 fingertips take contact patches, got {i + 1}", what="scene")
    return _TIP_BITS << i


def _tip_bodies(model: Any, gripper: Gripper) -> list[int]:
    """Per fingertip, the scene's body of its link."""
    full, tips = gripper.full_model, []
    for fid in gripper.tip_ids:
        j = int(gripper.model.frames[fid].parentJoint)
        tips.append(model.body("hand_root").id if j == 0 else model.body(f"hand_{full.names[j]}").id)
    return tips


def _convex_pieces(V: FloatArray, F: NDArray[np.int64], max_pieces: int) -> list[tuple[FloatArray, NDArray[np.int64]]]:
    """CoACD's convex pieces of a mesh, decomposed once per mesh content, settings and CoACD version.

    The pieces are kept in the cache folder (:mod:`graspopt.cache`, kind ``coacd``), so
    the next run on the same mesh does not decompose it again. What CoACD prints
    (from C++, to the process's stdout) is captured and logged at DEBUG.

    Raises:
        ImportError: CoACD is not installed.
    """
    import coacd

    settings = {"max_convex_hull": int(max_pieces), "seed": 0}
    V, F = np.ascontiguousarray(V, np.float64), np.ascontiguousarray(F, np.int64)
    key = cache.content_key("coacd", _coacd_version(), V, F, settings)
    if key not in _PIECES:
        if len(_PIECES) > 32:
            _PIECES.clear()
        _PIECES[key] = cache.load_or_build("coacd", key, lambda: _decompose(coacd, V, F, settings))
    return _PIECES[key]


def _decompose(
    coacd: Any, V: FloatArray, F: NDArray[np.int64], settings: dict[str, int]
) -> list[tuple[FloatArray, NDArray[np.int64]]]:
    """CoACD run on the mesh, its output captured (logged at DEBUG)."""
    what = f"decomposition: CoACD, at most {settings['max_convex_hull']} convex pieces of {len(F)} faces"
    with console.phase(log, what, short="CoACD decomposition") as ph:
        with console.captured(log, "coacd"):
            parts = coacd.run_coacd(coacd.Mesh(V, F), **settings)
        ph.outcome = f"{len(parts)} pieces"
    return [(np.asarray(v, np.float64), np.asarray(f, np.int64)) for v, f in parts]


def _coacd_version() -> str:
    from importlib import metadata

    try:
        return metadata.version("coacd")
    except metadata.PackageNotFoundError:  # pragma: no cover - an unpackaged build
        return "unknown"


def contact_parameters(model: Any, contact: ContactModel, options: SimOptions, object_geoms: list[int]) -> None:
    """The problem's true friction on the object's geoms (they set each contact's parameters by priority)."""
    condim = {"frictionless": 1, "hard": 3, "soft": 4}[contact.effective_kind]
    mu = contact.mu * options.friction_scale
    for g in object_geoms:
        model.geom_condim[g] = condim
        model.geom_friction[g] = [mu, contact.torsion_m * options.friction_scale, 1e-4]
        model.geom_solref[g] = [options.solref_s, 1.0]
        model.geom_solimp[g] = [0.95, 0.99, 1e-4, 0.5, 2.0]


def build_scene(
    gripper: Gripper,
    shape: Shape,
    contact: ContactModel,
    base_T: FloatArray,
    q: FloatArray,
    options: SimOptions | None = None,
    stiffness: FloatArray | None = None,
    contacts_m: FloatArray | None = None,
    normals: FloatArray | None = None,
) -> SimScene:
    """The scene of one posture (see the module docstring); ``base_T`` is ``object_T_base``.

    Args:
        gripper: the hand.
        shape: the object (object frame).
        contact: the contact model (its true friction).
        base_T: 4x4 ``object_T_base`` of the hand's root [m].
        q: (nq,) the posture's joint coordinates [rad] ([m] prismatic).
        options: the solver's settings.
        stiffness: (nq,) per actuated joint, a position actuator's ``kp`` [N m/rad] ([N/m] prismatic);
            None: torque motors.
        contacts_m: (N, 3) the planned contact points, fingertip order, object frame [m]: a mesh split into
            convex pieces gets its own surface at each (contact patches); None: the pieces alone.
        normals: (N, 3) their outward normals (the plan's: on a crease, the face it chose); None: the mesh's
            smoothed normal at the nearest face.

    Raises:
        SimulationError: MuJoCo is missing, the stiffness is not positive and finite per joint, or MuJoCo
            cannot compile the scene (the message names why).
    """
    mj, options = mujoco_module(), options or SimOptions()
    kp = None if stiffness is None else _checked_stiffness(stiffness, gripper)
    spec = new_spec(mj, options, implicit=kp is not None)
    _hand(mj, spec, gripper, np.asarray(base_T, float))
    coupled = _couplings(mj, spec, gripper, options)
    _actuators(mj, spec, gripper, kp)
    patches = patch_vertices(shape, contacts_m, normals)
    notes = coupled + add_object(mj, spec, shape, options, patches)
    try:
        model = spec.compile()
    except ValueError as exc:
        raise SimulationError(f"simulation: MuJoCo cannot compile the scene ({exc})", what="scene") from None
    object_body = model.body("object").id
    object_geoms = [g for g in range(model.ngeom) if model.geom_bodyid[g] == object_body]
    contact_parameters(model, contact, options, object_geoms)
    if contacts_m is not None and any(model.geom(g).name.startswith("patch_") for g in object_geoms):
        touching = _touching_geoms(gripper, base_T, q, contacts_m)
        patch_filters(model, object_geoms, [[model.geom(f"hand_geom_{k}").id for k in ks] for ks in touching])
    scene = _scene(mj, model, gripper, q, object_body, notes)
    if kp is not None:
        _position_damping(mj, scene, kp)
    return scene


def new_spec(mj: Any, options: SimOptions, implicit: bool) -> Any:
    """An empty scene with the solver's settings (``implicit``: the actuators' damping implicit, module docstring)."""
    spec = mj.MjSpec()
    spec.option.timestep, spec.option.iterations = options.timestep_s, options.iterations
    spec.option.gravity = [0.0, 0.0, 0.0]
    spec.option.cone = mj.mjtCone.mjCONE_ELLIPTIC
    spec.option.solver = mj.mjtSolver.mjSOL_NEWTON
    spec.option.tolerance = 1e-10
    spec.option.impratio = options.impratio
    spec.option.noslip_iterations = options.noslip_iterations
    if implicit:
        spec.option.integrator = mj.mjtIntegrator.mjINT_IMPLICITFAST
    spec.compiler.degree = False  # ranges in radians
    spec.compiler.balanceinertia = True
    spec.compiler.boundmass, spec.compiler.boundinertia = 1e-4, 1e-9
    return spec


def _couplings(mj: Any, spec: Any, gripper: Gripper, options: SimOptions) -> list[str]:
    """Each mimic joint's equality ``q_mimic = offset + multiplier q_master``, or the hand's own tendon with play.

    Both as stiff as the contacts (MuJoCo's default 20 ms lets a jaw open). The tendon for a coupling whose
    follower is the mimic joint (the URDF's master the hand's actuated joint), at any end of its play (a
    follower graspopt couples at the middle is free across the whole play there, as on the hand). Returns the
    note on the tendons.
    """
    # a coupling whose tendon's follower comes first in the tree drives the follower in graspopt's model (its
    # URDF mimic is inverted) where the hand drives the other joint: through its play that would move, so it
    # stays an equality
    by_pair = {(t.follower, t.master): (name, t) for name, t in gripper.tendons.items()}
    tendons: list[str] = []
    for mm in gripper.mimic:
        tendon = by_pair.get((mm.name, mm.master))
        if tendon is not None:
            name, t = tendon
            fixed = spec.add_tendon(name=name, range=[t.lower, t.upper], limited=mj.mjtLimited.mjLIMITED_TRUE)
            fixed.solref_limit = [options.solref_s, 1.0]
            fixed.wrap_joint(t.follower, t.follower_coef)
            fixed.wrap_joint(t.master, t.master_coef)
            tendons.append(f"{name} ({t.lower:.4g} <= {t.follower_coef:.4g} {t.follower} + {t.master_coef:.4g} "
                           f"{t.master} <= {t.upper:.4g})")  # fmt: skip
            continue
        eq = spec.add_equality(type=mj.mjtEq.mjEQ_JOINT, name1=mm.name, name2=mm.master)
        coef = np.zeros(len(eq.data))
        coef[0], coef[1] = mm.offset, mm.multiplier
        eq.data = coef.tolist()
        eq.solref = [options.solref_s, 1.0]
    if not tendons:
        return []
    return [f"the hand's own coupling tendons, each coupled joint free across its play: {'; '.join(tendons)}"]


def _checked_stiffness(stiffness: FloatArray, gripper: Gripper) -> FloatArray:
    """The position actuators' ``kp``, one positive finite value per actuated joint.

    Raises:
        SimulationError: the wrong length, or a value not positive and finite.
    """
    kp = np.asarray(stiffness, float).ravel()
    if kp.shape != (gripper.nq,) or not np.all(np.isfinite(kp) & (kp > 0.0)):
        raise SimulationError(
            f"simulation: position actuators need a positive, finite stiffness per actuated joint "
            f"({gripper.nq}), got {kp.tolist()}",
            what="stiffness",
        )
    return kp


def _actuators(mj: Any, spec: Any, gripper: Gripper, kp: FloatArray | None) -> None:
    """One actuator per actuated joint: a torque motor (``kp`` None) or a position actuator, within its effort."""
    for c, name in enumerate(gripper.joint_names):
        act = spec.add_actuator(name=f"motor_{name}", target=name, trntype=mj.mjtTrn.mjTRN_JOINT)
        effort = float(gripper.effort[c])
        if kp is None:
            act.set_to_motor()
            act.ctrllimited = mj.mjtLimited.mjLIMITED_TRUE
            act.ctrlrange = [-effort, effort]
            continue
        act.set_to_position(kp=float(kp[c]), kv=0.0)  # kv once the posture's inertia is known
        act.ctrllimited = mj.mjtLimited.mjLIMITED_FALSE
        act.forcelimited = mj.mjtLimited.mjLIMITED_TRUE
        act.forcerange = [-effort, effort]


def add_object(mj: Any, spec: Any, shape: Shape, options: SimOptions, patches: list[FloatArray]) -> list[str]:
    """The object's free body: the problem's mass and centre of mass, the solid's inertia, its geoms (notes)."""
    obj = spec.worldbody.add_body(name="object")
    obj.add_freejoint(name="object_free")
    centroid, I_c = _solid_inertia(shape)
    d = shape.com_m - centroid
    J = I_c + shape.mass_kg * (float(d @ d) * np.eye(3) - np.outer(d, d))  # about the centre of mass
    obj.explicitinertial = True
    obj.mass, obj.ipos = shape.mass_kg, shape.com_m.tolist()
    obj.fullinertia = [J[0, 0], J[1, 1], J[2, 2], J[0, 1], J[0, 2], J[1, 2]]
    return _object_geoms(mj, spec, obj, shape, options, patches)


def _position_damping(mj: Any, scene: SimScene, kp: FloatArray) -> None:
    """The position actuators' ``kv = 2 zeta sqrt(kp M_jj)`` at the posture (module docstring), set in the model."""
    m, d = scene.model, scene.data
    inertia = np.zeros(len(kp))
    e, col = np.zeros(m.nv), np.zeros(m.nv)
    for c, dof in enumerate(scene.joint_dof):  # M e_j: the same call in every MuJoCo >= 3.3
        e[:] = 0.0
        e[dof] = 1.0
        mj.mj_mulM(m, d, col, e)
        inertia[c] = col[dof]
    kv = 2.0 * POSITION_DAMPING_RATIO * np.sqrt(kp * inertia)
    m.actuator_biasprm[scene.actuators, 2] = -kv
    scene.actuation, scene.kp, scene.kv = "position", kp.copy(), kv


def posed_data(
    mj: Any, model: Any, gripper: Gripper, q: FloatArray, prefix: str = ""
) -> tuple[Any, int, NDArray[np.int64], NDArray[np.int64]]:
    """A scene's data at the posture ``q``, the object at rest at the origin, and its addresses.

    ``prefix``: the hand's joints' names in the scene (``hand/`` for an MJCF hand's own model).

    Returns:
        ``(data, the object's free joint's qpos address, per coordinate its joint's qpos and dof addresses)``.
    """
    data = mj.MjData(model)
    A, b = gripper.joint_map
    for name, value in zip(gripper.model_joint_names, A @ np.asarray(q, float) + b, strict=True):
        data.qpos[model.joint(prefix + name).qposadr[0]] = value
    obj_adr = int(model.joint("object_free").qposadr[0])
    data.qpos[obj_adr : obj_adr + 7] = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]
    mj.mj_forward(model, data)
    joint_qpos = np.array([model.joint(prefix + n).qposadr[0] for n in gripper.joint_names], np.int64)
    joint_dof = np.array([model.joint(prefix + n).dofadr[0] for n in gripper.joint_names], np.int64)
    return data, obj_adr, joint_qpos, joint_dof


def overlap_notes(model: Any, data: Any, object_body: int, notes: list[str]) -> list[str]:
    """``notes``, and one on the hand and the object overlapping at the start by more than :data:`OVERLAP_NOTE_M`."""
    overlap = initial_overlap_m(model, data, object_body)
    if overlap <= OVERLAP_NOTE_M:
        return notes
    what = f"at the start the object's collision geometry overlaps the hand by {1e3 * overlap:.2g} mm"
    why = "a fingertip's own link may enter by 0.5 mm near its contact; a mesh's convex pieces bulge past its surface"
    return [*notes, f"{what} ({why}); MuJoCo pushes them apart"]


def hand_against_object(model: Any, geoms: list[int]) -> None:
    """The hand's colliding ``geoms`` collide with the object only (not with each other), as the scene's own.

    Their own contact priority, margin and gap go too: the object's geoms (priority 1) then set every contact's
    friction, condim, solref and solimp alone (:func:`contact_parameters`), and a contact is made at touch, as in
    graspopt's scene (a hand file's ``priority="1"`` would mix its friction in, a higher one replace the problem's;
    its ``margin`` would push the object before it is touched).
    """
    for g in geoms:
        if model.geom_contype[g] or model.geom_conaffinity[g]:
            model.geom_contype[g], model.geom_conaffinity[g] = _HAND_BITS, 0
            model.geom_priority[g], model.geom_margin[g], model.geom_gap[g] = 0, 0.0, 0.0


def initial_overlap_m(model: Any, data: Any, object_body: int) -> float:
    """The deepest penetration [m] between the hand and the object at the returned state (0: none)."""
    depth = 0.0
    for i in range(data.ncon):
        c = data.contact[i]
        if object_body in (model.geom_bodyid[c.geom1], model.geom_bodyid[c.geom2]):
            depth = max(depth, -float(c.dist))
    return depth


def _scene(mj: Any, model: Any, gripper: Gripper, q: FloatArray, object_body: int, notes: list[str]) -> SimScene:
    """The compiled scene set at the posture, with its addresses."""
    data, obj_adr, joint_qpos, joint_dof = posed_data(mj, model, gripper, q)
    notes = overlap_notes(model, data, object_body, notes)
    actuators = np.array([model.actuator(f"motor_{n}").id for n in gripper.joint_names], np.int64)
    hand = [b for b in range(model.nbody) if model.body(b).name.startswith("hand_")]
    tips = _tip_bodies(model, gripper)
    return SimScene(
        model, data, joint_qpos, joint_dof, actuators, object_body, obj_adr, hand, tips, data.qpos.copy(), notes
    )
