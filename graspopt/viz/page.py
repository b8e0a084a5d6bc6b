"""Standalone pages: a Meshcat scene recorded without a server, with Meshcat's viewer script.

The drawing commands are recorded as Meshcat's own server records them and
embedded with its viewer script, so the page opens offline in any browser.
Needs the ``viz`` extra (``pip install "graspopt[viz]"``).
"""

from __future__ import annotations

import base64
import html
import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from ..hands.gripper import Gripper
from ..results.grasp import GraspResult
from .scene import ROOT, animate_trial, build_scene, meshcat_module, round_down, white_background

__all__ = ["empty_scene_html", "scene_html", "simulation_html", "write_html"]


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
        self.animations: list[bytes] = []

    def send(self, command: Any) -> None:
        import umsgpack

        data = command.lower()
        if data["type"] == "set_animation":  # replayed after the scene tree
            self.animations.append(umsgpack.packb(data))
            return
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
        return out + self.animations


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
    vis = meshcat_module().Visualizer(window=window)
    info = build_scene(vis, result, gripper, profile)
    c = result.contacts
    lines = [f"<b>{html.escape(title)}</b> &mdash; status <b>{html.escape(result.status)}</b>"]
    if c is not None:
        fmax = float(np.linalg.norm(c.forces_N, axis=1).max()) if c.n_contacts else 1.0
        lines.append(
            f"force arrows: 1 N = {info['scale_m_per_N'] * 1e3:g} mm (the black arrow is {round_down(fmax):g} N); "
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
    viewer_js = (Path(meshcat_module().__file__).parent / "viewer" / "dist" / "main.min.js").read_text(encoding="utf-8")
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


def empty_scene_html() -> str:
    """A standalone page with Meshcat's viewer and nothing in the scene (a reference)."""
    window = _RecordingWindow()
    white_background(meshcat_module().Visualizer(window=window))
    return _page(window, "empty", "")


#: the headless Chromium flags that render Meshcat's WebGL in software


def simulation_html(
    result: GraspResult, report: Any, gripper: Gripper | None = None, trial: int = 0, title: str = "graspopt"
) -> str:
    """A standalone page of ``result`` with the object moving as one trial of ``report`` (a ``SimReport``) did."""
    window = _RecordingWindow()
    vis = meshcat_module().Visualizer(window=window)
    build_scene(vis, result, gripper)
    tr = report.trials[trial]
    animate_trial(vis, result, tr)
    verdict = "holds" if tr.held else "falls"
    legend = (
        f"<b>{html.escape(title)}</b> &mdash; simulation ({html.escape(report.protocol)}): "
        f"{html.escape(tr.name)} <b>{verdict}</b>: moved {1e3 * tr.max_displacement_m:.3g} mm, "
        f"turned {tr.max_rotation_deg:.3g} deg (play it with the animation controls)"
    )
    return _page(window, title, legend)
