"""Hands that work out of the box: ``[gripper] preset = "allegro_right"``.

A preset fills the ``[gripper]`` table's ``urdf``, ``root_link`` and
``fingertips``; keys given next to it override what it fills (``fingers``
picks a subset of its fingertips by name). All but ``two_finger`` (the paper's
hand, bundled) use the URDFs of the ``example-robot-data`` wheel
(``pip install graspopt[hands]``); their ``package://`` meshes resolve against
its own folder.

How each fingertip was measured, from the URDF's own collision geometry:

* **Allegro** (right and left): each finger's ``link_*_tip`` link carries one
  collision sphere of radius 12 mm centred on the link's origin (its visual
  mesh spans the same +-12 mm), so the tip is the sphere ``{frame, radius =
  0.012}``.
* **G1 Dex3** (cut out of ``g1_29dof_with_hand_rev_1_0.urdf`` at
  ``*_hand_palm_link``): the distal links are meshes without a tip frame, and a
  pinch uses their palmar side, which is curved (about 50 mm along the finger,
  less across it), not their ends. The tip is the sphere whose support function
  best matches the collision mesh's (least squares over the directions within
  15 degrees of the palmar normal tilted 10 degrees towards the end): radius
  49.9 mm, centred 25.3 mm along the finger from the joint and 41.4 mm behind
  its palmar side (``+x`` is along index and middle, ``-y``/``+y`` along the
  left/right thumb). Within the touch cone that gives (the contact directions
  where the mesh stays within 0.4 mm of the sphere either way, about 12 degrees
  about the palmar normal) the contact lies on the palmar patch 10-45 mm from
  the joint; the end of the finger is not a tip in this preset. A ball wider
  than those tips reach (60 mm) rests on the inner palmar edges of the index's
  and middle's knuckles (the meshes' edges at ``y = -+7 mm``, ``z`` -12.9 and
  +13.1 mm on the left hand, -13.1 and +12.9 mm on the right, 17 mm from the
  joint) and on the thumb's palmar pad (a hull vertex 41.3 mm from its joint):
  the preset's ``other_tips`` ``thumb_pad``, ``index_edge``, ``middle_edge``,
  declared points with normals tilted 31 degrees inwards (cones of 10 and 20
  degrees), which ``fingers`` picks.
* **Panda hand** (cut out of ``panda.urdf`` at ``panda_hand``; the second finger
  is the first's mimic): each finger's "rubber tip" collision box (17.5 x 15.2 x
  18.5 mm at ``(0, +-7.58, 45.25) mm``) gives a flat pad: its inner face, 17.5 mm
  (along x) by 18.5 mm (along z), at ``y = +-0.02 mm``, normal towards the other
  finger. The jaw opens 0 to 80 mm.
* **Baxter electric gripper** (cut out of ``baxter.urdf`` at
  ``left_gripper_base_link``; the right finger is the left's mimic with
  multiplier -1): the tip boxes (42 x 6.5 x 37 mm) of the "standard narrow"
  fingers give flat pads on their inner faces, 42 mm (x) by 37 mm (z), at
  ``y = -+7.75 mm`` of ``l_gripper_*_finger_tip``; the pads are 16 to 57.7 mm apart.
* **Shadow hand** (right; gymnasium-robotics' ``hand/reach.xml``, an MJCF read by
  :mod:`graspopt.hands.mjcf`, cut at ``robot0:palm``, so the two wrist joints are
  left out): each distal link's collision capsule (radius 7.05 mm, the thumb's
  9.18 mm) ends in a sphere 24 mm (26 mm) from the joint along ``z``: that sphere
  is the tip. The distal joints follow the middle ones through the
  ``T_*J1c`` tendons, at the end of their +-0.14 rad of play that holds them
  flexed (``J0 = 1.142 J1 - 0.142``, flexing torque only: :mod:`graspopt.hands.mjcf`).
* **Adroit hand** (right; gymnasium-robotics' ``adroit_hand/adroit_relocate.xml``,
  cut at ``palm``: the arm's and the wrist's joints, the ball, target and table
  left out): the tips are the distal links' collision capsules ``C_*distal``
  (``{ geom = ... }``: radius 7.05 mm, the thumb's 9.18 mm), the contact
  anywhere on them. Every finger joint has an actuator of its own; the distal
  tendons ``T_*J1c`` (``|0.00705 J0 - 0.00805 J1| <= 0.001``, over two actuated
  joints) are joint-space inequalities.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from ..errors import ProblemError
from .hand import FingertipSpec, example_robot_data_dir
from .validate import close_match

FloatArray = NDArray[np.float64]

__all__ = ["PRESETS", "HandPreset", "fit_sphere", "gymnasium_robotics_assets", "hands_table", "preset", "presets"]


@dataclass(frozen=True)
class HandPreset:
    """A hand graspopt knows.

    Attributes:
        name: the preset's name.
        description: one line about the hand.
        urdf: ``two_finger`` (bundled) or the URDF's path inside example-robot-data's ``robots`` folder.
        root_link: where the hand is cut out of the URDF (None: its root).
        fingertips: the fingertips, named.
        mjcf: the hand is an MJCF file of gymnasium-robotics' assets (``urdf`` is its path there).
        other_tips: more named fingertips, for other grasps, that ``fingers`` may pick besides
            :attr:`fingertips` (not used unless named).
    """

    name: str
    description: str
    urdf: str
    root_link: str | None
    fingertips: tuple[FingertipSpec, ...]
    mjcf: bool = False
    other_tips: tuple[FingertipSpec, ...] = ()

    @property
    def bundled(self) -> bool:
        """Whether the URDF ships with graspopt (else with example-robot-data or gymnasium-robotics)."""
        return self.urdf == "two_finger"

    def urdf_path(self) -> str:
        """The URDF's (or the MJCF's) absolute path (``two_finger`` for the bundled hand).

        Raises:
            ProblemError: example-robot-data (gymnasium-robotics for an MJCF hand) is not installed.
        """
        if self.bundled:
            return self.urdf
        folder, what, extra = (
            (gymnasium_robotics_assets(), "gymnasium-robotics' assets", "mjcf-hands")
            if self.mjcf
            else (example_robot_data_dir(), "the example-robot-data wheel", "hands")
        )
        if folder is None:
            raise ProblemError(
                "gripper.preset", f"{self.name!r} needs {what}: pip install 'graspopt[{extra}]'", value=self.name
            )
        return str(folder / self.urdf)


def _sphere(name: str, frame: str, radius_m: float) -> FingertipSpec:
    return FingertipSpec(kind="sphere", frame=frame, radius_m=radius_m, name=name)


def _link_sphere(name: str, link: str, centre_m: tuple[float, float, float], radius_m: float) -> FingertipSpec:
    return FingertipSpec(kind="sphere", link=link, point_m=centre_m, radius_m=radius_m, name=name)


def _pad(
    name: str, link: str, point_m: tuple[float, float, float], sign: float, size_m: tuple[float, float]
) -> FingertipSpec:
    """A pad whose normal is ``sign * y`` of its link and whose ``w`` side runs along x."""
    return FingertipSpec(
        kind="pad", link=link, point_m=point_m, normal=(0.0, sign, 0.0), size_m=size_m, axis=(1.0, 0.0, 0.0), name=name
    )


def _allegro(side: str) -> HandPreset:
    tips = (("thumb", "15.0"), ("index", "3.0"), ("middle", "7.0"), ("ring", "11.0"))
    return HandPreset(
        f"allegro_{side}",
        f"Wonik Allegro hand ({side}), 16 joints, four fingers with 12 mm sphere tips",
        f"allegro_hand_description/urdf/allegro_{side}_hand.urdf",
        None,
        tuple(_sphere(n, f"link_{k}_tip", 0.012) for n, k in tips),
    )


#: Dex3's palmar tip sphere (see the module docstring): radius, centre along the finger, centre behind the palm side [m]
DEX3_TIP_RADIUS_M = 0.0499
_DEX3_ALONG_M, _DEX3_BEHIND_M = 0.0253, 0.0414


def _point(name: str, link: str, point_m: tuple[float, float, float], normal: tuple[float, float, float],
           cone_deg: float) -> FingertipSpec:  # fmt: skip
    n = np.asarray(normal, float) / np.linalg.norm(normal)
    return FingertipSpec(kind="point", link=link, point_m=point_m, normal=(float(n[0]), float(n[1]), float(n[2])),
                         cone_deg=cone_deg, name=name)  # fmt: skip


def _dex3(side: str) -> HandPreset:
    s = 1.0 if side == "left" else -1.0  # the right hand is the left one mirrored in y
    thumb = (-_DEX3_BEHIND_M, -s * _DEX3_ALONG_M, 0.0)  # along -s y, palm side +x
    finger = (_DEX3_ALONG_M, s * _DEX3_BEHIND_M, 0.0)  # along +x, palm side -s y
    tips = (
        _link_sphere("thumb", f"{side}_hand_thumb_2_link", thumb, DEX3_TIP_RADIUS_M),
        _link_sphere("index", f"{side}_hand_index_1_link", finger, DEX3_TIP_RADIUS_M),
        _link_sphere("middle", f"{side}_hand_middle_1_link", finger, DEX3_TIP_RADIUS_M),
    )
    # the knuckle's inner palmar edges (index and middle) and a point of the thumb's palmar pad: where a ball too
    # wide for the palmar tips rests (module docstring); the meshes' edges lie at z -12.9 / +13.1 mm on the left
    # hand, -13.1 / +12.9 mm on the right
    inner = (-0.0129, 0.0131) if side == "left" else (-0.0131, 0.0129)
    edges = (
        _point("thumb_pad", f"{side}_hand_thumb_2_link", (0.00611, -s * 0.04133, -0.00039 if s > 0 else -0.00049),
               (0.96, -s * 0.28, 0.0), 10.0),
        _point("index_edge", f"{side}_hand_index_1_link", (0.0170, -s * 0.0070, inner[0]), (0.0, -s * 0.8571, -0.5151),
               20.0),
        _point("middle_edge", f"{side}_hand_middle_1_link", (0.0171, -s * 0.0070, inner[1]), (0.0, -s * 0.8571, 0.5151),
               20.0),
    )  # fmt: skip
    return HandPreset(
        f"dex3_{side}",
        f"Unitree Dex3-1 hand ({side}) of the G1 humanoid, 7 joints, three fingers (palmar tips)",
        "g1_description/urdf/g1_29dof_with_hand_rev_1_0.urdf",
        f"{side}_hand_palm_link",
        tips,
        other_tips=edges,
    )


def gymnasium_robotics_assets() -> Path | None:
    """The ``envs/assets`` folder of the installed gymnasium-robotics (``graspopt[mjcf-hands]``), or None.

    Found without importing the package (which would import gymnasium).
    """
    import importlib.util

    spec = importlib.util.find_spec("gymnasium_robotics")
    if spec is None or not spec.submodule_search_locations:
        return None
    assets = Path(next(iter(spec.submodule_search_locations))) / "envs" / "assets"
    return assets if assets.is_dir() else None


def _shadow() -> HandPreset:
    """The Shadow hand (right) of gymnasium-robotics' hand environments, cut at its palm (module docstring)."""
    ends = (("ff", "ffdistal"), ("mf", "mfdistal"), ("rf", "rfdistal"), ("lf", "lfdistal"))
    fingers = [_link_sphere(n, f"robot0:{link}", (0.0, 0.0, 0.024), 0.00705) for n, link in ends]
    tips = (_link_sphere("th", "robot0:thdistal", (0.0, 0.0, 0.026), 0.00918), *fingers)
    return HandPreset(
        "shadow_right",
        "Shadow dexterous hand (right, MJCF of gymnasium-robotics), 22 joints below the palm, 18 actuated",
        "hand/reach.xml",
        "robot0:palm",
        tips,
        mjcf=True,
    )


def _adroit() -> HandPreset:
    """The Adroit hand (right) of gymnasium-robotics' Adroit environments, cut at its palm (module docstring)."""
    tips = tuple(FingertipSpec(kind="geom", geom=f"C_{n}distal", name=n) for n in ("th", "ff", "mf", "rf", "lf"))
    return HandPreset(
        "adroit_right",
        "Adroit hand (right, MJCF of gymnasium-robotics' Adroit tasks), the Shadow hand's kinematics with an "
        "actuator on every finger joint, cut at its palm",
        "adroit_hand/adroit_relocate.xml",
        "palm",
        tips,
        mjcf=True,
    )


#: every preset, by name
#: the paper's hand ends its distal links in spheres of the link radius (3 mm) centred on the tip frames
#: (graspopt.hands.two_finger.two_finger_urdf, tip="round")
TWO_FINGER_TIPS = tuple(FingertipSpec(kind="sphere", frame=f, radius_m=0.003) for f in ("finger_1_tip", "finger_2_tip"))

PRESETS: dict[str, HandPreset] = {
    p.name: p
    for p in (
        _allegro("right"),
        _allegro("left"),
        HandPreset(
            "panda_hand",
            "Franka Emika Panda parallel gripper, one actuated (mimic-coupled) prismatic joint, 0-80 mm",
            "panda_description/urdf/panda.urdf",
            "panda_hand",
            (
                _pad("left", "panda_leftfinger", (0.0, -0.00002, 0.04525), -1.0, (0.0175, 0.0185)),
                _pad("right", "panda_rightfinger", (0.0, 0.00002, 0.04525), 1.0, (0.0175, 0.0185)),
            ),
        ),
        _dex3("left"),
        _dex3("right"),
        HandPreset(
            "baxter_gripper",
            "Rethink Baxter electric parallel gripper (left arm), standard narrow fingers, 16-58 mm",
            "baxter_description/urdf/baxter.urdf",
            "left_gripper_base_link",
            (
                _pad("left", "l_gripper_l_finger_tip", (0.0, -0.00775, -0.015), -1.0, (0.042, 0.037)),
                _pad("right", "l_gripper_r_finger_tip", (0.0, 0.00775, -0.015), 1.0, (0.042, 0.037)),
            ),
        ),
        _shadow(),
        _adroit(),
        HandPreset(
            "two_finger",
            "the paper's two-finger hand (bundled), 6 joints, 3 mm sphere tips on the distal links' ends",
            "two_finger",
            None,
            TWO_FINGER_TIPS,
        ),
    )
}


def presets() -> list[HandPreset]:
    """Every preset, in the order :func:`hands_table` lists them."""
    return list(PRESETS.values())


def preset(name: object) -> HandPreset:
    """The preset of that name.

    Raises:
        ProblemError: an unknown name (lists the presets, and the closest one to a misspelt name).
    """
    if not isinstance(name, str) or name not in PRESETS:
        hint = close_match(name, PRESETS)
        if isinstance(name, str) and name.lower().endswith((".urdf", ".xml")):
            hint = f'a URDF file is given as urdf = "{name}" (with its fingertips); '
        raise ProblemError(
            "gripper.preset",
            f"unknown hand {name!r}; {hint}presets: {', '.join(PRESETS)}",
            value=name,
            allowed=tuple(PRESETS),
        )
    return PRESETS[name]


def _describe(tip: FingertipSpec) -> str:
    if tip.kind == "sphere":
        return f"{tip.label} (sphere r={1000 * tip.radius_m:.2f} mm on {tip.where})"
    if tip.kind == "capsule":
        length = f"{1000 * tip.length_m:.1f} mm long"
        return f"{tip.label} (capsule r={1000 * tip.radius_m:.2f} mm, {length}, on {tip.where})"
    if tip.kind == "ellipsoid" and tip.radii_m is not None:
        radii = "x".join(f"{1000 * r:.2f}" for r in tip.radii_m)
        return f"{tip.label} (ellipsoid {radii} mm on {tip.where})"
    if tip.kind == "pad" and tip.size_m is not None:
        return f"{tip.label} (pad {1000 * tip.size_m[0]:.1f}x{1000 * tip.size_m[1]:.1f} mm on {tip.where})"
    return f"{tip.label} ({tip.kind})" if tip.label == tip.where else f"{tip.label} ({tip.kind} {tip.where})"


def hands_table() -> str:
    """The presets as a text table (``graspopt hands``): name, URDF, root link, fingertips."""
    installed = example_robot_data_dir() is not None
    gym = gymnasium_robotics_assets() is not None
    lines = []
    for p in presets():
        if p.mjcf:
            source = "mjcf " + Path(p.urdf).name + ("" if gym else " (needs graspopt[mjcf-hands])")
        else:
            source = "urdf " + (
                "bundled" if p.bundled else Path(p.urdf).name + ("" if installed else " (needs graspopt[hands])")
            )
        root = f", root {'body' if p.mjcf else 'link'} {p.root_link}" if p.root_link else ""
        lines.append(f"{p.name}: {p.description}")
        lines.append(f"    {source}{root}")
        lines.append("    fingertips: " + ", ".join(_describe(t) for t in p.fingertips))
        if p.other_tips:
            lines.append("    other fingertips (by fingers): " + ", ".join(_describe(t) for t in p.other_tips))
    return "\n".join(lines)


def fit_sphere(points: FloatArray) -> tuple[FloatArray, float]:
    """The least-squares sphere through points (algebraic fit): ``(centre, radius)``.

    Solves ``|p|^2 = 2 p . c + (r^2 - |c|^2)`` for ``c`` and ``r`` in the least-squares sense.
    """
    P = np.asarray(points, float)
    A = np.column_stack([2 * P, np.ones(len(P))])
    sol, *_ = np.linalg.lstsq(A, np.einsum("ij,ij->i", P, P), rcond=None)
    c = sol[:3]
    return c, float(np.sqrt(sol[3] + c @ c))
