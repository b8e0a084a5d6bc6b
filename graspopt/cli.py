"""The ``graspopt`` command line (see INTERFACE.md).

Exit status: 0 a result was written (success, infeasible or unreachable), 2 bad
input (one line on stderr, nothing written), 1 an internal failure.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import NoReturn

import numpy as np

from . import __version__
from .cases import CASE_STUDIES, case_study
from .errors import GraspoptError, GripperError, ProblemError
from .problem import load_problem
from .result import GraspResult
from .solver import GraspSolver
from .task import Task

__all__ = ["main"]


class _UsageError(Exception):
    pass


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        raise _UsageError(message)


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog="graspopt", description="Model-based grasp synthesis: contacts, forces and gripper posture.")
    p.add_argument("--version", action="version", version=f"graspopt {__version__}")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    s = sub.add_parser("solve", help="solve a problem file (TOML or JSON)")
    s.add_argument("problem", help="problem file")
    s.add_argument("--json", dest="json_out", metavar="OUT.json", help="write the result JSON ('-' for stdout)")
    s.add_argument("--html", metavar="OUT.html", help="write a standalone Meshcat page of the best grasp")
    s.add_argument("--view", action="store_true", help="open a live Meshcat viewer")
    s.add_argument("--seed", type=int, help="random seed (overrides solve.seed)")
    s.add_argument("--capability", metavar="DX,DY,DZ", help="wrench capability along this force direction")
    s.add_argument("-q", "--quiet", action="store_true", help="no table on stdout")
    d = sub.add_parser("demo", help="the paper's two case studies, a table on stdout")
    d.add_argument("--html-dir", metavar="DIR", help="write one standalone page per case study")
    return p


def _fmt(v: Sequence[float] | np.ndarray, digits: int = 4) -> str:
    return "[" + ", ".join(f"{x: .{digits}f}" for x in np.asarray(v, float)) + "]"


def format_table(result: GraspResult, title: str = "") -> str:
    """A short human-readable summary of a result."""
    lines = []
    if title:
        lines.append(f"== {title}")
    lines.append(f"status: {result.status}" + (f" ({result.message})" if result.message else ""))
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
    for k, p in enumerate(result.postures):
        t = p.base_transform
        lines.append(f"posture {k}: base at {_fmt(t[:3, 3])} m, max |tau| {p.max_abs_torque:.5f} N m")
        lines.append("  joints [rad]:  " + ", ".join(f"{n}={v: .4f}" for n, v in p.joints.items()))
        lines.append("  torques [N m]: " + ", ".join(f"{n}={v: .5f}" for n, v in p.torques.items()))
    if result.capability:
        cap = result.capability
        lines.append(
            f"capability along {_fmt(cap['direction'], 3)}: {cap['alpha']:.4f} N on top of the task "
            f"(limited by {cap['limiting']})"
            + (f"; the two-stage grasp holds {cap['two_stage_alpha']:.4f} N" if "two_stage_alpha" in cap else "")
        )
    tm = result.timing
    lines.append(
        f"time: total {tm.total_s * 1e3:.1f} ms (build {tm.build_s * 1e3:.1f}, stage 1 {tm.stage1_s * 1e3:.1f}, "
        f"stage 2 {tm.stage2_s * 1e3:.1f})"
    )
    return "\n".join(lines)


def _run(argv: Sequence[str] | None) -> int:
    args = _parser().parse_args(argv)
    solver = GraspSolver()
    if args.command == "demo":
        html_dir = Path(args.html_dir) if args.html_dir else None
        if html_dir is not None:
            _check_viz("--html-dir")
            html_dir.mkdir(parents=True, exist_ok=True)
        results = {}
        for name, (title, _) in CASE_STUDIES.items():
            res = solver.solve(case_study(name))
            if res.postures:
                res.capability = solver.capability_of(res, [0.0, 1.0, 0.0]).to_dict()
            results[name] = res
            print(format_table(res, title))
            if html_dir is not None:
                from .viz import write_html

                profile = _profile(solver, res)
                page = write_html(
                    res, html_dir / f"{name}.html", solver.gripper(res.problem.gripper), title=title, profile=profile
                )
                print(f"page: {page}")
            print()
        title = "case 1 read literally: the largest force along +Y while lifting the weight"
        best = solver.solve(case_study("case2_weight_only").with_task(Task(maximize_force=np.array([0.0, 1.0, 0.0]))))
        print(format_table(best, title))
        if html_dir is not None:
            from .viz import write_html

            page = write_html(
                best,
                html_dir / "case1_capability_optimal.html",
                solver.gripper(best.problem.gripper),
                title=title,
                profile=_profile(solver, best),
            )
            print(f"page: {page}")
        return 0
    problem = load_problem(args.problem)
    if args.seed is not None:
        if args.seed < 0:
            raise ProblemError("--seed", f"expected an integer >= 0, got {args.seed}")
        problem = problem.with_seed(args.seed)
    direction = _direction(args.capability) if args.capability is not None else None
    if args.html or args.view:
        _check_viz("--html" if args.html else "--view")
    if args.html and not Path(args.html).resolve().parent.is_dir():
        raise ProblemError("--html", f"folder {str(Path(args.html).resolve().parent)!r} does not exist")
    res = solver.solve(problem)
    if direction is not None and res.postures:
        res.capability = solver.capability_of(res, direction).to_dict()
    if not args.quiet:
        print(format_table(res, Path(args.problem).name), file=sys.stderr if args.json_out == "-" else sys.stdout)
    if args.json_out == "-":
        sys.stdout.write(res.to_json() + "\n")
    elif args.json_out:
        res.write_json(args.json_out)
    gripper = solver.gripper(problem.gripper) if res.postures else None
    if args.html:
        from .viz import write_html

        write_html(res, args.html, gripper, title=Path(args.problem).name)
    if args.view:
        from .viz import view

        vis = view(res, gripper)
        print(f"Meshcat viewer: {vis.url()} (Ctrl-C to quit)", file=sys.stderr)
        try:
            while True:
                time.sleep(3600)
        except KeyboardInterrupt:
            pass
    return 0 if res.status in ("success", "infeasible", "unreachable") else 1


def _profile(solver: GraspSolver, res: GraspResult) -> tuple[np.ndarray, ...] | None:
    """The capability profile of a grasp over force directions in the Y-Z plane, the weight acting."""
    if res.contacts is None or not res.postures:
        return None
    e1, e2 = np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0])
    gripper = solver.gripper(res.problem.gripper)
    # the task's own wrench: its weight and force, without a maximised force
    w0 = res.problem.task.external_wrench(res.problem.object.mass_kg)
    angles, alphas, _ = solver.capability.profile(
        gripper, res.contacts, res.postures[0], res.problem.contact, w0, (e1, e2), n=48
    )
    return angles, alphas, e1, e2


def _direction(text: str) -> np.ndarray:
    """Parse ``--capability DX,DY,DZ``."""
    try:
        d = np.array([float(v) for v in text.split(",")])
    except ValueError:
        d = np.zeros(0)
    if d.shape != (3,) or not np.all(np.isfinite(d)) or np.linalg.norm(d) == 0:
        raise ProblemError("--capability", f"expected three numbers DX,DY,DZ, not all zero; got {text!r}")
    return d / np.linalg.norm(d)


def _check_viz(option: str) -> None:
    """Fail early, as bad input, when the viewer's optional packages are missing."""
    import importlib.util

    for mod in ("meshcat", "umsgpack"):
        if importlib.util.find_spec(mod) is None:
            raise ProblemError(option, 'needs the viz extra: pip install "graspopt[viz]"')


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``graspopt`` command."""
    logging.basicConfig(level=logging.WARNING, format="graspopt: %(levelname)s: %(message)s")
    try:
        return _run(argv)
    except _UsageError as exc:
        print(f"graspopt: error: {exc}", file=sys.stderr)
        return 2
    except (ProblemError, GripperError) as exc:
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


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
