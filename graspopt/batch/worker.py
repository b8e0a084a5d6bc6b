"""What one batch worker does, whatever the engine: keep one solver, turn problems into records.

A worker builds one :class:`~graspopt.pipeline.GraspSolver` and keeps it for
every problem it gets, so the CasADi problems are built once per worker. No
warm start passes from one problem to the next: a record depends on its
problem (and its derived seed) only.
"""

from __future__ import annotations

import logging
import os
import signal
import time
from typing import TYPE_CHECKING

from ..errors import GraspoptError, GripperError, ProblemError
from .records import Record
from .spec import BatchItem

if TYPE_CHECKING:
    from ..pipeline import GraspSolver

__all__ = ["CRASH_HOOK_ENV", "WORKER_ENV", "ProblemRunner", "configure_worker"]

log = logging.getLogger(__name__)

#: one BLAS/OpenMP thread per worker: the workers are the parallelism
WORKER_ENV: dict[str, str] = {
    "OMP_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
    "VECLIB_MAXIMUM_THREADS": "1",
    "NUMEXPR_NUM_THREADS": "1",
}

#: test hook: ``ID[:N],...`` makes a worker kill itself (SIGKILL) on attempts 1..N of problem ID (no N: every attempt)
CRASH_HOOK_ENV = "GRASPOPT_BATCH_TEST_CRASH"


def configure_worker(timeout_s: float | None) -> None:
    """Set up a worker process before it builds any solver.

    One BLAS thread (the engines also start the process with :data:`WORKER_ENV`,
    before numpy loads); with a timeout, IPOPT's own wall-time limit
    (``max_wall_time``, per IPOPT call) on every solver the worker builds.
    """
    os.environ.update(WORKER_ENV)
    if timeout_s is not None:
        from ..multistart import IPOPT_DEFAULTS  # the defaults every IpoptSolver of this process starts from

        IPOPT_DEFAULTS["ipopt.max_wall_time"] = float(timeout_s)


def _crash_hook(item_id: str, attempt: int) -> None:
    """The test hook of :data:`CRASH_HOOK_ENV`: die as a segfaulting solver would."""
    spec = os.environ.get(CRASH_HOOK_ENV, "")
    for entry in filter(None, spec.split(",")):
        name, _, times = entry.partition(":")
        if name == item_id and (not times or attempt <= int(times)):
            os.kill(os.getpid(), signal.SIGKILL)


class ProblemRunner:
    """One worker's solver, kept for every problem the worker gets.

    Args:
        timeout_s: a problem that takes longer is recorded ``failed``
            (``timeout``) even when it returns.
    """

    def __init__(self, timeout_s: float | None = None) -> None:
        from ..pipeline import GraspSolver

        self.timeout_s = timeout_s
        self.solver: GraspSolver = GraspSolver()

    def run(self, item: BatchItem, attempt: int = 1) -> Record:
        """Solve one item; every outcome, an exception included, is a record."""
        _crash_hook(item.id, attempt)
        if item.problem is None:
            return Record.failed(item.id, "bad_problem", item.error or "the problem could not be read")
        t0 = time.perf_counter()
        try:
            result = self.solver.solve(item.problem)
        except (ProblemError, GripperError) as exc:
            return Record.failed(item.id, "bad_problem", str(exc), time.perf_counter() - t0)
        except Exception as exc:  # a worker never dies of one problem: the exception is its record
            log.debug("problem %s raised", item.id, exc_info=True)
            kind = "" if isinstance(exc, GraspoptError) else f"{type(exc).__name__}: "
            return Record.failed(item.id, "error", f"{kind}{exc}", time.perf_counter() - t0)
        wall_s = time.perf_counter() - t0
        if self.timeout_s is not None and wall_s > self.timeout_s:
            return Record.failed(item.id, "timeout", f"took {wall_s:.3g} s (timeout {self.timeout_s:g} s)", wall_s)
        return Record.of(item.id, result, wall_s)
