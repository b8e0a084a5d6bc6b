"""Compiled CasADi functions: the same values as interpreted, compiled in the background, never a damaged entry."""

from __future__ import annotations

import json
import logging
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from conftest import strip_times

from graspopt import cache
from graspopt import compiled as comp

pytestmark = pytest.mark.skipif(comp.compiler() is None, reason="no C compiler")


def _fn(scale: float = 2.0, name: str = "probe_fn") -> ca.Function:
    x, y = ca.SX.sym("x", 3), ca.SX.sym("y", 2)
    return ca.Function(name, [x, y], [ca.sin(x) * scale + ca.sumsqr(y), ca.exp(y[0]) * ca.norm_2(x)])


@pytest.fixture
def folder(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.setenv(cache.ENV, str(tmp_path))
    monkeypatch.delenv(comp.ENV, raising=False)
    return tmp_path / comp.KIND


def _entries(folder: Path) -> list[Path]:
    return sorted(p for p in folder.iterdir() if not p.name.startswith(".")) if folder.is_dir() else []


def _values(fn: ca.Function, seed: int = 1) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    return [np.asarray(v, float) for v in fn(rng.normal(size=3), rng.normal(size=2))]


def _ready(fn: ca.Function) -> ca.Function:
    """The compiled function, waiting for its background compile."""
    handle = comp.compiled(fn)
    assert handle.wait(), "not compiled"
    return handle.function


def test_the_interpreted_function_serves_until_the_library_is_ready(folder):
    fn = _fn(4.0)
    handle = comp.compiled(fn)
    assert handle.function is fn or handle.is_compiled  # at once: no solve waits for the compiler
    assert handle.wait() and handle.function.class_name() == "External"
    assert len(_entries(folder)) == 1 and not [p for p in folder.iterdir() if p.name.startswith(".tmp-")]


def test_a_compiled_function_gives_the_interpreted_values_bit_for_bit_and_is_compiled_once(folder, monkeypatch):
    fn = _fn()
    ext = _ready(fn)
    for a, b in zip(_values(fn), _values(ext), strict=True):
        np.testing.assert_array_equal(b, a)

    def no_compile(*args, **kwargs):
        raise AssertionError("compiled again")

    monkeypatch.setattr(comp.subprocess, "Popen", no_compile)  # a hit compiles nothing
    again = comp.compiled(fn)
    assert again.is_compiled
    for a, b in zip(_values(again.function), _values(ext), strict=True):
        np.testing.assert_array_equal(a, b)


def test_another_function_is_another_entry(folder):
    _ready(_fn(2.0))
    three = _ready(_fn(3.0))
    assert len(_entries(folder)) == 2
    np.testing.assert_array_equal(_values(three)[0], _values(_fn(3.0))[0])


def test_a_damaged_library_is_compiled_again(folder, caplog):
    fn = _fn()
    _ready(fn)
    (entry,) = _entries(folder)
    lib = entry / "function.so"
    lib.write_bytes(lib.read_bytes()[:1000])  # torn
    with caplog.at_level(logging.WARNING, logger="graspopt.compiled"):
        handle = comp.compiled(fn)
    assert "damaged or wrong" in caplog.text
    assert handle.wait()
    np.testing.assert_array_equal(_values(handle.function)[1], _values(fn)[1])


def test_a_whole_library_that_computes_something_else_is_never_used(folder, caplog):
    """Another function's library under this key, with a matching checksum: the probe refuses it."""
    fn, other = _fn(2.0), _fn(5.0)
    _ready(fn)
    _ready(other)
    mine, theirs = (cache.folder_entry(comp.KIND, comp.entry_key(f)) for f in (fn, other))
    (mine / "function.so").write_bytes((theirs / "function.so").read_bytes())
    (mine / "function.sha256").write_text((theirs / "function.sha256").read_text())
    with caplog.at_level(logging.WARNING, logger="graspopt.compiled"):
        handle = comp.compiled(fn)
    assert "damaged or wrong" in caplog.text and not handle.is_compiled  # never used
    assert handle.wait()
    np.testing.assert_array_equal(_values(handle.function)[0], _values(fn)[0])


def test_two_writers_at_once_both_get_the_library(folder):
    fn, results = _fn(7.0), []
    threads = [threading.Thread(target=lambda: results.append(comp.compiled(fn))) for _ in range(2)]  # two compiles
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert [h.wait() for h in results] == [True, True]
    assert len(_entries(folder)) == 1 and not [p for p in folder.iterdir() if p.name.startswith(".tmp-")]
    for h in results:
        np.testing.assert_array_equal(_values(h.function)[0], _values(fn)[0])


@pytest.mark.parametrize("how", ["off", "no compiler", "no cache"])
def test_without_a_compiler_or_cache_the_function_is_interpreted(folder, monkeypatch, how):
    if how == "off":
        monkeypatch.setenv(comp.ENV, "off")
    elif how == "no compiler":
        monkeypatch.setenv("CC", "/nonexistent/cc")
        comp.compiler.cache_clear()
    else:
        monkeypatch.setenv(cache.ENV, "off")
    fn = _fn()
    try:
        handle = comp.compiled(fn)
        assert not handle.wait() and handle.function is fn
    finally:
        comp.compiler.cache_clear()
    assert _entries(folder) == []


def test_a_function_too_big_to_compile_soon_stays_interpreted(folder, monkeypatch):
    fn = _fn()
    monkeypatch.setattr(comp, "MAX_INSTRUCTIONS", fn.n_instructions() - 1)
    handle = comp.compiled(fn)
    assert not handle.wait() and handle.function is fn
    assert _entries(folder) == []


def test_a_case_study_gives_the_same_answer_compiled_or_interpreted(tmp_path):
    """Case 1 solved with compilation off, and again once its libraries are built: the same result but timings."""
    code = (
        "import json, sys; import graspopt; from graspopt.model.cases import case_study; "
        "d = graspopt.GraspSolver().solve(case_study('case1_force_and_weight')).to_dict(); "
        "json.dump(d, open(sys.argv[1], 'w'))"
    )
    env = {**os.environ, cache.ENV: str(tmp_path / "cache")}

    def run(mode: str) -> dict:
        subprocess.run(
            [sys.executable, "-c", code, str(tmp_path / mode)], check=True, env={**env, comp.ENV: mode}, timeout=300
        )
        return json.loads((tmp_path / mode).read_text())

    first = run("on")  # starts the background compiles
    entries = tmp_path / "cache" / comp.KIND
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and len(list(entries.glob("*/function.sha256"))) < 2:
        time.sleep(0.5)
    out = {"on": run("on"), "off": run("off")}
    assert out["on"]["timing"]["compiled"] and not out["off"]["timing"]["compiled"]
    assert strip_times(out["on"]) == strip_times(out["off"]) == strip_times(first)
