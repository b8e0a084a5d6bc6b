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
    # issue 19: numbers outside their accepted range, wrong keys told the right one
    "force_1e300.toml": "task.force",
    "weight_1e-300.toml": "object.weight",
    "radius_1e6.toml": "object.radius",
    "torsion_1e300.toml": "contact.torsion",
    "preset_as_urdf.toml": "gripper.urdf",
    "folder_as_urdf.toml": "gripper.urdf",
    "folder_as_mesh.toml": "object.file",
    "rpy_in_degrees.toml": "object.rpy[0]",
    "solve_key_in_task.toml": "task.starts",
    "moment_too_large.toml": "task.moment",
    "seed_too_large.toml": "solve.seed",
    "far_placement.toml": "object.position",
    "far_com.toml": "object.com",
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


# -- accepted ranges (issue 19): one table, the docs list it, every checker enforces it -------------------------

INTERFACE_MD = Path(__file__).resolve().parents[1] / "docs" / "INTERFACE.md"


def test_the_docs_list_every_accepted_range_as_the_code_states_it():
    """docs/INTERFACE.md's table of accepted ranges is RANGES, row for row: the two cannot disagree."""
    from graspopt.model.ranges import RANGES

    text = INTERFACE_MD.read_text(encoding="utf-8")
    section = text[text.index("### Accepted ranges") :]
    section = section[: section.index("\n## ")]
    rows = [line for line in section.splitlines() if line.startswith("| `")]
    assert rows == [r.row(key) for key, r in RANGES.items()]
    assert all(r.low <= r.high and r.per in ("value", "component", "magnitude") for r in RANGES.values())


_CUBE_V = [[x, y, z] for x in (-0.5, 0.5) for y in (-0.5, 0.5) for z in (-0.5, 0.5)]
_CUBE_F = [[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1]]
_CUBE_F += [[2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]]


def _cube(side: float, **keys) -> dict:
    """An inline mesh cube of edge ``side`` (file units), centred on the origin."""
    return {"shape": "mesh", "vertices": [[side * c for c in v] for v in _CUBE_V], "faces": _CUBE_F, **keys}


def _with(key: str, v: float) -> tuple[dict, str]:
    """A valid problem whose ``key`` is ``v`` (the rest well inside its ranges), and the field an error names."""
    d: dict = {"object": {"shape": "sphere", "radius": 0.05, "mass": 1.0}, "solve": {"posture": False}}
    d["solve"]["min_contact_distance"] = 0.0
    o, section, name = d["object"], *key.split(".", 1)
    field = key
    if key in ("object.radius", "object.mass", "object.position", "object.rpy", "object.com"):
        o[name] = [v, 0.0, 0.0] if name in ("position", "rpy", "com") else v
    elif key == "object.height":
        o.update(shape="cylinder", height=v)
    elif key in ("object.radii", "object.size"):
        o.update({"shape": "ellipsoid" if name == "radii" else "box", name: [v, v, v]})
        del o["radius"]
    elif key == "object.exponents":
        o.update(shape="superquadric", radii=[0.05] * 3, exponents=[v, v])
        del o["radius"]
    elif key == "object.weight":  # the mass it gives is in range too: the heaviest under the strongest gravity
        del o["mass"]
        o["weight"] = v
        d["task"] = {"gravity": [0.0, 0.0, -100.0 if v > 1.0 else -9.81]}
    elif key == "object.density":
        d["object"] = _cube(0.1, density=v)
    elif key == "object.scale":
        d["object"] = _cube(0.01 / v, mass=1.0, scale=v)
    elif key == "object.file":
        d["object"], field = _cube(v, mass=1e-3), "object.file"
    elif key in ("task.disturbance_scale", "task.disturbance_force"):
        d["task"] = {"disturbances": "shake", name: v}
    elif section == "task":
        d["task"] = {name: [v, 0.0, 0.0], "gravity": [0.0, 0.0, 0.0]}
        if name == "gravity":
            d["task"] = {"gravity": [0.0, 0.0, -v]}
        if name == "moment":
            o["radius"] = 10.0  # 1e8 N m over 10 m: 1e7 N of contact force
    elif section == "contact":
        d["contact"] = {name: v}
    elif key.startswith("gripper.fingertips"):
        what = name.split(".")[-1]
        tip = {"frame": "finger_1_tip", "point": [v, 0.0, 0.0]} if what == "point" else {"frame": "finger_1_tip"}
        if what == "radius":
            tip["radius"] = v
        if what == "length":
            tip.update(radius=0.01, axis=[1.0, 0.0, 0.0], length=v)
        if what == "size":
            tip.update(normal=[0.0, 1.0, 0.0], size=[v, v])
        if what == "radii":
            tip["radii"] = [v, v, v]
        if what == "rpy":
            tip.update(radii=[0.01] * 3, rpy=[v, v, v])
        d["gripper"], field = {"fingertips": [tip, "finger_2_tip"]}, f"gripper.fingertips[0].{what}"
    elif section == "gripper":
        d["gripper"], field = {name: {"finger_1_joint_1": v}}, f"{key}.finger_1_joint_1"
    elif section == "solve":
        d["solve"][name] = int(v) if isinstance(v, int) else v
        if name == "min_contact_distance":
            o["radius"] = 10.0
    elif key == "environment.approach.max_angle_deg":
        d["environment"] = {"approach": {"axis": [0.0, 0.0, -1.0], "max_angle_deg": v}}
    else:  # environment positions and angles
        part, what = name.split(".")
        d["environment"] = {part: {what: [v, 0.0, 0.0]}}
        if part == "table":
            d["environment"][part]["normal"] = [0.0, 0.0, 1.0]
    return d, field


def _bounds_cases() -> list[tuple[str, float, bool]]:
    """``(key, value, accepted)``: each range's bounds (and 0 where it is also accepted), and just outside them."""
    from graspopt.model.ranges import RANGES

    cases = []
    for key, r in RANGES.items():
        if r.integer:
            low, high = int(r.low), int(r.high)
            cases += [(key, low, True), (key, high, True), (key, low - 1, False), (key, high + 1, False)]
            continue
        cases += [(key, r.low, True), (key, r.high, True), (key, r.high * (1 + 1e-6), False)]
        if r.per != "magnitude" or r.low > 0:
            cases.append((key, r.low - 1e-6 * max(abs(r.low), 1e-6), False))
        if r.zero:
            cases += [(key, 0.0, True), (key, r.low / 2, False)]
    return cases


@pytest.mark.parametrize(("key", "value", "accepted"), _bounds_cases(), ids=str)
def test_every_accepted_range_is_enforced_at_its_bounds(key, value, accepted):
    """Each row of RANGES holds where the problem file is read: its bounds pass, just beyond them is refused
    naming the field and the range (issue 19: a radius of 1e6 m, a force of 1e300 N exited 1)."""
    from graspopt.model.ranges import RANGES

    data, field = _with(key, value)
    if accepted:
        Problem.from_dict(data)
        return
    with pytest.raises(ProblemError) as exc:
        Problem.from_dict(data)
    r = RANGES[key]
    assert exc.value.field == (f"{field}[0]" if r.per == "component" else field)
    assert r.text in str(exc.value) and "\n" not in str(exc.value)


@pytest.mark.parametrize(
    ("data", "field", "says"),
    [
        ({"task": {"seed": 3}}, "task.seed", "seed belongs in [solve]"),
        ({"solve": {"force": [0, 1, 0]}}, "solve.force", "force belongs in [task]"),
        ({"contact": {"torsoin": 0.003}}, "contact.torsoin", "did you mean 'torsion'?"),
        ({"tasks": {}}, "tasks", "did you mean 'task'?"),
        ({"contact": {"model": "soft_finger"}}, "contact.model", "did you mean 'soft'?"),
        ({"object": {"shape": "Sphere", "radius": 0.05, "mass": 1.0}}, "object.shape", "did you mean 'sphere'?"),
        ({"object": {"shape": "box", "radius": 0.05, "mass": 1.0}}, "object.radius", "a box takes size"),
        ({"gripper": {"preset": "alegro_right"}}, "gripper.preset", "did you mean 'allegro_right'?"),
        ({"gripper": {"preset": "hands/my.urdf"}}, "gripper.preset", 'urdf = "hands/my.urdf"'),
        ({"gripper": {"urdf": "allegro_right"}}, "gripper.urdf", 'not a URDF file: use preset = "allegro_right"'),
        ({"gripper": {"urdf": "alegro_right"}}, "gripper.urdf", 'preset = "allegro_right"'),
        ({"gripper": {"urdf": ".", "fingertips": ["a", "b"]}}, "gripper.urdf", "is a folder, not a URDF file"),
        ({"object": {"shape": "mesh", "file": ".", "mass": 1.0}}, "object.file", "is a folder, not a mesh file"),
    ],
    ids=lambda v: v if isinstance(v, str) else None,
)
def test_wrong_keys_are_told_the_right_one(data, field, says, tmp_path):
    """A key in another table, a misspelling, a preset's name as urdf, a folder as a file: told what to write."""
    data = {"object": {"shape": "sphere", "radius": 0.05, "mass": 1.0}, **data}
    with pytest.raises(ProblemError) as exc:
        Problem.from_dict(data, base_dir=tmp_path)
    assert exc.value.field == field
    assert says in str(exc.value) and "\n" not in str(exc.value)


def test_a_folder_given_as_urdf_in_code_is_named_when_the_gripper_loads(tmp_path):
    from graspopt import GripperError, GripperSpec
    from graspopt.hands.gripper import Gripper

    with pytest.raises(GripperError, match="is a folder, not a URDF file"):
        Gripper.from_spec(GripperSpec(str(tmp_path), ("a", "b")))


#: corners of the accepted ranges, each an answer through ``graspopt solve`` (stage 1): several exited 1
#: before issue 19 (a load of 1e-306 N and a squeeze of 1e7 N: ``failed``; a seed of 2**31 - 1 is in range)
CORNERS = {
    "load_1e-306_N": {"object": {"radius": 0.05, "mass": 1e-6}, "task": {"gravity": [0.0, 0.0, -1e-300]}},
    "squeeze_1e7_N": {"object": {"radius": 0.05, "mass": 1.0}, "solve": {"min_normal_force": 1e7}},
    "force_1e7_N_on_0.1_mm": {"object": {"radius": 1e-4, "mass": 1e-6}, "task": {"force": [0.0, 1e7, 0.0]}},
    "torsion_10_m_on_0.1_mm": {"object": {"radius": 1e-4, "mass": 1e-6}, "contact": {"torsion": 10.0}},
    "100_t_under_100_m/s^2_mu_0.01": {
        "object": {"radius": 10.0, "mass": 1e5},
        "task": {"gravity": [0.0, 0.0, -100.0]},
        "contact": {"mu": 0.01},
    },
    "moment_1e8_N_m": {"object": {"radius": 10.0, "mass": 1.0}, "task": {"moment": [1e8, 0.0, 0.0]}},
    "com_900_sizes_off": {"object": {"radius": 1e-3, "mass": 1.0, "com": [0.9, 0.0, 0.0]}},
    "seed_2**31-1": {"object": {"radius": 0.05, "weight": 1e-5}, "solve": {"seed": 2**31 - 1}},
    "force_1e7_N_turned_into_the_object_frame": {  # the turned force's round-off is not out of range
        "object": {"radius": 0.05, "mass": 1.0},
        "task": {"force": [1e7, 0.0, 0.0], "gravity": [0.0, 0.0, 0.0]},
        "environment": {"world_T_object": {"rpy": [0.3, 0.7, 1.1]}},
    },
}


@pytest.mark.parametrize("name", list(CORNERS))
def test_corners_of_the_ranges_are_answers_never_internal_errors(name, tmp_path):
    from graspopt.cli import main

    d = CORNERS[name]
    obj = {"shape": "sphere", **d["object"]}
    tables = {**d, "object": obj, "solve": {"posture": False, "min_contact_distance": 0.0, **d.get("solve", {})}}
    path, out = tmp_path / "p.json", tmp_path / "r.json"
    path.write_text(json.dumps(tables))
    assert main(["solve", str(path), "--json", str(out), "-q"]) == 0
    result = json.loads(out.read_text())
    assert result["status"] == "success", result["message"]
    assert result["stage1"]["equilibrium_residual"] < 1e-8


def test_a_mesh_at_the_smallest_accepted_size_keeps_its_closed_surface():
    """The mug scaled to 0.11 mm (in range) was "not a closed surface": trimesh merged its vertices 1e-8 m apart."""
    mug = Path(__file__).resolve().parents[1] / "examples" / "meshes" / "mug.stl"
    obj = {"shape": "mesh", "file": str(mug), "scale": 1e-6, "mass": 1e-6}  # no com: the solid's, by trimesh
    p = Problem.from_dict({"object": obj, "solve": {"posture": False, "min_contact_distance": 0.0}})
    lo, hi = p.object.bounds_m()
    assert 1e-4 <= float((hi - lo).max()) <= 2e-4
    assert np.all(p.object.com_m >= lo) and np.all(p.object.com_m <= hi)
