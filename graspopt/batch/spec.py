"""What a batch is: problems with stable ids, read from a folder, a JSON Lines file or a TOML grid.

Every problem of a batch has an id that does not change from one run to the
next, so that a rerun finds the finished ones (see docs/BATCH.md):

* a folder of problem files: the file's stem (``box_small.toml`` -> ``box_small``);
* a JSON Lines file: the line's ``"id"``, else a hash of the canonical problem;
* a TOML grid (objects x tasks x hands x seeds): a hash of the canonical problem,
  prefixed by its shape (``sphere-3f9a0c1b2d4e5f60``).

Each problem is solved with a seed derived from the batch seed and its id
(:func:`derive_seed`), never from its place in the batch, so the records do not
depend on the engine, the number of workers or the order problems reach them.
A problem that cannot be read does not stop the batch: it is a
:class:`BatchItem` with an ``error``, recorded ``failed`` (``bad_problem``).
"""

from __future__ import annotations

import hashlib
import itertools
import json
import sys
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from ..errors import GraspoptError, ProblemError
from ..model.problem import Problem, load_problem

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = [
    "GRID_KEYS",
    "PROBLEM_SUFFIXES",
    "BatchItem",
    "BatchSpec",
    "canonical_id",
    "derive_seed",
    "items_from",
    "load_spec",
]

#: problem files a folder batch reads
PROBLEM_SUFFIXES = (".toml", ".json")
#: JSON Lines suffixes
JSONL_SUFFIXES = (".jsonl", ".ndjson")
#: the keys of a grid file: the batch seed, the axes, and the tables every problem shares
GRID_KEYS = ("seed", "seeds", "objects", "tasks", "hands", "contact", "solve")
#: seeds are drawn below this bound (what every consumer of a seed accepts)
_SEED_BOUND = 2**31


@dataclass(frozen=True)
class BatchItem:
    """One problem of a batch.

    Attributes:
        id: the stable id (what a resumed run looks up).
        problem: the problem, or None when it could not be read.
        error: why it could not be read (``""`` when it could).
        source: where it came from (a file, a line, a grid combination).
    """

    id: str
    problem: Problem | None
    error: str = ""
    source: str = ""

    def seeded(self, batch_seed: int | None) -> BatchItem:
        """The item with its problem's seed derived from ``batch_seed`` and the id (None: kept)."""
        if self.problem is None or batch_seed is None:
            return self
        return replace(self, problem=self.problem.with_seed(derive_seed(batch_seed, self.id)))


@dataclass(frozen=True)
class BatchSpec:
    """A batch as read from a spec.

    Attributes:
        items: the problems, in the spec's order.
        seed: the batch seed the spec gives (0 unless a grid says).
        source: the spec's path.
    """

    items: tuple[BatchItem, ...]
    seed: int = 0
    source: str = ""


def derive_seed(batch_seed: int, item_id: str) -> int:
    """The seed of problem ``item_id`` in a batch seeded ``batch_seed``: a hash, in [0, 2^31)."""
    digest = hashlib.sha256(f"graspopt.batch/1:{int(batch_seed)}:{item_id}".encode()).digest()
    return int.from_bytes(digest[:8], "big") % _SEED_BOUND


def _canonical_dict(problem: Problem) -> dict[str, Any]:
    """``Problem.to_dict`` with the hand's install-independent table, so ids do not depend on the install folder."""
    return {**problem.to_dict(), "gripper": problem.gripper.canonical_dict()}


def _digest(data: Any) -> str:
    text = json.dumps(data, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def canonical_id(problem: Problem) -> str:
    """A stable id of ``problem``: its shape and a hash of its canonical dict (every default filled in)."""
    return f"{problem.object.kind}-{_digest(_canonical_dict(problem))}"


def items_from(problems: BatchSpec | Iterable[Any]) -> list[BatchItem]:
    """Batch items from what :func:`~graspopt.batch.solve_many` accepts.

    Args:
        problems: a :class:`BatchSpec`, or an iterable of :class:`BatchItem`,
            :class:`~graspopt.model.problem.Problem` (id: :func:`canonical_id`) or
            ``(id, Problem)`` pairs.

    Raises:
        ProblemError: an entry of another type, or two entries with the same id.
    """
    if isinstance(problems, BatchSpec):
        return _unique(problems.items)
    items = []
    for k, p in enumerate(problems):
        if isinstance(p, BatchItem):
            items.append(p)
        elif isinstance(p, Problem):
            items.append(BatchItem(canonical_id(p), p, source=f"problem {k}"))
        elif isinstance(p, tuple) and len(p) == 2 and isinstance(p[1], Problem):
            items.append(BatchItem(str(p[0]), p[1], source=f"problem {k}"))
        else:
            raise ProblemError(
                f"problems[{k}]", f"expected a Problem, an (id, Problem) pair or a BatchItem, got {type(p).__name__}"
            )
    return _unique(items)


def _unique(items: Iterable[BatchItem]) -> list[BatchItem]:
    seen: dict[str, str] = {}
    out = []
    for item in items:
        if item.id in seen:
            raise ProblemError(
                "id",
                f"two problems have the id {item.id!r} ({seen[item.id]} and {item.source}); "
                "ids must be distinct (identical problems need distinct ids or seeds)",
                value=item.id,
            )
        seen[item.id] = item.source or item.id
        out.append(item)
    return out


def load_spec(path: str | Path) -> BatchSpec:
    """Read a batch spec: a folder of problem files, a JSON Lines file, a TOML grid or one problem file.

    Raises:
        ProblemError: the spec itself cannot be read (missing, empty, not a grid,
            duplicate ids). A problem inside it that cannot be read is an item
            with an ``error`` instead.
    """
    p = Path(path)
    if p.is_dir():
        return BatchSpec(tuple(_unique(_folder(p))), 0, str(p))
    if not p.exists():
        raise ProblemError("spec", f"batch spec {str(p)!r} does not exist", value=str(p))
    if p.suffix.lower() in JSONL_SUFFIXES:
        return BatchSpec(tuple(_unique(_jsonl(p))), 0, str(p))
    if p.suffix.lower() == ".toml":
        data = _read_toml(p)
        if "objects" in data:
            seed, items = _grid(data, p)
            return BatchSpec(tuple(_unique(items)), seed, str(p))
    # a single problem file is a batch of one
    return BatchSpec((_from_file(p),), 0, str(p))


def _read_toml(p: Path) -> dict[str, Any]:
    try:
        return tomllib.loads(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ProblemError("spec", f"cannot read batch spec {str(p)!r}: {exc}", value=str(p)) from None


def _from_file(p: Path) -> BatchItem:
    try:
        return BatchItem(p.stem, load_problem(p), source=str(p))
    except GraspoptError as exc:
        return BatchItem(p.stem, None, error=str(exc), source=str(p))


def _folder(folder: Path) -> list[BatchItem]:
    files = sorted(f for f in folder.iterdir() if f.is_file() and f.suffix.lower() in PROBLEM_SUFFIXES)
    if not files:
        raise ProblemError("spec", f"folder {str(folder)!r} holds no problem files (*.toml, *.json)", value=str(folder))
    return [_from_file(f) for f in files]


def _jsonl(p: Path) -> list[BatchItem]:
    try:
        lines = p.read_text(encoding="utf-8").splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise ProblemError("spec", f"cannot read batch spec {str(p)!r}: {exc}", value=str(p)) from None
    items = [_jsonl_item(line, n, p) for n, line in enumerate(lines, 1) if line.strip()]
    if not items:
        raise ProblemError("spec", f"batch spec {str(p)!r} holds no problems", value=str(p))
    return items


def _jsonl_item(line: str, n: int, p: Path) -> BatchItem:
    """One line of a JSON Lines spec: a problem's tables and an optional ``"id"``."""
    where = f"{p.name}:{n}"
    try:
        data = json.loads(line)
    except json.JSONDecodeError as exc:
        return BatchItem(f"line-{n}", None, error=f"{where}: not valid JSON: {exc}", source=where)
    if not isinstance(data, dict):
        return BatchItem(
            f"line-{n}", None, error=f"{where}: expected a JSON object, got {type(data).__name__}", source=where
        )
    given = data.pop("id", None)
    if given is not None and (not isinstance(given, (str, int)) or isinstance(given, bool) or str(given) == ""):
        return BatchItem(f"line-{n}", None, error=f"{where}: id: expected a string, got {given!r}", source=where)
    try:
        problem = Problem.from_dict(data, base_dir=p.resolve().parent)
    except GraspoptError as exc:
        return BatchItem(str(given) if given is not None else f"line-{n}", None, error=f"{where}: {exc}", source=where)
    return BatchItem(str(given) if given is not None else canonical_id(problem), problem, source=where)


def _axis(data: dict[str, Any], key: str, default: list[Any]) -> list[Any]:
    """One grid axis: a list of tables (``[[objects]]``)."""
    value = data.get(key, default)
    if not isinstance(value, list) or not value or not all(isinstance(v, dict) for v in value):
        raise ProblemError(key, f"expected a non-empty array of tables ([[{key}]]), got {value!r}", value=value)
    return value


def _seeds(value: Any) -> list[Any]:
    """The grid's seeds axis: a count ``n`` (0 .. n-1) or a list."""
    if isinstance(value, int) and not isinstance(value, bool) and value >= 1:
        return list(range(value))
    if isinstance(value, list) and value:
        return value
    raise ProblemError("seeds", f"expected a count >= 1 or a non-empty list of integers, got {value!r}", value=value)


def _grid(data: dict[str, Any], p: Path) -> tuple[int, list[BatchItem]]:
    """Expand a grid: every object x task x hand x seed, sharing ``[contact]`` and ``[solve]``."""
    for key in data:
        if key not in GRID_KEYS:
            raise ProblemError(
                str(key), f"unknown key of a batch grid; allowed: {', '.join(GRID_KEYS)}", allowed=GRID_KEYS
            )
    seed = data.get("seed", 0)
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise ProblemError("seed", f"expected an integer >= 0, got {seed!r}", value=seed)
    shared: dict[str, Any] = {k: data[k] for k in ("contact", "solve") if k in data}
    for key, table in shared.items():
        if not isinstance(table, dict):
            raise ProblemError(key, f"expected a table, got {table!r}", value=table)
    axes = (_axis(data, "objects", []), _axis(data, "tasks", [{}]), _axis(data, "hands", [{}]))
    combos = itertools.product(*axes, _seeds(data.get("seeds", 1)))
    return seed, list(_grid_items(combos, shared, p))


def _grid_items(combos: Iterable[tuple[Any, ...]], shared: dict[str, Any], p: Path) -> Iterator[BatchItem]:
    for n, (obj, task, hand, s) in enumerate(combos):
        tables = {
            "object": obj,
            "task": task,
            "gripper": hand,
            **({"contact": shared["contact"]} if "contact" in shared else {}),
            "solve": {**shared.get("solve", {}), "seed": s},
        }
        where = f"{p.name} combination {n}"
        try:
            problem = Problem.from_dict(tables, base_dir=p.resolve().parent)
        except GraspoptError as exc:
            yield BatchItem(f"bad-{_digest(tables)}", None, error=f"{where}: {exc}", source=where)
            continue
        yield BatchItem(canonical_id(problem), problem, source=where)
