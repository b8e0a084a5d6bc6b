"""The closing table of a batch: statuses, verified grasps per second, time per stage."""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

from .records import Record

__all__ = ["BatchSummary"]

_STATUSES = ("success", "unreachable", "infeasible", "failed")
_STAGES = (("stage 1", "stage1_s"), ("stage 2", "stage2_s"), ("build", "build_s"), ("total", "total_s"))
_KEYS = tuple(key for _, key in _STAGES)


@dataclass
class BatchSummary:
    """Counts and times of the records a run produced.

    Attributes:
        engine: how the batch ran (``2 local worker(s)``).
        problems: problems in the batch.
        resumed: problems already finished in the records file (not solved again).
        statuses: records by status.
        reasons: ``failed`` records by reason code.
        stage_s: summed wall times per stage key (``stage1_s``, ...) in [s].
        wall_s: wall time of the run in [s].
        interrupted: the run was stopped before the end.
        simulated: records with a simulation (``[solve] simulate``, ``graspopt batch --simulate``).
        held: of those, the grasps that held.
    """

    engine: str = ""
    problems: int = 0
    resumed: int = 0
    statuses: Counter[str] = field(default_factory=Counter)
    reasons: Counter[str] = field(default_factory=Counter)
    stage_s: dict[str, float] = field(default_factory=lambda: dict.fromkeys(_KEYS, 0.0))
    wall_s: float = 0.0
    interrupted: bool = False
    simulated: int = 0
    held: int = 0

    def add(self, record: Record) -> None:
        """Count one new record."""
        self.statuses[record.status] += 1
        if record.status == "failed":
            self.reasons[record.reason_code or "?"] += 1
        for _, key in _STAGES:
            self.stage_s[key] += float(record.timing.get(key, 0.0))
        sim = (record.result or {}).get("simulation")
        if sim is not None:
            self.simulated += 1
            self.held += bool(sim["held"])

    @property
    def solved(self) -> int:
        """Records this run produced."""
        return sum(self.statuses.values())

    @property
    def grasps_per_s(self) -> float:
        """Verified grasps (``success`` records) of this run per second of its wall time."""
        return self.statuses["success"] / self.wall_s if self.wall_s > 0 else 0.0

    def table(self) -> str:
        """The closing table."""
        head = f"batch: {self.solved} of {self.problems} problem(s) solved in {self.wall_s:.1f} s on {self.engine}"
        head += f", {self.resumed} already in the records file" if self.resumed else ""
        head += " (interrupted: the rest resumes on the next run)" if self.interrupted else ""
        lines = [head]
        for status in _STATUSES:
            line = f"  {status:<12}{self.statuses[status]:>8}"
            if status == "failed" and self.reasons:
                line += "  (" + ", ".join(f"{code} {n}" for code, n in sorted(self.reasons.items())) + ")"
            lines.append(line)
        lines.append(f"verified grasps per second: {self.grasps_per_s:.2f}")
        if self.simulated:
            rate = 100.0 * self.held / self.simulated
            lines.append(f"held in simulation (task): {self.held} of {self.simulated} ({rate:.0f} %)")
        if self.solved:
            per = ", ".join(f"{name} {1e3 * self.stage_s[key] / self.solved:.1f}" for name, key in _STAGES)
            lines.append(f"mean time per problem [ms]: {per}")
        return "\n".join(lines)
