"""A hand's description: its fingertips, its coupled joints, and its URDF made ready for Pinocchio.

Fingertips (the ``[gripper] fingertips`` list) come in six kinds:

* ``"link_3.0_tip"`` or ``{ frame = "link_3.0_tip" }``, a plain point: the frame's
  origin (plus ``point``) touches the contact and the force acts there;
* ``{ frame = "link_3.0_tip", radius = 0.012 }`` or ``{ link = "...", point = [...],
  radius = ... }``, a **sphere** tip: the tip's sphere touches the contact, so its
  centre is at ``contact + radius * n`` (``n`` the object's outward normal there),
  and the force acts at the contact point, on the sphere's surface;
* ``{ link = "...", point = [...], radius = ..., axis = [...], length = ... }``, a
  **capsule** tip: the segment ``point +- (length / 2) axis`` (in the link's frame)
  swept by a sphere of ``radius``; the contact may lie anywhere on its surface
  (its side or either end cap): the segment's point ``point + s (length / 2)
  axis``, ``s`` in [-1, 1], is at ``contact + radius * n``, and the force acts at
  the contact;
* ``{ link = "...", point = [...], radii = [a, b, c], rpy = [r, p, y] }``, an
  **ellipsoid** tip centred at ``point`` with semi-axes ``a, b, c`` along its own
  axes, which are the link frame's turned by the URDF angles ``rpy`` [rad]
  (default none); the contact may lie anywhere on its surface: where its outward
  normal is ``-n``, ``c - R A^2 R^T n / |A R^T n|`` (``A = diag(a, b, c)``, ``R``
  its axes in the world), and the force acts there;
* ``{ link = "...", point = [...], normal = [...] }``, a declared **point** with its
  outward normal (in the link's frame): the point touches the contact and the
  normal opposes the object's. With ``cone = deg`` the object's inward normal
  need only lie within ``deg`` degrees of the declared normal (at most
  :data:`MAX_POINT_CONE_DEG`); a point on a finger of fewer than 3 joints, which
  cannot turn its tip to every face, gets :data:`DEFAULT_POINT_CONE_DEG` unless
  its table says otherwise (``cone = 0``: exactly opposed);
* ``{ link = "...", point = [...], normal = [...], size = [w, h] }``, a flat **pad**:
  the ``w`` x ``h`` rectangle centred at ``point`` whose normal opposes the
  object's; the contact may lie anywhere on it. Its first side ``w`` runs along
  ``axis`` (default: the link frame's x, y or z axis least aligned with the
  normal, made orthogonal to it), its second along ``normal x axis``.

An MJCF hand's fingertip may also be one of its geoms, ``{ geom = "..." }``: a
sphere geom becomes a sphere tip, a capsule geom a capsule tip, an ellipsoid geom an
ellipsoid tip, on the geom's body
(:mod:`graspopt.hands.mjcf`); ``frame`` or ``link``, if given, must be that body.

Every table may give a ``name`` (default: the frame or link) that ``fingers``
picks fingertips by. :func:`prepare_urdf` turns a URDF file into the text
Pinocchio parses: ``package://`` and relative mesh paths resolved (a missing
package or mesh is named), and, given a ``root_link``, only the subtree under it
kept, so that a hand is cut out of a whole robot's URDF without editing files.
"""

from __future__ import annotations

import functools
import importlib.metadata
import os
import xml.etree.ElementTree as ET
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import GripperError, ProblemError, UnsupportedJoint, URDFError
from ..rotations import cross
from .validate import ranged, ranged_vector, vector

FloatArray = NDArray[np.float64]

__all__ = [
    "DEFAULT_POINT_CONE_DEG",
    "FINGERTIP_KINDS",
    "MAX_POINT_CONE_DEG",
    "FingertipSpec",
    "MimicJoint",
    "PreparedURDF",
    "default_package_dirs",
    "example_robot_data_dir",
    "prepare_urdf",
    "resolve_mesh",
]

#: the fingertip kinds, see the module docstring
FINGERTIP_KINDS = ("frame", "sphere", "capsule", "ellipsoid", "point", "pad", "geom")
_TIP_KEYS = (
    "name", "frame", "link", "point", "radius", "normal", "size", "axis", "length", "geom", "cone", "radii", "rpy",
)  # fmt: skip
#: a declared point's normal cone [deg] on a finger with fewer than 3 joints, when its table gives no ``cone``
DEFAULT_POINT_CONE_DEG = 20.0
#: the widest normal cone a declared point may state [deg]
MAX_POINT_CONE_DEG = 60.0


def _unit(field: str, value: Any) -> tuple[float, float, float]:
    v = vector(field, value)
    n = float(np.linalg.norm(v))
    if n < 1e-9:
        raise ProblemError(field, f"expected a non-zero direction, got {list(value)!r}", value=value)
    return (float(v[0] / n), float(v[1] / n), float(v[2] / n))


@dataclass(frozen=True)
class FingertipSpec:
    """One fingertip of a hand (see the module docstring for the kinds).

    Attributes:
        kind: ``frame``, ``sphere``, ``capsule``, ``ellipsoid``, ``point``, ``pad``, or ``geom`` (an MJCF hand's
            geom, which loading the hand turns into a sphere, capsule or ellipsoid tip).
        frame: the frame it is fixed to (``""`` when given by ``link``).
        link: the link it is fixed to (``""`` when given by ``frame``).
        point_m: the tip's reference point in that frame [m]: the plain point, the
            sphere's, capsule's or ellipsoid's centre, the declared point or the pad's centre.
        radius_m: the sphere's or capsule's radius [m] (0 for the other kinds).
        normal: unit outward normal of a point or pad in that frame (None otherwise).
        size_m: a pad's ``(w, h)`` [m] (None otherwise).
        axis: the direction of a pad's ``w`` side (None: chosen as documented), or of a capsule's segment.
        length_m: a capsule's segment length [m] (0 for the other kinds).
        geom: a ``geom`` tip's MJCF geom (``""`` for the other kinds).
        cone_deg: a point's normal cone [deg] as its table states it (None: the default, see
            :data:`DEFAULT_POINT_CONE_DEG`; None for the other kinds).
        name: the label ``fingers`` uses (default: the frame or link).
        radii_m: an ellipsoid's semi-axes ``(a, b, c)`` along its own axes [m] (None for the other kinds).
        rpy_rad: an ellipsoid's axes in that frame as URDF roll, pitch, yaw [rad] (None: the frame's own).
    """

    kind: str = "frame"
    frame: str = ""
    link: str = ""
    point_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    radius_m: float = 0.0
    normal: tuple[float, float, float] | None = None
    size_m: tuple[float, float] | None = None
    axis: tuple[float, float, float] | None = None
    length_m: float = 0.0
    name: str = ""
    geom: str = ""
    cone_deg: float | None = None
    radii_m: tuple[float, float, float] | None = None
    rpy_rad: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        if self.kind == "capsule" and self.axis is not None:  # a unit axis, as parsed (an MJCF geom's to 1e-16)
            n = float(np.linalg.norm(self.axis))
            if n > 0:
                object.__setattr__(self, "axis", tuple(float(a / n) for a in self.axis))
        if self.kind not in FINGERTIP_KINDS:
            raise ProblemError("gripper.fingertips", f"unknown fingertip kind {self.kind!r}", allowed=FINGERTIP_KINDS)
        if (self.kind == "geom") != bool(self.geom):
            raise ProblemError("gripper.fingertips", f"inconsistent {self.kind} fingertip (geom {self.geom!r})")
        if (self.frame and self.link) or not (self.frame or self.link or self.geom):
            raise ProblemError("gripper.fingertips", "a fingertip is fixed to exactly one frame or one link")
        rounded, capsule = self.kind in ("sphere", "capsule"), self.kind == "capsule"
        if (
            rounded != (self.radius_m > 0)
            or (self.kind in ("point", "pad")) != (self.normal is not None)
            or capsule != (self.length_m > 0)
            or (capsule and self.axis is None)
        ):
            raise ProblemError("gripper.fingertips", f"inconsistent {self.kind} fingertip on {self.where!r}")
        ellipsoid = self.kind == "ellipsoid"
        if ellipsoid != (self.radii_m is not None) or (self.rpy_rad is not None and not ellipsoid):
            raise ProblemError("gripper.fingertips", f"only an ellipsoid tip has radii and rpy ({self.where!r})")
        if ellipsoid and not all(r > 0 for r in self.radii_m or ()):
            raise ProblemError(
                "gripper.fingertips", f"an ellipsoid's radii are > 0 ({self.where!r})", value=self.radii_m
            )
        if (self.kind == "pad") != (self.size_m is not None):
            raise ProblemError("gripper.fingertips", f"a pad needs a size, and only a pad has one ({self.where!r})")
        if self.cone_deg is not None and (self.kind != "point" or not 0.0 <= self.cone_deg <= MAX_POINT_CONE_DEG):
            raise ProblemError(
                "gripper.fingertips",
                f"a normal cone is a declared point's, from 0 to {MAX_POINT_CONE_DEG:g} deg ({self.where!r})",
                value=self.cone_deg,
            )

    @property
    def where(self) -> str:
        """The frame or link the tip is fixed to (a ``geom`` tip not yet loaded: its geom)."""
        return self.frame or self.link or self.geom

    @property
    def label(self) -> str:
        """The name ``fingers`` and the results use (a geom tip: its geom's by default)."""
        return self.name or self.geom or self.where

    @classmethod
    def parse(cls, field: str, value: Any) -> FingertipSpec:
        """A fingertip from a frame name or a table; a bad one raises :class:`ProblemError` naming ``field``."""
        if isinstance(value, str):
            if not value:
                raise ProblemError(field, "expected a frame name, got ''", value=value)
            return cls(frame=value)
        if not isinstance(value, Mapping):
            raise ProblemError(field, f"expected a frame name or a table, got {value!r}", value=value)
        for key in value:
            if key not in _TIP_KEYS:
                raise ProblemError(f"{field}.{key}", f"unknown key; allowed: {', '.join(_TIP_KEYS)}", allowed=_TIP_KEYS)
        names = {k: value[k] for k in ("name", "frame", "link", "geom") if k in value}
        for k, v in names.items():
            if not isinstance(v, str) or not v:
                raise ProblemError(f"{field}.{k}", f"expected a non-empty name, got {v!r}", value=v)
        if "geom" in value:
            return cls._geom_tip(field, value)
        if ("frame" in value) == ("link" in value):
            raise ProblemError(field, "give the frame or the link the fingertip is fixed to (one of them)")
        return cls._from_table(field, value)

    @classmethod
    def _from_table(cls, field: str, t: Mapping[str, Any]) -> FingertipSpec:
        pt = np.zeros(3)
        if "point" in t:
            pt = ranged_vector(f"{field}.point", t["point"], 3, "gripper.fingertips[i].point")
        common: dict[str, Any] = {
            "frame": t.get("frame", ""),
            "link": t.get("link", ""),
            "point_m": (float(pt[0]), float(pt[1]), float(pt[2])),
            "name": t.get("name", ""),
        }
        if "cone" in t and ("normal" not in t or "radius" in t):
            raise ProblemError(f"{field}.cone", "only a declared point (a normal, no size) has a normal cone")
        if "radii" in t or "rpy" in t:
            return cls._ellipsoid(field, t, common)
        if "radius" in t:
            return cls._rounded(field, t, common)
        if "length" in t:
            raise ProblemError(f"{field}.length", "only a capsule tip (with a radius and an axis) has a length")
        if "normal" not in t:
            if "size" in t or "axis" in t:
                raise ProblemError(f"{field}.normal", "missing; a pad (size, axis) needs its outward normal")
            return cls(kind="frame", **common)
        normal = _unit(f"{field}.normal", t["normal"])
        if "size" not in t:
            if "axis" in t:
                raise ProblemError(f"{field}.axis", "only a pad (with a size) has an axis")
            return cls(kind="point", normal=normal, cone_deg=_cone(f"{field}.cone", t), **common)
        if "cone" in t:
            raise ProblemError(f"{field}.cone", "only a declared point (a normal, no size) has a normal cone")
        size = ranged_vector(f"{field}.size", t["size"], 2, "gripper.fingertips[i].size")
        axis = None
        if "axis" in t:
            axis = _unit(f"{field}.axis", t["axis"])
            if abs(float(np.dot(axis, normal))) > 1 - 1e-6:
                raise ProblemError(f"{field}.axis", "must not be parallel to the normal", value=t["axis"])
        return cls(kind="pad", normal=normal, size_m=(float(size[0]), float(size[1])), axis=axis, **common)

    @classmethod
    def _geom_tip(cls, field: str, t: Mapping[str, Any]) -> FingertipSpec:
        """An MJCF geom's tip: its geom, a name, and at most its body as ``frame`` or ``link``."""
        extra = sorted(set(t) - {"geom", "name", "frame", "link"})
        if extra:
            raise ProblemError(f"{field}.{extra[0]}", "a geom tip takes its shape from the geom: give no " + extra[0])
        if "frame" in t and "link" in t:
            raise ProblemError(field, "give the frame or the link the fingertip is fixed to (one of them)")
        return cls(kind="geom", geom=t["geom"], frame=t.get("frame", ""), link=t.get("link", ""),
                   name=t.get("name", ""))  # fmt: skip

    @classmethod
    def _rounded(cls, field: str, t: Mapping[str, Any], common: dict[str, Any]) -> FingertipSpec:
        """A sphere tip (``radius``) or a capsule tip (``radius``, ``axis``, ``length``)."""
        if "normal" in t or "size" in t:
            raise ProblemError(field, "a sphere or capsule tip (radius) has no normal or size")
        radius = ranged(f"{field}.radius", t["radius"], "gripper.fingertips[i].radius")
        if "axis" not in t and "length" not in t:
            return cls(kind="sphere", radius_m=radius, **common)
        if "axis" not in t or "length" not in t:
            raise ProblemError(field, "a capsule tip needs both its axis and its length (besides its radius)")
        axis = _unit(f"{field}.axis", t["axis"])
        length = ranged(f"{field}.length", t["length"], "gripper.fingertips[i].length")
        return cls(kind="capsule", radius_m=radius, axis=axis, length_m=length, **common)

    @classmethod
    def _ellipsoid(cls, field: str, t: Mapping[str, Any], common: dict[str, Any]) -> FingertipSpec:
        """An ellipsoid tip (``radii``, optionally ``rpy``)."""
        extra = sorted(set(t) & {"radius", "normal", "size", "axis", "length", "cone"})
        if extra:
            raise ProblemError(f"{field}.{extra[0]}", "an ellipsoid tip (radii, rpy) has no " + extra[0])
        if "radii" not in t:
            raise ProblemError(f"{field}.radii", "missing; an ellipsoid tip (rpy) needs its three semi-axes")
        radii = ranged_vector(f"{field}.radii", t["radii"], 3, "gripper.fingertips[i].radii")
        rpy = None
        if "rpy" in t:
            angles = ranged_vector(f"{field}.rpy", t["rpy"], 3, "gripper.fingertips[i].rpy")
            rpy = (float(angles[0]), float(angles[1]), float(angles[2]))
        return cls(kind="ellipsoid", radii_m=(float(radii[0]), float(radii[1]), float(radii[2])), rpy_rad=rpy,
                   **common)  # fmt: skip

    @property
    def rotation(self) -> FloatArray:
        """The tip's own axes in its frame (an ellipsoid's, from :attr:`rpy_rad`; the identity otherwise)."""
        from ..rotations import rotation_rpy

        return np.eye(3) if self.rpy_rad is None else rotation_rpy(np.asarray(self.rpy_rad, float))

    def pad_axes(self) -> tuple[FloatArray, FloatArray]:
        """A pad's (or point's) in-plane unit axes ``(u, v)`` in its frame: ``u`` along ``w``, ``v = n x u``."""
        if self.normal is None:
            raise GripperError(f"gripper.fingertips: {self.label!r} is a {self.kind} tip, without a surface normal")
        n = np.asarray(self.normal)
        a = np.asarray(self.axis) if self.axis is not None else np.eye(3)[int(np.argmin(np.abs(n)))]
        u = a - float(a @ n) * n
        u = u / np.linalg.norm(u)
        return u, cross(n, u)

    def to_value(self) -> str | dict[str, Any]:
        """The problem file's entry: a plain frame as its name, else a table."""
        if self.kind == "frame" and self.frame and not self.name and not any(self.point_m):
            return self.frame
        out: dict[str, Any] = {"name": self.name} if self.name else {}
        if self.kind == "geom":
            return {**out, "geom": self.geom, **({"frame": self.frame} if self.frame else {}),
                    **({"link": self.link} if self.link else {})}  # fmt: skip
        out["frame" if self.frame else "link"] = self.where
        if any(self.point_m) or self.link:
            out["point"] = list(self.point_m)
        if self.kind in ("sphere", "capsule"):
            out["radius"] = self.radius_m
        if self.kind == "capsule":
            out["length"] = self.length_m
        if self.normal is not None:
            out["normal"] = list(self.normal)
        if self.size_m is not None:
            out["size"] = list(self.size_m)
        if self.axis is not None:
            out["axis"] = list(self.axis)
        if self.cone_deg is not None:
            out["cone"] = self.cone_deg
        if self.radii_m is not None:
            out["radii"] = list(self.radii_m)
        if self.rpy_rad is not None:
            out["rpy"] = list(self.rpy_rad)
        return out


def _cone(field: str, t: Mapping[str, Any]) -> float | None:
    """A declared point's ``cone`` [deg] (None when its table gives none)."""
    if "cone" not in t:
        return None
    v = t["cone"]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0.0 <= float(v) <= MAX_POINT_CONE_DEG:
        raise ProblemError(field, f"expected an angle from 0 to {MAX_POINT_CONE_DEG:g} deg, got {v!r}", value=v)
    return float(v)


def as_fingertip(value: str | FingertipSpec, field: str = "gripper.fingertips") -> FingertipSpec:
    """A :class:`FingertipSpec` from a frame name (or itself)."""
    return value if isinstance(value, FingertipSpec) else FingertipSpec.parse(field, value)


#: a joint without a stiffness of its own reaches its effort this far off its setpoint [rad] (a prismatic one [m]):
#: the default joint stiffness of passive holds (graspopt.holds.stiffness) and of an MJCF hand's motors
DEFAULT_DEFLECTION_RAD, DEFAULT_DEFLECTION_M = 0.1, 0.05


def default_deflections(prismatic: Any, nq: int) -> NDArray[np.float64]:
    """Per joint, the deflection at which the default stiffness reaches the effort: 0.1 rad, or 5 cm prismatic.

    Args:
        prismatic: (nq,) which joints are prismatic (None: none).
        nq: the number of joints.
    """
    mask = np.zeros(nq, bool) if prismatic is None else np.asarray(prismatic, bool)
    return np.where(mask, DEFAULT_DEFLECTION_M, DEFAULT_DEFLECTION_RAD)


@dataclass(frozen=True)
class MimicJoint:
    """A joint coupled to another: ``q[name] = multiplier * q[master] + offset``.

    Attributes:
        name: the coupled (mimic) joint.
        master: the joint it follows (the actuated one).
        multiplier: the coupling ratio.
        offset: the coupling offset [rad] or [m].
    """

    name: str
    master: str
    multiplier: float = 1.0
    offset: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        return {"joint": self.master, "multiplier": self.multiplier, "offset": self.offset}


# -- the URDF as Pinocchio reads it ------------------------------------------------------------------


@functools.lru_cache(maxsize=1)
def example_robot_data_dir() -> Path | None:
    """The ``robots`` folder of the installed example-robot-data wheel (``graspopt[hands]``), or None."""
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        return None
    robots = Path(str(dist.locate_file("cmeel.prefix/share/example-robot-data/robots")))
    return robots if robots.is_dir() else None


def default_package_dirs(urdf_path: Path) -> list[Path]:
    """Where ``package://`` URIs are looked for by default: the folders above the URDF, then example-robot-data.

    A folder ``D`` serves ``package://pkg/rest`` as ``D/pkg/rest`` (or ``D/rest`` when
    ``D`` is itself named ``pkg``). example-robot-data's URDFs name their meshes
    ``package://example-robot-data/robots/...``, served by its ``share`` folder.
    """
    dirs = list(Path(urdf_path).resolve().parent.parents)
    dirs.insert(0, Path(urdf_path).resolve().parent)
    robots = example_robot_data_dir()
    if robots is not None:
        dirs += [robots.parent.parent, robots]
    dirs += [Path(p) for p in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep) if p]
    return list(dict.fromkeys(dirs))


def resolve_mesh(filename: str, urdf_dir: Path, package_dirs: Sequence[Path], where: str = "") -> Path:
    """The file of a URDF mesh reference (``package://``, ``file://``, absolute or relative to the URDF).

    Raises:
        URDFError: no package folder of that name, or no such mesh (naming what was searched).
    """
    of = f" of {where}" if where else ""
    if filename.startswith("package://"):
        pkg, _, rest = filename[len("package://") :].partition("/")
        roots = [d / pkg for d in package_dirs if (d / pkg).is_dir()] + [d for d in package_dirs if d.name == pkg]
        if not roots:
            searched = ", ".join(str(d) for d in package_dirs) or "nothing"
            raise URDFError(
                f"gripper.package_dirs: package {pkg!r} of mesh {filename!r}{of} not found; searched {searched}",
                field="gripper.package_dirs",
            )
        for root in roots:
            if (root / rest).is_file():
                return (root / rest).resolve()
        raise URDFError(
            f"gripper.urdf: mesh {filename!r}{of} not found in package {pkg!r} ({', '.join(map(str, roots))})",
        )
    path = Path(filename[len("file://") :] if filename.startswith("file://") else filename)
    path = path if path.is_absolute() else urdf_dir / path
    if not path.is_file():
        raise URDFError(f"gripper.urdf: mesh {filename!r}{of} not found ({path})")
    return path.resolve()


@dataclass(frozen=True)
class PreparedURDF:
    """A URDF made ready for Pinocchio.

    Attributes:
        xml: the URDF text (meshes as absolute paths; the subtree under ``root_link``).
        path: the source file.
        root_link: the hand's root link (the floating base).
        links: the links kept.
        joints: the joints kept, by name: their type.
        mimic: the coupled joints.
        package_dirs: the folders ``package://`` was resolved against.
        cut: whether the hand is a part of the URDF (its root link is not the URDF's).
    """

    xml: str
    path: Path
    root_link: str
    links: tuple[str, ...]
    joints: dict[str, str]
    mimic: tuple[MimicJoint, ...]
    package_dirs: tuple[Path, ...]
    cut: bool = False


def _parse(path: Path) -> ET.Element:
    if path.is_dir():
        raise URDFError(f"gripper.urdf: {str(path)!r} is a folder, not a URDF file", path=str(path))
    if not path.is_file():
        raise URDFError(f"gripper.urdf: URDF file {str(path)!r} does not exist", path=str(path))
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise URDFError(f"gripper.urdf: cannot parse {str(path)!r} as XML ({exc})", path=str(path)) from None
    if root.tag != "robot":
        raise URDFError(f"gripper.urdf: {str(path)!r} is not a URDF (its root element is <{root.tag}>)", path=str(path))
    return root


def _endpoint(joint: ET.Element, tag: str) -> str:
    el = joint.find(tag)
    if el is None or not el.get("link"):
        raise URDFError(f"gripper.urdf: joint {joint.get('name', '?')!r} has no <{tag} link=...>")
    return str(el.get("link"))


def _subtree(robot: ET.Element, root_link: str | None) -> tuple[str, list[str], list[ET.Element]]:
    """``(root link, links under it, joints under it)``; the URDF's own root when ``root_link`` is None."""
    links = [str(link.get("name")) for link in robot.findall("link")]
    joints = robot.findall("joint")
    children: dict[str, list[ET.Element]] = {}
    for j in joints:
        children.setdefault(_endpoint(j, "parent"), []).append(j)
    if root_link is None:
        child_links = {_endpoint(j, "child") for j in joints}
        roots = [name for name in links if name not in child_links]
        if len(roots) != 1:
            raise URDFError(f"gripper.urdf: expected one root link, found {roots}; set gripper.root_link")
        root_link = roots[0]
    elif root_link not in links:
        raise GripperError(
            f"gripper.root_link: link {root_link!r} not found; links: {', '.join(sorted(links))}",
            field="gripper.root_link",
        )
    kept, kept_joints, todo = [root_link], [], [root_link]
    while todo:
        for j in children.get(todo.pop(), []):
            child = _endpoint(j, "child")
            if child in kept:  # a link reached twice: the joints make a loop, not a tree
                raise URDFError(
                    f"gripper.urdf: link {child!r} is reached twice (joint {j.get('name', '?')!r}): "
                    "the joints do not form a tree"
                )
            kept_joints.append(j)
            kept.append(child)
            todo.append(child)
    return root_link, kept, kept_joints


def _mimic(joints: Iterable[ET.Element]) -> tuple[MimicJoint, ...]:
    """The ``<mimic>`` couplings of the kept joints; a master outside them is refused."""
    names = {str(j.get("name")) for j in joints}
    out = []
    for j in joints:
        m = j.find("mimic")
        if m is None:
            continue
        master = m.get("joint", "")
        if master not in names:
            raise UnsupportedJoint(
                f"gripper.urdf: joint {j.get('name')!r} mimics {master!r}, which is not part of the hand",
                joints=[str(j.get("name"))],
            )
        try:
            out.append(
                MimicJoint(str(j.get("name")), master, float(m.get("multiplier", 1.0)), float(m.get("offset", 0.0)))
            )
        except ValueError:
            raise URDFError(f"gripper.urdf: joint {j.get('name')!r} has a malformed <mimic>") from None
    return tuple(out)


def prepare_urdf(
    path: str | Path, package_dirs: Sequence[str | Path] = (), root_link: str | None = None
) -> PreparedURDF:
    """The URDF text Pinocchio parses: meshes resolved, cut at ``root_link``.

    Args:
        path: the URDF file.
        package_dirs: folders searched first for ``package://`` URIs (then :func:`default_package_dirs`).
        root_link: the link whose subtree is the hand (None: the URDF's root).

    Raises:
        URDFError: a missing or unparsable file, a missing package or mesh.
        GripperError: an unknown root link.
        UnsupportedJoint: a coupled joint whose master is not in the hand.
    """
    path = Path(path).resolve()
    robot = _parse(path)
    dirs = tuple(dict.fromkeys([Path(d).resolve() for d in package_dirs] + default_package_dirs(path)))
    root, links, joints = _subtree(robot, root_link)
    keep = set(links)
    out = ET.Element("robot", dict(robot.attrib))
    out.extend(m for m in robot.findall("material"))
    for link in robot.findall("link"):
        if link.get("name") in keep:
            out.append(link)
            for kind in ("visual", "collision"):
                for el in link.findall(kind):
                    for mesh in el.iter("mesh"):
                        where = f"link {link.get('name')!r} ({kind})"
                        mesh.set("filename", str(resolve_mesh(mesh.get("filename", ""), path.parent, dirs, where)))
    out.extend(joints)
    return PreparedURDF(
        xml=ET.tostring(out, encoding="unicode"),
        path=path,
        root_link=root,
        links=tuple(links),
        joints={str(j.get("name")): str(j.get("type")) for j in joints},
        mimic=_mimic(joints),
        package_dirs=dirs,
        cut=len(links) < len(robot.findall("link")),
    )
