"""Grasps that hold whatever pushes them: a shake set in each hold mode, verified, simulated, timed (issue 22).

Run: ``python benchmarks/disturbances.py [--modes passive,reactive] [--hands two_finger,panda_hand,allegro_right]
[--limit N] [--cases] [--json OUT.json]`` (``--cases``: the paper's two case studies with the set, at
``disturbance_scale`` 1 and 0.5, instead). Not a test. Needs ``pip install "graspopt[assets,sim,hands]"``
(pybullet's objects, MuJoCo, the preset hands).

The problems (at least 50): per hand, primitives of a few sizes and masses, and the first meshes of
``benchmarks/wild.py``'s objects scaled as there (smallest width 60 % of the hand's opening), soft contacts
mu 0.6, torsion 5 mm, the task the weight, ``[task] disturbances = "shake"`` (the weight turned to each of
+-x, +-y, +-z). For each problem and each ``[solve] hold`` mode:

- the answer with the set, and the time against the same problem without it (the same solver, warm: both solved
  once first, so builds are not counted);
- a success re-read (``GraspResult.from_json``: every hold claim recomputed) and simulated in MuJoCo under its own
  set (``graspopt simulate``'s ``disturbances`` protocol): held when every load held (5 mm, 5 deg);
- the grasp-dataset protocol (``--protocol benchmark``: gravity off, a force of the weight along each axis for
  2 s, the hand position-controlled to its squeeze pose; 5 cm, 15 deg) on the same grasp.

Printed per mode and hand: successes, successes that hold every load in MuJoCo (target 95 %), answers with
``reason_code = "disturbance"`` (target at most 10 %), the benchmark protocol's pass rate, and the median time
ratio with the set over without (target at most 3).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

import wild  # the objects, their scaling and the hands' openings

MODES = ("passive", "reactive")
HANDS = ("two_finger", "panda_hand", "allegro_right")
CONTACT = {"model": "soft", "mu": 0.6, "torsion": 0.005}
#: meshes per hand (the first of wild.py's objects)
MESHES = 8


def primitives(hand: str) -> list[tuple[str, dict[str, Any]]]:
    """Spheres, boxes and cylinders sized for the hand (name, ``[object]`` table)."""
    if hand == "panda_hand":
        out = [(f"box {w}x60x70 {m} kg", {"shape": "box", "size": [w / 1e3, 0.06, 0.07], "mass": m})
               for w in (30, 40, 50) for m in (0.1, 0.3)]  # fmt: skip
        out += [(f"cylinder r{r} {m} kg", {"shape": "cylinder", "radius": r / 1e3, "height": 0.08, "mass": m})
                for r in (18, 24) for m in (0.1, 0.3)]  # fmt: skip
        return out
    radii = (30, 42) if hand == "two_finger" else (35, 45)
    out = [(f"sphere r{r} {m} kg", {"shape": "sphere", "radius": r / 1e3, "mass": m})
           for r in radii for m in (0.1, 0.3)]  # fmt: skip
    out += [(f"box 50x50x60 {m} kg", {"shape": "box", "size": [0.05, 0.05, 0.06], "mass": m}) for m in (0.1, 0.3)]
    out += [(f"cylinder r25 {m} kg", {"shape": "cylinder", "radius": 0.025, "height": 0.07, "mass": m})
            for m in (0.1, 0.3)]  # fmt: skip
    return out


def meshes(hand: str, opening: float, n: int) -> list[tuple[str, dict[str, Any]]]:
    """The first ``n`` of wild.py's objects, scaled as there."""
    from wild_meshes import objects

    out = []
    for name, path, _, mass in objects()[:n]:
        width, _ = wild.smallest_width(path)
        scale = wild.WIDTH_SHARE * opening / width
        out.append((name, {"shape": "mesh", "file": str(path), "scale": scale, "mass": mass}))
    return out


def problem(hand: str, obj: dict[str, Any], mode: str | None) -> Any:
    from graspopt import Problem

    gripper = wild.gripper_table(hand, 3)
    n = len(gripper["fingers"]) if "fingers" in gripper else 2
    task = {"disturbances": "shake"} if mode else {}
    solve = {"contacts": n, **({"hold": mode} if mode else {})}
    return Problem.from_dict({"object": obj, "contact": CONTACT, "gripper": gripper, "task": task, "solve": solve})


def case_problem(case: str, mode: str | None, scale: float = 1.0) -> Any:
    """A case study of the paper with the shake set (``mode`` None: the case itself)."""
    from dataclasses import replace

    from graspopt.model.cases import case_study

    p = case_study(case)
    if mode is None:
        return p
    task = replace(p.task, disturbances="shake", disturbance_scale=scale)
    return replace(p, task=task, solve=replace(p.solve, hold=mode))


def case_rows(solver: Any, modes: list[str]) -> list[dict[str, Any]]:
    """The paper's two case studies with the shake set, at full and half scale."""
    rows = []
    for case in ("case1_force_and_weight", "case2_weight_only"):
        for scale in (1.0, 0.5):
            for mode in modes:
                rows.append(solved_row(solver, "two_finger", f"{case} x{scale:g}", mode,
                                       case_problem(case, mode, scale), case_problem(case, None)))  # fmt: skip
    return rows


def timed(solver: Any, p: Any) -> tuple[Any, float]:
    solver.solve(p)  # builds and caches
    t0 = time.perf_counter()
    r = solver.solve(p)
    return r, time.perf_counter() - t0


def simulated(solver: Any, result: Any) -> tuple[str, str]:
    """``(held under its set, passed the benchmark protocol)``: yes / no / error."""
    from graspopt import GraspResult
    from graspopt.errors import GraspoptError
    from graspopt.sim import simulate

    try:
        GraspResult.from_json(result.to_dict())
    except GraspoptError as exc:
        print(f"!!! FALSE SUCCESS: {exc}", flush=True)
        return "FALSE", "FALSE"
    g = solver.gripper(result.problem.gripper)
    out = []
    for protocol in ("disturbances", "benchmark"):
        try:
            out.append("yes" if simulate(result, protocol=protocol, gripper=g).held else "no")
        except GraspoptError as exc:
            print(f"    simulate {protocol}: {exc}")
            out.append("error")
    return out[0], out[1]


def row(solver: Any, hand: str, name: str, obj: dict[str, Any], mode: str) -> dict[str, Any]:
    return solved_row(solver, hand, name, mode, problem(hand, obj, mode), problem(hand, obj, None))


def solved_row(solver: Any, hand: str, name: str, mode: str, with_p: Any, plain_p: Any) -> dict[str, Any]:
    """One problem with its set and without: status, times, held under the set and the benchmark protocol."""
    with_set, t_set = timed(solver, with_p)
    plain, t_plain = timed(solver, plain_p)
    r = {"hand": hand, "object": name, "mode": mode, "status": with_set.status, "reason_code": with_set.reason_code,
         "set_s": t_set, "plain_s": t_plain, "plain_status": plain.status, "held": "-", "benchmark": "-"}  # fmt: skip
    if with_set.found and with_set.postures:
        r["held"], r["benchmark"] = simulated(solver, with_set)
    elif with_set.reason_code:
        r["message"] = with_set.message[:200]
    print(f"{hand:14s} {name:24s} {mode:8s} {r['status']:11s} {r['reason_code']:12s} held {r['held']:5s} "
          f"bench {r['benchmark']:5s} {t_set:6.2f} s / {t_plain:5.2f} s", flush=True)  # fmt: skip
    return r


def summary(rows: list[dict[str, Any]], label: str) -> dict[str, Any]:
    ok = [r for r in rows if r["status"] == "success"]
    held = [r for r in ok if r["held"] == "yes"]
    bench = [r for r in ok if r["benchmark"] == "yes"]
    dist = [r for r in rows if r["reason_code"] == "disturbance"]
    ratios = [r["set_s"] / max(r["plain_s"], 1e-9) for r in rows if r["plain_status"] == "success"]
    st = {"label": label, "problems": len(rows), "success": len(ok), "held": len(held), "benchmark": len(bench),
          "disturbance": len(dist), "false": sum(r["held"] == "FALSE" for r in rows),
          "time_ratio": statistics.median(ratios) if ratios else None}  # fmt: skip
    pct = lambda k, n: f"{k} of {n} ({100 * k / n:.0f} %)" if n else "-"  # noqa: E731
    print(f"{label}: success {pct(len(ok), len(rows))}; of those held every load {pct(len(held), len(ok))}, "
          f"passed the benchmark protocol {pct(len(bench), len(ok))}; reason disturbance {pct(len(dist), len(rows))}; "
          f"median time with / without the set {st['time_ratio'] and round(st['time_ratio'], 2)}; "
          f"false successes {st['false']}")  # fmt: skip
    return st


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--modes", default=",".join(MODES))
    ap.add_argument("--hands", default=",".join(HANDS))
    ap.add_argument("--limit", type=int, default=0, help="at most this many problems per hand")
    ap.add_argument("--meshes", type=int, default=MESHES)
    ap.add_argument("--json", dest="json_out")
    ap.add_argument("--cases", action="store_true", help="the paper's two case studies only (at scale 1 and 0.5)")
    args = ap.parse_args()
    from graspopt import GraspSolver

    solver, rows = GraspSolver(), []
    if args.cases:
        rows = case_rows(solver, args.modes.split(","))
        args.hands = "two_finger"
    for hand in [] if args.cases else args.hands.split(","):
        opening, _, _ = wild.hand_opening(hand)
        cases = primitives(hand) + meshes(hand, opening, args.meshes)
        for name, obj in cases[: args.limit or None]:
            for mode in args.modes.split(","):
                rows.append(row(solver, hand, name, obj, mode))
    print()
    stats = [summary([r for r in rows if r["mode"] == m and r["hand"] == h], f"{m}, {h}")
             for m in args.modes.split(",") for h in args.hands.split(",")]  # fmt: skip
    stats += [summary([r for r in rows if r["mode"] == m], f"{m}, all hands") for m in args.modes.split(",")]
    if args.json_out:
        Path(args.json_out).write_text(json.dumps({"rows": rows, "summaries": stats}, indent=1))


if __name__ == "__main__":
    main()
