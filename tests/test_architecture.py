"""The layout as DESIGN.md states it: data flows one way, the model layer loads no CasADi, no private reads."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "graspopt"

#: DESIGN.md's layers, lowest first: a module may import only from its own layer or those before it
LAYERS = [
    # cache: one folder for costly work; console: phases, status line; compiled: CasADi functions as machine code
    {"errors", "rotations", "cache", "console", "compiled"},
    {"model", "objects"},  # a problem holds its object; shapes validate with the model's validators
    {"hands"},  # the hand: URDF through Pinocchio, its kinematics and collision model
    {"conic"},
    {"checks"},
    {"results", "holds"},  # holds: a posture's hold of a disturbance set (the stiffness model the verifier reuses)
    {"multistart"},
    {"stage1"},
    {"stage2"},
    {"capability", "sim"},  # sim: MuJoCo scenes of returned grasps (results, the gripper)
    {"grasps"},  # grasps that start from the hand: antipodal pairs, hand placements (stage 2's solvers)
    {"pipeline"},
    {"viz", "batch"},
    {"cli", "__main__"},  # __main__: python -m graspopt
]
RANK = {name: k for k, layer in enumerate(LAYERS) for name in layer}


def _modules():
    for path in sorted(PKG.rglob("*.py")):
        rel = path.relative_to(PKG)
        if rel.parts[0] == "__init__.py":
            continue
        yield path, rel.parts[0].removesuffix(".py")


def _graspopt_imports(path: Path):
    tree = ast.parse(path.read_text(encoding="utf-8"))
    rel = path.relative_to(PKG.parent).with_suffix("")
    package = list(rel.parts[:-1])
    type_only = {  # imports under `if TYPE_CHECKING:` are annotations, not data flow
        id(n)
        for block in ast.walk(tree)
        if isinstance(block, ast.If) and "TYPE_CHECKING" in ast.unparse(block.test)
        for n in ast.walk(block)
    }
    for node in ast.walk(tree):
        if id(node) in type_only:
            continue
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - node.level + 1]
                target = [*base, *(node.module.split(".") if node.module else [])]
            elif node.module and node.module.startswith("graspopt"):
                target = node.module.split(".")
            else:
                continue
            names = [a.name for a in node.names]
            if len(target) == 1:  # from graspopt import x / from . import x
                yield from (([*target, n], node) for n in names)
            else:
                yield target, node


def test_data_flows_one_way():
    bad = []
    for path, top in _modules():
        for target, node in _graspopt_imports(path):
            other = target[1]
            if other in ("__init__", "__version__") or other == top:
                continue
            assert other in RANK and top in RANK, f"{path}: a package or module DESIGN.md's layers do not list"
            if RANK[other] > RANK[top]:
                bad.append(f"{path.relative_to(PKG)}:{node.lineno} imports {'.'.join(target)}")
    assert not bad, "\n".join(bad)


def _private(name: str) -> bool:
    return name.startswith("_") and not name.startswith("__")


def test_no_module_reads_another_modules_private_names():
    bad = []
    for path, _ in _modules():
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom):
                bad += [f"{path.name}:{node.lineno} {a.name}" for a in node.names if _private(a.name)]
            if isinstance(node, ast.Attribute) and _private(node.attr):
                if not (isinstance(node.value, ast.Name) and node.value.id in ("self", "cls")):
                    bad.append(f"{path.name}:{node.lineno} .{node.attr}")
    assert not bad, bad


#: libraries loaded on first use only: ``import graspopt`` and the command line stay light (issue 24: under 0.5 s)
HEAVY = ("casadi", "pinocchio", "coal", "trimesh", "mujoco", "scipy.optimize", "scipy.spatial", "scipy.sparse", "ray")


def test_importing_graspopt_and_its_command_loads_no_heavy_library():
    code = (
        "import sys, graspopt, graspopt.model, graspopt.objects, graspopt.results, graspopt.cli; "
        f"print(' '.join(m for m in {HEAVY!r} if m in sys.modules))"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == [], f"importing graspopt loaded {r.stdout.strip()}"


@pytest.mark.parametrize("word", ["ValueError", "KeyError", "RuntimeError", "TypeError"])
def test_deliberate_errors_are_graspopt_errors(word):
    """Every raise in the package raises a GraspoptError subclass, never a bare builtin."""
    bad = []
    for path, _ in _modules():
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Raise) and node.exc is not None:
                exc = node.exc.func if isinstance(node.exc, ast.Call) else node.exc
                if isinstance(exc, ast.Name) and exc.id == word:
                    bad.append(f"{path.relative_to(PKG)}:{node.lineno}")
    assert not bad, bad


def test_library_code_does_not_print():
    bad = []
    for path, top in _modules():
        if top == "cli":
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "print":
                bad.append(f"{path.relative_to(PKG)}:{node.lineno}")
    assert not bad, bad
