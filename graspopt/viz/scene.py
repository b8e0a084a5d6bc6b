"""See the grasp: Meshcat scenes, live or as a standalone HTML page.

The scene holds the object (translucent), the contact points, the contact
forces as arrows scaled to newtons (a scale arrow and the legend give the
scale), each friction cone as a translucent cone opening outwards along the
normal (a force arrow drawn from outside lies inside it), the torsional moment
as a ring where it is non-zero, and the gripper at each posture drawn with its
URDF's visual geometry, meshes included (Pinocchio's ``MeshcatVisualizer``), on
a white background. Postures are nodes
``/graspopt/postures/posture_k``; only the best is visible at first, and the
viewer's scene tree (or the buttons of a standalone page) switches them.

A standalone page needs no server: the drawing commands are recorded as
Meshcat's own server records them and embedded with Meshcat's viewer script,
so the page opens offline in any browser. Needs the ``viz`` extra
(``pip install "graspopt[viz]"``).
"""

from __future__ import annotations

import logging
import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import GraspoptError
from ..hands.gripper import Gripper
from ..objects.mesh import MeshShape
from ..objects.placed import PlacedShape
from ..objects.shapes import Box, Cylinder, Ellipsoid, Shape, SmoothShape, Sphere
from ..results.grasp import GraspResult
from ..rotations import rotation_between

FloatArray = NDArray[np.float64]

__all__ = [
    "ROOT",
    "animate_trial",
    "build_scene",
    "force_scale_m_per_N",
    "meshcat_module",
    "round_down",
    "view",
    "white_background",
]

log = logging.getLogger(__name__)

#: root node of everything graspopt draws
ROOT = "graspopt"

OBJECT_COLOR = 0xE0A030
CONTACT_COLOR = 0xD62728
FORCE_COLOR = 0xD62728
CONE_COLOR = 0x1F77B4
TORSION_COLOR = 0x2CA02C
SCALE_COLOR = 0x222222


def meshcat_module() -> Any:
    """The ``meshcat`` package (the viz extra), or a GraspoptError saying how to install it."""
    try:
        import meshcat
        import meshcat.geometry
        import meshcat.transformations
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise GraspoptError('the viewer needs the viz extra: pip install "graspopt[viz]"') from exc
    return meshcat


def _rotation_y_to(d: FloatArray) -> FloatArray:
    """A rotation taking +y (Meshcat's cylinder axis) to the unit vector ``d``."""
    return rotation_between(np.array([0.0, 1.0, 0.0]), d)


def _pose(R: FloatArray, t: FloatArray) -> FloatArray:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    return T


def force_scale_m_per_N(result: GraspResult) -> float:
    """Arrow length per newton: a round number making the largest force about 0.8 L."""
    c = result.contacts
    L = result.problem.object.characteristic_length
    fmax = float(np.linalg.norm(c.forces_N, axis=1).max()) if c is not None and c.n_contacts else 1.0
    return round_down(0.8 * L / max(fmax, 1e-9))


def _arrow(vis: Any, tail: FloatArray, head: FloatArray, radius: float, color: int) -> None:
    mc = meshcat_module()
    g = mc.geometry
    d = head - tail
    length = float(np.linalg.norm(d))
    if length < 1e-12:
        return
    u = d / length
    head_len = min(0.35 * length, 6 * radius)
    shaft = length - head_len
    R = _rotation_y_to(u)
    mat = g.MeshLambertMaterial(color=color)
    vis["shaft"].set_object(g.Cylinder(shaft, radius), mat)
    vis["shaft"].set_transform(_pose(R, tail + u * shaft / 2))
    vis["head"].set_object(g.Cylinder(head_len, radius=0.0, radiusTop=0.0, radiusBottom=2.5 * radius), mat)
    vis["head"].set_transform(_pose(R, tail + u * (shaft + head_len / 2)))


def _object_geometry(shape: Shape) -> tuple[Any, FloatArray]:
    """The object as a Meshcat geometry and its pose in the object frame."""
    g = meshcat_module().geometry
    if isinstance(shape, PlacedShape):
        inner, T = _object_geometry(shape.base)
        return inner, _pose(shape.rotation, shape.translation_m) @ T
    if isinstance(shape, MeshShape):
        return g.TriangularMeshGeometry(shape.vertices_m, shape.faces), np.eye(4)
    if isinstance(shape, Sphere):
        return g.Sphere(shape.radius_m), np.eye(4)
    if isinstance(shape, Box):
        return g.Box(shape.size_m.tolist()), np.eye(4)
    if isinstance(shape, Cylinder):
        return g.Cylinder(shape.height_m, shape.radius_m), _pose(_rotation_y_to(np.array([0.0, 0.0, 1.0])), np.zeros(3))
    if isinstance(shape, Ellipsoid):
        return g.Ellipsoid(shape.radii_m.tolist()), np.eye(4)
    assert isinstance(shape, SmoothShape)
    # any other smooth shape: a triangle mesh of its surface on a polar grid
    nt, nph = 48, 96
    th = np.linspace(0, math.pi, nt)
    ph = np.linspace(0, 2 * math.pi, nph, endpoint=False)
    T, P = np.meshgrid(th, ph, indexing="ij")
    d = np.stack([np.sin(T) * np.cos(P), np.sin(T) * np.sin(P), np.cos(T)], -1).reshape(-1, 3)
    d = np.where(np.linalg.norm(d, axis=1, keepdims=True) < 1e-12, [0.0, 0.0, 1.0], d)
    verts = d / shape.h(d)[:, None]
    faces = []
    for i in range(nt - 1):
        for j in range(nph):
            a, b = i * nph + j, i * nph + (j + 1) % nph
            c, e = a + nph, b + nph
            faces += [[a, c, b], [b, c, e]]
    return g.TriangularMeshGeometry(verts, np.array(faces)), np.eye(4)


def build_scene(
    vis: Any, result: GraspResult, gripper: Gripper | None = None, profile: tuple[Any, ...] | None = None
) -> dict[str, Any]:
    """Draw ``result`` into a Meshcat visualizer (live or recording).

    Args:
        vis: a ``meshcat.Visualizer``.
        result: the grasp to show.
        gripper: the gripper of the postures (loaded from the problem if None).
        profile: ``(angles, alphas, e1, e2)``, a capability profile to draw as a
            closed curve about the object (radius proportional to alpha).

    Returns:
        Facts about the scene: ``scale_m_per_N``, ``postures`` (node names), ``profile_m_per_N``.
    """
    g = meshcat_module().geometry
    shape = result.problem.object
    root = vis[ROOT]
    root.delete()
    white_background(vis)
    geom, T = _object_geometry(shape)
    root["object"].set_object(geom, g.MeshLambertMaterial(color=OBJECT_COLOR, opacity=0.4, transparent=True))
    root["object"].set_transform(T)
    scale = force_scale_m_per_N(result)
    if result.contacts is not None:
        _draw_contacts(root, result, scale)
    profile_scale = _draw_profile(root, profile, shape.characteristic_length) if profile is not None else 0.0
    if result.postures and gripper is None:
        gripper = Gripper.from_spec(result.problem.gripper)
    names = _draw_postures(vis, result, gripper) if result.postures and gripper is not None else []
    _set_camera(vis, result, gripper)
    return {"scale_m_per_N": scale, "postures": names, "profile_m_per_N": profile_scale}


def _draw_contacts(root: Any, result: GraspResult, scale: float) -> None:
    """Contact points, force arrows to scale, friction cones, torsion rings and the scale arrow."""
    mc = meshcat_module()
    g, tf = mc.geometry, mc.transformations
    c = result.contacts
    assert c is not None
    L = result.problem.object.characteristic_length
    mu = result.problem.contact.mu if result.problem.contact.effective_kind != "frictionless" else 0.0
    for i in range(c.n_contacts):
        node = root["contacts"][f"contact_{i}"]
        p, n, f = c.points_m[i], c.normals[i], c.forces_N[i]
        node["point"].set_object(g.Sphere(0.05 * L), g.MeshLambertMaterial(color=CONTACT_COLOR))
        node["point"].set_transform(tf.translation_matrix(p))
        _arrow(node["force"], p - scale * f, p, 0.025 * L, FORCE_COLOR)
        if mu > 0:
            h = 0.5 * L
            cone = g.Cylinder(h, radius=0.0, radiusTop=mu * h, radiusBottom=0.0)
            node["friction_cone"].set_object(
                cone, g.MeshLambertMaterial(color=CONE_COLOR, opacity=0.25, transparent=True)
            )
            node["friction_cone"].set_transform(_pose(_rotation_y_to(n), p + n * h / 2))
        t = float(c.torsions_Nm[i])
        if abs(t) > 1e-9 * max(1.0, float(np.linalg.norm(f))):
            _torsion_ring(node, p, n, t, L)
    # the scale arrow: a round number of newtons
    newtons = round_down(float(np.linalg.norm(c.forces_N, axis=1).max()) if c.n_contacts else 1.0)
    origin = np.array([-1.6 * L, -1.6 * L, -1.3 * L])
    end = origin + np.array([newtons * scale, 0, 0])
    _arrow(root["legend"][f"scale_{newtons:g}_N"], origin, end, 0.02 * L, SCALE_COLOR)


def _torsion_ring(node: Any, p: FloatArray, n: FloatArray, t: float, L: float) -> None:
    """An arc about the normal, turning with the torsion's sign, with an arrow head."""
    g = meshcat_module().geometry
    a1 = np.cross(n, [1.0, 0, 0] if abs(n[0]) < 0.9 else [0, 1.0, 0])
    a1 /= np.linalg.norm(a1)
    a2 = np.cross(n, a1)
    ang = np.linspace(0, 1.6 * math.pi, 40) * np.sign(t)
    ring = p + 0.1 * L * n + 0.18 * L * (np.outer(np.cos(ang), a1) + np.outer(np.sin(ang), a2))
    node["torsion"].set_object(g.Line(g.PointsGeometry(ring.T), g.LineBasicMaterial(color=TORSION_COLOR, linewidth=3)))
    tip, prev = ring[-1], ring[-2]
    _arrow(node["torsion_head"], prev - (tip - prev) * 3, tip, 0.015 * L, TORSION_COLOR)


def _draw_profile(root: Any, profile: tuple[Any, ...], L: float) -> float:
    """A capability profile as a closed curve about the object; returns its scale [m/N]."""
    g = meshcat_module().geometry
    angles, alphas, e1, e2 = profile
    alphas = np.maximum(np.nan_to_num(np.asarray(alphas, float), posinf=0.0), 0.0)
    profile_scale = 1.5 * L / max(float(alphas.max()), 1e-9)
    dirs = np.outer(np.cos(angles), e1) + np.outer(np.sin(angles), e2)
    curve = dirs * (alphas * profile_scale)[:, None]
    curve = np.vstack([curve, curve[:1]])
    root["capability_profile"].set_object(
        g.Line(g.PointsGeometry(curve.T), g.LineBasicMaterial(color=0x9467BD, linewidth=3))
    )
    return profile_scale


def _draw_postures(vis: Any, result: GraspResult, gripper: Gripper) -> list[str]:
    """The gripper at each posture (Pinocchio's MeshcatVisualizer), the best one visible.

    The hand is drawn from its URDF's visual geometry as the gripper loaded it
    (:meth:`~graspopt.hands.gripper.Gripper.visual_geometry`: ``package://``
    meshes resolved, a hand cut out of a robot at its root link).
    """
    from pinocchio.visualize import MeshcatVisualizer

    visual = gripper.visual_geometry()
    names = []
    for k, post in enumerate(result.postures):
        name = f"{ROOT}/postures/posture_{k}"
        viz = MeshcatVisualizer(gripper.model, gripper.geometry, visual)
        viz.initViewer(viewer=vis, loadModel=False)
        viz.loadViewerModel(rootNodeName=name)
        viz.display(post.q)
        vis[name].set_transform(post.base_transform)
        vis[name].set_property("visible", k == 0)
        names.append(name)
    return names


def _view_direction(result: GraspResult) -> FloatArray:
    """Across the grasp: normal to the approach (base to object) and to the contacts' widest spread."""
    look = np.array([1.0, -0.8, 0.0])
    if not result.postures:
        return look
    base_T = result.postures[0].base_transform
    approach = -base_T[:3, 3]
    c = result.contacts
    if c is not None and c.n_contacts >= 2 and np.linalg.norm(approach) > 1e-9:
        P = c.points_m - c.points_m.mean(axis=0)
        look = np.cross(approach, np.linalg.svd(P)[2][0])
    if np.linalg.norm(look) < 1e-9 * max(1.0, float(np.linalg.norm(approach))):
        look = base_T[:3, 1]
    return look if look[0] + look[1] >= 0 else -look


def _set_camera(vis: Any, result: GraspResult, gripper: Gripper | None) -> None:
    """A camera across the grasp (:func:`_view_direction`), turned a little and raised."""
    tf = meshcat_module().transformations
    look = _view_direction(result)
    look = look / np.linalg.norm(look)
    cos30, sin30 = math.cos(math.radians(30)), math.sin(math.radians(30))
    look = np.array([cos30 * look[0] - sin30 * look[1], sin30 * look[0] + cos30 * look[1], look[2] + 0.35])
    look /= np.linalg.norm(look)
    L = result.problem.object.characteristic_length
    cam = 1.9 * (L + 0.5 * (gripper.size_m if gripper is not None else 0.0)) * look
    vis["/Cameras/default"].set_transform(tf.translation_matrix([0.0, 0.0, 0.0]))
    # Meshcat's camera frame is y-up: world (x, y, z) is (x, z, -y) there
    vis["/Cameras/default/rotated/<object>"].set_property("position", [cam[0], cam[2], -cam[1]])


def white_background(vis: Any) -> None:
    """A white background, no grid and no axes."""
    vis["/Background"].set_property("top_color", [1.0, 1.0, 1.0])
    vis["/Background"].set_property("bottom_color", [1.0, 1.0, 1.0])
    vis["/Grid"].set_property("visible", False)
    vis["/Axes"].set_property("visible", False)


def round_down(x: float) -> float:
    """The largest of 1, 2, 5 x 10^k not above ``x``."""
    if x <= 0:
        return 1.0
    k = math.floor(math.log10(x))
    for m in (5.0, 2.0, 1.0):
        if m * 10**k <= x:
            return m * 10**k
    return 10.0**k  # pragma: no cover


def view(result: GraspResult, gripper: Gripper | None = None) -> Any:
    """Open a live Meshcat viewer showing ``result``; returns the visualizer (its ``url()``)."""
    mc = meshcat_module()
    vis = mc.Visualizer()
    build_scene(vis, result, gripper)
    log.info("Meshcat viewer at %s", vis.url())
    return vis


def animate_trial(vis: Any, result: GraspResult, trial: Any, fps: int = 30) -> None:
    """Meshcat animation of the object as a simulated ``trial`` (a :class:`graspopt.sim.Trial`) moved it."""
    mc = meshcat_module()
    from meshcat.animation import Animation

    _, T_geom = _object_geometry(result.problem.object)
    anim = Animation(default_framerate=fps)
    times = np.asarray(trial.times_s, float)
    n = max(2, math.ceil(float(times[-1]) * fps) + 1) if len(times) else 0
    for frame in range(n):
        k = int(np.argmin(np.abs(times - frame / fps)))
        pose = np.asarray(trial.poses[k], float)
        T = mc.transformations.quaternion_matrix(pose[3:7])
        T[:3, 3] = pose[:3]
        with anim.at_frame(vis, frame) as f:
            f[f"{ROOT}/object"].set_transform(T @ T_geom)
    vis.set_animation(anim, play=True, repetitions=1)
