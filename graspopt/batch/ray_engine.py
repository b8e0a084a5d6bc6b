"""The same batch on Ray: one actor per worker, each holding its solver (``pip install "graspopt[cluster]"``).

``address`` joins an existing cluster (``ray://host:10001``, ``auto``); None
starts a local one unless Ray is already initialised in this process (a
cluster this engine starts, it shuts down). The actors run with one BLAS
thread. As on the local engine, an actor that dies is replaced and its problem
goes to another actor; a problem that killed two actors, or ran past the
timeout, is recorded ``failed``. Every node needs graspopt installed, and a
problem's URDF (unless bundled) at the same path.
"""

from __future__ import annotations

import logging
import os
import time
from collections import Counter, deque
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Any

from ..errors import ProblemError, SolverError
from .records import Record
from .spec import BatchItem
from .worker import WORKER_ENV, ProblemRunner, configure_worker

__all__ = ["RayEngine", "ray_available"]

log = logging.getLogger(__name__)


def ray_available() -> bool:
    """True when Ray can be imported."""
    import importlib.util

    return importlib.util.find_spec("ray") is not None


def _import_ray() -> Any:
    try:
        import ray
    except ImportError:
        raise ProblemError("engine", 'the ray engine needs Ray: pip install "graspopt[cluster]"', value="ray") from None
    return ray


class _Actor:
    """The body of a Ray actor: one runner kept for every problem it gets."""

    def __init__(self, timeout_s: float | None) -> None:
        configure_worker(timeout_s)
        self.runner = ProblemRunner(timeout_s)

    def ready(self) -> int:
        """The actor's process id, once its solver is built."""
        return os.getpid()

    def run(self, item: BatchItem, attempt: int) -> Record:
        return self.runner.run(item, attempt)


@dataclass
class _Task:
    actor: int
    item: BatchItem
    attempt: int
    started: float


class RayEngine:
    """Ray actors, one per worker.

    Args:
        workers: number of actors (default: the cluster's CPUs).
        timeout_s: per-problem timeout in [s] (None: none).
        address: the cluster to join (None: a local one).
        grace_s: how long past the timeout an actor may run before it is killed.
        max_kills: a problem that has killed this many actors is recorded ``failed``.
    """

    name = "ray"

    def __init__(
        self,
        workers: int | None = None,
        timeout_s: float | None = None,
        address: str | None = None,
        grace_s: float | None = None,
        max_kills: int = 2,
    ) -> None:
        _import_ray()
        self.workers = workers
        self.timeout_s = timeout_s
        self.address = address
        self.grace_s = grace_s if grace_s is not None else 1.0 + 0.2 * (timeout_s or 0.0)
        self.max_kills = max_kills

    def describe(self) -> str:
        """A short description for the summary."""
        actors = f"{self.workers} Ray actor(s)" if self.workers else "Ray actors (one per CPU)"
        return f"{actors} at {self.address}" if self.address else actors

    def run(self, items: Sequence[BatchItem]) -> Iterator[Record]:
        """Solve ``items`` on actors; yield their records as they finish (one per item)."""
        ray = _import_ray()
        started = not ray.is_initialized()
        if started:
            ray.init(address=self.address, include_dashboard=False, log_to_driver=False)
        n = self.workers or max(1, int(ray.cluster_resources().get("CPU", 1)))
        actor_cls = ray.remote(_Actor).options(num_cpus=1, max_restarts=0, runtime_env={"env_vars": dict(WORKER_ENV)})
        loop = _RayLoop(self, ray, actor_cls, items, n)
        try:
            yield from loop.loop()
        finally:
            loop.shutdown()
            if started:
                ray.shutdown()


class _RayLoop:
    """Assign problems to ready idle actors, collect, replace dead or overrunning actors."""

    def __init__(self, engine: RayEngine, ray: Any, actor_cls: Any, items: Sequence[BatchItem], n: int) -> None:
        self.engine, self.ray, self.actor_cls = engine, ray, actor_cls
        self.queue: deque[tuple[BatchItem, int]] = deque((item, 1) for item in items)
        self.actors: dict[int, Any] = {}
        self.starting: dict[Any, int] = {}  # ready() ref -> actor, until the actor has built its solver
        self.ready: set[int] = set()
        self.tasks: dict[Any, _Task] = {}  # run() ref -> task
        self.kills: Counter[str] = Counter()
        self.n = min(n, len(self.queue))
        self.spawned = 0
        self.startup_failures = 0

    def loop(self) -> Iterator[Record]:
        for _ in range(self.n):
            self._new_actor()
        while self.queue or self.tasks:
            self._assign()
            refs = [*self.tasks, *self.starting]
            done, _ = self.ray.wait(refs, num_returns=1, timeout=self._wait_s())
            for ref in done:
                if ref in self.starting:
                    self._started(ref)
                else:
                    yield from self._collect(ref)
            yield from self._overrun()

    def _new_actor(self) -> None:
        k, self.spawned = self.spawned, self.spawned + 1
        self.actors[k] = self.actor_cls.remote(self.engine.timeout_s)
        self.starting[self.actors[k].ready.remote()] = k

    def _started(self, ref: Any) -> None:
        k = self.starting.pop(ref)
        try:
            self.ray.get(ref)
        except self.ray.exceptions.RayError as exc:
            self.ray.kill(self.actors.pop(k), no_restart=True)
            self.startup_failures += 1
            if self.startup_failures > 2 * self.n + 2:
                raise SolverError(f"batch actors die as they start: {exc}", solver="ray") from None
            self._new_actor()
            return
        self.ready.add(k)

    def _assign(self) -> None:
        busy = {t.actor for t in self.tasks.values()}
        for k in sorted(self.ready - busy):
            if not self.queue:
                return
            item, attempt = self.queue.popleft()
            self.tasks[self.actors[k].run.remote(item, attempt)] = _Task(k, item, attempt, time.monotonic())

    def _wait_s(self) -> float:
        t = self.engine.timeout_s
        if t is None or not self.tasks:
            return 1.0
        first = min(task.started for task in self.tasks.values())
        return min(1.0, max(0.01, first + t + self.engine.grace_s - time.monotonic()))

    def _collect(self, ref: Any) -> list[Record]:
        task = self.tasks.pop(ref)
        try:
            return [self.ray.get(ref)]
        except (self.ray.exceptions.RayActorError, self.ray.exceptions.WorkerCrashedError) as exc:
            return self._lost(task, f"{type(exc).__name__}")

    def _retire(self, k: int) -> None:
        """Kill actor ``k`` and start another."""
        self.ray.kill(self.actors.pop(k), no_restart=True)
        self.ready.discard(k)
        self._new_actor()

    def _lost(self, task: _Task, why: str) -> list[Record]:
        """An actor died: replace it; requeue its problem, or record it failed after ``max_kills``."""
        self._retire(task.actor)
        self.kills[task.item.id] += 1
        n = self.kills[task.item.id]
        log.warning("the actor solving %s died (%s)", task.item.id, why)
        if n >= self.engine.max_kills:
            return [Record.failed(task.item.id, "worker_lost", f"the problem killed {n} workers (the last: {why})")]
        self.queue.appendleft((task.item, task.attempt + 1))
        return []

    def _overrun(self) -> list[Record]:
        t = self.engine.timeout_s
        if t is None:
            return []
        out, now = [], time.monotonic()
        for ref, task in list(self.tasks.items()):
            elapsed = now - task.started
            if elapsed > t + self.engine.grace_s:
                del self.tasks[ref]
                self._retire(task.actor)
                why = f"still running after {elapsed:.3g} s (timeout {t:g} s): stopped"
                out.append(Record.failed(task.item.id, "timeout", why, elapsed))
        return out

    def shutdown(self) -> None:
        for actor in self.actors.values():
            self.ray.kill(actor, no_restart=True)
        self.actors.clear()
        self.tasks.clear()
        self.starting.clear()
