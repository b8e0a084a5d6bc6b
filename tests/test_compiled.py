"""Compiled CasADi functions: the same values as interpreted, kept in the cache folder, never a damaged entry."""

from __future__ import annotations

import json
import logging
import os
import subprocess
import sys
import threading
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


def test_a_compiled_function_gives_the_interpreted_values_and_is_compiled_once(folder, monkeypatch):
    fn = _fn()
    ext, ok = comp.compiled(fn)
    assert ok and ext.class_name() == "External" and len(_entries(folder)) == 1
    for a, b in zip(_values(fn), _values(ext), strict=True):
        np.testing.assert_allclose(b, a, rtol=1e-12, atol=1e-15)

    def no_compile(*args, **kwargs):
        raise AssertionError("compiled again")

    monkeypatch.setattr(comp.subprocess, "run", no_compile)  # a hit compiles nothing
    again, ok = comp.compiled(fn)
    assert ok
    for a, b in zip(_values(again), _values(ext), strict=True):
        np.testing.assert_array_equal(a, b)


def test_another_function_is_another_entry(folder):
    assert comp.compiled(_fn(2.0))[1] and comp.compiled(_fn(3.0))[1]
    assert len(_entries(folder)) == 2
    np.testing.assert_allclose(_values(comp.compiled(_fn(3.0))[0])[0], _values(_fn(3.0))[0], rtol=1e-12)


def test_a_damaged_library_is_compiled_again(folder, caplog):
    fn = _fn()
    comp.compiled(fn)
    (entry,) = _entries(folder)
    lib = entry / "function.so"
    lib.write_bytes(lib.read_bytes()[:1000])  # torn
    with caplog.at_level(logging.WARNING, logger="graspopt.compiled"):
        ext, ok = comp.compiled(fn)
    assert ok and "damaged or wrong" in caplog.text
    np.testing.assert_allclose(_values(ext)[1], _values(fn)[1], rtol=1e-12)


def test_a_whole_library_that_computes_something_else_is_never_used(folder, caplog):
    """Another function's library under this key, with a matching checksum: the probe refuses it."""
    fn, other = _fn(2.0), _fn(5.0)
    comp.compiled(fn)
    comp.compiled(other)
    mine, theirs = (folder / comp.entry_key(f)[:32] for f in (fn, other))
    (mine / "function.so").write_bytes((theirs / "function.so").read_bytes())
    (mine / "function.sha256").write_text((theirs / "function.sha256").read_text())
    with caplog.at_level(logging.WARNING, logger="graspopt.compiled"):
        ext, ok = comp.compiled(fn)
    assert ok and "damaged or wrong" in caplog.text
    np.testing.assert_allclose(_values(ext)[0], _values(fn)[0], rtol=1e-12)


def test_two_writers_at_once_both_get_the_library(folder):
    fn, results = _fn(7.0), []
    threads = [threading.Thread(target=lambda: results.append(comp.compiled(fn))) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert [ok for _, ok in results] == [True, True]
    assert len(_entries(folder)) == 1 and not [p for p in folder.iterdir() if p.name.startswith(".tmp-")]
    for ext, _ in results:
        np.testing.assert_allclose(_values(ext)[0], _values(fn)[0], rtol=1e-12)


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
        assert comp.compiled(fn) == (fn, False)
    finally:
        comp.compiler.cache_clear()
    assert _entries(folder) == []


def test_a_function_too_big_to_compile_soon_stays_interpreted(folder, monkeypatch):
    fn = _fn()
    monkeypatch.setattr(comp, "MAX_INSTRUCTIONS", fn.n_instructions() - 1)
    assert comp.compiled(fn) == (fn, False)
    assert _entries(folder) == []


def test_a_case_study_gives_the_same_answer_compiled_or_interpreted(tmp_path):
    """Both processes solve case 1 (one with compilation off); every figure but the timings is equal."""
    code = (
        "import json, sys; import graspopt; from graspopt.model.cases import case_study; "
        "d = graspopt.GraspSolver().solve(case_study('case1_force_and_weight')).to_dict(); "
        "json.dump(d, open(sys.argv[1], 'w'))"
    )
    out = {}
    for mode in ("on", "off"):
        env = {**os.environ, comp.ENV: mode}
        subprocess.run([sys.executable, "-c", code, str(tmp_path / mode)], check=True, env=env, timeout=300)
        out[mode] = json.loads((tmp_path / mode).read_text())

    assert out["on"]["timing"]["compiled"] and not out["off"]["timing"]["compiled"]
    assert strip_times(out["on"]) == strip_times(out["off"])
