"""``solve_many``: many problems on worker processes or a Ray cluster, records as they finish."""

from __future__ import annotations

import logging
import sys
import time
import weakref
from collections.abc import Generator, Iterable, Iterator, Sequence
from pathlib import Path
from types import TracebackType
from typing import Any, Protocol

from ..errors import ProblemError
from .outputs import OutputLock, check_output
from .records import Record, RecordsFile
from .spec import BatchItem, BatchSpec, derive_seed, items_from
from .summary import BatchSummary

__all__ = ["ENGINES", "BatchRun", "Engine", "make_engine", "solve_many"]

log = logging.getLogger(__name__)

ENGINES = ("local", "ray")


class Engine(Protocol):
    """What runs a batch's problems (:class:`~graspopt.batch.local.LocalEngine`, ``ray_engine.RayEngine``)."""

    name: str

    def describe(self) -> str:
        """A short description for the summary."""
        ...

    def run(self, items: Sequence[BatchItem]) -> Iterator[Record]:
        """Solve ``items``, yielding exactly one record per item as they finish."""
        ...


def make_engine(engine: str, workers: int | None, timeout_s: float | None, address: str | None) -> Engine:
    """The engine named ``engine`` (``local`` or ``ray``).

    Raises:
        ProblemError: an unknown engine, bad worker count or timeout, an address without Ray, Ray not installed.
    """
    if engine not in ENGINES:
        raise ProblemError(
            "engine", f"unknown engine {engine!r}; allowed: {', '.join(ENGINES)}", value=engine, allowed=ENGINES
        )
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise ProblemError("workers", f"expected an integer >= 1, got {workers!r}", value=workers)
    if timeout_s is not None and not timeout_s > 0:
        raise ProblemError("timeout", f"expected a time > 0 in [s], got {timeout_s!r}", value=timeout_s)
    if engine == "local":
        if address is not None:
            raise ProblemError("address", "an address is for the ray engine (engine = 'ray')", value=address)
        from .local import LocalEngine

        return LocalEngine(workers, timeout_s)
    from .ray_engine import RayEngine

    return RayEngine(workers, timeout_s, address)


def solve_many(
    problems: BatchSpec | Iterable[Any],
    *,
    workers: int | None = None,
    engine: str = "local",
    address: str | None = None,
    timeout_s: float | None = None,
    seed: int | None = 0,
    out: str | Path | None = None,
    retry_failed: bool = False,
    quiet: bool = True,
) -> BatchRun:
    """Solve many problems; iterate over the result for their records as they finish.

    Args:
        problems: a :class:`~graspopt.batch.spec.BatchSpec` (:func:`~graspopt.batch.load_spec`),
            or an iterable of problems, ``(id, problem)`` pairs or batch items.
        workers: worker processes (Ray: actors); default one per CPU.
        engine: ``local`` (processes on this machine) or ``ray``.
        address: the Ray cluster to join (None: start a local one, unless Ray is already initialised).
        timeout_s: per-problem timeout in [s]; a problem past it is recorded ``failed`` (``timeout``).
        seed: the batch seed: every problem is solved with ``derive_seed(seed, id)``
            (None: with its own seed).
        out: a records file (JSON Lines): finished ids in it are skipped, new
            records are appended as they finish. It is checked writable and
            locked (:class:`~graspopt.batch.outputs.OutputLock`) here, before
            any worker starts; the lock is held until the run ends or is closed.
        retry_failed: solve the ``failed`` records of ``out`` again.
        quiet: no progress bar (the bar needs tqdm).

    Returns:
        A :class:`BatchRun`: an iterator of :class:`~graspopt.batch.records.Record`
        in the order they finish, with the run's :class:`~graspopt.batch.summary.BatchSummary`.

    Raises:
        ProblemError: bad arguments, duplicate ids, or ``out`` written with another batch seed.
        OutputError: ``out`` cannot be written (:class:`~graspopt.batch.outputs.OutputError`,
            field ``out``, with the ``path``).
        OutputLocked: another live process is writing ``out`` (its ``pid`` and ``host``).
    """
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int) or seed < 0):
        raise ProblemError("seed", f"expected an integer >= 0 or None, got {seed!r}", value=seed)
    items = items_from(problems)
    runner = make_engine(engine, workers, timeout_s, address)
    if out is None:
        return BatchRun([i.seeded(seed) for i in items], runner, None, len(items), quiet)
    lock = OutputLock(check_output(out, "out"), "out").acquire()
    try:
        records = RecordsFile(out)
        done = records.load(retry_failed)
        if seed is not None:
            _check_seeds(done, {i.id for i in items}, seed, out)
    except BaseException:
        lock.release()
        raise
    todo = [i.seeded(seed) for i in items if i.id not in done]
    return BatchRun(todo, runner, records, len(items), quiet, lock)


def _check_seeds(done: dict[str, Record], ids: set[str], seed: int, out: Any) -> None:
    """Refuse to resume a records file written with another batch seed (it would mix seeds)."""
    for rec in done.values():
        if rec.id in ids and rec.result is not None:
            used, expected = rec.result["problem"]["solve"]["seed"], derive_seed(seed, rec.id)
            if used != expected:
                raise ProblemError(
                    "seed",
                    f"{out} was written with another batch seed (record {rec.id!r} used seed {used}, "
                    f"batch seed {seed} gives {expected}); pass the same seed or another records file",
                    value=seed,
                )


class BatchRun:
    """A batch being solved: an iterator of records, with a summary.

    The engine starts on the first ``next``; closing the iterator (``close``, a
    ``break`` in a ``with`` block, Ctrl-C) stops the workers and keeps every
    record written so far. The records file's lock is released when the run
    ends, fails or is closed (or the run is garbage collected unstarted).
    """

    def __init__(
        self,
        todo: list[BatchItem],
        engine: Engine,
        records: RecordsFile | None,
        problems: int,
        quiet: bool,
        lock: OutputLock | None = None,
    ) -> None:
        self.todo = todo
        self.engine = engine
        self.records = records
        self.quiet = quiet
        self.lock = lock
        self.summary = BatchSummary(engine=engine.describe(), problems=problems, resumed=problems - len(todo))
        self._gen = self._run()
        if lock is not None:
            weakref.finalize(self, lock.release)

    def __iter__(self) -> BatchRun:
        return self

    def __next__(self) -> Record:
        return next(self._gen)

    def __enter__(self) -> BatchRun:
        return self

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None) -> None:
        self.close()

    def close(self) -> None:
        """Stop the workers and release the records file; what finished is kept."""
        try:
            self._gen.close()
        finally:
            if self.lock is not None:
                self.lock.release()

    def run(self) -> BatchSummary:
        """Solve the whole batch (records go to the records file, if any); the summary."""
        for _ in self:
            pass
        return self.summary

    def _run(self) -> Generator[Record, None, None]:
        t0 = time.perf_counter()
        bar = _progress(len(self.todo), self.quiet)
        bad = [i for i in self.todo if i.problem is None]
        good = [i for i in self.todo if i.problem is not None]
        try:
            for item in bad:
                rec = Record.failed(item.id, "bad_problem", item.error)
                if self._emit(rec, bar):
                    yield rec
            if good:
                for rec in self.engine.run(good):
                    if self._emit(rec, bar):
                        yield rec
        finally:
            self.summary.wall_s = time.perf_counter() - t0
            self.summary.interrupted = self.summary.solved < len(self.todo)
            if bar is not None:
                bar.close()
            try:
                if self.records is not None:
                    self.records.close()
            finally:
                if self.lock is not None:
                    self.lock.release()

    def _emit(self, rec: Record, bar: Any) -> bool:
        """Write and count a record; False for a second record of an id (dropped: no id is written twice)."""
        if self.records is not None and not self.records.append(rec):
            return False
        self.summary.add(rec)
        if bar is not None:
            s = self.summary.statuses
            bar.set_postfix(ok=s["success"], failed=s["failed"], refresh=False)
            bar.update(1)
        return True


def _progress(total: int, quiet: bool) -> Any:
    """A tqdm progress bar on stderr (rate and ETA), or None when quiet or tqdm is missing."""
    if quiet or total == 0:
        return None
    try:
        from tqdm import tqdm
    except ImportError:
        log.info("no progress bar: pip install tqdm")
        return None
    return tqdm(total=total, unit="problem", desc="graspopt batch", file=sys.stderr, dynamic_ncols=True, smoothing=0.05)
