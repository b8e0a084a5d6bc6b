"""What a cold solve's CasADi problems cost to build, and whether keeping them on disk would pay.

Run: ``python benchmarks/cold_start.py [--allegro] [--compile [--levels O0,O1]] [--functions]``
(seconds; ``--allegro`` needs the ``hands`` extra and takes about a minute;
``--compile`` adds gcc's time to compile each problem's generated C code at each
level (``--levels``, default ``O0,O1``), and the compiled Hessian's time against CasADi's
virtual machine: a minute for the case study, many for the Allegro hand). Not a test. For every IPOPT
problem a case study (or the Allegro hand's 4-contact grasp) builds, it prints the
time ``nlpsol`` took to build it (the symbolic Hessian and Jacobian included), the
size of its serialised form (CasADi's own, what a persistent cache would store)
and the time to serialise and to load it back, and with ``--compile`` the time to
generate its C code and compile it. ``--functions``
adds the functions graspopt does compile (:mod:`graspopt.compiled`: stage 2's DE
surrogate, the fingertips' forward kinematics): each one's compile time in a fresh
cache folder, and its speed over 1280 inputs at once against CasADi's virtual
machine, with whether the values are equal bit for bit.
"""

from __future__ import annotations

import argparse
import pickle
import shutil
import subprocess
import tempfile
import time
from pathlib import Path
from typing import Any

from figures import ALLEGRO  # benchmarks/figures.py: the same Allegro problem

import graspopt.stage2.nlp as stage2_nlp
import graspopt.stage2.reach as stage2_reach
from graspopt import GraspSolver
from graspopt.model import Problem
from graspopt.model.cases import case_study
from graspopt.multistart import IpoptSolver


def _hessian_ms(fn: Any, repeat: int = 20) -> float:
    """Milliseconds a call of ``fn`` (the Lagrangian's Hessian) takes at a random input."""
    import numpy as np

    rng = np.random.default_rng(0)
    args = [rng.uniform(-1.0, 1.0, fn.nnz_in(i)) for i in range(fn.n_in())]
    t0 = time.perf_counter()
    for _ in range(repeat):
        fn.call(args)
    return (time.perf_counter() - t0) / repeat * 1e3


def measure(solver: IpoptSolver, levels: list[str], work: Path) -> dict[str, Any]:
    import casadi as ca

    fn = solver.function
    t0 = time.perf_counter()
    blob = pickle.dumps(fn)
    t1 = time.perf_counter()
    pickle.loads(blob)
    t2 = time.perf_counter()
    row: dict[str, Any] = {"build": solver.build_time, "mb": len(blob) / 1e6, "dump": t1 - t0, "load": t2 - t1}
    if levels and shutil.which("gcc"):
        name = f"{solver.name}.c"
        t0 = time.perf_counter()
        fn.generate_dependencies(name)
        shutil.move(name, work / name)
        row["generate"] = time.perf_counter() - t0
        row["C MB"] = (work / name).stat().st_size / 1e6
        row["hessian VM"] = _hessian_ms(fn.get_function("nlp_hess_l"))
        for level in levels:
            lib = work / f"{name}{level}.so"
            t0 = time.perf_counter()
            subprocess.run(["gcc", "-shared", "-fPIC", level, str(work / name), "-o", str(lib)], check=True)
            row[f"gcc {level}"] = time.perf_counter() - t0
            row[f"hessian {level}"] = _hessian_ms(ca.external("nlp_hess_l", str(lib)))
    return row


def compiled_functions(problems: list[Problem], work: Path) -> None:
    """Each function graspopt compiles (in a fresh cache folder): its compile time and its speed against CasADi's VM."""
    import os

    import numpy as np

    import graspopt.hands.kinematics
    import graspopt.stage2.nlp
    from graspopt.compiled import compiled

    os.environ["GRASPOPT_CACHE_DIR"] = str(work / "cache")
    made: list[tuple[Any, Any, float]] = []

    def timed(fn: Any) -> Any:
        t0 = time.perf_counter()
        handle = compiled(fn)
        handle.wait()  # the benchmark waits for the background compile, to time it
        made.append((fn, handle.function, time.perf_counter() - t0))
        return handle

    graspopt.stage2.nlp.compiled = timed  # type: ignore[attr-defined]
    graspopt.hands.kinematics.compiled = timed  # type: ignore[attr-defined]
    for p in problems:
        GraspSolver().solve(p)
    head = "| compiled function | instructions | compile [s] | 1280 at once, VM [ms] | compiled [ms] | speed-up |"
    print(f"\n{head} same values |")
    print("|---|---|---|---|---|---|---|")
    rng = np.random.default_rng(0)
    for fn, ext, spent in made:
        args = [rng.uniform(-1.0, 1.0, (fn.size1_in(i), fn.size2_in(i) * 1280)) for i in range(fn.n_in())]
        times = []
        for f in (fn.map(1280), ext.map(1280)):
            t0 = time.perf_counter()
            for _ in range(5):
                f.call(args)
            times.append((time.perf_counter() - t0) / 5)
        ref, got = fn.map(1280).call(args), ext.map(1280).call(args)
        same = all(np.array_equal(np.asarray(a), np.asarray(b)) for a, b in zip(ref, got, strict=True))
        print(
            f"| {fn.name()} | {fn.n_instructions()} | {spent:.2f} | {times[0] * 1e3:.1f} | {times[1] * 1e3:.1f} | "
            f"{times[0] / times[1]:.1f}x | {'bit for bit' if same else 'NO'} |"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--allegro", action="store_true")
    parser.add_argument("--compile", action="store_true", help="compile each NLP's C code")
    parser.add_argument("--levels", default="O0,O1", help="gcc's optimisation levels for --compile (default O0,O1)")
    parser.add_argument("--functions", action="store_true", help="also the compiled functions' compile time and speed")
    args = parser.parse_args()
    built: list[IpoptSolver] = []
    init = IpoptSolver.__init__

    def recording(self: IpoptSolver, *a: Any, **k: Any) -> None:
        init(self, *a, **k)
        built.append(self)

    IpoptSolver.__init__ = recording  # type: ignore[method-assign]
    # no stall rules: their iteration callback is Python, which CasADi cannot serialise nor generate as C
    stage2_nlp.STALL = stage2_reach.COUPLED_STALL = None
    problems = [case_study("case2_weight_only")] + ([Problem.from_dict(ALLEGRO)] if args.allegro else [])
    for p in problems:
        GraspSolver().solve(p)
    levels = [f"-{lv.strip()}" for lv in args.levels.split(",")] if args.compile else []
    cols = ["build", "mb", "dump", "load"]
    head = "| problem | nlpsol build [s] | serialised [MB] | serialise [s] | load back [s] |"
    if levels:
        cols += ["generate", "C MB", "hessian VM"] + [f"{k} {lv}" for lv in levels for k in ("gcc", "hessian")]
        head += " generate C [s] | C [MB] | Hessian, VM [ms] |"
        head += "".join(f" gcc {lv} [s] | Hessian, {lv} [ms] |" for lv in levels)
    print(head)
    print("|---|" + "---|" * len(cols))
    with tempfile.TemporaryDirectory() as tmp:
        for s in built:
            row = measure(s, levels, Path(tmp))
            print(f"| {s.name} | " + " | ".join(f"{row.get(c, float('nan')):.2f}" for c in cols) + " |")
        if args.functions:
            IpoptSolver.__init__ = init  # type: ignore[method-assign]
            compiled_functions(problems, Path(tmp))


if __name__ == "__main__":
    main()
