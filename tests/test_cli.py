"""The command line: exit codes, one-line errors, the result JSON."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import strip_times

BAD = sorted(p for p in (Path(__file__).parent / "bad_problems").iterdir() if p.suffix in (".toml", ".json"))
CASE1 = """
[object]
shape = "sphere"
radius = 0.05
weight = 5.0
[task]
force = [0.0, 10.0, 0.0]
[contact]
model = "soft"
mu = 0.9
torsion = 0.005
"""


def run(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "graspopt.cli", *args], capture_output=True, text=True, cwd=cwd, timeout=300
    )


def test_bad_inputs_exit_2_with_one_line_and_write_nothing(tmp_path):
    """All bad files in one process per file would be slow: sample the corpus in-process too."""
    from graspopt.cli import main

    for path in BAD:
        out = tmp_path / f"{path.stem}.json"
        code = main(["solve", str(path), "--json", str(out), "-q"])
        assert code == 2, path.name
        assert not out.exists(), path.name


@pytest.mark.parametrize(
    "name",
    [
        "nan_radius.toml",
        "empty.toml",
        "not_json.json",
        "unknown_key.toml",
        "missing_urdf.toml",
        "broken_urdf.toml",
        "unknown_fingertip.toml",
    ],
)
def test_bad_input_stderr_is_one_line_without_traceback(tmp_path, name):
    out = tmp_path / "r.json"
    r = run("solve", str(Path(__file__).parent / "bad_problems" / name), "--json", str(out))
    assert r.returncode == 2
    assert r.stdout == ""
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("graspopt: error:"), r.stderr
    assert "Traceback" not in r.stderr
    assert not out.exists()


def test_usage_errors_are_one_line():
    r = run("frobnicate")
    assert r.returncode == 2
    assert len(r.stderr.strip().splitlines()) == 1


def test_solve_writes_the_result_json(tmp_path):
    (tmp_path / "case1.toml").write_text(CASE1)
    r = run("solve", "case1.toml", "--json", "out.json", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "status: success" in r.stdout
    res = json.loads((tmp_path / "out.json").read_text())
    assert res["format"] == "graspopt.result/1"
    assert res["status"] == "success"
    assert res["external_wrench"] == pytest.approx([0, 10, -5, 0, 0, 0])
    assert len(res["contacts"]) == 2
    for c in res["contacts"]:
        assert set(c) >= {"point", "normal", "force", "moment", "coords"}
        assert c["point"][0] == pytest.approx(0.0, abs=1e-9)
    s1 = res["stage1"]
    assert s1["equilibrium_residual"] < 1e-8 and s1["force_closure"] is True
    assert s1["objective"] > 0 and s1["time_s"] > 0
    assert isinstance(res["postures"], list)
    assert set(res["timing"]) == {"total_s", "stage1_s", "stage2_s", "build_s"}
    assert res["problem"]["object"]["mass"] == pytest.approx(5 / 9.81)


def test_json_to_stdout_and_determinism(tmp_path):
    (tmp_path / "case1.toml").write_text(CASE1)
    a = json.loads(run("solve", "case1.toml", "--json", "-", "-q", "--seed", "3", cwd=tmp_path).stdout)
    b = json.loads(run("solve", "case1.toml", "--json", "-", "-q", "--seed", "3", cwd=tmp_path).stdout)
    assert strip_times(a) == strip_times(b)


def test_infeasible_is_an_answer_with_exit_0(tmp_path):
    (tmp_path / "p.toml").write_text(CASE1.replace('model = "soft"', 'model = "hard"'))
    r = run("solve", "p.toml", "--json", "out.json", "-q", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    res = json.loads((tmp_path / "out.json").read_text())
    assert res["status"] == "infeasible"
    assert "hard-finger" in res["message"]
    assert res["contacts"] == []


def test_version():
    r = run("--version")
    assert r.returncode == 0 and r.stdout.startswith("graspopt ")


def test_capability_flag_adds_the_block(tmp_path):
    (tmp_path / "case1.toml").write_text(CASE1)
    r = run("solve", "case1.toml", "--json", "out.json", "-q", "--capability", "0,2,0", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    cap = json.loads((tmp_path / "out.json").read_text())["capability"]
    assert cap["direction"] == [0.0, 1.0, 0.0]
    assert cap["alpha"] > 0 and cap["limiting"]
    bad = run("solve", "case1.toml", "--capability", "1,2", cwd=tmp_path)
    assert bad.returncode == 2 and "--capability" in bad.stderr


def test_demo_prints_both_case_studies_and_writes_pages(tmp_path):
    r = run("demo", "--html-dir", str(tmp_path))
    assert r.returncode == 0, r.stderr
    for words in ("case 1", "case 2", "max |tau|", "capability along", "read literally"):
        assert words in r.stdout
    assert {p.name for p in tmp_path.glob("*.html")} == {
        "case1_force_and_weight.html",
        "case2_weight_only.html",
        "case1_capability_optimal.html",
    }
