"""Chord steps of the continuation's corrector (continuation.newton.chord_newton and the
bordered factors of continuation.pseudo_arclength): the root, the Jacobian handed back and the
curve are those of Newton's method, checked against scipy's solvers and closed forms."""

import math

import numpy as np
import pytest
import scipy.optimize
from hypothesis import given, settings, strategies as st

from continuation.newton import Factors, chord_newton, newton
from continuation.pseudo_arclength import (ContinuationOptions, ContinuationProblem,
                                           PseudoArclength, _Bordered)

FOLD_A = 1.0 / math.sqrt(3.0)
FOLD_W = 2.0 / (3.0 * math.sqrt(3.0))


@settings(max_examples=40, deadline=None, derandomize=True)
@given(n=st.integers(1, 12), seed=st.integers(0, 10_000), turn=st.floats(0.0, 0.5))
def test_rebordered_factors_solve_the_system_with_the_new_last_row(n, seed, turn):
    """[J; row]'s factors solve [J; normal] x = b (Sherman-Morrison) as numpy's solve does."""
    rng = np.random.default_rng(seed)
    J = rng.normal(size=(n, n + 1))
    row = rng.normal(size=n + 1)
    normal = row + turn * rng.normal(size=n + 1)
    b = rng.normal(size=n + 1)
    chord = _Bordered.of(J, row)
    assert chord is not None
    assert np.allclose(chord.u, np.linalg.solve(np.vstack([J, row]), np.eye(n + 1)[-1]))
    moved = chord.normal(normal)
    M = np.vstack([J, normal])
    if moved is None:  # [J; normal] singular to working precision
        assert np.linalg.cond(M) > 1e7
        return
    x = moved.solve(b)
    assert np.allclose(M @ x, b, atol=1e-8 * np.linalg.cond(M))


def test_singular_factors_are_none():
    assert Factors.of(np.array([[1.0, 2.0], [2.0, 4.0]])) is None
    assert Factors.of(np.array([[1.0, 0.0], [0.0, np.nan]])) is None


def system(seed: int, n: int = 6):
    """F(x) = A x + 0.3 sin(x) - c: smooth, with its Jacobian; one root near the solution of
    A x = c."""
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(n, n)) + n * np.eye(n)
    c = rng.normal(size=n)
    calls = {"r": 0, "rj": 0}

    def residual(x):
        calls["r"] += 1
        return A @ x + 0.3 * np.sin(x) - c

    def fun(x):
        calls["rj"] += 1
        return A @ x + 0.3 * np.sin(x) - c, A + 0.3 * np.diag(np.cos(x))

    return A, c, residual, fun, calls


@pytest.mark.parametrize("seed", range(5))
def test_chord_newton_finds_scipys_root_and_returns_the_jacobian_there(seed):
    A, c, residual, fun, calls = system(seed)
    x0 = np.linalg.solve(A, c)
    it = chord_newton(residual, fun, x0, 1e-12, 30, Factors.of(A))
    assert it.converged and np.max(np.abs(residual(it.x))) <= 1e-12
    root = scipy.optimize.fsolve(lambda x: fun(x)[0], x0, fprime=lambda x: fun(x)[1],
                                 xtol=1e-12)
    assert np.allclose(it.x, root, atol=1e-10)
    assert np.array_equal(it.jacobian, fun(it.x)[1])  # at the returned point, not an earlier
    # the chord from A: residuals alone but for the one Jacobian at the end
    calls.update(r=0, rj=0)
    chord_newton(residual, fun, x0, 1e-12, 30, Factors.of(A))
    assert calls["rj"] == 1 and calls["r"] >= 2


def test_a_chord_that_does_not_contract_goes_on_as_newton():
    """From the factors of a matrix far from the Jacobian (the identity against A + 0.3 diag
    cos x with diagonal about 6), the first step cuts the residual by less than the chord's
    bound: the Jacobian is evaluated, and the iteration converges as Newton's does."""
    A, c, residual, fun, calls = system(3)
    x0 = np.zeros(A.shape[0])
    it = chord_newton(residual, fun, x0, 1e-12, 30, Factors.of(np.eye(A.shape[0])))
    ref = newton(fun, x0, 1e-12, 30)
    assert it.converged and ref.converged and np.allclose(it.x, ref.x, atol=1e-11)
    assert calls["rj"] >= 2  # a fresh Jacobian after the failed chord, and the last one


def test_a_diverging_start_is_a_result_not_an_exception():
    def residual(x):
        with np.errstate(over="ignore"):
            return np.array([np.exp(x[0]) - 1e300])

    def fun(x):
        with np.errstate(over="ignore"):
            return residual(x), np.array([[np.exp(x[0])]])

    it = chord_newton(residual, fun, np.array([800.0]), 1e-10, 10, Factors.of(np.eye(1)))
    assert not it.converged


def s_curve():
    """R(a, w) = a^3 - a - (w - 1), folds at a = +-1/sqrt 3, w = 1 -+ 2/(3 sqrt 3)."""
    def evaluate(y):
        return np.array([y[0] ** 3 - y[0] - (y[1] - 1.0)]), \
            np.array([[3.0 * y[0] ** 2 - 1.0, -1.0]])

    return evaluate, lambda y: evaluate(y)[0]


def test_the_s_curve_with_chord_steps_passes_both_folds_where_they_are():
    evaluate, residual = s_curve()
    a0 = float(np.sort(np.roots([1.0, 0.0, -1.0, 0.5]).real)[0])  # w = 0.5
    pb = ContinuationProblem(evaluate, np.ones(2), bounds={-1: (0.5, 1.5)}, names={-1: "w"},
                             residual=residual)
    cont = PseudoArclength(pb, ContinuationOptions())
    pts = list(cont.follow(np.array([a0, 0.5])))
    assert cont.message == "reached w = 1.5"
    tol = ContinuationOptions().tol
    assert all(abs(residual(p.y)[0]) <= tol for p in pts)
    assert cont.residual_evaluations > cont.evaluations  # chord steps did the work
    tw = [p.tangent[-1] for p in pts]
    folds = [i for i in range(len(tw) - 1) if tw[i] * tw[i + 1] < 0]
    assert len(folds) == 2
    for i, (a_f, w_f) in zip(folds, [(-FOLD_A, 1.0 + FOLD_W), (FOLD_A, 1.0 - FOLD_W)]):
        found = cont.locate(pts[i], pts[i + 1], lambda pt: float(pt.tangent[-1]), tw[i],
                            tw[i + 1])
        assert abs(found.y[0] - a_f) < 1e-8 and abs(found.y[1] - w_f) < 1e-8


def test_a_harmonic_balance_curve_with_chord_steps_has_newtons_folds():
    """Fig. 14's overhang at Omega 0.2-0.28 followed with chord steps and with Newton alone
    (the problem without its residual): the same four folds to 1e-9 in Omega, and each
    recorded point of the chord run within tol."""
    import dataclasses

    import clearance_hbm.frf as frf
    from formulation.cases import fig14
    from formulation.residual import HBSettings

    model = fig14()
    w = model.reference_frequency()
    options = frf.FRFOptions(stability=False, branch_switching=False)
    chord = frf.frequency_response(model, 0.2 * w, 0.28 * w, HBSettings(12, 256), options)
    made = frf.ContinuationProblem

    def without_residual(*args, **kwargs):
        return dataclasses.replace(made(*args, **kwargs), residual=None)

    frf.ContinuationProblem = without_residual
    try:
        plain = frf.frequency_response(model, 0.2 * w, 0.28 * w, HBSettings(12, 256), options)
    finally:
        frf.ContinuationProblem = made
    a = sorted(s.omega / w for s in chord.special_points)
    b = sorted(s.omega / w for s in plain.special_points)
    assert len(a) == len(b) == 4 and np.allclose(a, b, atol=1e-9, rtol=0)
    assert max(p.residual for p in chord.branches[0].points) <= ContinuationOptions().tol


def test_a_newton_step_that_ends_above_the_start_fails_at_once():
    """Newton on atan(x) diverges from |x0| > 1.39 (each step lands farther out): the first
    Newton step from x0 = 2 ends at |atan| 1.50 against 1.11 at the start, and the iteration
    stops there ("diverging") instead of wandering through max_iter Jacobians."""
    calls = {"rj": 0}

    def residual(x):
        return np.arctan(x)

    def fun(x):
        calls["rj"] += 1
        return np.arctan(x), np.array([[1.0 / (1.0 + x[0] ** 2)]])

    x0 = np.array([2.0])
    it = chord_newton(residual, fun, x0, 1e-12, 16, Factors.of(fun(x0)[1]))
    assert not it.converged and it.message == "diverging"
    assert calls["rj"] <= 3  # the start's, and the one fresh Jacobian after the chord step
    # from |x0| < 1.39 Newton converges, the residual never above the start's
    ok = chord_newton(residual, fun, np.array([1.2]), 1e-10, 40,
                      Factors.of(fun(np.array([1.2]))[1]))
    assert ok.converged and abs(ok.x[0]) <= 1e-10
