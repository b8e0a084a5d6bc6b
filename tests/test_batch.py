"""Batches: records identical to solving each problem alone, surviving killed workers, resumable, on Ray too.

The problems are stage-1 only (``posture = false``, two starts) but for a few
with stage 2, so the file stays fast; the reference of every record is the
same problem solved alone by a fresh GraspSolver in this process.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import signal
import socket
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import pytest
from conftest import strip_times

from graspopt import GraspSolver, Problem
from graspopt.batch import (
    BatchItem,
    LocalEngine,
    Record,
    derive_seed,
    flat_fields,
    load_spec,
    read_records,
    solve_many,
    write_parquet,
)
from graspopt.batch.cli import add_batch_parser, batch_main
from graspopt.batch.outputs import OutputError, OutputLock, OutputLocked, lock_path
from graspopt.batch.worker import CRASH_HOOK_ENV
from graspopt.cli import main as cli_main
from graspopt.errors import SolverError

SEED = 7
SHAPES = [
    {"shape": "sphere", "radius": 0.05, "weight": 5.0},
    {"shape": "box", "size": [0.05, 0.04, 0.04], "mass": 0.3},
    {"shape": "cylinder", "radius": 0.03, "height": 0.1, "mass": 0.3},
    {"shape": "ellipsoid", "radii": [0.05, 0.04, 0.03], "mass": 0.3},
]
TASKS = [{"force": [0.0, 10.0, 0.0]}, {}, {"moment": [0.0, 0.0, 0.05]}, {"force": [2.0, 0.0, 0.0]}]
STAGE2 = {"p03", "p17"}  # the few problems with a posture (of a sphere)


def _problem(k: int) -> Problem:
    if f"p{k:02d}" in STAGE2:
        return Problem.from_dict(
            {"object": SHAPES[0], "task": TASKS[k % 4], "solve": {"starts": 2, "posture_starts": 2}}
        )
    solve = {"posture": False, "starts": 2}
    return Problem.from_dict({"object": SHAPES[k % 4], "task": TASKS[(k // 4) % 4], "solve": solve})


ITEMS = [BatchItem(f"p{k:02d}", _problem(k)) for k in range(40)]


def _alone(item: BatchItem) -> dict:
    """The record's reference: the problem solved alone by a new solver with the derived seed."""
    res = GraspSolver().solve(item.problem.with_seed(derive_seed(SEED, item.id)))
    return json.loads(res.to_json())


@pytest.fixture(scope="module")
def reference() -> dict[str, dict]:
    return {item.id: _alone(item) for item in ITEMS}


def _same(record: Record, expected: dict) -> None:
    assert record.result is not None, record.message
    assert (record.status, record.reason_code, record.message) == (
        expected["status"],
        expected["reason_code"],
        expected["message"],
    )
    assert strip_times(record.result) == strip_times(expected)


def _by_id(path) -> dict[str, Record]:
    records = read_records(path)
    ids = [r.id for r in records]
    assert len(ids) == len(set(ids)), "duplicate records"
    return {r.id: r for r in records}


def test_derived_seeds_are_a_hash_of_batch_seed_and_id():
    expected = int.from_bytes(hashlib.sha256(b"graspopt.batch/1:7:p00").digest()[:8], "big") % 2**31
    assert derive_seed(7, "p00") == expected
    seeds = {derive_seed(SEED, item.id) for item in ITEMS}
    assert len(seeds) == len(ITEMS)
    assert derive_seed(8, "p00") != derive_seed(7, "p00")


def test_forty_problems_on_two_workers_match_each_solved_alone(reference, tmp_path):
    out = tmp_path / "results.jsonl"
    run = solve_many(ITEMS, workers=2, seed=SEED, out=out)
    yielded = [r.id for r in run]
    assert sorted(yielded) == sorted(reference)
    records = _by_id(out)
    assert len(records) == 40
    assert sum(r.status == "success" for r in records.values()) >= 36
    assert all(records[i].result["postures"] for i in STAGE2 if records[i].status == "success")
    for item_id, expected in reference.items():
        _same(records[item_id], expected)
        assert records[item_id].result["problem"]["solve"]["seed"] == derive_seed(SEED, item_id)
    s = run.summary
    assert (s.solved, s.problems, s.resumed, s.interrupted) == (40, 40, 0, False)
    assert s.statuses["success"] == sum(r.status == "success" for r in records.values())
    assert ["success", str(s.statuses["success"])] in [line.split() for line in s.table().splitlines()]


def test_killed_workers_lose_no_problem(reference, tmp_path, monkeypatch):
    # p05 kills its first worker (then succeeds elsewhere), p11 kills every worker it reaches
    monkeypatch.setenv(CRASH_HOOK_ENV, "p05:1,p11")
    out = tmp_path / "results.jsonl"
    run = solve_many(ITEMS, workers=2, seed=SEED, out=out)
    seen = 0
    for _ in run:
        seen += 1
        if seen == 10:  # and one SIGKILL from outside, mid-run
            os.kill(run.engine.pids[0], signal.SIGKILL)
    records = _by_id(out)
    assert seen == 40 and len(records) == 40
    assert (records["p11"].status, records["p11"].reason_code) == ("failed", "worker_lost")
    assert "killed 2 workers" in records["p11"].message and "SIGKILL" in records["p11"].message
    for item_id, expected in reference.items():
        if item_id != "p11":
            _same(records[item_id], expected)


def test_an_interrupted_batch_resumes_to_the_same_records(reference, tmp_path):
    items, out = ITEMS[:12], tmp_path / "results.jsonl"
    with solve_many(items, workers=2, seed=SEED, out=out) as run:
        for k, _ in enumerate(run, 1):
            if k == 5:
                break
    assert len(out.read_text().splitlines()) == 5
    assert run.summary.interrupted
    done = {r.id for r in read_records(out)}
    torn_id = next(i.id for i in items if i.id not in done)
    line = json.dumps({"id": torn_id, "status": "success", "reason_code": "", "message": "", "result": None})
    with out.open("a") as fh:  # a crash in the middle of a write
        fh.write(line[: len(line) // 2])
    run = solve_many(items, workers=2, seed=SEED, out=out)
    assert "torn" in run.records.repair_note
    again = [r.id for r in run]
    assert sorted(again) == sorted(i.id for i in items if i.id not in done)
    assert run.summary.resumed == 5
    records = _by_id(out)
    assert sorted(records) == sorted(i.id for i in items)
    for item_id in records:
        _same(records[item_id], reference[item_id])
    assert list(solve_many(items, workers=2, seed=SEED, out=out)) == []  # all done: nothing to solve
    with pytest.raises(Exception, match="another batch seed"):
        solve_many(items, workers=2, seed=SEED + 1, out=out)


def test_bad_problems_are_failed_records_and_the_batch_completes(reference, tmp_path, capsys):
    spec = tmp_path / "spec.jsonl"
    good = [{"id": i.id, **_tables(i)} for i in ITEMS[:3]]
    lines = [json.dumps(g) for g in good]
    lines.insert(1, json.dumps({"id": "blob", "object": {"shape": "blob", "mass": 1.0}}))
    lines.insert(2, "{not json")
    lines.append(
        json.dumps(
            {"id": "no_urdf", "object": SHAPES[0], "gripper": {"urdf": "missing.urdf", "fingertips": ["a", "b"]}}
        )
    )
    spec.write_text("\n".join(lines) + "\n")
    parser = argparse.ArgumentParser()
    add_batch_parser(parser.add_subparsers(dest="command"), argparse.ArgumentParser(add_help=False))
    out = tmp_path / "results.jsonl"
    args = parser.parse_args(["batch", str(spec), "--out", str(out), "--workers", "2", "--seed", str(SEED), "-q"])
    assert batch_main(args) == 0
    records = _by_id(out)
    assert len(records) == 6
    assert (records["blob"].status, records["blob"].reason_code) == ("failed", "bad_problem")
    assert "object.shape" in records["blob"].message and "blob" in records["blob"].message
    assert records["line-3"].reason_code == "bad_problem" and "not valid JSON" in records["line-3"].message
    assert records["no_urdf"].reason_code == "bad_problem" and "missing.urdf" in records["no_urdf"].message
    for item in ITEMS[:3]:
        _same(records[item.id], reference[item.id])
    assert capsys.readouterr().out == ""  # -q: no table


def _tables(item: BatchItem) -> dict:
    d = item.problem.to_dict()
    d["gripper"] = {"urdf": "two_finger"}
    return d


def test_a_problem_past_the_timeout_is_failed_and_its_worker_replaced():
    # one worker, stopped at each timeout (no grace): the second problem runs on its replacement
    items = [BatchItem(f"s2-{k}", ITEMS[3].problem.with_seed(k)) for k in range(2)]
    records = list(LocalEngine(workers=1, timeout_s=0.01, grace_s=0.0).run(items))
    assert sorted(r.id for r in records) == ["s2-0", "s2-1"]
    assert all((r.status, r.reason_code) == ("failed", "timeout") for r in records)
    assert all("(timeout 0.01 s)" in r.message for r in records)
    # within the grace period, a problem that returns late (IPOPT's max_wall_time cut its calls short) is failed too
    (late,) = solve_many(ITEMS[:1], workers=1, seed=SEED, timeout_s=0.01)
    assert (late.status, late.reason_code, late.result) == ("failed", "timeout", None)
    assert late.message.startswith("took") and late.timing["wall_s"] > 0.01


def test_grid_folder_and_jsonl_specs_give_stable_ids(tmp_path):
    grid = tmp_path / "grid.toml"
    grid.write_text(
        "seed = 3\nseeds = 2\n[solve]\nposture = false\n"
        '[[objects]]\nshape = "sphere"\nradius = 0.05\nweight = 5.0\n'
        '[[objects]]\nshape = "box"\nsize = [0.05, 0.04, 0.04]\nmass = 0.3\n'
        "[[tasks]]\nforce = [0.0, 10.0, 0.0]\n[[tasks]]\nmoment = [0.0, 0.0, 0.05]\n"
        '[[hands]]\nurdf = "two_finger"\n'
    )
    spec = load_spec(grid)
    ids = [i.id for i in spec.items]
    assert spec.seed == 3 and len(ids) == 8 == len(set(ids))
    assert sum(i.startswith("sphere-") for i in ids) == 4 and sum(i.startswith("box-") for i in ids) == 4
    assert ids == [i.id for i in load_spec(grid).items]
    swapped = grid.read_text().replace("[0.0, 10.0, 0.0]", "[0.0, 10.00, 0.0]")  # same problem, other text
    grid.write_text(swapped)
    assert ids == [i.id for i in load_spec(grid).items]
    folder = tmp_path / "problems"
    folder.mkdir()
    (folder / "ball.toml").write_text('[object]\nshape = "sphere"\nradius = 0.05\nweight = 5.0\n')
    (folder / "broken.toml").write_text("[object\n")
    items = {i.id: i for i in load_spec(folder).items}
    assert sorted(items) == ["ball", "broken"] and items["broken"].problem is None and items["broken"].error
    jsonl = tmp_path / "p.jsonl"
    jsonl.write_text(json.dumps({"object": SHAPES[1]}) + "\n" + json.dumps({"id": "named", "object": SHAPES[1]}) + "\n")
    a, b = load_spec(jsonl).items
    assert a.id.startswith("box-") and b.id == "named"


def test_parquet_holds_the_flat_fields(reference, tmp_path):
    pq = pytest.importorskip("pyarrow.parquet")
    rec = Record.of("p00", GraspSolver().solve(ITEMS[0].problem.with_seed(derive_seed(SEED, "p00"))), 0.1)
    write_parquet([rec, Record.failed("x", "bad_problem", "no")], tmp_path / "r.parquet")
    table = pq.read_table(tmp_path / "r.parquet").to_pylist()
    expected = reference["p00"]
    assert table[0]["objective"] == pytest.approx(expected["stage1"]["objective"], rel=1e-12)
    assert table[0]["shape"] == "sphere" and table[0]["force_y_N"] == 10.0 and table[0]["n_postures"] == 0
    assert table[1]["status"] == "failed" and table[1]["objective"] is None
    assert set(table[0]) == set(flat_fields(rec))
    assert (table[0]["gripper"], table[0]["tendon_ends"]) == ("two_finger", "")
    record = json.loads(json.dumps(rec.result))  # an MJCF hand's answer, its tendons on other ends
    record["problem"]["gripper"] = {"preset": "shadow_right", "mjcf": "/x/reach.xml",
                                    "tendon_ends": {"robot0:T_MFJ1c": "upper", "robot0:T_FFJ1c": "upper"}}  # fmt: skip
    row = flat_fields(replace(rec, result=record))
    assert (row["gripper"], row["tendon_ends"]) == ("shadow_right", "robot0:T_FFJ1c=upper;robot0:T_MFJ1c=upper")


@pytest.fixture(scope="module")
def ray_cluster():
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=2, include_dashboard=False)
    yield ray
    ray.shutdown()


def test_ray_engine_gives_the_same_records(reference, ray_cluster, tmp_path):
    items = [i for i in ITEMS if i.id not in STAGE2][:10]
    out = tmp_path / "results.jsonl"
    run = solve_many(items, workers=2, engine="ray", seed=SEED, out=out)
    assert len(list(run)) == 10
    records = _by_id(out)
    assert sorted(records) == sorted(i.id for i in items)
    for item_id, rec in records.items():
        _same(rec, reference[item_id])


def test_simulate_adds_each_grasps_report_and_the_held_rate(tmp_path, capsys):
    """``graspopt batch --simulate``: each success's record carries its MuJoCo report, the table its held rate."""
    pytest.importorskip("mujoco")
    spec = tmp_path / "spec"
    spec.mkdir()
    for name in ("a", "b"):
        (spec / f"{name}.toml").write_text('[object]\nshape = "sphere"\nradius = 0.05\nweight = 5.0\n')
    out = tmp_path / "r.jsonl"
    parser = argparse.ArgumentParser()
    add_batch_parser(parser.add_subparsers(dest="command"), argparse.ArgumentParser(add_help=False))
    args = parser.parse_args(["batch", str(spec), "--out", str(out), "--workers", "1", "--simulate"])
    assert batch_main(args) == 0
    records = read_records(out)
    assert len(records) == 2 and all(r.status == "success" for r in records)
    for r in records:
        sim = r.result["simulation"]
        assert sim["held"] is True and sim["protocol"] == "task"
        assert flat_fields(r)["sim_held"] is True and flat_fields(r)["sim_max_displacement_m"] < 1e-3
    assert "held in simulation (task): 2 of 2 (100 %)" in capsys.readouterr().out


# -- outputs: checked before work, one writer per records file -----------------------------------------------


def _spec_file(tmp_path, items) -> str:
    spec = tmp_path / "spec.jsonl"
    spec.write_text("".join(json.dumps({"id": i.id, **_tables(i)}) + "\n" for i in items))
    return str(spec)


def _no_solving(monkeypatch) -> None:
    """Make any solve an internal error (exit 1): an exit 2 then shows that nothing was solved."""

    def run(self, items):
        raise AssertionError("a problem was solved")
        yield

    monkeypatch.setattr(LocalEngine, "run", run)


def _one_error_line(capsys, *words: str) -> str:
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("graspopt: error: "), err
    assert all(w in err for w in words), err
    return err


def test_a_second_batch_on_the_same_out_exits_2_and_no_id_is_written_twice(tmp_path, capsys):
    items, out = ITEMS[:4], tmp_path / "results.jsonl"
    argv = ["batch", _spec_file(tmp_path, items), "--out", str(out), "--workers", "1", "--seed", str(SEED), "-q"]
    first = solve_many(items, workers=1, seed=SEED, out=out)
    assert next(first).id in {i.id for i in items}  # the first batch is running
    assert cli_main(argv) == 2
    _one_error_line(capsys, "--out", repr(str(out)), f"process {os.getpid()} on host {socket.gethostname()}")
    with pytest.raises(OutputLocked) as locked:
        solve_many(items, workers=1, seed=SEED, out=out)
    assert (locked.value.field, locked.value.pid, locked.value.path) == ("out", os.getpid(), str(out))
    assert len(list(first)) == 3
    assert not lock_path(out).exists()  # released at the end
    assert cli_main(argv) == 0  # resumes: every id done, nothing solved again
    assert sorted(_by_id(out)) == sorted(i.id for i in items) and len(out.read_text().splitlines()) == 4


def test_the_lock_of_a_killed_batch_is_taken_over(tmp_path, caplog):
    out = tmp_path / "results.jsonl"
    holder = "import sys, time; from graspopt.batch.outputs import OutputLock; OutputLock(sys.argv[1]).acquire(); "
    holder += "print('locked', flush=True); time.sleep(60)"
    child = subprocess.Popen([sys.executable, "-c", holder, str(out)], stdout=subprocess.PIPE, text=True)
    try:
        assert child.stdout.readline().strip() == "locked"
        with pytest.raises(OutputLocked) as locked:
            solve_many(ITEMS[:1], seed=SEED, out=out)
        assert locked.value.pid == child.pid and locked.value.host == socket.gethostname()
    finally:
        child.kill()  # SIGKILL: the lock file stays behind, naming a dead pid
        child.wait()
    assert json.loads(lock_path(out).read_text())["pid"] == child.pid
    bad = BatchItem("unreadable", None, "bad")  # a record without a worker: fast
    with caplog.at_level("WARNING", logger="graspopt.batch"):
        assert [r.id for r in solve_many([bad], out=out)] == ["unreadable"]
    assert f"taking over the lock of process {child.pid}" in caplog.text and "no longer running" in caplog.text
    assert not lock_path(out).exists()
    # a lock file of another host is not taken over (its process cannot be seen from here)
    lock_path(out).write_text(json.dumps({"pid": 1, "host": "another-host"}))
    with pytest.raises(OutputLocked, match=r"another-host.*delete the lock file"):
        solve_many([bad], out=tmp_path / "results.jsonl")


@pytest.mark.parametrize("case", ["missing_folder", "read_only", "folder", "file_as_folder", "spec", "parquet", "same"])
def test_unwritable_outputs_exit_2_before_any_solve(case, tmp_path, capsys, monkeypatch):
    _no_solving(monkeypatch)
    out, parquet, spec = tmp_path / "results.jsonl", None, _spec_file(tmp_path, ITEMS[:1])
    out.write_text(Record.failed("other", "bad_problem", "x").to_line() + "\n")
    before, spec_text = out.read_text(), Path(spec).read_text()
    if case == "missing_folder":
        out = tmp_path / "missing" / "results.jsonl"
    elif case == "read_only":
        out.chmod(0o444)
    elif case == "folder":
        out = tmp_path
    elif case == "file_as_folder":
        out = out / "results.jsonl"
    elif case == "spec":  # the records would be appended to the spec
        out = Path(spec)
    elif case == "parquet":
        parquet = tmp_path / "missing" / "r.parquet"
    else:
        parquet = out
    argv = ["batch", spec, "--out", str(out), "--workers", "1", "-q"]
    assert cli_main(argv + (["--parquet", str(parquet)] if parquet else [])) == 2
    flag, path = ("--parquet", parquet) if parquet else ("--out", out)
    _one_error_line(capsys, f"error: {flag}: ", repr(str(path)))
    assert (tmp_path / "results.jsonl").read_text() == before and Path(spec).read_text() == spec_text  # nothing written
    assert not list(tmp_path.rglob("*.lock"))
    if case not in ("spec", "parquet", "same"):
        with pytest.raises(OutputError) as refused:  # the API too, before any worker starts
            solve_many(ITEMS[:1], out=out)
        assert (refused.value.field, refused.value.path) == ("out", str(out))


@pytest.mark.parametrize("failure", [KeyboardInterrupt, SolverError])
def test_the_lock_is_released_on_every_way_out(failure, tmp_path, monkeypatch):
    def run(self, items):
        yield Record.failed(items[0].id, "error", "solved")
        raise failure("stop")

    monkeypatch.setattr(LocalEngine, "run", run)
    out = tmp_path / "results.jsonl"
    argv = ["batch", _spec_file(tmp_path, ITEMS[:2]), "--out", str(out), "--workers", "1", "-q"]
    assert cli_main(argv) == (130 if failure is KeyboardInterrupt else 1)
    assert not lock_path(out).exists() and len(read_records(out)) == 1
    run = solve_many(ITEMS[:2], out=out)  # never started, closed: released
    assert lock_path(out).exists()
    run.close()
    assert not lock_path(out).exists()
    with OutputLock(out) as lock:  # and free
        assert lock.held


def test_placed_primitives_run_on_one_and_two_workers(tmp_path, capsys):
    solve = {"posture": False, "starts": 2}
    objects = [
        {"shape": "sphere", "radius": 0.04, "weight": 5.0, "position": [0.03, 0.0, 0.0]},
        {"shape": "box", "size": [0.05, 0.04, 0.03], "mass": 0.3, "position": [0.0, 0.01, 0.02], "rpy": [0.3, 0, 0.5]},
    ]
    items = [BatchItem(f"placed{k}", Problem.from_dict({"object": o, "solve": solve})) for k, o in enumerate(objects)]
    spec = _spec_file(tmp_path, items)
    expected = {i.id: _alone(i) for i in load_spec(spec).items}  # as read back (rpy goes through its rotation)
    for workers in (1, 2):
        out = tmp_path / f"w{workers}.jsonl"
        assert cli_main(["batch", spec, "--out", str(out), "--workers", str(workers), "--seed", str(SEED), "-q"]) == 0
        records = _by_id(out)
        assert sorted(records) == sorted(expected)
        for item_id, rec in records.items():
            assert rec.status == "success", rec.message
            _same(rec, expected[item_id])
