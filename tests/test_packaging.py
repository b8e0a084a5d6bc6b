"""The wheel carries the whole package and the bundled gripper, found after a plain install from another folder.

A wheel that does not build is a failure, not a skip: the build needs only the
declared build requirements. The installed copy is imported with the
development tree's editable-install finder removed, so a module the wheel
lacks cannot be borrowed from the source tree.
"""

from __future__ import annotations

import ast
import os
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "graspopt"
#: import names whose distribution is named otherwise (and that importlib.metadata cannot map: cmeel installs)
DISTRIBUTION_OF = {"pinocchio": "pin", "hppfcl": "hpp-fcl", "tomli": "tomli"}


def source_modules() -> list[str]:
    """Every module of the source tree, as a path inside the wheel."""
    return sorted(
        str(p.relative_to(ROOT))
        for p in PACKAGE.rglob("*.py")
        if "__pycache__" not in p.parts and "urdf" not in p.parts
    )


#: what a build of the source must not see: environments, caches, earlier build output
NOT_SOURCE = (".git", ".venv", "build", "dist", "*.egg-info", "__pycache__", ".*_cache", ".hypothesis", "out")


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    """The wheel built from a clean copy of the source (no stale build/ of an earlier run)."""
    src = tmp_path_factory.mktemp("src") / "graspopt"
    shutil.copytree(ROOT, src, symlinks=True, ignore=shutil.ignore_patterns(*NOT_SOURCE))
    out = tmp_path_factory.mktemp("wheel")
    r = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", str(src), "--no-deps", "-q", "-w", str(out)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert r.returncode == 0, f"the wheel does not build:\n{r.stderr}"
    wheels = list(out.glob("graspopt-*.whl"))
    assert len(wheels) == 1, f"expected one graspopt wheel, got {wheels}"
    return wheels[0]


def test_wheel_contains_the_urdf_and_py_typed(wheel):
    names = zipfile.ZipFile(wheel).namelist()
    assert "graspopt/urdf/two_finger.urdf" in names
    assert "graspopt/py.typed" in names
    text = zipfile.ZipFile(wheel).read("graspopt/urdf/two_finger.urdf").decode()
    assert text == (ROOT / "urdf" / "two_finger.urdf").read_text()


def test_wheel_contains_every_module_of_the_source_tree(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    missing = [m for m in source_modules() if m not in names]
    assert not missing, f"modules missing from the wheel (pyproject.toml [tool.setuptools] packages): {missing}"


INSTALLED_CHECK = """
import importlib, pkgutil, sys
def dev(hook):  # setuptools' editable-install finders map graspopt.* to the source tree
    return "editable" in getattr(hook, "__module__", "").lower()
sys.meta_path[:] = [f for f in sys.meta_path if not dev(f)]
sys.path_hooks[:] = [h for h in sys.path_hooks if not dev(h)]
sys.path_importer_cache.clear()
import graspopt
names = [m.name for m in pkgutil.walk_packages(graspopt.__path__, "graspopt.")]
for name in names:
    if name.startswith("graspopt.viz"):
        continue  # the viz extra's modules import Meshcat lazily; checked with the rest by the tests
    importlib.import_module(name)
from graspopt.model import GripperSpec
from graspopt.hands.gripper import Gripper
spec = GripperSpec()
Gripper(spec.urdf_path, spec.fingertips)
for name, module in sorted(sys.modules.items()):
    if name.startswith("graspopt") and getattr(module, "__file__", None):
        print(name, module.__file__)
print("urdf", spec.urdf_path)
"""


def test_installed_copy_imports_only_itself_and_finds_its_gripper(wheel, tmp_path):
    target = tmp_path / "site"
    subprocess.run(
        [sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target", str(target), str(wheel)],
        check=True,
        capture_output=True,
        timeout=600,
    )
    env = {**os.environ, "PYTHONPATH": str(target)}
    r = subprocess.run(
        [sys.executable, "-c", INSTALLED_CHECK], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300
    )
    assert r.returncode == 0, r.stderr
    files = dict(line.split(" ", 1) for line in r.stdout.splitlines())
    assert {"graspopt", "graspopt.model", "graspopt.hands.gripper", "graspopt.pipeline", "urdf"} <= set(files)
    elsewhere = {name: f for name, f in files.items() if not Path(f).resolve().is_relative_to(target.resolve())}
    assert not elsewhere, f"modules not from the installed copy: {elsewhere}"


def _top_level_imports(path: Path) -> set[str]:
    """Top-level names imported when the module is (statements in functions and TYPE_CHECKING blocks excluded)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    found: set[str] = set()

    def visit(body: list[ast.stmt]) -> None:
        for node in body:
            if isinstance(node, ast.Import):
                found.update(a.name.split(".")[0] for a in node.names)
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                found.add(node.module.split(".")[0])
            elif isinstance(node, ast.If) and "TYPE_CHECKING" not in ast.unparse(node.test):
                visit(node.body)
                visit(node.orelse)
            elif isinstance(node, ast.Try):
                visit(node.body)

    visit(tree.body)
    return found


def _normalise(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def test_every_module_level_import_is_a_declared_dependency():
    """``pip install .`` alone must be enough to import every module outside the viz extra."""
    import importlib.metadata

    declared = {
        _normalise(re.split(r"[\s<>=!~;\[]", req, maxsplit=1)[0])
        for req in tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["dependencies"]
    }
    dists = importlib.metadata.packages_distributions()
    undeclared = {}
    for path in PACKAGE.rglob("*.py"):
        if "__pycache__" in path.parts or "viz" in path.relative_to(PACKAGE).parts:
            continue
        for name in _top_level_imports(path) - set(sys.stdlib_module_names) - {"graspopt", "__future__"}:
            candidates = {_normalise(d) for d in dists.get(name, [])} | {_normalise(DISTRIBUTION_OF.get(name, name))}
            if not candidates & declared:
                undeclared.setdefault(name, []).append(str(path.relative_to(ROOT)))
    assert not undeclared, f"imported at module level but not in [project] dependencies: {undeclared}"
