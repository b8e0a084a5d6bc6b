"""Do the returned grasps hold in MuJoCo? Held rates under the task and under BODex's shake, per hand. Not a test.

Run: ``python benchmarks/sim.py`` (``--quick`` for a smoke run of about 20
problems, ``--seeds N`` for the seeds of each primitive and preset-hand case,
``--paper`` for the paper's formulation: decoupled soft-finger limits and no
squeeze margin; the full run takes several minutes). One :class:`GraspSolver` solves a mixed set
through the whole pipeline (stage 1, stage 2, the independent checks):

* two-finger primitives: the five shapes x four tasks of ``benchmarks/batch.py``
  with the default gripper, each with ``--seeds`` seeds;
* meshes: ``examples/mug.toml`` and ``examples/bottle.toml`` with stage 2 on
  (about 20 s each; left out of ``--quick``);
* preset hands (example-robot-data): Allegro right with 2 and 3 fingers on a
  45 mm sphere of 3 N, the Panda hand on a 50x60x70 mm box and a 25 mm x 70 mm
  cylinder of 3 N, Baxter's gripper on a 40x30x50 mm box of 3 N; soft contacts,
  mu 0.9, torsion 5 mm, safety 1.25.

Every success is simulated (:func:`graspopt.sim.simulate`, posture 0) under
``task`` (the task's load for 1 s) and ``shake`` (the weight along each of
+-x, +-y, +-z in turn, six trials). A trial holds when the object's centre of
mass moves less than 5 mm and it turns less than 5 deg. Per group and overall
the table prints: problems tried and solved, grasps simulated, held under the
task, held under shake (all six directions, and the share of the 6 N shake
trials), the median and 90th percentile of the task displacement [mm], and the
mean wall time per simulated grasp [s] per protocol (scene building included).
Then the grasps that fell under the task. BODex's own figure is printed for
comparison.

Needs the ``sim`` and ``hands`` extras (``pip install "graspopt[sim,hands]"``: MuJoCo, CoACD for the
meshes, the preset hands' URDFs).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from graspopt import GraspSolver, Problem

sys.path.insert(0, str(Path(__file__).resolve().parent))
from batch import SHAPES, TASKS

if sys.version_info >= (3, 11):
    import tomllib
else:
    import tomli as tomllib

BODEX = "BODex (MuJoCo, its own benchmark): > 75 % success"

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"

MESHES = ["mug.toml", "bottle.toml"]

HAND_CONTACT = {"model": "soft", "mu": 0.9, "torsion": 0.005, "safety": 1.25}
SPHERE45 = {"shape": "sphere", "radius": 0.045, "weight": 3.0}
#: group -> (label, object, gripper table, contacts)
HANDS: dict[str, list[tuple[str, dict[str, Any], dict[str, Any], int]]] = {
    "allegro 2 fingers": [
        ("allegro 2, sphere 45", SPHERE45, {"preset": "allegro_right", "fingers": ["thumb", "index"]}, 2),
    ],
    "allegro 3 fingers": [
        ("allegro 3, sphere 45", SPHERE45, {"preset": "allegro_right", "fingers": ["thumb", "index", "middle"]}, 3),
    ],
    "panda hand": [
        (
            "panda, box 50x60x70",
            {"shape": "box", "size": [0.05, 0.06, 0.07], "weight": 3.0},
            {"preset": "panda_hand"},
            2,
        ),
        (
            "panda, cylinder r25 h70",
            {"shape": "cylinder", "radius": 0.025, "height": 0.07, "weight": 3.0},
            {"preset": "panda_hand"},
            2,
        ),
    ],
    "baxter gripper": [
        (
            "baxter, box 40x30x50",
            {"shape": "box", "size": [0.04, 0.03, 0.05], "weight": 3.0},
            {"preset": "baxter_gripper"},
            2,
        ),
    ],
}

PRIMITIVES, MESH_GROUP = "two-finger primitives", "meshes"


@dataclass
class Case:
    """One problem of the set and what became of it."""

    group: str
    label: str
    problem: Problem
    status: str = ""
    task: Any = None  # SimReport
    shake: Any = None  # SimReport
    error: str = ""


@dataclass
class Group:
    """The cases of one group."""

    name: str
    cases: list[Case] = field(default_factory=list)


def primitive_cases(seeds: int, tasks: list[int]) -> list[Case]:
    out = []
    for shape in SHAPES:
        for j in tasks:
            for s in range(seeds):
                p = Problem.from_dict(
                    {
                        "object": shape,
                        "task": TASKS[j],
                        "contact": {"model": "soft", "mu": 0.8},
                        "solve": {"seed": s},
                    }
                )
                out.append(Case(PRIMITIVES, f"{shape['shape']}-t{j}-s{s}", p))
    return out


def mesh_cases() -> list[Case]:
    out = []
    for name in MESHES:
        path = EXAMPLES / name
        data = tomllib.loads(path.read_text(encoding="utf-8"))
        data.setdefault("solve", {})["posture"] = True  # the examples are stage 1 only
        out.append(Case(MESH_GROUP, path.stem, Problem.from_dict(data, base_dir=path.parent)))
    return out


def hand_cases(seeds: int) -> list[Case]:
    out = []
    for group, cases in HANDS.items():
        for label, obj, gripper, n in cases:
            for s in range(seeds):
                p = Problem.from_dict(
                    {"object": obj, "contact": HAND_CONTACT, "gripper": gripper, "solve": {"contacts": n, "seed": s}}
                )
                out.append(Case(group, f"{label}-s{s}", p))
    return out


def paper(problem: Problem) -> Problem:
    """The problem in the paper's formulation: decoupled limits, min_normal_force = 0 (no squeeze)."""
    contact = dataclasses.replace(problem.contact, limit_surface="decoupled")
    stage1 = dataclasses.replace(problem.solve.stage1, min_normal_force=0.0)
    return dataclasses.replace(problem, contact=contact, solve=dataclasses.replace(problem.solve, stage1=stage1))


def run_case(solver: GraspSolver, case: Case) -> None:
    """Solve, then simulate a success under both protocols (errors are kept, not raised)."""
    from graspopt.sim import simulate

    try:
        result = solver.solve(case.problem)
    except Exception as exc:  # a benchmark reports crashes instead of stopping on them
        case.status, case.error = "error", f"solve: {type(exc).__name__}: {exc}"
        return
    case.status = result.status
    if not result.found or not result.postures:
        return
    try:
        gripper = solver.gripper(case.problem.gripper)
        case.task = simulate(result, protocol="task", gripper=gripper)
        case.shake = simulate(result, protocol="shake", gripper=gripper)
    except Exception as exc:
        case.error = f"simulate: {type(exc).__name__}: {exc}"


def pct(k: int, n: int) -> str:
    return f"{k:>4} {100.0 * k / n:>5.1f}%" if n else f"{k:>4}    - "


def row(name: str, cases: list[Case]) -> str:
    sims = [c for c in cases if c.task is not None and c.shake is not None]
    n = len(sims)
    solved = sum(c.status == "success" for c in cases)
    task_held = sum(c.task.held for c in sims)
    shake_held = sum(c.shake.held for c in sims)
    trials = [t.held for c in sims for t in c.shake.trials]
    share = f"{100.0 * sum(trials) / len(trials):>7.1f}%" if trials else f"{'-':>8}"
    disp = np.array([1e3 * c.task.trials[0].max_displacement_m for c in sims])
    med = f"{np.median(disp):>8.2f}" if n else f"{'-':>8}"
    p90 = f"{np.percentile(disp, 90):>8.2f}" if n else f"{'-':>8}"
    t_task = f"{np.mean([c.task.time_s for c in sims]):>8.2f}" if n else f"{'-':>8}"
    t_shake = f"{np.mean([c.shake.time_s for c in sims]):>8.2f}" if n else f"{'-':>8}"
    return (
        f"{name:<22}{len(cases):>6}{solved:>7}{n:>7}  {pct(task_held, n)}  {pct(shake_held, n)}"
        f"{share}{med}{p90}{t_task}{t_shake}"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="about 20 problems: 3 tasks, 1 seed, no meshes")
    ap.add_argument("--seeds", type=int, default=None, help="seeds per primitive and preset-hand case (3; quick: 1)")
    ap.add_argument(
        "--paper",
        action="store_true",
        help="the paper's formulation: decoupled soft-finger limits, no squeeze margin (default: graspopt's)",
    )
    args = ap.parse_args()
    seeds = args.seeds if args.seeds is not None else (1 if args.quick else 3)

    cases = primitive_cases(seeds, [0, 1, 2] if args.quick else list(range(len(TASKS))))
    if not args.quick:
        cases += mesh_cases()
    cases += hand_cases(seeds)
    if args.paper:
        cases = [dataclasses.replace(c, problem=paper(c.problem)) for c in cases]

    try:  # CoACD (the meshes' convex pieces) logs to stdout
        import coacd

        coacd.set_log_level("error")
    except ImportError:
        pass
    solver = GraspSolver()
    t0 = time.perf_counter()
    for k, case in enumerate(cases, 1):
        t1 = time.perf_counter()
        run_case(solver, case)
        held = "" if case.task is None else f" task {'holds' if case.task.held else 'falls'}"
        held += "" if case.shake is None else f", shake {sum(t.held for t in case.shake.trials)}/6"
        print(f"[{k:>3}/{len(cases)}] {case.label:<32} {case.status:<12}{held} ({time.perf_counter() - t1:.1f} s)")
    wall = time.perf_counter() - t0

    groups: dict[str, Group] = {}
    for case in cases:
        groups.setdefault(case.group, Group(case.group)).cases.append(case)
    print()
    print(
        f"{'group':<22}{'tried':>6}{'solved':>7}{'grasps':>7}  {'task held':>11}  {'shake held':>11}"
        f"{'trials':>8}{'med mm':>8}{'p90 mm':>8}{'task s':>8}{'shake s':>8}"
    )
    for g in groups.values():
        print(row(g.name, g.cases))
    print(row("overall", cases))
    print(BODEX)
    print(f"wall time {wall:.0f} s for {len(cases)} problems")

    fell = [c for c in cases if c.task is not None and not c.task.held]
    print(f"\nfell under the task ({len(fell)}):")
    for c in fell:
        t = c.task.trials[0]
        print(f"  {c.label:<32} {1e3 * t.max_displacement_m:>10.2f} mm {t.max_rotation_deg:>8.2f} deg")
    errors = [c for c in cases if c.error]
    if errors:
        print(f"\nerrors ({len(errors)}):")
        for c in errors:
            print(f"  {c.label:<32} {c.error}")
    unsolved = [c for c in cases if c.status != "success" and not c.error]
    if unsolved:
        print(f"\nnot solved ({len(unsolved)}): " + ", ".join(f"{c.label} ({c.status})" for c in unsolved))


if __name__ == "__main__":
    main()
