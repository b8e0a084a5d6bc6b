"""Stage 1 (paper stages 07-10): where to touch and how hard to push.

The NLP is :mod:`graspopt.stage1.nlp`. Solve: scipy's differential evolution
over the contact coordinates with a vectorised surrogate
(:mod:`graspopt.stage1.surrogate`), then IPOPT from ``K`` distinct members of
the final population. Every IPOPT answer is polished (points projected onto the
surface, forces corrected to exact equilibrium by the least-norm correction)
and re-verified by :mod:`graspopt.checks`; only verified answers are candidates.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import linear_sum_assignment

from ..checks.contacts import check_contact_set
from ..errors import ResultError
from ..model.contact import ContactModel
from ..model.options import DESettings, Stage1Options
from ..model.task import Task
from ..multistart import INFEASIBLE_STATUSES, de_population, select_distinct
from ..objects.shapes import Shape, SmoothShape, Sphere
from ..results.contact_set import ContactSet
from .cones import to_polar
from .nlp import Stage1Problem
from .surrogate import surrogate
from .symmetry import canonical, symmetry

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

__all__ = ["ContactSynthesizer", "Stage1Result", "polish"]

log = logging.getLogger(__name__)


@dataclass
class Stage1Result:
    """The answer of stage 1.

    Attributes:
        status: ``success``, ``infeasible`` or ``failed``.
        message: why, for any status but success; on success a note on
            symmetry where the optimum is a family.
        candidates: distinct verified local optima, best first.
        external_wrench: ``[F + m g ; M]`` on the object at its COM.
        solve_time: wall time of DE + IPOPT + checks [s] (build excluded).
        build_time: time spent building CasADi problems in this call [s].
        reason_code: for any status but success, a key of :data:`graspopt.results.REASON_CODES`.
        starts: IPOPT starts run.
        converged: starts that IPOPT reported converged.
        outcomes: IPOPT statuses of the starts.
        timings: where the solve time went: ``de_s`` (DE on the surrogate),
            ``ipopt_s`` (inside IPOPT calls), ``checks_s`` (polish and checks).
    """

    status: str
    message: str
    candidates: list[ContactSet]
    external_wrench: FloatArray
    solve_time: float
    build_time: float = 0.0
    reason_code: str = ""
    starts: int = 0
    converged: int = 0
    outcomes: list[str] = field(default_factory=list)
    timings: dict[str, float] = field(default_factory=dict)

    @property
    def found(self) -> bool:
        return self.status == "success"

    @property
    def best(self) -> ContactSet:
        """The best contact set.

        Raises:
            ResultError: stage 1 found none.
        """
        if not self.candidates:
            raise ResultError(f"stage 1 found no contact set ({self.status}: {self.message})", field="candidates")
        return self.candidates[0]


def force_scale(w: FloatArray, L: float) -> float:
    """The force unit of the NLP: the external wrench's size (moments over L) [N]."""
    return max(float(np.linalg.norm(w[:3])), float(np.linalg.norm(w[3:])) / L, 1e-6)


def pointset_distance(a: FloatArray, b: FloatArray) -> float:
    """Largest matched distance between two point sets, minimised over matchings."""
    d = np.linalg.norm(a[:, None, :] - b[None, :, :], axis=2)
    r, c = linear_sum_assignment(d)
    return float(d[r, c].max())


def polish(
    shape: Shape,
    model: ContactModel,
    w_ext: FloatArray,
    P_hat: FloatArray,
    F_hat: FloatArray,
    T_hat: FloatArray,
    patches: IntArray,
    F_s: float,
) -> ContactSet:
    """Project unit points onto their patches and restore exact equilibrium with ``w_ext``.

    The forces get the least-norm correction, in physical units.
    """
    L = shape.characteristic_length
    pts = shape.project(P_hat * L, patches)
    nrm = shape.normals(pts, patches)
    x = model.to_contact_variables(F_hat * F_s, T_hat * F_s * L, nrm)
    G = np.concatenate(list(model.wrench_basis(pts, nrm)), axis=1)
    xv = x.ravel() - np.linalg.pinv(G, rcond=1e-12) @ (G @ x.ravel() + w_ext)
    f, t = model.split(xv.reshape(x.shape), nrm)
    return ContactSet(pts, nrm, f, t, patches.copy(), model, np.asarray(w_ext, float), L)


def known_infeasible(
    shape: Shape, model: ContactModel, w_ext: FloatArray, options: Stage1Options
) -> tuple[str, str] | None:
    """``(reason_code, reason)`` where mechanics says up front that no contact set exists."""
    n, kind = options.n_contacts, model.effective_kind
    fc = options.stability == "force_closure"
    if fc and kind == "frictionless" and n < 7:
        return "too_few_contacts", f"frictionless contacts need at least 7 contacts for force closure in 3-D; got {n}"
    if fc and kind == "hard" and n == 2:
        return "two_hard_fingers", (
            "two hard-finger contacts are never force closure: nothing resists a moment about the line through them"
        )
    if kind == "frictionless" and isinstance(shape, Sphere):
        if fc:
            return "frictionless_sphere", (
                "frictionless forces on a sphere all pass through its centre, so they can never be force closure"
            )
        if np.linalg.norm(w_ext[3:]) > 0:
            return "frictionless_sphere", (
                "frictionless forces on a sphere all pass through its centre, so they cannot resist the moment "
                f"{np.round(w_ext[3:], 6).tolist()} N m"
            )
    return None


@dataclass
class _Run:
    """What every start of one stage-1 solve shares."""

    nlp: Stage1Problem
    shape: Shape
    model: ContactModel
    options: Stage1Options
    w_ext: FloatArray
    sym: tuple[FloatArray, FloatArray] | None
    up: FloatArray
    timings: dict[str, float]
    outcomes: list[str] = field(default_factory=list)
    candidates: list[ContactSet] = field(default_factory=list)

    @property
    def F_s(self) -> float:
        return force_scale(self.w_ext, self.shape.characteristic_length)

    @property
    def w_hat(self) -> FloatArray:
        L, F_s = self.shape.characteristic_length, self.F_s
        return np.concatenate([self.w_ext[:3] / F_s, self.w_ext[3:] / (F_s * L)])

    def start(self, P0: FloatArray, patches: IntArray, X0: FloatArray, lam0: FloatArray | None) -> None:
        """One IPOPT start from unit points ``P0`` and contact variables ``X0``; keeps a verified answer."""
        shape, model, options, nlp = self.shape, self.model, self.options, self.nlp
        L, n = shape.characteristic_length, options.n_contacts
        coords0 = P0 if options.chart == "cartesian" else SmoothShape.spherical_coords(P0)
        if lam0 is None or not np.all(np.isfinite(lam0)) or np.abs(lam0).max() == 0:
            lam0 = np.ones((n, model.n_vars))
        z0 = to_polar(model, X0, shape.normals(P0 * L, patches), model.mu_eff, model.torsion_eff_m / L)
        p = nlp.parameters(shape, self.w_hat, model, options.min_contact_distance_m, patches)
        out = nlp.solve_from(nlp.pack(coords0, z0, lam0), p)
        self.timings["ipopt_s"] += out.solve_time
        self.outcomes.append(out.status)
        if not out.converged:
            return
        t0 = time.perf_counter()
        P_hat, _, F_hat, T_hat = nlp.unpack(out.x, p)
        cs = polish(shape, model, self.w_ext, P_hat, F_hat, T_hat, patches, self.F_s)
        if options.stability == "force_closure":
            cs = replace(cs, internal=out.x[(nlp.cdim + nlp.nz) * n :].reshape(n, nlp.nv).copy())
        cs = canonical(cs, self.sym, self.up)
        chk = check_contact_set(
            shape,
            model,
            self.w_ext,
            cs,
            min_distance_m=options.min_contact_distance_m,
            require_force_closure=options.stability == "force_closure",
        )
        self.timings["checks_s"] += time.perf_counter() - t0
        if chk.ok:
            self.candidates.append(cs)
        else:
            log.info("stage 1 start rejected by the checks: %s", "; ".join(chk.problems))

    def agreed(self) -> bool:
        """``options.agree`` verified starts reached the best objective so far."""
        best = min((c.objective for c in self.candidates), default=np.inf)
        agree = self.options.agree
        return bool(agree) and sum(1 for c in self.candidates if c.objective <= best * (1 + 1e-7) + 1e-12) >= agree

    def distinct(self) -> list[ContactSet]:
        """The verified answers, best first, without repeats, at most ``max_candidates``."""
        L = self.shape.characteristic_length
        out: list[ContactSet] = []
        for c in sorted(self.candidates, key=lambda c: c.objective):
            if all(
                abs(c.objective - d.objective) > 1e-6 * max(d.objective, 1e-12)
                or pointset_distance(c.points_m / L, d.points_m / L) > 1e-3
                for d in out
            ):
                out.append(c)
        return out[: self.options.max_candidates]


class ContactSynthesizer:
    """Stage 1 with its CasADi problems cached: build once, solve many tasks.

    Example:
        >>> syn = ContactSynthesizer()
        >>> res = syn.synthesize(Sphere(0.05, 5 / 9.81), Task(force_N=[0, 10, 0]), ContactModel())
        >>> res.best.points_m  # doctest: +SKIP
    """

    def __init__(self) -> None:
        self._problems: dict[tuple[Any, ...], Stage1Problem] = {}

    def problem(self, shape: Shape, model: ContactModel, options: Stage1Options) -> tuple[Stage1Problem, float]:
        """The (cached) NLP for this structure and the time spent building it now."""
        key = (
            type(shape),
            options.n_contacts,
            model.effective_kind,
            model.limit_surface,
            options.stability,
            options.chart,
        )
        if key not in self._problems:
            self._problems[key] = Stage1Problem(
                type(shape), len(shape.unit_params()), options.n_contacts, model, options.stability, options.chart
            )
            return self._problems[key], self._problems[key].build_time
        return self._problems[key], 0.0

    def synthesize(
        self,
        shape: Shape,
        task: Task,
        model: ContactModel,
        options: Stage1Options | None = None,
        warm_start: ContactSet | None = None,
    ) -> Stage1Result:
        """Find ranked contact sets for ``task`` on ``shape`` with ``model``.

        Args:
            shape: the object.
            task: the external load.
            model: the contact model.
            options: how to pose and solve; defaults to :class:`Stage1Options`.
            warm_start: a previous answer (same object, N and model) to start
                IPOPT from for a new task; when that one start gives a verified
                answer, DE and the other starts are skipped (planning loops).

        Returns:
            A :class:`Stage1Result`; ``status`` is ``success`` only for answers
            that passed the independent checks.
        """
        options = options or Stage1Options()
        t0 = time.perf_counter()
        w_ext = task.external_wrench(shape.mass_kg)
        known = known_infeasible(shape, model, w_ext, options)
        if known is not None:
            return Stage1Result("infeasible", known[1], [], w_ext, time.perf_counter() - t0, reason_code=known[0])
        nlp, build = self.problem(shape, model, options)
        t_solve = time.perf_counter()
        g = task.gravity_mps2
        up = -g / np.linalg.norm(g) if np.linalg.norm(g) > 0 else np.array([0.0, 0.0, 1.0])
        timings = {"de_s": 0.0, "ipopt_s": 0.0, "checks_s": 0.0}
        run = _Run(nlp, shape, model, options, w_ext, symmetry(shape, task, w_ext), up, timings)
        if warm_start is not None and warm_start.n_contacts == options.n_contacts:
            L, F_s = shape.characteristic_length, run.F_s
            x_warm = model.to_contact_variables(
                warm_start.forces_N / F_s, warm_start.torsions_Nm / (F_s * L), warm_start.normals
            )
            run.start(warm_start.points_m / L, warm_start.patches, x_warm, warm_start.internal)
        if not run.candidates:
            self._seeded_starts(run)
        return self._answer(run, time.perf_counter() - t_solve, build)

    @staticmethod
    def _seeded_starts(run: _Run) -> None:
        """DE on the surrogate, then IPOPT from ``options.starts`` distinct members."""
        shape, model, options = run.shape, run.model, run.options
        t_de = time.perf_counter()
        de = options.de or (
            DESettings(popsize=8, maxiter=20) if shape.n_patch_params == 0 else DESettings(popsize=15, maxiter=40)
        )
        w_hat = run.w_hat
        dim = options.n_contacts * shape.coord_dim
        members, _ = de_population(lambda u: surrogate(shape, model, w_hat, options, u)[0], dim, options.seed, de)
        _, seeds = surrogate(shape, model, w_hat, options, members)
        pick: list[int] = []
        for threshold in (0.25, 0.1, 0.02):  # relax until K seeds (a converged DE has one cluster)
            pick = select_distinct(list(seeds["P"]), pointset_distance, threshold, options.starts)
            if len(pick) == options.starts:
                break
        run.timings["de_s"] = time.perf_counter() - t_de
        for k in pick:
            if run.agreed():
                break
            run.start(seeds["P"][k], seeds["patches"][k], seeds["X"][k], seeds["Lam"][k])

    @staticmethod
    def _answer(run: _Run, elapsed: float, build: float) -> Stage1Result:
        distinct = run.distinct()
        converged = sum(1 for s in run.outcomes if s == "Solve_Succeeded")

        def result(status: str, message: str, reason_code: str = "") -> Stage1Result:
            return Stage1Result(
                status,
                message,
                distinct if status == "success" else [],
                run.w_ext,
                elapsed,
                build_time=build,
                reason_code=reason_code,
                starts=len(run.outcomes),
                converged=converged,
                outcomes=run.outcomes,
                timings=run.timings,
            )

        if distinct:
            msg = ""
            if run.sym is not None:
                axis, plane = (np.round(v, 6).tolist() for v in run.sym)
                msg = (
                    f"the optimum is unique only up to a rotation about the load axis {axis}; "
                    f"reported is the member whose contacts lie in the plane with normal {plane}"
                )
            return result("success", msg)
        what = "equilibrium and the friction cones" + (
            " with force closure" if run.options.stability == "force_closure" else ""
        )
        if run.outcomes and all(s in INFEASIBLE_STATUSES for s in run.outcomes):
            n = len(run.outcomes)
            return result(
                "infeasible",
                f"no contact set satisfies {what}: IPOPT proved every one of {n} starts locally infeasible",
                "no_force_closure",
            )
        ipopt = ", ".join(sorted(set(run.outcomes)))
        return result(
            "failed", f"no start gave a verified contact set satisfying {what} (IPOPT: {ipopt})", "stage1_failed"
        )
