"""Everything graspopt answers about one problem, and the result file (``"format": "graspopt.result/1"``).

The JSON layout is fixed by INTERFACE.md; fields may be added, never changed.
:meth:`GraspResult.from_json` reads a result file back: its contact sets,
postures and capability are rebuilt from the file's numbers and their
residuals and quality figures recomputed from them, so
``GraspResult.from_json(r.to_dict()).to_dict() == r.to_dict()``; and it is
verified (:mod:`graspopt.results.verify`): a file whose numbers do not hold
up what its status claims, or that is malformed, is refused.

A result lists its grasps (``grasps``, best first; the top-level contacts,
postures and simulation are the first's) and their spread
(:func:`graspopt.results.spread.grasp_spread`); :meth:`GraspResult.grasp`
picks one.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ..errors import FileMissing, GraspoptError, ProblemError, ResultError, ResultUnverifiable
from ..model.problem import BUNDLED_GRIPPERS, GripperSpec, Problem
from ..objects.shapes import Shape, SmoothShape
from .capability import Capability
from .contact_set import ContactSet
from .posture import PostureResult
from .spread import grasp_spread

if TYPE_CHECKING:
    from .verify import Verification

FloatArray = NDArray[np.float64]

__all__ = [
    "FORMAT",
    "GRASP_SOURCES",
    "REASON_CODES",
    "STATUSES",
    "Grasp",
    "GraspResult",
    "Timing",
    "read_json",
    "to_jsonable",
]

FORMAT = "graspopt.result/1"
STATUSES = ("success", "infeasible", "unreachable", "failed")

#: machine-readable causes of a non-success answer (``reason_code``), for planning code to branch on
REASON_CODES: dict[str, str] = {
    "too_few_contacts": "fewer contacts than force closure needs with this contact model",
    "two_hard_fingers": "two hard-finger contacts are never force closure",
    "frictionless_sphere": "frictionless forces on a sphere all pass through its centre",
    "no_force_closure": "every stage-1 start was proved locally infeasible",
    "stage1_failed": "no stage-1 start converged to a verified contact set",
    "too_far_apart": "the contacts lie farther apart than the fingertips can span",
    "over_effort": "a posture reaches the contacts but needs more joint torque than the effort limits give",
    "disturbance": "no grasp found holds every load of the task's disturbance set (the message names the load)",
    "no_posture": "no posture reaches the contacts within joint limits, clearance and manipulability floor",
    "no_capability": "no posture of the two-stage grasps holds any extra force along the direction",
    "frictionless_axisymmetric": "frictionless forces on a surface of revolution all meet its axis, so they can "
    "never resist a moment about it",
    "no_placement": "a verified conic infeasibility certificate shows that no placement of the contacts satisfies "
    "stage 1",
    "internal": "an internal failure",
}


def to_jsonable(value: Any) -> Any:
    """Numpy scalars and arrays -> plain Python (full-precision floats; NaN and inf -> null)."""
    if isinstance(value, dict):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [to_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return to_jsonable(value.tolist())
    if isinstance(value, (np.floating, float)):
        v = float(value)
        return v if math.isfinite(v) else None
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value


@dataclass
class Timing:
    """Wall times in [s], and whether stage 2's DE surrogates ran compiled by the end (:mod:`graspopt.compiled`)."""

    total_s: float = 0.0
    stage1_s: float = 0.0
    stage2_s: float = 0.0
    build_s: float = 0.0
    compiled: bool = False

    def to_dict(self) -> dict[str, float | bool]:
        return {
            "total_s": self.total_s,
            "stage1_s": self.stage1_s,
            "stage2_s": self.stage2_s,
            "build_s": self.build_s,
            "compiled": self.compiled,
        }


#: how a grasp was found: stage 1's contacts reached by stage 2 (the paper's method), contacts from the hand
#: (antipodal pairs, palm poses with the fingers closed), or contacts, forces and posture solved together
GRASP_SOURCES = ("two-stage", "hand-first", "coupled")


@dataclass
class Grasp:
    """One verified grasp: a contact set with its forces and the postures that reach it.

    Attributes:
        contacts: the contact set (points, normals, forces; its stage-1 figures are computed from them).
        postures: verified postures for it, best first (fingertip ``i`` on contact ``assignment[i]``).
        source: how it was found, one of :data:`GRASP_SOURCES`.
        simulation: its MuJoCo check (the report's mapping), None when not simulated.
    """

    contacts: ContactSet
    postures: list[PostureResult]
    source: str = "two-stage"
    simulation: dict[str, Any] | None = None

    @property
    def objective(self) -> float:
        """Stage 1's objective of its forces [N^2]: the grasps are ranked by it."""
        return float(self.contacts.objective)


def _version() -> str:
    from .. import __version__

    return __version__


@dataclass
class GraspResult:
    """Everything graspopt answers about one problem.

    Attributes:
        status: ``success``, ``infeasible``, ``unreachable`` or ``failed``.
        message: why, for any status but success (on success, notes such as symmetry).
        problem: the problem as solved.
        reason_code: for any status but success, a key of :data:`REASON_CODES`.
        contacts: the chosen contact set (None when stage 1 found none).
        candidates: all distinct stage-1 contact sets, best first.
        postures: postures for the chosen contact set, best first.
        capability: the wrench-capability block, when asked for.
        stage2_note: why stage 2 did not run, when it did not.
        proof: what backs an ``infeasible`` answer: ``analytic`` (mechanics), ``certificate`` (a verified
            conic infeasibility certificate) or ``none`` (only the search failed; also for ``failed``);
            ``""`` on success.
        timing: wall times.
        simulation: the MuJoCo check of the best posture (``[solve] simulate``; the report's mapping,
            :meth:`graspopt.sim.SimReport.to_dict`), None when not asked for.
        verification: for a result read back by :meth:`from_json`, every claim of its file recomputed
            (unverified ones included); None for a result solved here or read with ``verify=False``.
        grasps: the verified grasps (``[solve] grasps``), best first; on success the first is
            ``contacts``, ``postures`` and ``simulation``.
    """

    status: str
    message: str
    problem: Problem
    reason_code: str = ""
    contacts: ContactSet | None = None
    candidates: list[ContactSet] = field(default_factory=list)
    postures: list[PostureResult] = field(default_factory=list)
    capability: Capability | None = None
    stage2_note: str = ""
    proof: str = ""
    timing: Timing = field(default_factory=Timing)
    simulation: dict[str, Any] | None = None
    verification: Verification | None = field(default=None, repr=False, compare=False)
    grasps: list[Grasp] = field(default_factory=list)

    @property
    def found(self) -> bool:
        """True for ``success``."""
        return self.status == "success"

    @property
    def external_wrench(self) -> FloatArray:
        """``[F + m g ; M]``: the task's total external wrench (at the COM) about the object frame's origin."""
        return self.problem.external_wrench()

    # -- many grasps -----------------------------------------------------------------------
    def listed_grasps(self) -> list[Grasp]:
        """The grasps the result file lists (``grasps``), best first.

        :attr:`grasps` when there are any; a success without them (solved by a code path that does not
        fill them, or read from a file of an older version): its top-level grasp alone; any other
        status: none.
        """
        if not self.found:
            return []
        if self.grasps:
            return self.grasps
        if self.contacts is None:
            return []
        coupled = self.capability is not None and self.capability.synthesis == "coupled"
        return [Grasp(self.contacts, self.postures, "coupled" if coupled else "two-stage", self.simulation)]

    def grasp(self, k: int) -> GraspResult:
        """A copy of this result whose top-level grasp is grasp ``k`` (of :meth:`listed_grasps`), alone.

        Its ``contacts``, ``postures`` and ``simulation`` are grasp ``k``'s and its ``grasps`` that one
        grasp; the capability block (computed at the first grasp's best posture) is kept for ``k = 0``
        only.

        Raises:
            ProblemError: ``k`` is not the number of one of the grasps (field ``--grasp``).
        """
        grasps = self.listed_grasps()
        if isinstance(k, bool) or not isinstance(k, int) or not 0 <= k < len(grasps):
            n = len(grasps)
            which = f"0 to {n - 1}" if n else "none: a result with no grasp"
            raise ProblemError("--grasp", f"{k!r} is not one of the result's {n} grasp(s) ({which})", value=k)
        g = grasps[k]
        return replace(
            self,
            contacts=g.contacts,
            postures=list(g.postures),
            simulation=g.simulation,
            grasps=[g],
            capability=self.capability if k == 0 else None,
        )

    # -- the result file -------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """The result file as a JSON-ready mapping (INTERFACE.md)."""
        shape, chart = self.problem.object, self.problem.solve.stage1.chart
        c = self.contacts
        linf = c.epsilon_linf if c and self.problem.solve.stage1.epsilon_linf else None
        stage1: dict[str, Any] = {
            **_stage1_figures(c),
            "epsilon_linf": linf,
            "candidates": [
                {
                    "objective": k.objective,
                    "force_closure": k.force_closure,
                    "epsilon": k.epsilon,
                    "held_wrench": k.held_wrench.tolist(),
                    "contacts": _contacts_to_json(k, shape, chart),
                }
                for k in self.candidates
            ],
            "time_s": self.timing.stage1_s,
        }
        out: dict[str, Any] = {
            "format": FORMAT,
            "graspopt_version": _version(),
            "status": self.status,
            "message": self.message,
            "reason_code": self.reason_code,
            "problem": self.problem.to_dict(),
            "external_wrench": self.external_wrench.tolist(),
            "contacts": _contacts_to_json(c, shape, chart) if c else [],
            "stage1": stage1,
            "postures": [p.to_dict() for p in self.postures],
            "stage2_note": self.stage2_note,
            "proof": self.proof,
            "timing": self.timing.to_dict(),
        }
        if self.capability is not None:
            out["capability"] = self.capability.to_dict()
        if self.problem.environment.placed:
            out["world"] = self._world()
        if self.simulation is not None:
            out["simulation"] = self.simulation
        grasps = self.listed_grasps()
        out["grasps"] = [_grasp_to_json(g, shape, chart) for g in grasps]
        if len(grasps) >= 2:
            out["grasp_spread"] = grasp_spread(grasps)
        return to_jsonable(out)

    def _world(self) -> dict[str, Any]:
        """The contacts and the hand's base poses in the world (``[environment] world_T_object``)."""
        T = self.problem.environment.world_T_object
        R, t = T[:3, :3], T[:3, 3]
        c = self.contacts
        contacts = [
            {"point": (R @ p + t).tolist(), "normal": (R @ n).tolist(), "force": (R @ f).tolist()}
            for p, n, f in (zip(c.points_m, c.normals, c.forces_N, strict=True) if c else ())
        ]
        bases = [(T @ post.base_transform).tolist() for post in self.postures]
        return {"world_T_object": T.tolist(), "contacts": contacts, "world_T_base": bases}

    def to_json(self, indent: int | None = 2) -> str:
        """The result file's text."""
        return json.dumps(self.to_dict(), indent=indent, allow_nan=False)

    def write_json(self, path: str | Path) -> None:
        """Write the result file."""
        Path(path).write_text(self.to_json() + "\n", encoding="utf-8")

    @classmethod
    def from_json(cls, source: str | Path | dict[str, Any], *, verify: bool = True) -> GraspResult:
        """Read a result file (a path, or its parsed mapping) back, and verify it.

        Contact sets, postures and capability are rebuilt from the file's
        numbers; residuals, margins and quality figures are recomputed from
        them. The file's structure is always checked (every field there, of its
        length, finite). With ``verify`` (the default) every claim of its status
        is recomputed from its own problem (:mod:`graspopt.results.verify`):
        one that fails refuses the file; those that cannot be checked here (the
        hand's URDF missing) are kept in :attr:`verification` and do not raise.

        Args:
            source: a result file's path or its parsed mapping (not changed).
            verify: recompute the claims; ``False`` only for callers that need the data
                and have a reason not to (say it where they call).

        Raises:
            ResultError: the file cannot be read, is not a graspopt result file, or a field is
                missing or malformed (one line, naming the file and the field);
                :class:`~graspopt.results.verify.ResultRefused` when a claim fails (naming it);
                :class:`~graspopt.errors.ResultUnverifiable` when its problem cannot be rebuilt on this
                machine (its mesh file or a package folder is missing): nothing could be checked.
        """
        from .verify import check_patches, check_structure, refuse_unless_ok, verify_result

        data, where, path = read_json(source)
        check_structure(data, where, path)
        try:
            result = _from_dict(data)
        except FileMissing as exc:
            raise ResultUnverifiable(
                f"{where} cannot be verified here: {exc} (not on this machine)",
                path=path,
                field=exc.field,
                missing=exc.path,
            ) from None
        except GraspoptError as exc:
            raise ResultError(f"{where}: bad problem: {exc}", path=path, field=exc.field) from None
        except KeyError as exc:
            raise ResultError(f"{where} is malformed: missing key {exc}", path=path) from None
        except (TypeError, ValueError, IndexError, AttributeError) as exc:
            raise ResultError(f"{where} is malformed: {type(exc).__name__}: {exc}", path=path) from None
        check_patches(result, where, path)
        if verify:
            result.verification = verify_result(result, data)
            refuse_unless_ok(result.verification, where, path)
        return result


def read_json(source: str | Path | dict[str, Any]) -> tuple[dict[str, Any], str, str]:
    """A result file's parsed mapping, how to name it in errors and its path ('' for a mapping).

    Raises:
        ResultError: the file cannot be read or is not a graspopt result file.
    """
    path = str(source) if isinstance(source, (str, Path)) else ""
    data = _read(Path(source)) if isinstance(source, (str, Path)) else source
    where = f"result file {path!r}" if path else "result mapping"
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        got = data.get("format") if isinstance(data, dict) else type(data).__name__
        raise ResultError(
            f"{where} is not a graspopt result file (format {got!r}; graspopt {_version()} reads {FORMAT!r})",
            path=path,
        )
    return data, where, path


def _read(path: Path) -> Any:
    """A result file's parsed JSON."""
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ResultError(f"result file {str(path)!r} does not exist", path=str(path)) from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ResultError(f"cannot read result file {str(path)!r}: {exc}", path=str(path)) from None


def _contacts_to_json(cs: ContactSet, shape: Shape, chart: str) -> list[dict[str, Any]]:
    """The result file's ``contacts`` list."""
    out = []
    sph = SmoothShape.spherical_coords(cs.points_m) if chart == "spherical" else cs.points_m
    margin = cs.friction_margin
    for i in range(cs.n_contacts):
        out.append(
            {
                "point": cs.points_m[i].tolist(),
                "normal": cs.normals[i].tolist(),
                "force": cs.forces_N[i].tolist(),
                "moment": cs.moments_Nm[i].tolist(),
                "torsion": float(cs.torsions_Nm[i]),
                "friction_margin": float(margin[i]),
                "coords": {
                    "chart": chart,
                    "patch": shape.patch_name(int(cs.patches[i])),
                    "patch_index": int(cs.patches[i]),
                    "values": sph[i].tolist(),
                },
            }
        )
    return out


def _stage1_figures(c: ContactSet | None) -> dict[str, Any]:
    """A contact set's stage-1 figures, computed from it (``null`` figures without one)."""
    return {
        "objective": c.objective if c else None,
        "equilibrium_residual": c.equilibrium_residual if c else None,
        "held_wrench": c.held_wrench.tolist() if c else None,
        "force_closure": c.force_closure if c else False,
        "epsilon": c.epsilon if c else None,
        "sigma_min": c.sigma_min if c else None,
        "min_normal_force": c.normal_floor_N if c else None,
        "least_normal_force": c.least_normal_force_N if c else None,
    }


def _grasp_to_json(g: Grasp, shape: Shape, chart: str) -> dict[str, Any]:
    """One entry of the result file's ``grasps``."""
    out: dict[str, Any] = {
        "source": g.source,
        "contacts": _contacts_to_json(g.contacts, shape, chart),
        "stage1": _stage1_figures(g.contacts),
        "postures": [p.to_dict() for p in g.postures],
    }
    if g.simulation is not None:
        out["simulation"] = g.simulation
    return out


def _contacts_from_json(items: list[dict[str, Any]], problem: Problem, s1: dict[str, Any]) -> ContactSet:
    """A contact set from a ``contacts`` list and the ``stage1`` block (or a candidate) it goes with.

    The squeeze margin is the top-level or the grasp's ``stage1.min_normal_force`` (a candidate's
    block has none: the caller sets the top-level one).
    """
    return ContactSet(
        points_m=np.array([c["point"] for c in items], float).reshape(-1, 3),
        normals=np.array([c["normal"] for c in items], float).reshape(-1, 3),
        forces_N=np.array([c["force"] for c in items], float).reshape(-1, 3),
        torsions_Nm=np.array([c["torsion"] for c in items], float),
        patches=np.array([c["coords"]["patch_index"] for c in items], dtype=np.int64),
        model=problem.contact,
        held_wrench=np.array(s1["held_wrench"], float),
        length_m=problem.object.characteristic_length,
        com_m=problem.object.com_m,
        normal_floor_N=float(s1.get("min_normal_force") or 0.0),  # the squeeze margin the forces were solved with
    )


def _same_contacts(a: ContactSet, b: ContactSet) -> bool:
    """The same numbers: points, normals, forces, torsions, patches, held wrench and squeeze margin."""
    arrays = ("points_m", "normals", "forces_N", "torsions_Nm", "patches", "held_wrench")
    return a.normal_floor_N == b.normal_floor_N and all(np.array_equal(getattr(a, n), getattr(b, n)) for n in arrays)


def _grasps_from_json(
    items: list[dict[str, Any]], d: dict[str, Any], problem: Problem, known: list[ContactSet], postures: list[Any]
) -> list[Grasp]:
    """The ``grasps`` list (``[]`` for a file of an older version).

    A grasp's contacts, postures or simulation the same as the top-level ones (contacts: or a candidate's)
    are those objects: the first grasp is the top-level grasp itself.
    """
    out = []
    for g in items:
        cs = _contacts_from_json(g["contacts"], problem, g["stage1"])
        cs = next((k for k in known if _same_contacts(k, cs)), cs)
        same = g["postures"] == d["postures"]
        posts = postures if same else [PostureResult.from_dict(p) for p in g["postures"]]
        sim = g.get("simulation")
        out.append(Grasp(cs, posts, g["source"], d.get("simulation") if sim == d.get("simulation") else sim))
    return out


def _bundled_name(urdf: Any) -> Any:
    """A bundled gripper's name for its path in a result file (written by this or another install)."""
    if not isinstance(urdf, str):
        return urdf
    path = Path(urdf)
    for name in BUNDLED_GRIPPERS:
        here = GripperSpec(name).urdf_path
        installed = path.name == here.name and path.parent.name == "urdf" and path.parent.parent.name == "graspopt"
        if installed or path == here or path.resolve() == here.resolve():
            return name
    return urdf


def _problem_from_json(p: dict[str, Any]) -> Problem:
    """The ``problem`` block; a bundled gripper's path reads back as the bundled gripper."""
    gripper = p.get("gripper")
    if isinstance(gripper, dict) and "urdf" in gripper:
        p = {**p, "gripper": {**gripper, "urdf": _bundled_name(gripper["urdf"])}}
    return Problem.from_dict(p)


def _from_dict(d: dict[str, Any]) -> GraspResult:
    problem = _problem_from_json(d["problem"])
    s1 = d["stage1"]
    floor = float(s1.get("min_normal_force") or 0.0)  # the squeeze margin the forces were solved with
    candidates = [
        replace(_contacts_from_json(k["contacts"], problem, k), normal_floor_N=floor) for k in s1["candidates"]
    ]
    contacts = None
    if d["contacts"]:
        contacts = _contacts_from_json(d["contacts"], problem, s1)
        for k in candidates:  # the chosen set is one of the candidates: share it
            if np.array_equal(k.points_m, contacts.points_m) and np.array_equal(k.forces_N, contacts.forces_N):
                contacts = k
    postures = [PostureResult.from_dict(p) for p in d["postures"]]
    known = ([contacts] if contacts is not None else []) + candidates
    grasps = _grasps_from_json(d.get("grasps", []), d, problem, known, postures)  # older files: none listed
    t = d["timing"]
    return GraspResult(
        status=d["status"],
        message=d["message"],
        problem=problem,
        reason_code=d.get("reason_code", ""),
        contacts=contacts,
        candidates=candidates,
        postures=postures,
        capability=Capability.from_dict(d["capability"]) if d.get("capability") else None,
        stage2_note=d.get("stage2_note", ""),
        proof=d.get("proof", ""),
        timing=Timing(t["total_s"], t["stage1_s"], t["stage2_s"], t["build_s"], bool(t.get("compiled", False))),
        simulation=d.get("simulation"),
        grasps=grasps,
    )
