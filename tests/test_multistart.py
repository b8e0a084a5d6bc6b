"""The shared multistart machinery: IPOPT's stall rule (graspopt.multistart)."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from graspopt.multistart import STALLED, IpoptSolver, StallRule


def _rosenbrock(stall: StallRule | None, ubg: float) -> IpoptSolver:
    """Rosenbrock's valley cut by the half-plane ``x + y <= ubg`` (below -1e3: no iterate comes near it)."""
    x = ca.SX.sym("x", 2)
    f = (1 - x[0]) ** 2 + 100 * (x[1] - x[0] ** 2) ** 2
    g = ca.vertcat(x[0] + x[1], x[0] ** 2 - x[1] ** 2)
    return IpoptSolver(
        "rosenbrock", x, ca.SX.sym("p", 0), f, g, np.array([-np.inf, -0.5]), np.array([ubg, 0.5]), stall=stall
    )


def _solve(solver: IpoptSolver):
    inf = np.full(2, np.inf)
    return solver.solve(np.array([-1.2, 1.0]), np.zeros(0), -inf, inf)


def test_a_start_that_converges_takes_the_same_iterates_with_the_rule_as_without():
    plain, watched = _solve(_rosenbrock(None, 0.5)), _solve(_rosenbrock(StallRule(3, 1e-3, 2), 0.5))
    assert plain.converged and watched.converged
    assert watched.iterations == plain.iterations > 3  # (the callback counts one call an iteration here)
    np.testing.assert_array_equal(watched.x, plain.x)  # the rule only watches: bit for bit the same answer
    assert watched.objective == plain.objective


def test_a_start_far_from_feasible_is_ended_as_stalled_after_the_rule_s_iterations():
    rule = StallRule(after=6, violation=1.0, window=3)
    solver = _rosenbrock(rule, -1e4)
    free = _solve(_rosenbrock(None, -1e4))
    out = _solve(solver)
    assert out.status == STALLED and not out.converged
    assert out.iterations == rule.after < free.iterations  # the first iteration the rule may look at
    v = solver.violations
    assert len(v) == rule.after + 1  # the start point and each iteration
    assert min(v[-rule.window - 1 :]) > rule.violation
    # the recorded violation is the constraints' own: x + y against its bound
    np.testing.assert_allclose(v[0], -1.2 + 1.0 + 1e4, rtol=1e-12)


def test_a_solver_without_a_rule_records_nothing_and_runs_to_ipopt_s_end():
    solver = _rosenbrock(None, -1e4)
    out = _solve(solver)
    assert out.status != STALLED and solver.violations == []


@pytest.mark.parametrize("after", [0, 4])
def test_the_watch_starts_afresh_at_each_solve(after):
    solver = _rosenbrock(StallRule(after, 1.0, 1), -1e4)
    first, second = _solve(solver), _solve(solver)
    assert first.status == second.status == STALLED
    assert first.iterations == second.iterations == after  # IPOPT stops at the iteration the rule fired
    assert len(solver.violations) == second.iterations + 1


def test_an_error_inside_the_callback_is_raised_not_taken_for_a_stop():
    """CasADi would swallow it and end the start as a user's stop: the solve raises it instead."""
    solver = _rosenbrock(StallRule(0, "not a number", 1), 0.5)  # type: ignore[arg-type]
    with pytest.raises(TypeError):
        _solve(solver)
