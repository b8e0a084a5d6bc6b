"""See the grasp: Meshcat scenes, live or as a standalone HTML page (the ``viz`` extra).

:mod:`~graspopt.viz.scene` draws a result into a Meshcat visualizer,
:mod:`~graspopt.viz.page` records it into a standalone page,
:mod:`~graspopt.viz.browser` renders pages to PNG in headless Chromium.
"""

from .browser import CHROMIUM_FLAGS, find_chromium, screenshot
from .page import empty_scene_html, scene_html, simulation_html, write_html
from .scene import ROOT, animate_trial, build_scene, force_scale_m_per_N, view

__all__ = [
    "CHROMIUM_FLAGS",
    "ROOT",
    "animate_trial",
    "build_scene",
    "empty_scene_html",
    "find_chromium",
    "force_scale_m_per_N",
    "scene_html",
    "screenshot",
    "simulation_html",
    "view",
    "write_html",
]
