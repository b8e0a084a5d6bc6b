"""See the grasp: Meshcat scenes, live or as a standalone HTML page.

The scene holds the object (translucent), the contact points, the contact
forces as arrows scaled to newtons (a scale arrow and the legend give the
scale), each friction cone as a translucent cone opening outwards along the
normal (a force arrow drawn from outside lies inside it), the torsional moment
as a ring where it is non-zero, and the gripper at each posture from its URDF
(Pinocchio's ``MeshcatVisualizer``), on a white background. Postures are nodes
``/graspopt/postures/posture_k``; only the best is visible at first, and the
viewer's scene tree (or the buttons of a standalone page) switches them.

A standalone page needs no server: the drawing commands are recorded as
Meshcat's own server records them and embedded with Meshcat's viewer script,
so the page opens offline in any browser. Needs the ``viz`` extra
(``pip install "graspopt[viz]"``).
"""

from __future__ import annotations

import base64
import html
import json
import logging
import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import GraspoptError
from .gripper import Gripper
from .objects import Box, Cylinder, Ellipsoid, Shape, SmoothShape, Sphere
from .result import GraspResult
from .rotations import rotation_between

FloatArray = NDArray[np.float64]

__all__ = [
    "ROOT",
    "build_scene",
    "empty_scene_html",
    "find_chromium",
    "force_scale_m_per_N",
    "scene_html",
    "screenshot",
    "view",
    "write_html",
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


def _meshcat() -> Any:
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
    return _round_down(0.8 * L / max(fmax, 1e-9))


def _arrow(vis: Any, tail: FloatArray, head: FloatArray, radius: float, color: int) -> None:
    mc = _meshcat()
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
    g = _meshcat().geometry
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
        Facts about the scene: ``scale_m_per_N``, ``postures`` (node names).
    """
    mc = _meshcat()
    g, tf = mc.geometry, mc.transformations
    shape = result.problem.object
    L = shape.characteristic_length
    root = vis[ROOT]
    root.delete()
    _white_background(vis)
    geom, T = _object_geometry(shape)
    root["object"].set_object(geom, g.MeshLambertMaterial(color=OBJECT_COLOR, opacity=0.4, transparent=True))
    root["object"].set_transform(T)
    scale = force_scale_m_per_N(result)
    c = result.contacts
    if c is not None:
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
                ring_r = 0.18 * L
                a1 = np.cross(n, [1.0, 0, 0] if abs(n[0]) < 0.9 else [0, 1.0, 0])
                a1 /= np.linalg.norm(a1)
                a2 = np.cross(n, a1)
                ang = np.linspace(0, 1.6 * math.pi, 40) * np.sign(t)
                ring = p + 0.1 * L * n + ring_r * (np.outer(np.cos(ang), a1) + np.outer(np.sin(ang), a2))
                node["torsion"].set_object(
                    g.Line(g.PointsGeometry(ring.T), g.LineBasicMaterial(color=TORSION_COLOR, linewidth=3))
                )
                tip, prev = ring[-1], ring[-2]
                _arrow(node["torsion_head"], prev - (tip - prev) * 3, tip, 0.015 * L, TORSION_COLOR)
        # the scale arrow: a round number of newtons
        fmax = float(np.linalg.norm(c.forces_N, axis=1).max()) if c.n_contacts else 1.0
        newtons = _round_down(fmax)
        origin = np.array([-1.6 * L, -1.6 * L, -1.3 * L])
        _arrow(
            root["legend"][f"scale_{newtons:g}_N"],
            origin,
            origin + np.array([newtons * scale, 0, 0]),
            0.02 * L,
            SCALE_COLOR,
        )
    profile_scale = 0.0
    if profile is not None:
        angles, alphas, e1, e2 = profile
        alphas = np.maximum(np.nan_to_num(np.asarray(alphas, float)), 0.0)
        profile_scale = 1.5 * L / max(float(alphas.max()), 1e-9)
        dirs = np.outer(np.cos(angles), e1) + np.outer(np.sin(angles), e2)
        curve = dirs * (alphas * profile_scale)[:, None]
        curve = np.vstack([curve, curve[:1]])
        root["capability_profile"].set_object(
            g.Line(g.PointsGeometry(curve.T), g.LineBasicMaterial(color=0x9467BD, linewidth=3))
        )
    names = []
    if result.postures:
        if gripper is None:
            gripper = Gripper(result.problem.gripper.urdf_path, result.problem.gripper.fingertips)
        import pinocchio as pin
        from pinocchio.visualize import MeshcatVisualizer

        visual = pin.buildGeomFromUrdf(gripper.model, str(gripper.urdf_path), pin.GeometryType.VISUAL)
        for k, post in enumerate(result.postures):
            name = f"{ROOT}/postures/posture_{k}"
            viz = MeshcatVisualizer(gripper.model, gripper.geometry, visual)
            viz.initViewer(viewer=vis, loadModel=False)
            viz.loadViewerModel(rootNodeName=name)
            viz.display(np.array([post.joints[j] for j in gripper.joint_names]))
            vis[name].set_transform(post.base_transform)
            vis[name].set_property("visible", k == 0)
            names.append(name)
    # a camera that frames the object and the hand: across the fingers' plane (the palm's
    # y axis), turned a little and raised, so both fingers show in profile
    look = np.array([1.0, -0.8, 0.0])
    if result.postures:
        y_palm = result.postures[0].base_transform[:3, 1]
        look = y_palm if y_palm[0] + y_palm[1] >= 0 else -y_palm
    look = look / np.linalg.norm(look)
    cos30, sin30 = math.cos(math.radians(30)), math.sin(math.radians(30))
    look = np.array([cos30 * look[0] - sin30 * look[1], sin30 * look[0] + cos30 * look[1], look[2] + 0.35])
    look /= np.linalg.norm(look)
    cam = 1.9 * (L + 0.5 * (gripper.size_m if gripper is not None else 0.0)) * look
    vis["/Cameras/default"].set_transform(tf.translation_matrix([0.0, 0.0, 0.0]))
    # Meshcat's camera frame is y-up: world (x, y, z) is (x, z, -y) there
    vis["/Cameras/default/rotated/<object>"].set_property("position", [cam[0], cam[2], -cam[1]])
    return {"scale_m_per_N": scale, "postures": names, "profile_m_per_N": profile_scale}


def _white_background(vis: Any) -> None:
    vis["/Background"].set_property("top_color", [1.0, 1.0, 1.0])
    vis["/Background"].set_property("bottom_color", [1.0, 1.0, 1.0])
    vis["/Grid"].set_property("visible", False)
    vis["/Axes"].set_property("visible", False)


def _round_down(x: float) -> float:
    """The largest of 1, 2, 5 x 10^k not above ``x``."""
    if x <= 0:
        return 1.0
    k = math.floor(math.log10(x))
    for m in (5.0, 2.0, 1.0):
        if m * 10**k <= x:
            return m * 10**k
    return 10.0**k  # pragma: no cover


class _Node:
    __slots__ = ("children", "object", "properties", "transform")

    def __init__(self) -> None:
        self.object: bytes | None = None
        self.transform: bytes | None = None
        self.properties: list[bytes] = []
        self.children: dict[str, _Node] = {}

    def find(self, path: list[str]) -> _Node:
        node = self
        for part in path:
            node = node.children.setdefault(part, _Node())
        return node

    def walk(self) -> Iterator[_Node]:
        yield self
        for child in self.children.values():
            yield from child.walk()


class _RecordingWindow:
    """Stands in for Meshcat's server: keeps the scene tree the commands build."""

    def __init__(self) -> None:
        self.tree = _Node()

    def send(self, command: Any) -> None:
        import umsgpack

        data = command.lower()
        path = [p for p in data["path"].split("/") if p]
        packed = umsgpack.packb(data)
        kind = data["type"]
        if kind == "set_object":
            node = self.tree.find(path)
            node.object, node.properties = packed, []
        elif kind == "set_transform":
            self.tree.find(path).transform = packed
        elif kind == "set_property":
            self.tree.find(path).properties.append(packed)
        elif kind == "delete":
            if path:
                self.tree.find(path[:-1]).children.pop(path[-1], None)
            else:
                self.tree = _Node()

    def commands(self) -> list[bytes]:
        out: list[bytes] = []
        for node in self.tree.walk():
            if node.object is not None:
                out.append(node.object)
            out.extend(node.properties)
            if node.transform is not None:
                out.append(node.transform)
        return out


_PAGE = """<!DOCTYPE html>
<html>
<head><meta charset="utf-8"><title>{title}</title>
<style>
body {{ margin: 0; font-family: sans-serif; }}
#meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
#graspopt-legend {{ position: absolute; left: 12px; bottom: 12px; background: rgba(255,255,255,0.9);
  border: 1px solid #bbb; border-radius: 4px; padding: 8px 10px; font-size: 13px; max-width: 46em; }}
#graspopt-legend button {{ margin: 4px 4px 0 0; }}
</style></head>
<body>
<div id="meshcat-pane"></div>
<div id="graspopt-legend">{legend}</div>
<script>{viewer_js}</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
var graspoptCommands = {commands};
graspoptCommands.forEach(function (b64) {{
  var raw = atob(b64), bytes = new Uint8Array(raw.length);
  for (var i = 0; i < raw.length; i++) {{ bytes[i] = raw.charCodeAt(i); }}
  viewer.handle_command_bytearray(bytes);
}});
function graspoptShowPosture(k, n) {{
  for (var i = 0; i < n; i++) {{
    viewer.set_property(["{root}", "postures", "posture_" + i], "visible", k < 0 || i === k);
  }}
}}
</script>
</body>
</html>
"""


def scene_html(
    result: GraspResult, gripper: Gripper | None = None, title: str = "graspopt", profile: tuple[Any, ...] | None = None
) -> str:
    """A standalone HTML page of ``result`` (opens offline in any browser); see :func:`build_scene`."""
    window = _RecordingWindow()
    vis = _meshcat().Visualizer(window=window)
    info = build_scene(vis, result, gripper, profile)
    c = result.contacts
    lines = [f"<b>{html.escape(title)}</b> &mdash; status <b>{html.escape(result.status)}</b>"]
    if c is not None:
        fmax = float(np.linalg.norm(c.forces_N, axis=1).max()) if c.n_contacts else 1.0
        lines.append(
            f"force arrows: 1 N = {info['scale_m_per_N'] * 1e3:g} mm (the black arrow is {_round_down(fmax):g} N); "
            f"red: contacts and forces on the object, blue: friction cones, green: torsion"
        )
    if profile is not None:
        lines.append(
            f"purple: capability profile, {1.5 * result.problem.object.characteristic_length * 1e3:.3g} mm from the "
            f"centre = {1.5 * result.problem.object.characteristic_length / info['profile_m_per_N']:.3g} N"
        )
    n = len(info["postures"])
    if n:
        best = result.postures[0]
        lines.append(f"best posture: max |tau| = {best.max_abs_torque:.4f} N m")
        buttons = "".join(
            f'<button onclick="graspoptShowPosture({k}, {n})">posture {k} ({result.postures[k].max_abs_torque:.4f} N m)'
            "</button>"
            for k in range(n)
        )
        lines.append(buttons + f'<button onclick="graspoptShowPosture(-1, {n})">all</button>')
    return _page(window, title, "<br>".join(lines))


def _page(window: _RecordingWindow, title: str, legend: str) -> str:
    """The standalone page: Meshcat's viewer script, the recorded commands and the legend."""
    viewer_js = (Path(_meshcat().__file__).parent / "viewer" / "dist" / "main.min.js").read_text(encoding="utf-8")
    commands = json.dumps([base64.b64encode(b).decode("ascii") for b in window.commands()])
    return _PAGE.format(
        title=html.escape(title),
        legend=legend,
        viewer_js=viewer_js.replace("</script>", "<\\/script>"),
        commands=commands,
        root=ROOT,
    )


def write_html(
    result: GraspResult,
    path: str | Path,
    gripper: Gripper | None = None,
    title: str = "graspopt",
    profile: tuple[Any, ...] | None = None,
) -> Path:
    """Write :func:`scene_html` to ``path``; returns the path."""
    out = Path(path)
    out.write_text(scene_html(result, gripper, title, profile), encoding="utf-8")
    return out


def view(result: GraspResult, gripper: Gripper | None = None) -> Any:
    """Open a live Meshcat viewer showing ``result``; returns the visualizer (its ``url()``)."""
    mc = _meshcat()
    vis = mc.Visualizer()
    build_scene(vis, result, gripper)
    log.info("Meshcat viewer at %s", vis.url())
    return vis


def empty_scene_html() -> str:
    """A standalone page with Meshcat's viewer and nothing in the scene (a reference)."""
    window = _RecordingWindow()
    _white_background(_meshcat().Visualizer(window=window))
    return _page(window, "empty", "")


#: the headless Chromium flags that render Meshcat's WebGL in software
CHROMIUM_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--virtual-time-budget=5000",
)


def find_chromium() -> str | None:
    """The path of a Chromium (or Chrome) executable, if there is one."""
    import shutil

    for name in ("chromium", "chromium-browser", "google-chrome", "chrome"):
        path = shutil.which(name)
        if path:
            return path
    return None


def screenshot(page: str | Path, png: str | Path, size: tuple[int, int] = (1024, 768), timeout_s: float = 120) -> Path:
    """Render a standalone page to PNG with headless Chromium.

    Raises:
        GraspoptError: no Chromium on this machine, or it failed.
    """
    import subprocess
    import tempfile

    exe = find_chromium()
    if exe is None:
        raise GraspoptError("no Chromium found (Debian: apt-get install chromium)")
    out = Path(png).resolve()
    with tempfile.TemporaryDirectory() as profile:
        cmd = [
            exe,
            *CHROMIUM_FLAGS,
            f"--user-data-dir={profile}",
            f"--screenshot={out}",
            f"--window-size={size[0]},{size[1]}",
            Path(page).resolve().as_uri(),
        ]
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s)
    if r.returncode != 0 or not out.is_file():
        raise GraspoptError(f"Chromium could not render {page}: exit {r.returncode}")
    return out
