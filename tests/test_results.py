"""Result files read back: ``GraspResult.from_json`` round-trips exactly, bad files say why, INTERFACE.md keeps up.

The read-back results recompute their residuals and quality figures from the
file's numbers; the tests compare those with numpy and scipy computed here from
the same numbers, and with the file itself.
"""

from __future__ import annotations

import copy
import json
import re
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import graspopt
from graspopt import ContactModel, GraspResult, ResultError
from graspopt.model.cases import case_study
from graspopt.results import FORMAT, REASON_CODES, STATUSES

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

ROOT = Path(__file__).resolve().parents[1]
INTERFACE = (ROOT / "docs" / "INTERFACE.md").read_text(encoding="utf-8")


@pytest.fixture(scope="module")
def solver():
    return graspopt.GraspSolver()


@pytest.fixture(scope="module")
def variants(solver, case_results, case1_pushed_500N, case2_maximizing_y):
    """Results of every kind, by name: the case studies with and without capability, and the other answers
    (case 1 with 500 N, unreachable, and case 2 maximising the force along +Y are the session's)."""
    case1 = case_study("case1_force_and_weight")
    out = {name: res for name, (res, _, _) in case_results.items()}
    for name, res in case_results.items():
        with_cap = copy.copy(res[0])
        with_cap.capability = solver.capability_of(with_cap, [0.0, 1.0, 0.0])
        out[f"{name}+capability"] = with_cap
    out["stage1_only"] = solver.solve(replace(case1, solve=replace(case1.solve, posture=False)))
    out["three_contacts"] = solver.solve(
        graspopt.Problem.from_dict(
            {"object": {"shape": "sphere", "radius": 0.05, "weight": 5.0}, "solve": {"contacts": 3}}
        )
    )
    out["infeasible"] = solver.solve(replace(case1, contact=ContactModel("hard", mu=0.9)))
    out["unreachable"] = case1_pushed_500N[0]
    out["maximize_force"] = case2_maximizing_y
    return out


NAMES = [
    "case1_force_and_weight",
    "case2_weight_only",
    "case1_force_and_weight+capability",
    "case2_weight_only+capability",
    "stage1_only",
    "three_contacts",
    "infeasible",
    "unreachable",
    "maximize_force",
]


def test_the_variants_are_what_they_say(variants):
    v = variants
    assert v["case1_force_and_weight"].status == v["case2_weight_only"].status == "success"
    assert v["case1_force_and_weight+capability"].capability is not None
    assert v["stage1_only"].status == "success" and not v["stage1_only"].postures
    assert "stage 2 skipped" in v["stage1_only"].stage2_note
    assert "3 contacts, the gripper has 2 fingertips" in v["three_contacts"].stage2_note
    assert v["infeasible"].status == "infeasible" and v["infeasible"].contacts is None
    assert v["unreachable"].status == "unreachable" and v["unreachable"].contacts is not None
    assert v["maximize_force"].capability is not None and v["maximize_force"].capability.synthesis == "coupled"


@pytest.mark.parametrize("name", NAMES)
def test_round_trip_is_exact(variants, name, tmp_path):
    res = variants[name]
    d = res.to_dict()
    assert GraspResult.from_json(d).to_dict() == d
    assert GraspResult.from_json(json.loads(res.to_json())).to_dict() == d  # through the text
    path = tmp_path / "r.json"
    res.write_json(path)
    again = GraspResult.from_json(path)
    assert again.to_dict() == d
    assert GraspResult.from_json(str(path)).to_dict() == d
    assert again.status == res.status and again.reason_code == res.reason_code and again.message == res.message


@pytest.mark.parametrize("name", NAMES)
def test_every_kind_of_result_verifies_when_read_back(variants, name):
    """Each claim holds; only a negative answer's status (not re-derived: a solve) is unverified."""
    res = variants[name]
    v = GraspResult.from_json(res.to_dict()).verification
    assert v is not None and v.ok, [c.line() for c in v.failed]
    assert [c.name for c in v.unverified] == ([] if res.status == "success" else ["status"])
    if res.postures:
        assert "postures[0].clearance" in {c.name for c in v.claims}


def test_a_synthesised_grasp_holds_the_task_plus_alpha_along_its_direction(variants):
    """maximize_force: the contacts hold w0 + alpha d; an alpha or a w0 changed in the file is refused."""
    d = variants["maximize_force"].to_dict()
    cap = d["capability"]
    own = np.array(d["external_wrench"]) + cap["alpha"] * np.concatenate([cap["direction"], np.zeros(3)])
    np.testing.assert_allclose(d["stage1"]["held_wrench"], own, rtol=1e-12, atol=1e-12)
    more = copy.deepcopy(d)
    more["capability"]["alpha"] *= 1.1
    with pytest.raises(ResultError, match=r"stage1\.held_wrench"):
        GraspResult.from_json(more)
    other = copy.deepcopy(d)
    other["capability"]["w0"][1] += 1.0
    with pytest.raises(ResultError, match=r"capability\.w0"):
        GraspResult.from_json(other)


def test_figures_do_not_depend_on_the_arrays_memory_layout(variants):
    """A contact set made of strided views (as a solver leaves them) computes what its file read back does."""
    c = variants["maximize_force"].contacts
    strided = {
        name: np.hstack([getattr(c, name).reshape(len(c.points_m), -1), np.ones((len(c.points_m), 1))])[:, :-1]
        for name in ("points_m", "forces_N")
    }
    views = replace(c, normals=np.asfortranarray(c.normals), **strided)
    copies = replace(c, **{name: np.array(getattr(c, name).tolist()) for name in ("points_m", "normals", "forces_N")})
    for name in ("points_m", "normals", "forces_N"):  # its own C-ordered arrays, whatever it was given
        assert getattr(views, name).flags.c_contiguous and getattr(views, name).flags.owndata
    assert views.least_normal_force_N == copies.least_normal_force_N
    assert views.objective == copies.objective
    assert views.friction_margin.tolist() == copies.friction_margin.tolist()


def test_a_capability_with_a_tiny_moment_part_round_trips_exactly():
    """The direction is written whole unless its moment part is exactly zero: the held wrench is its w0 + alpha d."""
    from graspopt.results import Capability

    cap = Capability(
        direction=np.array([0.0, 1.0, 0.0, 1e-12, 0.0, 0.0]), w0_wrench=np.array([0.0, 0.0, -5.0, 0.0, 0.0, 0.0]),
        alpha=40.0, active=["joint j"], forces_N=np.zeros((2, 3)), torsions_Nm=np.zeros(2), joint_names=("j",),
        tau_Nm=np.zeros(1),
    )  # fmt: skip
    d = cap.to_dict()
    assert len(d["direction"]) == 6 and Capability.from_dict(d).to_dict() == d


@pytest.mark.parametrize("name", NAMES)
def test_the_file_says_its_format_version_and_reason(variants, name):
    d = variants[name].to_dict()
    assert d["format"] == FORMAT
    version = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]
    assert d["graspopt_version"] == version == graspopt.__version__
    assert d["status"] in STATUSES
    assert (d["reason_code"] == "") == (d["status"] == "success")
    assert d["reason_code"] == "" or d["reason_code"] in REASON_CODES
    # the external wrench is always the task's own: F + m g ; M, from the problem block
    p = d["problem"]
    own = np.array(p["task"]["force"]) + p["object"]["mass"] * np.array(p["task"]["gravity"])
    np.testing.assert_allclose(d["external_wrench"], [*own, *p["task"]["moment"]], atol=1e-12)


def test_case_results_fixture_json_reads_back(case_results):
    """The conftest's JSON (parsed text) of both case studies reads back to the same file."""
    for res, _, data in case_results.values():
        assert GraspResult.from_json(data).to_dict() == data == json.loads(res.to_json())


def test_the_input_mapping_is_not_changed(case_results):
    _, _, data = case_results["case1_force_and_weight"]
    before = copy.deepcopy(data)
    GraspResult.from_json(data)
    assert data == before


def _residual(d) -> float:
    """``|[sum f + F ; sum p x f + m + M]|`` from a result file's numbers."""
    P = np.array([c["point"] for c in d["contacts"]])
    F = np.array([c["force"] for c in d["contacts"]])
    Mc = np.array([c["moment"] for c in d["contacts"]])
    w = np.array(d["stage1"]["held_wrench"])
    return float(np.linalg.norm(np.concatenate([F.sum(0) + w[:3], np.cross(P, F).sum(0) + Mc.sum(0) + w[3:]])))


@pytest.mark.parametrize("name", ["case1_force_and_weight+capability", "case2_weight_only", "maximize_force"])
def test_read_back_figures_match_numpy_on_the_files_numbers(variants, name):
    """Residuals, base poses, effort use and the held wrench recomputed from the file's numbers, independently."""
    d = variants[name].to_dict()
    res = GraspResult.from_json(d)
    s1, contacts = d["stage1"], d["contacts"]
    F = np.array([c["force"] for c in contacts])
    resid = _residual(d)
    assert res.contacts.equilibrium_residual == pytest.approx(resid, abs=1e-12)
    assert s1["equilibrium_residual"] == pytest.approx(resid, abs=1e-12)
    T = np.array([c["torsion"] for c in contacts])
    L = max(d["problem"]["object"]["radius"], 1e-300)
    assert s1["objective"] == pytest.approx(np.sum(F**2) + np.sum((T / L) ** 2), rel=1e-12)
    for p in d["postures"]:
        R = Rotation.from_euler("ZYX", p["base_zyx"]).as_matrix()
        np.testing.assert_allclose(np.array(p["base_transform"])[:3, :3], R, atol=1e-12)
        np.testing.assert_allclose(np.array(p["base_transform"])[:3, 3], p["base_position"], atol=0)
        assert p["q"] == list(p["joints"].values())
        use = max(abs(p["torques"][n]) / p["effort"][n] for n in p["joints"])
        assert p["max_effort_use"] == pytest.approx(use, rel=1e-12)
        assert p["max_abs_torque"] == pytest.approx(max(abs(t) for t in p["torques"].values()), rel=1e-15)
    cap = d.get("capability")
    if cap is not None:
        direction = np.array(cap["direction"])
        direction = np.concatenate([direction, np.zeros(6 - len(direction))])
        np.testing.assert_allclose(cap["held_wrench"], np.array(cap["w0"]) + cap["alpha"] * direction, atol=1e-12)
        assert cap["limiting"] == (cap["active"][0] if cap["active"] else "none")


def test_read_back_results_compute_their_figures_from_the_numbers(case_results):
    """A force changed in the file changes the recomputed residual: nothing is copied from the file.

    Read with ``verify=False``: verified, such a file is refused (tests/test_verify.py).
    """
    _, _, data = case_results["case2_weight_only"]
    d = copy.deepcopy(data)
    d["contacts"][0]["force"][0] += 1.0
    with pytest.raises(ResultError, match=r"stage1\.equilibrium"):
        GraspResult.from_json(d)
    res = GraspResult.from_json(d, verify=False)
    assert _residual(d) > 1.0
    assert res.contacts.equilibrium_residual == pytest.approx(_residual(d), rel=1e-12)
    assert res.to_dict()["stage1"]["equilibrium_residual"] == pytest.approx(_residual(d), rel=1e-12)


def test_a_bundled_gripper_reads_back_as_the_bundled_gripper(case_results):
    """A result written by another install names the bundled URDF by that install's path."""
    _, _, data = case_results["case1_force_and_weight"]
    d = copy.deepcopy(data)
    d["problem"]["gripper"]["urdf"] = "/elsewhere/site-packages/graspopt/urdf/two_finger.urdf"
    res = GraspResult.from_json(d)
    assert res.problem.gripper.urdf == "two_finger"
    assert res.to_dict() == data


def _broken(case_results):
    _, _, data = case_results["case1_force_and_weight"]

    def edit(fn):
        d = copy.deepcopy(data)
        fn(d)
        return d

    return {
        "wrong format": edit(lambda d: d.update(format="graspopt.result/99")),
        "no format": edit(lambda d: d.pop("format")),
        "a list": [1, 2],
        "missing stage1": edit(lambda d: d.pop("stage1")),
        "bad radius": edit(lambda d: d["problem"]["object"].update(radius=-1.0)),
        "ragged point": edit(lambda d: d["contacts"][0].update(point=[0.0, 1.0])),
        "text force": edit(lambda d: d["contacts"][0].update(force="ten")),
        "postures not a list": edit(lambda d: d.update(postures=5)),
        "problem not a table": edit(lambda d: d.update(problem=3)),
        "posture missing q": edit(lambda d: d["postures"][0].pop("q")),
    }


def test_bad_mappings_raise_one_line_result_errors(case_results):
    for what, d in _broken(case_results).items():
        with pytest.raises(ResultError) as err:
            GraspResult.from_json(d)
        assert len(str(err.value).splitlines()) == 1, what
        assert isinstance(err.value, graspopt.GraspoptError)


def test_bad_files_raise_result_errors_naming_the_file(tmp_path):
    cases = {"missing.json": None, "empty.json": "", "not_json.json": "{", "problem.json": '{"object": {}}'}
    for name, text in cases.items():
        path = tmp_path / name
        if text is not None:
            path.write_text(text)
        with pytest.raises(ResultError) as err:
            GraspResult.from_json(path)
        assert name in str(err.value), name
        assert err.value.path == str(path)
        assert len(str(err.value).splitlines()) == 1


def test_bad_field_in_the_problem_names_it(case_results):
    _, _, data = case_results["case1_force_and_weight"]
    d = copy.deepcopy(data)
    d["problem"]["object"]["radius"] = -1.0
    with pytest.raises(ResultError, match=r"object\.radius") as err:
        GraspResult.from_json(d)
    assert err.value.field == "object.radius"


# -- many grasps (issue 21): the file's `grasps`, read back, picked, and their spread ---------------------------
def test_many_grasps_round_trip_exactly_and_verify(case1_grasps):
    many, data = case1_grasps
    d = many.to_dict()
    assert d == data and len(d["grasps"]) == 3 and [g["source"] for g in d["grasps"]][1:] == ["two-stage", "hand-first"]
    back = GraspResult.from_json(d)
    assert back.to_dict() == d
    assert GraspResult.from_json(json.loads(back.to_json())).to_dict() == d  # through the text
    assert back.grasps[0].contacts is back.contacts and back.grasps[0].postures is back.postures
    g1 = d["grasps"][1]
    assert g1["contacts"] == d["contacts"] and g1["postures"][0] == d["postures"][1]
    top = {k: v for k, v in d["stage1"].items() if k not in ("candidates", "time_s", "epsilon_linf")}
    assert g1["stage1"] == top  # the same contacts: the same stage-1 figures, computed from them
    v = back.verification
    assert v is not None and v.verified, [c.line() for c in v.failed + v.unverified]
    names = {c.name for c in v.claims}
    for want in ("grasps[0].top_level", "grasps[1].stage1.equilibrium", "grasps[1].stage1.force_closure",
                 "grasps[2].postures[0].clearance", "grasps[1].postures[1].torques", "grasps[2].postures[0].effort_use",
                 "grasps.distinct", "grasp_spread"):  # fmt: skip
        assert want in names, want


@pytest.mark.parametrize("name", NAMES)
def test_every_success_lists_its_grasps_and_no_other_answer_does(variants, name):
    """A success written by any code path lists at least one grasp, the first the top-level one; others none."""
    res = variants[name]
    d = res.to_dict()
    if res.status != "success":
        assert d["grasps"] == [] and "grasp_spread" not in d
        return
    first = d["grasps"][0]
    assert first["contacts"] == d["contacts"] and first["postures"] == d["postures"]
    assert first["stage1"]["objective"] == d["stage1"]["objective"]
    assert first["stage1"]["least_normal_force"] == d["stage1"]["least_normal_force"]
    want = "coupled" if name == "maximize_force" else "two-stage"
    assert first["source"] == want and first.get("simulation") == d.get("simulation")


def test_a_file_without_grasps_reads_as_its_top_level_grasp(case_results):
    """An older version's file (no `grasps`) reads and verifies; its one grasp is the top-level one."""
    _, _, data = case_results["case2_weight_only"]
    old = copy.deepcopy(data)
    del old["grasps"]
    res = GraspResult.from_json(old)
    assert res.verification.verified and res.grasps == []
    (only,) = res.listed_grasps()
    assert only.contacts is res.contacts and only.postures is res.postures
    assert res.to_dict() == data  # written again, it lists that grasp
    assert res.grasp(0).postures[0].q.tolist() == old["postures"][0]["q"]


def test_grasp_k_is_a_copy_with_grasp_k_on_top(case1_grasps):
    from graspopt.errors import ProblemError

    _, data = case1_grasps
    res = GraspResult.from_json(data)
    second = res.grasp(1)
    assert second.postures[0].base_position_m.tolist() == data["postures"][1]["base_position"]
    assert [p.q.tolist() for p in second.postures] == [data["postures"][k]["q"] for k in (1, 0)]
    assert second.contacts is res.grasps[1].contacts and len(second.grasps) == 1
    assert res.postures[0].q.tolist() == data["postures"][0]["q"]  # the result itself unchanged
    d = second.to_dict()
    assert d["postures"] == data["grasps"][1]["postures"] and d["grasps"] == [data["grasps"][1]]
    assert GraspResult.from_json(d).verification.verified  # a grasp alone is a result file of its own
    for k in (3, -1):
        with pytest.raises(ProblemError, match=r"--grasp.*3 grasp") as err:
            res.grasp(k)
        assert err.value.field == "--grasp" and len(str(err.value).splitlines()) == 1


def test_grasp_spread_against_a_hand_computation(case_results):
    """Two poses 30 mm and 90 degrees apart (about a tilted axis), joints 0.2 rad apart in one of two joints."""
    from graspopt.results.grasp import Grasp
    from graspopt.results.spread import grasp_spread

    res = case_results["case1_force_and_weight"][0]
    base = res.postures[0]
    Ra = Rotation.from_euler("ZYX", [0.3, -0.4, 1.1]).as_matrix()
    axis = np.array([1.0, 2.0, 2.0]) / 3.0
    Rb = Ra @ Rotation.from_rotvec(np.pi / 2 * axis).as_matrix()
    offset = np.array([0.018, 0.0, -0.024])  # 30 mm
    poses = [(Ra, np.array([0.1, 0.2, 0.3])), (Rb, np.array([0.1, 0.2, 0.3]) + offset)]
    posts = []
    for k, (R, t) in enumerate(poses):
        q = base.q.copy()
        q[0] += 0.2 * k
        posts.append(replace(base, base_position_m=t, base_zyx_rad=Rotation.from_matrix(R).as_euler("ZYX"), q=q))
    grasps = [Grasp(res.contacts, [p]) for p in posts]
    s = grasp_spread(grasps)
    n = len(base.q)
    assert s["count"] == 2 and s["joint_unit"] == "rad"
    assert s["median_distance_mm"] == pytest.approx(30.0, abs=1e-9)
    assert s["median_rotation_deg"] == pytest.approx(90.0, abs=1e-7)
    assert s["mean_joint_std"] == pytest.approx(0.1 / n, abs=1e-12)  # population std 0.1 in one joint of n
    third = replace(posts[0], base_position_m=posts[0].base_position_m + np.array([0.0, 0.0, 0.1]))  # 100 mm, 0 deg
    s3 = grasp_spread([*grasps, Grasp(res.contacts, [third])])
    d_bc = float(np.linalg.norm(offset - [0.0, 0.0, 0.1])) * 1e3
    assert s3["count"] == 3
    assert s3["median_distance_mm"] == pytest.approx(float(np.median([30.0, 100.0, d_bc])), abs=1e-9)
    assert s3["median_rotation_deg"] == pytest.approx(90.0, abs=1e-7)  # pairs at 90, 0 and 90 degrees


# -- INTERFACE.md keeps up with the file -------------------------------------------------------
def _documented(key: str) -> bool:
    return re.search(rf"`{re.escape(key)}`", INTERFACE) is not None


def _blocks(d):
    """The result file's blocks whose keys INTERFACE.md must name."""
    yield "top level", d
    yield "stage1", d["stage1"]
    yield "timing", d["timing"]
    for c in d["contacts"][:1]:
        yield "contacts[]", c
        yield "contacts[].coords", c["coords"]
    for k in d["stage1"]["candidates"][:1]:
        yield "stage1.candidates[]", k
    for p in d["postures"][:1]:
        yield "postures[]", p
    if d.get("capability"):
        yield "capability", d["capability"]


def test_interface_md_names_every_key_of_the_result_file(variants):
    missing = set()
    for name in NAMES:
        for block, mapping in _blocks(variants[name].to_dict()):
            missing |= {f"{block}: {key}" for key in mapping if not _documented(key)}
    assert not missing, f"keys of the result JSON missing from docs/INTERFACE.md: {sorted(missing)}"


def test_interface_md_names_every_key_of_the_grasps(case1_grasps):
    _, d = case1_grasps
    blocks = [("grasps[]", d["grasps"][0]), ("grasps[].stage1", d["grasps"][0]["stage1"])]
    blocks.append(("grasp_spread", d["grasp_spread"]))
    missing = {f"{block}: {key}" for block, mapping in blocks for key in mapping if not _documented(key)}
    assert not missing, f"keys of the result JSON missing from docs/INTERFACE.md: {sorted(missing)}"


def test_interface_md_lists_every_reason_code_status_and_solve_key():
    from graspopt.model.options import SOLVE_KEYS

    assert not [c for c in REASON_CODES if not _documented(c)], "reason codes missing from INTERFACE.md"
    assert not [s for s in STATUSES if not _documented(s)], "statuses missing from INTERFACE.md"
    assert not [k for k in SOLVE_KEYS if not re.search(rf"^#? ?{k} +=", INTERFACE, re.M)], "[solve] keys missing"
    for words in ("graspopt view", "-v", "--html", "--live", "graspopt_version"):
        assert words in INTERFACE, words
