"""A result read back, verified: what its status claims, recomputed from the file's own problem.

:meth:`GraspResult.from_json <graspopt.results.grasp.GraspResult.from_json>`,
``graspopt view`` and ``graspopt verify`` trust nothing a result file says
about itself. Two steps:

1. **Structure** (:func:`check_structure`): ``status`` one of
   :data:`~graspopt.results.grasp.STATUSES`, ``reason_code`` one of
   :data:`~graspopt.results.grasp.REASON_CODES` and of that status (``""`` on
   ``success``), every array of its length (``q`` one value per actuated joint,
   the base 3 + 3, the 4x4 transform that of the base position and ZYX angles,
   ``assignment`` a permutation of the contacts), every number finite (NaN, or
   ``null`` where a number is required, is refused). A malformed file raises a
   one-line :class:`~graspopt.errors.ResultError` naming the field.
2. **Claims** (:func:`verify_result`): each a :class:`Claim` that holds, fails
   or is unverified (a check that cannot run here: the hand's URDF not on this
   machine, a package missing), collected in a :class:`Verification`:

   * stage 1, for every contact set the file gives: the wrench the forces hold
     is the problem's own (``problem.external_wrench()``; for capability
     synthesis, ``maximize_force``, that plus ``alpha`` times the problem's
     direction), their equilibrium about the problem's centre of mass below
     :data:`~graspopt.checks.contacts.EQUILIBRIUM_TOL`, the cones of the
     file's contact model, the points on the object's surface (1e-9 m) and,
     for a mesh of pieces (or with internal faces or filled holes), on the outer
     boundary of its file's solid (``outer_boundary``), the normals the
     surface's, the contacts apart, force closure when the problem asks for
     it, the squeeze margin;
   * the capability block: its forces hold ``w0 + alpha direction`` in their
     cones, ``w0`` is the task's own wrench, its torques are those of its
     forces at the first posture and within the efforts;
   * stage 2, for each posture: the fingertip error, the clearance (hand,
     touch zones, fingers) and the manipulability recomputed by
     :mod:`graspopt.checks.posture` (Pinocchio, coal) from the stored ``q``
     and base agree with the stored figures and meet the acceptance rules,
     the torques ``tau = sum_i J_i(p_i)^T w_i`` agree with the stored ones and
     are within the efforts when torque limits were on, the joint limits, the
     table and approach cone;
   * ``grasps`` (absent in older files: their grasp is the top-level one):
     each grasp's contact set and postures as the top-level ones above (claims
     ``grasps[k].stage1.equilibrium``, ``grasps[k].postures[j].clearance``,
     ...), ``grasps[0]`` the top-level grasp (``grasps[0].top_level``), no two
     grasps the same contacts and base pose (``grasps.distinct``),
     ``grasp_spread`` theirs, at least one grasp on success and none otherwise;
   * ``figures``: every figure the file repeats (objective, residual, epsilon,
     friction margins, effort use, the 4x4, the ``world`` block, ...) agrees
     with its recomputation from the file's own numbers.

   A negative answer (``infeasible``, ``unreachable``, ``failed``) is not
   re-derived (that would be a solve): its ``status`` claim is unverified,
   while the numbers it gives are checked as above.

The hand is loaded once per :class:`~graspopt.model.problem.GripperSpec` and
process (loading a URDF can take seconds).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, NoReturn

import numpy as np
from numpy.typing import NDArray

from ..checks.contacts import (
    CONE_TOL,
    EQUILIBRIUM_TOL,
    NORMAL_TOL,
    SURFACE_TOL,
    equilibrium_residual,
    inside_problems,
)
from ..errors import GripperError, ResultError, UnsupportedJoint, URDFError
from ..model.problem import TENDON_LIMITS, GripperSpec, Problem
from ..rotations import cross, pose_from_zyx
from .contact_set import ContactSet
from .grasp import GRASP_SOURCES, REASON_CODES, STATUSES, Grasp, GraspResult, to_jsonable
from .hold import HOLD_MODES
from .hold_claims import contact_set_claims
from .posture import PostureResult
from .spread import grasp_spread

if TYPE_CHECKING:
    from ..hands.gripper import Gripper

FloatArray = NDArray[np.float64]

__all__ = [
    "CLEARANCE_AGREE_M",
    "FIGURE_ATOL",
    "FIGURE_RTOL",
    "FINGERTIP_AGREE_M",
    "REASON_STATUS",
    "Claim",
    "ResultRefused",
    "Verification",
    "check_patches",
    "check_structure",
    "refuse_unless_ok",
    "verify_result",
]

#: the status each reason code goes with (INTERFACE.md's table)
REASON_STATUS: dict[str, str] = {
    "too_few_contacts": "infeasible",
    "two_hard_fingers": "infeasible",
    "frictionless_sphere": "infeasible",
    "frictionless_axisymmetric": "infeasible",
    "no_placement": "infeasible",
    "no_force_closure": "infeasible",
    "stage1_failed": "failed",
    "too_far_apart": "unreachable",
    "over_effort": "unreachable",
    "no_posture": "unreachable",
    "no_capability": "unreachable",
    "internal": "failed",
}
PROOFS = ("", "analytic", "certificate", "none")
CAPABILITY_STATUSES = ("success", "failed", "unbounded", "infeasible")

#: a stated figure agrees with its recomputation within ``FIGURE_ATOL + FIGURE_RTOL * |figure|``
FIGURE_RTOL = 1e-8
FIGURE_ATOL = 1e-12
#: a stated wrench (held, ``w0``, the direction) is the problem's within this times ``max(1, |wrench|)``
WRENCH_RTOL = 1e-9
#: the stored fingertip error agrees with Pinocchio's from the stored ``q`` and base within this [m]
FINGERTIP_AGREE_M = 1e-10
#: the stored clearance agrees with coal's within this [m] (twice the mesh distance's accuracy)
CLEARANCE_AGREE_M = 2e-6
#: the stored torques agree with ``J^T w`` within this times ``max(1, max |tau|)`` [N m]
TORQUE_RTOL = 1e-9
#: the capability block's forces and torques: the conic solver's accuracy, relative to the load or the effort
CAPABILITY_RTOL = 1e-6
#: ``grasps[0]``'s numbers (points, normals, forces, torsions, each posture's 4x4 and ``q``) are the top-level
#: grasp's within this times ``max(1, |value|)``
SAME_GRASP_RTOL = 1e-9
#: two grasps are the same grasp when their contact points (in any order) and their best postures' 4x4 base
#: transforms agree within this [m; the rotation's entries alike]
SAME_GRASP_TOL = 1e-6


@dataclass(frozen=True)
class Claim:
    """One thing a result file claims, and whether it holds here.

    Attributes:
        name: what is claimed (``stage1.equilibrium``, ``postures[0].clearance``, ...).
        holds: True (recomputed and it holds), False (it does not), None (unverified: the check
            cannot run here; ``detail`` says why).
        figure: the recomputed figure (None when there is none).
        limit: what the figure must meet, in words (``<= 1e-08 N, N m``).
        detail: the stored figure beside it, or what fails, or why it is unverified.
        field: the file's field the claim is about (named in a refusal).
    """

    name: str
    holds: bool | None
    figure: float | None = None
    limit: str = ""
    detail: str = ""
    field: str = ""

    def line(self) -> str:
        """The claim in one line: ``name: holds|FAILS: figure limit (detail)`` or ``name: unverified: reason``."""
        if self.holds is None:
            return f"{self.name}: unverified: {self.detail}"
        text = f"{self.name}: {'holds' if self.holds else 'FAILS'}: {self.measured()}"
        return text.rstrip() + (f" ({self.detail})" if self.detail else "")

    def measured(self) -> str:
        """The figure against its limit (``2.5e-15 <= 1e-08 N``; failing: ``1.2, not <= 1e-08 N``).

        A failing claim with a detail (which says what fails) shows its figure alone.
        """
        figure = "" if self.figure is None else f"{self.figure:.6g}"
        if not self.limit or (self.holds is False and self.detail):
            return figure
        sep = ", not " if self.holds is False else " "
        return f"{figure}{sep}{self.limit}" if figure else ("not " if self.holds is False else "") + self.limit

    def reason(self) -> str:
        """Why it fails or is unverified, in a few words: its figure against its limit, and its detail."""
        if self.holds is None:
            return self.detail
        if self.holds is False and self.detail and self.figure is not None:
            return f"recomputed {self.figure:.6g}: {self.detail}"
        return "; ".join(part for part in (self.measured(), self.detail) if part)


@dataclass(frozen=True)
class Verification:
    """Every claim of a result file, recomputed.

    Attributes:
        claims: the claims, in the order checked.
    """

    claims: tuple[Claim, ...]

    @property
    def failed(self) -> tuple[Claim, ...]:
        """The claims that do not hold."""
        return tuple(c for c in self.claims if c.holds is False)

    @property
    def unverified(self) -> tuple[Claim, ...]:
        """The claims that could not be checked here."""
        return tuple(c for c in self.claims if c.holds is None)

    @property
    def ok(self) -> bool:
        """No claim fails (some may be unverified)."""
        return not self.failed

    @property
    def verified(self) -> bool:
        """Every claim holds: none fails and none is unverified."""
        return self.ok and not self.unverified


class ResultRefused(ResultError):
    """A result file whose numbers do not hold up what it claims (a claim fails).

    Attributes:
        verification: every claim, the failing ones included.
        claim: the first claim that fails.
    """

    def __init__(self, message: str, *, path: str, verification: Verification) -> None:
        self.verification = verification
        self.claim = verification.failed[0]
        super().__init__(message, path=path, field=self.claim.field)


def refuse_unless_ok(verification: Verification, where: str, path: str) -> None:
    """Raise :class:`ResultRefused` (one line naming the first failing claim) unless no claim fails."""
    failed = verification.failed
    if not failed:
        return
    first = failed[0]
    more = f" (and {len(failed) - 1} more: {', '.join(c.name for c in failed[1:4])})" if len(failed) > 1 else ""
    message = f"{where} does not hold up: {first.name}: {first.reason()}{more}"
    raise ResultRefused(message, path=path, verification=verification)


# -- 1. structure -------------------------------------------------------------------------------------------
class _Fields:
    """Checks of a result file's fields; each failure a one-line :class:`ResultError` naming the field."""

    def __init__(self, where: str, path: str) -> None:
        self.where, self.path = where, path

    def bad(self, field: str, what: str) -> NoReturn:
        raise ResultError(f"{self.where}: {field}: {what}", path=self.path, field=field)

    def table(self, d: Mapping[str, Any], key: str, field: str, *, optional: bool = False) -> Mapping[str, Any]:
        if key not in d and optional:
            return {}
        v = self.get(d, key, field)
        if not isinstance(v, Mapping):
            self.bad(field, f"expected a table, got {_shown(v)}")
        return v

    def get(self, d: Mapping[str, Any], key: str, field: str) -> Any:
        if key not in d:
            self.bad(field, "missing")
        return d[key]

    def number(self, v: Any, field: str, *, null: bool = False) -> float | None:
        if v is None and null:
            return None
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            self.bad(field, f"expected a number, got {_shown(v)}")
        x = float(v) if abs(v) < 1e308 else math.inf  # an integer too large for a float is not finite either
        if not math.isfinite(x):
            self.bad(field, f"expected a finite number, got {_shown(v)}")
        return x

    def numbers(self, v: Any, field: str, n: int | None = None, *, null: bool = False, what: str = "") -> int:
        if not isinstance(v, list) or (n is not None and len(v) != n):
            size = f"{n} numbers" if n is not None else "a list of numbers"
            got = f"{len(v)}" if isinstance(v, list) else _shown(v)
            self.bad(field, f"expected {size}{f' ({what})' if what else ''}, got {got}")
        for i, x in enumerate(v):
            self.number(x, f"{field}[{i}]", null=null)
        return len(v)

    def rows(self, v: Any, field: str, n: int | None, cols: int, *, null: bool = False) -> int:
        if not isinstance(v, list) or (n is not None and len(v) != n):
            self.bad(field, f"expected {n if n is not None else 'a list of'} rows of {cols} numbers, got {_shown(v)}")
        for i, row in enumerate(v):
            self.numbers(row, f"{field}[{i}]", cols, null=null)
        return len(v)

    def text(self, v: Any, field: str, allowed: Sequence[str] | None = None) -> str:
        if not isinstance(v, str):
            self.bad(field, f"expected text, got {_shown(v)}")
        if allowed is not None and v not in allowed:
            self.bad(field, f"{v!r} is not one of {', '.join(repr(a) for a in allowed)}")
        return v

    def flag(self, v: Any, field: str) -> None:
        if not isinstance(v, bool):
            self.bad(field, f"expected true or false, got {_shown(v)}")

    def integers(self, v: Any, field: str) -> list[int]:
        if not isinstance(v, list) or any(isinstance(x, bool) or not isinstance(x, int) for x in v):
            self.bad(field, f"expected a list of integers, got {_shown(v)}")
        return list(v)

    def by_name(self, v: Any, field: str, names: Sequence[str] | None, *, null: bool = False) -> list[str]:
        if not isinstance(v, Mapping) or not all(isinstance(k, str) for k in v):
            self.bad(field, f"expected a table of numbers by joint name, got {_shown(v)}")
        if names is not None and list(v) != list(names):
            self.bad(field, f"expected the joints {list(names)}, got {list(v)}")
        for k, x in v.items():
            self.number(x, f"{field}.{k}", null=null)
        return list(v)


def _shown(v: Any) -> str:
    text = repr(v)
    return text if len(text) <= 40 else text[:37] + "..."


def check_structure(data: Mapping[str, Any], where: str, path: str = "") -> None:
    """Refuse a malformed result file: one :class:`ResultError` naming the field (module docstring, step 1).

    Args:
        data: the parsed file (its ``format`` already checked).
        where: how the file is named in errors (``result file 'r.json'``).
        path: the file's path, for the error ('' for a mapping).
    """
    f = _Fields(where, path)
    status = f.text(f.get(data, "status", "status"), "status", STATUSES)
    f.text(f.get(data, "message", "message"), "message")
    code = f.text(data.get("reason_code", ""), "reason_code")
    if status == "success" and code:
        f.bad("reason_code", f"a success has no reason code, got {code!r}")
    if status != "success":
        f.text(code, "reason_code", tuple(REASON_CODES))
        if REASON_STATUS.get(code, status) != status:
            f.bad("reason_code", f"{code!r} is a reason of {REASON_STATUS[code]!r} answers, not of {status!r}")
    f.text(data.get("proof", ""), "proof", PROOFS)
    f.text(data.get("stage2_note", ""), "stage2_note")
    f.table(data, "problem", "problem")
    if "external_wrench" in data:
        f.numbers(data["external_wrench"], "external_wrench", 6)
    contacts = f.get(data, "contacts", "contacts")
    if not isinstance(contacts, list):
        f.bad("contacts", f"expected a list of contacts, got {_shown(contacts)}")
    n = len(contacts)
    for i, c in enumerate(contacts):
        _contact_structure(f, c, f"contacts[{i}]")
    _stage1_structure(f, f.table(data, "stage1", "stage1"), n)
    postures = f.get(data, "postures", "postures")
    if not isinstance(postures, list):
        f.bad("postures", f"expected a list of postures, got {_shown(postures)}")
    if postures and not n:
        f.bad("postures", "postures without contacts")
    for k, p in enumerate(postures):
        if not isinstance(p, Mapping):
            f.bad(f"postures[{k}]", f"expected a table, got {_shown(p)}")
        _posture_structure(f, p, f"postures[{k}]", n)
    if data.get("capability") is not None:
        _capability_structure(f, f.table(data, "capability", "capability"), n)
    timing = f.table(data, "timing", "timing")
    for key in ("total_s", "stage1_s", "stage2_s", "build_s"):
        f.number(f.get(timing, key, f"timing.{key}"), f"timing.{key}")
    for key in ("simulation", "world", "grasp_spread"):
        if data.get(key) is not None:
            f.table(data, key, key)
    _grasps_structure(f, data)


def _grasps_structure(f: _Fields, data: Mapping[str, Any]) -> None:
    """The ``grasps`` list (absent in older files): each a source, contacts, stage-1 figures and postures."""
    if "grasps" not in data:
        return
    grasps = data["grasps"]
    if not isinstance(grasps, list):
        f.bad("grasps", f"expected a list of grasps, got {_shown(grasps)}")
    for k, g in enumerate(grasps):
        field = f"grasps[{k}]"
        if not isinstance(g, Mapping):
            f.bad(field, f"expected a table, got {_shown(g)}")
        f.text(f.get(g, "source", f"{field}.source"), f"{field}.source", GRASP_SOURCES)
        contacts = f.get(g, "contacts", f"{field}.contacts")
        if not isinstance(contacts, list) or not contacts:
            f.bad(f"{field}.contacts", f"expected a list of contacts, got {_shown(contacts)}")
        for i, c in enumerate(contacts):
            _contact_structure(f, c, f"{field}.contacts[{i}]")
        _stage1_figures_structure(f, f.table(g, "stage1", f"{field}.stage1"), len(contacts), f"{field}.stage1")
        postures = f.get(g, "postures", f"{field}.postures")
        if not isinstance(postures, list):
            f.bad(f"{field}.postures", f"expected a list of postures, got {_shown(postures)}")
        for j, p in enumerate(postures):
            if not isinstance(p, Mapping):
                f.bad(f"{field}.postures[{j}]", f"expected a table, got {_shown(p)}")
            _posture_structure(f, p, f"{field}.postures[{j}]", len(contacts))
        if g.get("simulation") is not None:
            f.table(g, "simulation", f"{field}.simulation")


def _contact_structure(f: _Fields, c: Any, field: str) -> None:
    if not isinstance(c, Mapping):
        f.bad(field, f"expected a table, got {_shown(c)}")
    for key in ("point", "normal", "force"):
        f.numbers(f.get(c, key, f"{field}.{key}"), f"{field}.{key}", 3)
    if "moment" in c:
        f.numbers(c["moment"], f"{field}.moment", 3)
    f.number(f.get(c, "torsion", f"{field}.torsion"), f"{field}.torsion")
    if "friction_margin" in c:
        f.number(c["friction_margin"], f"{field}.friction_margin")
    coords = f.table(c, "coords", f"{field}.coords")
    k = f.get(coords, "patch_index", f"{field}.coords.patch_index")
    if isinstance(k, bool) or not isinstance(k, int) or k < 0:
        f.bad(f"{field}.coords.patch_index", f"expected a patch number >= 0, got {_shown(k)}")
    for key in ("chart", "patch"):
        if key in coords:
            f.text(coords[key], f"{field}.coords.{key}")
    if "values" in coords:
        f.numbers(coords["values"], f"{field}.coords.values")


def _stage1_figures_structure(f: _Fields, s1: Mapping[str, Any], n: int, prefix: str) -> None:
    """A ``stage1`` block's figures (the top-level's or a grasp's): numbers with contacts (``null`` allowed without)."""
    none = n == 0
    if not none:
        f.numbers(f.get(s1, "held_wrench", f"{prefix}.held_wrench"), f"{prefix}.held_wrench", 6)
    for key in ("objective", "equilibrium_residual", "epsilon", "sigma_min", "least_normal_force"):
        if key in s1:
            f.number(s1[key], f"{prefix}.{key}", null=none)
    for key in ("epsilon_linf", "min_normal_force"):
        if key in s1:
            f.number(s1[key], f"{prefix}.{key}", null=True)
    if "force_closure" in s1:
        f.flag(s1["force_closure"], f"{prefix}.force_closure")


def _stage1_structure(f: _Fields, s1: Mapping[str, Any], n: int) -> None:
    """The ``stage1`` block: its figures, its time and its candidates."""
    _stage1_figures_structure(f, s1, n, "stage1")
    if "time_s" in s1:
        f.number(s1["time_s"], "stage1.time_s")
    cands = f.get(s1, "candidates", "stage1.candidates")
    if not isinstance(cands, list):
        f.bad("stage1.candidates", f"expected a list, got {_shown(cands)}")
    for k, cand in enumerate(cands):
        field = f"stage1.candidates[{k}]"
        if not isinstance(cand, Mapping):
            f.bad(field, f"expected a table, got {_shown(cand)}")
        f.numbers(f.get(cand, "held_wrench", f"{field}.held_wrench"), f"{field}.held_wrench", 6)
        for key in ("objective", "epsilon"):
            if key in cand:
                f.number(cand[key], f"{field}.{key}")
        if "force_closure" in cand:
            f.flag(cand["force_closure"], f"{field}.force_closure")
        items = f.get(cand, "contacts", f"{field}.contacts")
        if not isinstance(items, list) or not items:
            f.bad(f"{field}.contacts", f"expected a list of contacts, got {_shown(items)}")
        for i, c in enumerate(items):
            _contact_structure(f, c, f"{field}.contacts[{i}]")


def _posture_structure(f: _Fields, p: Mapping[str, Any], field: str, n: int) -> None:
    """A posture: joints by name, ``q`` one per actuated joint, the base, torques, efforts, the assignment."""
    joints = f.by_name(f.get(p, "joints", f"{field}.joints"), f"{field}.joints", None)
    mimic = f.table(p, "mimic", f"{field}.mimic", optional=True)
    actuated = [j for j in joints if j not in mimic]
    for name, m in mimic.items():
        if name not in joints or not isinstance(m, Mapping) or m.get("joint") not in actuated:
            f.bad(
                f"{field}.mimic.{name}",
                "expected a joint of `joints` coupled to an actuated one: joint, multiplier, offset",
            )
        for key in ("multiplier", "offset"):
            f.number(f.get(m, key, f"{field}.mimic.{name}.{key}"), f"{field}.mimic.{name}.{key}")
    names = ", ".join(actuated)
    f.numbers(f.get(p, "q", f"{field}.q"), f"{field}.q", len(actuated), what=f"one per actuated joint: {names}")
    _base_structure(f, p, field)
    f.by_name(f.get(p, "torques", f"{field}.torques"), f"{field}.torques", joints)
    if mimic:
        f.by_name(f.get(p, "actuator_torques", f"{field}.actuator_torques"), f"{field}.actuator_torques", actuated)
    f.by_name(f.get(p, "effort", f"{field}.effort"), f"{field}.effort", actuated, null=True)
    for key in ("stiffness", "setpoints"):
        if key in p:
            f.by_name(p[key], f"{field}.{key}", None)
            if not set(p[key]) <= set(actuated):
                f.bad(f"{field}.{key}", f"expected values of the actuated joints {actuated}, got {list(p[key])}")
    order = f.integers(f.get(p, "assignment", f"{field}.assignment"), f"{field}.assignment")
    if sorted(order) != list(range(n)):
        f.bad(f"{field}.assignment", f"expected each of the contacts 0..{n - 1} once, got {order}")
    f.number(f.get(p, "fingertip_error", f"{field}.fingertip_error"), f"{field}.fingertip_error")
    f.number(f.get(p, "clearance", f"{field}.clearance"), f"{field}.clearance", null=True)  # null: no geometry
    f.numbers(f.get(p, "manipulability", f"{field}.manipulability"), f"{field}.manipulability", len(order))
    for key in ("objective", "time_s", "max_abs_torque", "max_effort_use"):
        f.number(f.get(p, key, f"{field}.{key}"), f"{field}.{key}")
    tendons = f.table(p, "tendons", f"{field}.tendons", optional=True)
    for name in tendons:
        t = f.table(tendons, name, f"{field}.tendons.{name}")
        f.text(
            f.get(t, "limit", f"{field}.tendons.{name}.limit"),
            f"{field}.tendons.{name}.limit",
            (*TENDON_LIMITS, "middle"),
        )
        f.number(f.get(t, "force", f"{field}.tendons.{name}.force"), f"{field}.tendons.{name}.force")
    if "hold" in p or "disturbances" in p:
        _hold_structure(f, p, field, n, actuated)


def _hold_structure(f: _Fields, p: Mapping[str, Any], field: str, n: int, actuated: list[str]) -> None:
    """A posture's ``hold`` (mode, setpoints, stiffness) and its ``disturbances``, one entry per load."""
    hold = f.table(p, "hold", f"{field}.hold")
    f.text(f.get(hold, "mode", f"{field}.hold.mode"), f"{field}.hold.mode", HOLD_MODES)
    f.flag(f.get(hold, "held", f"{field}.hold.held"), f"{field}.hold.held")
    f.number(f.get(hold, "max_effort_use", f"{field}.hold.max_effort_use"), f"{field}.hold.max_effort_use", null=True)
    if "setpoints" in hold:
        f.by_name(hold["setpoints"], f"{field}.hold.setpoints", actuated)
    if "stiffness" in hold:  # a rigid joint is left out
        f.by_name(hold["stiffness"], f"{field}.hold.stiffness", None)
        if not set(hold["stiffness"]) <= set(actuated):
            f.bad(f"{field}.hold.stiffness", f"expected values of the actuated joints {actuated}")
    if "contact_stiffness" in hold:
        cs = f.table(hold, "contact_stiffness", f"{field}.hold.contact_stiffness")
        for key in ("normal", "tangential", "torsional"):
            f.number(f.get(cs, key, f"{field}.hold.contact_stiffness.{key}"), f"{field}.hold.contact_stiffness.{key}")
    loads = f.get(p, "disturbances", f"{field}.disturbances")
    if not isinstance(loads, list):
        f.bad(f"{field}.disturbances", f"expected a list of loads, got {_shown(loads)}")
    for k, d in enumerate(loads):
        at = f"{field}.disturbances[{k}]"
        if not isinstance(d, Mapping):
            f.bad(at, f"expected a table, got {_shown(d)}")
        f.text(f.get(d, "name", f"{at}.name"), f"{at}.name")
        f.text(d.get("reason", ""), f"{at}.reason")
        f.numbers(f.get(d, "wrench", f"{at}.wrench"), f"{at}.wrench", 6)
        f.rows(f.get(d, "forces", f"{at}.forces"), f"{at}.forces", n, 3)
        f.numbers(f.get(d, "torsions", f"{at}.torsions"), f"{at}.torsions", n)
        f.by_name(f.get(d, "torques", f"{at}.torques"), f"{at}.torques", actuated)
        f.number(f.get(d, "max_effort_use", f"{at}.max_effort_use"), f"{at}.max_effort_use", null=True)
        for key in ("displacement", "rotation_deg"):
            f.number(f.get(d, key, f"{at}.{key}"), f"{at}.{key}")
        f.numbers(f.get(d, "twist", f"{at}.twist"), f"{at}.twist", 6)
        f.flag(f.get(d, "held", f"{at}.held"), f"{at}.held")


def _base_structure(f: _Fields, p: Mapping[str, Any], field: str) -> None:
    """``base_position`` [3], ``base_zyx`` [3] and ``base_transform``, the 4x4 of those two."""
    f.numbers(f.get(p, "base_position", f"{field}.base_position"), f"{field}.base_position", 3)
    f.numbers(f.get(p, "base_zyx", f"{field}.base_zyx"), f"{field}.base_zyx", 3)
    f.rows(f.get(p, "base_transform", f"{field}.base_transform"), f"{field}.base_transform", 4, 4)
    T = np.array(p["base_transform"], float)
    want = pose_from_zyx(np.array(p["base_position"], float), np.array(p["base_zyx"], float))
    if float(np.abs(T - want).max()) > 1e-9:
        f.bad(f"{field}.base_transform", "is not the transform of base_position and base_zyx")


def _capability_structure(f: _Fields, cap: Mapping[str, Any], n: int) -> None:
    status = f.text(f.get(cap, "status", "capability.status"), "capability.status", CAPABILITY_STATUSES)
    d = f.get(cap, "direction", "capability.direction")
    if not isinstance(d, list) or len(d) not in (3, 6):
        f.bad("capability.direction", f"expected 3 or 6 numbers, got {_shown(d)}")
    f.numbers(d, "capability.direction")
    if not any(d):
        f.bad("capability.direction", "is zero")
    f.numbers(f.get(cap, "w0", "capability.w0"), "capability.w0", 6)
    unsolved = status != "success"
    f.number(f.get(cap, "alpha", "capability.alpha"), "capability.alpha", null=unsolved)
    if "held_wrench" in cap:
        f.numbers(cap["held_wrench"], "capability.held_wrench", 6, null=unsolved)
    active = f.get(cap, "active", "capability.active")
    if not isinstance(active, list) or not all(isinstance(a, str) for a in active):
        f.bad("capability.active", f"expected a list of names, got {_shown(active)}")
    f.rows(f.get(cap, "forces", "capability.forces"), "capability.forces", n, 3)
    f.numbers(f.get(cap, "torsions", "capability.torsions"), "capability.torsions", n)
    f.by_name(f.get(cap, "torques", "capability.torques"), "capability.torques", None)
    f.number(f.get(cap, "time_s", "capability.time_s"), "capability.time_s")
    for key in ("limiting", "solver_status", "synthesis"):
        if key in cap:
            f.text(cap[key], f"capability.{key}")
    if cap.get("two_stage_alpha") is not None:
        f.number(cap["two_stage_alpha"], "capability.two_stage_alpha")


def check_patches(result: GraspResult, where: str, path: str = "") -> None:
    """Refuse a contact whose ``patch_index`` is not a patch of the problem's object (a :class:`ResultError`)."""
    shape = result.problem.object
    sets = [("contacts", result.contacts)] if result.contacts is not None else []
    sets += [(f"stage1.candidates[{k}].contacts", cs) for k, cs in enumerate(result.candidates)]
    sets += [(f"grasps[{k}].contacts", g.contacts) for k, g in enumerate(result.grasps)]
    for prefix, cs in sets:
        for i, (point, patch) in enumerate(zip(cs.points_m, cs.patches, strict=True)):
            try:
                shape.patch_name(int(patch))
                shape.normals(point[None], np.array([patch]))
            except (IndexError, KeyError, ValueError):
                field = f"{prefix}[{i}].coords.patch_index"
                raise ResultError(
                    f"{where}: {field}: {int(patch)} is not a patch of the {shape.kind}", path=path, field=field
                ) from None


# -- 2. claims ------------------------------------------------------------------------------------------------
def verify_result(result: GraspResult, data: Mapping[str, Any]) -> Verification:
    """Every claim of a result read back from ``data`` (its file, structure checked), recomputed here.

    Args:
        result: the result built from ``data``.
        data: the parsed file.
    """
    claims = [Claim("structure", True, detail="every field present, of its length, finite")]
    claims += _status_claims(result)
    held = _held_wrench(result)
    if result.contacts is not None:
        claims += _contact_claims("stage1", result.contacts, held, result.problem, floor=True)
        for k, cand in enumerate(result.candidates):
            claims.append(_merged(f"stage1.candidates[{k}]", _contact_claims("", cand, held, result.problem)))
    claims += _capability_claims(result)
    claims += contact_set_claims(result)
    claims += _posture_claims(result)
    claims += _grasp_claims(result, data)
    claims.append(_figures(result, data))
    return Verification(tuple(claims))


def _status_claims(result: GraspResult) -> list[Claim]:
    """What the status says about the contacts and postures being there."""
    problem, status = result.problem, result.status
    if status != "success":
        why = f"the answer {status} ({result.reason_code}) is not re-derived here (that would be a solve)"
        return [Claim("status", None, detail=why, field="status")]
    n = problem.solve.stage1.n_contacts
    got = result.contacts.n_contacts if result.contacts is not None else 0
    out = [Claim("contacts", got == n, float(got), f"== {n} ([solve] contacts)", field="contacts")]
    tips = len(problem.gripper.fingertips)
    if result.stage2_note:
        skipped = not problem.solve.posture or n != tips
        detail = "" if skipped else f"stage 2 ran ([solve] posture, {n} contacts, {tips} fingertips)"
        limit = "skipped: [solve] posture = false or N != fingertips"
        out.append(Claim("postures", skipped, None, limit, detail, "stage2_note"))
    else:
        k = len(result.postures)
        out.append(Claim("postures", k > 0, float(k), ">= 1 (stage 2 ran)", field="postures"))
    return out


def _held_wrench(result: GraspResult) -> FloatArray:
    """The wrench the contacts must hold: the problem's own; for capability synthesis plus ``alpha`` d."""
    w = result.problem.external_wrench()
    cap = result.capability
    if cap is None or cap.synthesis != "coupled" or not math.isfinite(cap.alpha):
        return w
    return np.asarray(w + cap.alpha * _synthesis_direction(result.problem))


def _synthesis_direction(problem: Problem) -> FloatArray:
    """``maximize_force``'s unit force (object frame) at the centre of mass, about the origin."""
    d3 = problem.object_task().maximize_force
    if d3 is None:
        return np.zeros(6)
    u = np.asarray(d3, float) / float(np.linalg.norm(d3))
    return problem.object.wrench_about_origin(np.concatenate([u, np.zeros(3)]))


def _agrees(a: FloatArray, b: FloatArray, rtol: float) -> tuple[bool, float]:
    gap = float(np.abs(np.asarray(a, float) - np.asarray(b, float)).max(initial=0.0))
    return gap <= rtol * max(1.0, float(np.abs(b).max(initial=0.0))), gap


def _contact_claims(
    prefix: str, cs: ContactSet, held: FloatArray, problem: Problem, *, floor: bool = False, field: str = ""
) -> list[Claim]:
    """A contact set's claims: held wrench, equilibrium about the COM, cones, surface, normals, distance, closure.

    ``field`` is the file's field named in a refusal (default: ``contacts`` for ``stage1``, else ``prefix``).
    """
    shape, model, s1 = problem.object, problem.contact, problem.solve.stage1
    field = field or ("contacts" if prefix == "stage1" else prefix)

    def claim(what: str, holds: bool, figure: float | None, limit: str, detail: str = "") -> Claim:
        return Claim(f"{prefix}.{what}" if prefix else what, holds, figure, limit, detail, field)

    ok, gap = _agrees(cs.held_wrench, held, WRENCH_RTOL)
    out = [claim("held_wrench", ok, gap, f"<= {WRENCH_RTOL:g} x |wrench| from the problem's own", "")]
    com = shape.com_m
    about_com = np.concatenate([held[:3], held[3:] - cross(com, held[:3])])
    res = equilibrium_residual(cs.points_m - com, cs.forces_N, cs.moments_Nm, about_com)
    out.append(claim("equilibrium", res <= EQUILIBRIUM_TOL, res, f"<= {EQUILIBRIUM_TOL:g} N, N m (about the COM)"))
    scale = max(1.0, float(np.abs(cs.forces_N).max(initial=0.0)))
    cone = float(model.cone_violation(cs.forces_N, cs.torsions_Nm, cs.normals).max(initial=0.0))
    out.append(claim("cones", cone <= CONE_TOL * scale, cone, f"<= {CONE_TOL * scale:.3g} N ({model.kind} contacts)"))
    surf = float(np.abs(shape.signed_distance(cs.points_m)).max(initial=0.0))
    out.append(claim("surface", surf <= SURFACE_TOL, surf, f"<= {SURFACE_TOL:g} m from the {shape.kind}'s surface"))
    inside = inside_problems(shape, cs.points_m, cs.normals)
    if inside is not None:  # a mesh of pieces, internal faces or holes: no contact inside the file's solid
        limit = "== 0 (contacts inside the solid or off the mesh file's faces)"
        out.append(claim("outer_boundary", not inside, float(len(inside)), limit, "; ".join(inside)))
    nerr = float(np.abs(shape.normals(cs.points_m, cs.patches) - cs.normals).max(initial=0.0))  # patches checked
    out.append(claim("normals", nerr <= NORMAL_TOL, nerr, f"<= {NORMAL_TOL:g} from the surface normals"))
    pts = cs.points_m
    d = min((float(np.linalg.norm(a - b)) for i, a in enumerate(pts) for b in pts[i + 1 :]), default=math.inf)
    dmin = s1.min_contact_distance_m
    out.append(claim("distance", d >= dmin - 1e-9, d, f">= {dmin:g} m apart ([solve] min_contact_distance)"))
    if s1.stability == "force_closure":
        out.append(claim("force_closure", cs.force_closure, None, "by the independent test ([solve] stability)"))
    if floor:
        least = cs.least_normal_force_N
        margin = cs.normal_floor_N - CONE_TOL * scale
        out.append(
            claim("squeeze", least >= margin, least, f">= {cs.normal_floor_N:.6g} N ({prefix}.min_normal_force)")
        )
    return out


def _merged(name: str, claims: list[Claim]) -> Claim:
    """One claim for several: holds when all do, the first failure's words."""
    bad = [c for c in claims if c.holds is not True]
    if not bad:
        return Claim(name, True, None, "held wrench, equilibrium, cones, surface, normals, distance", field=name)
    first = bad[0]
    return Claim(name, first.holds, first.figure, first.limit, f"{first.name}: {first.reason()}", name)


def _capability_claims(result: GraspResult) -> list[Claim]:
    """The capability block: ``w0`` the task's, its forces hold ``w0 + alpha d`` in their cones."""
    cap, c = result.capability, result.contacts
    if cap is None:
        return []
    w = result.problem.external_wrench()
    ok, gap = _agrees(cap.w0_wrench, w, WRENCH_RTOL)
    limit = f"<= {WRENCH_RTOL:g} x |wrench| from the problem's own external wrench"
    out = [Claim("capability.w0", ok, gap, limit, field="capability.w0")]
    if cap.synthesis == "coupled":
        ok, gap = _agrees(cap.direction, _synthesis_direction(result.problem), WRENCH_RTOL)
        limit = f"<= {WRENCH_RTOL:g} from task.maximize_force's, at the COM"
        out.append(Claim("capability.direction", ok, gap, limit, field="capability.direction"))
    if cap.status != "success" or not math.isfinite(cap.alpha) or c is None:
        return out
    held = cap.held_wrench
    moments = cap.torsions_Nm[:, None] * c.normals
    res = equilibrium_residual(c.points_m, cap.forces_N, moments, held)
    tol = CAPABILITY_RTOL * max(1.0, float(np.linalg.norm(held)))
    out.append(Claim("capability.equilibrium", res <= tol, res, f"<= {tol:.3g} N, N m", field="capability"))
    scale = max(1.0, float(np.abs(cap.forces_N).max(initial=0.0)))
    cone = float(result.problem.contact.cone_violation(cap.forces_N, cap.torsions_Nm, c.normals).max(initial=0.0))
    cl = CAPABILITY_RTOL * scale
    out.append(Claim("capability.cones", cone <= cl, cone, f"<= {cl:.3g} N", field="capability.forces"))
    return out


# -- stage 2 -------------------------------------------------------------------------------------------------
_HANDS: dict[GripperSpec, Gripper] = {}
#: the ``[gripper]`` keys whose values name the hand's joints or tendons: a name the hand has not refuses the file
TABLE_FIELDS = frozenset({"gripper.effort", "gripper.stiffness", "gripper.tendon_ends"})
#: hands kept loaded (one per GripperSpec)
HANDS_KEPT = 16


def _hand(spec: GripperSpec) -> tuple[Gripper | None, str, bool]:
    """The file's hand (loaded once per spec), or None, why, and whether that refuses the file.

    A hand file missing here, a package not installed or a model graspopt cannot load leaves the postures
    unverified; a hand the file's own ``[gripper]`` table does not describe (an effort, a stiffness or a tendon
    end it names for a joint or tendon the model has not: :data:`TABLE_FIELDS`) refuses them.
    """
    if spec in _HANDS:
        return _HANDS[spec], "", False
    path = Path(spec.mjcf) if spec.mjcf else spec.urdf_path
    if not path.is_file():
        return None, f"the hand's {'MJCF' if spec.mjcf else 'URDF'} {str(path)!r} is not on this machine", False
    try:
        from ..hands.gripper import Gripper

        gripper = Gripper.from_spec(spec)
    except ImportError as exc:
        return None, f"{exc.name or exc} is not installed", False
    except GripperError as exc:
        if exc.field in TABLE_FIELDS and not isinstance(exc, (URDFError, UnsupportedJoint)):
            return None, f"the file's [gripper] table does not describe its hand: {exc}", True
        return None, f"the hand cannot be loaded here: {exc}", False
    if len(_HANDS) >= HANDS_KEPT:
        _HANDS.pop(next(iter(_HANDS)))
    _HANDS[spec] = gripper
    return gripper, "", False


def _posture_claims(result: GraspResult, prefix: str = "", *, capability: bool = True) -> list[Claim]:
    """Every posture's claims and the capability's torques, by Pinocchio and coal; unverified without the hand.

    Args:
        result: the postures and the contacts they reach (a grasp's: a copy with its contacts and postures).
        prefix: before each claim's name (``grasps[1].``).
        capability: also the capability block's torques (the top-level grasp's).
    """
    if not result.postures or result.contacts is None:
        return []
    gripper, why, refused = _hand(result.problem.gripper)
    names = [f"{prefix}postures[{k}]" for k in range(len(result.postures))]
    if gripper is None:
        ok = False if refused else None
        out = [Claim(name, ok, detail=f"fingertips, clearance, torques: {why}", field=name) for name in names]
        if capability and result.capability is not None and result.capability.status == "success":
            out.append(Claim("capability.torques", None, detail=why, field="capability.torques"))
        return out
    out = []
    for name, post in zip(names, result.postures, strict=True):
        out += _one_posture(name, post, result, gripper)
    return out + (_capability_torques(result, gripper) if capability else [])


def _not_the_hands(name: str, post: PostureResult, gripper: Gripper) -> Claim | None:
    """A failing claim when the posture is not one of this hand: other joints, another number of fingertips."""
    if list(post.joint_names) != list(gripper.joint_names) or len(post.q) != gripper.nq:
        detail = f"the hand has {gripper.nq} actuated joints ({', '.join(gripper.joint_names)}), the file gives " + (
            f"{len(post.q)} ({', '.join(post.joint_names)})"
        )
        return Claim(f"{name}.q", False, None, "", detail, f"{name}.q")
    tips = len(gripper.tip_ids)
    if len(post.assignment) != tips:
        detail = f"the hand has {tips} fingertips, the posture assigns {len(post.assignment)} contacts"
        return Claim(f"{name}.assignment", False, None, "", detail, f"{name}.assignment")
    return None


def _one_posture(name: str, post: PostureResult, result: GraspResult, gripper: Gripper) -> list[Claim]:
    """One posture against the hand: its joints, limits, fingertips, clearance, torques, efforts, environment."""
    mismatch = _not_the_hands(name, post, gripper)
    if mismatch is not None:
        return [mismatch]
    from ..checks.posture import FINGERTIP_TOL_M, check_posture, face_cone_problems

    c, problem = result.contacts, result.problem
    assert c is not None
    o = post.assignment
    T, points = post.base_transform, c.points_m[o]
    targets, angles = gripper.contact_targets(T, post.q, points, c.normals[o])
    chk = check_posture(
        gripper, problem.object, T, post.q, targets, c.wrenches[o], points_m=points, manipulability_floor=0.0,
        effort_Nm=None,
    )  # fmt: skip
    out = [_assignment_claim(name, post, gripper), _limits_claim(name, post, gripper)]
    problems = []
    if chk.fingertip_error_m > FINGERTIP_TOL_M:
        problems.append(f"a fingertip {chk.fingertip_error_m:.3g} m from its contact > {FINGERTIP_TOL_M:g} m")
    problems += gripper.normal_problems(angles)
    problems += face_cone_problems(
        gripper, problem.object, T, post.q, points, c.normals[o], c.forces_N[o], c.torsions_Nm[o], c.model,
        problem.solve.stage2.hold is not None,
    )  # fmt: skip
    problems += _disagrees(post.fingertip_error_m, chk.fingertip_error_m, FINGERTIP_AGREE_M, "m")
    limit = f"<= {FINGERTIP_TOL_M:g} m"
    out.append(_checked(f"{name}.fingertip_error", chk.fingertip_error_m, limit, problems, post.fingertip_error_m))
    out.append(_clearance_claim(name, post, chk))
    out += _torque_claims(name, post, result, gripper, chk.tau_Nm)
    floor = problem.solve.stage2.manipulability_floor
    least = min(chk.manipulability, default=math.inf)
    problems = [f"a finger's {least:.6g} < the floor {floor:g}"] if least < floor - 1e-7 else []
    if not _agrees(np.array(post.manipulability), np.array(chk.manipulability), FIGURE_RTOL)[0]:
        problems.append(f"stored {post.manipulability}, recomputed {chk.manipulability}")
    limit = f">= {floor:g} ([solve] manipulability_floor)"
    out.append(_checked(f"{name}.manipulability", least, limit, problems, min(post.manipulability, default=math.inf)))
    out.append(_mechanism_claim(name, gripper, T, post.q, chk.tau_Nm, c.wrenches[o], points))
    from .hold_claims import hold_claims

    out += hold_claims(name, post, result, gripper)
    env = problem.environment
    if env.table is not None or env.approach is not None:
        from ..checks.posture import environment_problems

        bad = environment_problems(gripper, T, post.q, env)
        out.append(Claim(f"{name}.environment", not bad, None, "table and approach", "; ".join(bad), name))
    return out


def _mechanism_claim(
    name: str, gripper: Gripper, T: FloatArray, q: FloatArray, tau: FloatArray, wrenches: FloatArray, points: FloatArray
) -> Claim:
    """The hand can do what the posture asks (:mod:`graspopt.checks.posture`).

    Its servo setpoints in their range, its tendons within their length limits, its one-way couplings loaded their
    way, every contact on its fingertip's own link.
    """
    from ..checks.posture import TIP_REACH_TOL_M, coupling_problems, reach_problems, servo_problems, tendon_problems

    bad = (
        servo_problems(gripper, q, tau)
        + tendon_problems(gripper, q)
        + coupling_problems(gripper, T, q, wrenches, points)
    )
    bad += reach_problems(gripper, T, q, points)
    limit = (
        f"servo setpoints and tendons in range, couplings loaded their way, contacts within {TIP_REACH_TOL_M:g} m "
        "of the hand"
    )
    return Claim(f"{name}.mechanism", not bad, None, limit, "; ".join(bad), name)


def _disagrees(stored: float, computed: float, tol: float, unit: str) -> list[str]:
    """``["stored X, not within tol of it"]`` when a stored figure is not its recomputation's (infinities equal)."""
    if stored == computed or abs(stored - computed) <= tol:
        return []
    return [f"stored {stored:.6g}, not within {tol:g} {unit} of it"]


def _checked(name: str, figure: float, limit: str, problems: list[str], stored: float) -> Claim:
    """A claim about a recomputed figure: holds without problems (the detail then shows the stored figure)."""
    detail = "; ".join(problems) if problems else f"stored {stored:.6g}"
    return Claim(name, not problems, figure, limit, detail, name)


def _assignment_claim(name: str, post: PostureResult, gripper: Gripper) -> Claim:
    fixed = gripper.assignment
    ok = fixed is None or tuple(post.assignment) == tuple(fixed)
    limit = f"{len(gripper.tip_ids)} fingertips" + (
        f", [gripper] assignment {list(fixed)}" if fixed is not None else ""
    )
    return Claim(f"{name}.assignment", ok, None, limit, f"{post.assignment}", f"{name}.assignment")


def _limits_claim(name: str, post: PostureResult, gripper: Gripper) -> Claim:
    from ..checks.posture import LIMIT_TOL

    over = np.maximum(gripper.lower - post.q, post.q - gripper.upper)
    worst = float(over.max(initial=-math.inf))
    return Claim(f"{name}.joint_limits", worst <= LIMIT_TOL, worst, "<= 0 beyond the URDF's limits", "", f"{name}.q")


def _clearance_claim(name: str, post: PostureResult, chk: Any) -> Claim:
    """The hand's clearance (stored and recomputed), the fingertips' touch depths and the fingers' overlap."""
    from ..checks.posture import FINGER_ENTRY_TOL_M, HAND_ENTRY_TOL_M, TIP_ENTRY_TOL_M

    clr, stored = float(chk.clearance_m), float(post.clearance_m)
    problems = _disagrees(stored, clr, CLEARANCE_AGREE_M, "m")
    if clr < -HAND_ENTRY_TOL_M:
        problems.append(f"the hand enters the object by {-clr:.3g} m > {HAND_ENTRY_TOL_M:g}")
    deepest = max(chk.touch_m, default=0.0)
    if deepest > TIP_ENTRY_TOL_M:
        problems.append(f"a fingertip's link enters the object by {deepest:.3g} m > {TIP_ENTRY_TOL_M:g}")
    if chk.finger_clearance_m < -FINGER_ENTRY_TOL_M:
        problems.append(f"fingers overlap by {-chk.finger_clearance_m:.3g} m > {FINGER_ENTRY_TOL_M:g}")
    return _checked(f"{name}.clearance", clr, f">= {-HAND_ENTRY_TOL_M:g} m", problems, stored)


def _tendon_problems(
    stored: dict[str, tuple[str, float]], recomputed: dict[str, tuple[str, float]], tol: float
) -> list[str]:
    """The stored coupling tendons (limit, force) against the hand's limits and the forces ``J^T w`` needs.

    A file without them (written before results reported them) has no tendon figure to check.
    """
    if not stored:
        return []
    if set(stored) != set(recomputed):
        return [f"the stored tendons {sorted(stored)} are not the hand's coupling tendons {sorted(recomputed)}"]
    out = []
    for name, (limit, force) in recomputed.items():
        s_limit, s_force = stored[name]
        if s_limit != limit:
            out.append(f"tendon {name} stored at its {s_limit} limit; the hand rests it on its {limit} one")
        elif abs(s_force - force) > tol:
            out.append(f"tendon {name}'s force stored {s_force:.6g}, recomputed {force:.6g}")
    return out


def _torque_claims(
    name: str, post: PostureResult, result: GraspResult, gripper: Gripper, tau: FloatArray
) -> list[Claim]:
    """The stored torques (and coupled joints', and the objective) against ``J^T w``; the efforts."""
    from ..checks.posture import EFFORT_RTOL

    c = result.contacts
    assert c is not None
    o = post.assignment
    scale = max(1.0, float(np.abs(tau).max(initial=0.0)))
    gap = float(np.abs(post.tau_Nm - tau).max(initial=0.0))
    tendons: dict[str, tuple[str, float]] = {}
    if post.mimic or gripper.tendons:
        own = gripper.pin_joint_torques(post.base_transform, post.q, c.wrenches[o], c.points_m[o])
        mimic = np.array([own[gripper.model_joint_names.index(mj.name)] for mj in post.mimic])
        gap = max(gap, float(np.abs(post.mimic_tau_Nm - mimic).max(initial=0.0)))
        tendons = gripper.tendon_forces(own)
    s2 = result.problem.solve.stage2
    objective = float(np.abs(tau).max(initial=0.0)) if s2.objective == "max_torque" else float(np.sum(tau**2))
    problems = [f"the stored torques are {gap:.3g} N m from J^T w"] if gap > TORQUE_RTOL * scale else []
    problems += _tendon_problems(post.tendons, tendons, TORQUE_RTOL * scale)
    if abs(objective - post.objective) > FIGURE_ATOL + FIGURE_RTOL * abs(objective):
        problems.append(f"objective stored {post.objective:.6g}, recomputed {objective:.6g}")
    detail = "; ".join(problems)
    limit = f"<= {TORQUE_RTOL * scale:.3g} N m from J^T w"
    out = [Claim(f"{name}.torques", not problems, gap, limit, detail, f"{name}.torques")]
    effort_ok, effort = _effort_same(post, gripper)
    limit = "N m from the hand's effort limits"
    out.append(Claim(f"{name}.effort", effort_ok, effort, limit, "", f"{name}.effort"))
    if s2.torque_limits:
        coupled = result.capability is not None and result.capability.synthesis == "coupled"
        fraction = 1.0 if coupled else s2.effort_fraction  # capability synthesis uses the whole effort
        limit = np.asarray(gripper.effort, float) * fraction
        usable = np.isfinite(limit) & (limit > 0)
        use = float(np.max(np.abs(tau[usable]) / limit[usable], initial=0.0))
        out.append(
            Claim(f"{name}.effort_use", use <= 1 + EFFORT_RTOL, use, f"<= 1 (of {fraction:g} x effort)", "", name)
        )
    return out


def _effort_same(post: PostureResult, gripper: Gripper) -> tuple[bool, float]:
    a, b = np.asarray(post.effort_Nm, float), np.asarray(gripper.effort, float)
    same = bool(np.all((a == b) | (np.abs(a - b) <= FIGURE_RTOL * np.abs(b))))
    finite = np.isfinite(a) & np.isfinite(b)
    return same, float(np.abs(a[finite] - b[finite]).max(initial=0.0))


def _capability_torques(result: GraspResult, gripper: Gripper) -> list[Claim]:
    """The capability's torques: its forces through the first posture's ``J^T``, within the efforts."""
    cap, c = result.capability, result.contacts
    if cap is None or c is None or cap.status != "success" or not math.isfinite(cap.alpha):
        return []
    post = result.postures[0]
    o = post.assignment
    wrenches = np.concatenate([cap.forces_N, cap.torsions_Nm[:, None] * c.normals], axis=1)[o]
    tau = gripper.pin_torques(post.base_transform, post.q, wrenches, c.points_m[o])
    if list(cap.joint_names) != list(gripper.joint_names):
        return [Claim("capability.torques", False, None, "", "not the hand's joints", "capability.torques")]
    effort = np.asarray(gripper.effort, float)
    limit = CAPABILITY_RTOL * max(1.0, float(np.abs(effort[np.isfinite(effort)]).max(initial=1.0)))
    gap = float(np.abs(tau - cap.tau_Nm).max(initial=0.0))
    usable = np.isfinite(effort) & (effort > 0)
    use = float(np.max(np.abs(tau[usable]) / effort[usable], initial=0.0))
    ok = gap <= limit and use <= 1 + CAPABILITY_RTOL
    detail = f"effort use {use:.6g} (<= 1)"
    return [Claim("capability.torques", ok, gap, f"<= {limit:.3g} N m from J^T w", detail, "capability.torques")]


# -- many grasps ---------------------------------------------------------------------------------------------
def _grasp_claims(result: GraspResult, data: Mapping[str, Any]) -> list[Claim]:
    """The file's ``grasps``: each grasp's claims, the first the top-level grasp, no two the same, their spread.

    Each grasp's claims are the top-level ones' (stage 1 of its contacts, stage 2 of each of its postures),
    named ``grasps[k].stage1.equilibrium``, ``grasps[k].postures[j].clearance``, ...; a file without
    ``grasps`` (an older version) has none to check: its grasp is the top-level one.
    """
    if "grasps" not in data:
        return []
    grasps = result.grasps
    n = len(grasps)
    if not result.found:
        return [Claim("grasps", n == 0, float(n), f"== 0 for a {result.status} answer", field="grasps")]
    out = [Claim("grasps", n >= 1, float(n), ">= 1 (the top-level grasp at least)", field="grasps")]
    if not grasps:
        return out
    out.append(_first_grasp_claim(result, grasps[0]))
    held = _held_wrench(result)
    for k, g in enumerate(grasps):
        if k == 0 and g.contacts is result.contacts and g.postures is result.postures:
            continue  # the file's top-level grasp itself (the same numbers): its claims are the top-level ones
        out += _one_grasp(f"grasps[{k}]", g, result, held)
    return [*out, _distinct_claim(grasps), _spread_claim(grasps, data)]


def _one_grasp(name: str, g: Grasp, result: GraspResult, held: FloatArray) -> list[Claim]:
    """One grasp's claims, as the top-level grasp's: its contacts' (stage 1) and each posture's (stage 2)."""
    problem = result.problem
    n, got = problem.solve.stage1.n_contacts, g.contacts.n_contacts
    out = [Claim(f"{name}.contacts", got == n, float(got), f"== {n} ([solve] contacts)", field=f"{name}.contacts")]
    out += _contact_claims(f"{name}.stage1", g.contacts, held, problem, floor=True, field=f"{name}.contacts")
    k = len(g.postures)
    if result.stage2_note:
        out.append(Claim(f"{name}.postures", k == 0, float(k), "== 0 (stage 2 did not run)", field=f"{name}.postures"))
    else:
        out.append(Claim(f"{name}.postures", k > 0, float(k), ">= 1 (stage 2 ran)", field=f"{name}.postures"))
    own = replace(result, contacts=g.contacts, postures=g.postures)
    return out + _posture_claims(own, f"{name}.", capability=False)


def _first_grasp_claim(result: GraspResult, g: Grasp) -> Claim:
    """``grasps[0]`` is the top-level grasp: its contacts, postures and simulation (within SAME_GRASP_RTOL)."""
    problems = []
    c = result.contacts
    labels = {"points_m": "points", "normals": "normals", "forces_N": "forces", "torsions_Nm": "torsions"}
    for attr, label in labels.items():
        mine, top = getattr(g.contacts, attr), None if c is None else getattr(c, attr)
        if top is None or mine.shape != top.shape or not _agrees(mine, top, SAME_GRASP_RTOL)[0]:
            problems.append(f"its contact {label} are not the top-level ones")
    if len(g.postures) != len(result.postures):
        problems.append(f"{len(g.postures)} postures, the top level has {len(result.postures)}")
    for j, (a, b) in enumerate(zip(g.postures, result.postures, strict=False)):  # the lengths compared above
        same_q = a.q.shape == b.q.shape and _agrees(a.q, b.q, SAME_GRASP_RTOL)[0]
        same_base = _agrees(a.base_transform, b.base_transform, SAME_GRASP_RTOL)[0]
        if list(a.assignment) != list(b.assignment) or not (same_q and same_base):
            problems.append(f"its postures[{j}] is not the top-level postures[{j}]")
    if g.simulation != result.simulation:
        problems.append("its simulation is not the top-level one")
    limit = "the top-level contacts, postures and simulation"
    return Claim("grasps[0].top_level", not problems, None, limit, "; ".join(problems[:3]), "grasps[0]")


def _same_grasp(a: Grasp, b: Grasp) -> bool:
    """The same contact points (in any order) and the same best base pose (or no posture), within SAME_GRASP_TOL."""
    pa, pb = a.contacts.points_m, b.contacts.points_m
    if pa.shape != pb.shape:
        return False
    gaps = np.linalg.norm(pa[:, None, :] - pb[None, :, :], axis=2)
    if gaps.min(axis=1).max(initial=0.0) > SAME_GRASP_TOL or gaps.min(axis=0).max(initial=0.0) > SAME_GRASP_TOL:
        return False
    if not a.postures or not b.postures:
        return not a.postures and not b.postures
    gap = np.abs(a.postures[0].base_transform - b.postures[0].base_transform).max()
    return bool(gap <= SAME_GRASP_TOL)


def _distinct_claim(grasps: Sequence[Grasp]) -> Claim:
    """No two grasps the same (contacts and base pose)."""
    pairs = itertools.combinations(range(len(grasps)), 2)
    same = [f"grasps[{a}] and grasps[{b}]" for a, b in pairs if _same_grasp(grasps[a], grasps[b])]
    limit = f"== 0 pairs with the same contacts and base pose (within {SAME_GRASP_TOL:g} m)"
    detail = "; ".join(f"{w} are the same grasp" for w in same[:3])
    return Claim("grasps.distinct", not same, float(len(same)), limit, detail, "grasps")


def _spread_claim(grasps: Sequence[Grasp], data: Mapping[str, Any]) -> Claim:
    """``grasp_spread`` is there with two grasps or more, and is their spread recomputed."""
    stated = data.get("grasp_spread")
    if len(grasps) < 2:
        detail = "" if stated is None else "given for a single grasp"
        return Claim("grasp_spread", stated is None, None, "absent with one grasp", detail, "grasp_spread")
    if not isinstance(stated, Mapping):
        return Claim("grasp_spread", False, None, "", f"missing with {len(grasps)} grasps", "grasp_spread")
    again = to_jsonable(grasp_spread(grasps))
    gaps: list[tuple[float, str]] = []
    _compare(dict(stated), again, "grasp_spread", gaps.append)
    missing = [k for k in again if k not in stated]
    first = next((w for g, w in gaps if g > 0), "")
    if not first and missing:
        first = f"grasp_spread: {', '.join(missing)} missing"
    worst = max((g for g, _ in gaps), default=0.0)
    limit = f"<= {FIGURE_RTOL:g} relative from the grasps' best postures"
    return Claim("grasp_spread", not first, worst, limit, first, "grasp_spread")


# -- the figures the file repeats ------------------------------------------------------------------------
#: blocks not recomputed from the file's numbers: its source (the problem), words, wall times, MuJoCo's report
_NOT_FIGURES = ("graspopt_version", "problem", "message", "timing", "simulation")


def _figures(result: GraspResult, data: Mapping[str, Any]) -> Claim:
    """Every figure the file states agrees with its recomputation from the file's own numbers."""
    again = result.to_dict()
    gaps: list[tuple[float, str]] = []
    for key, value in data.items():
        if key in again and key not in _NOT_FIGURES:
            _compare(value, again[key], key, gaps.append)
    worst = max((g for g, _ in gaps), default=0.0)
    first = next((w for g, w in gaps if g > 0), "")
    limit = f"<= {FIGURE_RTOL:g} relative (+ {FIGURE_ATOL:g})"
    return Claim("figures", not first, worst, limit, first, first.split(":", 1)[0] if first else "")


def _compare(stated: Any, computed: Any, where: str, report: Callable[[tuple[float, str]], None]) -> None:
    """Report ``(gap, words)`` for each stated value that differs from the recomputed one (0 when close)."""
    if isinstance(computed, Mapping) and isinstance(stated, Mapping):
        for k in stated:
            if k in computed:
                _compare(stated[k], computed[k], f"{where}.{k}", report)
        return
    if isinstance(computed, list) and isinstance(stated, list) and len(computed) == len(stated):
        for i, (a, b) in enumerate(zip(stated, computed, strict=True)):
            _compare(a, b, f"{where}[{i}]", report)
        return
    if _is_number(stated) and _is_number(computed):
        gap = abs(stated - computed)
        close = gap <= FIGURE_ATOL + FIGURE_RTOL * max(abs(stated), abs(computed))
        words = f"{where}: stated {stated!r}, is {computed!r}"
        report((0.0, "") if close else (gap / max(abs(computed), 1e-300), words))
        return
    if stated != computed or type(stated) is not type(computed):
        report((math.inf, f"{where}: stated {_shown(stated)}, is {_shown(computed)}"))


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)
