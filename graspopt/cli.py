"""The ``graspopt`` command line (see INTERFACE.md).

Exit status: 0 a result was written (any status but an internal failure), 2 bad
input (one line on stderr, nothing written; also a result file that is
malformed or whose numbers do not hold up its claims), 1 an internal failure.
``graspopt verify`` exits 0 only when every claim of the file holds, 2 when
one fails or the file is malformed, 3 when none fails but some could not be
checked here (``unverified``: the hand's URDF not on this machine).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import logging
import os
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, NoReturn

import numpy as np

from . import __version__, console
from .batch.cli import add_batch_parser, batch_main
from .errors import GraspoptError, GripperError, ProblemError, ResultError, ResultUnverifiable, SimulationError
from .model.cases import CASE_STUDIES, case_study
from .model.files import check_output
from .model.presets import hands_table
from .model.problem import GripperSpec, Problem, load_problem
from .model.task import Task
from .results.capability import Capability
from .results.grasp import Grasp, GraspResult, to_jsonable
from .results.posture import PostureResult
from .results.spread import grasp_spread
from .results.verify import ResultRefused, Verification

if TYPE_CHECKING:
    from .hands.gripper import Gripper
    from .pipeline import GraspSolver

__all__ = ["format_table", "main"]

log = logging.getLogger("graspopt.cli")  # not __name__: "__main__" under python -m graspopt.cli


class _UsageError(Exception):
    pass


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        raise _UsageError(message)


def _parser() -> argparse.ArgumentParser:
    common = _Parser(add_help=False)
    # SUPPRESS: a sub-command's default must not reset a -v given before it (graspopt -v solve ...)
    common.add_argument(
        "-v", "--verbose", action="count", default=argparse.SUPPRESS, help="log what graspopt does (-vv: debug)"
    )
    about = "Model-based grasp synthesis: contacts, forces and gripper posture."
    p = _Parser(prog="graspopt", description=about, parents=[common])
    p.add_argument("--version", action="version", version=f"graspopt {__version__}")
    sub = p.add_subparsers(dest="command", parser_class=_Parser)
    s = sub.add_parser("solve", help="solve a problem file (TOML or JSON)", parents=[common])
    s.add_argument("problem", help="problem file")
    s.add_argument("--json", dest="json_out", metavar="OUT.json", help="write the result JSON ('-' for stdout)")
    s.add_argument("--html", metavar="OUT.html", help="write a standalone Meshcat page of the best grasp")
    s.add_argument("--view", action="store_true", help="open a live Meshcat viewer")
    s.add_argument("--seed", type=int, help="random seed (overrides solve.seed)")
    s.add_argument("--capability", metavar="DX,DY,DZ", help="wrench capability along this force direction")
    s.add_argument("-q", "--quiet", action="store_true", help="no table on stdout")
    v = sub.add_parser("view", help="show a saved result JSON: its table, a page, a live viewer", parents=[common])
    v.add_argument("result", help="result file written by graspopt solve --json")
    v.add_argument("--html", metavar="OUT.html", help="write a standalone Meshcat page of the grasp")
    v.add_argument("--live", dest="view", action="store_true", help="open a live Meshcat viewer")
    v.add_argument("--grasp", type=int, default=0, metavar="K", help="which of its grasps (default 0, the best)")
    v.add_argument("-q", "--quiet", action="store_true", help="no table on stdout")
    c = sub.add_parser("verify", help="recompute every claim of a saved result JSON", parents=[common])
    c.add_argument("result", help="result file written by graspopt solve --json")
    c.add_argument("-q", "--quiet", action="store_true", help="no claims on stdout: the exit status only")
    m = sub.add_parser("simulate", help="does a saved grasp hold in MuJoCo? (graspopt[sim])", parents=[common])
    m.add_argument("result", help="result file written by graspopt solve --json")
    m.add_argument("--grasp", type=int, default=0, metavar="K", help="which grasp (default 0, the best)")
    m.add_argument("--posture", type=int, default=0, metavar="K", help="which posture of it (default 0, the best)")
    m.add_argument(
        "--protocol",
        choices=("task", "shake", "disturbances", "benchmark"),
        help="the task's load; the weight along +-x, +-y, +-z; the result's disturbance set with its hold; the "
        "grasp-dataset benchmark (default: disturbances when the posture holds a set, else task)",
    )
    m.add_argument(
        "--hand-model",
        choices=("own", "graspopt"),
        help="an MJCF hand in its own MuJoCo model, its own actuators holding the planned torques (the default "
        "for an MJCF hand), or graspopt's scene of the hand (the default for a URDF)",
    )
    m.add_argument("--json", dest="json_out", metavar="OUT.json", help="write the simulation report ('-': stdout)")
    m.add_argument("--plot", metavar="OUT.png", help="plot the object's displacement over time (graspopt[viz])")
    m.add_argument("--html", metavar="OUT.html", help="a standalone Meshcat page of the object moving (first trial)")
    m.add_argument("--view", action="store_true", help="the same animation in a live Meshcat viewer")
    m.add_argument("-q", "--quiet", action="store_true", help="no table on stdout")
    d = sub.add_parser("demo", help="the paper's two case studies, a table on stdout", parents=[common])
    d.add_argument("--html-dir", metavar="DIR", help="write one standalone page per case study")
    add_batch_parser(sub, common)
    sub.add_parser("hands", help="the preset hands and their fingertips", parents=[common])
    k = sub.add_parser("cache", help="the cache folder: what it holds, or clear it", parents=[common])
    what = k.add_subparsers(dest="cache_command", parser_class=_Parser, required=True, metavar="clear|info")
    clear = what.add_parser("clear", help="remove the cached entries", parents=[common])
    clear.add_argument("--kind", metavar="K", help="only this kind (union, coacd, simplified, ...)")
    what.add_parser("info", help="the folder, and the entries and bytes of each kind", parents=[common])
    return p


def _fmt(v: Sequence[float] | np.ndarray, digits: int = 4) -> str:
    return "[" + ", ".join(f"{x: .{digits}f}" for x in np.asarray(v, float)) + "]"


def _largest_torques(p: PostureResult) -> str:
    """``max |tau| X N m`` over the revolute joints, ``max |f| Y N`` over the prismatic ones (forces)."""
    prismatic = [n in p.prismatic for n in p.joint_names]
    parts = []
    for is_p, label, unit in ((False, "max |tau|", "N m"), (True, "max |f|", "N")):
        vals = [abs(float(t)) for t, flag in zip(p.tau_Nm, prismatic, strict=True) if flag == is_p]
        if vals:
            parts.append(f"{label} {max(vals):.5f} {unit}")
    return ", ".join(parts) or "max |tau| 0 N m"


def _per_joint(label: str, values: dict[str, float], p: PostureResult, which: int, digits: int) -> str:
    """One line of every joint's value with its unit (``rad`` / ``m``, ``N m`` / ``N``)."""
    if not p.prismatic:
        unit = ("rad", "N m")[which]
        head = f"{label} [{unit}]:"
        return f"  {head:<14} " + ", ".join(f"{n}={v: .{digits}f}" for n, v in values.items())
    return f"  {label}: " + ", ".join(f"{n}={v: .{digits}f} {p.unit(n)[which]}" for n, v in values.items())


def format_table(result: GraspResult, title: str = "") -> str:
    """A short human-readable summary of a result."""
    lines = [f"== {title}"] if title else []
    reason = f" [{result.reason_code}]" if result.reason_code else ""
    lines.append(f"status: {result.status}{reason}" + (f" ({result.message})" if result.message else ""))
    lines.append(f"external wrench [N, N m]: {_fmt(result.external_wrench, 3)}")
    c = result.contacts
    if c is not None:
        lines.append(f"{'contact':>7}  {'point [m]':<30} {'force [N]':<30} {'torsion [N m]':>13}")
        for i in range(c.n_contacts):
            lines.append(f"{i:>7}  {_fmt(c.points_m[i]):<30} {_fmt(c.forces_N[i], 3):<30} {c.torsions_Nm[i]:>13.5f}")
        lines.append(
            f"stage 1: objective {c.objective:.6g} N^2, equilibrium residual {c.equilibrium_residual:.2e}, "
            f"force closure {c.force_closure}, {len(result.candidates)} candidate(s)"
        )
    if result.stage2_note:
        lines.append(result.stage2_note)
    for k, p in enumerate(result.postures):
        use = p.effort_use
        j = int(np.argmax(use)) if len(use) else 0
        over = "" if p.within_effort else ", over its limit: [solve] torque_limits = false"
        lines.append(
            f"posture {k}: base at {_fmt(p.base_position_m)} m, {_largest_torques(p)} "
            f"({100 * float(np.max(use, initial=0.0)):.1f} % of the effort of {p.joint_names[j]}{over})"
        )
        lines.append(_per_joint("joints", p.joints, p, 0, 4))
        lines.append(_per_joint("torques", p.torques, p, 1, 5))
    grasps = result.listed_grasps()
    if len(grasps) >= 2:
        lines += [_grasp_line(k, g) for k, g in enumerate(grasps)]
        lines.append(_spread_line(grasp_spread(grasps)))
    if result.capability is not None:
        lines.append(_capability_line(result.capability))
    tm = result.timing
    lines.append(
        f"time: total {tm.total_s * 1e3:.1f} ms (build {tm.build_s * 1e3:.1f}, stage 1 {tm.stage1_s * 1e3:.1f}, "
        f"stage 2 {tm.stage2_s * 1e3:.1f})"
    )
    return "\n".join(lines)


def _grasp_line(k: int, g: Grasp) -> str:
    """The table's line of grasp ``k``: its source, objective, best posture's base and largest effort share."""
    line = f"grasp {k} ({g.source}): objective {g.objective:.6g} N^2"
    if not g.postures:
        return line + ", no posture"
    p = g.postures[0]
    use = p.effort_use
    j = int(np.argmax(use)) if len(use) else 0
    share = f"{100 * float(np.max(use, initial=0.0)):.1f} % of the effort of {p.joint_names[j]}" if len(use) else ""
    return line + f", base at {_fmt(p.base_position_m)} m, {_largest_torques(p)}" + (f" ({share})" if share else "")


def _spread_line(spread: dict[str, Any]) -> str:
    """The table's spread line (:func:`graspopt.results.spread.grasp_spread`)."""

    def shown(key: str, fmt: str, unit: str) -> str:
        v = spread[key]
        return "-" if v is None else f"{v:{fmt}} {unit}"

    return (
        f"spread of {spread['count']} grasps: median distance {shown('median_distance_mm', '.1f', 'mm')}, "
        f"median rotation {shown('median_rotation_deg', '.1f', 'deg')}, "
        f"mean joint std {shown('mean_joint_std', '.4f', spread['joint_unit'])}"
    )


def _picked(res: GraspResult, k: int, name: str) -> tuple[GraspResult, str]:
    """Grasp ``k`` of a result read back (``--grasp``), and the title naming it; 0: the result as it is.

    Raises:
        ProblemError: ``k`` is not one of its grasps (exit 2).
    """
    if k == 0:
        return res, name
    n = len(res.listed_grasps())
    return res.grasp(k), f"{name} (grasp {k} of {n})"


def _capability_line(cap: Capability) -> str:
    """The table's capability line."""
    moment = "" if np.allclose(cap.direction[3:], 0.0) else f" (moment part {_fmt(cap.direction[3:], 3)})"
    line = f"capability along {_fmt(cap.direction[:3], 3)}{moment}: "
    if cap.status != "success":
        return line + f"{cap.status} ({cap.solver_status or 'no status'})"
    line += f"{cap.alpha:.4f} N on top of the task (limited by {', '.join(cap.active) or 'none'})"
    if cap.two_stage_alpha is not None:
        line += f"; the two-stage grasp holds {cap.two_stage_alpha:.4f} N"
    return line


def _demo(solver: GraspSolver, html_dir: Path | None) -> int:
    """The paper's case studies, each grasp's +Y capability, and case 1 read literally."""
    if html_dir is not None:
        _check_viz("--html-dir")
        html_dir.mkdir(parents=True, exist_ok=True)
    results = {}
    for name, (title, _) in CASE_STUDIES.items():
        res = solver.solve(case_study(name))
        if res.postures:
            res.capability = solver.capability_of(res, [0.0, 1.0, 0.0])
        results[name] = res
        print(format_table(res, title))
        _page(solver, res, html_dir, name, title)
        print()
    title = "case 1 read literally: the largest force along +Y while lifting the weight"
    best = solver.solve(case_study("case2_weight_only").with_task(Task(maximize_force=np.array([0.0, 1.0, 0.0]))))
    print(format_table(best, title))
    print(_compare_with_case1(solver, results["case1_force_and_weight"], best))
    _page(solver, best, html_dir, "case1_capability_optimal", title)
    return 0


def _compare_with_case1(solver: GraspSolver, case1: GraspResult, best: GraspResult) -> str:
    """What case 1's own two-stage grasp holds along +Y with the weight alone acting, beside the synthesised one."""
    if case1.contacts is None or not case1.postures or best.capability is None:
        return "(no comparison: case 1 has no posture or the synthesis found no grasp)"
    gripper = solver.gripper(case1.problem.gripper)
    weight = best.external_wrench  # the task's own wrench: the weight alone
    held = solver.capability.at_posture(gripper, case1.contacts, case1.postures[0], weight, [0.0, 1.0, 0.0])
    return (
        f"for comparison, case 1's two-stage grasp holds {held.alpha:.4g} N along +Y with the weight acting "
        f"(limited by {', '.join(held.active) or 'none'}); the grasp synthesised for it holds "
        f"{best.capability.alpha:.4g} N"
    )


def _page(solver: GraspSolver, res: GraspResult, html_dir: Path | None, name: str, title: str) -> None:
    if html_dir is None:
        return
    from .viz import write_html

    gripper = solver.gripper(res.problem.gripper) if res.postures else None
    page = write_html(res, html_dir / f"{name}.html", gripper, title=title, profile=_profile(solver, res))
    print(f"page: {page}")


def _quiet(args: argparse.Namespace) -> contextlib.AbstractContextManager[None]:
    """With ``-q`` (and no ``-v``), what libraries write to stdout and stderr inside is captured, not shown."""
    if getattr(args, "quiet", False) and not getattr(args, "verbose", 0):
        return console.captured(log)
    return contextlib.nullcontext()


def _solve(solver: GraspSolver, args: argparse.Namespace) -> int:
    with _quiet(args), console.phase(log, f"problem load: {Path(args.problem).name}", short="problem load"):
        problem = load_problem(args.problem)
    if args.seed is not None:
        if args.seed < 0:
            raise ProblemError("--seed", f"expected an integer >= 0, got {args.seed}", value=args.seed)
        problem = problem.with_seed(args.seed)
    direction = _direction(args.capability) if args.capability is not None else None
    _check_outputs(args)
    log.info("solving %s: %s", args.problem, _summary(problem))
    with _quiet(args):
        res = solver.solve(problem)
        log.info("%s: %s%s", args.problem, res.status, f" [{res.reason_code}]" if res.reason_code else "")
        if direction is not None and res.postures:
            res.capability = solver.capability_of(res, direction)
    if not args.quiet:
        print(format_table(res, Path(args.problem).name), file=sys.stderr if args.json_out == "-" else sys.stdout)
    if args.json_out == "-":
        sys.stdout.write(res.to_json() + "\n")
    elif args.json_out:
        res.write_json(args.json_out)
        log.info("result written to %s", args.json_out)
    _show(solver.gripper, res, args, Path(args.problem).name)
    return 1 if res.reason_code == "internal" else 0  # every other status is an answer with its reason


def _summary(problem: Problem) -> str:
    """One line on what is solved, for the log."""
    s1 = problem.solve.stage1
    hand = Path(problem.gripper.mjcf or problem.gripper.urdf).name
    stage2 = f"stage 2 with {hand}" if problem.solve.posture else "stage 1 only"
    return f"{problem.object.kind}, {s1.n_contacts} {problem.contact.kind} contacts, {s1.starts} starts, {stage2}"


def _view(args: argparse.Namespace) -> int:
    with _quiet(args):
        res = GraspResult.from_json(args.result)  # verified: a file that does not hold up is refused (exit 2)
    log.info("read %s: %s, %d posture(s)", args.result, res.status, len(res.postures))
    _warn_unverified(args.result, res.verification)
    res, title = _picked(res, args.grasp, Path(args.result).name)
    _check_outputs(args)
    if not args.quiet:
        print(format_table(res, title))

    def gripper(spec: GripperSpec) -> Gripper:
        from .hands.gripper import Gripper

        return Gripper.from_spec(spec)

    _show(gripper, res, args, title)
    return 0


def _warn_unverified(name: str, verification: Verification | None) -> None:
    """One warning line when some claims of a file read back could not be checked here."""
    if verification is None or not verification.unverified:
        return
    first = verification.unverified[0]
    log.warning(
        "%s: %d of %d claims unverified here (%s: %s)",
        name, len(verification.unverified), len(verification.claims), first.name, first.detail,
    )  # fmt: skip


def _verify(args: argparse.Namespace) -> int:
    """``graspopt verify``: every claim of a result file with its figure; 0 all hold, 2 refused, 3 some unverified."""
    try:
        with _quiet(args):
            res = GraspResult.from_json(args.result)
    except ResultUnverifiable as exc:  # the mesh or a package folder is not here: nothing can be checked
        if not args.quiet:
            print(f"unverified: {exc}")
            print(f"graspopt: {args.result}: unverified here: {exc.missing} is not on this machine", file=sys.stderr)
        return 3
    except ResultRefused as exc:
        if not args.quiet:
            print("\n".join(c.line() for c in exc.verification.claims))
        raise
    v = res.verification
    assert v is not None
    if not args.quiet:
        print("\n".join(c.line() for c in v.claims))
    if v.unverified:
        first = v.unverified[0]
        if not args.quiet:
            print(
                f"graspopt: {args.result}: {len(v.unverified)} of {len(v.claims)} claims unverified here "
                f"({first.name}: {first.detail}); none fails",
                file=sys.stderr,
            )
        return 3
    if not args.quiet:
        print(f"verified: all {len(v.claims)} claims of {Path(args.result).name} hold")
    return 0


def simulation_table(report: dict[str, Any]) -> str:
    """A simulation report (:meth:`graspopt.sim.SimReport.to_dict`) as a few lines."""
    lines = [f"simulation of posture {report['posture']} ({report['protocol']}): held {report['held']}"]
    planned = np.asarray(report["planned_forces"], float)
    for t in report["trials"]:
        verdict = "holds" if t["held"] else "falls"
        lines.append(
            f"  {t['name']:<9} {verdict}: moved {1e3 * t['max_displacement']:.3f} mm, "
            f"turned {t['max_rotation_deg']:.3f} deg"
        )
        own = np.asarray(t.get("planned_forces", planned), float)  # the trial's own load's plan, when it has one
        for i, (f_sim, off) in enumerate(zip(t["sim_forces"], t["contact_offsets"], strict=True)):
            where = "no contact" if off is None else f"contact {1e3 * off:.2f} mm from the plan"
            lines.append(f"    fingertip {i}: force {_fmt(f_sim, 3)} N (planned {_fmt(own[i], 3)}), {where}")
    lines += [f"  note: {n}" for n in report["notes"]]
    return "\n".join(lines)


def _simulate(args: argparse.Namespace) -> int:
    from .hands.gripper import Gripper
    from .sim import default_protocol, simulate

    with _quiet(args):
        res = GraspResult.from_json(args.result)
    res, title = _picked(res, args.grasp, Path(args.result).name)
    for flag, given in (("--plot", args.plot), ("--html", args.html), ("--view", args.view)):
        if given:
            _check_viz(flag)
    for flag, out in (
        ("--json", args.json_out if args.json_out != "-" else None),
        ("--plot", args.plot),
        ("--html", args.html),
    ):
        if out:
            check_output(out, flag)  # before the simulation, not after it
    protocol = args.protocol or default_protocol(res, args.posture)
    with _quiet(args), console.phase(log, f"simulation: MuJoCo, {protocol} protocol") as ph:
        gripper = Gripper.from_spec(res.problem.gripper) if res.postures else None  # the scene's and the page's
        own = None if args.hand_model is None else args.hand_model == "own"
        report = simulate(res, posture=args.posture, protocol=protocol, gripper=gripper, own_model=own)
        ph.outcome = "held" if report.held else "fell"
    d = report.to_dict()
    if not args.quiet:
        print((f"== {title}\n" if args.grasp else "") + simulation_table(d))
    if args.json_out:
        text = json.dumps(to_jsonable(d), indent=2)
        if args.json_out == "-":
            print(text)
        else:
            Path(args.json_out).write_text(text + "\n", encoding="utf-8")
    if args.plot:
        from .sim.plot import plot_displacement

        plot_displacement(report, args.plot)
    if args.html or args.view:
        _show_simulation(res, report, gripper, args, title)
    return 0  # a grasp that falls is an answer, as an unreachable one is


def _show_simulation(
    res: GraspResult, report: Any, gripper: Gripper | None, args: argparse.Namespace, title: str
) -> None:
    """The page and the live viewer of the first trial's motion."""
    from .viz import animate_trial, build_scene, simulation_html
    from .viz.scene import meshcat_module

    if args.html:
        Path(args.html).write_text(simulation_html(res, report, gripper, title=title), encoding="utf-8")
    if args.view:
        vis = meshcat_module().Visualizer()
        build_scene(vis, res, gripper)
        animate_trial(vis, res, report.trials[0])
        print(f"live viewer: {vis.url()}")


def _check_outputs(args: argparse.Namespace) -> None:
    """Fail early, as bad input, on an output that cannot be written or a page or viewer that cannot be made."""
    if args.html or args.view:
        _check_viz("--html" if args.html else "--live" if args.command == "view" else "--view")
    json_out = getattr(args, "json_out", None)
    if json_out and json_out != "-":
        check_output(json_out, "--json")
    if args.html:
        check_output(args.html, "--html")
        if json_out and json_out != "-" and Path(json_out).resolve() == Path(args.html).resolve():
            raise ProblemError("--html", f"{args.html!r} is also the --json file", value=args.html)


def _show(load: Callable[[GripperSpec], Gripper], res: GraspResult, args: argparse.Namespace, title: str) -> None:
    """Write the page and open the viewer that ``args`` ask for; ``load`` gives the hand."""
    if not (args.html or args.view):
        return
    gripper = load(res.problem.gripper) if res.postures else None
    if args.html:
        from .viz import write_html

        write_html(res, args.html, gripper, title=title)
        log.info("page written to %s", args.html)
    if args.view:
        from .viz import view

        vis = view(res, gripper)
        print(f"Meshcat viewer: {vis.url()} (Ctrl-C to quit)", file=sys.stderr)
        try:
            while True:
                time.sleep(3600)
        except KeyboardInterrupt:
            pass


def _profile(solver: GraspSolver, res: GraspResult) -> tuple[np.ndarray, ...] | None:
    """The capability profile of a grasp over force directions in the Y-Z plane, the task acting."""
    if res.contacts is None or not res.postures:
        return None
    e1, e2 = np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0])
    gripper = solver.gripper(res.problem.gripper)
    angles, alphas, _ = solver.capability.profile(
        gripper, res.contacts, res.postures[0], res.external_wrench, (e1, e2), n=48, com_m=res.problem.object.com_m
    )
    return angles, alphas, e1, e2


def _direction(text: str) -> np.ndarray:
    """Parse ``--capability DX,DY,DZ``."""
    try:
        d = np.array([float(v) for v in text.split(",")])
    except ValueError:
        d = np.zeros(0)
    if d.shape != (3,) or not np.all(np.isfinite(d)) or np.linalg.norm(d) == 0:
        raise ProblemError("--capability", f"expected three numbers DX,DY,DZ, not all zero; got {text!r}", value=text)
    return d / np.linalg.norm(d)


def _check_viz(option: str) -> None:
    """Fail early, as bad input, when the viewer's optional packages are missing."""
    import importlib.util

    for mod in ("meshcat", "umsgpack"):
        try:
            missing = importlib.util.find_spec(mod) is None
        except (ImportError, ValueError):
            missing = True
        if missing:
            raise ProblemError(option, 'needs the viz extra: pip install "graspopt[viz]"')


def _speak(args: argparse.Namespace) -> None:
    """The log levels and the status line: -v INFO, -vv DEBUG; -q nothing below an error, from any library."""
    verbose, quiet = getattr(args, "verbose", 0), bool(getattr(args, "quiet", False))
    if verbose:
        logging.getLogger("graspopt").setLevel(logging.DEBUG if verbose > 1 else logging.INFO)
    elif quiet:  # silent: the exit status (and the result file) says what a warning would
        logging.getLogger().setLevel(logging.ERROR)
        logging.getLogger("graspopt").setLevel(logging.ERROR)
    # batch draws its own progress bar (its workers solve in other processes)
    console.set_progress(args.command != "batch" and console.wants_progress(quiet, verbose))


def _cache(args: argparse.Namespace) -> int:
    """``graspopt cache clear [--kind K]`` and ``graspopt cache info``."""
    from . import cache

    folder = cache.cache_dir()
    if not cache.enabled():
        print(f"cache off ({cache.ENV}={os.environ.get(cache.ENV, '')!r}): nothing is cached")
        return 0
    if args.cache_command == "clear":
        try:
            n = cache.clear(args.kind)
        except cache.CacheError as exc:
            raise ProblemError("--kind", exc.detail, value=args.kind) from None
        kind = f" of kind {args.kind}" if args.kind else ""
        print(f"removed {n} cache entr{'y' if n == 1 else 'ies'}{kind} from {folder}")
        return 0
    usage = cache.usage()
    print(f"cache folder: {folder}" + ("" if folder.is_dir() else " (not created yet)"))
    rows = [(u.kind, u.entries, u.size_bytes) for u in usage]
    rows.append(("total", sum(u.entries for u in usage), sum(u.size_bytes for u in usage)))
    for kind, n, size in rows:
        print(f"  {kind:<12} {n:>6} {'entry  ' if n == 1 else 'entries'} {size / 1e6:>10.3f} MB")
    return 0


def _run(argv: Sequence[str] | None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    _speak(args)
    if args.command is None:
        parser.print_help(sys.stderr)
        return 2
    if args.command == "cache":
        return _cache(args)
    if args.command == "view":
        return _view(args)
    if args.command == "batch":
        return batch_main(args)
    if args.command == "hands":
        sys.stdout.write(hands_table() + "\n")
        return 0
    if args.command == "simulate":
        return _simulate(args)
    if args.command == "verify":
        return _verify(args)
    from .pipeline import GraspSolver

    solver = GraspSolver()
    if args.command == "demo":
        return _demo(solver, Path(args.html_dir) if args.html_dir else None)
    return _solve(solver, args)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``graspopt`` command."""
    logging.basicConfig(level=logging.WARNING, format="graspopt: %(levelname)s: %(name)s: %(message)s")
    logging.captureWarnings(True)  # Python warnings through the log: -q silences them too
    levels = {name: logging.getLogger(name).level for name in ("", "graspopt")}
    try:
        return _run(argv)
    except _UsageError as exc:
        print(f"graspopt: error: {exc}", file=sys.stderr)
        return 2
    except (ProblemError, GripperError, ResultError, SimulationError) as exc:
        print(f"graspopt: error: {exc}", file=sys.stderr)
        return 2
    except GraspoptError as exc:
        print(f"graspopt: internal error: {exc}", file=sys.stderr)
        return 1
    except Exception as exc:  # the command line never shows a traceback unless asked
        if os.environ.get("GRASPOPT_DEBUG"):
            raise
        print(f"graspopt: internal error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 1
    finally:  # main() called again in one process (tests, notebooks) starts from the same state
        for name, level in levels.items():
            logging.getLogger(name).setLevel(level)
        logging.captureWarnings(False)
        console.set_progress(False)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
