"""ruff and mypy, as configured in pyproject.toml, are clean."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize(
    "cmd",
    [
        [sys.executable, "-m", "ruff", "check", "graspopt", "tests", "benchmarks", "examples", "docs"],
        [sys.executable, "-m", "ruff", "format", "--check", "graspopt", "tests", "benchmarks", "examples", "docs"],
        [sys.executable, "-m", "mypy"],
    ],
    ids=["ruff-check", "ruff-format", "mypy"],
)
def test_tool_is_clean(cmd):
    if importlib.util.find_spec(cmd[2]) is None:
        pytest.skip(f"{cmd[2]} is not installed")
    r = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr
