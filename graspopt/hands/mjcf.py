"""MuJoCo MJCF hands: the file compiled by MuJoCo, written out as the URDF graspopt loads.

MuJoCo itself reads the file (``MjModel.from_xml_path``: includes, defaults,
``meshdir`` and mesh assets resolved, meshes compiled), so nothing is pruned or
edited by hand. The hand is the subtree of ``root_body`` (default: the only
top-level body whose subtree has hinge or slide joints and no free joint; free
objects and tables in the file are left out) and is written, from the compiled
model, as a URDF with:

* **links and joints**: one link per body, with its mass, centre of mass and
  inertia; a body's hinge and slide joints become revolute and prismatic joints
  about their axes through their anchors (several joints in one body: a chain of
  massless links, in MuJoCo's order); the root body's own joints are left out (the
  root is graspopt's floating base). A joint without a range gets +-pi
  (revolute) or +-1 m (prismatic). Ball and free joints in the hand are refused.
* **frames**: every site of the hand is a link fixed to its body (fingertips may
  name them, e.g. the Shadow hand's ``robot0:S_fftip``).
* **geometry**: every geom as a visual, the colliding ones (``contype`` or
  ``conaffinity`` set) as collisions too: spheres, boxes and cylinders as
  themselves, a capsule as its cylinder and two end spheres, an ellipsoid and a
  mesh as the compiled mesh (written as STL beside the URDF).
* **efforts** from the actuators on each joint (:func:`actuator_effort`):
  ``forcerange`` times the gear where the force is limited; a position servo
  without one, ``kp`` times its control range's span times the gear (the largest
  torque it can command); a motor, the gear times its largest control. An
  asymmetric range counts by its smaller side (the effort holds both ways; the
  notes say so). A position servo is an affine actuator ``gain ctrl - kp length``
  (``position``, or ``general`` with ``biastype="affine"`` and a rescaled
  control); its ``kp gear^2`` is the joint's stiffness, and the setpoints its
  control range reaches (:func:`servo_setpoints`) bound the posture's ``q + tau /
  kp`` (:func:`graspopt.checks.posture.servo_problems`). An actuator on a fixed
  tendon whose joints all follow one coordinate (a parallel jaw's ``split``
  tendon over two coupled fingers) drives that coordinate, times the tendon's
  length per unit of it.
* **couplings**: a joint equality ``q1 = a0 + a1 q2`` (linear, active; MuJoCo's ``ref``
  folded in, as in the joints' origins, so that ``q`` is MuJoCo's ``qpos``) and a limited
  fixed tendon over two joints whose range leaves at most :data:`TENDON_PLAY_RAD` of
  play, one of them without an actuator, make that joint a URDF mimic of the other,
  inverted where the follower comes first in the tree (a URDF mimic's master must).
  A tendon carries torque at the ends of its range only, one way at each: the
  follower is coupled at the end where the tendon holds it towards the far side of
  its range (a distal joint held flexed against the contact's push), and the
  torque its tendon must carry there has that sign only
  (:attr:`MjcfHand.one_way`, checked by :func:`graspopt.checks.posture.coupling_problems`);
  a follower whose range is centred on zero is coupled at the middle of the play
  (the note says so). ``tendon_ends`` (``[gripper] tendon_ends``) puts a coupling tendon
  at its other limit: ``lower`` or ``upper``, the limit whose push holds the follower
  (:attr:`MjcfHand.tendons` says which way each pushes); a grasp whose
  distal joints the contact pushes the other way rests its tendons there
  (:meth:`graspopt.pipeline.GraspSolver.solve` tries those ends when the default ones
  give no grasp). Other
  limited fixed tendons over several coordinates (two actuated joints) are
  joint-space inequalities ``lower <= sum c_i q_i <= upper`` stage 2 and the
  verifier hold (:class:`TendonLimit`); others are not modelled, and the notes
  name them, as they name tendon springs (a tendon's ``stiffness``: not in the
  statics; logged as a warning). A coupled joint's own
  actuators count on its master (effort times the multiplier, stiffness times its
  square). A connect or weld equality on the hand (a closed linkage, e.g. a
  four-bar), a tendon equality or a nonlinear joint equality is refused: the hand
  would be a different mechanism.

**Joint springs** (a joint's ``stiffness`` about its ``springref``, MuJoCo's ``qpos_spring``) are
:attr:`MjcfHand.springs`: their torque ``-k (q - q_ref)`` enters the statics, so the actuators hold
``J^T w + k (q - q_ref)`` (:meth:`graspopt.hands.gripper.Gripper.spring_torques`).

A hand joint with neither an actuator nor a coupling is refused (graspopt would
treat it as free to carry any torque), as is an actuator on a tendon over several
independent joints. The root ``world`` takes every top-level body as one hand (a
hand of several top-level bodies); a root with no joint below it is refused.
The URDF and its meshes go to the cache
folder (:mod:`graspopt.cache`, kind ``mjcf``), keyed by their content.
"""

from __future__ import annotations

import logging
import math
import tempfile
import xml.etree.ElementTree as ET
from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from .. import cache
from ..errors import GripperError, UnsupportedJoint, URDFError
from ..model.hand import FingertipSpec
from ..rotations import rotation_about, rpy_from_rotation

FloatArray = NDArray[np.float64]

__all__ = [
    "TENDON_ENDS",
    "TENDON_PLAY_RAD",
    "MjcfHand",
    "TendonCoupling",
    "TendonLimit",
    "actuator_effort",
    "load_mjcf",
    "servo_setpoints",
    "subtree",
]

log = logging.getLogger(__name__)

#: a two-joint tendon couples them as a mimic when its range leaves at most this play on the follower [rad]
TENDON_PLAY_RAD = 0.3
#: a joint without a range is limited to +-pi (revolute) or +-this [m] (prismatic)
UNLIMITED_SLIDE_M = 1.0


@dataclass(frozen=True)
class MjcfHand:
    """A hand read from MJCF and written as URDF.

    Attributes:
        urdf_path: the URDF written from MuJoCo's compiled model.
        root_link: the hand's root (the root body's name).
        effort: per actuated joint, its effort from the actuators [N m] ([N] prismatic).
        stiffness: per joint driven by a position actuator, ``kp gear^2`` [N m/rad] ([N/m] prismatic).
        notes: what the URDF approximates (couplings with play, tendons not modelled).
        source: the MJCF file.
        servo_range: per joint driven by one position servo of its own with a control range, the setpoints
            ``q + tau / kp`` it can command, in the joint's coordinate [rad] ([m] prismatic).
        tip_geoms: per colliding sphere, capsule or ellipsoid geom of the hand, by name, the fingertip it makes (on its
            body's link, named after the geom): what a ``{ geom = "..." }`` fingertip becomes.
        geom_types: every geom of the hand by name, its MuJoCo type (``sphere``, ``capsule``, ``box``, ...).
        tendon_ends: per coupling tendon, by name, the limit it rests on (``lower``, ``upper``, or ``middle``
            for a follower whose range is centred on zero: the play's middle, not modelled).
        tendons: per coupling tendon, by name, its joints, coefficients and limits (:class:`TendonCoupling`).
        tendon_limits: per limited fixed tendon over several coordinates (not a coupling), by name, its joints,
            coefficients and range (:class:`TendonLimit`).
        springs: per joint with a spring, by name, ``(stiffness, springref)``: MuJoCo's ``jnt_stiffness``
            [N m/rad] ([N/m] slide) and ``qpos_spring`` [rad] ([m]), in the joint's coordinate (``q`` is qpos).
    """

    urdf_path: Path
    root_link: str
    effort: dict[str, float]
    stiffness: dict[str, float]
    notes: tuple[str, ...] = ()
    source: Path = field(default_factory=Path)
    servo_range: dict[str, tuple[float, float]] = field(default_factory=dict)
    tip_geoms: dict[str, FingertipSpec] = field(default_factory=dict)
    geom_types: dict[str, str] = field(default_factory=dict)
    tendon_ends: dict[str, str] = field(default_factory=dict)
    tendons: dict[str, TendonCoupling] = field(default_factory=dict)
    springs: dict[str, tuple[float, float]] = field(default_factory=dict)
    tendon_limits: dict[str, TendonLimit] = field(default_factory=dict)

    @property
    def one_way(self) -> dict[str, int]:
        """Per joint a tendon holds at one end of its play, the sign of the torque that tendon can carry on it.

        A coupling tendon's follower at its lower or upper limit: the sign of the tendon's push there (+1 or
        -1); a follower at the middle of its play has none.
        """
        push = {"lower": 1, "upper": -1}
        return {
            t.follower: push[self.tendon_ends[name]] * int(np.sign(t.follower_coef))
            for name, t in self.tendons.items()
            if self.tendon_ends[name] in push
        }


class TendonLimit(NamedTuple):
    """A limited fixed tendon ``L = sum_i c_i q_i`` in ``[lower, upper]`` over joints no coupling accounts for.

    Over several coordinates (two actuated joints: the Adroit hand's distal tendons), a joint-space inequality
    stage 2 and the verifier hold the posture to (:meth:`graspopt.hands.gripper.Gripper.tendon_lengths`).
    """

    joints: tuple[str, ...]
    coefs: tuple[float, ...]
    lower: float
    upper: float


class TendonCoupling(NamedTuple):
    """A narrow fixed tendon ``L = c_f q_f + c_m q_m`` in ``[lower, upper]`` that couples its two joints.

    Its limit force ``F`` (>= 0 at the lower limit, <= 0 at the upper one) puts ``F c`` on each joint of
    coefficient ``c``; ``follower`` is the joint without an actuator.
    """

    follower: str
    follower_coef: float
    master: str
    master_coef: float
    lower: float
    upper: float


#: where a coupling tendon may rest: either limit, or ``middle`` (the play's middle, torque either way: a
#: follower whose range is centred on zero by default, and the relaxation the solver's search for other ends uses)
TENDON_ENDS = ("lower", "upper", "middle")


def _mujoco() -> Any:
    try:
        import mujoco
    except ImportError:
        raise URDFError(
            "gripper.mjcf: reading an MJCF hand needs MuJoCo (pip install 'graspopt[sim]')", field="gripper.mjcf"
        ) from None
    return mujoco


def load_mjcf(path: str | Path, root_body: str | None = None, tendon_ends: Mapping[str, str] | None = None) -> MjcfHand:
    """The hand of an MJCF file as a URDF (module docstring).

    Args:
        path: the MJCF file (MuJoCo resolves its includes and assets relative to it).
        root_body: the body whose subtree is the hand (None: the only top-level body with hand joints).
        tendon_ends: per coupling tendon, where it rests (:data:`TENDON_ENDS`); the others at their default end.

    Raises:
        URDFError: MuJoCo cannot read the file, or is not installed.
        GripperError: no such root body, or no single candidate without one; a ``tendon_ends`` entry that is
            not a coupling tendon of the hand.
        UnsupportedJoint: a ball or free joint in the hand, or a joint without an actuator or coupling.
    """
    mj = _mujoco()
    path = Path(path).resolve()
    if not path.is_file():
        raise URDFError(f"gripper.mjcf: MJCF file {str(path)!r} does not exist", path=str(path), field="gripper.mjcf")
    try:
        model = mj.MjModel.from_xml_path(str(path))
    except ValueError as exc:
        first = (str(exc).strip().splitlines() or ["?"])[0]
        raise URDFError(
            f"gripper.mjcf: MuJoCo cannot read {str(path)!r} ({first})", path=str(path), field="gripper.mjcf"
        ) from None
    bad = {t: e for t, e in (tendon_ends or {}).items() if e not in TENDON_ENDS}
    if bad:
        raise GripperError(
            f"gripper.tendon_ends: {bad} (a tendon rests on one of {', '.join(TENDON_ENDS)})",
            field="gripper.tendon_ends",
        )
    writer = _Writer(mj, model, _root(mj, model, root_body), dict(tendon_ends or {}))
    text = writer.urdf()
    key = cache.content_key("mjcf", text, *[v.tobytes() + f.tobytes() for v, f in writer.meshes.values()])
    folder = _folder(key)
    urdf = folder / "hand.urdf"
    if not urdf.exists() or not all((folder / name).exists() for name in writer.meshes):
        for name, (V, F) in writer.meshes.items():
            _write_stl(folder / name, V, F)
        with tempfile.NamedTemporaryFile("w", dir=folder, suffix=".urdf.tmp", delete=False) as tmp:
            tmp.write(text)
        Path(tmp.name).replace(urdf)
    for note in writer.notes:
        log.info("gripper.mjcf: %s", note)
    return MjcfHand(urdf, writer.root_name, writer.effort, writer.stiffness, tuple(writer.notes), path,
                    writer.servo_range, writer.tip_geoms, writer.geom_types, writer.tendon_ends,
                    writer.tendons, writer.springs, writer.tendon_limits)  # fmt: skip


def _folder(key: str) -> Path:
    """Where a converted hand lives: the cache folder's ``mjcf/<key>`` (a temporary folder with the cache off)."""
    if not cache.enabled():
        return Path(tempfile.mkdtemp(prefix="graspopt-mjcf-"))
    folder = cache.folder_entry("mjcf", key)
    folder.mkdir(parents=True, exist_ok=True)
    return folder


def _name(model: Any, kind: str, i: int) -> str:
    name = model.names[getattr(model, f"name_{kind}adr")[i] :].split(b"\0", 1)[0].decode()
    return name or f"{kind}{i}"


def subtree(model: Any, b: int) -> list[int]:
    """Body ``b`` and its descendants, parents first."""
    out, stack = [], [b]
    while stack:
        k = stack.pop()
        out.append(k)
        stack.extend(c for c in range(model.nbody - 1, 0, -1) if model.body_parentid[c] == k and c != k)
    return out


def _root(mj: Any, model: Any, root_body: str | None) -> int:
    """The root body's id: ``root_body``, or the only top-level body whose subtree has hinge or slide joints."""
    names = [_name(model, "body", b) for b in range(model.nbody)]
    if root_body is not None:
        if root_body not in names:
            raise GripperError(
                f"gripper.root_link: body {root_body!r} not in the MJCF; bodies: {', '.join(names[1:])}",
                field="gripper.root_link",
            )
        root = names.index(root_body)
        moving = (int(mj.mjtJoint.mjJNT_HINGE), int(mj.mjtJoint.mjJNT_SLIDE))
        below = set(subtree(model, root)[1:])
        if not any(int(model.jnt_type[j]) in moving and model.jnt_bodyid[j] in below for j in range(model.njnt)):
            raise GripperError(
                f"gripper.root_link: no hinge or slide joint below body {root_body!r}: it holds no hand "
                f"(a hand of several top-level bodies: root_link = {names[0]!r})",
                field="gripper.root_link",
            )
        return root
    free, moving = int(mj.mjtJoint.mjJNT_FREE), (int(mj.mjtJoint.mjJNT_HINGE), int(mj.mjtJoint.mjJNT_SLIDE))
    tops = [b for b in range(1, model.nbody) if model.body_parentid[b] == 0]
    hands = []
    for b in tops:
        bodies = set(subtree(model, b))
        kinds = {int(model.jnt_type[j]) for j in range(model.njnt) if model.jnt_bodyid[j] in bodies}
        if kinds & set(moving) and free not in kinds:
            hands.append(b)
    if len(hands) != 1:
        found = ", ".join(names[b] for b in hands) or "none"
        raise GripperError(
            f"gripper.root_link: set the hand's root body; top-level bodies with hand joints: {found} "
            f"({names[0]!r}: all of them, as one hand)",
            field="gripper.root_link",
        )
    return hands[0]


def actuator_effort(mj: Any, model: Any, a: int) -> tuple[float, float | None, str]:
    """``(effort, stiffness or None, how)`` of actuator ``a`` on its transmission (module docstring).

    In the transmission's coordinate (its joint, or its tendon) [N m or N, N m/rad or N/m]. A position servo
    is an affine actuator ``gain ctrl - kp length`` (``position``, or ``general`` with ``biastype="affine"``
    and a rescaled control); its stiffness is ``kp gear^2``. An asymmetric force or control range counts by
    its smaller side (the effort holds both ways).
    """
    gear = abs(float(model.actuator_gear[a, 0]))
    gain = float(model.actuator_gainprm[a, 0])
    kp = -float(model.actuator_biasprm[a, 1])
    position = (
        int(model.actuator_gaintype[a]) == int(mj.mjtGain.mjGAIN_FIXED)
        and int(model.actuator_biastype[a]) == int(mj.mjtBias.mjBIAS_AFFINE)
        and gain > 0
        and kp > 0
    )
    stiffness = kp * gear * gear if position else None
    lo, hi = (float(x) for x in model.actuator_ctrlrange[a])
    if model.actuator_forcelimited[a]:
        f_lo, f_hi = (float(x) for x in model.actuator_forcerange[a])
        return gear * _both_ways(f_lo, f_hi), stiffness, "forcerange x gear" + _asymmetric(f_lo, f_hi)
    if not model.actuator_ctrllimited[a]:
        return math.inf, stiffness, "no force or control range: unlimited"
    if position:
        return gain * (hi - lo) * gear, stiffness, "kp x control span x gear"
    return gear * abs(gain) * _both_ways(lo, hi), None, "gear x largest control" + _asymmetric(lo, hi)


def servo_setpoints(mj: Any, model: Any, a: int) -> tuple[float, float] | None:
    """The joint positions a position servo on a joint can command [rad] ([m]).

    Its control range mapped through ``gain ctrl + bias0 = kp gear q``; None for another actuator or without a
    control range.
    """
    _, stiffness, _ = actuator_effort(mj, model, a)
    if stiffness is None or not model.actuator_ctrllimited[a]:
        return None
    gain, b0 = float(model.actuator_gainprm[a, 0]), float(model.actuator_biasprm[a, 0])
    kp_gear = -float(model.actuator_biasprm[a, 1]) * float(model.actuator_gear[a, 0])
    lo, hi = sorted((gain * float(c) + b0) / kp_gear for c in model.actuator_ctrlrange[a])
    return lo, hi


def _one_coordinate(
    joints: list[tuple[int, float]], mimic: dict[int, tuple[int, float, float]]
) -> tuple[int, float, float] | None:
    """``(q, a, b)``: a fixed tendon ``sum_i c_i q_i`` over one coordinate is ``a q + b`` long.

    Its joints all follow ``q`` through the couplings (``q_i = s_i q + b_i``); None for several coordinates or
    ``a = 0``.
    """
    terms = [(mimic.get(j, (j, 1.0, 0.0)), c) for j, c in joints]
    coords = {master for (master, _, _), _ in terms}
    a = sum(c * s for (_, s, _), c in terms)
    if len(coords) != 1 or abs(a) < 1e-12:
        return None
    return coords.pop(), a, sum(c * off for (_, _, off), c in terms)


def _both_ways(lo: float, hi: float) -> float:
    """The largest size a range allows both ways: ``min(|lo|, |hi|)`` when it spans 0, else 0."""
    return min(abs(lo), abs(hi)) if lo <= 0.0 <= hi else 0.0


def _asymmetric(lo: float, hi: float) -> str:
    return "" if math.isclose(-lo, hi) else f" (its range [{lo:.4g}, {hi:.4g}] counted by its smaller side)"


class _Writer:
    """The URDF of the hand under ``root`` (module docstring), built from the compiled model."""

    def __init__(self, mj: Any, model: Any, root: int, ends: dict[str, str] | None = None) -> None:
        self.mj, self.m, self.root = mj, model, root
        #: the coupling tendons' limits asked for (``load_mjcf``'s ``tendon_ends``)
        self.ends = dict(ends or {})
        self.tendon_ends: dict[str, str] = {}
        self.tendons: dict[str, TendonCoupling] = {}
        self.tendon_limits: dict[str, TendonLimit] = {}
        self.root_name = _name(model, "body", root)
        self.bodies = subtree(model, root)
        self.joints = [j for j in range(model.njnt) if model.jnt_bodyid[j] in self.bodies[1:]]
        self.meshes: dict[str, tuple[FloatArray, NDArray[np.int32]]] = {}
        self.notes: list[str] = []
        self.springs: dict[str, tuple[float, float]] = {}
        self.effort: dict[str, float] = {}
        self.stiffness: dict[str, float] = {}
        self.servo_range: dict[str, tuple[float, float]] = {}
        self.tip_geoms: dict[str, FingertipSpec] = {}
        self.geom_types: dict[str, str] = {}
        #: per coordinate, the joint range its fixed tendons imply (set with the couplings)
        self._limits: dict[int, tuple[float, float]] = {}
        self.robot = ET.Element("robot", {"name": _robot_name(_name(model, "body", root))})

    # -- the pieces ---------------------------------------------------------------------------
    def urdf(self) -> str:
        self._check_joints()
        self._check_names()
        mimic = self._couplings()
        self._efforts(mimic)
        for b in self.bodies:
            self._link(b)
        for b in self.bodies[1:]:
            self._body_joints(b, mimic)
        for s in range(self.m.nsite):
            if self.m.site_bodyid[s] in self.bodies:
                self._fixed(_name(self.m, "site", s), _name(self.m, "body", self.m.site_bodyid[s]),
                            self.m.site_pos[s], _rot(self.m.site_quat[s]))  # fmt: skip
        return ET.tostring(self.robot, encoding="unicode")

    def _check_joints(self) -> None:
        bad = [
            _name(self.m, "jnt", j)
            for j in self.joints
            if int(self.m.jnt_type[j]) not in (int(self.mj.mjtJoint.mjJNT_HINGE), int(self.mj.mjtJoint.mjJNT_SLIDE))
        ]
        if bad:
            raise UnsupportedJoint(
                f"gripper.mjcf: only hinge and slide joints in the hand are supported; got ball or free joints "
                f"{', '.join(bad)}",
                joints=bad,
            )

    def _check_names(self) -> None:
        """Bodies, sites and joints become the URDF's links: no two may share a name (MuJoCo allows it)."""
        from ..errors import GripperError

        m = self.m
        links = [_name(m, "body", b) for b in self.bodies]
        links += [_name(m, "site", s) for s in range(m.nsite) if m.site_bodyid[s] in self.bodies]
        links += [f"{_name(m, 'body', int(m.jnt_bodyid[j]))}/{_name(m, 'jnt', j)}" for j in self.joints]
        twice = sorted(n for n, k in Counter(links).items() if k > 1)
        if twice:
            raise GripperError(
                f"gripper.mjcf: bodies and sites of the hand must have distinct names to become URDF links; "
                f"shared: {', '.join(twice)}",
                field="gripper.mjcf",
            )

    def _hand_equalities(self) -> list[int]:
        """The active linear joint equalities between two hand joints.

        Any other active equality touching the hand is refused: a connect or weld closes a loop (a four-bar
        linkage), and graspopt's hands are trees.

        Raises:
            UnsupportedJoint: an active connect, weld, tendon or nonlinear joint equality on the hand.
        """
        m, E = self.m, self.mj.mjtEq
        hand_joints, hand_bodies = set(self.joints), set(self.bodies)
        out, bad = [], []
        for e in range(m.neq):
            kind, o1, o2 = int(m.eq_type[e]), int(m.eq_obj1id[e]), int(m.eq_obj2id[e])
            name = _name(m, "eq", e) or f"#{e}"
            if kind == int(E.mjEQ_JOINT):
                touches = o1 in hand_joints or o2 in hand_joints
                ok = o1 in hand_joints and o2 in hand_joints and np.allclose(m.eq_data[e, 2:5], 0.0)
                what = "joint equality: not linear between two hand joints"
            elif kind in (int(E.mjEQ_CONNECT), int(E.mjEQ_WELD)):
                touches = bool({self._eq_body(e, o1), self._eq_body(e, o2)} & hand_bodies)
                ok, what = False, f"{'connect' if kind == int(E.mjEQ_CONNECT) else 'weld'}: a closed loop"
            else:
                touches, ok, what = True, False, "tendon or flex equality"
            if not touches:
                continue
            if not m.eq_active0[e]:
                self.notes.append(f"equality {name} is inactive in the file: left out")
            elif ok:
                out.append(e)
            else:
                bad.append(f"{name} ({what})")
        if bad:
            raise UnsupportedJoint(
                "gripper.mjcf: the hand has equalities graspopt cannot model (its hands are kinematic trees with "
                f"linear joint couplings): {', '.join(bad)}",
                joints=bad,
            )
        return out

    def _eq_body(self, e: int, obj: int) -> int:
        """The body a connect or weld names (a site's body when it names sites)."""
        kind = int(getattr(self.m, "eq_objtype", np.full(self.m.neq, -1))[e])
        return int(self.m.site_bodyid[obj]) if kind == int(self.mj.mjtObj.mjOBJ_SITE) else obj

    def _couplings(self) -> dict[int, tuple[int, float, float]]:
        """``{follower joint: (master joint, multiplier, offset)}`` from joint equalities and narrow tendons."""
        m = self.m
        out: dict[int, tuple[int, float, float]] = {}
        hand = set(self.joints)
        for e in self._hand_equalities():
            j1, j2, coef = int(m.eq_obj1id[e]), int(m.eq_obj2id[e]), np.asarray(m.eq_data[e, :5], float)
            # MuJoCo's q1 - ref1 = a0 + a1 (q2 - ref2), the joints' own coordinates q = qpos
            r1, r2 = self._ref(j1), self._ref(j2)
            mult, offset = float(coef[1]), float(coef[0]) + r1 - float(coef[1]) * r2
            if j1 < j2 and mult != 0.0:  # a URDF mimic's master comes first in the tree: q2 = (q1 - offset) / mult
                j1, j2, mult, offset = j2, j1, 1.0 / mult, -offset / mult
            out[j1] = (j2, mult, offset)
        actuated = {int(m.actuator_trnid[a, 0]) for a in range(m.nu) if int(m.actuator_trntype[a]) == 0}
        skipped: dict[int, list[tuple[int, float]]] = {}  # tendon: its joints, for the joint limits
        for t in range(m.ntendon):
            joints = self._tendon_joints(t)
            if joints is None or not all(j in hand for j, _ in joints):
                continue
            coupled = self._tendon_coupling(t, joints, actuated)
            if coupled is None:
                skipped[t] = joints
                continue
            follower, master, mult, offset, play, sign = coupled
            held, tendon = _name(m, "jnt", follower), _name(m, "tendon", t)
            if (master if follower < master else follower) in out:  # coupled already (a joint equality, an
                self.tendon_ends.pop(tendon)  # earlier tendon): this tendon is not modelled
                self.tendons.pop(tendon)
                continue
            end = self.tendon_ends[tendon]
            where = (f"at its {end} limit, the end of its +-{play:.3g} rad of play that holds {held} towards "
                     f"{'+-'[sign < 0]}: it carries only {'positive' if sign > 0 else 'negative'} torque on it"
                     ) if sign else f"at the middle of its +-{play:.3g} rad of play, which is not modelled"  # fmt: skip
            self.notes.append(
                f"tendon {tendon} couples {held} = {mult:.4g} {_name(m, 'jnt', master)} {offset:+.4g} ({where})"
            )
            if follower < master:  # the master first in the tree (as URDF mimics need): the inverse map
                follower, master, mult, offset = master, follower, 1.0 / mult, -offset / mult
            out[follower] = (master, mult, offset)
        unknown = sorted(set(self.ends) - set(self.tendon_ends))
        if unknown:
            raise GripperError(
                f"gripper.tendon_ends: {', '.join(map(repr, unknown))} {'is' if len(unknown) == 1 else 'are'} not "
                f"a coupling tendon of the hand; its coupling tendons: {', '.join(sorted(self.tendon_ends)) or 'none'}",
                field="gripper.tendon_ends",
            )
        self._limits, limiting = self._tendon_limits(skipped, out)
        left = [t for t in skipped if t not in limiting and m.tendon_limited[t]]
        for t in left:  # over several coordinates: a joint-space inequality of its own
            lo, hi = (float(x) for x in m.tendon_range[t])
            names = tuple(_name(m, "jnt", j) for j, _ in skipped[t])
            self.tendon_limits[_name(m, "tendon", t)] = TendonLimit(names, tuple(c for _, c in skipped[t]), lo, hi)
        if left:
            self.notes.append(f"tendon limits as joint-space inequalities: {', '.join(self.tendon_limits)}")
        return out

    def _tendon_limits(
        self, tendons: dict[int, list[tuple[int, float]]], mimic: dict[int, tuple[int, float, float]]
    ) -> tuple[dict[int, tuple[float, float]], set[int]]:
        """Joint ranges the limited fixed tendons over one coordinate imply (through the couplings), tightest kept.

        A tendon ``sum_i c_i q_i`` in ``[lo, hi]`` whose joints all follow one coordinate ``q`` (``q_i = s_i q +
        b_i``) bounds ``q`` itself: ``(sum c_i s_i) q + sum c_i b_i`` in ``[lo, hi]``.

        Args:
            tendons: ``{tendon: [(joint, coefficient)]}``, the fixed tendons that are not couplings.
            mimic: the couplings.

        Returns:
            ``({coordinate: (lo, hi)}, the tendons that gave a limit)``.
        """
        m = self.m
        out: dict[int, tuple[float, float]] = {}
        limiting: set[int] = set()
        for t, joints in tendons.items():
            if not m.tendon_limited[t]:
                continue
            line = _one_coordinate(joints, mimic)
            if line is None:
                continue
            j, a, b = line
            lo, hi = sorted(((float(m.tendon_range[t, 0]) - b) / a, (float(m.tendon_range[t, 1]) - b) / a))
            cur = out.get(j, (-math.inf, math.inf))
            out[j] = (max(cur[0], lo), min(cur[1], hi))
            limiting.add(t)
        return out, limiting

    def _ref(self, j: int) -> float:
        """Joint ``j``'s reference position (MJCF ``ref``, its ``qpos0``): MuJoCo turns it by ``qpos - ref``."""
        return float(self.m.qpos0[int(self.m.jnt_qposadr[j])])

    def _tendon_joints(self, t: int) -> list[tuple[int, float]] | None:
        """A fixed tendon's ``(joint, coefficient)`` pairs (None for a spatial tendon)."""
        m = self.m
        adr, num = int(m.tendon_adr[t]), int(m.tendon_num[t])
        if any(int(m.wrap_type[w]) != int(self.mj.mjtWrap.mjWRAP_JOINT) for w in range(adr, adr + num)):
            return None
        return [(int(m.wrap_objid[w]), float(m.wrap_prm[w])) for w in range(adr, adr + num)]

    def _tendon_coupling(
        self, t: int, joints: list[tuple[int, float]], actuated: set[int]
    ) -> tuple[int, int, float, float, float, int] | None:
        """``(follower, master, multiplier, offset, play, sign)`` of a narrow limited two-joint tendon, else None.

        The tendon ``cf q_f + cm q_m`` in ``[lo, hi]`` pushes ``q_f`` with ``+f cf`` at ``lo`` and ``-f cf`` at
        ``hi`` (``f >= 0``). The follower is coupled at the end asked for (``tendon_ends``), by default the end
        that pushes it towards the far side of its range (``sign``, the torque's sign there); a range centred on
        zero: the middle, ``sign`` 0. Records the end (:attr:`tendon_ends`) and the follower
        (:attr:`tendons`).
        """
        m = self.m
        if len(joints) != 2 or not m.tendon_limited[t]:
            return None
        (ja, ca), (jb, cb) = joints
        free = [j for j in (ja, jb) if j not in actuated]
        if len(free) != 1 or ca == 0.0 or cb == 0.0:
            return None
        follower = free[0]
        (cf, master, cm) = (ca, jb, cb) if follower == ja else (cb, ja, ca)
        lo, hi = (float(x) for x in m.tendon_range[t])
        play = 0.5 * (hi - lo) / abs(cf)
        if play > TENDON_PLAY_RAD:
            return None
        jlo, jhi = (float(x) for x in m.jnt_range[follower]) if m.jnt_limited[follower] else (0.0, 0.0)
        sign = int(np.sign(jlo + jhi)) if abs(jlo + jhi) >= 0.2 * (jhi - jlo) > 0 else 0
        at_lower = int(np.sign(cf))  # the sign of the tendon's push on the follower at its lower limit
        name = _name(m, "tendon", t)
        default = "middle" if not sign else ("lower" if sign == at_lower else "upper")
        chosen = self.ends.get(name, default)
        sign = {"lower": at_lower, "upper": -at_lower, "middle": 0}[chosen]
        self.tendon_ends[name] = chosen
        self.tendons[name] = TendonCoupling(
            _name(m, "jnt", follower), float(cf), _name(m, "jnt", master), float(cm), lo, hi
        )
        end = {"lower": lo, "upper": hi, "middle": 0.5 * (lo + hi)}[chosen]
        return follower, master, -cm / cf, end / cf, play, sign

    def _efforts(self, mimic: dict[int, tuple[int, float, float]]) -> None:
        """Each actuated coordinate's effort and stiffness; a joint with neither an actuator nor a coupling is refused.

        An actuator on a joint counts on that joint (a coupled joint's on its master, times the multiplier); one on
        a fixed tendon whose joints all follow one coordinate ``q`` (``q_i = s_i q + b_i``) counts on ``q`` times
        ``|sum_i c_i s_i|``, the tendon's length per unit of ``q``.

        Raises:
            UnsupportedJoint: a joint without an actuator or a coupling, or an actuator on a tendon (or a site)
                that does not reduce to one coordinate.
        """
        m = self.m
        drives: dict[int, list[tuple[int, float]]] = {}  # coordinate: (actuator, its length per unit coordinate)
        odd = []
        for a in range(m.nu):
            kind, obj = int(m.actuator_trntype[a]), int(m.actuator_trnid[a, 0])
            if kind == int(self.mj.mjtTrn.mjTRN_JOINT) and obj in self.joints:
                master, mult, _ = mimic.get(obj, (obj, 1.0, 0.0))
                if obj in mimic:  # a coupled joint's actuator drives its master through the coupling
                    self.notes.append(f"the actuators of {_name(m, 'jnt', obj)} count on {_name(m, 'jnt', master)}")
                drives.setdefault(master, []).append((a, abs(mult)))
            elif kind == int(self.mj.mjtTrn.mjTRN_TENDON):
                on = self._tendon_drive(obj, mimic)
                joints = self._tendon_joints(obj) or []
                if on is not None:
                    drives.setdefault(on[0], []).append((a, on[1]))
                    self.notes.append(
                        f"actuator {_name(m, 'actuator', a)} drives {_name(m, 'jnt', on[0])} through tendon "
                        f"{_name(m, 'tendon', obj)} ({on[1]:.4g} of its length per unit)"
                    )
                elif any(j in self.joints for j, _ in joints) or not joints:
                    odd.append(f"{_name(m, 'actuator', a)} on tendon {_name(m, 'tendon', obj)}")
        covered = set(drives) | set(mimic)
        loose = [_name(m, "jnt", j) for j in self.joints if j not in covered]
        if odd or loose:
            why = f"actuators on tendons over several independent joints: {', '.join(odd)}; " if odd else ""
            raise UnsupportedJoint(
                f"gripper.mjcf: {why}joints without an actuator or a coupling (nor a tendon actuator over them "
                f"alone: they could not hold a torque): {', '.join(loose) or 'none'}",
                joints=loose,
            )
        for j, acts in drives.items():
            effort = stiffness = 0.0
            for a, scale in acts:
                e, k, how = actuator_effort(self.mj, m, a)
                effort += scale * e
                stiffness += scale * scale * (k or 0.0)
                if "smaller side" in how:
                    self.notes.append(f"actuator {_name(m, 'actuator', a)}: {how}")
            self.effort[_name(m, "jnt", j)] = effort
            if stiffness > 0.0:
                self.stiffness[_name(m, "jnt", j)] = stiffness
            own = [a for a, _ in acts if int(m.actuator_trnid[a, 0]) == j and int(m.actuator_trntype[a]) == 0]
            if len(acts) == 1 and own:
                span = servo_setpoints(self.mj, m, own[0])
                if span is not None:
                    self.servo_range[_name(m, "jnt", j)] = span
        for j in self.joints:
            if float(m.jnt_stiffness[j]) != 0.0:
                ref = float(m.qpos_spring[int(m.jnt_qposadr[j])])
                self.springs[_name(m, "jnt", j)] = (float(m.jnt_stiffness[j]), ref)
        if self.springs:
            listed = ", ".join(f"{n} (k {k:.4g} about {ref:.4g})" for n, (k, ref) in self.springs.items())
            self.notes.append(f"joint springs, in the statics: {listed}")
        sprung = [_name(m, "tendon", t) for t in range(m.ntendon) if float(m.tendon_stiffness[t]) != 0.0
                  and any(j in self.joints for j, _ in self._tendon_joints(t) or [])]  # fmt: skip
        if sprung:
            note = ("tendon springs not in the statics (the torques leave them out; the hand's own model, which the "
                    f"simulation uses, has them): {', '.join(sprung)}")  # fmt: skip
            log.warning("gripper.mjcf: %s", note)
            self.notes.append(note)

    def _tendon_drive(self, t: int, mimic: dict[int, tuple[int, float, float]]) -> tuple[int, float] | None:
        """``(coordinate, |dL/dq|)`` of a fixed tendon whose hand joints all follow one coordinate, else None."""
        joints = self._tendon_joints(t)
        if not joints or not all(j in self.joints for j, _ in joints):
            return None
        line = _one_coordinate(joints, mimic)
        return None if line is None else (line[0], abs(line[1]))

    # -- URDF elements -----------------------------------------------------------------------
    def _link(self, b: int) -> None:
        m = self.m
        link = ET.SubElement(self.robot, "link", {"name": _name(m, "body", b)})
        inertial = ET.SubElement(link, "inertial")
        _origin(inertial, m.body_ipos[b], _rot(m.body_iquat[b]))
        ET.SubElement(inertial, "mass", {"value": _f(max(float(m.body_mass[b]), 1e-9))})
        ixx, iyy, izz = (max(float(x), 1e-12) for x in m.body_inertia[b])
        ET.SubElement(inertial, "inertia", {"ixx": _f(ixx), "iyy": _f(iyy), "izz": _f(izz),
                                            "ixy": "0", "ixz": "0", "iyz": "0"})  # fmt: skip
        for g in range(m.ngeom):
            if m.geom_bodyid[g] == b:
                self._geom(link, g)

    def _geom(self, link: ET.Element, g: int) -> None:
        m, G = self.m, self.mj.mjtGeom
        kind, size = int(m.geom_type[g]), np.asarray(m.geom_size[g], float)
        pieces: list[tuple[np.ndarray, np.ndarray, str, dict[str, str]]] = []
        pos, R = np.asarray(m.geom_pos[g], float), _rot(m.geom_quat[g])
        self._tip_geom(link.get("name", ""), g, kind, size, pos, R)
        if kind == int(G.mjGEOM_SPHERE):
            pieces.append((pos, R, "sphere", {"radius": _f(size[0])}))
        elif kind == int(G.mjGEOM_BOX):
            pieces.append((pos, R, "box", {"size": " ".join(_f(2 * s) for s in size)}))
        elif kind == int(G.mjGEOM_CYLINDER):
            pieces.append((pos, R, "cylinder", {"radius": _f(size[0]), "length": _f(2 * size[1])}))
        elif kind == int(G.mjGEOM_CAPSULE):
            pieces.append((pos, R, "cylinder", {"radius": _f(size[0]), "length": _f(2 * size[1])}))
            for s in (1.0, -1.0):
                pieces.append((pos + s * size[1] * R[:, 2], R, "sphere", {"radius": _f(size[0])}))
        elif kind in (int(G.mjGEOM_MESH), int(G.mjGEOM_ELLIPSOID)):
            name = self._mesh_file(g, kind, size)
            pieces.append((pos, R, "mesh", {"filename": name}))
        else:  # planes, height fields, lines: nothing a hand collides with here
            return
        colliding = bool(m.geom_contype[g] or m.geom_conaffinity[g])
        for kinds in ("visual", "collision") if colliding else ("visual",):
            for p, rot, tag, attrs in pieces:
                el = ET.SubElement(link, kinds, {"name": _name(m, "geom", g)})
                _origin(el, p, rot)
                ET.SubElement(ET.SubElement(el, "geometry"), tag, attrs)

    def _tip_geom(self, body: str, g: int, kind: int, size: FloatArray, pos: FloatArray, R: FloatArray) -> None:
        """The tip a sphere, capsule or ellipsoid geom makes (:attr:`MjcfHand.tip_geoms`), and every geom's type."""
        name, G = _name(self.m, "geom", g), self.mj.mjtGeom
        self.geom_types[name] = G(kind).name.removeprefix("mjGEOM_").lower()
        if not (self.m.geom_contype[g] or self.m.geom_conaffinity[g]):
            return  # a visual geom: nothing of the hand's collision geometry behind it
        point = (float(pos[0]), float(pos[1]), float(pos[2]))
        if kind == int(G.mjGEOM_SPHERE):
            self.tip_geoms[name] = FingertipSpec(kind="sphere", link=body, point_m=point, radius_m=float(size[0]),
                                                 name=name)  # fmt: skip
        elif kind == int(G.mjGEOM_CAPSULE):
            axis = (float(R[0, 2]), float(R[1, 2]), float(R[2, 2]))
            self.tip_geoms[name] = FingertipSpec(kind="capsule", link=body, point_m=point, radius_m=float(size[0]),
                                                 axis=axis, length_m=2 * float(size[1]), name=name)  # fmt: skip
        elif kind == int(G.mjGEOM_ELLIPSOID):
            rpy = tuple(float(a) for a in rpy_from_rotation(R))
            radii = (float(size[0]), float(size[1]), float(size[2]))
            self.tip_geoms[name] = FingertipSpec(kind="ellipsoid", link=body, point_m=point, radii_m=radii,
                                                 rpy_rad=rpy, name=name)  # type: ignore[arg-type]  # fmt: skip

    def _mesh_file(self, g: int, kind: int, size: FloatArray) -> str:
        """The geom's mesh as an STL beside the URDF (an ellipsoid: a scaled icosphere); its file name."""
        m = self.m
        if kind == int(self.mj.mjtGeom.mjGEOM_ELLIPSOID):
            import trimesh

            sphere = trimesh.creation.icosphere(subdivisions=3)
            V, F = np.asarray(sphere.vertices) * size[None, :], np.asarray(sphere.faces, np.int32)
            name = f"ellipsoid_{g}.stl"
        else:
            k = int(m.geom_dataid[g])
            va, vn, fa, fn = (int(m.mesh_vertadr[k]), int(m.mesh_vertnum[k]), int(m.mesh_faceadr[k]),
                              int(m.mesh_facenum[k]))  # fmt: skip
            V, F = np.asarray(m.mesh_vert[va : va + vn], float), np.asarray(m.mesh_face[fa : fa + fn], np.int32)
            name = f"mesh_{k}.stl"
        self.meshes[name] = (V, F)
        return name

    def _body_joints(self, b: int, mimic: dict[int, tuple[int, float, float]]) -> None:
        """The joints from the parent's link to body ``b``'s (a chain of massless links for several)."""
        m = self.m
        parent, name = _name(m, "body", int(m.body_parentid[b])), _name(m, "body", b)
        joints = [j for j in range(int(m.body_jntadr[b]), int(m.body_jntadr[b]) + int(m.body_jntnum[b]))]
        if not joints:
            self._fixed(name, parent, m.body_pos[b], _rot(m.body_quat[b]), create=False)
            return
        prev, anchor_prev = parent, None
        for j in joints:
            jn = _name(m, "jnt", j)
            child = f"{name}/{jn}"
            anchor = np.asarray(m.jnt_pos[j], float)
            if anchor_prev is None:  # the body's placement, then its first anchor
                R = _rot(m.body_quat[b])
                xyz = np.asarray(m.body_pos[b], float) + R @ anchor
            else:
                xyz, R = anchor - anchor_prev, np.eye(3)
            xyz, R = self._minus_ref(j, xyz, R)
            ET.SubElement(self.robot, "link", {"name": child})
            self._joint(j, jn, prev, child, xyz, R, mimic)
            prev, anchor_prev = child, anchor
        assert anchor_prev is not None
        self._fixed(name, prev, -anchor_prev, np.eye(3), create=False, joint=f"{name}/body")

    def _minus_ref(self, j: int, xyz: FloatArray, R: FloatArray) -> tuple[FloatArray, FloatArray]:
        """The joint's origin moved back by its ``ref``, so that the URDF's ``q`` is MuJoCo's ``qpos``."""
        ref = self._ref(j)
        if ref == 0.0:
            return xyz, R
        axis = np.asarray(self.m.jnt_axis[j], float)
        axis = axis / np.linalg.norm(axis)
        if int(self.m.jnt_type[j]) == int(self.mj.mjtJoint.mjJNT_SLIDE):
            return xyz - ref * (R @ axis), R
        return xyz, R @ rotation_about(axis, math.cos(ref), -math.sin(ref))

    def _joint(self, j: int, jn: str, parent: str, child: str, xyz: Any, R: FloatArray,
               mimic: dict[int, tuple[int, float, float]]) -> None:  # fmt: skip
        m = self.m
        hinge = int(m.jnt_type[j]) == int(self.mj.mjtJoint.mjJNT_HINGE)
        el = ET.SubElement(self.robot, "joint", {"name": jn, "type": "revolute" if hinge else "prismatic"})
        _origin(el, xyz, R)
        ET.SubElement(el, "parent", {"link": parent})
        ET.SubElement(el, "child", {"link": child})
        ET.SubElement(el, "axis", {"xyz": " ".join(_f(a) for a in m.jnt_axis[j])})
        lo, hi = (float(x) for x in m.jnt_range[j]) if m.jnt_limited[j] else (0.0, 0.0)
        if not m.jnt_limited[j] or lo >= hi:
            lim = math.pi if hinge else UNLIMITED_SLIDE_M
            lo, hi = -lim, lim
        t_lo, t_hi = self._limits.get(j, (-math.inf, math.inf))
        if t_lo > lo or t_hi < hi:
            lo, hi = max(lo, t_lo), min(hi, t_hi)
            self.notes.append(f"joint {jn}: its tendons limit it to [{lo:.4g}, {hi:.4g}]")
        effort = self.effort.get(jn, 0.0)
        ET.SubElement(el, "limit", {"lower": _f(lo), "upper": _f(hi), "velocity": "10",
                                    "effort": _f(effort if math.isfinite(effort) else 1e9)})  # fmt: skip
        if j in mimic:
            master, mult, offset = mimic[j]
            ET.SubElement(el, "mimic", {"joint": _name(m, "jnt", master), "multiplier": _f(mult), "offset": _f(offset)})

    def _fixed(self, link: str, parent: str, pos: Any, R: FloatArray, *, create: bool = True, joint: str = "") -> None:
        """A fixed joint from ``parent`` to ``link`` (a new, empty link when ``create``: a site's frame)."""
        if create:
            ET.SubElement(self.robot, "link", {"name": link})
        el = ET.SubElement(self.robot, "joint", {"name": joint or f"{link}/fixed", "type": "fixed"})
        _origin(el, pos, R)
        ET.SubElement(el, "parent", {"link": parent})
        ET.SubElement(el, "child", {"link": link})


def _robot_name(name: str) -> str:
    """A robot name from a body's (URDF names are free text; kept readable)."""
    return name.replace(" ", "_") or "mjcf_hand"


def _f(x: float) -> str:
    return repr(float(x))


def _rot(quat: Any) -> FloatArray:
    """MuJoCo's ``(w, x, y, z)`` quaternion as a rotation matrix."""
    w, x, y, z = (float(v) for v in quat)
    return np.asarray(Rotation.from_quat([x, y, z, w]).as_matrix())


def _origin(el: ET.Element, xyz: Any, R: FloatArray) -> None:
    """A URDF ``<origin xyz rpy>`` of the placement ``(xyz, R)``."""
    rpy = rpy_from_rotation(R)
    ET.SubElement(el, "origin", {"xyz": " ".join(_f(v) for v in xyz), "rpy": " ".join(_f(v) for v in rpy)})


def _write_stl(path: Path, V: FloatArray, F: NDArray[np.int32]) -> None:
    """An STL of the mesh (trimesh), written whole (a temporary file renamed)."""
    import trimesh

    with tempfile.NamedTemporaryFile(dir=path.parent, suffix=".tmp.stl", delete=False) as f:
        tmp = Path(f.name)
    trimesh.Trimesh(V, F, process=False).export(tmp)
    tmp.replace(path)
