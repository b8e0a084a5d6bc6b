"""Real asset-library objects in three real hands: verified grasps, held in MuJoCo, seconds per grasp (issue 21).

Run: ``python benchmarks/wild.py [NAMES ...] [--hands panda_hand,two_finger,allegro_right] [--limit N]
[--warm] [--simulate] [--grasps K] [--seeds 0,1,2,3,4] [--allegro-fingers 3] [--cache] [--json OUT.json]``.
Not a test. Needs ``pip install "graspopt[assets,sim]"`` (pybullet's ``pybullet_data`` for the objects,
MuJoCo for ``--simulate``) and ``graspopt[hands]`` for the Panda and Allegro hands (example-robot-data).

The objects are those of ``benchmarks/wild_meshes.py`` (its ``objects()``): pybullet's ``random_urdfs/000``
to ``029``, ``duck_vhacd`` and ``teddy_vhacd``, read from the installed ``pybullet_data`` with the mass of
their URDF (0.1 kg each). Each is scaled for each hand so that its smallest width (the smallest extent of
trimesh's oriented bounding box of the file's geometry) is 60 % of the hand's opening:

- a parallel jaw (every joint of the hand prismatic: the Panda hand) opens as far as its joint limits let
  it: the gap between its two pads at the upper limits (by Pinocchio, along the first pad's normal):
  80.0 mm, so the objects are 48 mm wide;
- any other hand: the distance between the thumb's and the index fingertip's contact points (the first two
  fingertips when none is named thumb/index) at the 75th percentile over 4096 postures drawn uniformly
  within the joint limits (``graspopt.stage2.seeding.random_postures``, seed 0; a sphere tip touches at
  most its radius nearer than its centre, so both radii are subtracted), measured on the preset's full
  hand (the same objects for ``--allegro-fingers 3``): the paper's hand 73.7 mm (objects 44 mm wide),
  the Allegro right hand 107 mm (64 mm wide). The run prints the openings it measured.

The problem: that mesh with that scale, soft contacts (mu 0.6, torsion 0.005 m, the default safety), the
weight as the task (default gravity), ``[gripper] preset = HAND`` (Allegro: ``fingers = ["thumb", "index",
"middle"]`` with ``--allegro-fingers 3``), one contact per fingertip, ``[solve] seed`` (0, or each of
``--seeds``) and ``grasps = K`` (``--grasps``, default 1). One :class:`GraspSolver` per hand: the first
object of a hand pays the hand's builds ("first" of the hand's first row); ``first`` is each object's
first solve (its mesh's load and union included: a fresh cache folder unless ``--cache``), ``warm``
(``--warm``) the same problem solved again by the same solver (what a planning loop sees).

Every ``success`` is verified apart from the solver's own flag: ``GraspResult.from_json(result.to_dict())``
recomputes every claim; a success it refuses is a FALSE SUCCESS (printed loudly, counted). ``--simulate``
runs ``graspopt.sim.simulate(result)`` (protocol ``task``) on each verified success. Per hand the summary
gives the verified-and-held rate over all rows, the honest ``unreachable``/``infeasible`` answers apart
(with their reason codes), ``failed`` answers, errors (refused problems, crashes), false successes, the
median first (the hand's first row apart) and warm times, and for K > 1 the median grasp spread
(``grasp_spread`` of the result file, ``-`` when absent). With several seeds: whether each object's status
is the same for every seed. Targets (issue 21): Panda >= 90 % verified and held, warm <= 1 s; the paper's
hand >= 75 %, <= 2 s; Allegro (3 or 4 fingers) >= 60 %, <= 5 s; a new mesh's first grasp <= 3 s more.
"""

from __future__ import annotations

import argparse
import atexit
import json
import os
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from wild_meshes import objects

HANDS = ("panda_hand", "two_finger", "allegro_right")
#: the object's smallest width over the hand's opening
WIDTH_SHARE = 0.6
#: the percentile of the thumb-index span over random postures that is a dexterous hand's opening
SPAN_PERCENTILE = 75.0
SPAN_POSTURES = 4096
CONTACT = {"model": "soft", "mu": 0.6, "torsion": 0.005}
#: the placeholder object of a hand-only problem (the opening is measured on the hand alone)
PROBE_OBJECT = {"shape": "sphere", "radius": 0.03, "mass": 0.1}


def gripper_table(hand: str, allegro_fingers: int) -> dict[str, Any]:
    """The ``[gripper]`` table of ``hand`` (Allegro with 3 fingers: thumb, index and middle)."""
    table: dict[str, Any] = {"preset": hand}
    if hand.startswith("allegro") and allegro_fingers == 3:
        table["fingers"] = ["thumb", "index", "middle"]
    return table


def span_tips(names: tuple[str, ...]) -> tuple[int, int]:
    """The fingertips whose distance is the opening: thumb and index, else the first two."""
    if "thumb" in names and "index" in names:
        return names.index("thumb"), names.index("index")
    return 0, 1


def hand_opening(hand: str) -> tuple[float, str, int]:
    """The hand's opening [m] by the rule of the module docstring, the rule's name, and its fingertips.

    Raises:
        GraspoptError: an unknown preset, a hand whose URDF is not installed.
    """
    from graspopt import Problem
    from graspopt.hands.gripper import Gripper
    from graspopt.stage2.seeding import random_postures

    spec = Problem.from_dict({"object": PROBE_OBJECT, "gripper": {"preset": hand}}).gripper
    g = Gripper.from_spec(spec)  # apart from the solver's: its first solve still pays the hand's load
    i, j = span_tips(g.fingertip_names)
    radii = float(g.tip_radii[i] + g.tip_radii[j])
    n_tips = len(g.fingertip_names)
    if set(g.prismatic_joints) == set(g.model_joint_names):
        eye = np.eye(4)
        p = g.pin_tip_positions(eye, g.upper)
        n = g.pin_tip_normals(eye, g.upper)[i]
        d = p[j] - p[i]
        gap = abs(float(d @ n)) if np.linalg.norm(n) > 0.5 else float(np.linalg.norm(d))
        return gap - radii, "parallel jaw: the pads' gap at the upper limits", n_tips
    _, B, _ = random_postures(g, 0, SPAN_POSTURES)
    span = np.linalg.norm(B[:, i] - B[:, j], axis=1) - radii
    rule = f"{g.fingertip_names[i]}-{g.fingertip_names[j]} contact span, p{SPAN_PERCENTILE:.0f} of random postures"
    return float(np.percentile(span, SPAN_PERCENTILE)), rule, n_tips


def smallest_width(path: Path) -> tuple[float, float]:
    """The smallest and largest extents of trimesh's oriented bounding box of the file [file units]."""
    import trimesh

    mesh: Any = trimesh.load(path, force="mesh")
    extents = np.sort(np.asarray(mesh.bounding_box_oriented.primitive.extents, dtype=np.float64))
    return float(extents[0]), float(extents[-1])


def verify(result: Any) -> tuple[str, str]:
    """``(verdict, why)`` of a success read back: ``yes``, ``partly`` (claims unverified here) or ``FALSE``."""
    from graspopt import GraspResult
    from graspopt.errors import GraspoptError

    try:
        back = GraspResult.from_json(result.to_dict())
    except GraspoptError as exc:
        return "FALSE", f"{type(exc).__name__}: {exc}"
    unverified = back.verification.unverified if back.verification is not None else ()
    if unverified:
        return "partly", "; ".join(f"{c.name}: {c.detail}" for c in unverified)
    return "yes", ""


def held(solver: Any, result: Any) -> str:
    """``yes``/``no``: the first grasp under the task in MuJoCo (``error`` when the simulation failed)."""
    from graspopt.errors import GraspoptError
    from graspopt.sim import simulate

    try:
        report = simulate(result, protocol="task", gripper=solver.gripper(result.problem.gripper))
    except GraspoptError as exc:
        print(f"    simulate: {type(exc).__name__}: {exc}")
        return "error"
    return "yes" if report.held else "no"


def timed_solve(solver: Any, problem: Any) -> tuple[Any, float]:
    t0 = time.perf_counter()
    result = solver.solve(problem)
    return result, time.perf_counter() - t0


def solve_row(solver: Any, problem: Any, row: dict[str, Any], args: argparse.Namespace, load_s: float) -> None:
    """Solve one problem (and again with ``--warm``), verify and simulate its success: fills ``row``."""
    result, first = timed_solve(solver, problem)
    row.update(first_s=first + load_s, status=result.status, reason_code=result.reason_code, message=result.message)
    if args.warm:
        again, row["warm_s"] = timed_solve(solver, problem)
        if again.status != result.status:
            row["warm_status"] = again.status
    data = result.to_dict()
    row["k_found"] = len(result.grasps) if result.grasps else int(result.found)
    row["spread"] = data.get("grasp_spread")
    if not result.found:
        return
    row["verified"], why = verify(result)
    if why:
        row["why"] = why
    if row["verified"] == "FALSE":
        line = f"!!! FALSE SUCCESS: {row['hand']} {row['name']} seed {row['seed']}: {why}"
        print(line, flush=True)
        print(line, file=sys.stderr, flush=True)
    elif args.simulate:
        row["held"] = held(solver, result)


def wild_problem(hand: str, path: Path, scale: float, mass: float, args: argparse.Namespace) -> Any:
    """The benchmark's problem of one object in one hand (seed: the first of ``--seeds``)."""
    from graspopt import Problem

    gripper = gripper_table(hand, args.allegro_fingers)
    n = len(gripper["fingers"]) if "fingers" in gripper else args.tips[hand]
    return Problem.from_dict(
        {
            "object": {"shape": "mesh", "file": str(path), "scale": scale, "mass": mass},
            "contact": CONTACT,
            "gripper": gripper,
            "solve": {"contacts": n, "seed": args.seeds[0], "grasps": args.grasps},
        }
    )


def object_rows(solver: Any, hand: str, obj: tuple[str, Path, float, float], args: argparse.Namespace) -> list[dict]:
    """The rows of one object in one hand, one per seed (printed as they come)."""
    from graspopt.errors import GraspoptError

    name, path, _, mass = obj
    width, largest = smallest_width(path)
    scale = WIDTH_SHARE * args.openings[hand] / width
    base: dict[str, Any] = {"hand": hand, "name": name, "width_mm": 1e3 * width * scale}
    base.update(size_mm=1e3 * largest * scale, scale=scale, mass_kg=mass, verified="-", held="-")
    base.update(reason_code="", first_s=None, warm_s=None, k_found=0, spread=None)
    t0 = time.perf_counter()
    try:
        problem = wild_problem(hand, path, scale, mass, args)
    except GraspoptError as exc:  # refused: what the command line answers with exit status 2
        rows = [{**base, "seed": s, "status": "exit 2", "why": str(exc)} for s in args.seeds]
        for row in rows:
            print_row(row)
        return rows
    load_s = time.perf_counter() - t0
    rows = []
    for k, seed in enumerate(args.seeds):
        row = {**base, "seed": seed}
        try:
            solve_row(solver, problem.with_seed(seed), row, args, load_s if k == 0 else 0.0)
        except Exception as exc:  # a benchmark reports crashes instead of stopping on them
            row.update(status="error", reason_code="internal", why=f"{type(exc).__name__}: {exc}")
        rows.append(row)
        print_row(row)
    if len(args.seeds) > 1:
        statuses = [r["status"] for r in rows]
        same = "same" if len(set(statuses)) == 1 else "DIFFERENT"
        print(f"    seeds {','.join(map(str, args.seeds))}: {' '.join(statuses)} ({same})")
    return rows


def fmt_s(x: float | None) -> str:
    return "-" if x is None else f"{x:.2f}"


def fmt_spread(spread: Any) -> str:
    """The result's ``grasp_spread`` in one short field (``-`` when absent)."""
    if not spread:
        return "-"
    if isinstance(spread, dict):
        return " ".join(f"{k}={v:.3g}" if isinstance(v, float) else f"{k}={v}" for k, v in spread.items())
    return str(spread)


HEADER = (
    f"{'object':<12} {'seed':>4} {'width mm':>8} {'size mm':>7} {'status':<11} {'reason_code':<16} "
    f"{'verified':<8} {'held':<5} {'first s':>8} {'warm s':>7} {'K':>3}  spread"
)


def print_row(r: dict[str, Any]) -> None:
    print(
        f"{r['name']:<12} {r['seed']:>4} {r['width_mm']:>8.1f} {r['size_mm']:>7.1f} {r['status']:<11} "
        f"{r['reason_code']:<16} {r['verified']:<8} {r['held']:<5} {fmt_s(r['first_s']):>8} "
        f"{fmt_s(r['warm_s']):>7} {r['k_found']:>3}  {fmt_spread(r['spread'])}",
        flush=True,
    )
    if r.get("warm_status"):
        print(f"    the warm re-solve answered {r['warm_status']}")
    if r.get("why") and r["verified"] != "FALSE":
        print(f"    {r['why']}")


def median(xs: list[float]) -> str:
    return f"{statistics.median(xs):.2f}" if xs else "-"


def spread_summary(rows: list[dict[str, Any]]) -> str:
    """The median of each numeric ``grasp_spread`` figure over the rows that have one."""
    spreads = [r["spread"] for r in rows if isinstance(r["spread"], dict)]
    if not spreads:
        return "-"
    keys = [k for k, v in spreads[0].items() if isinstance(v, (int, float))]
    return " ".join(f"{k}={statistics.median(float(s[k]) for s in spreads if k in s):.3g}" for k in keys)


def share(n: int, k: int) -> str:
    return f"{k} of {n} ({100.0 * k / n:.0f} %)" if n else "-"


def hand_stats(hand: str, rows: list[dict[str, Any]], args: argparse.Namespace) -> dict[str, Any]:
    """One hand's summary figures (the module docstring's list)."""
    timed = [r for r in rows if r["seed"] == args.seeds[0] and r["first_s"] is not None]
    verified = [r for r in rows if r["verified"] == "yes"]
    by_object: dict[str, set[str]] = {}
    for r in rows:
        by_object.setdefault(r["name"], set()).add(r["status"])
    return {
        "hand": hand,
        "opening_mm": 1e3 * args.openings[hand],
        "rows": len(rows),
        "verified": len(verified),
        "held": sum(r["held"] == "yes" for r in verified) if args.simulate else None,
        "partly_verified": sum(r["verified"] == "partly" for r in rows),
        "honest": [
            (r["name"], r["seed"], r["status"], r["reason_code"], r.get("message", ""))
            for r in rows
            if r["status"] in ("unreachable", "infeasible")
        ],
        "failed": sum(r["status"] == "failed" for r in rows),
        "errors": sum(r["status"] in ("error", "exit 2") for r in rows),
        "false_successes": sum(r["verified"] == "FALSE" for r in rows),
        "hand_first_s": timed[0]["first_s"] if timed else None,  # pays the hand's builds
        "firsts_s": [r["first_s"] for r in timed[1:]],
        "warms_s": [r["warm_s"] for r in rows if r["warm_s"] is not None],
        "spread": spread_summary(rows) if args.grasps > 1 else None,
        "seed_independent": sum(len(v) == 1 for v in by_object.values()) if len(args.seeds) > 1 else None,
        "objects": len(by_object),
    }


def print_summary(st: dict[str, Any], args: argparse.Namespace) -> None:
    n = st["rows"]
    print(f"\n== {st['hand']}: opening {st['opening_mm']:.1f} mm ({args.rules[st['hand']]}), {n} rows")
    partly = f", partly verified {st['partly_verified']}" if st["partly_verified"] else ""
    print(f"  verified success: {share(n, st['verified'])}{partly}")
    print(f"  verified and held (task): {share(n, st['held']) if args.simulate else 'not simulated (--simulate)'}")
    print(f"  honest answers: {len(st['honest'])}")
    for name, seed, status, code, message in st["honest"]:
        print(f"    {name} seed {seed}: {status} ({code}): {message[:100]}")
    print(f"  failed: {st['failed']}, errors (refused or crashed): {st['errors']}")
    print(f"  FALSE SUCCESSES: {st['false_successes']}")
    warm = median(st["warms_s"]) if args.warm else "- (--warm)"
    print(
        f"  time [s]: the hand's first row {fmt_s(st['hand_first_s'])} (pays the builds), median first "
        f"{median(st['firsts_s'])} (the other objects), median warm {warm}"
    )
    if args.grasps > 1:
        print(f"  spread of K = {args.grasps} grasps (median over objects): {st['spread']}")
    if st["seed_independent"] is not None:
        print(f"  seed-independent status: {st['seed_independent']} of {st['objects']} objects")


def parse_args() -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("names", nargs="*", help="only these objects (e.g. 000 009 duck_vhacd)")
    ap.add_argument("--hands", default=",".join(HANDS), help="comma-separated presets (default: %(default)s)")
    ap.add_argument("--limit", type=int, default=None, help="only the first N objects")
    ap.add_argument("--grasps", type=int, default=1, help="[solve] grasps = K (default 1)")
    ap.add_argument("--seeds", default="0", help="comma-separated seeds (e.g. 0,1,2,3,4; default 0)")
    ap.add_argument(
        "--allegro-fingers", type=int, choices=(3, 4), default=4, help="Allegro: 4, or 3 (thumb, index, middle)"
    )
    ap.add_argument("--warm", action="store_true", help="also time a warm re-solve of each problem")
    ap.add_argument("--simulate", action="store_true", help="simulate every verified success (MuJoCo, task)")
    ap.add_argument("--cache", action="store_true", help="use the user's cache folder (default: a fresh one)")
    ap.add_argument("--json", dest="json_out", default=None, help="write every row and summary to this file")
    args = ap.parse_args()
    try:
        args.seeds = [int(s) for s in args.seeds.split(",")]
    except ValueError:
        ap.error(f"--seeds: {args.seeds!r} is not a comma-separated list of integers")
    args.hands = [h.strip() for h in args.hands.split(",") if h.strip()]
    if not args.hands:
        ap.error("--hands: no hand given")
    if args.limit is not None and args.limit < 1:
        ap.error(f"--limit: {args.limit} is not a positive integer")
    if args.json_out and (Path(args.json_out).is_dir() or not Path(args.json_out).resolve().parent.is_dir()):
        ap.error(f"--json: {args.json_out} is a folder or its folder does not exist")
    all_objects = objects()
    unknown = sorted(set(args.names) - {o[0] for o in all_objects})
    if unknown:
        ap.error(f"names: unknown object(s) {', '.join(unknown)}; known: 000 to 029, duck_vhacd, teddy_vhacd")
    args.objects = [o for o in all_objects if not args.names or o[0] in args.names][: args.limit]
    if args.simulate:
        try:
            import mujoco  # noqa: F401
        except ImportError:
            ap.error('--simulate: needs MuJoCo: pip install "graspopt[sim]"')
    if not args.cache:  # before graspopt runs: every mesh's union is built anew (the folder removed at exit)
        os.environ["GRASPOPT_CACHE_DIR"] = folder = tempfile.mkdtemp(prefix="graspopt-wild-")
        atexit.register(shutil.rmtree, folder, ignore_errors=True)
    hand_setup(ap, args)
    return args


def hand_setup(ap: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """Check the options a problem validates (exit 2 naming them) and measure each hand's opening."""
    from graspopt import Problem
    from graspopt.errors import GraspoptError

    try:
        for seed in args.seeds:
            Problem.from_dict({"object": PROBE_OBJECT, "solve": {"seed": seed, "grasps": args.grasps}})
    except GraspoptError as exc:
        ap.error(str(exc))
    args.openings, args.rules, args.tips = {}, {}, {}
    for hand in args.hands:
        try:
            args.openings[hand], args.rules[hand], args.tips[hand] = hand_opening(hand)
        except GraspoptError as exc:
            ap.error(f"--hands: {hand}: {exc}")


def main() -> None:
    args = parse_args()
    from graspopt import GraspSolver

    for hand in args.hands:
        print(f"{hand}: opening {1e3 * args.openings[hand]:.1f} mm ({args.rules[hand]})")
    all_rows, summaries = [], []
    for hand in args.hands:
        solver = GraspSolver()  # one per hand: its first object pays the hand's builds
        print(f"\n{hand}, {len(args.objects)} objects, K = {args.grasps}, seeds {args.seeds}\n{HEADER}")
        rows = [r for obj in args.objects for r in object_rows(solver, hand, obj, args)]
        all_rows += rows
        summaries.append(hand_stats(hand, rows, args))
        print_summary(summaries[-1], args)
    if args.json_out:
        data = {"openings_m": args.openings, "rules": args.rules, "rows": all_rows, "summaries": summaries}
        Path(args.json_out).write_text(json.dumps(data, indent=1, default=str) + "\n", encoding="utf-8")
        print(f"\nwrote {args.json_out}")


if __name__ == "__main__":
    main()
