"""Stage 2's stall rules: which starts they end, what that saves, and that no answer gets worse.

Run: ``python benchmarks/stalls.py [--quick]`` (about 8 minutes; ``--quick``: the case studies and
the mixed set alone, about 1.5 minutes). Not a test: it prints tables.

A stall rule (:class:`graspopt.multistart.StallRule`) ends an IPOPT start whose every one of its
last ``window + 1`` iterates, from iteration ``after`` on, violates a constraint by more than
``violation``. Stage 2's posture NLP has :data:`graspopt.stage2.nlp.STALL`, the coupled NLP
:data:`graspopt.stage2.reach.COUPLED_STALL`.

1. Every problem is solved with the rules off (``after`` out of reach), each IPOPT start of those
   NLPs recorded with its status, iterations, time and the violation at each iterate. For the
   rules in use and a few others, the table gives how many converged starts the rule would have
   ended (it must be 0: those are the answers), how many failing starts it ends (and how many of
   those IPOPT would have ended with a proof of local infeasibility, which a message reports and the
   hand-first search counts as answered) and the share of the NLP's IPOPT time that saves.
2. Then (unless ``--no-compare``) every problem is solved again with the rules on: each problem's
   status and objective side by side, and the time of both runs. Each run has a process of its own.

``--meshes`` records meshes instead (``benchmarks/claw_points.py``'s boxes as meshes on R2D2's claw,
needs ``assets``; an icosphere and a capsule in the paper's hand), whose rules are off
(:data:`graspopt.stage2.nlp.MESH_STALL`): the table says what the primitives' rules would do there.
``--wider`` (about 25 minutes, needs the ``hands`` extra for two of its hands) poses problems the rules
were not chosen on: the mixed set's seeds 1-3, 25 random placed primitives (``benchmarks/placements.py``'s
objects in the paper's hand) and ``benchmarks/disturbances.py``'s primitives for its three hands.

The problems: the case studies and ``benchmarks/batch.py``'s mixed set; with the ``hands`` extra
(and ``assets``, ``mjcf-hands`` for the hands that need them) ``benchmarks/hands.py``'s table. Each is
solved once before it is timed (its NLPs built); only the timed solve's starts are recorded. The rules
are off on meshes, whose quasi-Newton iterates wander far from feasibility and come back (``--meshes``).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import graspopt.multistart as ms
import graspopt.stage2.nlp as stage2_nlp
import graspopt.stage2.reach as stage2_reach
from graspopt import GraspoptError, GraspSolver, Problem
from graspopt.model.cases import CASE_STUDIES, case_study

WATCHED = ("stage2_", "coupled_")
OFF = ms.StallRule(after=10**9, violation=0.0)


def problems(quick: bool) -> list[tuple[str, Problem]]:
    """The benchmark's problems, by name (the extras' only when installed)."""
    from batch import mixed_items

    out = [(n, case_study(n)) for n in CASE_STUDIES]
    out += [(item.id, item.problem) for item in mixed_items(1) if item.problem is not None]
    if quick:
        return out
    import hands

    for name, (obj, gripper, n) in hands.CASES.items():
        try:
            hand = gripper() if callable(gripper) else gripper
            d = {"object": obj, "contact": hands.CONTACT, "gripper": hand, "solve": {"contacts": n}}
            out.append((name, Problem.from_dict(d)))
        except (ImportError, GraspoptError) as exc:  # an extra not installed
            print(f"(skipped {name}: {exc})", file=sys.stderr)
    return out


class Recorder:
    """Wraps ``IpoptSolver.solve``: each start of the watched NLPs, with its violations."""

    def __init__(self) -> None:
        self.starts: list[dict[str, Any]] = []
        self.active = False  # only the timed solves (the first solve of a problem repeats it)
        self.original = ms.IpoptSolver.solve
        recorder = self

        def solve(solver: ms.IpoptSolver, *args: Any, **kwargs: Any) -> ms.IpoptOutcome:
            out = recorder.original(solver, *args, **kwargs)
            if recorder.active and solver.name.startswith(WATCHED) and solver.violations:
                recorder.starts.append(
                    {"nlp": solver.name.split("_")[0], "status": out.status, "iterations": out.iterations,
                     "time_s": out.solve_time, "violations": solver.violations}
                )  # fmt: skip
            return out

        ms.IpoptSolver.solve = solve  # type: ignore[method-assign,assignment]


def ended_at(violations: list[float], rule: ms.StallRule) -> int | None:
    """The iteration ``rule`` would have ended this start at (None: never)."""
    return next((k for k in range(rule.after, len(violations)) if rule.ends(violations[: k + 1])), None)


def rule_table(starts: list[dict[str, Any]], nlp: str, rules: list[ms.StallRule]) -> str:
    """What each rule would have done to the recorded starts of one NLP."""
    mine = [s for s in starts if s["nlp"] == nlp]
    total = sum(s["time_s"] for s in mine)
    ok = [s for s in mine if s["status"] == "Solve_Succeeded"]
    bad = [s for s in mine if s["status"] != "Solve_Succeeded"]
    lines = [
        f"{nlp}: {len(mine)} starts, {len(ok)} converged, {total:.1f} s in IPOPT "
        f"({sum(s['time_s'] for s in bad):.1f} s in the starts that did not converge)",
        "",
        "| after | violation | converged starts it would end | failing starts it ends "
        "| of which IPOPT proved locally infeasible | IPOPT time saved |",
        "|---|---|---|---|---|---|",
    ]
    for rule in rules:
        killed = sum(1 for s in ok if (k := ended_at(s["violations"], rule)) is not None and k < s["iterations"])
        saved, ended, proved = 0.0, 0, 0
        for s in bad:
            if (k := ended_at(s["violations"], rule)) is not None:
                ended += 1
                proved += s["status"] in ms.INFEASIBLE_STATUSES
                saved += s["time_s"] * (1.0 - k / max(len(s["violations"]), 1))
        lines.append(
            f"| {rule.after} | {rule.violation:.0e} | {killed} | {ended} of {len(bad)} | {proved} | "
            f"{saved:.1f} s ({saved / max(total, 1e-9):.0%}) |"
        )
    return "\n".join(lines)


def solve_all(
    solver: GraspSolver, items: list[tuple[str, Problem]], label: str, recorder: Recorder | None = None
) -> dict[str, dict[str, Any]]:
    out: dict[str, dict[str, Any]] = {}
    for name, p in items:
        solver.solve(p)  # builds its NLPs
        if recorder is not None:
            recorder.active = True
        t0 = time.perf_counter()
        r = solver.solve(p)
        if recorder is not None:
            recorder.active = False
        post = r.postures[0].objective if r.postures else None
        out[name] = {"status": r.status, "objective": post, "time_s": time.perf_counter() - t0}
        print(f"  [{label}] {name}: {r.status} ({out[name]['time_s']:.2f} s)", file=sys.stderr, flush=True)
    return out


def mesh_problems() -> list[tuple[str, Problem]]:
    """``benchmarks/claw_points.py``'s boxes as meshes, and trimesh's round meshes in the paper's hand."""
    import claw_points
    import trimesh

    folder = Path(tempfile.mkdtemp(prefix="stalls_"))
    out = []
    for k, (name, box, contact, x) in enumerate(claw_points._cases(False)):
        obj = claw_points._mesh_box(box, folder, k)
        d = {"object": obj, "contact": contact, "gripper": claw_points._r2d2(x), "solve": {"contacts": 2}}
        out.append((f"mesh {name}", Problem.from_dict(d)))
    rounds = {"icosphere r40": trimesh.creation.icosphere(2, 0.04), "capsule": trimesh.creation.capsule(0.06, 0.025)}
    for name, mesh in rounds.items():
        path = folder / f"{name.replace(' ', '_')}.stl"
        mesh.export(path)
        d = {"object": {"shape": "mesh", "file": str(path), "mass": 0.3}, "contact": {"model": "soft", "mu": 0.8}}
        out.append((f"{name}, the paper's hand", Problem.from_dict(d)))
    return out


def wider_problems() -> list[tuple[str, Problem]]:
    """Problems the rules were not chosen on: the mixed set's seeds 1-3, placed primitives, disturbances.py's."""
    import disturbances
    import numpy as np
    import placements
    from batch import SHAPES, TASKS

    out = []
    for shape in SHAPES:  # the mixed set's problems, with the seeds 1-3 (stage 1's and stage 2's DE)
        for j, task in enumerate(TASKS):
            for seed in (1, 2, 3):
                d = {"object": shape, "task": task, "contact": {"model": "soft", "mu": 0.8}, "solve": {"seed": seed}}
                out.append((f"{shape['shape']}-t{j} seed {seed}", Problem.from_dict(d)))
    rng = np.random.default_rng(7)
    for k in range(25):
        obj, _ = placements.random_object(rng)
        out.append((f"placed {k}: {obj['shape']}", Problem.from_dict({"object": obj, "contact": {"mu": 0.8}})))
    for hand in disturbances.HANDS:
        for name, obj in disturbances.primitives(hand):
            try:
                out.append((f"{hand}: {name}", disturbances.problem(hand, obj, None)))
            except (ImportError, GraspoptError) as exc:  # an extra not installed
                print(f"(skipped {hand} {name}: {exc})", file=sys.stderr)
    return out


def compare(off: dict[str, dict[str, Any]], on: dict[str, dict[str, Any]]) -> None:
    """Each problem's answer with the rules off and on, and whether any got worse."""
    print("| problem | rules off | rules on | objective off | objective on | time off [s] | time on [s] |")
    print("|---|---|---|---|---|---|---|")
    for name in off:
        a, b = off[name], on[name]
        fa = "-" if a["objective"] is None else f"{a['objective']:.6g}"
        fb = "-" if b["objective"] is None else f"{b['objective']:.6g}"
        print(f"| {name} | {a['status']} | {b['status']} | {fa} | {fb} | {a['time_s']:.2f} | {b['time_s']:.2f} |")
    worse = [
        n for n in off
        if (off[n]["status"] == "success" and on[n]["status"] != "success")
        or (off[n]["objective"] is not None and on[n]["objective"] is not None
            and on[n]["objective"] > off[n]["objective"] * (1 + 1e-6) + 1e-12)
    ]  # fmt: skip
    changed = [n for n in off if off[n]["status"] != on[n]["status"]]
    t_off, t_on = sum(v["time_s"] for v in off.values()), sum(v["time_s"] for v in on.values())
    print(f"\nall problems: {t_off:.1f} s with the rules off, {t_on:.1f} s on ({t_on / t_off:.2f}x); "
          f"answers worse with the rules on: {len(worse)} {worse or ''}; "
          f"statuses changed: {len(changed)} {changed or ''}")  # fmt: skip


def run(which: str, items: list[tuple[str, Problem]]) -> dict[str, Any]:
    """One run, the rules ``off`` (every start recorded) or ``on``: the answers and the recorded starts."""
    if which == "on":
        return {"answers": solve_all(GraspSolver(), items, "rules on"), "starts": []}
    recorder = Recorder()
    stage2_nlp.STALL = stage2_reach.COUPLED_STALL = stage2_nlp.MESH_STALL = stage2_reach.COUPLED_MESH_STALL = OFF
    return {"answers": solve_all(GraspSolver(), items, "rules off", recorder), "starts": recorder.starts}


def in_new_process(which: str, argv: list[str]) -> dict[str, Any]:
    """``run(which)`` in a process of its own, so that neither run inherits the other's memory."""
    with tempfile.TemporaryDirectory() as folder:
        out = Path(folder) / f"{which}.json"
        subprocess.run([sys.executable, __file__, *argv, "--run", which, "--json", str(out)], check=True)
        return dict(json.loads(out.read_text()))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--quick", action="store_true", help="the case studies and the mixed set alone")
    parser.add_argument("--no-compare", action="store_true", help="only the recorded starts' table")
    parser.add_argument("--meshes", action="store_true", help="meshes (their rules are off): the table alone")
    parser.add_argument("--wider", action="store_true", help="problems the rules were not chosen on")
    parser.add_argument("--run", choices=["off", "on"], help=argparse.SUPPRESS)  # one run, for the parent
    parser.add_argument("--json", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.run:
        items = mesh_problems() if args.meshes else wider_problems() if args.wider else problems(args.quick)
        Path(args.json).write_text(json.dumps(run(args.run, items)))
        return
    argv = [a for a in ("--quick", "--meshes", "--wider") if getattr(args, a[2:])]
    off = in_new_process("off", argv)
    rules = {"stage2": stage2_nlp.STALL, "coupled": stage2_reach.COUPLED_STALL}
    what = "the primitives' rules" if args.meshes else "the rules in use"
    print(f"{len(off['answers'])} problems; {what}: stage 2 {rules['stage2']}, coupled {rules['coupled']}\n")
    for nlp, rule in rules.items():
        others = [ms.StallRule(after, v, rule.window) for after in (20, 30, rule.after) for v in (1e-3, 1e-2)]
        print(rule_table(off["starts"], nlp, sorted(set(others) | {rule})) + "\n")
    if not (args.no_compare or args.meshes):
        compare(off["answers"], in_new_process("on", argv)["answers"])


if __name__ == "__main__":
    main()
