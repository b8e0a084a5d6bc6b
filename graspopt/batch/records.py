"""The batch's output: one JSON line per problem, resumable; a flat Parquet table for analysis.

A record is one line ``{"id", "status", "reason_code", "message", "result",
"timing"}``: ``result`` is the problem's whole result file (INTERFACE.md), or
null when there is none (a problem that could not be read, a worker lost, a
timeout). Lines are appended as problems finish, each in one write and flushed,
so a crash can tear at most the last line; :meth:`RecordsFile.load` detects it
and drops it (its problem is solved again), and keeps the first record of an id.
"""

from __future__ import annotations

import json
import logging
import os
import time
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..errors import ProblemError, ResultError
from ..results.grasp import STATUSES, GraspResult
from .outputs import OutputError, check_output

__all__ = ["BATCH_REASON_CODES", "FLAT_FIELDS", "Record", "RecordsFile", "flat_fields", "read_records", "write_parquet"]

log = logging.getLogger(__name__)

#: the reason codes of ``failed`` records that the batch itself writes (besides :data:`REASON_CODES`)
BATCH_REASON_CODES: dict[str, str] = {
    "bad_problem": "the problem could not be read, or its gripper not loaded",
    "timeout": "the problem ran longer than the batch's timeout",
    "worker_lost": "the problem killed the worker solving it twice",
    "error": "an unexpected exception while solving the problem",
}

_RECORD_KEYS = ("id", "status", "reason_code", "message", "result", "timing")


@dataclass
class Record:
    """The outcome of one problem of a batch.

    Attributes:
        id: the problem's id.
        status: ``success``, ``infeasible``, ``unreachable`` or ``failed``.
        reason_code: for any status but success, a key of
            :data:`graspopt.results.grasp.REASON_CODES` or :data:`BATCH_REASON_CODES`.
        message: why (the result's message, or the batch's reason).
        result: the result file as a mapping (``GraspResult.to_dict``), or None.
        timing: wall times in [s]: the result's ``total_s``, ``stage1_s``,
            ``stage2_s``, ``build_s`` and the worker's ``wall_s``.
    """

    id: str
    status: str
    reason_code: str = ""
    message: str = ""
    result: dict[str, Any] | None = None
    timing: dict[str, float] = field(default_factory=dict)

    @classmethod
    def failed(cls, item_id: str, reason_code: str, message: str, wall_s: float = 0.0) -> Record:
        """A ``failed`` record without a result (the batch's own reasons)."""
        return cls(item_id, "failed", reason_code, message, None, {"wall_s": wall_s})

    @classmethod
    def of(cls, item_id: str, result: GraspResult, wall_s: float) -> Record:
        """The record of a solved problem."""
        timing = {**result.timing.to_dict(), "wall_s": wall_s}
        return cls(item_id, result.status, result.reason_code, result.message, result.to_dict(), timing)

    @property
    def found(self) -> bool:
        """True for ``success`` (a grasp that passed the independent checks)."""
        return self.status == "success"

    def grasp(self) -> GraspResult | None:
        """The result read back (:meth:`GraspResult.from_json`), or None."""
        return GraspResult.from_json(self.result) if self.result is not None else None

    def to_dict(self) -> dict[str, Any]:
        return {
            "id": self.id,
            "status": self.status,
            "reason_code": self.reason_code,
            "message": self.message,
            "result": self.result,
            "timing": self.timing,
        }

    def to_line(self) -> str:
        """The record's JSON line (without the newline)."""
        return json.dumps(self.to_dict(), separators=(",", ":"), allow_nan=False)

    @classmethod
    def from_dict(cls, data: Any) -> Record:
        """A record from its parsed line.

        Raises:
            ResultError: not a record.
        """
        if not isinstance(data, dict) or any(k not in data for k in _RECORD_KEYS):
            raise ResultError(f"not a batch record (keys {', '.join(_RECORD_KEYS)} expected)")
        if not isinstance(data["id"], str) or data["status"] not in STATUSES:
            raise ResultError(f"not a batch record: id {data['id']!r}, status {data['status']!r}")
        result = data["result"]
        if result is not None and not isinstance(result, dict):
            raise ResultError(f"record {data['id']!r}: result is neither a mapping nor null")
        return cls(data["id"], data["status"], data["reason_code"], data["message"], result, dict(data["timing"] or {}))


def read_records(path: str | Path) -> list[Record]:
    """Every complete record of a records file, in file order (a torn or bad line is skipped).

    Raises:
        ResultError: the file cannot be read.
    """
    try:
        raw = Path(path).read_bytes()
    except OSError as exc:
        raise ResultError(f"cannot read records file {str(path)!r}: {exc}", path=str(path)) from None
    return [rec for rec, _ in _scan(raw)[0]]


def _scan(raw: bytes) -> tuple[list[tuple[Record, bytes]], int, bool]:
    """Parse a records file: the good records with their lines, how many lines were bad, whether the tail is torn."""
    lines = raw.split(b"\n")
    tail = lines.pop()  # what follows the last newline: b"" unless the last write was torn
    good, bad = [], 0
    for line in lines:
        try:
            good.append((Record.from_dict(json.loads(line)), line))
        except (ValueError, UnicodeDecodeError, ResultError):
            bad += 1
    return good, bad, bool(tail)


class RecordsFile:
    """A records file opened to resume and append.

    Its one writer is the batch that holds its lock
    (:class:`~graspopt.batch.outputs.OutputLock`, taken by
    :func:`~graspopt.batch.solve_many`); it appends no second record of an id.

    Args:
        path: the JSON Lines file (created if missing).
        fsync_every_s: how often appended lines are forced to disk (they are
            flushed to the OS after every line).
        field: the option named in errors (``"out"``, ``"--out"``).
    """

    def __init__(self, path: str | Path, fsync_every_s: float = 2.0, field: str = "out") -> None:
        self.path = Path(path)
        self.fsync_every_s = fsync_every_s
        self.field = field
        self.repair_note = ""
        #: the ids with a record in the file (after :meth:`load`, and of every append)
        self.ids: set[str] = set()
        self._fh: Any = None
        self._last_sync = 0.0

    def load(self, retry_failed: bool = False) -> dict[str, Record]:
        """The finished records, by id; repairs the file so that it holds exactly them.

        A torn last line is cut off, bad or duplicate lines (the first record of
        an id is kept) and, with ``retry_failed``, ``failed`` records are
        removed; their problems are solved again. ``repair_note`` says what was done.

        Raises:
            OutputError: the file exists but cannot be read or repaired.
        """
        if not self.path.exists():
            return {}
        try:
            raw = self.path.read_bytes()
        except OSError as exc:
            raise OutputError(self.field, self.path, f"cannot read records file {str(self.path)!r}: {exc}") from None
        parsed, bad, torn = _scan(raw)
        keep: dict[str, Record] = {}
        lines: list[bytes] = []
        dropped = {"duplicate": 0, "failed": 0}
        for rec, line in parsed:
            if rec.id in keep:
                dropped["duplicate"] += 1
            elif retry_failed and rec.status == "failed":
                dropped["failed"] += 1
            else:
                keep[rec.id] = rec
                lines.append(line)
        notes = [f"{n} {what} line(s) removed" for what, n in (("bad", bad), *dropped.items()) if n]
        notes += ["a torn last line cut off"] if torn else []
        if notes:
            self._rewrite(lines, raw, only_torn=not (bad or any(dropped.values())))
            self.repair_note = f"{self.path}: " + ", ".join(notes)
            log.warning("%s", self.repair_note)
        self.ids = set(keep)
        return keep

    def _rewrite(self, lines: list[bytes], raw: bytes, only_torn: bool) -> None:
        """Cut a torn tail in place, or write the kept lines to a new file and rename it over the old one."""
        try:
            if only_torn:
                with self.path.open("r+b") as fh:
                    fh.truncate(raw.rfind(b"\n") + 1)
                return
            tmp = self.path.with_name(self.path.name + ".tmp")
            tmp.write_bytes(b"".join(line + b"\n" for line in lines))
            os.replace(tmp, self.path)
        except OSError as exc:
            raise OutputError(self.field, self.path, f"cannot repair records file {str(self.path)!r}: {exc}") from None

    def append(self, record: Record) -> bool:
        """Append one record (one write of a whole line, flushed); False (nothing written) for an id it has.

        Raises:
            OutputError: the file cannot be written.
        """
        if record.id in self.ids:
            log.error("%s: a second record of %s not written (the first is kept)", self.path, record.id)
            return False
        if self._fh is None:
            try:
                self._fh = self.path.open("ab")
            except OSError as exc:
                reason = f"cannot write records file {str(self.path)!r}: {exc}"
                raise OutputError(self.field, self.path, reason) from None
        self._fh.write((record.to_line() + "\n").encode())
        self.ids.add(record.id)
        self._fh.flush()
        now = time.monotonic()
        if now - self._last_sync >= self.fsync_every_s:
            os.fsync(self._fh.fileno())
            self._last_sync = now
        return True

    def close(self) -> None:
        """Force what was appended to disk and close."""
        if self._fh is not None:
            self._fh.flush()
            os.fsync(self._fh.fileno())
            self._fh.close()
            self._fh = None


#: the flat fields of a record, name -> type (``string``, ``float64``, ``int64``, ``bool``)
FLAT_FIELDS: dict[str, str] = {
    "id": "string",
    "status": "string",
    "reason_code": "string",
    "message": "string",
    "shape": "string",
    "mass_kg": "float64",
    "contact_model": "string",
    "mu": "float64",
    "gripper": "string",
    "tendon_ends": "string",
    "n_contacts": "int64",
    "seed": "int64",
    "force_x_N": "float64",
    "force_y_N": "float64",
    "force_z_N": "float64",
    "moment_x_Nm": "float64",
    "moment_y_Nm": "float64",
    "moment_z_Nm": "float64",
    "objective": "float64",
    "equilibrium_residual": "float64",
    "force_closure": "bool",
    "epsilon": "float64",
    "sigma_min": "float64",
    "n_candidates": "int64",
    "n_postures": "int64",
    "max_abs_torque_Nm": "float64",
    "max_effort_use": "float64",
    "sim_held": "bool",
    "sim_max_displacement_m": "float64",
    "total_s": "float64",
    "stage1_s": "float64",
    "stage2_s": "float64",
    "build_s": "float64",
    "wall_s": "float64",
}


def flat_fields(record: Record) -> dict[str, Any]:
    """A record's scalar fields (:data:`FLAT_FIELDS`; None where the record has no result)."""
    out: dict[str, Any] = dict.fromkeys(FLAT_FIELDS)
    out.update(id=record.id, status=record.status, reason_code=record.reason_code, message=record.message)
    out.update({k: record.timing.get(k) for k in ("total_s", "stage1_s", "stage2_s", "build_s", "wall_s")})
    r = record.result
    if r is None:
        return out
    p, s1, postures = r["problem"], r["stage1"], r["postures"]
    out.update(shape=p["object"]["shape"], mass_kg=p["object"]["mass"], contact_model=p["contact"]["model"])
    hand = p["gripper"]
    out.update(mu=p["contact"]["mu"], gripper=_hand_name(hand), n_contacts=p["solve"]["contacts"])
    out.update(tendon_ends=";".join(f"{t}={e}" for t, e in sorted(hand.get("tendon_ends", {}).items())))
    out.update(seed=p["solve"]["seed"])
    out.update(zip(("force_x_N", "force_y_N", "force_z_N"), p["task"]["force"], strict=True))
    out.update(zip(("moment_x_Nm", "moment_y_Nm", "moment_z_Nm"), p["task"]["moment"], strict=True))
    out.update({k: s1[k] for k in ("objective", "equilibrium_residual", "force_closure", "epsilon", "sigma_min")})
    out.update(n_candidates=len(s1["candidates"]), n_postures=len(postures))
    if postures:
        out.update(max_abs_torque_Nm=postures[0]["max_abs_torque"], max_effort_use=postures[0]["max_effort_use"])
    if sim := r.get("simulation"):
        out.update(sim_held=sim["held"], sim_max_displacement_m=max(t["max_displacement"] for t in sim["trials"]))
    return out


def _hand_name(hand: dict[str, Any]) -> str:
    """A record's hand: its preset, else its URDF's or MJCF's file name without the suffix."""
    return str(hand.get("preset") or Path(hand.get("urdf") or hand.get("mjcf") or "").stem)


def write_parquet(records: Iterable[Record], path: str | Path) -> int:
    """Write the records' flat fields as a Parquet table; returns the number of rows.

    Raises:
        ProblemError: pyarrow is not installed.
        OutputError: ``path`` cannot be written.
    """
    check_output(path, "parquet")
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        raise ProblemError("--parquet", 'needs pyarrow: pip install pyarrow (or "graspopt[parquet]")') from None
    types = {"string": pa.string(), "float64": pa.float64(), "int64": pa.int64(), "bool": pa.bool_()}
    schema = pa.schema([(name, types[kind]) for name, kind in FLAT_FIELDS.items()])
    rows = [flat_fields(r) for r in records]
    pq.write_table(pa.Table.from_pylist(rows, schema=schema), str(path))
    return len(rows)
