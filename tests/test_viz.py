"""The Meshcat scene and the standalone page, rendered in a real browser."""

from __future__ import annotations

import base64
import json
import re

import numpy as np
import pytest

pytest.importorskip("meshcat")
from graspopt import viz


@pytest.fixture(scope="module")
def solved(case_results):
    return {name: (res, gripper) for name, (res, gripper, _) in case_results.items()}


def _commands(page: str) -> list[dict]:
    import umsgpack

    raw = re.search(r"var graspoptCommands = (\[.*?\]);", page, re.S)
    assert raw is not None
    return [umsgpack.unpackb(base64.b64decode(b)) for b in json.loads(raw.group(1))]


def test_page_is_standalone_and_holds_the_scene(solved, tmp_path):
    res, gripper = solved["case1_force_and_weight"]
    page = viz.scene_html(res, gripper, title="case 1").replace("\n", " ")
    assert "MeshCat.Viewer" in page and "http://" not in page.split("<script>")[0]
    paths = {c["path"] for c in _commands(page)}
    for i in range(2):
        assert f"/meshcat/graspopt/contacts/contact_{i}/point" in paths
        assert f"/meshcat/graspopt/contacts/contact_{i}/force/shaft" in paths
        assert f"/meshcat/graspopt/contacts/contact_{i}/friction_cone" in paths
    assert "/meshcat/graspopt/object" in paths
    assert any(p.startswith("/meshcat/graspopt/postures/posture_1/visuals/") for p in paths)
    assert "force arrows: 1 N = " in page


def test_posture_root_carries_the_base_transform_and_visibility(solved):
    res, gripper = solved["case1_force_and_weight"]
    cmds = _commands(viz.scene_html(res, gripper))
    for k, post in enumerate(res.postures):
        path = f"/meshcat/graspopt/postures/posture_{k}"
        T = [c for c in cmds if c["type"] == "set_transform" and c["path"] == path]
        np.testing.assert_allclose(np.array(T[-1]["matrix"]).reshape(4, 4).T, post.base_transform, atol=1e-6)
        vis = [c for c in cmds if c["type"] == "set_property" and c["path"] == path and c["property"] == "visible"]
        assert vis[-1]["value"] is (k == 0)


def test_force_arrow_lengths_follow_the_scale(solved):
    res, _ = solved["case2_weight_only"]
    scale = viz.force_scale_m_per_N(res)
    L = res.problem.object.characteristic_length
    fmax = np.linalg.norm(res.contacts.forces_N, axis=1).max()
    assert 0.3 * L <= scale * fmax <= 0.8 * L + 1e-12
    assert scale * 1e3 in (0.1, 0.2, 0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 50.0)


def _strong_fraction(png) -> float:
    import matplotlib.image

    img = matplotlib.image.imread(png)[..., :3]
    sat = img.max(axis=2) - img.min(axis=2)
    return float(np.mean(sat > 0.25))


@pytest.mark.parametrize("name", ["case1_force_and_weight", "case2_weight_only"])
def test_page_renders_in_headless_chromium(solved, tmp_path, name):
    if viz.find_chromium() is None:
        pytest.skip("Chromium is not installed (Debian: apt-get install chromium); .ci/run installs it")
    res, gripper = solved[name]
    page = viz.write_html(res, tmp_path / f"{name}.html", gripper, title=name)
    empty = tmp_path / "empty.html"
    empty.write_text(viz.empty_scene_html())
    shot = viz.screenshot(page, tmp_path / f"{name}.png")
    blank = viz.screenshot(empty, tmp_path / "empty.png")
    full, none = _strong_fraction(shot), _strong_fraction(blank)
    assert none < 0.01
    assert full > 0.05, f"only {full:.3f} of the pixels are coloured"
    assert full > 10 * none + 0.02
