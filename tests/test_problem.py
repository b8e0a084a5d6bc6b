"""Problem files: defaults filled in, every bad field named."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from graspopt import Problem, ProblemError, load_problem
from graspopt.model.cases import CASE_STUDIES, case_study

BAD_DIR = Path(__file__).parent / "bad_problems"
#: files whose gripper is bad: the problem loads, the gripper does not (tests/test_cli.py); the field each names
GRIPPER_BAD_FIELD = {
    "missing_urdf.toml": "gripper.urdf",
    "broken_urdf.toml": "gripper.urdf",
    "unknown_fingertip.toml": "gripper.fingertips",
    "unknown_root_link.toml": "gripper.root_link",
    "tip_on_root.toml": "gripper.fingertips",
    "unknown_link.toml": "gripper.fingertips",
    "unknown_effort_joint.toml": "gripper.effort",
    "continuous_joint.toml": "gripper.urdf",
    "missing_mesh.toml": "gripper.urdf",
    "missing_package.toml": "gripper.package_dirs",
}
GRIPPER_BAD = set(GRIPPER_BAD_FIELD)
BAD = sorted(p for p in BAD_DIR.iterdir() if p.suffix in (".toml", ".json") and p.name not in GRIPPER_BAD)

#: the field each bad file must name in its message
EXPECTED_FIELD = {
    "nan_radius.toml": "object.radius",
    "inf_weight.toml": "object.weight",
    "negative_radius.toml": "object.radius",
    "zero_size.toml": "object.size[1]",
    "negative_mu.toml": "contact.mu",
    "safety_below_one.toml": "contact.safety",
    "string_for_number.toml": "object.radius",
    "string_in_vector.toml": "task.force[1]",
    "short_force.toml": "task.force",
    "long_gravity.toml": "task.gravity",
    "unknown_shape.toml": "object.shape",
    "unknown_key.toml": "object.colour",
    "unknown_table.toml": "tasks",
    "unknown_model.toml": "contact.model",
    "mass_and_weight.toml": "object",
    "no_mass.toml": "object",
    "missing_object.toml": "object",
    "missing_size.toml": "object.height",
    "empty.toml": "",
    "not_toml.toml": "",
    "not_json.json": "",
    "json_nan.json": "object.radius",
    "unknown_stability.toml": "solve.stability",
    "negative_distance.toml": "solve.min_contact_distance",
    "seed_float.toml": "solve.seed",
    "too_few_contacts.toml": "solve.contacts",
    "bad_exponents.toml": "object.exponents[0]",
    "spherical_box.toml": "solve.coordinates",
    "fingertips_not_list.toml": "gripper.fingertips",
    "bool_for_number.toml": "object.radius",
    "zero_direction.toml": "task.maximize_force",
    "weight_no_gravity.toml": "object.weight",
    "unknown_preset.toml": "gripper.preset",
    "fingertip_bad_radius.toml": "gripper.fingertips[0].radius",
    "fingertip_zero_normal.toml": "gripper.fingertips[0].normal",
    "pad_without_normal.toml": "gripper.fingertips[1].normal",
    "fingertip_unknown_key.toml": "gripper.fingertips[0].colour",
    "unknown_finger.toml": "gripper.fingers[1]",
    "negative_effort.toml": "gripper.effort.finger_1_joint_1",
    "zero_stiffness.toml": "gripper.stiffness.finger_1_joint_2",
    "bad_assignment.toml": "gripper.assignment",
    "missing_package_dir.toml": "gripper.package_dirs[0]",
}


def test_every_bad_file_has_an_expected_field():
    assert {p.name for p in BAD} <= set(EXPECTED_FIELD)
    assert len(BAD) >= 25


@pytest.mark.parametrize("path", BAD, ids=lambda p: p.name)
def test_bad_problem_files_raise_a_problem_error_naming_the_field(path):
    with pytest.raises(ProblemError) as exc:
        load_problem(path)
    assert exc.value.field == EXPECTED_FIELD[path.name]
    assert "\n" not in str(exc.value)


@pytest.mark.parametrize("name", sorted(GRIPPER_BAD), ids=str)
def test_bad_hands_load_as_problems_and_fail_as_grippers_naming_the_field(name):
    from graspopt import GripperError
    from graspopt.hands.gripper import Gripper

    problem = load_problem(BAD_DIR / name)
    with pytest.raises(GripperError) as exc:
        Gripper.from_spec(problem.gripper)
    assert exc.value.field == GRIPPER_BAD_FIELD[name]
    assert str(exc.value).startswith(GRIPPER_BAD_FIELD[name]) and "\n" not in str(exc.value)


def test_defaults_are_filled_in(tmp_path):
    f = tmp_path / "p.toml"
    f.write_text('[object]\nshape = "sphere"\nradius = 0.05\nweight = 5.0\n')
    d = load_problem(f).to_dict()
    assert d["object"]["mass"] == pytest.approx(5.0 / 9.81)
    assert d["task"]["gravity"] == [0.0, 0.0, -9.81]
    assert d["contact"] == {"model": "soft", "mu": 0.9, "torsion": 0.005, "safety": 1.25, "limit_surface": "elliptic"}
    assert d["solve"]["stability"] == "force_closure"
    assert d["solve"]["min_normal_force"] == "auto" and d["solve"]["wrench_margin"] == 0.0
    assert d["solve"]["min_contact_distance"] == 0.01
    assert d["gripper"]["fingertips"] == [
        {"frame": "finger_1_tip", "radius": 0.003},
        {"frame": "finger_2_tip", "radius": 0.003},
    ]
    assert Path(d["gripper"]["urdf"]).is_absolute()


def test_toml_and_json_give_the_same_problem(tmp_path):
    data = {"object": {"shape": "box", "size": [0.1, 0.05, 0.04], "mass": 0.4}, "task": {"moment": [0, 0.1, 0]}}
    (tmp_path / "p.json").write_text(json.dumps(data))
    (tmp_path / "p.toml").write_text(
        '[object]\nshape = "box"\nsize = [0.1, 0.05, 0.04]\nmass = 0.4\n[task]\nmoment = [0, 0.1, 0]\n'
    )
    assert load_problem(tmp_path / "p.json").to_dict() == load_problem(tmp_path / "p.toml").to_dict()


def test_weight_uses_the_given_gravity():
    p = Problem.from_dict(
        {"object": {"shape": "sphere", "radius": 0.1, "weight": 10.0}, "task": {"gravity": [0, 0, -5]}}
    )
    assert p.object.mass_kg == pytest.approx(2.0)
    np.testing.assert_allclose(p.task.external_wrench(p.object.mass_kg), [0, 0, -10, 0, 0, 0])


def test_relative_urdf_paths_resolve_against_the_problem_file(tmp_path):
    f = tmp_path / "p.toml"
    f.write_text(
        '[object]\nshape = "sphere"\nradius = 0.05\nmass = 1.0\n'
        '[gripper]\nurdf = "hands/my.urdf"\nfingertips = ["a", "b"]\n'
    )
    assert load_problem(f).gripper.urdf == str((tmp_path / "hands" / "my.urdf").resolve())


def test_case_studies_match_the_paper():
    for name in CASE_STUDIES:
        p = case_study(name)
        assert p.object.kind == "sphere" and p.object.radius_m == 0.05
        assert p.object.mass_kg * 9.81 == pytest.approx(5.0)
        assert (p.contact.kind, p.contact.mu, p.contact.torsion_m) == ("soft", 0.9, 0.005)
    np.testing.assert_array_equal(case_study("case1_force_and_weight").task.force_N, [0, 10, 0])
    np.testing.assert_array_equal(case_study("case2_weight_only").task.force_N, [0, 0, 0])


def _gripper(table: dict) -> Problem:
    return Problem.from_dict({"object": {"shape": "sphere", "radius": 0.03, "mass": 0.1}, "gripper": table})


def test_fingertip_tables_and_their_round_trip(tmp_path):
    from graspopt.model.hand import FingertipSpec

    tips = [
        "finger_1_tip",
        {"name": "b", "frame": "finger_2_tip", "radius": 0.004},
        {"link": "finger_1_distal", "point": [0, 0, 0.01], "normal": [0, 2, 0]},
        {
            "link": "finger_2_distal",
            "point": [0, 0, 0.01],
            "normal": [0, 0, 1],
            "size": [0.01, 0.02],
            "axis": [0, 1, 0],
        },
    ]
    g = _gripper({"fingertips": tips, "effort": {"finger_1_joint_1": 0.2}, "assignment": [3, 2, 1, 0]}).gripper
    assert [t.kind for t in g.fingertips] == ["frame", "sphere", "point", "pad"]
    assert g.fingertip_names == ("finger_1_tip", "b", "finger_1_distal", "finger_2_distal")
    assert g.fingertips[2].normal == (0.0, 1.0, 0.0)  # made unit
    u, v = g.fingertips[3].pad_axes()
    np.testing.assert_allclose([u, v], [[0, 1, 0], [-1, 0, 0]], atol=1e-15)  # v = n x u
    d = g.to_dict()
    assert d["fingertips"][0] == "finger_1_tip" and d["effort"] == {"finger_1_joint_1": 0.2}
    again = _gripper(json.loads(json.dumps(d))).gripper
    assert again.fingertips == g.fingertips and again.effort == g.effort and again.assignment == (3, 2, 1, 0)
    assert FingertipSpec.parse("x", {"frame": "f"}) == FingertipSpec(frame="f")


def test_default_gripper_table_is_the_paper_hand_with_round_tips():
    """The bundled hand's distal links end in 3 mm spheres centred on the tip frames (two_finger_urdf's default)."""
    assert _gripper({}).gripper.to_dict() == {
        "urdf": str(Path(__file__).resolve().parents[1] / "graspopt" / "urdf" / "two_finger.urdf"),
        "fingertips": [{"frame": "finger_1_tip", "radius": 0.003}, {"frame": "finger_2_tip", "radius": 0.003}],
    }


def test_presets_fill_the_table_and_fingers_pick_a_subset():
    pytest.importorskip("graspopt.model.presets")
    from graspopt.model.hand import example_robot_data_dir

    if example_robot_data_dir() is None:
        pytest.skip("example-robot-data (graspopt[hands]) is not installed")
    p = _gripper({"preset": "allegro_right", "fingers": ["thumb", "index"], "effort": {"joint_1.0": 0.5}})
    g = p.gripper
    assert g.preset == "allegro_right" and g.fingertip_names == ("thumb", "index")
    assert [t.frame for t in g.fingertips] == ["link_15.0_tip", "link_3.0_tip"]
    assert [t.radius_m for t in g.fingertips] == [0.012, 0.012]
    assert Path(g.urdf).name == "allegro_right_hand.urdf" and Path(g.urdf).is_file()
    assert p.solve.stage1.n_contacts == 2 and p.solve.posture
    assert _gripper(g.to_dict()).gripper == g
    assert "urdf" not in g.canonical_dict() and g.canonical_dict()["preset"] == "allegro_right"
    dex = _gripper({"preset": "dex3_left"}).gripper
    assert dex.root_link == "left_hand_palm_link" and dex.fingertip_names == ("thumb", "index", "middle")
    assert _gripper({"preset": "two_finger"}).gripper.fingertips == _gripper({}).gripper.fingertips
