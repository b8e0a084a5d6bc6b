"""The global-then-local machinery both stages share.

scipy's differential evolution samples a cheap, vectorised surrogate of the
problem over a box ``[0, 1]^D``; its final population, ranked by surrogate
cost, gives ``K`` mutually distinct seeds; each seed starts IPOPT on the full
smooth CasADi problem. :class:`IpoptSolver` wraps one CasADi ``nlpsol`` built
once and re-solved with new parameters and starts.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import casadi as ca
import numpy as np
from numpy.typing import NDArray
from scipy.optimize import differential_evolution

from .model.options import DESettings

FloatArray = NDArray[np.float64]

__all__ = ["IPOPT_DEFAULTS", "STALLED", "IpoptOutcome", "IpoptSolver", "StallRule", "de_population", "select_distinct"]

log = logging.getLogger(__name__)

#: IPOPT options used unless a caller overrides them
IPOPT_DEFAULTS: dict[str, Any] = {
    "ipopt.print_level": 0,
    "ipopt.sb": "yes",
    "print_time": False,
    "ipopt.tol": 1e-9,
    "ipopt.constr_viol_tol": 1e-11,
    "ipopt.max_iter": 200,
    "ipopt.mu_strategy": "adaptive",
}

#: IPOPT return statuses that mean "this start proved nothing feasible nearby": a stationary point of the
#: infeasibility (a failed restoration phase or step computation is a numerical stall, not a finding)
INFEASIBLE_STATUSES = frozenset({"Infeasible_Problem_Detected"})

#: the status of a start that :class:`StallRule` ended (graspopt's, not IPOPT's): not converged, nothing proved
STALLED = "Stalled"


class StallRule(NamedTuple):
    """When a start has stalled far from feasibility, so that IPOPT is stopped before its iteration limit.

    A start stalls when, at its iteration ``after`` or later, each of its last
    ``window + 1`` iterates has violated some constraint by more than ``violation``
    (in the constraints' own units: ``max(lbg - g, g - ubg)``; a non-finite value
    counts as violated). The iterations are counted as IPOPT calls its iteration
    callback: once an iteration, from the start point (0), and once more on each
    entry into its restoration phase. A start the rule does not end takes the same
    iterates as without it; one it ends stops there, with the status :data:`STALLED`.

    Attributes:
        after: the first iteration the rule looks at.
        violation: the violation every recent iterate must exceed.
        window: how many iterations back, besides the current one.
    """

    after: int
    violation: float
    window: int = 10

    def ends(self, violations: Sequence[float]) -> bool:
        """Whether a start whose iterates so far violated their rows by ``violations`` ends at the last of them."""
        k = len(violations) - 1  # the callback's count (0 is the start point)
        return k >= self.after and min(violations[-self.window - 1 :]) > self.violation


def de_population(
    cost: Callable[[FloatArray], FloatArray],
    dim: int,
    seed: int,
    settings: DESettings,
    init: FloatArray | None = None,
) -> tuple[FloatArray, FloatArray]:
    """Run DE over ``[0, 1]^dim`` with a vectorised cost; return its final population.

    Args:
        cost: maps (M, dim) members to (M,) surrogate costs.
        dim: number of coordinates.
        seed: random seed (deterministic results).
        settings: DE settings.
        init: an initial population (M, dim) in [0, 1] (default: Latin hypercube).

    Returns:
        ``(members, costs)`` sorted by cost, best first.
    """
    res = differential_evolution(
        lambda x: cost(np.ascontiguousarray(np.atleast_2d(x.T))),
        [(0.0, 1.0)] * dim,
        popsize=settings.popsize,
        maxiter=settings.maxiter,
        mutation=settings.mutation,
        recombination=settings.recombination,
        seed=seed,
        polish=False,
        tol=0.0,
        init="latinhypercube" if init is None else np.clip(init, 0.0, 1.0),
        updating="deferred",
        vectorized=True,
    )
    order = np.argsort(res.population_energies, kind="stable")
    return np.asarray(res.population)[order], np.asarray(res.population_energies)[order]


def select_distinct(
    members: Sequence[Any], distance: Callable[[Any, Any], float], threshold: float, k: int
) -> list[int]:
    """Greedily pick up to ``k`` mutually distinct members.

    ``members`` are ranked best first; the picks lie at least ``threshold``
    apart from each other under ``distance``.
    """
    chosen: list[int] = []
    for i, m in enumerate(members):
        if all(distance(m, members[j]) >= threshold for j in chosen):
            chosen.append(i)
            if len(chosen) == k:
                break
    return chosen


@dataclass(frozen=True)
class IpoptOutcome:
    """One IPOPT solve.

    Attributes:
        x: the final iterate.
        objective: its objective value.
        status: IPOPT's return status.
        converged: True only for ``Solve_Succeeded``.
        iterations: IPOPT iterations.
        solve_time: wall time of the call in [s].
        evaluation_s: of which CasADi's evaluations of the NLP's functions (objective, constraints and
            their derivatives) [s]; the rest is IPOPT's own work.
    """

    x: FloatArray
    objective: float
    status: str
    converged: bool
    iterations: int
    solve_time: float
    evaluation_s: float = 0.0


class _StallWatch(ca.Callback):
    """IPOPT's iteration callback: records each iterate's constraint violation and ends a stalled start.

    It reads CasADi's buffers in place (``eval_buffer``): tens of microseconds an iteration. CasADi would
    swallow an exception raised here (and end the start as a user's stop), so the callback keeps it in
    :attr:`error` and lets IPOPT go on; :meth:`IpoptSolver.solve` raises it.
    """

    def __init__(self, name: str, nx: int, ng: int, np_: int, lbg: FloatArray, ubg: FloatArray, rule: StallRule):
        ca.Callback.__init__(self)
        self.dims = {"x": nx, "lam_x": nx, "g": ng, "lam_g": ng, "lam_p": np_, "f": 1}
        self.lbg, self.ubg, self.rule = lbg, ubg, rule
        self.violations: list[float] = []
        self.fired = False
        self.error: BaseException | None = None
        self.construct(f"{name}_stall", {})

    def reset(self) -> None:
        self.violations, self.fired, self.error = [], False, None

    def get_n_in(self) -> int:
        return int(ca.nlpsol_n_out())

    def get_n_out(self) -> int:
        return 1

    def get_name_in(self, i: int) -> str:
        return str(ca.nlpsol_out(i))

    def get_name_out(self, i: int) -> str:
        return "stop"

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        return ca.Sparsity.dense(self.dims[str(ca.nlpsol_out(i))], 1)

    def has_eval_buffer(self) -> bool:
        return True

    def eval_buffer(self, arg: tuple[memoryview, ...], res: tuple[memoryview, ...]) -> int:
        try:
            self.fired = self._stalled(np.frombuffer(arg[2], dtype=np.float64))
        except BaseException as exc:  # kept and raised by IpoptSolver.solve: CasADi would hide it
            self.error, self.fired = exc, False
        np.frombuffer(res[0], dtype=np.float64)[0] = 1.0 if self.fired else 0.0
        return 0

    def _stalled(self, g: FloatArray) -> bool:
        v = max(float(np.max(self.lbg - g, initial=0.0)), float(np.max(g - self.ubg, initial=0.0)))
        self.violations.append(v if math.isfinite(v) else math.inf)
        return self.rule.ends(self.violations)


class IpoptSolver:
    """A CasADi IPOPT solver built once: ``min f(x, p) s.t. lbg <= g(x, p) <= ubg``.

    Args:
        name: solver name (for logs).
        x: decision variables (SX column).
        p: parameters (SX column).
        f: objective (SX scalar).
        g: constraints (SX column).
        lbg: lower bounds of ``g``.
        ubg: upper bounds of ``g``.
        options: IPOPT options over :data:`IPOPT_DEFAULTS`.
        stall: end the starts that stall far from feasibility (:class:`StallRule`); None runs every start to
            IPOPT's own end.
    """

    def __init__(
        self,
        name: str,
        x: ca.SX,
        p: ca.SX,
        f: ca.SX,
        g: ca.SX,
        lbg: FloatArray,
        ubg: FloatArray,
        options: dict[str, Any] | None = None,
        stall: StallRule | None = None,
    ) -> None:
        t0 = time.perf_counter()
        opts = {**IPOPT_DEFAULTS, **(options or {})}
        self.name = name
        self.nx, self.np, self.ng = x.numel(), p.numel(), g.numel()
        self.lbg, self.ubg = np.asarray(lbg, float), np.asarray(ubg, float)
        self._watch = None if stall is None else _StallWatch(name, self.nx, self.ng, self.np, self.lbg, self.ubg, stall)
        if self._watch is not None:
            opts["iteration_callback"] = self._watch
        self._solver = ca.nlpsol(name, "ipopt", {"x": x, "p": p, "f": f, "g": g}, opts)
        self._expressions: tuple[ca.SX, ...] | None = (x, p, g, f)  # for violation(), built when first asked
        self._g_fun: ca.Function | None = None
        self.build_time = time.perf_counter() - t0

    @property
    def violations(self) -> list[float]:
        """The last solve's constraint violation at each iteration (empty without a :class:`StallRule`)."""
        return [] if self._watch is None else list(self._watch.violations)

    @property
    def function(self) -> ca.Function:
        """The CasADi ``nlpsol`` function itself (for serialisation or code generation).

        Only without a :class:`StallRule`: CasADi can neither serialise its Python callback nor generate
        it as C, and the function stops at once when called after this object is gone.
        """
        return self._solver

    def solve(self, x0: FloatArray, p: FloatArray, lbx: FloatArray, ubx: FloatArray) -> IpoptOutcome:
        """Solve from ``x0`` with parameters ``p`` and variable bounds."""
        t0 = time.perf_counter()
        if self._watch is not None:
            self._watch.reset()
        sol = self._solver(x0=x0, p=p, lbx=lbx, ubx=ubx, lbg=self.lbg, ubg=self.ubg)
        stats = self._solver.stats()
        status = str(stats.get("return_status", "unknown"))
        if self._watch is not None and self._watch.error is not None:
            raise self._watch.error
        if self._watch is not None and self._watch.fired and status == "User_Requested_Stop":
            status = STALLED
        x = np.asarray(sol["x"], float).ravel()
        return IpoptOutcome(
            x=x,
            objective=float(sol["f"]),
            status=status,
            converged=status == "Solve_Succeeded",
            iterations=int(stats.get("iter_count", -1)),
            solve_time=time.perf_counter() - t0,
            evaluation_s=float(sum(v for k, v in stats.items() if k.startswith("t_wall_nlp_"))),
        )

    def violation(self, x: FloatArray, p: FloatArray) -> float:
        """Largest bound violation of ``g`` at ``x`` (0 when feasible)."""
        if self._g_fun is None:  # a big NLP's g costs seconds to build: only the problems that ask pay for it
            assert self._expressions is not None
            xs, ps, gs, fs = self._expressions
            self._g_fun, self._expressions = ca.Function(f"{self.name}_g", [xs, ps], [gs, fs], {"cse": True}), None
        g = np.asarray(self._g_fun(x, p)[0], float).ravel()
        return float(max(np.max(self.lbg - g, initial=0.0), np.max(g - self.ubg, initial=0.0)))
