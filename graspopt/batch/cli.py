"""``graspopt batch SPEC --out results.jsonl``: the command (registered by :mod:`graspopt.cli`).

Exit status: 0 the batch ran to its end (every problem has a record, whatever
its status), 2 bad input (the spec or an option; nothing solved), 1 an
internal failure, 130 interrupted (Ctrl-C; the finished records are kept and a
rerun resumes).
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import os
import sys
from pathlib import Path
from typing import Any

from ..errors import ProblemError
from .api import ENGINES, BatchRun, solve_many
from .outputs import OutputError, check_output
from .records import read_records, write_parquet
from .spec import BatchItem, BatchSpec, load_spec

__all__ = ["add_batch_parser", "batch_main"]


def add_batch_parser(subparsers: Any, common: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add the ``batch`` command to the ``graspopt`` parser's subparsers."""
    b = subparsers.add_parser(
        "batch", help="solve many problems: a folder, a JSON Lines file or a TOML grid", parents=[common]
    )
    b.add_argument("spec", help="a folder of problem files, a .jsonl file of problems, or a .toml grid")
    b.add_argument(
        "--out", required=True, metavar="RESULTS.jsonl", help="records file (JSON Lines); a rerun resumes it"
    )
    b.add_argument("--workers", type=int, metavar="N", help="worker processes (ray: actors); default one per CPU")
    b.add_argument("--engine", choices=ENGINES, default="local", help="local processes (default) or a Ray cluster")
    b.add_argument("--address", metavar="ADDR", help="the Ray cluster to join (default: start a local one)")
    b.add_argument("--timeout", type=float, metavar="S", help="per-problem timeout in seconds (recorded failed)")
    b.add_argument("--seed", type=int, help="batch seed: each problem's seed derives from it and its id (default 0)")
    b.add_argument("--retry-failed", action="store_true", help="solve the failed records of --out again")
    b.add_argument("--parquet", metavar="OUT.parquet", help="also write the records' flat fields (needs pyarrow)")
    b.add_argument(
        "--simulate", action="store_true", help="simulate each grasp in MuJoCo under its task (graspopt[sim])"
    )
    b.add_argument("-q", "--quiet", action="store_true", help="no progress bar and no table")
    return b


def _note(text: str) -> None:
    sys.stderr.write(f"graspopt: {text}\n")


def batch_main(args: argparse.Namespace) -> int:
    """Run ``graspopt batch``; the exit status.

    The outputs are checked writable and ``--out`` is locked before the first
    solve; the lock is released on every way out (the end, an error, Ctrl-C).

    Raises:
        ProblemError: a spec or option that cannot be used (the command line exits 2),
            :class:`~graspopt.batch.outputs.OutputError` for an output (``--out`` locked by
            another batch: :class:`~graspopt.batch.outputs.OutputLocked`).
    """
    out, parquet = _check_outputs(args)
    spec = load_spec(args.spec)
    if args.simulate:
        spec = with_simulation(spec)
    seed = spec.seed if args.seed is None else args.seed
    if seed < 0:
        raise ProblemError("--seed", f"expected an integer >= 0, got {seed}", value=seed)
    if parquet is not None and importlib.util.find_spec("pyarrow") is None:
        _note("--parquet skipped: it needs pyarrow (pip install pyarrow); the JSON Lines records are written")
        parquet = None
    try:
        run = solve_many(
            spec,
            workers=args.workers,
            engine=args.engine,
            address=args.address,
            timeout_s=args.timeout,
            seed=seed,
            out=out,
            retry_failed=args.retry_failed,
            quiet=args.quiet,
        )
        if run.records is not None and run.records.repair_note:
            _note(f"resuming: {run.records.repair_note}")
        interrupted = _run_to_end(run)
    except OutputError as exc:  # the API's ``out`` is this command's --out
        raise exc.for_field("--out") from None
    if not args.quiet:
        sys.stdout.write(run.summary.table() + "\n")
    if parquet is not None:
        n = write_parquet(read_records(out), parquet)
        if not args.quiet:
            sys.stdout.write(f"parquet: {n} row(s) in {parquet}\n")
    return 130 if interrupted else 0


def _run_to_end(run: BatchRun) -> bool:
    """Run the batch, its lock released on every way out; True when interrupted (Ctrl-C)."""
    try:
        with run:
            run.run()
    except KeyboardInterrupt:
        return True
    return False


def _check_outputs(args: argparse.Namespace) -> tuple[Path, str | None]:
    """``--out`` and ``--parquet`` checked writable, and neither the other nor the spec file.

    Raises:
        OutputError: an output that cannot be written or would overwrite an input.
    """
    out = check_output(args.out, "--out")
    real = os.path.realpath(out)
    if os.path.isfile(args.spec) and os.path.realpath(args.spec) == real:
        raise OutputError("--out", args.out, f"{args.out!r} is the spec: the records would be appended to it")
    if args.parquet is not None:
        check_output(args.parquet, "--parquet")
        if os.path.realpath(args.parquet) == real:
            raise OutputError("--parquet", args.parquet, f"{args.parquet!r} is the --out file: it would overwrite it")
    return out, args.parquet


def with_simulation(spec: BatchSpec) -> BatchSpec:
    """The spec with ``[solve] simulate = true`` for every problem that could be read.

    Raises:
        ProblemError: MuJoCo is not installed.
    """
    if importlib.util.find_spec("mujoco") is None:
        raise ProblemError("--simulate", "simulation needs MuJoCo: pip install 'graspopt[sim]'")

    def simulated(item: BatchItem) -> BatchItem:
        if item.problem is None:
            return item
        solve = dataclasses.replace(item.problem.solve, simulate=True)
        return dataclasses.replace(item, problem=dataclasses.replace(item.problem, solve=solve))

    items = tuple(simulated(item) for item in spec.items)
    return dataclasses.replace(spec, items=items)
