"""Result files re-verified when read back: ``from_json``, ``graspopt view`` and ``graspopt verify`` refuse a
file whose numbers do not hold up its claims, or that is malformed; a check that cannot run here is unverified.

The files are the case studies' results (the session's ``case_results``), written and then tampered with.
"""

from __future__ import annotations

import copy
import json
import logging
import math

import pytest

import graspopt
from graspopt import GraspResult, GraspSolver, Problem, ResultError
from graspopt.cli import main
from graspopt.results.verify import ResultRefused


def _case1(case_results):
    return copy.deepcopy(case_results["case1_force_and_weight"][2])


def _case2(case_results):
    return copy.deepcopy(case_results["case2_weight_only"][2])


def _set(d, path, value):
    *head, last = path
    for key in head:
        d = d[key]
    d[last] = value


#: tampered files: what was done -> (the edit, a word the refusal names)
TAMPERED = {
    "status word": (lambda d, other: d.update(status="solved"), "status"),
    "made-up reason code": (lambda d, other: d.update(status="infeasible", reason_code="bad_luck"), "reason_code"),
    "a success with a reason code": (lambda d, other: d.update(reason_code="no_posture"), "reason_code"),
    "a force": (lambda d, other: d["contacts"][0]["force"].__setitem__(1, d["contacts"][0]["force"][1] + 0.5),
                "stage1.equilibrium"),
    "contacts of another problem": (lambda d, other: d.update(contacts=other["contacts"]), "stage1.equilibrium"),
    "posture figures of another posture": (
        lambda d, other: d["postures"][0].update(
            fingertip_error=d["postures"][1]["fingertip_error"], clearance=d["postures"][1]["clearance"]
        ),
        "postures[0].clearance",
    ),
    "a joint angle": (lambda d, other: d["postures"][0]["q"].__setitem__(1, d["postures"][0]["q"][1] + 0.05),
                      "postures[0].fingertip_error"),
    "a torque": (lambda d, other: _set(d, ("postures", 0, "torques", "finger_1_joint_1"), 0.01),
                 "postures[0].torques"),
    "q one short": (lambda d, other: d["postures"][0].update(q=d["postures"][0]["q"][:-1]), "postures[0].q"),
    "a NaN": (lambda d, other: d["contacts"][1]["force"].__setitem__(2, math.nan), "contacts[1].force[2]"),
    "a null number": (lambda d, other: d["contacts"][0].update(torsion=None), "contacts[0].torsion"),
    "a short base": (lambda d, other: d["postures"][1].update(base_zyx=[0.0, 0.0]), "postures[1].base_zyx"),
    "an objective": (lambda d, other: d["stage1"].update(objective=60.0), "stage1.objective"),
}  # fmt: skip


@pytest.fixture
def tampered(case_results, tmp_path):
    def write(name):
        d = _case1(case_results)
        TAMPERED[name][0](d, _case2(case_results))
        path = tmp_path / "tampered.json"
        path.write_text(json.dumps(d))  # NaN is written as JSON's NaN
        return path, TAMPERED[name][1]

    return write


@pytest.mark.parametrize("name", list(TAMPERED))
def test_a_tampered_file_is_refused_by_from_json_view_and_verify(tampered, capsys, name):
    path, word = tampered(name)
    with pytest.raises(ResultError) as err:
        GraspResult.from_json(path)
    message = str(err.value)
    assert word in message and path.name in message and len(message.splitlines()) == 1, message
    assert isinstance(err.value, graspopt.GraspoptError)
    for quiet in ([], ["-q"]):
        assert main(["view", str(path), *quiet]) == 2, (name, quiet)
        out = capsys.readouterr()
        assert out.out == ""
        lines = out.err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("graspopt: error:") and word in lines[0], out.err
    assert main(["verify", str(path)]) == 2
    out = capsys.readouterr()
    assert "success" not in out.out  # never a success printed for a refused file
    lines = out.err.strip().splitlines()
    assert len(lines) == 1 and word in lines[0] and path.name in lines[0], out.err


def test_a_refused_file_lists_its_failing_claims(tampered, capsys):
    path, _ = tampered("a force")
    with pytest.raises(ResultRefused) as err:
        GraspResult.from_json(path)
    failed = {c.name for c in err.value.verification.failed}
    assert "stage1.equilibrium" in failed and "postures[0].torques" in failed, failed
    assert err.value.claim.name == "stage1.equilibrium" and err.value.field == "contacts"
    assert main(["verify", str(path)]) == 2
    out = capsys.readouterr().out
    assert "stage1.equilibrium: FAILS: " in out and "stage1.surface: holds: " in out, out


def test_the_untampered_file_verifies_every_claim(case_results, tmp_path, capsys):
    path = tmp_path / "case1.json"
    path.write_text(json.dumps(case_results["case1_force_and_weight"][2]))
    res = GraspResult.from_json(path)
    v = res.verification
    assert v is not None and v.ok and v.verified and not v.unverified
    names = {c.name for c in v.claims}
    for want in ("stage1.equilibrium", "stage1.cones", "stage1.surface", "stage1.force_closure", "figures"):
        assert want in names
    for k in range(len(res.postures)):
        for what in ("fingertip_error", "clearance", "torques", "effort_use", "joint_limits"):
            assert f"postures[{k}].{what}" in names
    assert main(["verify", str(path)]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == len(v.claims) + 1, lines  # every claim, then the verdict
    assert all(": holds: " in line for line in lines[:-1]), lines
    assert lines[-1].startswith("verified: all")
    assert main(["verify", str(path), "-q"]) == 0
    assert capsys.readouterr().out == ""


def test_a_missing_urdf_leaves_the_posture_claims_unverified(case_results, tmp_path, capsys, caplog):
    d = _case1(case_results)
    d["problem"]["gripper"]["urdf"] = str(tmp_path / "elsewhere" / "two_finger.urdf")
    path = tmp_path / "r.json"
    path.write_text(json.dumps(d))
    res = GraspResult.from_json(path)  # unverifiable is not refused
    v = res.verification
    assert v.ok and not v.verified
    assert [c.name for c in v.unverified] == [f"postures[{k}]" for k in range(len(d["postures"]))]
    assert all("not on this machine" in c.detail for c in v.unverified)
    assert v.claims[[c.name for c in v.claims].index("stage1.equilibrium")].holds is True
    assert main(["verify", str(path)]) == 3
    out = capsys.readouterr()
    unverified = [line for line in out.out.splitlines() if ": unverified: " in line]
    assert len(unverified) == len(d["postures"]) and "verified: all" not in out.out
    assert not any(line.startswith("postures[") and ": holds" in line for line in out.out.splitlines())
    assert len(out.err.strip().splitlines()) == 1 and "unverified" in out.err
    assert main(["view", str(path)]) == 0  # the table needs no hand: one warning line
    assert [r.levelname for r in caplog.records] == ["WARNING"] and "unverified" in caplog.records[0].getMessage()
    capsys.readouterr()
    caplog.clear()
    assert main(["view", str(path), "-q"]) == 0  # -q: silent, the exit status says it
    assert main(["verify", str(path), "-q"]) == 3
    out = capsys.readouterr()
    assert out.out == "" and out.err == "" and not [r for r in caplog.records if r.levelno >= logging.WARNING]


def test_from_json_without_verification_checks_the_structure_only(tampered, case_results):
    path, _ = tampered("a force")
    res = GraspResult.from_json(path, verify=False)
    assert res.verification is None and res.contacts.equilibrium_residual > 0.4
    short, _ = tampered("q one short")
    with pytest.raises(ResultError, match=r"postures\[0\]\.q"):
        GraspResult.from_json(short, verify=False)


#: files of three grasps tampered with: what was done -> (the edit, the claim or field the refusal names)
TAMPERED_GRASPS = {
    "a force of grasps[1]": (lambda d: d["grasps"][1]["contacts"][0]["force"].__setitem__(1, 1.0 + d["grasps"][1][
        "contacts"][0]["force"][1]), "grasps[1].stage1.equilibrium"),
    "the q of grasps[1]'s posture": (lambda d: d["grasps"][1]["postures"][0]["q"].__setitem__(
        1, d["grasps"][1]["postures"][0]["q"][1] + 0.05), "grasps[1].postures[0].fingertip_error"),
    "a torque of grasps[2]'s posture": (lambda d: _set(d, ("grasps", 2, "postures", 0, "torques", "finger_1_joint_1"),
        0.01), "grasps[2].postures[0].torques"),
    "grasps[0] not the top-level grasp": (lambda d: d["grasps"].__setitem__(0, copy.deepcopy(d["grasps"][1])),
        "grasps[0].top_level"),
    "a grasp twice": (lambda d: d["grasps"].__setitem__(2, copy.deepcopy(d["grasps"][1])), "grasps.distinct"),
    "the spread": (lambda d: d["grasp_spread"].update(median_distance_mm=1.0), "grasp_spread"),
    "no spread": (lambda d: d.pop("grasp_spread"), "grasp_spread"),
    "a success with no grasp": (lambda d: d.update(grasps=[]), "grasps"),
    "grasps of an unreachable answer": (lambda d: d.update(status="unreachable", reason_code="no_posture"), "grasps"),
    "a made-up source": (lambda d: d["grasps"][1].update(source="luck"), "grasps[1].source"),
    "a short contact": (lambda d: d["grasps"][2]["contacts"][0].update(point=[0.0]), "grasps[2].contacts[0].point"),
}  # fmt: skip


@pytest.mark.parametrize("name", list(TAMPERED_GRASPS))
def test_a_tampered_grasp_refuses_the_file_naming_it(case1_grasps, tmp_path, capsys, name):
    d = copy.deepcopy(case1_grasps[1])
    edit, word = TAMPERED_GRASPS[name]
    edit(d)
    path = tmp_path / "grasps.json"
    path.write_text(json.dumps(d))
    with pytest.raises(ResultError) as err:
        GraspResult.from_json(path)
    message = str(err.value)
    assert f" {word}: " in message and len(message.splitlines()) == 1, message
    assert main(["verify", str(path)]) == 2
    out = capsys.readouterr()
    assert "verified: all" not in out.out and word in out.err and len(out.err.strip().splitlines()) == 1, out.err


def test_a_grasp_without_its_hand_is_unverified_never_verified(case1_grasps, tmp_path):
    d = copy.deepcopy(case1_grasps[1])
    d["problem"]["gripper"]["urdf"] = str(tmp_path / "elsewhere" / "two_finger.urdf")
    v = GraspResult.from_json(d).verification
    assert v.ok and not v.verified
    assert {"grasps[1].postures[0]", "grasps[1].postures[1]", "grasps[2].postures[0]"} <= {c.name for c in v.unverified}


CASE1 = """
[object]
shape = "sphere"
radius = 0.05
weight = 5.0
[task]
force = [0.0, 10.0, 0.0]
"""


@pytest.mark.parametrize(("flag", "target"), [("--json", "missing/r.json"), ("--html", "folder")])
def test_solve_refuses_an_output_it_cannot_write_before_solving(tmp_path, capsys, monkeypatch, flag, target):
    from graspopt.pipeline import GraspSolver

    def no_solve(*args, **kwargs):
        raise AssertionError("solved before checking the outputs")

    monkeypatch.setattr(GraspSolver, "solve", no_solve)
    (tmp_path / "p.toml").write_text(CASE1)
    (tmp_path / "folder").mkdir()
    assert main(["solve", str(tmp_path / "p.toml"), flag, str(tmp_path / target), "-q"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"graspopt: error: {flag}: ") and target.split("/")[0] in err[0], err


def test_a_mesh_not_on_this_machine_is_unverified_never_verified(tmp_path):
    """A result whose mesh file is gone: `verify` says unverified (exit 3), `from_json` and `view` refuse to
    rebuild it; never a verified success."""
    from graspopt.errors import ResultUnverifiable

    mesh = tmp_path / "cube.obj"
    v = [(x, y, z) for x in (0, 1) for y in (0, 1) for z in (0, 1)]
    f = [
        (1, 3, 7),
        (1, 7, 5),
        (2, 6, 8),
        (2, 8, 4),
        (1, 5, 6),
        (1, 6, 2),
        (3, 4, 8),
        (3, 8, 7),
        (1, 2, 4),
        (1, 4, 3),
        (5, 7, 8),
        (5, 8, 6),
    ]
    mesh.write_text("".join(f"v {a} {b} {c}\n" for a, b, c in v) + "".join(f"f {a} {b} {c}\n" for a, b, c in f))
    problem = {"object": {"shape": "mesh", "file": str(mesh), "scale": 0.05, "mass": 0.2}, "solve": {"posture": False}}
    res = GraspSolver().solve(Problem.from_dict(problem))
    assert res.status == "success", res.message
    out = tmp_path / "r.json"
    res.write_json(out)
    mesh.unlink()
    with pytest.raises(ResultUnverifiable) as err:
        GraspResult.from_json(out)
    assert str(mesh) in str(err.value) and err.value.missing == str(mesh)
    assert main(["verify", str(out)]) == 3
    assert main(["view", str(out), "-q"]) == 2
