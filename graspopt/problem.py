"""A grasp problem: object, task, contact model, gripper and solve options.

Read from a problem file (TOML or JSON, same keys; see INTERFACE.md) or built
in code. Every field is validated; a bad one raises :class:`ProblemError`
naming the field, the value and what is allowed.
"""

from __future__ import annotations

import json
import math
import sys
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from .contacts import ContactModel
from .errors import ProblemError
from .objects import SIZE_FIELDS, Shape, make_shape
from .synthesis import CHARTS, STABILITIES, Stage1Options
from .task import Task

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = ["BUNDLED_GRIPPERS", "GripperSpec", "Problem", "SolveOptions", "load_problem"]

#: grippers shipped with graspopt, by name, with their default fingertip frames
BUNDLED_GRIPPERS: dict[str, tuple[str, ...]] = {"two_finger": ("finger_1_tip", "finger_2_tip")}

_SECTIONS = ("object", "task", "contact", "gripper", "solve")
_TASK_KEYS = ("force", "moment", "gravity", "maximize_force")
_CONTACT_KEYS = ("model", "mu", "torsion", "safety", "limit_surface")
_GRIPPER_KEYS = ("urdf", "fingertips")
POSTURE_OBJECTIVES = ("max_torque", "sum_squares")


def _int(field_name: str, value: Any, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise ProblemError(field_name, f"expected an integer >= {low}, got {value!r}")
    return int(value)


def _num(field_name: str, value: Any, low: float, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ProblemError(field_name, f"expected a number {what}, got {value!r}")
    v = float(value)
    if not math.isfinite(v) or v < low:
        raise ProblemError(field_name, f"expected a finite number {what}, got {value!r}")
    return v


def _choice(field_name: str, value: Any, allowed: tuple[str, ...]) -> str:
    if not isinstance(value, str) or value not in allowed:
        raise ProblemError(field_name, f"got {value!r}; allowed: {', '.join(allowed)}")
    return value


def _check_keys(section: str, table: Any, allowed: tuple[str, ...]) -> dict[str, Any]:
    if not isinstance(table, dict):
        raise ProblemError(section, f"expected a table of keys, got {table!r}")
    for key in table:
        if key not in allowed:
            raise ProblemError(f"{section}.{key}", f"unknown key; allowed in [{section}]: {', '.join(allowed)}")
    return table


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
            return Path(__file__).resolve().parent / "urdf" / f"{self.urdf}.urdf"
        return Path(self.urdf).resolve()

    def to_dict(self) -> dict[str, Any]:
        return {"urdf": str(self.urdf_path), "fingertips": list(self.fingertips)}


@dataclass(frozen=True)
class SolveOptions:
    """How both stages are posed and solved (the ``[solve]`` table).

    Attributes:
        stability: ``force_closure`` or ``equilibrium``.
        min_contact_distance_m: smallest distance between two contacts [m].
        seed: random seed.
        contacts: number of contacts N (default: one per fingertip).
        coordinates: surface chart, ``cartesian`` or ``spherical``.
        starts: IPOPT starts of stage 1.
        candidates: distinct stage-1 contact sets kept.
        posture: run stage 2 (needs N equal to the number of fingertips).
        posture_objective: ``max_torque`` or ``sum_squares``.
        posture_starts: IPOPT starts of stage 2 per assignment.
        postures: distinct postures kept.
        clearance_m: smallest distance from the object to the non-touching gripper [m].
        manipulability_floor: lower bound of each finger's normalised manipulability.
        epsilon_linf: also compute the L-infinity Ferrari-Canny epsilon (slower).
    """

    stability: str = "force_closure"
    min_contact_distance_m: float = 0.01
    seed: int = 0
    contacts: int = 2
    coordinates: str = "cartesian"
    starts: int = 4
    candidates: int = 5
    posture: bool = True
    posture_objective: str = "max_torque"
    posture_starts: int = 4
    postures: int = 3
    clearance_m: float = 0.001
    manipulability_floor: float = 0.05
    epsilon_linf: bool = False

    def stage1(self) -> Stage1Options:
        """The stage-1 part as :class:`Stage1Options`."""
        return Stage1Options(
            n_contacts=self.contacts,
            stability=self.stability,
            min_contact_distance_m=self.min_contact_distance_m,
            chart=self.coordinates,
            starts=self.starts,
            seed=self.seed,
            max_candidates=self.candidates,
            epsilon_linf=self.epsilon_linf,
        )

    def to_dict(self) -> dict[str, Any]:
        out = {}
        for f in fields(self):
            key = "min_contact_distance" if f.name == "min_contact_distance_m" else f.name
            key = "clearance" if key == "clearance_m" else key
            out[key] = getattr(self, f.name)
        return out


_SOLVE_KEYS = tuple(
    "min_contact_distance"
    if f.name == "min_contact_distance_m"
    else ("clearance" if f.name == "clearance_m" else f.name)
    for f in fields(SolveOptions)
)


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
        return replace(self, solve=replace(self.solve, seed=_int("solve.seed", seed, 0)))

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
                raise ProblemError(str(key), f"unknown table; allowed: {', '.join(_SECTIONS)}")
        if "object" not in data:
            raise ProblemError("object", "missing; every problem needs an [object] table")

        task_t = _check_keys("task", data.get("task", {}), _TASK_KEYS)
        task = Task(
            force_N=task_t.get("force", [0.0, 0.0, 0.0]),
            moment_Nm=task_t.get("moment", [0.0, 0.0, 0.0]),
            gravity_mps2=task_t.get("gravity", [0.0, 0.0, -9.81]),
            maximize_force=task_t.get("maximize_force"),
        )

        obj = data["object"]
        if not isinstance(obj, dict):
            raise ProblemError("object", f"expected a table of keys, got {obj!r}")
        kind = obj.get("shape")
        if kind is None:
            raise ProblemError("object.shape", f"missing; allowed: {', '.join(SIZE_FIELDS)}")
        if not isinstance(kind, str) or kind not in SIZE_FIELDS:
            raise ProblemError("object.shape", f"unknown shape {kind!r}; allowed: {', '.join(SIZE_FIELDS)}")
        _check_keys("object", obj, ("shape", "mass", "weight", *SIZE_FIELDS[kind]))
        if "mass" in obj and "weight" in obj:
            raise ProblemError("object", "give mass (kg) or weight (N), not both")
        if "mass" in obj:
            mass = _num("object.mass", obj["mass"], 0.0, "> 0 in [kg]")
        elif "weight" in obj:
            weight = _num("object.weight", obj["weight"], 0.0, "> 0 in [N]")
            g = float(np.linalg.norm(task.gravity_mps2))
            if g == 0.0:
                raise ProblemError("object.weight", "a weight needs non-zero gravity; give mass (kg) instead")
            mass = weight / g
        else:
            raise ProblemError("object", "missing mass (kg) or weight (N); give exactly one")
        if mass <= 0.0:
            raise ProblemError(
                "object.mass" if "mass" in obj else "object.weight", f"expected a number > 0, got {mass!r}"
            )
        shape = make_shape(kind, mass, **{k: v for k, v in obj.items() if k not in ("shape", "mass", "weight")})

        c = _check_keys("contact", data.get("contact", {}), _CONTACT_KEYS)
        contact = ContactModel(
            kind=c.get("model", "soft"),
            mu=c.get("mu", 0.9),
            torsion_m=c.get("torsion", 0.005),
            safety=c.get("safety", 1.25),
            limit_surface=c.get("limit_surface", "decoupled"),
        )

        gt = _check_keys("gripper", data.get("gripper", {}), _GRIPPER_KEYS)
        urdf = gt.get("urdf", "two_finger")
        if not isinstance(urdf, str) or not urdf:
            raise ProblemError("gripper.urdf", f"expected a bundled gripper name or a URDF path, got {urdf!r}")
        if urdf not in BUNDLED_GRIPPERS:
            path = Path(urdf)
            if not path.is_absolute() and base_dir is not None:
                path = base_dir / path
            urdf = str(path.resolve())
        tips = gt.get("fingertips", BUNDLED_GRIPPERS.get(urdf))
        if tips is None:
            raise ProblemError("gripper.fingertips", "missing; a URDF of your own needs its fingertip frame names")
        if isinstance(tips, str) or not isinstance(tips, (list, tuple)) or len(tips) < 2:
            raise ProblemError("gripper.fingertips", f"expected a list of at least 2 frame names, got {tips!r}")
        for i, t in enumerate(tips):
            if not isinstance(t, str) or not t:
                raise ProblemError(f"gripper.fingertips[{i}]", f"expected a frame name, got {t!r}")
        if len(set(tips)) != len(tips):
            raise ProblemError("gripper.fingertips", f"names must be distinct, got {list(tips)!r}")
        gripper = GripperSpec(urdf, tuple(tips))

        s = _check_keys("solve", data.get("solve", {}), _SOLVE_KEYS)
        n = _int("solve.contacts", s.get("contacts", len(gripper.fingertips)), 2)
        posture_default = n == len(gripper.fingertips)
        posture = s.get("posture", posture_default)
        if not isinstance(posture, bool):
            raise ProblemError("solve.posture", f"expected true or false, got {posture!r}")
        if posture and n != len(gripper.fingertips):
            raise ProblemError(
                "solve.contacts",
                f"{n} contacts but the gripper has {len(gripper.fingertips)} fingertips; "
                "set posture = false for stage 1 alone",
            )
        solve = SolveOptions(
            stability=_choice("solve.stability", s.get("stability", "force_closure"), STABILITIES),
            min_contact_distance_m=_num(
                "solve.min_contact_distance", s.get("min_contact_distance", 0.01), 0.0, ">= 0 in [m]"
            ),
            seed=_int("solve.seed", s.get("seed", 0), 0),
            contacts=n,
            coordinates=_choice("solve.coordinates", s.get("coordinates", "cartesian"), CHARTS),
            starts=_int("solve.starts", s.get("starts", 4), 1),
            candidates=_int("solve.candidates", s.get("candidates", 5), 1),
            posture=posture,
            posture_objective=_choice(
                "solve.posture_objective", s.get("posture_objective", "max_torque"), POSTURE_OBJECTIVES
            ),
            posture_starts=_int("solve.posture_starts", s.get("posture_starts", 4), 1),
            postures=_int("solve.postures", s.get("postures", 3), 1),
            clearance_m=_num("solve.clearance", s.get("clearance", 0.001), 0.0, ">= 0 in [m]"),
            manipulability_floor=_num("solve.manipulability_floor", s.get("manipulability_floor", 0.05), 0.0, ">= 0"),
            epsilon_linf=s.get("epsilon_linf", False),
        )
        if not isinstance(solve.epsilon_linf, bool):
            raise ProblemError("solve.epsilon_linf", f"expected true or false, got {solve.epsilon_linf!r}")
        if solve.coordinates == "spherical" and "spherical" not in type(shape).charts:
            raise ProblemError("solve.coordinates", f"spherical coordinates need a smooth shape, not a {shape.kind}")
        return cls(shape, task, contact, gripper, solve)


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
