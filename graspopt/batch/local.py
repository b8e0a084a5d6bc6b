"""The default engine: worker processes on this machine, under a supervisor that survives them.

Each worker is a ``spawn``-ed process started with one BLAS thread; it keeps
one :class:`~graspopt.batch.worker.ProblemRunner` (one GraspSolver) for every
problem it gets, one problem at a time over its own pipe, so the supervisor
always knows which problem a worker holds. A worker that dies (SIGKILL, a
segfault, the OOM killer) is replaced and its problem goes back to the front
of the queue for the next free worker; a problem that has killed two workers
is recorded ``failed`` (``worker_lost``). A problem still running after the
timeout and a grace period is stopped by killing its worker (``timeout``).
Unlike a bare ``ProcessPoolExecutor``, whose pool breaks for good when one
worker dies, nothing here stops the batch but the end of the queue or the caller.
"""

from __future__ import annotations

import logging
import multiprocessing as mp
import os
import pickle
import signal
import time
from collections import Counter, deque
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from multiprocessing.connection import Connection, wait
from multiprocessing.process import BaseProcess
from typing import Any

from ..errors import SolverError
from .records import Record
from .spec import BatchItem
from .worker import WORKER_ENV, ProblemRunner, configure_worker

__all__ = ["LocalEngine", "default_workers"]

log = logging.getLogger(__name__)


def default_workers() -> int:
    """The number of CPUs this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


@contextmanager
def _worker_environment() -> Iterator[None]:
    """:data:`WORKER_ENV` in this process's environment while a worker starts (it inherits it)."""
    saved = {k: os.environ.get(k) for k in WORKER_ENV}
    os.environ.update(WORKER_ENV)
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _worker_main(conn: Connection, timeout_s: float | None) -> None:
    """A worker process: one runner, problems in, records out, until told to stop or orphaned."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the supervisor's to handle
    configure_worker(timeout_s)
    runner = ProblemRunner(timeout_s)
    try:
        conn.send(("ready", os.getpid()))
        while True:
            msg = conn.recv()
            if msg is None:
                return
            item, attempt = msg
            conn.send(("done", runner.run(item, attempt)))
    except (EOFError, OSError):  # the supervisor is gone
        return


@dataclass
class _Slot:
    """One worker process and what it holds."""

    process: BaseProcess
    conn: Connection
    ready: bool = False
    item: BatchItem | None = None
    attempt: int = 0
    started: float = 0.0
    broken: bool = False


class LocalEngine:
    """Worker processes on this machine.

    Args:
        workers: number of worker processes (default: the CPUs this process may use).
        timeout_s: per-problem timeout in [s] (None: none).
        grace_s: how long past the timeout a worker may run before it is killed
            (default: 1 s + 20 % of the timeout), time for IPOPT's own limit to act.
        max_kills: a problem that has killed this many workers is recorded ``failed``.
    """

    name = "local"

    def __init__(
        self,
        workers: int | None = None,
        timeout_s: float | None = None,
        grace_s: float | None = None,
        max_kills: int = 2,
    ) -> None:
        self.workers = workers or default_workers()
        self.timeout_s = timeout_s
        self.grace_s = grace_s if grace_s is not None else 1.0 + 0.2 * (timeout_s or 0.0)
        self.max_kills = max_kills
        #: pids of the live workers (for tests and monitoring)
        self.pids: list[int] = []

    def describe(self) -> str:
        """A short description for the summary."""
        return f"{self.workers} local worker(s)"

    def run(self, items: Sequence[BatchItem]) -> Iterator[Record]:
        """Solve ``items``; yield their records as they finish (one per item)."""
        supervisor = _Supervisor(self, items)
        try:
            yield from supervisor.loop()
        finally:
            supervisor.shutdown()
            self.pids = []


class _Supervisor:
    """The loop of :class:`LocalEngine`: assign, wait, collect, replace the dead."""

    def __init__(self, engine: LocalEngine, items: Sequence[BatchItem]) -> None:
        self.engine = engine
        self.ctx = mp.get_context("spawn")
        self.queue: deque[tuple[BatchItem, int]] = deque((item, 1) for item in items)
        self.kills: Counter[str] = Counter()
        self.slots: dict[int, _Slot] = {}
        self.spawned = 0
        self.startup_failures = 0

    def loop(self) -> Iterator[Record]:
        while self.queue or any(s.item is not None for s in self.slots.values()):
            self._top_up()
            yield from self._assign()
            handles: list[Any] = [s.conn for s in self.slots.values()]
            handles += [s.process.sentinel for s in self.slots.values()]
            ready = set(wait(handles, timeout=self._wait_s()))
            for k in list(self.slots):
                yield from self._service(k, ready)

    def _top_up(self) -> None:
        """Start workers while there are fewer than asked for and queued problems with no free worker."""
        while len(self.slots) < self.engine.workers:
            if sum(s.item is None for s in self.slots.values()) >= len(self.queue):
                return
            parent, child = self.ctx.Pipe(duplex=True)
            process = self.ctx.Process(target=_worker_main, args=(child, self.engine.timeout_s), daemon=True)
            with _worker_environment():
                process.start()
            child.close()
            self.slots[self.spawned] = _Slot(process, parent)
            self.spawned += 1

    def _assign(self) -> list[Record]:
        """Send queued problems to idle workers; the records of problems that cannot be sent."""
        out = []
        for slot in self.slots.values():
            while slot.ready and slot.item is None and not slot.broken and self.queue:
                item, attempt = self.queue.popleft()
                try:
                    slot.conn.send((item, attempt))
                except OSError:  # died since: its loss is handled by _service
                    self.queue.appendleft((item, attempt))
                    slot.broken = True
                    continue
                except (pickle.PicklingError, TypeError, AttributeError) as exc:  # pickled before a byte is sent
                    log.debug("problem %s cannot be sent to a worker", item.id, exc_info=True)
                    why = f"the problem cannot be sent to a worker: {type(exc).__name__}: {exc}"
                    out.append(Record.failed(item.id, "error", why))
                    continue
                slot.item, slot.attempt, slot.started = item, attempt, time.monotonic()
        return out

    def _wait_s(self) -> float:
        """Until the next deadline (at most 1 s)."""
        t = self.engine.timeout_s
        busy = [s.started for s in self.slots.values() if s.item is not None]
        if t is None or not busy:
            return 1.0
        return min(1.0, max(0.01, min(busy) + t + self.engine.grace_s - time.monotonic()))

    def _service(self, k: int, ready: set[Any]) -> list[Record]:
        """Read slot ``k``'s message; replace its worker if it died or overran the timeout."""
        slot, out = self.slots[k], []
        if slot.conn in ready:
            out += self._receive(slot)
        if slot.broken or not slot.process.is_alive():
            out += self._lost(k, slot)
        elif slot.item is not None and self.engine.timeout_s is not None:
            elapsed = time.monotonic() - slot.started
            if elapsed > self.engine.timeout_s + self.engine.grace_s:
                out.append(self._timed_out(k, slot, elapsed))
        return out

    def _receive(self, slot: _Slot) -> list[Record]:
        out = []
        try:
            while not slot.broken and slot.conn.poll():
                kind, payload = slot.conn.recv()
                if kind == "ready":
                    slot.ready = True
                    self.engine.pids.append(int(payload))
                elif kind == "done":
                    slot.item = None
                    out.append(payload)
        except Exception:  # EOF or a message torn by the worker's death
            slot.broken = True
        return out

    def _lost(self, k: int, slot: _Slot) -> list[Record]:
        """A worker died: requeue its problem (or record it failed), start another worker."""
        out = self._receive(slot)
        slot.process.join(timeout=1.0)  # a closed pipe comes before the exit code
        if slot.process.is_alive():  # a pipe that broke under a live worker
            slot.process.kill()
        self._close(slot)
        code = slot.process.exitcode
        why = f"signal {signal.Signals(-code).name}" if code is not None and code < 0 else f"exit code {code}"
        if slot.item is not None:
            item = slot.item
            self.kills[item.id] += 1
            n = self.kills[item.id]
            log.warning(
                "a worker solving %s died (%s); %s",
                item.id,
                why,
                "giving up" if n >= self.engine.max_kills else "requeued",
            )
            if n >= self.engine.max_kills:
                out.append(Record.failed(item.id, "worker_lost", f"the problem killed {n} workers (the last by {why})"))
            else:
                self.queue.appendleft((item, slot.attempt + 1))
        elif not slot.ready:
            self.startup_failures += 1
            if self.startup_failures > 2 * self.engine.workers + 2:
                raise SolverError(f"batch workers die as they start ({why}); run with -v to see why", solver="batch")
        del self.slots[k]
        return out

    def _timed_out(self, k: int, slot: _Slot, elapsed_s: float) -> Record:
        assert slot.item is not None
        item = slot.item
        slot.process.kill()
        self._close(slot)
        del self.slots[k]
        t = self.engine.timeout_s
        return Record.failed(
            item.id, "timeout", f"still running after {elapsed_s:.3g} s (timeout {t:g} s): stopped", elapsed_s
        )

    def _close(self, slot: _Slot) -> None:
        slot.process.join(timeout=5.0)
        if slot.process.pid in self.engine.pids:
            self.engine.pids.remove(slot.process.pid)
        slot.conn.close()

    def shutdown(self) -> None:
        """Stop every worker: idle ones are told to, busy ones (an interrupted batch) are killed."""
        for slot in self.slots.values():
            if slot.item is None and not slot.broken:
                try:
                    slot.conn.send(None)
                except OSError:
                    pass
            else:
                slot.process.kill()
        deadline = time.monotonic() + 2.0
        for slot in self.slots.values():
            slot.process.join(timeout=max(0.0, deadline - time.monotonic()))
            if slot.process.is_alive():
                slot.process.kill()
                slot.process.join(timeout=2.0)
            slot.conn.close()
        self.slots.clear()
