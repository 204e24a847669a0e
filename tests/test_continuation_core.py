"""The generic Newton solver and path follower on problems with known answers."""

import casadi as ca
import numpy as np
import pytest

from continuation.newton import NewtonOptions, NewtonSolver, newton
from continuation.problem import REACHED_BOUND
from continuation.pseudo_arclength import ContinuationOptions, ContinuationProblem, continuation
from formulation.errors import InputError


def homotopy_problem(fun: ca.Function, lo: float, hi: float) -> ContinuationProblem:
    """r(x, mu) = 0 from a CasADi Function r(x, p) with p = mu, as the amplitude homotopy
    builds it: unknowns (x, mu), the exact Jacobian from CasADi."""
    x, p = ca.MX.sym("x"), ca.MX.sym("p", 1)
    rj = ca.Function("rj", [x, p], [fun(x, p), ca.jacobian(fun(x, p), ca.vertcat(x, p))])

    def evaluate(y):
        r, J = rj(y[0], y[1])
        return np.asarray(r, float).ravel(), np.asarray(J, float)
    return ContinuationProblem(evaluate, np.ones(2), bounds={-1: (lo, hi)}, names={-1: "mu"})


def test_path_passes_two_folds_in_a_casadi_residual():
    """r(x, mu) = x^3 - x - mu: folds at mu = +-2/(3 sqrt 3), an S-shaped solution curve."""
    x, p = ca.MX.sym("x"), ca.MX.sym("p", 1)
    r = ca.Function("r", [x, p], [x**3 - x - p[0]])
    x0 = np.roots([1, 0, -1, 1.0]).real.min()  # lower branch at mu = -1
    path = continuation(homotopy_problem(r, -1.0, 1.0), np.array([x0, -1.0]),
                        ContinuationOptions(step=0.05))
    assert path.status == REACHED_BOUND
    mus = np.array([pt.y[1] for pt in path.points])
    xs = np.array([pt.y[0] for pt in path.points])
    assert np.any(np.diff(mus) < 0)  # it went backwards in mu between the folds
    assert abs(xs[-1] - np.roots([1, 0, -1, -1.0]).real.max()) < 1e-10  # upper branch at mu = 1
    assert mus[-1] == 1.0
    assert np.all(np.abs(xs**3 - xs - mus) < 1e-10)  # every recorded point is a solution


def test_path_that_turns_back_ends_on_the_lower_bound():
    """The unit circle from (1, 0) upwards in mu turns at mu = 1 and lands on mu = -0.5."""
    x, p = ca.MX.sym("x"), ca.MX.sym("p", 1)
    r = ca.Function("r", [x, p], [x**2 + p[0] ** 2 - 1.0])
    path = continuation(homotopy_problem(r, -0.5, 2.0), np.array([1.0, 0.0]))
    assert path.status == REACHED_BOUND and path.points[-1].y[1] == -0.5
    assert abs(abs(path.points[-1].y[0]) - np.sqrt(0.75)) < 1e-10


def test_newton_loop_line_search_and_singular():
    fun = lambda x: (np.array([np.arctan(x[0]) - 0.5]), np.array([[1.0 / (1.0 + x[0] ** 2)]]))
    # plain Newton on atan diverges from x0 = 3; the line search converges
    with np.errstate(over="ignore"):
        assert not newton(fun, np.array([3.0]), 1e-12, 30).converged
    it = newton(fun, np.array([3.0]), 1e-12, 30, line_search=True)
    assert it.converged and abs(it.x[0] - np.tan(0.5)) < 1e-12
    sing = lambda x: (np.array([x[0] ** 2 + 1.0]), np.array([[2.0 * x[0]]]))
    assert newton(sing, np.array([0.0]), 1e-12, 5).message == "singular Jacobian"
    assert not newton(sing, np.array([0.0]), 1e-12, 5, lstsq=True).converged


def test_newton_solver_and_fallbacks():
    x = ca.MX.sym("x", 2)
    p = ca.MX.sym("p")
    r = ca.Function("r", [x, p], [ca.vertcat(ca.atan(x[0]) - p, x[1] - x[0] ** 2)])
    res = NewtonSolver(r).solve([0.1, 0.0], [0.5])
    assert res.converged and abs(res.x[0] - np.tan(0.5)) < 1e-12 and res.residual_norm <= 1e-10
    # no root: every method fails and says so
    bad = ca.Function("b", [x, p], [ca.vertcat(x[0] ** 2 + 1.0 + p, x[1])])
    res = NewtonSolver(bad, NewtonOptions(max_iter=10)).solve([1.0, 1.0], [0.0])
    assert not res.converged and len(res.attempts) == 3
    with pytest.raises(InputError, match="initial guess must be finite"):
        NewtonSolver(r).solve([np.nan, 0.0], [0.5])
    with pytest.raises(InputError, match="method must be one of"):
        NewtonOptions(method="broyden")
