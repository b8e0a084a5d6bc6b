"""graspopt's benchmarks: one command, one table per question. Not part of the tests.

Run: ``python benchmarks/run.py [--json OUT.json] [--readme README.md]`` (about
eight minutes on 2 cores; ``--quick`` for a shorter run). Every ratio compares
runs in this process, on this machine.

0. The speed figures (:mod:`figures`): medians of wall and CPU time, written to
   ``--json``, compared with the stored baseline (``benchmarks/baseline.json``: a
   figure 30 % slower is a warning), and with ``--readme`` written into the
   README's table; ``python benchmarks/figures.py`` runs them alone.
1. Stage 1 against the paper's approach: differential evolution alone (scipy's
   ``differential_evolution``) over every stage-1 variable, constraints as
   penalties, on the same problem (same force-closure condition and cones).
2. Cold start (import + build + first solve, in a new process) and warm solves
   per stage, with where stage 1's time goes.
3. Re-solving 100 new tasks on the same object without rebuilding.
4. Stage 1 time against the number of contacts.

Needs graspopt alone (no extra).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import statistics
import subprocess
import sys
import time
from typing import Any

import figures  # benchmarks/figures.py: this script's folder is on the path
import numpy as np
from scipy.optimize import differential_evolution

from graspopt import ContactModel, ContactSynthesizer, GraspSolver, Sphere, Stage1Options, Task
from graspopt.model.cases import CASE_STUDIES, case_study
from graspopt.rotations import skew

PENALTY = 100.0


class PenaltyBaseline:
    """The paper's stage 1: DE over all variables, constraints as penalties.

    Per contact: polar and azimuth angles on the sphere (the paper's spherical
    coordinates), the force (3), the torsion, and the internal force of the
    force-closure condition (3 + 1). Cost: ``sum |f|^2 + (t/L)^2`` plus
    ``PENALTY`` times the violation (equilibrium residuals, cones with the
    safety factor, internal force with normal parts >= 1 in its cones,
    contact distance).
    """

    def __init__(self, radius: float, w_ext: np.ndarray, model: ContactModel, d_min: float, n: int = 2) -> None:
        self.R, self.w, self.model, self.dmin, self.n = radius, w_ext, model, d_min, n
        fmax = 3.0 * float(np.linalg.norm(w_ext[:3]))
        per = [(0.0, math.pi), (-math.pi, math.pi)] + [(-fmax, fmax)] * 3 + [(-0.05 * fmax, 0.05 * fmax)]
        per += [(-20.0, 20.0)] * 3 + [(-1.0, 1.0)]
        self.bounds = per * n

    def split(self, X: np.ndarray) -> tuple[np.ndarray, ...]:
        m = len(X)
        V = X.reshape(m, self.n, 10)
        th, ph = V[..., 0], V[..., 1]
        nrm = np.stack([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)], -1)
        return self.R * nrm, nrm, V[..., 2:5], V[..., 5], V[..., 6:9], V[..., 9]

    def evaluate(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Objective and violation of members (M, 10 N)."""
        P, N, f, t, lf, lt = self.split(X)
        obj = np.sum(f * f, axis=(1, 2)) + np.sum((t / self.R) ** 2, axis=1)
        viol = np.linalg.norm(f.sum(1) + self.w[:3], axis=1)
        mom = np.einsum("mnij,mnj->mi", skew(P), f) + np.sum(t[..., None] * N, axis=1) + self.w[3:]
        viol += np.linalg.norm(mom, axis=1)
        viol += np.sum(self.model.cone_violation(f, t, N), axis=1)
        viol += np.linalg.norm(lf.sum(1), axis=1)
        lmom = np.einsum("mnij,mnj->mi", skew(P), lf) + np.sum(lt[..., None] * N, axis=1)
        viol += np.linalg.norm(lmom, axis=1) / self.R
        fn = -np.sum(lf * N, axis=2)
        viol += np.sum(np.maximum(1.0 - fn, 0.0), axis=1)
        viol += np.sum(self.model.cone_violation(lf, lt, N), axis=1)
        for i in range(self.n):
            for j in range(i + 1, self.n):
                viol += np.maximum(self.dmin - np.linalg.norm(P[:, i] - P[:, j], axis=1), 0.0) * 100
        return obj, viol

    def run(self, target: float, seed: int, budget_s: float) -> dict[str, Any]:
        t0 = time.perf_counter()
        trace: list[tuple[float, float, float]] = []
        state: dict[str, Any] = {"reached": None}

        def cost(x: np.ndarray) -> np.ndarray:
            obj, viol = self.evaluate(np.atleast_2d(x.T))
            return obj + PENALTY * viol

        def callback(intermediate_result: Any) -> bool:
            obj, viol = self.evaluate(intermediate_result.x[None, :])
            now = time.perf_counter() - t0
            trace.append((now, float(obj[0]), float(viol[0])))
            if state["reached"] is None and abs(obj[0] - target) <= 0.01 * target:
                state["reached"] = (now, float(obj[0]), float(viol[0]))
            return now > budget_s

        res = differential_evolution(
            cost,
            self.bounds,
            popsize=15,
            maxiter=100000,
            tol=0.0,
            seed=seed,
            polish=False,
            vectorized=True,
            updating="deferred",
            callback=callback,
        )
        obj, viol = self.evaluate(res.x[None, :])
        return {
            "time": time.perf_counter() - t0,
            "objective": float(obj[0]),
            "violation": float(viol[0]),
            "reached": state["reached"],
            "generations": len(trace),
        }


def graspopt_violation(res: Any, model: ContactModel, w: np.ndarray) -> float:
    """The same violation measure as the baseline, for graspopt's answer."""
    c = res.best
    resid = np.linalg.norm(c.forces_N.sum(0) + w[:3]) + np.linalg.norm(
        (np.cross(c.points_m, c.forces_N) + c.moments_Nm).sum(0) + w[3:]
    )
    return float(resid + model.cone_violation(c.forces_N, c.torsions_Nm, c.normals).sum())


def table_baseline(budget_s: float) -> None:
    print("## 1. stage 1 against the paper's approach (DE alone, penalties)\n")
    print(
        "| case | graspopt [ms] | objective [N^2] | violation | DE to within 1 % [s] | DE objective | "
        "DE violation | DE generations | time ratio |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    syn = ContactSynthesizer()
    for name in CASE_STUDIES:
        p = case_study(name)
        opts = p.solve.stage1
        syn.synthesize(p.object, p.task, p.contact, opts)
        times = []
        for seed in range(5):
            t0 = time.perf_counter()
            r = syn.synthesize(p.object, p.task, p.contact, Stage1Options(**{**opts.__dict__, "seed": seed}))
            times.append(time.perf_counter() - t0)
        t_ours = statistics.median(times)
        w = p.task.external_wrench(p.object.mass_kg)
        base = PenaltyBaseline(p.object.radius_m, w, p.contact, p.solve.stage1.min_contact_distance_m)
        out = base.run(r.best.objective, seed=0, budget_s=budget_s)
        if out["reached"] is not None:
            t_base, obj_b, viol_b = out["reached"]
            reach = f"{t_base:.2f}"
        else:
            t_base, obj_b, viol_b = out["time"], out["objective"], out["violation"]
            reach = f"never ({t_base:.1f} s budget)"
        print(
            f"| {name} | {t_ours * 1e3:.1f} | {r.best.objective:.4f} | {graspopt_violation(r, p.contact, w):.1e} | "
            f"{reach} | {obj_b:.4f} | {viol_b:.1e} | {out['generations']} | {t_base / t_ours:.0f}x |"
        )
    print()


COLD = """
import time
t0 = time.perf_counter()
from graspopt import GraspSolver
from graspopt.model.cases import case_study
s = GraspSolver()
p = case_study({name!r})
t1 = time.perf_counter()
s1 = s.contacts.synthesize(p.object, p.task, p.contact, p.solve.stage1)
t2 = time.perf_counter()
r = s.solve(p)
t3 = time.perf_counter()
print(t1 - t0, t2 - t0, t3 - t0)
"""


def table_cold_warm(repeat: int) -> None:
    print("## 2. cold start and warm solves\n")
    print(
        "| case | import [s] | cold stage 1 (import+build+solve) [s] | cold end-to-end [s] | "
        "warm stage 1 [ms] | warm stage 2 [ms] | warm end-to-end [ms] |"
    )
    print("|---|---|---|---|---|---|---|")
    solver = GraspSolver()
    breakdown = []
    for name in CASE_STUDIES:
        out = subprocess.run(
            [sys.executable, "-c", COLD.format(name=name)], capture_output=True, text=True, check=True
        ).stdout.split()
        imp, cold1, cold = (float(v) for v in out)
        p = case_study(name)
        solver.solve(p)
        s1, s2, tot = [], [], []
        for _ in range(repeat):
            t0 = time.perf_counter()
            r = solver.solve(p)
            tot.append(time.perf_counter() - t0)
            s1.append(r.timing.stage1_s)
            s2.append(r.timing.stage2_s)
        st = solver.contacts.synthesize(p.object, p.task, p.contact, p.solve.stage1)
        breakdown.append((name, st.solve_time, st.timings))
        print(
            f"| {name} | {imp:.2f} | {cold1:.2f} | {cold:.2f} | {statistics.median(s1) * 1e3:.1f} | "
            f"{statistics.median(s2) * 1e3:.1f} | {statistics.median(tot) * 1e3:.1f} |"
        )
    print("\nwhere warm stage 1 spends its time:\n")
    print(
        "| case | total [ms] | DE on the surrogate [ms] | inside IPOPT [ms] | polish + checks [ms] "
        "| other Python [ms] |"
    )
    print("|---|---|---|---|---|---|")
    for name, total, tm in breakdown:
        rest = total - tm["de_s"] - tm["ipopt_s"] - tm["checks_s"]
        print(
            f"| {name} | {total * 1e3:.1f} | {tm['de_s'] * 1e3:.1f} | {tm['ipopt_s'] * 1e3:.1f} | "
            f"{tm['checks_s'] * 1e3:.1f} | {rest * 1e3:.1f} |"
        )
    print()


def table_resolve(n_tasks: int) -> None:
    print(f"## 3. re-solving {n_tasks} new tasks on the same object (no rebuild)\n")
    rng = np.random.default_rng(0)
    p = case_study("case1_force_and_weight")
    syn = ContactSynthesizer()
    opts = p.solve.stage1
    first = syn.synthesize(p.object, p.task, p.contact, opts)
    tasks = [Task(force_N=rng.uniform(-10, 10, 3), moment_Nm=rng.uniform(-0.05, 0.05, 3)) for _ in range(n_tasks)]
    full, warm, builds, ok_full, ok_warm = [], [], 0.0, 0, 0
    prev = first.best
    for task in tasks:
        t0 = time.perf_counter()
        r = syn.synthesize(p.object, task, p.contact, opts)
        full.append(time.perf_counter() - t0)
        builds += r.build_time
        ok_full += r.found
        t0 = time.perf_counter()
        rw = syn.synthesize(p.object, task, p.contact, opts, warm_start=prev)
        warm.append(time.perf_counter() - t0)
        ok_warm += rw.found
        if rw.found:
            prev = rw.best
    print("| stage 1 re-solve | median [ms] | 90th percentile [ms] | success | time spent building |")
    print("|---|---|---|---|---|")
    print(
        f"| full (DE + multistart) | {statistics.median(full) * 1e3:.1f} | {np.percentile(full, 90) * 1e3:.1f} | "
        f"{ok_full}/{n_tasks} | {builds:.3f} s |"
    )
    print(
        f"| warm-started from the previous answer | {statistics.median(warm) * 1e3:.1f} | "
        f"{np.percentile(warm, 90) * 1e3:.1f} | {ok_warm}/{n_tasks} | 0 |"
    )
    # a planner's sweep: the task changes a little from one call to the next
    sweep, ok_sweep = [], 0
    prev = first.best
    for k in range(n_tasks):
        a = math.radians(2 * k)
        task = Task(force_N=[0.0, 10.0 * math.cos(a), 10.0 * math.sin(a)])
        t0 = time.perf_counter()
        rs = syn.synthesize(p.object, task, p.contact, opts, warm_start=prev)
        sweep.append(time.perf_counter() - t0)
        ok_sweep += rs.found
        if rs.found:
            prev = rs.best
    print(
        f"| warm-started along a sweep (the 10 N force turning 2 deg per task) | {statistics.median(sweep) * 1e3:.1f} "
        f"| {np.percentile(sweep, 90) * 1e3:.1f} | {ok_sweep}/{n_tasks} | 0 |"
    )
    print()


def table_scaling(repeat: int) -> None:
    print("## 4. stage 1 against the number of contacts (sphere, weight alone, soft, case 2's options)\n")
    print("| contacts | build [s] | warm median [ms] | ms per contact | objective [N^2] |")
    print("|---|---|---|---|---|")
    p = case_study("case2_weight_only")
    sphere = Sphere(0.05, p.object.mass_kg)
    syn = ContactSynthesizer()
    for n in (2, 3, 4, 6):
        opts = dataclasses.replace(p.solve.stage1, n_contacts=n)  # the paper's formulation: no squeeze margin
        r = syn.synthesize(sphere, p.task, p.contact, opts)
        times = []
        for seed in range(repeat):
            t0 = time.perf_counter()
            r = syn.synthesize(sphere, p.task, p.contact, dataclasses.replace(opts, seed=seed))
            times.append(time.perf_counter() - t0)
        obj = f"{r.best.objective:.4f}" if r.found else r.status
        build = syn.problem(sphere, p.contact, opts)[0].build_time
        med = statistics.median(times) * 1e3
        print(f"| {n} | {build:.2f} | {med:.1f} | {med / n:.1f} | {obj} |")
    print()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="fewer repeats and a shorter DE budget")
    parser.add_argument("--json", help="write the speed figures here (JSON)")
    parser.add_argument("--baseline", help="the stored figures to compare with (default benchmarks/baseline.json)")
    parser.add_argument("--readme", help="rewrite this README's speed-figures table")
    parser.add_argument(
        "--only",
        nargs="+",
        choices=["figures", "baseline", "cold_warm", "resolve", "scaling"],
        help="these tables alone",
    )
    args = parser.parse_args()
    budget = 10.0 if args.quick else 30.0
    repeat = 3 if args.quick else 10
    import os
    import platform

    print(
        f"# graspopt benchmarks — {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"Python {platform.python_version()}\n"
    )
    forwarded = ["--quick"] if args.quick else []
    for flag in ("json", "baseline", "readme"):
        if getattr(args, flag):
            forwarded += [f"--{flag}", getattr(args, flag)]
    tables = {
        "figures": lambda: figures.main(forwarded),
        "baseline": lambda: table_baseline(budget),
        "cold_warm": lambda: table_cold_warm(repeat),
        "resolve": lambda: table_resolve(20 if args.quick else 100),
        "scaling": lambda: table_scaling(repeat),
    }
    for name in args.only or list(tables):
        tables[name]()


if __name__ == "__main__":
    main()
