"""Where a warm grasp's time goes: IPOPT (CasADi's evaluations and IPOPT's own work), DE, Clarabel, checks.

Run: ``python benchmarks/time_profile.py [--repeat 5] [--allegro] [--mixed]`` (about
a minute; ``--allegro`` adds the Allegro hand, 4 contacts on a 45 mm sphere:
about a minute more, needs the ``hands`` extra; ``--mixed`` the five shapes of
``benchmarks/batch.py``'s mixed set under a 3 N push: about a minute). Not a test. Each problem is solved once
to build it, then ``--repeat`` times; the table gives the time per solve.

Every category is *exclusive*: time spent in a nested category counts there, not
in its caller (a Clarabel solve inside a check is Clarabel's). The categories:

* IPOPT: every ``IpoptSolver.solve`` call, split into CasADi's evaluations of the
  NLP's functions (``t_wall_nlp_*`` of its stats) and IPOPT's own work (the
  linear algebra of its iterations, its line search, the interface);
* DE seeding: scipy's differential evolution on the vectorised surrogates (the
  surrogate's CasADi evaluations included);
* Clarabel: every conic program (stage 1's polish, the hold and force checks);
* checks: the independent verification (contact sets, postures: coal, Pinocchio);
* the rest: graspopt's own Python (seeds, starts, bookkeeping).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections import defaultdict
from collections.abc import Callable
from typing import Any

from figures import ALLEGRO  # benchmarks/figures.py: the same Allegro problem

import graspopt
import graspopt.checks.contacts
import graspopt.checks.posture
import graspopt.conic
import graspopt.multistart
from graspopt import GraspSolver
from graspopt.model import Problem
from graspopt.model.cases import CASE_STUDIES, case_study
from graspopt.multistart import IpoptSolver


class Ledger:
    """Exclusive wall time per category: a nested category's time is taken out of its caller's."""

    def __init__(self) -> None:
        self.spent: dict[str, float] = defaultdict(float)
        self.calls: dict[str, int] = defaultdict(int)
        self._stack: list[list[float]] = []  # per open call: [start, time of nested categories]

    def reset(self) -> None:
        self.spent.clear()
        self.calls.clear()

    def wrap(self, category: str, fn: Callable[..., Any], split: Callable[[Any], float] | None = None) -> Any:
        """``fn`` timed under ``category``; ``split(result)``: the part of it that is ``category + ': evaluations'``."""

        def timed(*args: Any, **kwargs: Any) -> Any:
            self._stack.append([time.perf_counter(), 0.0])
            try:
                out = fn(*args, **kwargs)
            finally:
                start, nested = self._stack.pop()
                total = time.perf_counter() - start
                own = total - nested
                if split is not None:
                    part = min(split(out), own)
                    self.spent[f"{category}: CasADi evaluations"] += part
                    self.spent[f"{category}: IPOPT's own work"] += own - part
                else:
                    self.spent[category] += own
                self.calls[category] += 1
                if self._stack:
                    self._stack[-1][1] += total
            return out

        return timed


def instrument(ledger: Ledger) -> None:
    """Time the categories wherever graspopt's modules refer to their functions."""
    targets = {
        graspopt.multistart.de_population: "DE seeding",
        graspopt.conic.solve_conic: "Clarabel",
        graspopt.checks.contacts.check_contact_set: "checks",
        graspopt.checks.posture.check_posture: "checks",
    }
    for module in [m for name, m in sys.modules.items() if name.startswith("graspopt") and m is not None]:
        for attr, value in list(vars(module).items()):
            if callable(value) and value in targets:
                setattr(module, attr, ledger.wrap(targets[value], value))
    IpoptSolver.solve = ledger.wrap("IPOPT", IpoptSolver.solve, split=lambda out: out.evaluation_s)


def profile(ledger: Ledger, name: str, problem: Problem, repeat: int) -> None:
    solver = GraspSolver()
    first = solver.solve(problem)  # builds every problem it needs
    ledger.reset()
    t0 = time.perf_counter()
    for _ in range(repeat):
        res = solver.solve(problem)
    total = (time.perf_counter() - t0) / repeat
    rows = sorted(((k, v / repeat) for k, v in ledger.spent.items()), key=lambda kv: -kv[1])
    rest = total - sum(v for _, v in rows)
    print(f"### {name}: {res.status} ({first.status} when built), {total * 1e3:.0f} ms a warm solve\n")
    print("| where | ms per solve | share | calls per solve |")
    print("|---|---|---|---|")
    for key, v in rows:
        calls = ledger.calls.get(key.split(":")[0], 0) / repeat
        print(f"| {key} | {v * 1e3:.1f} | {v / total:.0%} | {calls:.0f} |")
    print(f"| the rest (graspopt's Python) | {rest * 1e3:.1f} | {rest / total:.0%} | |\n")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--allegro", action="store_true", help="also the Allegro hand (needs the hands extra)")
    parser.add_argument("--mixed", action="store_true", help="also benchmarks/batch.py's five shapes (a 3 N push)")
    args = parser.parse_args()
    print(f"## where a warm solve's time goes (graspopt {graspopt.__version__})\n")
    ledger = Ledger()
    instrument(ledger)
    for name in CASE_STUDIES:
        profile(ledger, name, case_study(name), args.repeat)
    if args.mixed:
        from batch import mixed_items  # benchmarks/batch.py: the mixed set

        for item in mixed_items(1):
            if "-t1-" in item.id and item.problem is not None:  # each shape under the 3 N push
                shape = item.id.split("-")[0]
                profile(ledger, f"mixed set: {shape}, 3 N push", item.problem, max(1, args.repeat // 2))
    if args.allegro:
        profile(ledger, "Allegro, 4 contacts, 45 mm sphere", Problem.from_dict(ALLEGRO), max(1, args.repeat // 2))


if __name__ == "__main__":
    main()
