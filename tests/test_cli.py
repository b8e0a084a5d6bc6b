"""The command line: exit codes, one-line errors, the result JSON."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import strip_times

import graspopt
from graspopt import GraspResult
from graspopt.cli import format_table, main

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"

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


def run(*args: str, cwd: Path | None = None, env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "graspopt.cli", *args], capture_output=True, text=True, cwd=cwd, timeout=300, env=env
    )


def without_viz(tmp_path: Path) -> dict[str, str]:
    """An environment whose interpreter cannot import Meshcat (as after ``pip install .`` alone)."""
    site = tmp_path / "site"
    site.mkdir(exist_ok=True)
    (site / "sitecustomize.py").write_text("import sys\nfor n in ('meshcat', 'umsgpack'):\n    sys.modules[n] = None\n")
    return {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in (str(site), os.environ.get("PYTHONPATH")) if p)}


def test_bad_inputs_exit_2_with_one_line_and_write_nothing(tmp_path):
    """All bad files in one process per file would be slow: sample the corpus in-process too."""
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


def test_bare_graspopt_prints_usage_and_exits_2():
    r = run()
    assert r.returncode == 2
    assert r.stdout == ""
    assert r.stderr.startswith("usage: graspopt")
    for command in ("solve", "view", "demo"):
        assert command in r.stderr
    assert "Traceback" not in r.stderr


def test_solve_writes_the_result_json(tmp_path):
    (tmp_path / "case1.toml").write_text(CASE1)
    r = run("solve", "case1.toml", "--json", "out.json", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "status: success" in r.stdout
    assert "INFO" not in r.stderr  # no -v: no log lines
    res = json.loads((tmp_path / "out.json").read_text())
    assert res["format"] == "graspopt.result/1"
    assert res["graspopt_version"] == graspopt.__version__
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
    assert set(res["timing"]) == {"total_s", "stage1_s", "stage2_s", "build_s", "compiled"}
    assert isinstance(res["timing"]["compiled"], bool)  # True once the surrogates' libraries are built
    assert res["problem"]["object"]["mass"] == pytest.approx(5 / 9.81)


def test_json_to_stdout_and_determinism(tmp_path, capsys):
    """The same file and seed give the same JSON on stdout: from the command, and from ``main`` in this
    process (another process, another hash seed, and a process that has solved before)."""
    (tmp_path / "case1.toml").write_text(CASE1)
    a = json.loads(run("solve", "case1.toml", "--json", "-", "-q", "--seed", "3", cwd=tmp_path).stdout)
    assert main(["solve", str(tmp_path / "case1.toml"), "--json", "-", "-q", "--seed", "3"]) == 0
    b = json.loads(capsys.readouterr().out)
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
    # case 1 read literally is compared with case 1's own grasp, not case 2's: with the weight alone acting the
    # same grasp holds exactly 10 N more along +Y than on top of case 1's task (the capability LP is linear in alpha)
    case1 = r.stdout.split("== case 2")[0]
    on_top = float(re.search(r"capability along \[ 0\.000,  1\.000,  0\.000\]: ([0-9.]+) N", case1).group(1))
    line = next(ln for ln in r.stdout.splitlines() if ln.startswith("for comparison"))
    held = float(re.search(r"case 1's two-stage grasp holds ([0-9.]+) N", line).group(1))
    assert held == pytest.approx(on_top + 10.0, abs=0.05), line
    limits = re.search(r"limited by ([^)]*)\)", line).group(1).split(", ")
    assert len(limits) >= 2, line  # every active constraint is named, not one
    assert {p.name for p in tmp_path.glob("*.html")} == {
        "case1_force_and_weight.html",
        "case2_weight_only.html",
        "case1_capability_optimal.html",
    }


@pytest.mark.parametrize("before", [True, False], ids=["graspopt -v solve", "graspopt solve -v"])
def test_verbose_logs_info_lines_on_stderr(tmp_path, before):
    (tmp_path / "p.toml").write_text(CASE1 + "[solve]\nposture = false\n")
    args = ["-v", "solve", "p.toml", "-q"] if before else ["solve", "p.toml", "-q", "-v"]
    r = run(*args, "--json", "out.json", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    info = [line for line in r.stderr.splitlines() if line.startswith("graspopt: INFO: graspopt")]
    assert any("p.toml: success" in line for line in info), r.stderr
    assert any("out.json" in line for line in info), r.stderr
    assert r.stdout == ""


# -- graspopt view: a saved result shown again ----------------------------------------------------
@pytest.fixture
def saved(case_results, tmp_path):
    """Case 1's result file, as solve --json writes it."""
    res, _, data = case_results["case1_force_and_weight"]
    path = tmp_path / "case1.json"
    path.write_text(json.dumps(data))
    return res, path


def test_view_prints_the_saved_results_table(saved, capsys):
    res, path = saved
    assert main(["view", str(path)]) == 0
    out = capsys.readouterr().out
    assert out.strip() == format_table(res, path.name)  # the same figures as the solved result's table
    assert "status: success" in out and "posture 0" in out and "69.4908 N^2" in out


def test_view_writes_a_page_with_meshcats_viewer(saved, tmp_path, capsys):
    import meshcat

    _, path = saved
    page = tmp_path / "page.html"
    assert main(["view", str(path), "--html", str(page), "-q"]) == 0
    assert capsys.readouterr().out == ""
    text = page.read_text(encoding="utf-8")
    viewer_js = (Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js").read_text(encoding="utf-8")
    assert viewer_js[:2000].replace("</script>", "<\\/script>") in text
    assert "new MeshCat.Viewer" in text and "handle_command_bytearray" in text
    assert "posture 0" in text  # the legend's posture buttons: the gripper was drawn


@pytest.mark.parametrize(
    "text", ["", "{", '{"format": "graspopt.result/99"}', '{"format": "graspopt.result/1", "status": "success"}']
)
def test_view_of_a_bad_file_is_bad_input(tmp_path, capsys, text):
    path = tmp_path / "bad.json"
    path.write_text(text)
    assert main(["view", str(path)]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("graspopt: error:") and "bad.json" in lines[0], captured.err


def test_view_of_a_missing_file_is_one_line_without_traceback(tmp_path):
    r = run("view", str(tmp_path / "nothere.json"))
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "nothere.json" in lines[0] and "does not exist" in lines[0], r.stderr


def test_view_page_without_the_viz_extra_names_it(saved, tmp_path):
    _, path = saved
    page = tmp_path / "page.html"
    r = run("view", str(path), "--html", str(page), env=without_viz(tmp_path))
    assert r.returncode == 2
    assert 'pip install "graspopt[viz]"' in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert "Traceback" not in r.stderr and not page.exists()
    table = run("view", str(path), env=without_viz(tmp_path))  # the table needs no viewer
    assert table.returncode == 0 and "status: success" in table.stdout, table.stderr


# -- many grasps: the table lists them, --grasp picks one ------------------------------------------
@pytest.fixture
def saved_grasps(case1_grasps, tmp_path):
    """Case 1's result listing three grasps (conftest), as a file."""
    many, data = case1_grasps
    path = tmp_path / "grasps.json"
    path.write_text(json.dumps(data))
    return many, path


def _wrapped(monkeypatch, module, name):
    """Record the result each call of ``module.name`` is given, and call it."""
    seen = []
    real = getattr(module, name)

    def spy(res, *args, **kwargs):
        seen.append(res)
        return real(res, *args, **kwargs)

    monkeypatch.setattr(module, name, spy)
    return seen


def test_the_table_lists_every_grasp_and_their_spread(saved_grasps, capsys):
    many, path = saved_grasps
    lines = format_table(many).splitlines()
    rows = [line for line in lines if line.startswith("grasp ")]
    assert [r.split(":")[0] for r in rows] == ["grasp 0 (two-stage)", "grasp 1 (two-stage)", "grasp 2 (hand-first)"]
    base = "[" + ", ".join(f"{x: .4f}" for x in many.grasps[1].postures[0].base_position_m) + "]"
    assert "objective 69.4908 N^2" in rows[1] and f"base at {base} m" in rows[1] and "% of the effort of" in rows[1]
    (spread,) = [line for line in lines if line.startswith("spread of 3 grasps: ")]
    mm = many.to_dict()["grasp_spread"]["median_distance_mm"]
    assert f"median distance {mm:.1f} mm" in spread and "median rotation" in spread and " rad" in spread
    assert main(["view", str(path)]) == 0
    assert capsys.readouterr().out.strip() == format_table(GraspResult.from_json(path), path.name)


def test_view_grasp_picks_a_grasp_and_out_of_range_is_bad_input(saved_grasps, tmp_path, capsys, monkeypatch):
    import graspopt.viz

    many, path = saved_grasps
    drawn = _wrapped(monkeypatch, graspopt.viz, "write_html")
    page = tmp_path / "grasp1.html"
    assert main(["view", str(path), "--grasp", "1", "--html", str(page)]) == 0
    out = capsys.readouterr().out
    assert out.startswith(f"== {path.name} (grasp 1 of 3)") and "grasp 0 (" not in out
    want = many.grasps[1].postures
    assert [p.base_position_m.tolist() for p in drawn[0].postures] == [p.base_position_m.tolist() for p in want]
    assert [p.q.tolist() for p in drawn[0].postures] == [p.q.tolist() for p in want]
    assert page.stat().st_size > 0
    assert main(["view", str(path), "--html", str(page), "-q"]) == 0  # default: grasp 0, the top level
    assert drawn[1].postures[0].q.tolist() == many.postures[0].q.tolist()
    for k in ("3", "-1"):
        assert main(["view", str(path), "--grasp", k]) == 2
        captured = capsys.readouterr()
        lines = captured.err.strip().splitlines()
        assert captured.out == "" and len(lines) == 1 and "--grasp" in lines[0] and "3 grasp(s)" in lines[0], lines


def test_simulate_grasp_simulates_that_grasp(saved_grasps, tmp_path, capsys, monkeypatch):
    pytest.importorskip("mujoco")
    import graspopt.sim

    many, path = saved_grasps
    simulated = _wrapped(monkeypatch, graspopt.sim, "simulate")
    report = tmp_path / "sim.json"
    assert main(["simulate", str(path), "--grasp", "2", "--json", str(report), "-q"]) == 0
    assert simulated[0].postures[0].q.tolist() == many.grasps[2].postures[0].q.tolist()
    assert json.loads(report.read_text())["posture"] == 0
    assert main(["simulate", str(path), "--grasp", "3", "--json", str(tmp_path / "no.json")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--grasp" in err[0] and len(simulated) == 1 and not (tmp_path / "no.json").exists()


# -- the table says when stage 2 was skipped, and why ---------------------------------------------
@pytest.mark.parametrize(
    ("solve", "why"),
    [
        ("posture = false", "posture = false"),
        ("contacts = 3\nposture = false", "3 contacts, the gripper has 2 fingertips"),
    ],
)
def test_table_says_when_stage_2_was_skipped(tmp_path, capsys, solve, why):
    (tmp_path / "p.toml").write_text(CASE1 + f"[solve]\n{solve}\n")
    out = tmp_path / "out.json"
    assert main(["solve", str(tmp_path / "p.toml"), "--json", str(out)]) == 0
    table = capsys.readouterr().out
    assert "status: success" in table and "posture 0" not in table
    note = [line for line in table.splitlines() if line.startswith("stage 2 skipped")]
    assert len(note) == 1 and why in note[0], table
    res = json.loads(out.read_text())
    assert res["postures"] == [] and res["stage2_note"] == note[0]
    assert main(["view", str(out)]) == 0  # and so does the saved result's
    assert note[0] in capsys.readouterr().out


def test_table_with_torque_limits_off_says_which_joint_is_over(tmp_path, capsys):
    """500 N along +Y: without torque limits a posture is reported, over the URDF effort, and says so."""
    import pinocchio as pin

    from graspopt.model import GripperSpec

    (tmp_path / "p.toml").write_text(
        CASE1.replace("[0.0, 10.0, 0.0]", "[0.0, 500.0, 0.0]") + "[solve]\ntorque_limits = false\n"
    )
    out = tmp_path / "out.json"
    assert main(["solve", str(tmp_path / "p.toml"), "--json", str(out)]) == 0
    table = capsys.readouterr().out
    posture = json.loads(out.read_text())["postures"][0]
    model = pin.buildModelFromUrdf(str(GripperSpec().urdf_path))
    effort = {model.names[j]: float(model.effortLimit[model.joints[j].idx_v]) for j in range(1, model.njoints)}
    over = max(posture["torques"], key=lambda n: abs(posture["torques"][n]) / effort[n])
    assert abs(posture["torques"][over]) > effort[over]
    line = next(line for line in table.splitlines() if line.startswith("posture 0"))
    assert f"effort of {over}, over its limit" in line, line


# -- outputs checked writable before any work (graspopt.model.files) --------------------------------------
def test_check_output_refuses_what_cannot_be_written(tmp_path):
    from graspopt.model.files import OutputError, check_output

    (tmp_path / "folder").mkdir()
    (tmp_path / "file").write_text("")
    read_only = tmp_path / "read_only.json"
    read_only.write_text("")
    read_only.chmod(0o444)
    cases = {
        "": "empty",
        str(tmp_path / "missing" / "r.json"): "does not exist",
        str(tmp_path / "folder"): "is a folder, not a file",
        str(tmp_path / "file" / "r.json"): "is not a folder",
        str(read_only): "read-only",
    }
    for path, words in cases.items():
        with pytest.raises(OutputError, match=words) as err:
            check_output(path, "--json")
        assert err.value.field == "--json" and str(err.value).startswith("--json: "), path
        assert isinstance(err.value, graspopt.ProblemError) and len(str(err.value).splitlines()) == 1
    assert check_output(tmp_path / "new.json", "--json") == tmp_path / "new.json"
    assert check_output(tmp_path / "file", "--html") == tmp_path / "file"  # an existing writable file is replaced


@pytest.mark.parametrize("reason, code", [("stage1_failed", 0), ("internal", 1)])
def test_a_failed_search_is_an_answer_and_only_an_internal_failure_exits_1(tmp_path, monkeypatch, reason, code):
    """`failed` with a reason (the search found nothing) is written and exits 0; `internal` exits 1."""
    from graspopt.pipeline import GraspSolver
    from graspopt.results.grasp import GraspResult

    def failed(self, problem, warm_start=None):
        return GraspResult(status="failed", message="no start converged", problem=problem, reason_code=reason)

    monkeypatch.setattr(GraspSolver, "solve", failed)
    out = tmp_path / "r.json"
    assert main(["solve", str(EXAMPLES / "case2_weight_only.toml"), "--json", str(out), "-q"]) == code
    assert json.loads(out.read_text())["reason_code"] == reason


# -- speaking: -v phases with times, -q silent, a status line on a terminal only; the cache command --------------
@pytest.fixture(scope="module")
def cli_solver():
    """One GraspSolver for the command-line runs below (its CasADi problems built once)."""
    from graspopt.pipeline import GraspSolver

    return GraspSolver()


@pytest.fixture
def shared_solver(cli_solver, monkeypatch):
    monkeypatch.setattr("graspopt.pipeline.GraspSolver", lambda: cli_solver)
    return cli_solver


def _end(messages: list[str], what: str) -> tuple[int, float]:
    """The index and time [s] of the line that ends the phase ``what``."""
    for k, m in enumerate(messages):
        hit = re.fullmatch(re.escape(what) + r".*: (?:[^:]*, )?(\d+\.\d\d) s", m)
        if hit and m.startswith(what):
            return k, float(hit.group(1))
    raise AssertionError(f"no end line for {what!r} in {messages}")


def test_verbose_logs_each_phase_in_order_with_its_time(tmp_path, caplog, shared_solver):
    import logging

    out = tmp_path / "r.json"
    with caplog.at_level(logging.INFO, logger="graspopt"):
        assert main(["solve", str(EXAMPLES / "case2_weight_only.toml"), "-v", "-q", "--json", str(out)]) == 0
    msgs = [r.getMessage() for r in caplog.records if r.name.startswith("graspopt")]
    phases = ("problem load", "solve (sphere)", "stage 1: 2 soft contacts", "stage 1 seeds", "stage 2: candidate 1")
    starts = {what: msgs.index(next(m for m in msgs if m.startswith(what))) for what in phases}
    assert list(starts.values()) == sorted(starts.values()), msgs  # begun in this order
    ends = {what: _end(msgs, what) for what in starts}
    for what, (k, took) in ends.items():
        assert k > starts[what] and 0.0 <= took < 60.0, (what, msgs)
    assert ends["stage 1 seeds"][0] < ends["stage 1: 2 soft contacts"][0] < starts["stage 2: candidate 1"]
    assert ends["stage 2: candidate 1"][0] < ends["solve (sphere)"][0]  # nested: the solve ends last
    assert ends["solve (sphere)"][1] >= ends["stage 2: candidate 1"][1]
    assert re.fullmatch(r"solve \(sphere\): success, \d+\.\d\d s", msgs[ends["solve (sphere)"][0]])


def test_quiet_prints_nothing_not_even_what_libraries_write(tmp_path, capfd, monkeypatch, shared_solver):
    """-q: no table, no warning, and nothing C or C++ code writes straight to the file descriptors."""
    import logging

    GraspSolver = type(shared_solver)
    root_level = logging.getLogger().level
    real = GraspSolver.solve
    seen = {}

    def noisy(self, problem, warm_start=None):
        os.write(1, b"This program contains Ipopt, a library for large-scale nonlinear optimization.\n")
        os.write(2, b'CasADi - WARNING("...") [.../casadi/core/function.cpp]\n')
        seen["trimesh warns"] = logging.getLogger("trimesh").isEnabledFor(logging.WARNING)
        seen["graspopt warns"] = logging.getLogger("graspopt.pipeline").isEnabledFor(logging.WARNING)
        return real(self, problem, warm_start)

    monkeypatch.setattr(GraspSolver, "solve", noisy)
    (tmp_path / "p.toml").write_text(CASE1 + "[solve]\nposture = false\n")
    out = tmp_path / "r.json"
    assert main(["solve", str(tmp_path / "p.toml"), "-q", "--json", str(out)]) == 0
    cap = capfd.readouterr()
    assert (cap.out, cap.err) == ("", "")
    assert seen == {"trimesh warns": False, "graspopt warns": False}  # silent: the exit status says it
    assert json.loads(out.read_text())["status"] == "success"
    assert logging.getLogger().level == root_level  # main() leaves the log as it found it
    # without -q the same run shows the noise (the capture is what silences it), and the table
    assert main(["solve", str(tmp_path / "p.toml"), "--json", str(out)]) == 0
    cap = capfd.readouterr()
    assert "Ipopt" in cap.out and "CasADi" in cap.err and "contact" in cap.out


class _Terminal:
    """A stderr that says it is a terminal and keeps what is written."""

    def __init__(self, tty: bool) -> None:
        self.tty, self.text = tty, []

    def isatty(self) -> bool:
        return self.tty

    def write(self, s: str) -> int:
        self.text.append(s)
        return len(s)

    def flush(self) -> None:
        pass


@pytest.mark.parametrize(
    "flags, tty, shown",
    [([], True, True), (["-q"], True, False), (["-v"], True, False), ([], False, False)],
    ids=["terminal", "terminal -q", "terminal -v", "not a terminal"],
)
def test_a_status_line_shows_only_on_a_terminal_at_the_default_verbosity(
    tmp_path, monkeypatch, capsys, shared_solver, flags, tty, shown
):
    from graspopt import console

    monkeypatch.setattr(console, "DELAY_S", 0.0)  # the solve is short: show the line at once, and at every step
    monkeypatch.setattr(console, "REFRESH_S", 0.0)
    monkeypatch.setenv("COLUMNS", "200")
    term = _Terminal(tty)
    monkeypatch.setattr(sys, "stderr", term)
    (tmp_path / "p.toml").write_text(CASE1 + "[solve]\nposture = false\n")
    assert main(["solve", str(tmp_path / "p.toml"), "--json", str(tmp_path / "r.json"), *flags]) == 0
    text = "".join(term.text)
    assert ("graspopt: solve > stage 1 (" in text) == shown, text
    if shown:
        assert re.search(r"stage 1 \([1-9]\d* IPOPT starts\) \[00:0\d\]", text), text
    assert not console.progress_on()


def test_the_status_line_draws_on_a_real_terminal(tmp_path, monkeypatch, capsys, shared_solver):
    """A pseudo-terminal (of size 0 x 0, as under ``script``: tqdm alone would draw nothing there)."""
    import select

    from graspopt import console

    monkeypatch.setattr(console, "DELAY_S", 0.0)
    monkeypatch.setattr(console, "REFRESH_S", 0.0)
    master, slave = os.openpty()
    term = os.fdopen(slave, "w", buffering=1)
    monkeypatch.setattr(sys, "stderr", term)
    (tmp_path / "p.toml").write_text(CASE1 + "[solve]\nposture = false\n")
    try:
        assert main(["solve", str(tmp_path / "p.toml"), "--json", str(tmp_path / "r.json")]) == 0
        term.flush()
        chunks = []
        while select.select([master], [], [], 0.2)[0]:
            chunks.append(os.read(master, 1 << 16))
    finally:
        term.close()
        os.close(master)
    text = b"".join(chunks).decode("utf-8", "replace")
    assert re.search(r"graspopt: solve > stage 1 \([1-9]\d* IPOPT starts\) \[00:0\d\]", text), text


def test_wants_progress_is_the_terminal_rule():
    from graspopt.console import wants_progress

    assert wants_progress(False, 0, _Terminal(True))
    assert not wants_progress(True, 0, _Terminal(True))
    assert not wants_progress(False, 1, _Terminal(True))
    assert not wants_progress(False, 0, _Terminal(False))
    assert not wants_progress(False, 0, object())  # no isatty at all


def test_cache_info_and_clear(tmp_path, monkeypatch, capsys):
    from graspopt import cache

    monkeypatch.setenv(cache.ENV, str(tmp_path / "c"))
    for kind, n in (("coacd", 2), ("union", 1)):
        for i in range(n):
            cache.load_or_build(kind, cache.content_key(kind, i), lambda: bytes(1000))
    assert main(["cache", "info"]) == 0
    out = capsys.readouterr().out
    assert str(tmp_path / "c") in out
    assert re.search(r"coacd\s+2 entries", out) and re.search(r"union\s+1 entry", out) and "total" in out
    assert main(["cache", "clear", "--kind", "coacd"]) == 0
    assert "removed 2 cache entries of kind coacd" in capsys.readouterr().out
    assert [u.kind for u in cache.usage()] == ["union"]
    assert main(["cache", "clear"]) == 0
    assert "removed 1 cache entry" in capsys.readouterr().out and cache.usage() == []


def test_cache_command_bad_input_is_one_line(tmp_path, monkeypatch, capsys):
    from graspopt import cache

    monkeypatch.setenv(cache.ENV, str(tmp_path / "c"))
    assert main(["cache", "clear", "--kind", "../up"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("graspopt: error: --kind: ") and len(err.splitlines()) == 1
    assert main(["cache"]) == 2
    assert len(capsys.readouterr().err.splitlines()) == 1
    monkeypatch.setenv(cache.ENV, "off")
    assert main(["cache", "info"]) == 0
    assert "cache off" in capsys.readouterr().out
