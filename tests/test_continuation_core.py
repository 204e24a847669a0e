"""The generic Newton solver and path follower on problems with known answers."""

import casadi as ca
import numpy as np
import pytest

from continuation.arclength import ArclengthOptions, PathFollower
from continuation.newton import NewtonOptions, NewtonSolver
from formulation.errors import InputError


def s_curve():
    """r(x, p) = x^3 - x - p[0]: folds at p = +-2/(3 sqrt 3), an S-shaped solution curve."""
    x = ca.MX.sym("x")
    p = ca.MX.sym("p", 1)
    return ca.Function("r", [x, p], [x**3 - x - p[0]])


def test_path_follower_passes_two_folds():
    r = s_curve()
    x0 = np.roots([1, 0, -1, 1.0]).real.min()  # lower branch at mu = -1
    path = PathFollower(r, ArclengthOptions(step=0.05)).follow([x0], -1.0, 1.0, [0.0], [1.0])
    assert path.reached
    mus = np.array([pt.mu for pt in path.points])
    xs = np.array([pt.x[0] for pt in path.points])
    assert np.any(np.diff(mus) < 0)  # it went backwards in mu between the folds
    assert abs(xs[-1] - np.roots([1, 0, -1, -1.0]).real.max()) < 1e-10  # upper branch at mu = 1
    assert mus[-1] == 1.0
    assert np.all(np.abs(xs**3 - xs - mus) < 1e-10)  # every recorded point is a solution


def test_path_follower_other_end():
    """A path that turns back ends on the other end when one is allowed."""
    x = ca.MX.sym("x")
    p = ca.MX.sym("p", 1)
    r = ca.Function("r", [x, p], [x**2 + p[0] ** 2 - 1.0])  # the unit circle
    path = PathFollower(r).follow([1.0], 0.0, 2.0, [0.0], [1.0], other_end=-0.5)
    assert path.reached and path.points[-1].mu == -0.5
    assert abs(abs(path.points[-1].x[0]) - np.sqrt(0.75)) < 1e-10
    lost = PathFollower(r).follow([1.0], 0.0, 2.0, [0.0], [1.0])
    assert not lost.reached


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
