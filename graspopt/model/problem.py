"""A grasp problem: object, task, contact model, gripper and solve options.

Read from a problem file (TOML or JSON, same keys; see INTERFACE.md) or built
in code. Every field is validated; a bad one raises :class:`ProblemError`
naming the field, the value and what is allowed.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import FileMissing, ProblemError
from ..objects.placed import place
from ..objects.shapes import SIZE_FIELDS, Cylinder, Ellipsoid, Shape, Sphere, make_shape
from ..rotations import cross
from .contact import ContactModel
from .disturbances import HoldSpec
from .environment import Environment, environment_from_dict
from .hand import FingertipSpec, as_fingertip
from .options import SOLVE_KEYS, SolveOptions
from .presets import PRESETS, TWO_FINGER_TIPS, preset
from .ranges import MAX_CONTACT_LOAD_N, MAX_OFFSET_SIZES, RANGES
from .task import Task
from .validate import boolean, check_keys, choice, close_match, closest, integer, ranged, ranged_vector

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

FloatArray = NDArray[np.float64]

__all__ = ["BUNDLED_GRIPPERS", "GripperSpec", "Problem", "load_problem"]

#: grippers shipped with graspopt, by name, with their default fingertip frames
BUNDLED_GRIPPERS: dict[str, tuple[FingertipSpec, ...]] = {"two_finger": TWO_FINGER_TIPS}

_SECTIONS = ("object", "task", "contact", "gripper", "solve", "environment")
_TASK_KEYS = ("force", "moment", "gravity", "maximize_force", "disturbances", "disturbance_scale", "disturbance_force")
_CONTACT_KEYS = ("model", "mu", "torsion", "safety", "limit_surface")
_GRIPPER_KEYS = (
    "preset",
    "urdf",
    "mjcf",
    "package_dirs",
    "root_link",
    "fingertips",
    "fingers",
    "effort",
    "stiffness",
    "assignment",
    "tendon_ends",
)
#: the limits a coupling tendon of an MJCF hand may rest on (``[gripper] tendon_ends``)
TENDON_LIMITS = ("lower", "upper")

JointValues = tuple[tuple[str, float], ...]


def _named_pairs(field: str, value: Any, what: str) -> list[tuple[str, Any]]:
    """``{name = value}`` (a table, or a list of pairs) as ``(name, value)`` pairs; ``what`` names the table."""
    if isinstance(value, Mapping):
        items = list(value.items())
    elif isinstance(value, (list, tuple)) and all(isinstance(v, (list, tuple)) and len(v) == 2 for v in value):
        items = [(k, v) for k, v in value]
    else:
        raise ProblemError(field, f"expected a table of {what}, got {value!r}", value=value)
    for name, _ in items:
        if not isinstance(name, str) or not name:
            raise ProblemError(field, f"expected {what.split()[0]} names, got {name!r}", value=name)
    return items


def _joint_values(field: str, value: Any, unit: str) -> JointValues:
    """``{joint = value}`` (within ``field``'s accepted range) as a tuple of pairs."""
    items = _named_pairs(field, value, f"joint = value in {unit}")
    return tuple((name, ranged(f"{field}.{name}", v, field)) for name, v in items)


@dataclass(frozen=True)
class GripperSpec:
    """Which hand reaches the contacts, and how it is described.

    Validated on construction (from a file or in code); whatever needs the
    URDF itself (frames, links, joints, meshes) is checked when the gripper is
    loaded (:class:`~graspopt.hands.gripper.Gripper`), raising a
    :class:`~graspopt.errors.GripperError`.

    Attributes:
        urdf: a bundled gripper name (``two_finger``) or a path to a URDF file.
        fingertips: the grasping fingertips, one per contact (frame names or
            :class:`~graspopt.model.hand.FingertipSpec`; names are read as frames).
        package_dirs: folders searched first for ``package://`` meshes.
        root_link: the link whose subtree is the hand (None: the URDF's root link).
        effort: ``(joint, N m)`` pairs overriding the URDF's effort limits.
        stiffness: ``(joint, N m / rad)`` pairs: a position-controlled joint's
            stiffness, giving each posture's setpoints ``q + tau / K``.
        assignment: the contact each fingertip takes (None: stage 2 tries them all).
        preset: the preset the spec was filled from (:mod:`graspopt.model.presets`).
        mjcf: a MuJoCo MJCF file the hand is read from instead of a URDF (:mod:`graspopt.hands.mjcf`;
            ``root_link`` then names its root body, and ``urdf`` is not used).
        tendon_ends: ``(tendon, "lower" | "upper")`` pairs: the limit an MJCF hand's coupling tendon rests on,
            which sets where in its play the coupled joint sits and which way the tendon pushes it (the others
            at their default end; a result names the ends its grasp needed).
    """

    urdf: str = "two_finger"
    fingertips: tuple[FingertipSpec, ...] = BUNDLED_GRIPPERS["two_finger"]
    package_dirs: tuple[str, ...] = ()
    root_link: str | None = None
    effort: JointValues = ()
    stiffness: JointValues = ()
    assignment: tuple[int, ...] | None = None
    preset: str | None = None
    mjcf: str | None = None
    tendon_ends: tuple[tuple[str, str], ...] = ()

    def __post_init__(self) -> None:
        tips = self.fingertips
        if isinstance(tips, (str, Mapping)) or not isinstance(tips, (list, tuple)) or len(tips) < 2:
            raise ProblemError(
                "gripper.fingertips", f"expected a list of at least 2 fingertips, got {tips!r}", value=tips
            )
        parsed = tuple(as_fingertip(t, f"gripper.fingertips[{i}]") for i, t in enumerate(tips))
        labels = [t.label for t in parsed]
        if len(set(labels)) != len(labels):
            raise ProblemError("gripper.fingertips", f"names must be distinct, got {labels!r}", value=labels)
        object.__setattr__(self, "fingertips", parsed)
        object.__setattr__(self, "package_dirs", tuple(str(d) for d in self.package_dirs))
        if self.root_link is not None and (not isinstance(self.root_link, str) or not self.root_link):
            raise ProblemError(
                "gripper.root_link", f"expected a link name, got {self.root_link!r}", value=self.root_link
            )
        object.__setattr__(self, "effort", _joint_values("gripper.effort", self.effort, "[N m]"))
        object.__setattr__(self, "stiffness", _joint_values("gripper.stiffness", self.stiffness, "[N m/rad]"))
        if self.assignment is not None:
            object.__setattr__(self, "assignment", _assignment(self.assignment, len(parsed)))
        object.__setattr__(self, "tendon_ends", _tendon_ends(self.tendon_ends, self.mjcf))

    @property
    def urdf_path(self) -> Path:
        """The URDF file (bundled grippers resolve inside the installed package)."""
        if self.urdf in BUNDLED_GRIPPERS:
            return Path(__file__).resolve().parents[1] / "urdf" / f"{self.urdf}.urdf"
        return Path(self.urdf).resolve()

    @property
    def fingertip_names(self) -> tuple[str, ...]:
        """The fingertips' names (labels), in order."""
        return tuple(t.label for t in self.fingertips)

    @property
    def effort_Nm(self) -> dict[str, float]:
        """The effort overrides by joint [N m]."""
        return dict(self.effort)

    @property
    def stiffness_Nm_per_rad(self) -> dict[str, float]:
        """The joint stiffnesses by joint [N m/rad] (or [N/m] for prismatic joints)."""
        return dict(self.stiffness)

    def to_dict(self) -> dict[str, Any]:
        """The ``[gripper]`` table as understood (keys left at their defaults are left out)."""
        out: dict[str, Any] = {"preset": self.preset} if self.preset else {}
        if self.mjcf:
            out["mjcf"] = str(Path(self.mjcf).resolve())
        else:
            out["urdf"] = str(self.urdf_path)
        if self.package_dirs:
            out["package_dirs"] = list(self.package_dirs)
        if self.root_link:
            out["root_link"] = self.root_link
        out["fingertips"] = [t.to_value() for t in self.fingertips]
        for key, pairs in (("effort", self.effort), ("stiffness", self.stiffness)):
            if pairs:
                out[key] = dict(pairs)
        if self.assignment is not None:
            out["assignment"] = list(self.assignment)
        if self.tendon_ends:
            out["tendon_ends"] = dict(self.tendon_ends)
        return out

    def canonical_dict(self) -> dict[str, Any]:
        """:meth:`to_dict` with a bundled or preset hand named rather than given as a path (install-independent)."""
        out = self.to_dict()
        if self.mjcf:
            if self.preset and preset(self.preset).mjcf and self.mjcf == preset(self.preset).urdf_path():
                del out["mjcf"]
            return out
        if self.urdf in BUNDLED_GRIPPERS:
            out["urdf"] = self.urdf
        elif self.preset and self.urdf == preset(self.preset).urdf_path():
            del out["urdf"]
        return out


def _tendon_ends(value: Any, mjcf: str | None) -> tuple[tuple[str, str], ...]:
    """``{tendon = "lower" | "upper"}`` as sorted pairs (an MJCF hand's only; the tendons are checked on loading)."""
    items = _named_pairs("gripper.tendon_ends", value, 'tendon = "lower" or "upper"')
    if items and not mjcf:
        raise ProblemError("gripper.tendon_ends", "only an MJCF hand ([gripper] mjcf) has tendons", value=dict(items))
    names = [name for name, _ in items]
    if len(set(names)) != len(names):
        raise ProblemError("gripper.tendon_ends", f"each tendon once, got {names}", value=names)
    return tuple(sorted((name, choice(f"gripper.tendon_ends.{name}", end, TENDON_LIMITS)) for name, end in items))


def _assignment(value: Any, n: int) -> tuple[int, ...]:
    if isinstance(value, (str, bytes, Mapping)) or not isinstance(value, (list, tuple)):
        raise ProblemError("gripper.assignment", f"expected a list of contact indices, got {value!r}", value=value)
    out = tuple(integer(f"gripper.assignment[{i}]", v, 0) for i, v in enumerate(value))
    if sorted(out) != list(range(n)):
        raise ProblemError(
            "gripper.assignment",
            f"expected the contact index of each of the {n} fingertips, each of 0..{n - 1} once, got {list(value)!r}",
            value=list(value),
        )
    return out


_ENVIRONMENT_KEYS = ("world_T_object", "table", "approach")


def _table_keys() -> dict[str, tuple[str, ...]]:
    """Every table's keys (``object``: every shape's), for the hint that a key belongs elsewhere."""
    sizes = tuple(dict.fromkeys(k for keys in SIZE_FIELDS.values() for k in keys))
    return {
        "object": ("shape", "mass", "weight", *sizes, *_MESH_KEYS, *_PLACEMENT_KEYS),
        "task": _TASK_KEYS,
        "contact": _CONTACT_KEYS,
        "gripper": _GRIPPER_KEYS,
        "solve": tuple(SOLVE_KEYS),
        "environment": _ENVIRONMENT_KEYS,
    }


def _elsewhere(key: str, section: str) -> str:
    """``"seed belongs in [solve]; "`` when ``key`` is another table's key, else ``""``."""
    homes = [name for name, keys in _table_keys().items() if name != section and key in keys]
    return f"{key} belongs in {' or '.join(f'[{h}]' for h in homes)}; " if homes else ""


def _table(
    section: str, table: Any, allowed: tuple[str, ...], kind: str = "", own: tuple[str, ...] = ()
) -> Mapping[str, Any]:
    """:func:`check_keys`, an unknown key told where it belongs (another table, another shape) or its spelling.

    ``kind`` and ``own``: the object's shape and its size keys (``[object]`` only).
    """
    if isinstance(table, Mapping):
        for key in table:
            if key in allowed:
                continue
            key = str(key)
            hint = _elsewhere(key, section) or close_match(key, allowed)
            sizes = [k for k, fields in SIZE_FIELDS.items() if key in fields]
            if kind and sizes:
                hint = f"{key} is a size of a {' or '.join(sizes)}; a {kind} takes {', '.join(own)}; "
            raise ProblemError(
                f"{section}.{key}", f"unknown key; {hint}allowed in [{section}]: {', '.join(allowed)}", allowed=allowed
            )
    return check_keys(section, table, allowed)


def _check_magnitudes(problem: Problem, placed: bool) -> None:
    """The checks that tie magnitudes together (:mod:`graspopt.model.ranges`): where the object lies, its load.

    Raises:
        ProblemError: the object lies too far from the object frame's origin for its size, or its centre of
            mass too far from it; its load calls for
            contact forces beyond :data:`~graspopt.model.ranges.MAX_CONTACT_LOAD_N`; ``min_contact_distance``
            exceeds the object's diameter (:func:`_diameter`).
    """
    shape = problem.object
    L = shape.characteristic_length
    lo, hi = shape.bounds_m()
    centre = 0.5 * (lo + hi)
    far = float(np.linalg.norm(centre))
    if far > MAX_OFFSET_SIZES * L:
        raise ProblemError(
            "object.position" if placed or shape.kind != "mesh" else "object.file",
            f"the shape lies {far:.4g} m from the object frame's origin, more than {MAX_OFFSET_SIZES:g} times its "
            f"size ({L:.4g} m); put the object frame on it and place it with [environment] world_T_object",
            value=centre.tolist(),
        )
    off = float(np.linalg.norm(shape.com_m - centre))
    if off > MAX_OFFSET_SIZES * L:
        raise ProblemError(
            "object.com",
            f"the centre of mass lies {off:.4g} m from the shape, more than {MAX_OFFSET_SIZES:g} times its size "
            f"({L:.4g} m)",
            value=shape.com_m.tolist(),
        )
    w = problem.external_wrench()
    force = float(np.linalg.norm(w[:3]))
    moment = float(np.linalg.norm(w[3:] - cross(centre, w[:3]))) / L  # about the shape's centre, over L
    if max(force, moment) > MAX_CONTACT_LOAD_N:
        field = "task.force" if force >= moment else "task.moment"
        raise ProblemError(
            field,
            f"the load calls for contact forces of about {max(force, moment):.3g} N on this object (|F + m g| = "
            f"{force:.3g} N, |M| / L = {moment:.3g} N about the shape's centre), more than the accepted "
            f"{MAX_CONTACT_LOAD_N:g} N",
            value=w.tolist(),
            allowed=f"at most {MAX_CONTACT_LOAD_N:g} N",
        )
    extent = _diameter(shape)
    d_min = problem.solve.stage1.min_contact_distance_m
    if d_min > extent:
        raise ProblemError(
            "solve.min_contact_distance",
            f"{d_min:g} m is more than the object's extent ({extent:.4g} m): no two points of it lie that far apart",
            value=d_min,
            allowed=f"at most {extent:.4g} m",
        )


def _diameter(shape: Shape) -> float:
    """The largest distance between two points of the object [m] (superquadrics, meshes: their bounding box's diagonal).

    A sphere's, an ellipsoid's and a cylinder's exactly (placing a primitive does not change it).
    """
    base = getattr(shape, "base", shape)
    if isinstance(base, Sphere):
        return 2.0 * base.radius_m
    if isinstance(base, Ellipsoid):
        return 2.0 * float(base.radii_m.max())
    if isinstance(base, Cylinder):
        return float(np.hypot(2.0 * base.radius_m, base.height_m))
    lo, hi = shape.bounds_m()
    return float(np.linalg.norm(hi - lo))


@dataclass(frozen=True)
class Problem:
    """A complete grasp problem.

    Attributes:
        object: the object (its frame is the world frame; its centre of mass ``object.com_m``).
        task: the external load.
        contact: the contact model.
        gripper: the gripper and its fingertips.
        solve: solve options.
        environment: the object's pose in the world, a table, the approach (:mod:`graspopt.model.environment`).
    """

    object: Shape
    task: Task = field(default_factory=Task)
    contact: ContactModel = field(default_factory=ContactModel)
    gripper: GripperSpec = field(default_factory=GripperSpec)
    solve: SolveOptions = field(default_factory=SolveOptions)
    environment: Environment = field(default_factory=Environment)

    def __post_init__(self) -> None:
        # stage 2 checks every posture against the disturbance set: it travels in the posture options
        spec = HoldSpec.of(self.object_task(), self.object.mass_kg, self.solve.hold)
        if spec != self.solve.stage2.hold:
            stage2 = replace(self.solve.stage2, hold=spec)
            object.__setattr__(self, "solve", replace(self.solve, stage2=stage2))

    def object_task(self) -> Task:
        """The task in the object frame (the ``[task]`` vectors are the world's: :mod:`~graspopt.model.environment`)."""
        return self.environment.task_in_object(self.task)

    def external_wrench(self) -> FloatArray:
        """``[F + m g ; M]``: the task's total external wrench, acting at the COM, about the object frame's origin."""
        return self.object.wrench_about_origin(self.object_task().external_wrench(self.object.mass_kg))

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
            **({"environment": env} if (env := self.environment.to_dict()) else {}),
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
                hint = _elsewhere(str(key), "") or close_match(key, _SECTIONS)
                raise ProblemError(str(key), f"unknown table; {hint}allowed: {', '.join(_SECTIONS)}", allowed=_SECTIONS)
        if "object" not in data:
            raise ProblemError("object", "missing; every problem needs an [object] table")
        task = _task(_table("task", data.get("task", {}), _TASK_KEYS))
        shape = _object(data["object"], task, base_dir)
        c = _table("contact", data.get("contact", {}), _CONTACT_KEYS)
        contact = ContactModel(
            kind=c.get("model", "soft"),
            mu=c.get("mu", 0.9),
            torsion_m=c.get("torsion", 0.005),
            safety=c.get("safety", 1.25),
            limit_surface=c.get("limit_surface", "elliptic"),
        )
        gripper = _gripper(_table("gripper", data.get("gripper", {}), _GRIPPER_KEYS), base_dir)
        environment = environment_from_dict(_table("environment", data.get("environment", {}), _ENVIRONMENT_KEYS))
        solve = _solve(_table("solve", data.get("solve", {}), tuple(SOLVE_KEYS)), len(gripper.fingertips))
        if solve.stage1.chart == "spherical" and "spherical" not in type(shape).charts:
            raise ProblemError(
                "solve.coordinates", f"spherical coordinates need a smooth shape, not a {shape.kind}", value="spherical"
            )
        problem = cls(shape, task, contact, gripper, solve, environment)
        _check_magnitudes(problem, "position" in data["object"])
        return problem


def _task(t: Any) -> Task:
    return Task(
        force_N=t.get("force", [0.0, 0.0, 0.0]),
        moment_Nm=t.get("moment", [0.0, 0.0, 0.0]),
        gravity_mps2=t.get("gravity", [0.0, 0.0, -9.81]),
        maximize_force=t.get("maximize_force"),
        disturbances=t.get("disturbances"),
        disturbance_scale=t.get("disturbance_scale", 1.0),
        disturbance_force_N=t.get("disturbance_force"),
    )


#: keys every object takes besides its size: where it sits in the object frame and its centre of mass
_PLACEMENT_KEYS = ("position", "rpy", "com")
#: a mesh's keys; ``repaired`` is what a result writes (what ``repair = true`` filled), read back as it was
_MESH_KEYS = ("file", "vertices", "faces", "scale", "units", "density", "repair", "bodies", "repaired")


def _object(obj: Any, task: Task, base_dir: Path | None = None) -> Shape:
    """The ``[object]`` table: shape, size (or mesh file), mass (or weight, or density), placement."""
    if not isinstance(obj, dict):
        raise ProblemError("object", f"expected a table of keys, got {obj!r}", value=obj)
    kind = obj.get("shape")
    kinds = (*SIZE_FIELDS, "mesh")
    if not isinstance(kind, str) or kind not in kinds:
        what = "missing; " if kind is None else f"unknown shape {kind!r}; {close_match(kind, kinds)}"
        raise ProblemError("object.shape", f"{what}allowed: {', '.join(kinds)}", value=kind, allowed=kinds)
    own = _MESH_KEYS if kind == "mesh" else SIZE_FIELDS[kind]
    _table("object", obj, ("shape", "mass", "weight", *own, *_PLACEMENT_KEYS), kind, own)
    position = ranged_vector("object.position", obj["position"]) if "position" in obj else None
    rpy = ranged_vector("object.rpy", obj["rpy"]) if "rpy" in obj else None
    com = ranged_vector("object.com", obj["com"]) if "com" in obj else None
    if kind == "mesh":
        return _mesh_object(obj, task, base_dir, position, rpy, com)
    shape = make_shape(kind, _mass(obj, task), **{k: v for k, v in obj.items() if k in SIZE_FIELDS[kind]})
    shape = place(shape, position, rpy)  # the COM moves with it: the shape's centre unless com is given
    if com is not None:
        shape.com_m = com
    return shape


def _mass(obj: Mapping[str, Any], task: Task, density_ok: bool = False) -> float:
    """The mass [kg] from exactly one of ``mass``, ``weight`` (under the task's gravity) or ``density`` (meshes)."""
    given = [k for k in ("mass", "weight", "density") if k in obj]
    if len(given) > 1:
        what = " and ".join(given)
        raise ProblemError("object", f"give one of mass (kg), weight (N) or density (kg/m^3), not {what}")
    if "mass" in obj:
        return ranged("object.mass", obj["mass"])
    if "weight" in obj:
        weight = ranged("object.weight", obj["weight"])
        g = float(np.linalg.norm(task.gravity_mps2))
        if g == 0.0:
            raise ProblemError("object.weight", "a weight needs non-zero gravity; give mass (kg) instead")
        mass = RANGES["object.mass"]
        if not mass.contains(weight / g):
            raise ProblemError(
                "object.weight",
                f"{weight:g} N under gravity of {g:g} m/s^2 is a mass of {weight / g:.4g} kg, outside the "
                f"accepted range of masses: {mass.text}",
                value=weight,
                allowed=mass.text,
            )
        return weight / g
    what = "mass (kg), weight (N) or density (kg/m^3)" if density_ok else "mass (kg) or weight (N)"
    raise ProblemError("object", f"missing {what}; give exactly one")


def _mesh_object(
    obj: Mapping[str, Any],
    task: Task,
    base_dir: Path | None,
    position: FloatArray | None,
    rpy: FloatArray | None,
    com: FloatArray | None,
) -> Shape:
    """``shape = "mesh"``: the file (relative to the problem file), its units or scale, mass or density.

    ``repair = true`` fills holes; ``bodies = "one"`` grasps several bodies that do not touch as one rigid object.
    """
    from ..objects.mesh import UNITS, inline_mesh, load_mesh  # trimesh is loaded only for mesh objects
    from ..objects.solid import BODIES

    inline = "vertices" in obj or "faces" in obj
    if inline == ("file" in obj) or not (inline or isinstance(obj["file"], str)):
        raise ProblemError(
            "object.file",
            'a mesh needs file = "path/to/mesh.stl" (relative to the problem file), or vertices and faces inline',
        )
    if "scale" in obj and "units" in obj:
        raise ProblemError("object", "give scale or units, not both")
    scale = 1.0
    if "units" in obj:
        scale = UNITS[choice("object.units", obj["units"], tuple(UNITS))]
    elif "scale" in obj:
        scale = ranged("object.scale", obj["scale"])
    density = None
    if "density" in obj:
        density = ranged("object.density", obj["density"])
    mass = _mass(obj, task, density_ok=True) if density is None or "mass" in obj or "weight" in obj else None
    repair = boolean("object.repair", obj["repair"]) if "repair" in obj else False
    bodies = choice("object.bodies", obj.get("bodies", "single"), BODIES)
    if "repaired" in obj and not isinstance(obj["repaired"], Mapping):
        raise ProblemError("object.repaired", "expected the table a result writes (holes, faces_added, volume_change)")
    if inline:
        V, F = obj.get("vertices"), obj.get("faces")
        shape = inline_mesh(V, F, scale, mass, density, com, position, rpy, repair=repair, bodies=bodies)
        if "repaired" in obj and shape.solid is not None and shape.solid.repaired is None:
            shape.solid.repaired = dict(obj["repaired"])  # the inline vertices are the repaired solid's already
        return shape
    path = _resolve(Path(obj["file"]), base_dir)
    return load_mesh(path, scale, mass, density, com, position, rpy, repair=repair, bodies=bodies)


def _gripper(gt: Mapping[str, Any], base_dir: Path | None) -> GripperSpec:
    """The ``[gripper]`` table; a preset fills what it leaves out; relative paths resolve against ``base_dir``."""
    filled: dict[str, Any] = {}
    name = gt.get("preset")
    if name is not None:
        p = preset(name)
        filled = {"mjcf" if p.mjcf else "urdf": p.urdf_path(), "root_link": p.root_link, "fingertips": p.fingertips}
    if "mjcf" in filled and "urdf" in gt:
        raise ProblemError("gripper.urdf", f"preset {name!r} is an MJCF hand: give the preset or a urdf")
    mjcf = _mjcf(gt, base_dir) if "mjcf" in gt or "mjcf" not in filled else str(filled["mjcf"])
    urdf = gt.get("urdf", filled.get("urdf", "two_finger"))
    if not isinstance(urdf, str) or not urdf:
        raise ProblemError("gripper.urdf", f"expected a bundled gripper name or a URDF path, got {urdf!r}", value=urdf)
    urdf = _urdf(urdf, base_dir) if mjcf is None else urdf
    tips = gt.get("fingertips", filled.get("fingertips", BUNDLED_GRIPPERS.get(urdf) if mjcf is None else None))
    if tips is None:
        raise ProblemError(
            "gripper.fingertips", "missing; a URDF of your own needs its fingertips (frame names or tables)"
        )
    if isinstance(tips, str) or not isinstance(tips, (list, tuple)) or len(tips) < 2:
        raise ProblemError("gripper.fingertips", f"expected a list of at least 2 fingertips, got {tips!r}", value=tips)
    parsed = [as_fingertip(t, f"gripper.fingertips[{i}]") for i, t in enumerate(tips)]
    if "fingers" in gt:  # a preset's other tips too, when its own fingertips are used
        others = list(preset(name).other_tips) if name is not None and "fingertips" not in gt else []
        parsed = _fingers(gt["fingers"], parsed + others)
    return GripperSpec(
        urdf,
        tuple(parsed),
        package_dirs=_package_dirs(gt.get("package_dirs", ()), base_dir),
        root_link=gt.get("root_link", filled.get("root_link")),
        effort=gt.get("effort", ()),
        stiffness=gt.get("stiffness", ()),
        assignment=gt.get("assignment"),
        preset=name,
        mjcf=mjcf,
        tendon_ends=gt.get("tendon_ends", ()),
    )


def _mjcf(gt: Mapping[str, Any], base_dir: Path | None) -> str | None:
    """``[gripper] mjcf``: the MJCF file's absolute path (not with ``urdf``, nor with a URDF preset), or None."""
    if "mjcf" not in gt:
        return None
    if "preset" in gt and not preset(gt["preset"]).mjcf:
        raise ProblemError("gripper.mjcf", f"preset {gt['preset']!r} is a URDF hand: give the preset or an mjcf")
    value = gt["mjcf"]
    if "urdf" in gt:
        raise ProblemError("gripper.mjcf", "give the hand's urdf or its mjcf, not both")
    if not isinstance(value, str) or not value:
        raise ProblemError("gripper.mjcf", f"expected an MJCF file's path, got {value!r}", value=value)
    path = _resolve(Path(value), base_dir)
    if path.is_dir():
        raise ProblemError("gripper.mjcf", f"{str(path)!r} is a folder, not an MJCF file", value=value)
    return str(path)


def _urdf(urdf: str, base_dir: Path | None) -> str:
    """A bundled gripper's name, or the URDF's absolute path; a preset's name or a folder is told what to write.

    A URDF that does not exist is named when the gripper is loaded (a result file read on another machine
    keeps its problem); one whose name is a preset's, or a folder, is refused here.
    """
    if urdf in BUNDLED_GRIPPERS:
        return urdf
    path = _resolve(Path(urdf), base_dir)
    if path.is_dir():
        raise ProblemError("gripper.urdf", f"{str(path)!r} is a folder, not a URDF file", value=urdf)
    if not path.exists() and Path(urdf).name == urdf and not Path(urdf).suffix:
        if urdf in PRESETS:
            raise ProblemError(
                "gripper.urdf", f'"{urdf}" is a preset, not a URDF file: use preset = "{urdf}"', value=urdf
            )
        near = closest(urdf, PRESETS)
        if near is not None:
            raise ProblemError(
                "gripper.urdf", f'no URDF file {urdf!r}; did you mean the preset: preset = "{near}"?', value=urdf
            )
    return str(path)


def _resolve(path: Path, base_dir: Path | None) -> Path:
    if not path.is_absolute() and base_dir is not None:
        path = base_dir / path
    return path.resolve()


def _package_dirs(value: Any, base_dir: Path | None) -> tuple[str, ...]:
    """``package_dirs``: folders (one, or a list), each of which must exist."""
    items = [value] if isinstance(value, str) else value
    if not isinstance(items, (list, tuple)):
        raise ProblemError("gripper.package_dirs", f"expected a list of folders, got {value!r}", value=value)
    out = []
    for i, d in enumerate(items):
        if not isinstance(d, str) or not d:
            raise ProblemError(f"gripper.package_dirs[{i}]", f"expected a folder, got {d!r}", value=d)
        path = _resolve(Path(d), base_dir)
        if not path.is_dir():
            raise FileMissing(f"gripper.package_dirs[{i}]", f"folder {str(path)!r} does not exist", path=str(path))
        out.append(str(path))
    return tuple(out)


def _fingers(value: Any, tips: list[FingertipSpec]) -> list[FingertipSpec]:
    """The fingertips ``fingers`` picks, by name, in its order."""
    by_name = {t.label: t for t in tips}
    if isinstance(value, str) or not isinstance(value, (list, tuple)) or len(value) < 2:
        raise ProblemError(
            "gripper.fingers", f"expected a list of at least 2 fingertip names, got {value!r}", value=value
        )
    if len(set(map(str, value))) != len(value):
        raise ProblemError("gripper.fingers", f"names must be distinct, got {list(value)!r}", value=list(value))
    for i, v in enumerate(value):
        if v not in by_name:
            raise ProblemError(
                f"gripper.fingers[{i}]",
                f"no fingertip {v!r}; fingertips: {', '.join(by_name)}",
                value=v,
                allowed=tuple(by_name),
            )
    return [by_name[v] for v in value]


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
