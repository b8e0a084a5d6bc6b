"""Stage 1 on random problems, as a new user would pose them (issue 10). Not a test: it prints tables.

Run: ``python benchmarks/stage1_random.py [--problems 300] [--seed 0]`` (about
a minute). The distribution (:func:`random_problem`): a sphere or an ellipsoid
with radii 20-80 mm; weight 0.5-30 N; a random force of about 5 N per
component and, in half the problems, a random moment of about 0.05 N m; soft,
hard or frictionless contacts with mu 0.3-1.2, torsion up to 0.01 m, either
limit surface; safety 1.05-2; 2-4 contacts, 7 for frictionless ones; force
closure; stage 1 alone. ``tests/test_stage1_random.py`` draws from it too.

Tables: the outcomes (and what backs each ``infeasible``), the time per
problem by outcome and by contact model and N, and stage 1's time against the
number of contacts (the sphere of the case studies under its weight, soft
contacts, warm: the problem built).

Needs graspopt alone (no extra).
"""

from __future__ import annotations

import argparse
import statistics
from collections import Counter, defaultdict
from typing import Any

import numpy as np
from run import table_scaling  # the same scaling table as benchmarks/run.py (this folder is on sys.path)

from graspopt import ContactModel, ContactSynthesizer, Ellipsoid, Sphere, Stage1Options, Task

KINDS = ("soft", "hard", "frictionless")


def random_problem(rng: np.random.Generator) -> tuple[Any, Task, ContactModel, Stage1Options]:
    """One random stage-1 problem of the distribution above: ``(shape, task, model, options)``."""
    mass_kg = rng.uniform(0.5, 30.0) / 9.81
    if rng.random() < 0.5:
        shape: Any = Sphere(rng.uniform(0.02, 0.08), mass_kg)
    else:
        shape = Ellipsoid(rng.uniform(0.02, 0.08, 3), mass_kg)
    force = rng.normal(0.0, 5.0, 3)
    moment = rng.normal(0.0, 0.05, 3) if rng.random() < 0.5 else np.zeros(3)
    kind = str(rng.choice(KINDS))
    model = ContactModel(
        kind,
        mu=rng.uniform(0.3, 1.2),
        torsion_m=rng.uniform(0.001, 0.01),
        safety=rng.uniform(1.05, 2.0),
        limit_surface=str(rng.choice(["decoupled", "elliptic"])),
    )
    n = 7 if kind == "frictionless" else int(rng.integers(2, 5))
    # the least forces (no squeeze margin): what the tests' references (KKT, cvxpy) compute
    options = Stage1Options(n_contacts=n, seed=int(rng.integers(1000)), min_normal_force=0.0)
    return shape, Task(force_N=force, moment_Nm=moment), model, options


def problems(count: int, seed: int) -> list[tuple[Any, Task, ContactModel, Stage1Options]]:
    """``count`` problems from one generator seed."""
    rng = np.random.default_rng(seed)
    return [random_problem(rng) for _ in range(count)]


def ms(values: list[float]) -> str:
    if not values:
        return "-"
    return f"{statistics.median(values) * 1e3:.1f} / {np.percentile(values, 90) * 1e3:.1f} / {max(values) * 1e3:.1f}"


def table_random(count: int, seed: int) -> None:
    syn = ContactSynthesizer()
    outcomes: Counter[str] = Counter()
    by_status: dict[str, list[float]] = defaultdict(list)
    by_model: dict[tuple[str, int], list[float]] = defaultdict(list)
    builds = 0.0
    for shape, task, model, opts in problems(count, seed):
        r = syn.synthesize(shape, task, model, opts)
        builds += r.build_time
        key = r.status if r.status != "infeasible" else f"infeasible ({r.reason_code}, proof {r.proof})"
        outcomes[key] += 1
        by_status[r.status].append(r.solve_time)
        by_model[(model.effective_kind, opts.n_contacts)].append(r.solve_time)
    failed = outcomes["failed"]
    print(f"## stage 1 on {count} random problems (generator seed {seed})\n")
    print(f"failed: {failed} of {count} ({100 * failed / count:.1f} %); building the problems took {builds:.1f} s\n")
    print("| outcome | problems |")
    print("|---|---|")
    for k, v in sorted(outcomes.items()):
        print(f"| {k} | {v} |")
    times = [t for v in by_status.values() for t in v]
    print(f"\ntime per problem (build excluded): median / 90th percentile / max [ms]: {ms(times)}\n")
    print("| outcome | problems | median / 90th / max [ms] |")
    print("|---|---|---|")
    for k, v in sorted(by_status.items()):
        print(f"| {k} | {len(v)} | {ms(v)} |")
    print("\n| contact model | N | problems | median / 90th / max [ms] |")
    print("|---|---|---|---|")
    for (kind, n), v in sorted(by_model.items()):
        print(f"| {kind} | {n} | {len(v)} | {ms(v)} |")
    print()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--problems", type=int, default=300)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--repeat", type=int, default=10, help="solves per row of the scaling table")
    args = parser.parse_args()
    table_random(args.problems, args.seed)
    table_scaling(args.repeat)


if __name__ == "__main__":
    main()
