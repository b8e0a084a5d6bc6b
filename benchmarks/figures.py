"""graspopt's speed figures: medians of wall and CPU time, written to JSON and compared with a stored baseline.

Run: ``python benchmarks/figures.py [--quick] [--json OUT.json] [--baseline FILE]
[--save-baseline] [--readme README.md]`` (about 4 minutes; ``--quick``: 3 runs a
figure and no Allegro hand, about a minute). ``python benchmarks/run.py`` runs it
first. Each figure is the median over its runs (at least 10 unless ``--quick``,
3 for the cold Allegro solve, which takes seconds each); cold figures run in a new
process each time (the interpreter's start included, the cache folder filled by a
first run that is not counted, its background compiles finished), warm ones in this
process once every problem is built and compiled.

The baseline (``benchmarks/baseline.json`` unless ``--baseline`` says otherwise)
is a stored run; every figure is printed with its ratio to it, and a figure more
than 30 % slower in wall time is a regression: a warning on stderr. A
baseline run on another machine is not comparable: the machine is in the file.
``--readme`` rewrites the README's table between ``<!-- figures:begin -->`` and
``<!-- figures:end -->`` from this run, so its timings are never typed by hand.

Byte-compiled sources: Python compiles a module on every import when
``PYTHONDONTWRITEBYTECODE`` is set and no ``__pycache__`` exists (an editable
install on such a machine); ``pip install .`` byte-compiles at install. The
benchmark byte-compiles graspopt first (``compileall``), so the import figures
are what an installed package takes.

The mixed set's figure is the time per verified two-stage grasp over ``benchmarks/batch.py``'s
20 mixed problems solved in turn on one core (the target, 8 grasps per second per core, is
125 ms).

Needs graspopt alone; the Allegro figures the ``hands`` extra (skipped without it).
"""

from __future__ import annotations

import argparse
import compileall
import json
import math
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import graspopt
import graspopt.cache
from graspopt import GraspSolver, Task
from graspopt.model import Problem
from graspopt.model.cases import CASE_STUDIES, case_study

HERE = Path(__file__).resolve().parent
BASELINE = HERE / "baseline.json"
#: a figure this much slower than the baseline (wall time) is a regression
REGRESSION = 1.30
BEGIN, END = "<!-- figures:begin -->", "<!-- figures:end -->"

ALLEGRO = {
    "object": {"shape": "sphere", "radius": 0.045, "weight": 3.0},
    "contact": {"model": "soft", "mu": 0.9, "torsion": 0.005, "safety": 1.25},
    "gripper": {"preset": "allegro_right"},
    "solve": {"contacts": 4},
}


def _median(runs: list[tuple[float, float]]) -> dict[str, float]:
    return {
        "wall_s": statistics.median(w for w, _ in runs),
        "cpu_s": statistics.median(c for _, c in runs),
        "runs": len(runs),
    }


def in_process(fn: Callable[[], object], repeat: int) -> dict[str, float]:
    """Wall and CPU time of ``fn()`` (this process), median over ``repeat`` calls."""
    runs = []
    for _ in range(repeat):
        w0, c0 = time.perf_counter(), time.process_time()
        fn()
        runs.append((time.perf_counter() - w0, time.process_time() - c0))
    return _median(runs)


def in_new_process(argv: list[str], repeat: int, env: dict[str, str]) -> dict[str, float]:
    """Wall and CPU time (user + system of the child) of a new process, median over ``repeat`` runs."""
    runs = []
    for _ in range(repeat):
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        w0 = time.perf_counter()
        subprocess.run(argv, check=True, capture_output=True, env=env)
        wall = time.perf_counter() - w0
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu = after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime
        runs.append((wall, cpu))
    return _median(runs)


def _have_hands() -> bool:
    try:
        Problem.from_dict(ALLEGRO)
    except graspopt.GraspoptError:
        return False
    return True


def _compiles_done(cache_dir: Path, timeout_s: float = 300.0) -> None:
    """Wait until the background compiles a first run started have put their libraries in place."""
    folder = cache_dir / "compiled"
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and folder.is_dir() and any(folder.glob(".tmp-*")):
        time.sleep(0.2)


def cold_figures(repeat: int, allegro: bool, work: Path) -> dict[str, dict[str, Any]]:
    """Figures that start a new interpreter: imports and a cold ``graspopt solve``."""
    env = {**os.environ, "GRASPOPT_CACHE_DIR": str(work / "cache")}
    py = sys.executable
    out: dict[str, dict[str, Any]] = {}
    out["import"] = {"label": "`import graspopt` (new process)", "target_s": 0.5}
    out["import"] |= in_new_process([py, "-c", "import graspopt"], repeat, env)
    out["import_cli"] = {"label": "`import graspopt.cli` (new process)"}
    out["import_cli"] |= in_new_process([py, "-c", "import graspopt.cli"], repeat, env)
    case = str(HERE.parent / "examples" / "case2_weight_only.toml")
    solve = [py, "-m", "graspopt", "solve", "-q"]
    subprocess.run([*solve, case], check=True, capture_output=True, env=env)  # fills the cache folder
    _compiles_done(work / "cache")
    out["cold_case"] = {"label": "cold `graspopt solve` of case study 2, cache filled", "target_s": 0.8}
    out["cold_case"] |= in_new_process([*solve, case], repeat, env)
    if allegro:
        path = work / "allegro.json"  # a problem file may be JSON: the same table as ALLEGRO
        path.write_text(json.dumps(ALLEGRO))
        subprocess.run([*solve, str(path)], check=True, capture_output=True, env=env)
        _compiles_done(work / "cache")
        out["cold_allegro"] = {"label": "cold `graspopt solve`, Allegro 4 contacts, cache filled", "target_s": 2.0}
        out["cold_allegro"] |= in_new_process([*solve, str(path)], min(repeat, 3), env)
    return out


def warm_figures(repeat: int, allegro: bool) -> dict[str, dict[str, Any]]:
    """Figures in this process once the problems are built: each stage, end to end, a new task's re-solve."""
    out: dict[str, dict[str, Any]] = {}
    solver = GraspSolver()
    for name in CASE_STUDIES:
        p = case_study(name)
        solver.solve(p)
        _compiles_done(graspopt.cache.cache_dir())
        short = name.split("_")[0]
        syn, opts = solver.contacts, p.solve.stage1
        out[f"{short}_stage1"] = {"label": f"{short}: stage 1 alone", "target_s": 0.020}
        out[f"{short}_stage1"] |= in_process(
            lambda p=p, opts=opts, syn=syn: syn.synthesize(p.object, p.task, p.contact, opts), repeat
        )
        out[f"{short}_end_to_end"] = {"label": f"{short}: end to end (both stages, checks)", "target_s": 0.100}
        out[f"{short}_end_to_end"] |= in_process(lambda p=p: solver.solve(p), repeat)
    p = case_study("case1_force_and_weight")
    syn, opts = solver.contacts, p.solve.stage1
    state = {"prev": syn.synthesize(p.object, p.task, p.contact, opts).best, "k": 0}

    def resolve() -> None:  # a planner's sweep: the 10 N force turns 2 deg per task
        state["k"] += 1
        a = math.radians(2 * state["k"])
        task = Task(force_N=[0.0, 10.0 * math.cos(a), 10.0 * math.sin(a)])
        r = syn.synthesize(p.object, task, p.contact, opts, warm_start=state["prev"])
        if r.found:
            state["prev"] = r.best

    out["resolve_warm"] = {"label": "stage 1 re-solve of a new task, warm start", "target_s": 0.008}
    out["resolve_warm"] |= in_process(resolve, max(repeat, 20))
    out["mixed_per_grasp"] = mixed_figure()
    if allegro:
        pa = Problem.from_dict(ALLEGRO)
        solver.solve(pa)
        _compiles_done(graspopt.cache.cache_dir())
        out["allegro_end_to_end"] = {"label": "Allegro 4 contacts, 45 mm sphere, end to end", "target_s": 0.5}
        out["allegro_end_to_end"] |= in_process(lambda: solver.solve(pa), repeat)
    return out


def mixed_figure() -> dict[str, Any]:
    """``benchmarks/batch.py``'s mixed set (5 shapes x 4 tasks), warm, one core: time per verified grasp."""
    from batch import mixed_items  # benchmarks/batch.py: the same set

    solver = GraspSolver()
    problems = [item.problem for item in mixed_items(1) if item.problem is not None]
    for p in problems:
        solver.solve(p)  # builds every problem kind
    _compiles_done(graspopt.cache.cache_dir())
    w0, c0, found = time.perf_counter(), time.process_time(), 0
    for p in problems:
        found += solver.solve(p).status == "success"
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    return {
        "label": f"mixed set (batch.py's 20 problems), warm, per verified grasp ({found} of {len(problems)})",
        "target_s": 1.0 / 8.0,
        "wall_s": wall / max(found, 1),
        "cpu_s": cpu / max(found, 1),
        "runs": len(problems),
    }


def compare(figures: dict[str, dict[str, Any]], baseline: dict[str, Any] | None) -> list[str]:
    """The figures' rows (markdown) with their ratio to the baseline; regressions warned on stderr."""
    base = (baseline or {}).get("figures", {})
    rows = []
    for key, f in figures.items():
        ref = base.get(key)
        ratio = f["wall_s"] / ref["wall_s"] if ref else math.nan
        if ref and ratio > REGRESSION:
            warnings.warn(
                f"{key}: {f['wall_s'] * 1e3:.1f} ms against the baseline's {ref['wall_s'] * 1e3:.1f} ms "
                f"({ratio:.2f}x, more than {REGRESSION:.2f}x)",
                stacklevel=1,
            )
        target = f"{f['target_s'] * 1e3:.0f}" if "target_s" in f else ""
        rows.append(
            f"| {f['label']} | {f['wall_s'] * 1e3:.1f} | {f['cpu_s'] * 1e3:.1f} | {f['runs']} | "
            f"{'' if math.isnan(ratio) else f'{ratio:.2f}x'} | {target} |"
        )
    return rows


def table(figures: dict[str, dict[str, Any]], baseline: dict[str, Any] | None) -> str:
    head = [
        "| figure | wall, median [ms] | CPU, median [ms] | runs | against the baseline | target [ms] |",
        "|---|---|---|---|---|---|",
    ]
    return "\n".join(head + compare(figures, baseline))


def update_readme(path: Path, text: str) -> None:
    """Replace the README's table between the markers with ``text``."""
    readme = path.read_text(encoding="utf-8")
    start, end = readme.find(BEGIN), readme.find(END)
    if start < 0 or end < start:
        raise SystemExit(f"{path}: no {BEGIN} ... {END} section to rewrite")
    path.write_text(readme[: start + len(BEGIN)] + "\n" + text + "\n" + readme[end:], encoding="utf-8")


def machine() -> dict[str, Any]:
    return {
        "processor": platform.processor() or platform.machine(),
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "platform": platform.platform(),
    }


def run(quick: bool) -> dict[str, Any]:
    """Every figure of this machine now."""
    compileall.compile_dir(str(Path(graspopt.__file__).parent), quiet=1)
    repeat = 3 if quick else 10
    allegro = not quick and _have_hands()
    with tempfile.TemporaryDirectory(prefix="graspopt-figures-") as tmp:
        figures = cold_figures(repeat, allegro, Path(tmp))
    figures |= warm_figures(repeat, allegro)
    return {"graspopt": graspopt.__version__, "date": time.strftime("%Y-%m-%d"), "quick": quick} | {
        "machine": machine(),
        "figures": figures,
    }


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="3 runs a figure, no Allegro hand")
    parser.add_argument("--json", type=Path, help="write this run's figures here")
    parser.add_argument("--baseline", type=Path, default=BASELINE, help="the stored run to compare with")
    parser.add_argument("--save-baseline", action="store_true", help="store this run as the baseline")
    parser.add_argument("--readme", type=Path, help="rewrite this README's figures table from this run")
    args = parser.parse_args(argv)
    result = run(args.quick)
    baseline = json.loads(args.baseline.read_text()) if args.baseline.is_file() else None
    if baseline is not None and baseline.get("machine", {}).get("processor") != result["machine"]["processor"]:
        print(f"(the baseline ran on {baseline['machine']}: its ratios compare machines, not code)\n")
    text = table(result["figures"], baseline)
    print("## 0. speed figures\n")
    print(
        f"{result['machine']['cores']} cores, Python {result['machine']['python']}; baseline: "
        f"{args.baseline.name if baseline else 'none'} ({(baseline or {}).get('date', '-')})\n"
    )
    print(text + "\n")
    if args.json:
        args.json.write_text(json.dumps(result, indent=1) + "\n")
    if args.save_baseline:
        args.baseline.write_text(json.dumps(result, indent=1) + "\n")
    if args.readme:
        update_readme(args.readme, text)
    return result


if __name__ == "__main__":
    main()
