"""Stage 1 (paper stages 07-10): where to touch and how hard to push.

Default problem ("force closure, least force"), in unit coordinates
(lengths over the object's characteristic length ``L``, forces over a force
scale ``F_s``):

    minimise    sum_i ||f_i||^2 + (t_i / L)^2
    subject to  equilibrium                 sum f_i + F = 0, sum p_i x f_i + t_i n_i + M = 0
                p_i on the object surface   (its patch)
                (f_i, t_i) in the shrunk cone of the contact model
                ||p_i - p_j|| >= d_min
                force closure:              sum lam_i = 0, sum p_i x lam_i + tau_i n_i = 0,
                                            lam_n,i >= 1, (lam_i, tau_i) in the shrunk cone

``stability = "equilibrium"`` drops the force-closure block (the paper's
Definition 1 alone). The CasADi problem is built once per (shape kind, N,
contact model, stability, chart) and is parametric in the task wrench, the
friction coefficients, the object's size and the minimum contact distance, so a
new task re-solves without rebuilding.

Solve: scipy's differential evolution over the contact coordinates with a
vectorised surrogate (the least-norm equilibrium forces plus the least squeeze
along an internal force that enters every cone), then IPOPT from ``K`` distinct
members of the final population. Every IPOPT answer is polished (points
projected onto the surface, forces corrected to exact equilibrium by the
least-norm correction) and re-verified by :mod:`graspopt.verify`.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field, replace
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray
from scipy.optimize import linear_sum_assignment

from .contacts import ContactModel
from .errors import ProblemError
from .multistart import INFEASIBLE_STATUSES, DESettings, IpoptOutcome, IpoptSolver, de_population, select_distinct
from .objects import Shape, SmoothShape, Sphere
from .quality import ferrari_canny
from .rotations import rotation_about
from .task import Task
from .verify import check_contact_set

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

__all__ = ["STABILITIES", "ContactSet", "ContactSynthesizer", "Stage1Options", "Stage1Problem", "Stage1Result"]

log = logging.getLogger(__name__)

STABILITIES = ("force_closure", "equilibrium")
CHARTS = ("cartesian", "spherical")

#: penalty weight of constraint violations in the DE surrogate (cost units ~ 1)
_PENALTY = 10.0
#: weight of the regularisation of the polar cone variables in the NLP objective
_POLAR_REG = 1e-10


@dataclass(frozen=True)
class Stage1Options:
    """How stage 1 is posed and solved.

    Attributes:
        n_contacts: number of contacts N (>= 2).
        stability: ``force_closure`` (default) or ``equilibrium``.
        min_contact_distance_m: smallest distance between two contacts [m].
        chart: ``cartesian`` (chart-free, default) or ``spherical`` (smooth shapes).
        starts: number K of IPOPT starts seeded by DE.
        seed: random seed.
        de: differential-evolution settings; default by shape: a light search on
            one smooth patch (popsize 8, 20 generations), a wider one where the
            sampler also picks faces or caps (popsize 15, 40 generations).
        max_candidates: distinct local optima kept.
        agree: stop starting IPOPT once this many starts reached the best
            objective so far (0: run all ``starts``).
        epsilon_linf: also compute the L-infinity Ferrari-Canny epsilon of the
            best contact set (a 6-D hull of a Minkowski sum: ~0.1 s for two soft
            contacts); the L1 epsilon is always computed.
    """

    n_contacts: int = 2
    stability: str = "force_closure"
    min_contact_distance_m: float = 0.01
    chart: str = "cartesian"
    starts: int = 4
    seed: int = 0
    de: DESettings | None = None
    max_candidates: int = 5
    agree: int = 2
    epsilon_linf: bool = False

    def __post_init__(self) -> None:
        if isinstance(self.n_contacts, bool) or not isinstance(self.n_contacts, int) or self.n_contacts < 2:
            raise ProblemError("solve.contacts", f"expected an integer >= 2, got {self.n_contacts!r}")
        if self.stability not in STABILITIES:
            raise ProblemError(
                "solve.stability", f"unknown stability {self.stability!r}; allowed: {', '.join(STABILITIES)}"
            )
        if self.chart not in CHARTS:
            raise ProblemError("solve.coordinates", f"unknown chart {self.chart!r}; allowed: {', '.join(CHARTS)}")
        d = self.min_contact_distance_m
        if isinstance(d, bool) or not isinstance(d, (int, float)) or not math.isfinite(d) or d < 0:
            raise ProblemError("solve.min_contact_distance", f"expected a finite number >= 0 in [m], got {d!r}")
        for name in ("starts", "seed", "max_candidates", "agree"):
            v = getattr(self, name)
            low = 0 if name in ("seed", "agree") else 1
            if isinstance(v, bool) or not isinstance(v, int) or v < low:
                raise ProblemError(f"solve.{name}", f"expected an integer >= {low}, got {v!r}")


@dataclass
class ContactSet:
    """One stage-1 answer: contacts and the wrenches the fingers apply.

    Attributes:
        points_m: (N, 3) contact points in the world (object) frame [m].
        normals: (N, 3) outward unit surface normals.
        forces_N: (N, 3) forces applied by the fingers on the object [N].
        torsions_Nm: (N,) torsions about the normals [N m] (soft fingers).
        patches: (N,) surface patch of each contact.
        objective: ``sum ||f||^2 + (t/L)^2`` [N^2].
        equilibrium_residual: norm of the residual wrench.
        force_closure: the independent force-closure test's answer.
        friction_margin: (N,) per-contact margin to the true cone (1 = pure push).
        sigma_min: smallest singular value of G (moments over L).
        epsilon: Ferrari-Canny epsilon over the L1 grasp wrench space (moments over L).
        epsilon_linf: the same over the L-infinity wrench space (best candidate only).
        internal: (N, n_vars) an internal force of the force-closure test, in the
            contact variables (normal parts >= 1, dimensionless), when there is one.
    """

    points_m: FloatArray
    normals: FloatArray
    forces_N: FloatArray
    torsions_Nm: FloatArray
    patches: IntArray
    objective: float
    equilibrium_residual: float = 0.0
    force_closure: bool = False
    friction_margin: FloatArray = field(default_factory=lambda: np.zeros(0))
    sigma_min: float = 0.0
    epsilon: float | None = None
    epsilon_linf: float | None = None
    internal: FloatArray | None = None

    @property
    def moments_Nm(self) -> FloatArray:
        """(N, 3) pure moments applied by the fingers: ``t_i n_i`` [N m]."""
        return self.torsions_Nm[:, None] * self.normals

    @property
    def n_contacts(self) -> int:
        return len(self.points_m)

    def to_json(self, shape: Shape, chart: str) -> list[dict[str, Any]]:
        """The result file's ``contacts`` list."""
        out = []
        sph = SmoothShape.spherical_coords(self.points_m) if chart == "spherical" else None
        for i in range(self.n_contacts):
            coords: dict[str, Any] = {"chart": chart, "patch": shape.patch_name(int(self.patches[i]))}
            if sph is not None:
                coords["values"] = sph[i].tolist()
            else:
                coords["values"] = self.points_m[i].tolist()
            out.append(
                {
                    "point": self.points_m[i].tolist(),
                    "normal": self.normals[i].tolist(),
                    "force": self.forces_N[i].tolist(),
                    "moment": self.moments_Nm[i].tolist(),
                    "torsion": float(self.torsions_Nm[i]),
                    "friction_margin": float(self.friction_margin[i]) if len(self.friction_margin) else None,
                    "coords": coords,
                }
            )
        return out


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
    starts: int = 0
    converged: int = 0
    outcomes: list[str] = field(default_factory=list)
    timings: dict[str, float] = field(default_factory=dict)

    @property
    def found(self) -> bool:
        return self.status == "success"

    @property
    def best(self) -> ContactSet:
        """The best contact set (raises if none)."""
        if not self.candidates:
            raise ValueError(f"stage 1 found no contact set ({self.status}: {self.message})")
        return self.candidates[0]


# ---------------------------------------------------------------------------------
# The CasADi problem
# ---------------------------------------------------------------------------------


@dataclass
class ContactBlock:
    """The stage-1 constraints in CasADi, shared by stage 1 and capability synthesis.

    Symbols (unit coordinates): ``C`` contact coordinates (c x N), ``Z`` polar
    contact wrenches (n_polar x N), ``Lam`` internal forces (n_vars x N, empty
    without force closure); parameters ``w`` (scaled external wrench), ``mu``,
    ``gam`` (torsion over L), ``dmin`` (over L), ``sp`` (shape), ``pp`` (patches).
    ``g``, ``lb``, ``ub``: the constraints; ``pts``, ``nrms``, ``forces``,
    ``torsions``: per-contact expressions; ``obj``: the least-force objective.
    """

    C: ca.SX
    Z: ca.SX
    Lam: ca.SX
    w: ca.SX
    mu: ca.SX
    gam: ca.SX
    dmin: ca.SX
    sp: ca.SX
    pp: ca.SX
    g: list[ca.SX]
    lb: list[float]
    ub: list[float]
    pts: list[ca.SX]
    nrms: list[ca.SX]
    forces: list[ca.SX]
    torsions: list[ca.SX]
    obj: ca.SX

    def coordinate_bounds(self, chart: str) -> tuple[list[float], list[float]]:
        """Bounds of one contact's coordinates."""
        if chart == "cartesian":
            return [-1.2] * 3, [1.2] * 3
        return [0.0, -3 * math.pi], [math.pi, 3 * math.pi]


def contact_block(
    shape_cls: type[Shape], n_shape_par: int, n: int, model: ContactModel, stability: str, chart: str
) -> ContactBlock:
    """Build the stage-1 constraints of N contacts (see :class:`ContactBlock`)."""
    if chart == "spherical" and not issubclass(shape_cls, SmoothShape):
        raise ProblemError("solve.coordinates", f"spherical coordinates need a smooth shape, not a {shape_cls.kind}")
    nv, npp = model.n_vars, shape_cls.n_patch_params
    fc = stability == "force_closure"
    C = ca.SX.sym("c", 3 if chart == "cartesian" else 2, n)
    X = ca.SX.sym("z", model.n_polar, n)
    Lam = ca.SX.sym("lam", nv, n) if fc else ca.SX(nv, 0)
    w = ca.SX.sym("w", 6)
    mu, gam, dmin = ca.SX.sym("mu"), ca.SX.sym("gam"), ca.SX.sym("dmin")
    sp = ca.SX.sym("sp", n_shape_par)
    pp = ca.SX.sym("pp", npp, n)
    g: list[ca.SX] = []
    lb: list[float] = []
    ub: list[float] = []

    def add(expr: ca.SX, lo: float, hi: float) -> None:
        g.append(expr)
        lb.extend([lo] * expr.numel())
        ub.extend([hi] * expr.numel())

    pts, nrms, forces, torsions = [], [], [], []
    fsum, msum, lfsum, lmsum = ca.SX.zeros(3), ca.SX.zeros(3), ca.SX.zeros(3), ca.SX.zeros(3)
    obj = ca.SX(0)
    for i in range(n):
        if chart == "cartesian":
            p = C[:, i]
            eq, ineq, nrm = shape_cls.casadi_surface(p, sp, pp[:, i])
            add(eq, 0.0, 0.0)
            if ineq.numel():
                add(ineq, -ca.inf, 0.0)
        else:
            assert issubclass(shape_cls, SmoothShape)
            p = shape_cls.casadi_spherical(C[:, i], sp)
            nrm = shape_cls.casadi_surface(p, sp, pp[:, i])[2]
        pts.append(p)
        nrms.append(nrm)
        f, t, cons = model.casadi_polar(X[:, i], nrm, mu, gam)
        for expr, lo, hi in cons:
            add(expr, lo, hi)
        forces.append(f)
        torsions.append(t)
        fsum += f
        msum += ca.cross(p, f) + t * nrm
        obj += (X[0, i] ** 2) if model.effective_kind == "frictionless" else ca.sumsqr(f) + t * t
        # v and tau are free where a contact carries no force: a tiny proximal
        # term makes them unique there (bias on the forces: ~1e-10 relative)
        obj += _POLAR_REG * ca.sumsqr(X[1:, i])
        if fc:
            lf, lt = model.casadi_wrench(Lam[:, i], nrm)
            for k, c in enumerate(model.casadi_cone(Lam[:, i], nrm, mu, gam)):
                add(c, 1.0 if k == 0 else 0.0, ca.inf)
            lfsum += lf
            lmsum += ca.cross(p, lf) + lt * nrm
    add(fsum + w[0:3], 0.0, 0.0)
    if not (shape_cls.normals_through_centre and model.effective_kind == "frictionless"):
        # (else the moment rows vanish identically, a rank-deficient Jacobian IPOPT stalls on;
        # a non-zero external moment is rejected before solving)
        add(msum + w[3:6], 0.0, 0.0)
    if fc:
        add(lfsum, 0.0, 0.0)
        add(lmsum, 0.0, 0.0)
    for i in range(n):
        for j in range(i + 1, n):
            add(ca.sumsqr(pts[i] - pts[j]) - dmin * dmin, 0.0, ca.inf)
    return ContactBlock(C, X, Lam, w, mu, gam, dmin, sp, pp, g, lb, ub, pts, nrms, forces, torsions, obj)


class Stage1Problem:
    """The stage-1 NLP of one (shape kind, N, contact model, stability, chart).

    Built once; :meth:`parameters` turns a concrete object, task and friction
    into the parameter vector; :meth:`solve_from` runs IPOPT from a start.

    Variable layout: ``[coords (c x N), X (n_vars x N), Lam (n_vars x N)]``,
    all in unit coordinates (column-major per contact).
    """

    def __init__(
        self, shape_cls: type[Shape], n_shape_par: int, n: int, model: ContactModel, stability: str, chart: str
    ) -> None:
        self.shape_cls, self.n, self.model, self.stability, self.chart = shape_cls, n, model, stability, chart
        b = contact_block(shape_cls, n_shape_par, n, model, stability, chart)
        self.cdim = b.C.size1()
        self.nv, self.nz = model.n_vars, model.n_polar
        x = ca.vertcat(ca.vec(b.C), ca.vec(b.Z), ca.vec(b.Lam))
        p = ca.vertcat(b.w, b.mu, b.gam, b.dmin, b.sp, ca.vec(b.pp))
        self.n_params = p.numel()
        self.nx = x.numel()
        self.solver = IpoptSolver(
            f"stage1_{shape_cls.kind}_{n}_{model.effective_kind}",
            x,
            p,
            b.obj,
            ca.vertcat(*b.g),
            np.array(b.lb),
            np.array(b.ub),
        )
        self._unpack = ca.Function(
            "unpack",
            [x, p],
            [ca.horzcat(*b.pts), ca.horzcat(*b.nrms), ca.horzcat(*b.forces), ca.horzcat(*b.torsions)],
            {"cse": True},
        )
        lo_c, hi_c = b.coordinate_bounds(chart)
        self.lbx = np.concatenate([np.tile(lo_c, n), np.full(self.nx - self.cdim * n, -np.inf)])
        self.ubx = np.concatenate([np.tile(hi_c, n), np.full(self.nx - self.cdim * n, np.inf)])
        self.build_time = self.solver.build_time

    # -- parameters and layout ----------------------------------------------------
    def parameters(
        self, shape: Shape, w_hat: FloatArray, model: ContactModel, d_min_m: float, patches: IntArray
    ) -> FloatArray:
        """The parameter vector for a concrete problem (unit coordinates)."""
        L = shape.characteristic_length
        pp = [shape.patch_params(int(k)) for k in patches]
        return np.concatenate(
            [w_hat, [model.mu_eff, model.torsion_eff_m / L, d_min_m / L], shape.unit_params(), *pp]
        ).astype(float)

    def pack(self, coords: FloatArray, Z: FloatArray, Lam: FloatArray | None) -> FloatArray:
        """Variables from per-contact rows: coords (N, c), polar Z (N, n_polar), Lam (N, n_vars)."""
        parts = [coords.ravel(), Z.ravel()]
        if self.stability == "force_closure":
            parts.append((Lam if Lam is not None else np.ones((self.n, self.nv))).ravel())
        return np.concatenate(parts)

    def unpack(self, x: FloatArray, p: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """Unit points (N, 3), normals (N, 3), unit forces (N, 3), unit torsions (N,)."""
        P, Nr, F, T = self._unpack(x, p)
        return np.asarray(P).T, np.asarray(Nr).T, np.asarray(F).T, np.asarray(T).ravel()

    def solve_from(self, x0: FloatArray, p: FloatArray) -> IpoptOutcome:
        """Run IPOPT from ``x0`` with parameters ``p``."""
        return self.solver.solve(x0, p, self.lbx, self.ubx)


# ---------------------------------------------------------------------------------
# The synthesizer
# ---------------------------------------------------------------------------------


def _force_scale(w: FloatArray, L: float) -> float:
    return max(float(np.linalg.norm(w[:3])), float(np.linalg.norm(w[3:])) / L, 1e-6)


def _pointset_distance(a: FloatArray, b: FloatArray) -> float:
    """Largest matched distance between two point sets, minimised over matchings."""
    d = np.linalg.norm(a[:, None, :] - b[None, :, :], axis=2)
    r, c = linear_sum_assignment(d)
    return float(d[r, c].max())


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

    # -- impossibility known before solving -------------------------------------------
    @staticmethod
    def known_infeasible(shape: Shape, model: ContactModel, w_ext: FloatArray, options: Stage1Options) -> str | None:
        """A reason why no contact set can exist, where mechanics says so up front."""
        n, kind = options.n_contacts, model.effective_kind
        fc = options.stability == "force_closure"
        if fc and kind == "frictionless" and n < 7:
            return f"frictionless contacts need at least 7 contacts for force closure in 3-D; got {n}"
        if fc and kind == "hard" and n == 2:
            return (
                "two hard-finger contacts are never force closure: nothing resists a moment about the line through them"
            )
        if kind == "frictionless" and isinstance(shape, Sphere):
            if fc:
                return "frictionless forces on a sphere all pass through its centre, so they can never be force closure"
            if np.linalg.norm(w_ext[3:]) > 0:
                return (
                    "frictionless forces on a sphere all pass through its centre, so they cannot resist the moment "
                    f"{np.round(w_ext[3:], 6).tolist()} N m"
                )
        return None

    # -- the surrogate for DE ------------------------------------------------------------
    def _surrogate(
        self, shape: Shape, model: ContactModel, w_hat: FloatArray, options: Stage1Options, u: FloatArray
    ) -> tuple[FloatArray, dict[str, Any]]:
        n, cd, L = options.n_contacts, shape.coord_dim, shape.characteristic_length
        m = len(u)
        pts, patches = shape.sample(u.reshape(m * n, cd))
        nrm = shape.normals(pts, patches).reshape(m, n, 3)
        P = (pts / L).reshape(m, n, 3)
        nv = model.n_vars
        B = model.wrench_basis(P, nrm)  # (m, n, 6, nv)
        G = B.transpose(0, 2, 1, 3).reshape(m, 6, n * nv)
        GGt = G @ G.transpose(0, 2, 1)
        GGt += 1e-10 * np.trace(GGt, axis1=1, axis2=2)[:, None, None] * np.eye(6)
        GGt_inv = np.linalg.inv(GGt)  # least-norm solutions through the 6x6 normal equations

        def lstsq(r: FloatArray) -> FloatArray:
            return np.asarray(np.einsum("mji,mj->mi", G, np.einsum("mij,mj->mi", GGt_inv, r)))

        xs = -lstsq(np.broadcast_to(w_hat, (m, 6)))
        eq_res = np.linalg.norm(np.einsum("mij,mj->mi", G, xs) + w_hat, axis=1)
        d = P.mean(axis=1, keepdims=True) - P
        d /= np.maximum(np.linalg.norm(d, axis=2, keepdims=True), 1e-12)
        if model.effective_kind == "frictionless":
            lam0 = np.ones((m, n, 1))
        elif model.effective_kind == "hard":
            lam0 = d
        else:
            lam0 = np.concatenate([d, np.zeros((m, n, 1))], axis=2)
        lam0_flat = lam0.reshape(m, n * nv)
        lam = lam0_flat - lstsq(np.einsum("mij,mj->mi", G, lam0_flat))
        f_l, _ = model.split(lam.reshape(m, n, nv), nrm)
        fn_min = (-np.sum(f_l * nrm, axis=2)).min(axis=1)
        lam *= np.where(fn_min > 1e-9, 1.0 / np.maximum(fn_min, 1e-9), 0.0)[:, None]

        s = model.min_squeeze(xs.reshape(m, n, nv), lam.reshape(m, n, nv), nrm, length_m=L).max(axis=1)
        bad = ~np.isfinite(s)
        s = np.where(bad, 0.0, s)
        X = xs + s[:, None] * lam
        cost = np.sum(X * X, axis=1)
        if np.any(bad):
            f0, t0 = model.split(X.reshape(m, n, nv), nrm)
            v0 = model.cone_violation(f0, t0, nrm, length_m=L).max(axis=1)
            cost += np.where(bad, _PENALTY * (1.0 + v0), 0.0)
        cost += np.where(eq_res > 1e-8, _PENALTY * (1.0 + eq_res), 0.0)
        if options.stability == "force_closure":
            fl, tl = model.split(lam.reshape(m, n, nv), nrm)
            fc_v = model.cone_violation(fl, tl, nrm, length_m=L).sum(axis=1)
            cost += _PENALTY * (fc_v + np.where(fn_min > 1e-9, 0.0, 1.0))
        dmin = options.min_contact_distance_m / L
        if dmin > 0:
            for i in range(n):
                for j in range(i + 1, n):
                    dij = np.linalg.norm(P[:, i] - P[:, j], axis=1)
                    cost += _PENALTY * np.maximum(0.0, dmin - dij) / dmin
        return cost, {"P": P, "patches": patches.reshape(m, n), "X": X.reshape(m, n, nv), "Lam": lam.reshape(m, n, nv)}

    # -- polish and canonical form --------------------------------------------------------
    def polish(
        self,
        shape: Shape,
        model: ContactModel,
        w_ext: FloatArray,
        P_hat: FloatArray,
        F_hat: FloatArray,
        T_hat: FloatArray,
        patches: IntArray,
        F_s: float,
    ) -> ContactSet:
        """Project points onto their patches and restore exact equilibrium.

        The forces get the least-norm correction, in physical units.
        """
        L = shape.characteristic_length
        pts = shape.project(P_hat * L, patches)
        nrm = shape.normals(pts, patches)
        f, t = F_hat * F_s, T_hat * F_s * L
        kind = model.effective_kind
        if kind == "frictionless":
            x = (-np.sum(f * nrm, axis=1))[:, None]
        elif kind == "hard":
            x = f
        else:
            x = np.concatenate([f, t[:, None]], axis=1)
        B = model.wrench_basis(pts, nrm)
        G = np.concatenate(list(B), axis=1)
        xv = x.ravel()
        xv = xv - np.linalg.pinv(G, rcond=1e-12) @ (G @ xv + w_ext)
        f, t = model.split(xv.reshape(x.shape), nrm)
        return ContactSet(pts, nrm, f, t, patches.copy(), 0.0)

    @staticmethod
    def symmetry(shape: Shape, task: Task, w_ext: FloatArray) -> tuple[FloatArray, FloatArray] | None:
        """(axis, plane normal) of the canonical member, where the optimum is a family.

        The object must be symmetric about the axis of the external force, and
        the external moment parallel to it; the plane is that of the task force
        and gravity when they span one, else the plane through the axis and the
        world axis least aligned with it.
        """
        F, M = w_ext[:3], w_ext[3:]
        if np.linalg.norm(F) > 1e-12:
            a = F / np.linalg.norm(F)
        elif np.linalg.norm(M) > 1e-12:
            a = M / np.linalg.norm(M)
        else:
            return None
        f_norm, m_norm = float(np.linalg.norm(F)), float(np.linalg.norm(M))
        if np.linalg.norm(np.cross(F, a)) > 1e-9 * max(1.0, f_norm) or np.linalg.norm(np.cross(M, a)) > 1e-9 * max(
            1.0, m_norm
        ):
            return None
        axes = shape.symmetry_axes()
        if axes is not None and not any(np.linalg.norm(np.cross(a, ax)) < 1e-9 for ax in axes):
            return None
        m = np.cross(task.force_N, task.gravity_mps2)
        if np.linalg.norm(m) <= 1e-9 * max(1e-12, np.linalg.norm(task.force_N) * np.linalg.norm(task.gravity_mps2)):
            e = np.eye(3)[int(np.argmin(np.abs(a)))]
            m = np.cross(a, e)
        return a, m / np.linalg.norm(m)

    @staticmethod
    def _order(cs: ContactSet, up: FloatArray) -> ContactSet:
        keys = np.round(cs.points_m, 9)
        order = np.lexsort((keys[:, 2], keys[:, 1], keys[:, 0], -np.round(cs.points_m @ up, 9)))
        return replace(
            cs,
            points_m=cs.points_m[order],
            normals=cs.normals[order],
            forces_N=cs.forces_N[order],
            torsions_Nm=cs.torsions_Nm[order],
            patches=cs.patches[order],
            internal=None if cs.internal is None else cs.internal[order],
        )

    def _canonical(self, cs: ContactSet, sym: tuple[FloatArray, FloatArray] | None, up: FloatArray) -> ContactSet:
        if sym is None:
            return self._order(cs, up)
        a, m = sym
        P = cs.points_m
        perp = P - np.outer(P @ a, a)
        alpha, beta = perp @ m, np.cross(a, P) @ m
        Q = np.array([[alpha @ alpha, alpha @ beta], [alpha @ beta, beta @ beta]])
        _, vec = np.linalg.eigh(Q)
        best = None
        for sgn in (1.0, -1.0):
            c, s = sgn * vec[:, 0]
            R = rotation_about(a, c, s)
            internal = cs.internal
            if internal is not None and internal.shape[1] >= 3:
                internal = np.concatenate([internal[:, :3] @ R.T, internal[:, 3:]], axis=1)
            rot = self._order(
                replace(cs, points_m=P @ R.T, normals=cs.normals @ R.T, forces_N=cs.forces_N @ R.T, internal=internal),
                up,
            )
            u = np.cross(m, a)
            comp = rot.points_m @ u
            lead = comp[np.argmax(np.abs(comp) > 1e-9)] if np.any(np.abs(comp) > 1e-9) else 0.0
            if best is None or lead > 0:
                best = rot
                if lead > 0:
                    break
        assert best is not None
        return best

    # -- the whole of stage 1 -------------------------------------------------------------
    def _run_start(
        self,
        nlp: Stage1Problem,
        shape: Shape,
        model: ContactModel,
        options: Stage1Options,
        w_ext: FloatArray,
        w_hat: FloatArray,
        F_s: float,
        P0: FloatArray,
        patches: IntArray,
        X0: FloatArray,
        lam0: FloatArray | None,
        sym: tuple[FloatArray, FloatArray] | None,
        up: FloatArray,
        timings: dict[str, float],
    ) -> tuple[str, ContactSet | None]:
        """One IPOPT start from unit points ``P0`` and contact variables ``X0``; the verified answer or None."""
        L, n = shape.characteristic_length, options.n_contacts
        coords0 = P0 if options.chart == "cartesian" else SmoothShape.spherical_coords(P0)
        if lam0 is None or not np.all(np.isfinite(lam0)) or np.abs(lam0).max() == 0:
            lam0 = np.ones((n, model.n_vars))
        z0 = model.to_polar(X0, shape.normals(P0 * L, patches), model.mu_eff, model.torsion_eff_m / L)
        p = nlp.parameters(shape, w_hat, model, options.min_contact_distance_m, patches)
        out = nlp.solve_from(nlp.pack(coords0, z0, lam0), p)
        timings["ipopt_s"] += out.solve_time
        if not out.converged:
            return out.status, None
        t0 = time.perf_counter()
        P_hat, _, F_hat, T_hat = nlp.unpack(out.x, p)
        polished = self.polish(shape, model, w_ext, P_hat, F_hat, T_hat, patches, F_s)
        if options.stability == "force_closure":
            polished.internal = out.x[(nlp.cdim + nlp.nz) * n :].reshape(n, nlp.nv).copy()
        cs = self._canonical(polished, sym, up)
        chk = check_contact_set(
            shape,
            model,
            w_ext,
            cs,
            min_distance_m=options.min_contact_distance_m,
            require_force_closure=options.stability == "force_closure",
        )
        timings["checks_s"] += time.perf_counter() - t0
        if not chk.ok:
            log.info("stage 1 start rejected by the checks: %s", "; ".join(chk.problems))
            return out.status, None
        cs.objective = float(np.sum(cs.forces_N**2) + np.sum((cs.torsions_Nm / L) ** 2))
        cs.equilibrium_residual = chk.equilibrium_residual
        cs.force_closure, cs.sigma_min = chk.force_closure, chk.sigma_min
        cs.friction_margin = model.friction_margin(cs.forces_N, cs.torsions_Nm, cs.normals)
        return out.status, cs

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
        reason = self.known_infeasible(shape, model, w_ext, options)
        if reason is not None:
            return Stage1Result("infeasible", reason, [], w_ext, time.perf_counter() - t0)
        nlp, build = self.problem(shape, model, options)
        t_solve = time.perf_counter()
        L = shape.characteristic_length
        F_s = _force_scale(w_ext, L)
        w_hat = np.concatenate([w_ext[:3] / F_s, w_ext[3:] / (F_s * L)])
        n, cd = options.n_contacts, shape.coord_dim
        sym = self.symmetry(shape, task, w_ext)
        g = task.gravity_mps2
        up = -g / np.linalg.norm(g) if np.linalg.norm(g) > 0 else np.array([0.0, 0.0, 1.0])
        timings = {"de_s": 0.0, "ipopt_s": 0.0, "checks_s": 0.0}
        candidates: list[ContactSet] = []
        outcomes: list[str] = []
        converged = 0
        pick: list[int] = []
        if warm_start is not None and warm_start.n_contacts == n:
            x_warm = model.to_contact_variables(
                warm_start.forces_N / F_s, warm_start.torsions_Nm / (F_s * L), warm_start.normals
            )
            status, cs = self._run_start(
                nlp,
                shape,
                model,
                options,
                w_ext,
                w_hat,
                F_s,
                warm_start.points_m / L,
                warm_start.patches,
                x_warm,
                warm_start.internal,
                sym,
                up,
                timings,
            )
            outcomes.append(status)
            if cs is not None:
                candidates.append(cs)
                converged += 1
        if not candidates:
            t_de = time.perf_counter()
            de = options.de or (
                DESettings(popsize=8, maxiter=20) if shape.n_patch_params == 0 else DESettings(popsize=15, maxiter=40)
            )
            members, _ = de_population(
                lambda u: self._surrogate(shape, model, w_hat, options, u)[0], n * cd, options.seed, de
            )
            _, seeds = self._surrogate(shape, model, w_hat, options, members)
            for threshold in (0.25, 0.1, 0.02):  # relax until K seeds (a converged DE has one cluster)
                pick = select_distinct(list(seeds["P"]), _pointset_distance, threshold, options.starts)
                if len(pick) == options.starts:
                    break
            timings["de_s"] = time.perf_counter() - t_de
            for k in pick:
                best = min((c.objective for c in candidates), default=np.inf)
                if options.agree and sum(1 for c in candidates if c.objective <= best * (1 + 1e-7) + 1e-12) >= (
                    options.agree
                ):
                    break
                status, cs = self._run_start(
                    nlp,
                    shape,
                    model,
                    options,
                    w_ext,
                    w_hat,
                    F_s,
                    seeds["P"][k],
                    seeds["patches"][k],
                    seeds["X"][k],
                    seeds["Lam"][k],
                    sym,
                    up,
                    timings,
                )
                outcomes.append(status)
                if cs is not None:
                    converged += 1
                    candidates.append(cs)

        candidates.sort(key=lambda c: c.objective)
        distinct: list[ContactSet] = []
        for c in candidates:
            if all(
                abs(c.objective - d.objective) > 1e-6 * max(d.objective, 1e-12)
                or _pointset_distance(c.points_m / L, d.points_m / L) > 1e-3
                for d in distinct
            ):
                distinct.append(c)
        distinct = distinct[: options.max_candidates]
        for c in distinct:
            c.epsilon = ferrari_canny(c.points_m, c.normals, model, L, "L1")
        if distinct and options.epsilon_linf:
            distinct[0].epsilon_linf = ferrari_canny(
                distinct[0].points_m, distinct[0].normals, model, L, "Linf", max_points=6000
            )
        elapsed = time.perf_counter() - t_solve
        if distinct:
            msg = ""
            if sym is not None:
                msg = (
                    f"the optimum is unique only up to a rotation about the load axis {np.round(sym[0], 6).tolist()}; "
                    f"reported is the member whose contacts lie in the plane with normal {np.round(sym[1], 6).tolist()}"
                )
            return Stage1Result(
                "success", msg, distinct, w_ext, elapsed, build, len(outcomes), converged, outcomes, timings
            )
        what = "equilibrium and the friction cones" + (
            " with force closure" if options.stability == "force_closure" else ""
        )
        if outcomes and all(s in INFEASIBLE_STATUSES for s in outcomes):
            return Stage1Result(
                "infeasible",
                f"no contact set satisfies {what}: IPOPT proved every one of {len(pick)} starts locally infeasible",
                [],
                w_ext,
                elapsed,
                build,
                len(pick),
                converged,
                outcomes,
            )
        return Stage1Result(
            "failed",
            f"no start gave a verified contact set satisfying {what} (IPOPT: {', '.join(sorted(set(outcomes)))})",
            [],
            w_ext,
            elapsed,
            build,
            len(pick),
            converged,
            outcomes,
        )
