"""Many grasps: batches of problems on local worker processes or a Ray cluster (docs/BATCH.md).

* :func:`load_spec` reads a batch: a folder of problem files, a JSON Lines file
  or a TOML grid (objects x tasks x hands x seeds), every problem with a stable id;
* :func:`solve_many` solves it, yielding :class:`Record` objects as they finish,
  appending them to a resumable JSON Lines file, checked writable first and
  locked for the run (:class:`OutputLock`: one writer per records file);
* :class:`LocalEngine` (default) supervises worker processes on this machine;
  :class:`~graspopt.batch.ray_engine.RayEngine` runs the same on Ray actors.

This layer sits above :mod:`graspopt.pipeline`; only the command line imports it.
"""

from .api import ENGINES, BatchRun, solve_many
from .local import LocalEngine, default_workers
from .outputs import OutputError, OutputLock, OutputLocked, check_output
from .records import BATCH_REASON_CODES, FLAT_FIELDS, Record, RecordsFile, flat_fields, read_records, write_parquet
from .spec import BatchItem, BatchSpec, canonical_id, derive_seed, items_from, load_spec
from .summary import BatchSummary

__all__ = [
    "BATCH_REASON_CODES",
    "ENGINES",
    "FLAT_FIELDS",
    "BatchItem",
    "BatchRun",
    "BatchSpec",
    "BatchSummary",
    "LocalEngine",
    "OutputError",
    "OutputLock",
    "OutputLocked",
    "Record",
    "RecordsFile",
    "canonical_id",
    "check_output",
    "default_workers",
    "derive_seed",
    "flat_fields",
    "items_from",
    "load_spec",
    "read_records",
    "solve_many",
    "write_parquet",
]
