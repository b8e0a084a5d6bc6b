"""Every example runs (a smoke test) and says what it should."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
EXPECT = {
    "case1_force_and_weight.py": ["status: success", "posture 0"],
    "case2_weight_only.py": ["status: success", "posture 0"],
    "custom_object.py": ["status: infeasible", "two hard-finger", "status: success"],
    "planning_loop.py": ["success"],
}


def test_every_example_is_listed():
    assert {p.name for p in EXAMPLES.glob("*.py") if not p.name.startswith("_")} == set(EXPECT)


@pytest.mark.parametrize("script", sorted(EXPECT))
def test_example_runs(script, tmp_path):
    r = subprocess.run(
        [sys.executable, str(EXAMPLES / script), "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=600,
        cwd=tmp_path,
    )
    assert r.returncode == 0, r.stderr
    for words in EXPECT[script]:
        assert words in r.stdout, r.stdout
