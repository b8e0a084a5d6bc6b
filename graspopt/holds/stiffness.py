"""The grasp stiffness model of Cutkosky and Kao: how a position-controlled hand shares a load (plain numpy).

A hand whose joints are position-controlled with stiffness ``Kq`` (motor torque
``tau = Kq (q_set - q)``) touches the object at posture ``q_touch`` with no force;
the setpoints ``q_set = q_touch + delta`` squeeze it, and a load ``w`` on the
object moves it by a small twist ``u`` (``[translation; rotation]`` about the
centre of mass). Linearised about the touch, with contact variables ``x`` per
contact as :meth:`~graspopt.model.contact.ContactModel.wrench_basis` orders them
(frictionless ``[f_n]``, hard ``[f]``, soft ``[f; t]``, forces on the object):

* the hand Jacobian ``Jc`` maps joint motion to the fingertips' motion conjugate to
  ``x`` (so that ``tau = Jc^T x`` is the actuator torque, as
  :meth:`~graspopt.hands.gripper.Gripper.pin_torques`);
* the grasp matrix ``G`` maps ``x`` to the object wrench about the centre of mass
  (``G^T u``: the object's motion at the contacts, conjugate to ``x``);
* the contacts are springs ``x = Kc (Jc dq - G^T u)`` (a finger moving into the
  object pushes it), the joints ``Jc^T x = Kq (delta - dq)``, the object in
  equilibrium ``G x + w = 0``.

Eliminating ``dq`` and ``u``, with the compliance ``C = Kc^-1 + Jc Kq^-1 Jc^T`` and
the grasp stiffness ``Kg = G C^-1 G^T``::

    x = A delta + B w,   A = (C^-1 - C^-1 G^T Kg^-1 G C^-1) Jc,   B = -C^-1 G^T Kg^-1
    u = Kg^-1 (G C^-1 Jc delta + w)

``G A = 0`` (a setpoint only squeezes: internal forces) and ``G B = -I`` (``B w``
carries the load, shared by stiffness). ``Kg`` is singular when the contacts leave
a motion of the object free (two hard contacts: the rotation about their line);
then ``Kg^-1`` is a generalised inverse and only loads in the range of ``G`` are
held (:meth:`StiffnessModel.in_range`).

Joint stiffness: ``[gripper] stiffness`` when given (joints it does not list are
rigid, ``Kq = inf``), else ``effort / DEFAULT_STIFFNESS_RAD`` (the effort reached
0.1 rad off the setpoint; a prismatic joint's 5 cm off, ``DEFAULT_STIFFNESS_M``); a
joint without a usable effort (0 or inf) is rigid. A
rigid joint has ``Kq^-1 = 0``: it goes exactly where it is commanded.

The model is linear about the touch: it neglects how the contacts roll and slide over
curved fingertips and surfaces as the object moves. It is trusted while the predicted
twist ``u`` stays within :data:`MAX_TRANSLATION_M` and :data:`MAX_ROTATION_DEG`
(:func:`motion_problem`); in MuJoCo, grasps predicted to move the object 7-13 mm (5-15
deg) slipped out, while those within the bounds moved 0.1-2 mm. The model over-predicts
the rotation (the case studies at half their shake: 1.2-2.4 deg predicted, 0.1-0.3 deg
in MuJoCo), hence the looser rotation bound.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from ..errors import GripperError
from ..model.contact import ContactModel
from ..model.hand import DEFAULT_DEFLECTION_M, DEFAULT_DEFLECTION_RAD, default_deflections
from ..results.hold import ContactStiffness

FloatArray = NDArray[np.float64]

__all__ = [
    "CONTACT_OVER_HAND",
    "DEFAULT_STIFFNESS_M",
    "DEFAULT_STIFFNESS_RAD",
    "MIN_TORSION_RADIUS_M",
    "RIGID_HAND_CONTACT_N_PER_M",
    "TANGENTIAL_OVER_NORMAL",
    "HoldInputs",
    "StiffnessModel",
    "contact_compliance",
    "default_contact_stiffness",
    "default_deflections",
    "default_stiffness_text",
    "grasp_matrix",
    "hand_jacobian",
    "inverse_stiffness",
    "joint_stiffness",
    "load_response",
    "model_response",
    "motion_problem",
]

#: the default joint stiffness is ``effort / DEFAULT_STIFFNESS_RAD`` [N m/rad]: the effort 0.1 rad off the setpoint
DEFAULT_STIFFNESS_RAD = DEFAULT_DEFLECTION_RAD
#: ... and a prismatic joint's ``effort / DEFAULT_STIFFNESS_M`` [N/m]: the effort 5 cm off, a soft jaw whose
#: squeeze offsets (a few mm at the loads graspopt plans for) outlast sub-millimetre errors of the object's size
#: and of the contacts' compliance (at 5 mm, the Panda's offsets were 0.1-0.4 mm and MuJoCo dropped the boxes)
DEFAULT_STIFFNESS_M = DEFAULT_DEFLECTION_M
#: the default contact normal stiffness is this many times the hand's largest normal stiffness at the contacts
CONTACT_OVER_HAND = 10.0
#: the default tangential contact stiffness over the normal one
TANGENTIAL_OVER_NORMAL = 0.8
#: the default torsional stiffness is ``k_n r^2`` with ``r = max(torsion coefficient, this)`` [m]
MIN_TORSION_RADIUS_M = 0.002
#: the default contact normal stiffness when every joint is rigid [N/m] (the contacts are then the only springs)
RIGID_HAND_CONTACT_N_PER_M = 1e5
#: a contact whose hand normal compliance is at most this share of the largest is rigid (no hand stiffness there)
RIGID_SHARE = 1e-9
#: eigenvalues of the (scaled) grasp stiffness below this share of the largest are its null space
KG_RCOND = 1e-10
#: a load whose part outside the range of G exceeds this share of its (scaled) size is not held
RANGE_TOL = 1e-8
#: the linear model is trusted while the object's predicted translation is at most this [m] ...
MAX_TRANSLATION_M = 1.5e-3
#: ... and its rotation at most this [deg] (a passive hold's setpoint keeps every load's motion within both)
MAX_ROTATION_DEG = 3.0
#: a predicted motion within its bound to this share of it (Clarabel's answers)
MOTION_RTOL = 1e-6
#: the bounds as reasons name them
MOTION_RANGE = f"{1e3 * MAX_TRANSLATION_M:g} mm and {MAX_ROTATION_DEG:g} deg"


@dataclass(frozen=True, eq=False)
class HoldInputs:
    """A posture at its contacts, as the holds need it (plain arrays, object frame = the solve's world).

    Attributes:
        model: the contact model (its shrunk cones are the holds' cones).
        points_m: (N, 3) contact points, fingertip order [m].
        normals: (N, 3) outward unit normals of the object at them.
        jacobians: N x (6, nq): each contact point's Jacobian ``[J_v; J_w]`` (world-aligned, the fingertip's
            link moving the point; :meth:`~graspopt.hands.gripper.Gripper.pin_jacobians`) [m/rad, 1].
        com_m: (3,) the centre of mass [m] (wrenches are about it).
        effort_limit_Nm: (nq,) ``effort_fraction * effort``; inf where a joint is unlimited [N m] (a limit
            that is not positive counts as none, as :func:`~graspopt.stage2.nlp.torque_limits_Nm` has it).
        min_normal_N: the squeeze margin: every contact's normal force at least this [N].
        joint_names: the actuators' names (reasons name joints by them; empty: ``joint j``).
        length_m: the characteristic length L of the unit coordinates [m] (None: the largest distance of a
            contact from the centre of mass, at least 1 mm).
        spring_Nm: (nq,) the actuator torques that hold the hand's joint springs at the posture, on top of
            ``J^T`` of the forces [N m] (:meth:`~graspopt.hands.gripper.Gripper.spring_torques`; None: zero).
    """

    model: ContactModel
    points_m: FloatArray
    normals: FloatArray
    jacobians: list[FloatArray]
    com_m: FloatArray
    effort_limit_Nm: FloatArray
    min_normal_N: float = 0.0
    joint_names: tuple[str, ...] = ()
    length_m: float | None = field(default=None)
    spring_Nm: FloatArray | None = field(default=None)

    def __post_init__(self) -> None:
        for name in ("points_m", "normals", "com_m", "effort_limit_Nm"):
            object.__setattr__(self, name, np.array(getattr(self, name), dtype=float))
        object.__setattr__(self, "points_m", self.points_m.reshape(-1, 3))
        object.__setattr__(self, "normals", self.normals.reshape(-1, 3))
        object.__setattr__(self, "jacobians", [np.array(J, dtype=float).reshape(6, -1) for J in self.jacobians])
        limits = self.effort_limit_Nm
        object.__setattr__(self, "effort_limit_Nm", np.where(limits > 0.0, limits, np.inf))  # 0, NaN: none
        if self.length_m is None:
            arm = float(np.linalg.norm(self.points_m - self.com_m, axis=1).max(initial=0.0))
            object.__setattr__(self, "length_m", max(arm, 1e-3))
        springs = np.zeros(self.nq) if self.spring_Nm is None else np.array(self.spring_Nm, dtype=float)
        object.__setattr__(self, "spring_Nm", springs.reshape(self.nq))

    @property
    def springs(self) -> FloatArray:
        """(nq,) :attr:`spring_Nm`, resolved."""
        assert self.spring_Nm is not None
        return self.spring_Nm

    @property
    def nq(self) -> int:
        """The number of actuated joints."""
        return len(self.effort_limit_Nm)

    @property
    def length(self) -> float:
        """The characteristic length L [m] (:attr:`length_m`, resolved)."""
        assert self.length_m is not None
        return float(self.length_m)

    def joint_label(self, j: int) -> str:
        """Joint ``j`` as a reason names it."""
        return self.joint_names[j] if j < len(self.joint_names) else str(j)


def default_stiffness_text(prismatic: NDArray[np.bool_] | None) -> str:
    """How a result names the default: ``effort / 0.1 rad`` (and ``/ 0.05 m`` for prismatic joints)."""
    text = f"effort / {DEFAULT_STIFFNESS_RAD:g} rad"
    if prismatic is not None and np.any(prismatic):
        text += f" (prismatic joints: effort / {DEFAULT_STIFFNESS_M:g} m)"
    return text


def joint_stiffness(
    effort: FloatArray,
    stiffness: FloatArray | None,
    prismatic: NDArray[np.bool_] | None = None,
    source: str = "[gripper] stiffness",
) -> tuple[FloatArray, str]:
    """The joint stiffness of a passive hold and where it came from.

    Args:
        effort: (nq,) the actuators' effort limits [N m] (prismatic: [N]).
        stiffness: (nq,) ``[gripper] stiffness`` [N m/rad] (inf: not listed, rigid), or None.
        prismatic: (nq,) which joints are prismatic (None: none).
        source: where a given ``stiffness`` came from (the report's ``stiffness_source``).

    Returns:
        ``(Kq, source)``: ``Kq`` (nq,) [N m/rad] ([N/m] prismatic; inf: rigid) and ``[gripper] stiffness`` or
        the default's description (``effort / 0.1 rad``, prismatic ``effort / 5 cm``; a joint without a usable
        effort, 0 or inf, is rigid).
    """
    if stiffness is not None:
        return np.array(stiffness, dtype=float), source
    e = np.asarray(effort, float)
    usable = np.isfinite(e) & (e > 0.0)
    Kq = np.where(usable, e / default_deflections(prismatic, len(e)), np.inf)
    return Kq, f"default: {default_stiffness_text(prismatic)}"


def inverse_stiffness(Kq: FloatArray) -> FloatArray:
    """``Kq^-1`` per joint [rad/(N m)]: 0 for a rigid joint (``Kq = inf``).

    Raises:
        GripperError: a stiffness that is not positive (NaN, 0 or negative).
    """
    K = np.asarray(Kq, float)
    if np.any(~(K > 0.0)):
        raise GripperError(f"gripper.stiffness: joint stiffness must be positive, got {K.tolist()}", field="stiffness")
    return np.where(np.isinf(K), 0.0, 1.0 / K)


def hand_jacobian(inputs: HoldInputs) -> FloatArray:
    """The hand Jacobian ``Jc`` ((sum of the contacts' variables) x nq): joint motion to the motion conjugate to x.

    Per contact: frictionless ``-n^T J_v`` (the finger moving into the object, along ``-n``: the motion
    conjugate to ``f_n``, since ``f = -f_n n``); hard ``J_v``; soft ``J_v`` and ``n^T J_w`` (the twist about
    the normal, conjugate to the torsion). ``Jc^T x`` is ``sum_i J_i^T [f_i; t_i n_i]`` [N m].
    """
    kind = inputs.model.effective_kind
    rows: list[FloatArray] = []
    for J, n in zip(inputs.jacobians, inputs.normals, strict=True):
        Jv, Jw = J[:3], J[3:]
        if kind == "frictionless":
            rows.append(-(n @ Jv)[None, :])
            continue
        rows.append(Jv)
        if kind == "soft":
            rows.append((n @ Jw)[None, :])
    return np.vstack(rows)


def grasp_matrix(inputs: HoldInputs) -> FloatArray:
    """The grasp matrix ``G`` (6 x sum of the contacts' variables): contact variables to the wrench about the COM."""
    basis = inputs.model.wrench_basis(inputs.points_m - inputs.com_m, inputs.normals)
    return np.concatenate(list(basis), axis=1)


def contact_compliance(model: ContactModel, normals: FloatArray, contact: ContactStiffness) -> FloatArray:
    """``Kc^-1``, block diagonal over the contacts, in their variables [m/N, rad/(N m)].

    A contact's stiffness block is ``k_n n n^T + k_t (I - n n^T)`` on its force (hard, soft), ``k_n``
    on ``f_n`` (frictionless) and ``k_tau`` on the torsion (soft); the compliance is its inverse.
    """
    kind = model.effective_kind
    blocks: list[FloatArray] = []
    for n in np.asarray(normals, float):
        if kind == "frictionless":
            blocks.append(np.array([[1.0 / contact.normal_N_per_m]]))
            continue
        nn = np.outer(n, n)
        b = nn / contact.normal_N_per_m + (np.eye(3) - nn) / contact.tangential_N_per_m
        if kind == "soft":
            b = np.block([[b, np.zeros((3, 1))], [np.zeros((1, 3)), np.array([[1.0 / contact.torsional_Nm_per_rad]])]])
        blocks.append(b)
    size = sum(len(b) for b in blocks)
    out = np.zeros((size, size))
    k = 0
    for b in blocks:
        out[k : k + len(b), k : k + len(b)] = b
        k += len(b)
    return out


def default_contact_stiffness(inputs: HoldInputs, Kq: FloatArray) -> ContactStiffness:
    """The contacts' default stiffness: stiffer than the hand, so that the hand's stiffness shares the load.

    ``k_n`` is :data:`CONTACT_OVER_HAND` (10) times the hand's largest normal stiffness at the contacts,
    ``1 / (n_i^T J_v,i Kq^-1 J_v,i^T n_i)``, over the contacts the hand's joints let yield (a contact whose
    normal compliance is at most :data:`RIGID_SHARE` of the largest is left out). When none yields: 10 times
    the largest finite joint stiffness over ``L^2`` (a joint's stiffness felt at the characteristic length),
    or :data:`RIGID_HAND_CONTACT_N_PER_M` when every joint is rigid. ``k_t = 0.8 k_n``;
    ``k_tau = k_n r^2`` with ``r = max(torsion coefficient, 2 mm)`` (the contact patch's radius).
    """
    kinv = inverse_stiffness(Kq)
    normal_rows = np.array([n @ J[:3] for J, n in zip(inputs.jacobians, inputs.normals, strict=True)])  # (N, nq)
    c = np.sum(kinv * normal_rows**2, axis=1)  # n^T J_v Kq^-1 J_v^T n per contact [m/N]
    top = float(c.max(initial=0.0))
    yielding = c[c > RIGID_SHARE * top] if top > 0.0 else c[:0]
    if len(yielding):
        k_n = CONTACT_OVER_HAND / float(yielding.min())
    else:
        finite = np.asarray(Kq, float)[np.isfinite(Kq)]
        L = inputs.length
        k_n = CONTACT_OVER_HAND * float(finite.max()) / L**2 if len(finite) else RIGID_HAND_CONTACT_N_PER_M
    r = max(inputs.model.torsion_m, MIN_TORSION_RADIUS_M)
    return ContactStiffness(k_n, TANGENTIAL_OVER_NORMAL * k_n, k_n * r * r)


@dataclass(frozen=True)
class StiffnessModel:
    """The linear grasp stiffness model at one posture (module docstring).

    Attributes:
        Jc: hand Jacobian (m x nq).
        G: grasp matrix (6 x m).
        C: compliance ``Kc^-1 + Jc Kq^-1 Jc^T`` (m x m).
        Kg: grasp stiffness ``G C^-1 G^T`` (6 x 6) [N/m, N, N m/rad].
        Kg_inv: its (generalised) inverse.
        A: (m x nq) contact variables per setpoint offset [N/rad].
        B: (m x 6) contact variables per load.
        range_basis: (6 x r) orthonormal basis of the range of ``G``, in scaled coordinates
            ``[F; M / L]``.
        length_m: the characteristic length L of that scaling [m].
        free_motions: ``6 - r``, the object's motions no contact resists.
    """

    Jc: FloatArray
    G: FloatArray
    C: FloatArray
    Kg: FloatArray
    Kg_inv: FloatArray
    A: FloatArray
    B: FloatArray
    range_basis: FloatArray
    length_m: float
    free_motions: int

    @classmethod
    def build(cls, inputs: HoldInputs, Kq: FloatArray, contact: ContactStiffness) -> StiffnessModel:
        """The model of a posture with joint stiffness ``Kq`` (nq,) [N m/rad] (inf: rigid) and contact stiffness."""
        Jc, G = hand_jacobian(inputs), grasp_matrix(inputs)
        C = contact_compliance(inputs.model, inputs.normals, contact) + (Jc * inverse_stiffness(Kq)) @ Jc.T
        C = 0.5 * (C + C.T)
        Cinv = np.linalg.inv(C)
        Cinv = 0.5 * (Cinv + Cinv.T)
        L = inputs.length
        S = np.array([1.0, 1.0, 1.0, 1.0 / L, 1.0 / L, 1.0 / L])  # [F; M / L]: one unit for every row
        Kg = G @ Cinv @ G.T
        lam, V = np.linalg.eigh(S[:, None] * Kg * S[None, :])
        keep = lam > KG_RCOND * max(float(lam.max()), 0.0)
        Vr = V[:, keep]
        Kg_inv = S[:, None] * ((Vr / lam[keep]) @ Vr.T) * S[None, :]
        B = -Cinv @ G.T @ Kg_inv
        A = (Cinv + B @ G @ Cinv) @ Jc
        return cls(Jc, G, C, Kg, Kg_inv, A, B, Vr, L, int(6 - keep.sum()))

    def forces(self, delta: FloatArray, w: FloatArray) -> FloatArray:
        """The contact variables ``A delta + B w`` (forces on the object [N], torsions [N m])."""
        return self.A @ np.asarray(delta, float) + self.B @ np.asarray(w, float)

    def displacement(self, delta: FloatArray, w: FloatArray) -> FloatArray:
        """The object's twist ``Kg^-1 (G C^-1 Jc delta + w)``: ``[translation [m]; rotation [rad]]`` about the COM.

        Along a free motion (:attr:`free_motions`) the model has no answer: that part is 0.
        """
        return self.motion_per_offset() @ np.asarray(delta, float) + self.Kg_inv @ np.asarray(w, float)

    def motion_per_offset(self) -> FloatArray:
        """(6 x nq) ``Kg^-1 G C^-1 Jc``: the object's twist per setpoint offset [m/rad, rad/rad]."""
        return self._motion_per_offset

    @functools.cached_property
    def _motion_per_offset(self) -> FloatArray:
        """:meth:`motion_per_offset`, solved once per model (every load's twist uses it)."""
        return self.Kg_inv @ self.G @ np.linalg.solve(self.C, self.Jc)

    def torques(self, x: FloatArray) -> FloatArray:
        """The actuator torques ``Jc^T x`` [N m] of contact variables ``x``."""
        return self.Jc.T @ np.asarray(x, float)

    def range_share(self, w: FloatArray) -> float:
        """The share of the load ``w`` (scaled ``[F; M / L]``) outside the range of ``G`` (0: it is resisted)."""
        L = self.length_m
        ws = np.concatenate([np.asarray(w[:3], float), np.asarray(w[3:], float) / L])
        size = float(np.linalg.norm(ws))
        if size == 0.0 or not math.isfinite(size):
            return 0.0 if size == 0.0 else math.inf
        out = ws - self.range_basis @ (self.range_basis.T @ ws)
        return float(np.linalg.norm(out)) / size

    def in_range(self, w: FloatArray) -> bool:
        """The contacts resist the load ``w``: it lies in the range of ``G`` (no free motion takes it)."""
        return self.range_share(w) <= RANGE_TOL


def motion_problem(twist: FloatArray) -> str:
    """Where a predicted twist leaves the linear model's range (empty when it does not).

    The model holds while the object's predicted motion stays small (:data:`MAX_TRANSLATION_M`,
    :data:`MAX_ROTATION_DEG`): it neglects how the contacts roll and slide on curved tips and
    surfaces, which a larger motion brings in (the object then settles elsewhere, or slips out).
    """
    t = float(np.linalg.norm(twist[:3]))
    r = math.degrees(float(np.linalg.norm(twist[3:])))
    if t <= MAX_TRANSLATION_M * (1.0 + MOTION_RTOL) and r <= MAX_ROTATION_DEG * (1.0 + MOTION_RTOL):
        return ""
    return (
        f"the stiffness model predicts it moves the object {1e3 * t:.3g} mm and turns it {r:.3g} deg, beyond "
        f"the {MOTION_RANGE} within which the model is trusted"
    )


def model_response(
    model: ContactModel,
    points_m: FloatArray,
    normals: FloatArray,
    jacobians: list[FloatArray],
    com_m: FloatArray,
    Kq: FloatArray,
    contact: ContactStiffness,
    delta: FloatArray,
    w: FloatArray,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The stiffness model's forces ``A delta + B w`` of one load and its twist (the verifier's recomputation).

    Args:
        model: the contact model.
        points_m: (N, 3) contact points, fingertip order [m].
        normals: (N, 3) outward unit normals.
        jacobians: N x (6, nq) the contact points' Jacobians.
        com_m: (3,) the centre of mass [m].
        Kq: (nq,) joint stiffness [N m/rad] (inf: rigid).
        contact: the contacts' stiffness.
        delta: (nq,) the setpoint offset ``setpoints - q`` [rad].
        w: ``[F; M]`` the load [N, N m] about the centre of mass.

    Returns:
        ``(forces (N, 3) [N], torsions (N,) [N m])`` on the object and the object's twist (6,)
        ``[translation [m]; rotation [rad]]``.
    """
    nq = len(np.asarray(Kq))
    inputs = HoldInputs(model, points_m, normals, jacobians, com_m, np.full(nq, np.inf))
    return load_response(StiffnessModel.build(inputs, Kq, contact), inputs, delta, w)


def load_response(
    sm: StiffnessModel, inputs: HoldInputs, delta: FloatArray, w: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """One load's ``(forces (N, 3) [N], torsions (N,) [N m], twist (6,))`` by the model ``sm`` of ``inputs``."""
    model, normals = inputs.model, inputs.normals
    forces, torsions = model.split(sm.forces(delta, w).reshape(len(normals), model.n_vars), normals)
    return forces, torsions, sm.displacement(delta, w)
