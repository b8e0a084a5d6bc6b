"""The Meshcat scene and the standalone page, rendered in a real browser."""

from __future__ import annotations

import base64
import json
import re

import numpy as np
import pytest

pytest.importorskip("meshcat")
from graspopt import viz
from graspopt.model.hand import example_robot_data_dir

#: the bundled hand's fingertips: spheres of the link radius on the tip frames
ROUND_TIPS = tuple({"frame": f"finger_{k}_tip", "radius": 0.003} for k in (1, 2))


@pytest.fixture(scope="module")
def solved(case_results):
    """Both case studies with the bundled, round-tipped paper hand (the session's): name -> (GraspResult, Gripper)."""
    out = {}
    for name, (res, gripper, _) in case_results.items():
        assert [t.to_value() for t in res.problem.gripper.fingertips] == list(ROUND_TIPS)  # the premise
        out[name] = (res, gripper)
    return out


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


@pytest.fixture(scope="module")
def blank_fraction(tmp_path_factory) -> float:
    """The coloured share of the empty scene's screenshot (taken once: the same page for every case)."""
    if viz.find_chromium() is None:
        pytest.skip("Chromium is not installed (Debian: apt-get install chromium); .ci/run installs it")
    folder = tmp_path_factory.mktemp("empty")
    empty = folder / "empty.html"
    empty.write_text(viz.empty_scene_html())
    return _strong_fraction(viz.screenshot(empty, folder / "empty.png"))


@pytest.mark.parametrize("name", ["case1_force_and_weight"])  # case 2's page is drawn by the same code
def test_page_renders_in_headless_chromium(solved, blank_fraction, tmp_path, name):
    res, gripper = solved[name]
    page = viz.write_html(res, tmp_path / f"{name}.html", gripper, title=name)
    shot = viz.screenshot(page, tmp_path / f"{name}.png")
    full, none = _strong_fraction(shot), blank_fraction
    assert none < 0.01
    assert full > 0.05, f"only {full:.3f} of the pixels are coloured"
    assert full > 10 * none + 0.02


def _panda_grasp():
    """The Panda hand (cut out of panda.urdf, package:// meshes) holding a 50 mm cube between its pads,
    checked by coal; the result built by hand from that posture."""
    from graspopt.checks.posture import (
        HAND_ENTRY_TOL_M,
        TIP_ENTRY_TOL_M,
        finger_distances,
        hand_clearance,
        touch_depths,
    )
    from graspopt.hands.gripper import Gripper
    from graspopt.model.problem import Problem
    from graspopt.results.grasp import GraspResult
    from graspopt.results.posture import PostureResult

    problem = Problem.from_dict(
        {"object": {"shape": "box", "size": [0.05, 0.05, 0.05], "weight": 3.0}, "gripper": {"preset": "panda_hand"}}
    )
    g = Gripper.from_spec(problem.gripper)
    q = np.array([0.025 + 0.00002])  # the pads (0.02 mm inside the rubber boxes) 50 mm apart
    pads = g.pin_tip_positions(np.eye(4), q)
    R = np.diag([1.0, -1.0, -1.0])  # the hand above the cube, fingers down
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, -R @ pads.mean(axis=0)
    np.testing.assert_allclose(np.abs(g.pin_tip_positions(T, q)[:, 1]), 0.025, atol=1e-9)
    assert hand_clearance(g, problem.object, T, q) > -HAND_ENTRY_TOL_M
    assert max(touch_depths(g, problem.object, T, q)) <= TIP_ENTRY_TOL_M
    assert min(d for _, _, d in finger_distances(g, q)) > 0
    post = PostureResult.from_transform(
        T,
        joint_names=tuple(g.joint_names),
        q=q,
        tau_Nm=np.zeros(1),
        effort_Nm=g.effort,
        assignment=[0, 1],
        fingertip_error_m=0.0,
        clearance_m=hand_clearance(g, problem.object, T, q),
        manipulability=[1.0, 1.0],
    )
    return GraspResult("success", "", problem, postures=[post]), GraspResult("success", "", problem), g


def _non_white(png) -> float:
    import matplotlib.image

    img = matplotlib.image.imread(png)[..., :3]
    return float(np.mean(img.min(axis=2) < 0.9))


@pytest.mark.skipif(example_robot_data_dir() is None, reason="example-robot-data is not installed")
def test_a_preset_hand_is_drawn_with_its_meshes(tmp_path):
    """The Panda hand's visual meshes (package://, the hand cut out of the arm) are in the page and on screen."""
    with_hand, without, gripper = _panda_grasp()
    cmds = _commands(viz.scene_html(with_hand, gripper))
    meshes = [
        c
        for c in cmds
        if c["type"] == "set_object" and c["path"].startswith("/meshcat/graspopt/postures/posture_0/visuals/")
    ]
    names = {m["path"].rsplit("/", 1)[-1] for m in meshes}
    assert {"panda_hand_0", "panda_leftfinger_0", "panda_rightfinger_0"} <= names
    # the meshes themselves travel in the page (Collada here), not a path to them
    for m in meshes:
        assert m["object"]["object"]["type"] == "_meshfile_object"
        assert m["object"]["object"]["format"] == "dae" and len(m["object"]["object"]["data"]) > 10_000
    if viz.find_chromium() is None:
        pytest.skip("Chromium is not installed (Debian: apt-get install chromium); .ci/run installs it")
    shots = {}
    for label, res in (("hand", with_hand), ("cube", without)):
        page = viz.write_html(res, tmp_path / f"{label}.html", gripper, title=label)
        shots[label] = _non_white(viz.screenshot(page, tmp_path / f"{label}.png"))
    # the same camera and cube; the hand covers a good share of the picture more
    assert shots["hand"] > shots["cube"] + 0.03, shots
