"""Stage 1 (paper stages 07-10): where to touch and how hard to push.

The NLP is :mod:`graspopt.stage1.nlp`. Solve: scipy's differential evolution
over the contact coordinates with a vectorised surrogate
(:mod:`graspopt.stage1.surrogate`), then IPOPT from ``K`` distinct members of
the final population. Every converged IPOPT answer has its points projected
onto their patches and its forces solved again at those contacts as the
convex fixed-contact problem, by Clarabel (:mod:`graspopt.stage1.forces`): the
forces returned are that problem's certified optimum. Each answer is
re-verified by :mod:`graspopt.checks`; only verified answers are candidates.

A start IPOPT cannot finish (its iteration limit, a failed restoration) does
not end the search: when the ``K`` starts gave no verified answer, IPOPT
restarts from the best points the stalled starts reached, then from further
members of DE's population, before the answer is ``failed``.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import linear_sum_assignment

from .. import console
from ..checks.contacts import check_contact_set
from ..errors import ResultError
from ..model.contact import ContactModel
from ..model.options import DESettings, Stage1Options
from ..model.task import Task
from ..multistart import INFEASIBLE_STATUSES, IpoptOutcome, de_population, select_distinct
from ..objects.mesh import MeshShape
from ..objects.shapes import Shape, SmoothShape
from ..results.contact_set import ContactSet
from .certificates import box_placements
from .cones import to_polar
from .forces import MIN_FORCE_SCALE_N, force_scale, least_forces
from .infeasible import known_infeasible
from .nlp import CLOSURE_MIN_NORMAL, Stage1Problem, set_in_nlp
from .surrogate import internal_guess, surrogate
from .symmetry import canonical, symmetry

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

__all__ = ["ContactSynthesizer", "Stage1Result", "force_scale", "known_infeasible", "polish"]

log = logging.getLogger(__name__)

#: members of the random sample the rescue draws its fresh seeds from
RESCUE_SAMPLES = 4000
#: a fresh seed lies at least this far (unit coordinates, matched points) from every start tried
RESCUE_DISTANCE = 0.25
#: IPOPT runs after contacts hop to neighbouring mesh faces, per solve ...
MAX_HOPS = 200
#: ... and in a row from one start
MAX_CHAIN = 12


@dataclass
class Stage1Result:
    """The answer of stage 1.

    Attributes:
        status: ``success``, ``infeasible`` or ``failed``.
        message: why, for any status but success; on success a note on
            symmetry where the optimum is a family.
        candidates: distinct verified local optima, best first; their forces
            are the certified optimum at their contacts (``force_status``).
        external_wrench: ``[F + m g ; M]`` on the object at its COM.
        solve_time: wall time of DE + IPOPT + checks [s] (build excluded).
        build_time: time spent building CasADi problems in this call [s].
        reason_code: for any status but success, a key of :data:`graspopt.results.REASON_CODES`.
        proof: for ``infeasible``, what backs it (:data:`graspopt.stage1.infeasible.PROOFS`):
            ``analytic`` (mechanics, stated in the message), ``certificate`` (a
            conic infeasibility certificate) or ``none`` (only the search
            failed); ``none`` for ``failed``, ``""`` for ``success``.
        starts: IPOPT runs (seeded starts and restarts).
        converged: runs that IPOPT reported converged.
        outcomes: IPOPT statuses of the runs.
        timings: where the solve time went: ``de_s`` (DE on the surrogate),
            ``ipopt_s`` (inside IPOPT calls), ``checks_s`` (projection, the
            fixed-contact SOCP and the checks).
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
    proof: str = ""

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

    The forces get the least-norm correction, in physical units (capability
    synthesis keeps its own forces this way; stage 1 solves them again,
    :func:`graspopt.stage1.forces.least_forces`).
    """
    L = shape.characteristic_length
    pts = shape.project(P_hat * L, patches)
    nrm = shape.normals(pts, patches)
    x = model.to_contact_variables(F_hat * F_s, T_hat * F_s * L, nrm)
    G = np.concatenate(list(model.wrench_basis(pts, nrm)), axis=1)
    xv = x.ravel() - np.linalg.pinv(G, rcond=1e-12) @ (G @ x.ravel() + w_ext)
    f, t = model.split(xv.reshape(x.shape), nrm)
    return ContactSet(pts, nrm, f, t, patches.copy(), model, np.asarray(w_ext, float), L, com_m=shape.com_m)


@dataclass
class _Stall:
    """Where a start IPOPT could not finish ended: a point to restart from."""

    violation: float
    objective: float
    x: FloatArray
    p: FloatArray
    patches: IntArray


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
    stalled: list[_Stall] = field(default_factory=list)
    tried: list[FloatArray] = field(default_factory=list)  # the unit points IPOPT started from
    certificate: tuple[str, str] | None = None  # (reason code, reason) certified for every placement
    no_forces: int = 0  # converged starts at whose contacts Clarabel certified that no forces hold the load
    hops: int = 0  # IPOPT runs again after a contact stopped on a mesh face's edge (:meth:`hop`)
    hopped: list[IntArray] = field(default_factory=list)  # the sets of faces hopped to
    original: MeshShape | None = None  # a big mesh, when ``shape`` is its simplified surface (:meth:`_accept`)
    loads: FloatArray | None = (
        None  # (K, 6) a disturbance set's loads about the origin [N, N m] (the NLP holds them too)
    )

    @property
    def F_s(self) -> float:
        return force_scale(self.w_ext, self.shape.characteristic_length, least_N=MIN_FORCE_SCALE_N)

    @property
    def w_hat(self) -> FloatArray:
        L, F_s = self.shape.characteristic_length, self.F_s
        return np.concatenate([self.w_ext[:3] / F_s, self.w_ext[3:] / (F_s * L)])

    @property
    def loads_hat(self) -> FloatArray | None:
        """The set's loads in the NLP's units (as :attr:`w_hat`), or None without a set."""
        if self.loads is None:
            return None
        L, F_s = self.shape.characteristic_length, self.F_s
        return np.concatenate([self.loads[:, :3] / F_s, self.loads[:, 3:] / (F_s * L)], axis=1)

    def _internal_start(self, lam0: FloatArray | None, P0: FloatArray, nrm0: FloatArray) -> FloatArray:
        """A force-closure start the NLP's rows accept (see :func:`~graspopt.stage1.nlp.closure_rows`).

        An internal force whose normal parts sum to N, each above the floor
        (``lam0``'s, else a guess), and for frictionless contacts the least-norm
        span coefficients.
        """
        model, n, nv = self.model, self.options.n_contacts, self.model.n_vars
        lam = np.ones((n, nv))
        for cand in (None if lam0 is None else lam0[:, :nv], internal_guess(model, P0[None], nrm0[None])[0]):
            if cand is None or not np.all(np.isfinite(cand)):
                continue
            fl, _ = model.split(cand, nrm0)
            fn = -np.sum(fl * nrm0, axis=1)
            if fn.min() > 0 and (fn * (n / fn.sum())).min() >= CLOSURE_MIN_NORMAL:
                lam = cand * (n / fn.sum())
                break
        if self.nlp.nl == nv:
            return np.asarray(lam)
        G = np.concatenate(list(model.wrench_basis(P0, nrm0)), axis=1)  # unit wrenches, moments over L
        return np.concatenate([lam, np.linalg.pinv(G, rcond=1e-9).reshape(n, 6)], axis=1)

    def start(self, P0: FloatArray, patches: IntArray, X0: FloatArray, lam0: FloatArray | None, chain: int = 0) -> None:
        """One IPOPT start from unit points ``P0`` and contact variables ``X0``; keeps a verified answer.

        ``chain``: how many hops across mesh faces led here (:meth:`hop`).
        """
        shape, model, options, nlp = self.shape, self.model, self.options, self.nlp
        L = shape.characteristic_length
        self.tried.append(np.asarray(P0))
        coords0 = P0 if options.chart == "cartesian" else SmoothShape.spherical_coords(P0)
        nrm0 = shape.normals(P0 * L, patches)
        z0 = to_polar(model, X0, nrm0, model.mu_eff, model.torsion_eff_m / L)
        lam = self._internal_start(lam0, P0, nrm0) if options.stability == "force_closure" else None
        p = nlp.parameters(shape, self.w_hat, model, options.min_contact_distance_m, patches, self.loads_hat)
        out = nlp.solve_from(nlp.pack(coords0, z0, lam), p, shape)
        self.timings["ipopt_s"] += out.solve_time
        self.outcomes.append(out.status)
        console.step()
        if out.converged:
            if not self.hop(out.x, p, patches, chain):  # a contact on an edge goes on; the last set is checked
                self._accept(out, p, patches)
        elif out.status not in INFEASIBLE_STATUSES and np.all(np.isfinite(out.x)):
            self.stalled.append(_Stall(nlp.solver.violation(out.x, p), out.objective, out.x, p, patches))

    def restart(self) -> bool:
        """IPOPT again from the best point a stalled start reached (least violation); False when none is left."""
        if not self.stalled:
            return False
        stall = min(self.stalled, key=lambda s: (s.violation, s.objective))
        self.stalled.remove(stall)
        nlp, shape, L = self.nlp, self.shape, self.shape.characteristic_length
        P_hat, _, F_hat, T_hat = nlp.unpack(stall.x, stall.p)
        P = shape.project(P_hat * L, stall.patches) / L
        X = self.model.to_contact_variables(F_hat, T_hat, shape.normals(P * L, stall.patches))
        n = self.options.n_contacts
        lam = stall.x[nlp.lam_slice].reshape(n, nlp.nl) if self.options.stability == "force_closure" else None
        self.start(P, stall.patches, X, lam)
        return True

    def hop(self, x: FloatArray, p: FloatArray, patches: IntArray, chain: int = 0) -> bool:
        """Contacts that stopped on a face's edge move to the face across it, and IPOPT runs again from there.

        A mesh's faces are patches (:mod:`graspopt.objects.mesh`): the optimum may lie faces away from where
        the sampler put a contact. At most :data:`MAX_CHAIN` hops from one start and :data:`MAX_HOPS` per
        solve; a set of faces is tried once.
        Returns whether it hopped (then the start's answer is the hop's, and this one is not checked).
        """
        shape, nlp, n = self.shape, self.nlp, self.options.n_contacts
        L = shape.characteristic_length
        P_hat, _, F_hat, T_hat = nlp.unpack(x, p)
        moved = [shape.adjacent_patch(int(k), P_hat[i] * L) for i, k in enumerate(patches)]
        if self.hops >= MAX_HOPS or chain >= MAX_CHAIN or all(m is None for m in moved):
            return False
        new = np.array([k if m is None else m for k, m in zip(patches.tolist(), moved, strict=True)], np.int64)
        if any(np.array_equal(new, seen) for seen in self.hopped):
            return False
        self.hops += 1
        self.hopped.append(new)
        X = self.model.to_contact_variables(F_hat, T_hat, shape.normals(P_hat * L, new))
        lam = x[nlp.lam_slice].reshape(n, nlp.nl) if self.options.stability == "force_closure" else None
        self.start(P_hat, new, X, lam, chain + 1)
        return True

    def _accept(self, out: IpoptOutcome, p: FloatArray, patches: IntArray) -> None:
        """A converged start: its contacts, the exact least forces there, the checks."""
        shape, model, options, nlp = self.shape, self.model, self.options, self.nlp
        L, n = shape.characteristic_length, options.n_contacts
        t0 = time.perf_counter()
        P_hat = nlp.unpack(out.x, p)[0]
        pts = shape.project(P_hat * L, patches)
        if self.original is not None:  # searched on a big mesh's simplified surface: onto the mesh itself
            shape = self.original
            patches = shape.patch_of(pts)
            pts = shape.project(pts, patches)
        nrm = shape.normals(pts, patches)
        floor = options.normal_floor_N(self.w_ext)
        opt = least_forces(model, pts, nrm, self.w_ext, L, floor)
        if not opt.optimal:
            self.timings["checks_s"] += time.perf_counter() - t0
            self.no_forces += opt.status == "infeasible"
            log.info(
                "stage 1 start rejected: the force problem at its contacts is %s (Clarabel: %s)",
                opt.status,
                opt.solver_status,
            )
            return
        internal = out.x[nlp.lam_slice].reshape(n, nlp.nl).copy() if nlp.stability == "force_closure" else None
        cs = ContactSet(
            pts,
            nrm,
            opt.forces_N,
            opt.torsions_Nm,
            patches.copy(),
            model,
            np.asarray(self.w_ext, float),
            L,
            internal=internal,
            force_status="optimal",
            equilibrium_multiplier=opt.multiplier,
            normal_floor_N=floor,
            com_m=shape.com_m,
        )
        cs = canonical(cs, self.sym, self.up, shape.com_m)
        chk = check_contact_set(
            shape,
            model,
            self.w_ext,
            cs,
            min_distance_m=options.min_contact_distance_m,
            require_force_closure=options.stability == "force_closure",
            min_normal_N=floor,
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


def _seeded_starts(run: _Run) -> None:
    """DE on the surrogate, then IPOPT from ``options.starts`` distinct members, then the rescue."""
    shape, model, options = run.shape, run.model, run.options
    t_de = time.perf_counter()
    de = options.de or (
        DESettings(popsize=8, maxiter=20) if shape.n_patch_params == 0 else DESettings(popsize=15, maxiter=40)
    )
    w_hat = run.w_hat
    dim = options.n_contacts * shape.coord_dim
    what = f"stage 1 seeds: differential evolution ({de.popsize * dim} members, {de.maxiter} generations)"
    with console.phase(log, what, short="stage 1 seeds (DE)"):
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
    if not run.candidates:
        _rescue(run)


def _rescue(run: _Run) -> None:
    """No verified answer from the seeded starts: restart from where they stalled, then start afresh elsewhere.

    Up to ``options.starts`` restarts from the best stalled points; then up to
    ``options.starts`` new seeds, the best distinct members of a fresh random
    sample of the surrogate away from every point tried (DE's population can
    converge onto a region that holds no answer: patches that cannot carry the
    load), each stall of theirs restarted in turn; only then ``failed``.
    """
    k_max = run.options.starts
    for _ in range(k_max):
        if run.candidates or not run.restart():
            break
    if run.candidates:
        return
    _box_placements(run)
    if run.candidates or run.certificate is not None:
        return
    seeds, fresh = _fresh_seeds(run)
    for k in fresh:
        if run.agreed():
            return
        run.start(seeds["P"][k], seeds["patches"][k], seeds["X"][k], seeds["Lam"][k])
        if not run.candidates:
            run.restart()


def _box_placements(run: _Run) -> None:
    """Frictionless contacts on a box: start from the best face assignments, or keep their certificate."""
    t0 = time.perf_counter()
    found = box_placements(run.shape, run.model, run.w_ext, run.options, run.F_s)
    run.timings["de_s"] += time.perf_counter() - t0
    if found is None:
        return
    run.certificate = found.certificate
    for _, P, patches, X in found.seeds[: run.options.starts]:
        if run.agreed():
            return
        run.start(P, patches, X, None)


def _fresh_seeds(run: _Run) -> tuple[dict[str, Any], list[int]]:
    """The best ``options.starts`` members of a random sample, distinct and away from the points tried."""
    shape, options = run.shape, run.options
    t0 = time.perf_counter()
    rng = np.random.default_rng(options.seed + 1)
    u = rng.random((RESCUE_SAMPLES, options.n_contacts * shape.coord_dim))
    cost, seeds = surrogate(shape, run.model, run.w_hat, options, u)
    picked: list[int] = []
    for k in np.argsort(cost, kind="stable"):
        P = seeds["P"][k]
        if all(pointset_distance(P, q) >= RESCUE_DISTANCE for q in [*run.tried, *(seeds["P"][j] for j in picked)]):
            picked.append(int(k))
            if len(picked) == options.starts:
                break
    run.timings["de_s"] += time.perf_counter() - t0
    return seeds, picked


class ContactSynthesizer:
    """Stage 1 with its CasADi problems cached: build once, solve many tasks.

    Example:
        >>> syn = ContactSynthesizer()
        >>> res = syn.synthesize(Sphere(0.05, 5 / 9.81), Task(force_N=[0, 10, 0]), ContactModel())
        >>> res.best.points_m  # doctest: +SKIP
    """

    def __init__(self) -> None:
        self._problems: dict[tuple[Any, ...], Stage1Problem] = {}

    def problem(
        self, shape: Shape, model: ContactModel, options: Stage1Options, extra_loads: int = 0
    ) -> tuple[Stage1Problem, float]:
        """The (cached) NLP for this structure (``extra_loads``: a disturbance set's size) and its build time now."""
        key = (
            type(shape),
            options.n_contacts,
            model.effective_kind,
            model.limit_surface,
            options.stability,
            options.chart,
            extra_loads,
        )
        if key not in self._problems:
            with console.phase(log, "stage 1: building its CasADi problem"):
                self._problems[key] = Stage1Problem(
                    type(shape),
                    len(shape.unit_params()),
                    options.n_contacts,
                    model,
                    options.stability,
                    options.chart,
                    extra_loads,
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
        w_ext = shape.wrench_about_origin(task.external_wrench(shape.mass_kg))
        known = known_infeasible(shape, model, w_ext, options)
        if known is not None:
            elapsed = time.perf_counter() - t0
            return Stage1Result("infeasible", known[1], [], w_ext, elapsed, reason_code=known[0], proof="analytic")
        search = shape.search_surface() if isinstance(shape, MeshShape) else None  # a big mesh's, else None
        loads = [shape.wrench_about_origin(w) for _, w in task.disturbance_loads(shape.mass_kg)]
        nlp, build = self.problem(
            shape if search is None else search, model, options, set_in_nlp(model, options.n_contacts, len(loads))
        )
        t_solve = time.perf_counter()
        g = task.gravity_mps2
        up = -g / np.linalg.norm(g) if np.linalg.norm(g) > 0 else np.array([0.0, 0.0, 1.0])
        timings = {"de_s": 0.0, "ipopt_s": 0.0, "checks_s": 0.0}
        sym = None if loads else symmetry(shape, task, w_ext)  # a set breaks the task's symmetry about its load
        run = _Run(nlp, shape if search is None else search, model, options, w_ext, sym, up, timings)
        run.loads = np.array(loads) if nlp.extra_loads else None
        if search is not None and isinstance(shape, MeshShape):
            run.original = shape
        if warm_start is not None and warm_start.n_contacts == options.n_contacts:
            L, F_s = shape.characteristic_length, run.F_s
            x_warm = model.to_contact_variables(
                warm_start.forces_N / F_s, warm_start.torsions_Nm / (F_s * L), warm_start.normals
            )
            P, patches = warm_start.points_m, warm_start.patches
            if search is not None:  # the big mesh's contacts, onto the simplified surface
                patches = search.patch_of(P)
                P = search.project(P, patches)
            run.start(P / L, patches, x_warm, warm_start.internal)
        if not run.candidates:
            _seeded_starts(run)
        return self._answer(run, time.perf_counter() - t_solve, build)

    @staticmethod
    def _answer(run: _Run, elapsed: float, build: float) -> Stage1Result:
        distinct = run.distinct()
        converged = sum(1 for s in run.outcomes if s == "Solve_Succeeded")

        def result(status: str, message: str, reason_code: str = "", proof: str = "none") -> Stage1Result:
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
                proof=proof,
            )

        if distinct:
            msg = ""
            if run.sym is not None:
                axis, plane = (np.round(v, 6).tolist() for v in run.sym)
                msg = (
                    f"the optimum is unique only up to a rotation about the load axis {axis}; "
                    f"reported is the member whose contacts lie in the plane with normal {plane}"
                )
            return result("success", msg, proof="")
        what = "equilibrium and the friction cones" + (
            " with force closure" if run.options.stability == "force_closure" else ""
        )
        n = len(run.outcomes)
        if run.certificate is not None:
            return result("infeasible", run.certificate[1], run.certificate[0], proof="certificate")
        if run.outcomes and all(s in INFEASIBLE_STATUSES for s in run.outcomes):
            return result(
                "infeasible",
                f"no contact set found that satisfies {what}: IPOPT ended every one of its {n} starts locally "
                "infeasible (what the search found, not a proof)",
                "no_force_closure",
            )
        ipopt = ", ".join(sorted(set(run.outcomes)))
        extra = f"; at {run.no_forces} converged contact sets no forces hold the load" if run.no_forces else ""
        return result(
            "failed",
            f"no start gave a verified contact set satisfying {what} (IPOPT from {n} starts: {ipopt}{extra})",
            "stage1_failed",
        )
