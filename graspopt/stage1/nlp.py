"""Stage 1's NLP in CasADi: the contact constraints (shared with capability synthesis) and the least-force problem.

Default problem ("force closure, least force"), in unit coordinates (lengths
over the object's characteristic length ``L``, forces over a force scale ``F_s``):

    minimise    sum_i ||f_i||^2 + (t_i / L)^2
    subject to  equilibrium                 sum f_i + F = 0, sum p_i x f_i + t_i n_i + M = 0
                p_i on the object surface   (its patch)
                (f_i, t_i) in the shrunk cone of the contact model
                ||p_i - p_j|| >= d_min
                force closure:              sum lam_i = 0, sum p_i x lam_i + tau_i n_i = 0,
                                            (lam_i, tau_i) in the closure cone,
                                            lam_n,i >= 0.05, sum_i lam_n,i = N

The internal force is normalised (its normal parts sum to N): the condition is
homogeneous, and without a scale the barrier of an interior-point method
decreases without bound along a squeeze that grows (two contacts pushing
against each other ever harder), which is where IPOPT's multi-contact starts
stalled: internal forces of 1e4 to 1e5, primal infeasibility growing,
``Maximum_Iterations_Exceeded``. The floor of 5 % of the mean is the margin of
this condition, as the shrunk closure cone is of the friction: every contact
takes part in the squeeze. (Without it the least-force optimum of 4 or 6 soft
contacts on a sphere sits where one contact carries 5e-5 of the mean squeeze,
on the boundary of force closure, and costs 0.2 % less.) Frictionless contacts
also ask for a grasp matrix of rank 6 (:func:`closure_rows`), which their
internal force alone does not give.

The closure cone has the true coefficients over ``max(safety, 1.01)``
(:func:`~graspopt.stage1.cones.closure_coefficients`): the shrunk cone, but
never the true cone itself, whose surface is the boundary of force closure.
``stability = "equilibrium"`` drops the force-closure block (the paper's
Definition 1 alone). Built once per (shape kind, N, contact model, stability,
chart), parametric in the task wrench, the friction coefficients, the object's
size and the minimum contact distance, so a new task re-solves without rebuilding.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from ..errors import ProblemError
from ..model.contact import ContactModel
from ..multistart import IpoptOutcome, IpoptSolver
from ..objects.shapes import Shape, SmoothShape
from ..objects.symbolic import symbolic
from .cones import casadi_cone, casadi_polar, casadi_wrench, closure_coefficients, n_polar

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

__all__ = ["CLOSURE_MIN_NORMAL", "ContactBlock", "Stage1Problem", "closure_rows", "contact_block", "set_in_nlp"]

#: weight of the regularisation of the polar cone variables in the NLP objective
POLAR_REG = 1e-10

#: floor of each normal part of the internal force, whose normal parts sum to N (their mean is 1)
CLOSURE_MIN_NORMAL = 0.05
#: weight of the least-norm term of the frictionless span coefficients (their rows solve G Y = I)
SPAN_REG = 1e-8
#: with a disturbance set, the weight of the loads' mean objective next to the worst one's
SET_MEAN_WEIGHT = 1e-3


def closure_rows(model: ContactModel) -> int:
    """Rows of the force-closure variables per contact (the internal force's n_vars, frictionless: and 6 more).

    Frictionless contacts add the six coefficients ``y_i`` of the span
    condition ``sum_i w_i y_i' = I`` (``w_i`` the unit wrench of contact i). A
    strictly positive internal force proves force closure only with a grasp
    matrix of rank 6, which friction cones give wherever the contacts are in
    general position, but frictionless contacts often do not (opposite pairs
    squeezing along one line): for them the NLP also asks for the rank.
    """
    return model.n_vars + (6 if model.effective_kind == "frictionless" else 0)


@dataclass
class ContactBlock:
    """The stage-1 constraints in CasADi, shared by stage 1 and capability synthesis.

    Symbols (unit coordinates): ``C`` contact coordinates (c x N), ``Z`` polar
    contact wrenches (n_polar x N), ``Lam`` internal forces (:func:`closure_rows` x N,
    empty without force closure); parameters ``w`` (scaled external wrench), ``mu``,
    ``gam`` (torsion over L), ``dmin`` (over L), ``sp`` (shape), ``pp`` (patches),
    ``mu_fc``, ``gam_fc`` (the closure cone's coefficients).
    ``g``, ``lb``, ``ub``: the constraints; ``pts``, ``nrms``, ``forces``,
    ``torsions``: per-contact expressions; ``obj``: the least-force objective.

    With a disturbance set of ``K`` loads (:func:`contact_block`'s ``extra_loads``): ``Zx``
    (n_polar x N K) each load's polar forces, ``ws`` (6 x K) their scaled wrenches, ``epi`` the
    epigraph variable of the worst load's objective, which is then ``obj``; ``load_forces`` and
    ``load_torsions`` per load and contact.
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
    mu_fc: ca.SX
    gam_fc: ca.SX
    g: list[ca.SX]
    lb: list[float]
    ub: list[float]
    pts: list[ca.SX]
    nrms: list[ca.SX]
    forces: list[ca.SX]
    torsions: list[ca.SX]
    obj: ca.SX
    Zx: ca.SX = field(default_factory=lambda: ca.SX(0, 1))
    ws: ca.SX = field(default_factory=lambda: ca.SX(0, 1))
    epi: ca.SX = field(default_factory=lambda: ca.SX(0, 1))
    load_forces: list[list[ca.SX]] = field(default_factory=list)
    load_torsions: list[list[ca.SX]] = field(default_factory=list)

    def add(self, expr: ca.SX, lo: float, hi: float) -> None:
        """A constraint row block ``lo <= expr <= hi``."""
        self.g.append(expr)
        self.lb.extend([lo] * expr.numel())
        self.ub.extend([hi] * expr.numel())

    @property
    def extra_x(self) -> ca.SX:
        """The variables of the disturbance set, after every other: its loads' polar forces, then the epigraph."""
        return ca.vertcat(ca.vec(self.Zx), self.epi)

    def coordinate_bounds(self, chart: str) -> tuple[list[float], list[float]]:
        """Bounds of one contact's coordinates."""
        if chart == "cartesian":
            return [-1.2] * 3, [1.2] * 3
        return [0.0, -3 * math.pi], [math.pi, 3 * math.pi]


def contact_bounds(shape: Shape, n: int, lbx: FloatArray, ubx: FloatArray) -> tuple[FloatArray, FloatArray]:
    """``(lbx, ubx)`` with the contacts' Cartesian unit coordinates bounded by the shape's unit box.

    The first ``3 n`` entries are ``n`` contacts' coordinates (every problem that lays its contacts first);
    :meth:`~graspopt.objects.shapes.Shape.unit_box` bounds them.
    """
    lo, hi = shape.unit_box()
    k = 3 * n
    return np.concatenate([np.tile(lo, n), lbx[k:]]), np.concatenate([np.tile(hi, n), ubx[k:]])


def contact_block(
    shape_cls: type[Shape],
    n_shape_par: int,
    n: int,
    model: ContactModel,
    stability: str,
    chart: str,
    extra_loads: int = 0,
) -> ContactBlock:
    """Build the stage-1 constraints of N contacts (see :class:`ContactBlock`).

    The internal forces' cones take their own parameters ``mu_fc``, ``gam_fc``
    (give them :func:`~graspopt.stage1.cones.closure_coefficients`). With ``extra_loads``
    (a disturbance set of that many loads) every load gets its own forces at the same
    contacts, in the same cones and in equilibrium with it, and the objective becomes
    the worst load's (the task's own included) through an epigraph variable.
    """
    if chart == "spherical" and not issubclass(shape_cls, SmoothShape):
        raise ProblemError("solve.coordinates", f"spherical coordinates need a smooth shape, not a {shape_cls.kind}")
    nv, npp = model.n_vars, shape_cls.n_patch_params
    fc = stability == "force_closure"
    frictionless = model.effective_kind == "frictionless"
    C = ca.SX.sym("c", 3 if chart == "cartesian" else 2, n)
    X = ca.SX.sym("z", n_polar(model), n)
    Lam = ca.SX.sym("lam", closure_rows(model), n) if fc else ca.SX(nv, 0)
    w = ca.SX.sym("w", 6)
    mu, gam, dmin = ca.SX.sym("mu"), ca.SX.sym("gam"), ca.SX.sym("dmin")
    mu_fc, gam_fc = ca.SX.sym("mu_fc"), ca.SX.sym("gam_fc")
    sp = ca.SX.sym("sp", n_shape_par)
    pp = ca.SX.sym("pp", npp, n)
    g: list[ca.SX] = []
    lb: list[float] = []
    ub: list[float] = []

    def add(expr: ca.SX, lo: float, hi: float) -> None:
        g.append(expr)
        lb.extend([lo] * expr.numel())
        ub.extend([hi] * expr.numel())

    sym = symbolic(shape_cls)
    pts, nrms, forces, torsions = [], [], [], []
    fsum, msum, lfsum, lmsum = ca.SX.zeros(3), ca.SX.zeros(3), ca.SX.zeros(3), ca.SX.zeros(3)
    lnsum = ca.SX(0)
    spans = ca.SX.zeros(6, 6)  # frictionless force closure: sum_i w_i y_i' = I (the unit wrenches span R^6)
    obj = ca.SX(0)
    for i in range(n):
        if chart == "cartesian":
            p = C[:, i]
            eq, ineq, nrm = sym.surface(p, sp, pp[:, i])
            add(eq, 0.0, 0.0)
            if ineq.numel():
                add(ineq, -ca.inf, 0.0)
        else:
            assert sym.spherical is not None
            p = sym.spherical(C[:, i], sp)
            nrm = sym.surface(p, sp, pp[:, i])[2]
        pts.append(p)
        nrms.append(nrm)
        f, t, cons = casadi_polar(model, X[:, i], nrm, mu, gam)
        for expr, lo, hi in cons:
            add(expr, lo, hi)
        forces.append(f)
        torsions.append(t)
        fsum += f
        msum += ca.cross(p, f) + t * nrm
        obj = _with_force_cost(obj, model, X[:, i], f, t)
        if fc:
            lf, lt = casadi_wrench(model, Lam[:nv, i], nrm)
            cone = casadi_cone(model, Lam[:nv, i], nrm, mu_fc, gam_fc)
            if frictionless:
                spans += ca.vertcat(-nrm, ca.cross(p, -nrm)) @ Lam[nv:, i].T
                obj += SPAN_REG * ca.sumsqr(Lam[nv:, i])
            add(cone[0], CLOSURE_MIN_NORMAL, ca.inf)
            for c in cone[1:]:
                add(c, 0.0, ca.inf)
            lnsum += cone[0]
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
        add(lnsum, float(n), float(n))
        if frictionless:
            add(ca.vec(spans - ca.SX.eye(6)), 0.0, 0.0)
    for i in range(n):
        for j in range(i + 1, n):
            add(ca.sumsqr(pts[i] - pts[j]) - dmin * dmin, 0.0, ca.inf)
    b = ContactBlock(C, X, Lam, w, mu, gam, dmin, sp, pp, mu_fc, gam_fc, g, lb, ub, pts, nrms, forces, torsions, obj)
    if extra_loads:
        _add_loads(b, model, extra_loads, shape_cls.normals_through_centre)
    return b


def _with_force_cost(total: ca.SX, model: ContactModel, z: ca.SX, f: ca.SX, t: ca.SX) -> ca.SX:
    """``total`` plus one contact's least-force term (polar variables ``z``, force ``f``, torsion ``t``)."""
    total += (z[0] ** 2) if model.effective_kind == "frictionless" else ca.sumsqr(f) + t * t
    # v and tau are free where a contact carries no force: a tiny proximal
    # term makes them unique there (bias on the forces: ~1e-10 relative)
    total += POLAR_REG * ca.sumsqr(z[1:])
    return total


def set_in_nlp(model: ContactModel, n: int, loads: int) -> int:
    """How many of a set's loads the NLPs carry: all, or none when each load's forces are too few.

    A load's forces with fewer variables than its six equilibrium rows (few frictionless contacts) make
    an NLP IPOPT refuses; the set is then checked at the contacts only (Clarabel per load).
    """
    return loads if n_polar(model) * n >= 6 else 0


def _add_loads(b: ContactBlock, model: ContactModel, k: int, central: bool) -> None:
    """A disturbance set's ``k`` loads on the block: forces per load, equilibrium, cones, worst-load objective."""
    n = len(b.pts)
    b.Zx, b.ws, b.epi = ca.SX.sym("zx", n_polar(model), n * k), ca.SX.sym("ws", 6, k), ca.SX.sym("epi")
    costs = [b.obj]
    for load in range(k):
        fsum, msum, cost = ca.SX.zeros(3), ca.SX.zeros(3), ca.SX(0)
        forces, torsions = [], []
        for i in range(n):
            z = b.Zx[:, load * n + i]
            f, t, cons = casadi_polar(model, z, b.nrms[i], b.mu, b.gam)
            for expr, lo, hi in cons:
                b.add(expr, lo, hi)
            forces.append(f)
            torsions.append(t)
            fsum += f
            msum += ca.cross(b.pts[i], f) + t * b.nrms[i]
            cost = _with_force_cost(cost, model, z, f, t)
        b.add(fsum + b.ws[0:3, load], 0.0, 0.0)
        if not (central and model.effective_kind == "frictionless"):  # as the task's own moment rows
            b.add(msum + b.ws[3:6, load], 0.0, 0.0)
        b.load_forces.append(forces)
        b.load_torsions.append(torsions)
        costs.append(cost)
    for cost in costs:  # epi >= every load's objective (the task's own included)
        b.add(cost - b.epi, -ca.inf, 0.0)
    # the worst load's objective; a small share of their mean makes the loads whose row is slack determined
    b.obj = b.epi + SET_MEAN_WEIGHT * sum(costs[1:], costs[0]) / len(costs)


class Stage1Problem:
    """The stage-1 NLP of one (shape kind, N, contact model, stability, chart).

    Built once; :meth:`parameters` turns a concrete object, task and friction
    into the parameter vector; :meth:`solve_from` runs IPOPT from a start.

    Variable layout: ``[coords (c x N), X (n_vars x N), Lam (n_vars x N)]``,
    all in unit coordinates (column-major per contact).
    """

    def __init__(
        self,
        shape_cls: type[Shape],
        n_shape_par: int,
        n: int,
        model: ContactModel,
        stability: str,
        chart: str,
        extra_loads: int = 0,
    ) -> None:
        self.shape_cls, self.n, self.model, self.stability, self.chart = shape_cls, n, model, stability, chart
        self.extra_loads = extra_loads
        b = contact_block(shape_cls, n_shape_par, n, model, stability, chart, extra_loads)
        self.cdim = b.C.size1()
        self.nv, self.nz, self.nl = model.n_vars, n_polar(model), closure_rows(model)
        x = ca.vertcat(ca.vec(b.C), ca.vec(b.Z), ca.vec(b.Lam), b.extra_x)
        p = ca.vertcat(b.w, b.mu, b.gam, b.dmin, b.sp, ca.vec(b.pp), b.mu_fc, b.gam_fc, ca.vec(b.ws))
        self.n_params = p.numel()
        self.nx = x.numel()
        self.solver = IpoptSolver(
            f"stage1_{shape_cls.kind}_{n}_{model.effective_kind}" + (f"_set{extra_loads}" if extra_loads else ""),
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
        self,
        shape: Shape,
        w_hat: FloatArray,
        model: ContactModel,
        d_min_m: float,
        patches: IntArray,
        loads_hat: FloatArray | None = None,
    ) -> FloatArray:
        """The parameter vector for a concrete problem (unit coordinates; ``loads_hat`` (K, 6): the set's, scaled)."""
        L = shape.characteristic_length
        pp = [shape.patch_params(int(k)) for k in patches]
        mu_fc, gam_fc_m = closure_coefficients(model)
        extra = np.zeros(6 * self.extra_loads) if loads_hat is None else np.asarray(loads_hat, float).ravel()
        return np.concatenate(
            [
                w_hat,
                [model.mu_eff, model.torsion_eff_m / L, d_min_m / L],
                shape.unit_params(),
                *pp,
                [mu_fc, gam_fc_m / L],
                extra,
            ]
        ).astype(float)

    def pack(self, coords: FloatArray, Z: FloatArray, Lam: FloatArray | None) -> FloatArray:
        """Variables from per-contact rows: coords (N, c), polar Z (N, n_polar), Lam (N, :func:`closure_rows`)."""
        parts = [coords.ravel(), Z.ravel()]
        if self.stability == "force_closure":
            parts.append((Lam if Lam is not None else np.ones((self.n, self.nl))).ravel())
        if self.extra_loads:  # each load starts from the task's forces; the epigraph above their objective
            parts += [np.tile(Z.ravel(), self.extra_loads), np.array([1.0 + float(np.sum(Z**2))])]
        return np.concatenate(parts)

    @property
    def lam_slice(self) -> slice:
        """Where the internal forces lie in the variables."""
        start = (self.cdim + self.nz) * self.n
        return slice(start, start + (self.nl * self.n if self.stability == "force_closure" else 0))

    def unpack(self, x: FloatArray, p: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """Unit points (N, 3), normals (N, 3), unit forces (N, 3), unit torsions (N,)."""
        P, Nr, F, T = self._unpack(x, p)
        return np.asarray(P).T, np.asarray(Nr).T, np.asarray(F).T, np.asarray(T).ravel()

    def bounds(self, shape: Shape) -> tuple[FloatArray, FloatArray]:
        """``(lbx, ubx)`` with the contacts' Cartesian coordinates bounded by the shape's :meth:`~Shape.unit_box`."""
        if self.chart != "cartesian":
            return self.lbx, self.ubx
        return contact_bounds(shape, self.n, self.lbx, self.ubx)

    def solve_from(self, x0: FloatArray, p: FloatArray, shape: Shape | None = None) -> IpoptOutcome:
        """Run IPOPT from ``x0`` with parameters ``p``."""
        lbx, ubx = (self.lbx, self.ubx) if shape is None else self.bounds(shape)
        return self.solver.solve(x0, p, lbx, ubx)
