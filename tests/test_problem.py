"""Problem files: defaults filled in, every bad field named."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from graspopt import Problem, ProblemError, load_problem
from graspopt.model.cases import CASE_STUDIES, case_study

BAD_DIR = Path(__file__).parent / "bad_problems"
#: files whose gripper is bad: the problem loads, the gripper does not (tests/test_cli.py)
GRIPPER_BAD = {"missing_urdf.toml", "broken_urdf.toml", "unknown_fingertip.toml"}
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


def test_defaults_are_filled_in(tmp_path):
    f = tmp_path / "p.toml"
    f.write_text('[object]\nshape = "sphere"\nradius = 0.05\nweight = 5.0\n')
    d = load_problem(f).to_dict()
    assert d["object"]["mass"] == pytest.approx(5.0 / 9.81)
    assert d["task"]["gravity"] == [0.0, 0.0, -9.81]
    assert d["contact"] == {"model": "soft", "mu": 0.9, "torsion": 0.005, "safety": 1.25, "limit_surface": "decoupled"}
    assert d["solve"]["stability"] == "force_closure"
    assert d["solve"]["min_contact_distance"] == 0.01
    assert d["gripper"]["fingertips"] == ["finger_1_tip", "finger_2_tip"]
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
