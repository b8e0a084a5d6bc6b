"""The wheel carries the bundled gripper, found after a plain install from another folder."""

from __future__ import annotations

import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("wheel")
    r = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", str(ROOT), "--no-deps", "-q", "-w", str(out)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    if r.returncode != 0:
        pytest.skip(f"cannot build a wheel here: {r.stderr.strip().splitlines()[-1:]}")
    return next(out.glob("graspopt-*.whl"))


def test_wheel_contains_the_urdf_and_py_typed(wheel):
    names = zipfile.ZipFile(wheel).namelist()
    assert "graspopt/urdf/two_finger.urdf" in names
    assert "graspopt/py.typed" in names
    text = zipfile.ZipFile(wheel).read("graspopt/urdf/two_finger.urdf").decode()
    assert text == (ROOT / "urdf" / "two_finger.urdf").read_text()


def test_installed_copy_finds_its_gripper_from_another_folder(wheel, tmp_path):
    target = tmp_path / "site"
    subprocess.run(
        [sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target", str(target), str(wheel)],
        check=True,
        capture_output=True,
        timeout=600,
    )
    code = (
        "import graspopt, pathlib; from graspopt.model import GripperSpec; from graspopt.stage2.gripper import Gripper;"
        "p = GripperSpec().urdf_path; print(graspopt.__file__); print(p); Gripper(p, GripperSpec().fingertips)"
    )
    env = {**os.environ, "PYTHONPATH": str(target)}
    r = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    module, urdf = r.stdout.split()
    assert Path(module).is_relative_to(target) and Path(urdf).is_relative_to(target)
