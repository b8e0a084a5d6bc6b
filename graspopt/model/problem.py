"""A grasp problem: object, task, contact model, gripper and solve options.

Read from a problem file (TOML or JSON, same keys; see INTERFACE.md) or built
in code. Every field is validated; a bad one raises :class:`ProblemError`
naming the field, the value and what is allowed.
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ProblemError
from ..objects.shapes import SIZE_FIELDS, Shape, make_shape
from .contact import ContactModel
from .options import SOLVE_KEYS, SolveOptions
from .task import Task
from .validate import check_keys, number

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = ["BUNDLED_GRIPPERS", "GripperSpec", "Problem", "load_problem"]

#: grippers shipped with graspopt, by name, with their default fingertip frames
BUNDLED_GRIPPERS: dict[str, tuple[str, ...]] = {"two_finger": ("finger_1_tip", "finger_2_tip")}

_SECTIONS = ("object", "task", "contact", "gripper", "solve")
_TASK_KEYS = ("force", "moment", "gravity", "maximize_force")
_CONTACT_KEYS = ("model", "mu", "torsion", "safety", "limit_surface")
_GRIPPER_KEYS = ("urdf", "fingertips")


@dataclass(frozen=True)
class GripperSpec:
    """Which gripper reaches the contacts.

    Attributes:
        urdf: a bundled gripper name (``two_finger``) or a path to a URDF file.
        fingertips: fingertip frame names, one per contact.
    """

    urdf: str = "two_finger"
    fingertips: tuple[str, ...] = BUNDLED_GRIPPERS["two_finger"]

    @property
    def urdf_path(self) -> Path:
        """The URDF file (bundled grippers resolve inside the installed package)."""
        if self.urdf in BUNDLED_GRIPPERS:
            return Path(__file__).resolve().parents[1] / "urdf" / f"{self.urdf}.urdf"
        return Path(self.urdf).resolve()

    def to_dict(self) -> dict[str, Any]:
        return {"urdf": str(self.urdf_path), "fingertips": list(self.fingertips)}


@dataclass(frozen=True)
class Problem:
    """A complete grasp problem.

    Attributes:
        object: the object (its frame is the world frame, COM at the origin).
        task: the external load.
        contact: the contact model.
        gripper: the gripper and its fingertips.
        solve: solve options.
    """

    object: Shape
    task: Task = field(default_factory=Task)
    contact: ContactModel = field(default_factory=ContactModel)
    gripper: GripperSpec = field(default_factory=GripperSpec)
    solve: SolveOptions = field(default_factory=SolveOptions)

    def with_seed(self, seed: int) -> Problem:
        """The same problem with another random seed."""
        return replace(self, solve=self.solve.with_seed(seed))

    def with_task(self, task: Task) -> Problem:
        """The same problem with another task (reuses every built solver)."""
        return replace(self, task=task)

    def to_dict(self) -> dict[str, Any]:
        """The problem as understood, every default filled in."""
        return {
            "object": self.object.to_dict(),
            "task": self.task.to_dict(),
            "contact": self.contact.to_dict(),
            "gripper": self.gripper.to_dict(),
            "solve": self.solve.to_dict(),
        }

    @classmethod
    def from_dict(cls, data: Any, base_dir: Path | None = None) -> Problem:
        """Build and validate a problem from the tables of a problem file.

        Args:
            data: the parsed file (a mapping of tables).
            base_dir: folder that relative URDF paths are resolved against.

        Raises:
            ProblemError: naming the first bad field.
        """
        if not isinstance(data, dict):
            raise ProblemError("", f"a problem file holds tables ({', '.join(_SECTIONS)}), got {type(data).__name__}")
        for key in data:
            if key not in _SECTIONS:
                raise ProblemError(str(key), f"unknown table; allowed: {', '.join(_SECTIONS)}", allowed=_SECTIONS)
        if "object" not in data:
            raise ProblemError("object", "missing; every problem needs an [object] table")
        task = _task(check_keys("task", data.get("task", {}), _TASK_KEYS))
        shape = _object(data["object"], task)
        c = check_keys("contact", data.get("contact", {}), _CONTACT_KEYS)
        contact = ContactModel(
            kind=c.get("model", "soft"),
            mu=c.get("mu", 0.9),
            torsion_m=c.get("torsion", 0.005),
            safety=c.get("safety", 1.25),
            limit_surface=c.get("limit_surface", "decoupled"),
        )
        gripper = _gripper(check_keys("gripper", data.get("gripper", {}), _GRIPPER_KEYS), base_dir)
        solve = _solve(check_keys("solve", data.get("solve", {}), tuple(SOLVE_KEYS)), len(gripper.fingertips))
        if solve.stage1.chart == "spherical" and "spherical" not in type(shape).charts:
            raise ProblemError(
                "solve.coordinates", f"spherical coordinates need a smooth shape, not a {shape.kind}", value="spherical"
            )
        return cls(shape, task, contact, gripper, solve)


def _task(t: Any) -> Task:
    return Task(
        force_N=t.get("force", [0.0, 0.0, 0.0]),
        moment_Nm=t.get("moment", [0.0, 0.0, 0.0]),
        gravity_mps2=t.get("gravity", [0.0, 0.0, -9.81]),
        maximize_force=t.get("maximize_force"),
    )


def _object(obj: Any, task: Task) -> Shape:
    """The ``[object]`` table: shape, size and mass (or weight under the task's gravity)."""
    if not isinstance(obj, dict):
        raise ProblemError("object", f"expected a table of keys, got {obj!r}", value=obj)
    kind = obj.get("shape")
    if not isinstance(kind, str) or kind not in SIZE_FIELDS:
        what = "missing" if kind is None else f"unknown shape {kind!r}"
        raise ProblemError(
            "object.shape", f"{what}; allowed: {', '.join(SIZE_FIELDS)}", value=kind, allowed=SIZE_FIELDS
        )
    check_keys("object", obj, ("shape", "mass", "weight", *SIZE_FIELDS[kind]))
    if "mass" in obj and "weight" in obj:
        raise ProblemError("object", "give mass (kg) or weight (N), not both")
    if "mass" in obj:
        mass = number("object.mass", obj["mass"], 0.0, "> 0 in [kg]", strict=True)
    elif "weight" in obj:
        weight = number("object.weight", obj["weight"], 0.0, "> 0 in [N]", strict=True)
        g = float(np.linalg.norm(task.gravity_mps2))
        if g == 0.0:
            raise ProblemError("object.weight", "a weight needs non-zero gravity; give mass (kg) instead")
        mass = weight / g
    else:
        raise ProblemError("object", "missing mass (kg) or weight (N); give exactly one")
    return make_shape(kind, mass, **{k: v for k, v in obj.items() if k not in ("shape", "mass", "weight")})


def _gripper(gt: Any, base_dir: Path | None) -> GripperSpec:
    """The ``[gripper]`` table; relative URDF paths resolve against ``base_dir``."""
    urdf = gt.get("urdf", "two_finger")
    if not isinstance(urdf, str) or not urdf:
        raise ProblemError("gripper.urdf", f"expected a bundled gripper name or a URDF path, got {urdf!r}", value=urdf)
    if urdf not in BUNDLED_GRIPPERS:
        path = Path(urdf)
        if not path.is_absolute() and base_dir is not None:
            path = base_dir / path
        urdf = str(path.resolve())
    tips = gt.get("fingertips", BUNDLED_GRIPPERS.get(urdf))
    if tips is None:
        raise ProblemError("gripper.fingertips", "missing; a URDF of your own needs its fingertip frame names")
    if isinstance(tips, str) or not isinstance(tips, (list, tuple)) or len(tips) < 2:
        raise ProblemError("gripper.fingertips", f"expected a list of at least 2 frame names, got {tips!r}", value=tips)
    for i, t in enumerate(tips):
        if not isinstance(t, str) or not t:
            raise ProblemError(f"gripper.fingertips[{i}]", f"expected a frame name, got {t!r}", value=t)
    if len(set(tips)) != len(tips):
        raise ProblemError("gripper.fingertips", f"names must be distinct, got {list(tips)!r}", value=list(tips))
    return GripperSpec(urdf, tuple(tips))


def _solve(s: Any, n_tips: int) -> SolveOptions:
    """The ``[solve]`` table; stage 2 runs by default when N equals the number of fingertips."""
    solve = SolveOptions.from_table(dict(s), n_contacts=n_tips, posture=s.get("contacts", n_tips) == n_tips)
    n = solve.stage1.n_contacts
    if solve.posture and n != n_tips:
        raise ProblemError(
            "solve.contacts",
            f"{n} contacts but the gripper has {n_tips} fingertips; set posture = false for stage 1 alone",
            value=n,
        )
    return solve


def load_problem(path: str | Path) -> Problem:
    """Read and validate a problem file (``.toml`` or ``.json``).

    Raises:
        ProblemError: the file is missing, empty, not TOML/JSON, or has a bad field.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ProblemError("", f"problem file {str(p)!r} does not exist") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ProblemError("", f"cannot read problem file {str(p)!r}: {exc}") from None
    if not text.strip():
        raise ProblemError("", f"problem file {str(p)!r} is empty")
    data: Any
    if p.suffix.lower() == ".json" or (p.suffix.lower() != ".toml" and text.lstrip().startswith("{")):
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ProblemError("", f"problem file {str(p)!r} is not valid JSON: {exc}") from None
    else:
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise ProblemError("", f"problem file {str(p)!r} is not valid TOML: {exc}") from None
    return Problem.from_dict(data, base_dir=p.resolve().parent)
