"""Minimally augmented bifurcation systems (clearance_hbm/bifurcation_systems.py) and the
bordered linear algebra under them (continuation/bordered.py), against independent methods:
central finite differences (of G, of the bordered test function, and of the residual's own
analytic Jacobian dR/da for the second-derivative term), independent frequency-response runs
(folds located by regula falsi on the tangent, period doublings on Hill's multipliers) at the
base and at a changed parameter, and shooting with the variational equations (the monodromy
matrix's multipliers at a solved period doubling).
"""

import numpy as np
import pytest

from clearance_hbm.bifurcation_systems import (FoldSystem, NeimarkSackerSystem,
                                               PeriodDoublingSystem, doubled_settings,
                                               embedding_matrix, even_indices, fold_functions,
                                               hill_pencil_functions, odd_indices,
                                               period_doubling_functions)
from clearance_hbm.frf import FRFOptions, embed, frequency_response
from continuation.bordered import Borders, bordered_solve
from formulation import cases
from formulation.model_io import load_model
from formulation.residual import HBSettings, build_residual
from formulation.solution import HBMSolution
from simulation.shooting import shoot

SETTINGS = HBSettings(harmonics=12, samples=256)
CHAIN = "clearance_hbm/examples/clutch_and_gear.toml"


def _chain():
    import os
    return load_model(os.path.join(os.path.dirname(os.path.dirname(__file__)), CHAIN))


def fd_jacobian(fun, y, steps):
    """Central differences of fun (vector-valued) at y, per-variable steps."""
    cols = []
    for i, h in enumerate(steps):
        e = np.zeros_like(y)
        e[i] = h
        cols.append((fun(y + e) - fun(y - e)) / (2.0 * h))
    return np.column_stack(cols)


def relative_error(J, J_fd):
    return float(np.abs(J - J_fd).max() / np.abs(J).max())


def synthetic_coefficients(ndof, H, rng, amplitude):
    """A motion with several transition crossings: large first harmonics, decaying rest."""
    A = np.zeros((ndof, 2 * H + 1))
    A[:, 0] = 0.2 * amplitude * rng.standard_normal(ndof)
    k = np.arange(1, H + 1)
    A[:, 1::2] = amplitude * rng.standard_normal((ndof, H)) / k**2
    A[:, 2::2] = amplitude * rng.standard_normal((ndof, H)) / k**2
    return A.ravel()


# -- bordered linear algebra -------------------------------------------------------------------
@pytest.mark.parametrize("complex_case", [False, True])
def test_bordered_derivative_matches_finite_differences(complex_case):
    rng = np.random.default_rng(3)
    n = 9

    def rand(*shape):
        x = rng.standard_normal(shape)
        return x + 1j * rng.standard_normal(shape) if complex_case else x

    A0, A1, A2 = rand(n, n), rand(n, n), rand(n, n)
    b, c = rand(n), rand(n)
    A = lambda z: A0 + z * A1 + z**2 * A2
    z = 0.37
    sol = bordered_solve(A(z), b, c)
    # the defining equations and the adjoint
    assert np.allclose(A(z) @ sol.v + sol.g * b, 0, atol=1e-12)
    assert np.isclose(np.vdot(c, sol.v), 1.0)
    assert np.allclose(A(z).conj().T @ sol.w + np.conj(sol.g) * c, 0, atol=1e-12)
    assert np.isclose(np.vdot(b, sol.w), 1.0)
    # g = det(A) / det(M)
    M = np.block([[A(z), b[:, None]], [np.conj(c)[None, :], np.zeros((1, 1))]])
    assert np.isclose(sol.g, np.linalg.det(A(z)) / np.linalg.det(M), rtol=1e-10)
    h = 1e-6
    g_fd = (bordered_solve(A(z + h), b, c).g - bordered_solve(A(z - h), b, c).g) / (2 * h)
    g_z = sol.derivative((A1 + 2 * z * A2) @ sol.v)
    assert abs(g_z - g_fd) <= 1e-7 * max(1.0, abs(g_z)), (g_z, g_fd)
    assert isinstance(sol.g, complex if complex_case else float)


@pytest.mark.parametrize("complex_case", [False, True])
def test_bordered_g_vanishes_at_singular_matrix_and_refresh(complex_case):
    rng = np.random.default_rng(4)
    n = 8
    X = rng.standard_normal((n, n)) + (1j * rng.standard_normal((n, n)) if complex_case else 0)
    U, S, Vh = np.linalg.svd(X)
    S[-1] = 0.0
    A = (U * S) @ Vh  # exactly rank n - 1 (to rounding)
    borders, ratio = Borders.from_svd(A + 1e-3 * X)  # borders from a nearby matrix
    assert ratio < 1e-2
    sol = borders.solve(A)
    assert abs(sol.g) < 1e-12 * np.abs(A).max()
    # v and w are the null vectors
    phi, psi = np.conj(Vh[-1]), U[:, -1]
    assert abs(abs(np.vdot(phi, sol.v)) / np.linalg.norm(sol.v) - 1.0) < 1e-9
    assert abs(abs(np.vdot(psi, sol.w)) / np.linalg.norm(sol.w) - 1.0) < 1e-9
    borders.refresh(sol)
    # refreshed borders are the unit null vectors (up to a phase): c ~ phi, b ~ psi
    assert abs(abs(np.vdot(phi, borders.c)) - 1.0) < 1e-9
    assert abs(abs(np.vdot(psi, borders.b)) - 1.0) < 1e-9
    after = borders.solve(A)
    assert abs(after.g) < 1e-12 * np.abs(A).max()
    assert np.isfinite(after.condition)


def test_bordered_rejects_borders_orthogonal_to_the_null_space():
    A = np.diag([1.0, 2.0, 0.0])
    with pytest.raises(np.linalg.LinAlgError):
        bordered_solve(A, np.array([1.0, 0, 0]), np.array([0, 1.0, 0]))


def test_bordered_rejects_a_matrix_that_is_not_finite():
    A = np.diag([1.0, np.nan, 3.0])
    with pytest.raises(np.linalg.LinAlgError, match="not finite"):
        bordered_solve(A, np.ones(3), np.ones(3))


# -- second-derivative term against differences of the analytic Jacobian ---------------------
def _second_term_check(model, rng, amplitude, omega, parameters):
    """u' d(dR/da v)/dz for all z from the fold Functions against central differences of
    hb.RJ's dR/da (the residual's own analytic Jacobian: hand-written kink-correction derivative
    for the exact law); every coefficient, w, and the direction of each parameter named (a
    system per direction: it is a constant of the system's Functions)."""
    hb = build_residual(model, SETTINGS)
    names = list(hb.parameter_names)
    a = synthetic_coefficients(model.ndof, SETTINGS.harmonics, rng, amplitude)
    p = hb.parameter_vector(model)
    u, v = rng.standard_normal(hb.nvar), rng.standard_normal(hb.nvar)
    y = np.concatenate([a, [omega, 0.0]])

    def form(aa, ww, pp):
        return u @ hb.RJ(aa, ww, pp)[1].full() @ v

    h = 1e-7 * amplitude
    fd_a = np.array([(form(a + h * e, omega, p) - form(a - h * e, omega, p)) / (2 * h)
                     for e in np.eye(hb.nvar)])
    fd_w = (form(a, omega + 1e-6, p) - form(a, omega - 1e-6, p)) / 2e-6
    for name in parameters:
        e = np.eye(p.size)[names.index(name)]
        d_a, d_w, d_mu = FoldSystem(model, SETTINGS, dp=e).second_term(y, u, v)
        # the a-part is the kink correction's derivative alone (the slope term of Eq. 20 is
        # piecewise constant in a)
        assert relative_error(d_a, fd_a) < 1e-5, relative_error(d_a, fd_a)
        assert abs(d_w - fd_w) < 1e-6 * max(1.0, abs(d_w))
        hj = 1e-6 * max(abs(p @ e), 1e-2)
        fd_mu = (form(a, omega, p + hj * e) - form(a, omega, p - hj * e)) / (2 * hj)
        assert abs(d_mu - fd_mu) < 1e-6 * max(1.0, abs(fd_mu)), (name, d_mu, fd_mu)


def test_fold_second_term_sdof_matches_differences_of_analytic_jacobian():
    _second_term_check(cases.get_case("fig14"), np.random.default_rng(11), 0.4, 0.7,
                       ("alpha", "b", "K", "Tp"))


def test_fold_second_term_chain_matches_differences_of_analytic_jacobian():
    _second_term_check(_chain(), np.random.default_rng(12), 0.3, 0.8,
                       ("hub", "clutch_damping.c", "clutch.K", "clutch.alpha", "backlash.b",
                        "engine.Tp"))


def test_functions_cached_per_structure_not_per_instance():
    m1 = cases.get_case("fig14")
    m2 = m1.with_parameters(alpha=0.3, b=0.2)
    assert m1 is not m2
    dp = np.eye(len(m1.parameters()))[0]
    assert fold_functions(m1, SETTINGS, dp) is fold_functions(m2, SETTINGS, dp)
    assert period_doubling_functions(m1, SETTINGS, dp) is \
        period_doubling_functions(m2, SETTINGS, dp)
    other = HBSettings(harmonics=10, samples=256)
    assert fold_functions(m1, other, dp) is not fold_functions(m1, SETTINGS, dp)
    assert fold_functions(m1, SETTINGS, 2 * dp) is not fold_functions(m1, SETTINGS, dp)


# -- fold ----------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def fig14_folds():
    opts = FRFOptions(stability=False, branch_switching=False)
    model = cases.get_case("fig14")
    base = frequency_response(model, 0.2, 1.5, SETTINGS, opts)
    other = frequency_response(model.with_parameters(alpha=0.3), 0.2, 1.5, SETTINGS, opts)
    folds = [sp for sp in base.special_points if sp.kind == "fold"]
    folds03 = np.array([sp.omega for sp in other.special_points if sp.kind == "fold"])
    assert len(folds) >= 2 and folds03.size >= 2
    return model, folds, folds03


def _fd_check(system, y, rel=1e-5):
    G, J = system.evaluate(y)
    assert J.shape == (G.size, G.size + 1)
    scale = system.scale(y)
    J_fd = fd_jacobian(lambda z: system.evaluate(z)[0], y, 1e-6 * scale)
    nR = system.nvar
    err_R = relative_error(J[:nR], J_fd[:nR])
    err_g = relative_error(J[nR:], J_fd[nR:])
    assert err_R < rel, err_R
    assert err_g < rel, err_g
    return J


def test_function_cache_is_bounded(monkeypatch):
    """Sets of Functions are kept per structure and direction, a bounded number of them: the
    least recently used is dropped and rebuilt when asked for again."""
    import clearance_hbm.bifurcation_systems as bs
    from formulation.cache import BoundedCache
    monkeypatch.setattr(bs, "_FUNCTIONS", BoundedCache(2))
    model, small = cases.get_case("fig14"), HBSettings(harmonics=3, samples=80)
    e = np.eye(len(model.parameters()))
    first = fold_functions(model, small, e[0])
    second = fold_functions(model, small, e[1])
    assert fold_functions(model, small, e[0]) is first  # used again: now the newest
    fold_functions(model, small, e[2])  # drops the least recently used, e[1]'s
    assert len(bs._FUNCTIONS) == 2
    assert fold_functions(model, small, e[0]) is first
    assert fold_functions(model, small, e[1]) is not second


def test_fold_jacobian_matches_finite_differences(fig14_folds):
    model, folds, _ = fig14_folds
    system = FoldSystem(model, SETTINGS, parameter="alpha")
    sp = folds[-1]
    y0 = system.start(sp.coefficients.ravel(), sp.omega)
    rng = np.random.default_rng(5)
    y = y0 + 1e-3 * system.scale(y0) * rng.standard_normal(y0.size)  # off the curve
    J = _fd_check(system, y)
    assert np.abs(J[-1, -1]) > 0  # the mu column of the g row is there


def test_fold_jacobian_chain_matches_finite_differences():
    model = _chain()
    system = FoldSystem(model, SETTINGS, parameter="clutch.alpha")
    rng = np.random.default_rng(6)
    a = synthetic_coefficients(model.ndof, SETTINGS.harmonics, rng, 0.3)
    y0 = system.start(a, 0.8 * model.reference_frequency())
    _fd_check(system, y0)
    # a direction in parameter space that is not a unit vector
    dp = rng.standard_normal(len(model.parameters())) * 1e-2
    system2 = FoldSystem(model, SETTINGS, dp=dp)
    _fd_check(system2, system2.start(a, 0.8 * model.reference_frequency()))


def test_fold_solve_reproduces_located_folds(fig14_folds):
    model, folds, _ = fig14_folds
    system = FoldSystem(model, SETTINGS, parameter="alpha")
    for sp in folds:
        y0 = system.start(sp.coefficients.ravel(), sp.omega)
        res = system.solve(y0)
        assert res.converged, (sp.omega, res)
        assert res.y[-1] == model.parameters()["alpha"]
        assert abs(res.y[-2] - sp.omega) < 1e-6, (res.y[-2], sp.omega)
        # on the fold the tangent of the frequency response has no w-component: the null
        # vector of dR/da is the tangent itself, and dR/dw is not in the range of dR/da
        G, J = system.evaluate(res.y)
        assert np.abs(G).max() < 1e-10
        s = np.linalg.svd(J[:-1, :system.nvar], compute_uv=False)
        assert s[-1] < 1e-8 * s[0]


def test_fold_at_another_alpha_matches_independent_run(fig14_folds):
    """From the main resonance's two folds at alpha = 0.25, Newton on the fold system at
    mu = alpha = 0.3 lands on the folds that a frequency response at alpha = 0.3 locates."""
    model, folds, folds03 = fig14_folds
    system = FoldSystem(model, SETTINGS, parameter="alpha")
    main = sorted(folds, key=lambda sp: sp.omega)[-2:]
    found = []
    for sp in main:
        y0 = system.start(sp.coefficients.ravel(), sp.omega)
        y0[-1] = 0.3
        res = system.solve(y0)
        assert res.converged, res
        found.append(res.y[-2])
        assert np.abs(folds03 - res.y[-2]).min() < 1e-6, (res.y[-2], folds03)
    assert abs(found[0] - found[1]) > 1e-5  # two distinct folds, not both onto one


def test_fold_curve_slope_from_tangent_matches_secant(fig14_folds):
    """The null vector of dG/dy at a fold point (built from the mu column and the second
    derivatives) against the secant of two fold points solved at mu -+ d: dw/dmu and da/dmu
    agree to O(d^2). Measured at the main resonance's upper fold: relative errors 1.5e-8 (w)
    and 4e-6 (a) at d = 1e-4, falling by 4 when d is halved (d = 1e-3 gives 4e-4 in a: the
    fold curve bends)."""
    model, folds, _ = fig14_folds
    system = FoldSystem(model, SETTINGS, parameter="alpha")
    sp = max(folds, key=lambda s: s.omega)
    y = system.solve(system.start(sp.coefficients.ravel(), sp.omega)).y
    _, J = system.evaluate(y)
    t = np.linalg.solve(J[:, :-1], -J[:, -1])  # dy/dmu along the curve
    d = 1e-4
    ends = []
    for mu in (y[-1] - d, y[-1] + d):
        start = y.copy()
        start[-1] = mu
        res = system.solve(start)
        assert res.converged
        ends.append(res.y)
    secant = (ends[1] - ends[0])[:-1] / (2 * d)
    assert abs(t[-1] - secant[-1]) < 1e-6 * abs(t[-1]), (t[-1], secant[-1])
    assert np.abs(t[:-1] - secant[:-1]).max() < 1e-4 * np.abs(t[:-1]).max()


def test_refresh_keeps_solution_and_sets_borders(fig14_folds):
    model, folds, _ = fig14_folds
    system = FoldSystem(model, SETTINGS, parameter="alpha")
    sp = folds[-1]
    y = system.solve(system.start(sp.coefficients.ravel(), sp.omega)).y  # refreshes
    G, _ = system.evaluate(y)
    assert abs(G[-1]) < 1e-10
    crit = system.critical(y)
    # borders are the normalised null vectors: v along c
    assert abs(abs(np.vdot(system.borders.c, crit.vector)) - 1.0) < 1e-8
    A = system.matrix(y)
    assert np.linalg.norm(A @ crit.vector) < 1e-8 * np.linalg.norm(A)
    assert abs(crit.multiplier - 1.0) < 1e-3  # Hill's multiplier +1 at a fold


# -- period doubling -----------------------------------------------------------------------------
@pytest.fixture(scope="module")
def fig12_doublings():
    model = cases.get_case("fig12")
    response = frequency_response(model, 1.0, 1.9, SETTINGS,
                                  FRFOptions(branch_switching=False))
    pds = [sp for sp in response.special_points if sp.kind == "period_doubling"]
    assert len(pds) == 2
    assert abs(pds[0].omega - 1.115) < 5e-3 and abs(pds[1].omega - 1.732) < 5e-3
    return model, pds


def test_embedded_jacobian_is_block_diagonal():
    """At an embedded period-1 point (any a, not only a solution) the period-2 residual is the
    embedded period-1 residual, and its Jacobian is block diagonal between even and odd
    harmonics of w/2, the even block being the period-1 Jacobian itself."""
    model = cases.get_case("fig12")
    st2 = doubled_settings(SETTINGS)
    hb, hb2 = build_residual(model, SETTINGS), build_residual(model, st2)
    rng = np.random.default_rng(7)
    a = synthetic_coefficients(1, SETTINGS.harmonics, rng, 1.5)
    E = embedding_matrix(1, SETTINGS.harmonics)
    assert np.array_equal(E @ a, embed(a.reshape(1, -1)).ravel())
    p = hb.parameter_vector(model)
    R, J, Jw = (x.full() for x in hb.RJ(a, 1.4, p))
    R2, J2, Jw2 = (x.full() for x in hb2.RJ(E @ a, 1.4, p))
    odd, even = odd_indices(1, st2.harmonics), even_indices(1, st2.harmonics)
    scale = np.abs(J2).max()
    assert np.abs(J2[np.ix_(odd, even)]).max() < 1e-13 * scale
    assert np.abs(J2[np.ix_(even, odd)]).max() < 1e-13 * scale
    assert np.abs(J2[np.ix_(even, even)] - J).max() < 1e-13 * scale
    assert np.abs(R2.ravel() - E @ R.ravel()).max() < 1e-13 * np.abs(R).max()
    assert np.abs(J2[np.ix_(odd, odd)]).max() > 0.1 * scale  # the odd block is not empty


def test_embedded_jacobian_block_diagonal_chain():
    model = _chain()
    st2 = doubled_settings(SETTINGS)
    hb, hb2 = build_residual(model, SETTINGS), build_residual(model, st2)
    rng = np.random.default_rng(8)
    a = synthetic_coefficients(model.ndof, SETTINGS.harmonics, rng, 0.3)
    E = embedding_matrix(model.ndof, SETTINGS.harmonics)
    assert np.array_equal(E @ a, embed(a.reshape(model.ndof, -1)).ravel())
    J = hb.RJ(a, 0.8, hb.parameter_vector(model))[1].full()
    J2 = hb2.RJ(E @ a, 0.8, hb.parameter_vector(model))[1].full()
    odd, even = odd_indices(model.ndof, st2.harmonics), even_indices(model.ndof, st2.harmonics)
    scale = np.abs(J2).max()
    assert np.abs(J2[np.ix_(odd, even)]).max() < 1e-13 * scale
    assert np.abs(J2[np.ix_(even, even)] - J).max() < 1e-13 * scale


def test_period_doubling_second_term_matches_differences_of_doubled_jacobian():
    """u' d(A v)/dz of the odd block against central differences of the odd block taken from
    hb2.RJ at the embedded point (numpy selection, independent of the system's Functions)."""
    model = cases.get_case("fig12")
    st2 = doubled_settings(SETTINGS)
    hb2 = build_residual(model, st2)
    system = PeriodDoublingSystem(model, SETTINGS, parameter="alpha")
    rng = np.random.default_rng(9)
    a = synthetic_coefficients(1, SETTINGS.harmonics, rng, 1.5)
    E = embedding_matrix(1, SETTINGS.harmonics)
    odd = odd_indices(1, st2.harmonics)
    p = system.p_base
    u, v = rng.standard_normal(odd.size), rng.standard_normal(odd.size)

    def form(aa, ww, pp):
        return u @ hb2.RJ(E @ aa, ww, pp)[1].full()[np.ix_(odd, odd)] @ v

    w = 1.4
    d_a, d_w, d_p = system.second_term(np.concatenate([a, [w, 0.25]]), u, v)
    h = 1e-7
    fd_a = np.array([(form(a + h * e, w, p) - form(a - h * e, w, p)) / (2 * h)
                     for e in np.eye(a.size)])
    fd_w = (form(a, w + 1e-6, p) - form(a, w - 1e-6, p)) / 2e-6
    ia = list(system.hb.parameter_names).index("alpha")
    e = np.eye(p.size)[ia]
    fd_alpha = (form(a, w, p + 1e-6 * e) - form(a, w, p - 1e-6 * e)) / 2e-6
    assert relative_error(d_a, fd_a) < 1e-5, relative_error(d_a, fd_a)
    assert abs(d_w - fd_w) < 1e-6 * max(1.0, abs(d_w))
    assert abs(d_p - fd_alpha) < 1e-6 * max(1.0, abs(fd_alpha))


def test_period_doubling_jacobian_matches_finite_differences(fig12_doublings):
    model, pds = fig12_doublings
    system = PeriodDoublingSystem(model, SETTINGS, parameter="alpha")
    y0 = system.start(pds[0].coefficients.ravel(), pds[0].omega)
    rng = np.random.default_rng(10)
    y = y0 + 1e-3 * system.scale(y0) * rng.standard_normal(y0.size)
    _fd_check(system, y)


def test_period_doubling_solve_at_located_doublings(fig12_doublings):
    """Newton on the period-doubling system (mu fixed) from each doubling located by
    frequency_response: G ~ 0, w within about 1e-6 of the located one, and shooting (the
    monodromy matrix of the exact piecewise-linear ODE, variational equations) has a multiplier
    within 1e-3 of -1 there.

    The located doubling and the solved one are zeros of two discretisations of the same
    condition: Hill's multipliers of the period-1 solution (H harmonics of w, eigenvector
    times e^(i w t/2)) and the odd block of the period-2 Jacobian (odd harmonics 1..2H-1 of
    w/2). They differ by harmonic truncation: measured 5e-8 and 1.2e-6 at H = 12 for
    N = 256, 512 and 1024 alike (not a quadrature effect), 1e-6 and 2.5e-7 at H = 14,
    1.4e-7 and 1.4e-7 at H = 20. Hence 2e-6 below, the larger one being 1.2e-6 here."""
    model, pds = fig12_doublings
    system = PeriodDoublingSystem(model, SETTINGS, parameter="alpha")
    for sp in pds:
        y0 = system.start(sp.coefficients.ravel(), sp.omega)
        res = system.solve(y0)
        assert res.converged, res
        G, _ = system.evaluate(res.y)
        assert np.abs(G).max() < 1e-10
        w = res.y[-2]
        assert abs(w - sp.omega) < 2e-6, (w, sp.omega)
        crit = system.critical(res.y)
        assert abs(crit.multiplier + 1.0) < 1e-4, crit.multiplier  # Hill at the solved point
        # the odd null vector is the doubling direction of frf.py (up to sign and scale)
        direction = system.critical_direction(res.y).ravel()
        assert np.allclose(direction[even_indices(1, 24)], 0.0)
        sol = HBMSolution(model, SETTINGS, w, res.y[:-2].reshape(1, -1), True, 0, 0.0)
        orbit = shoot(model, w, sol.state(0.0), 1, 0.0)
        assert orbit.converged, orbit.message
        assert np.abs(orbit.multipliers + 1.0).min() < 1e-3, orbit.multipliers


def test_period_doubling_direction_matches_frf_switching_direction(fig12_doublings):
    from clearance_hbm.frf import doubling_direction
    model, pds = fig12_doublings
    system = PeriodDoublingSystem(model, SETTINGS, parameter="alpha")
    sp = pds[0]
    y = system.solve(system.start(sp.coefficients.ravel(), sp.omega)).y
    mine = system.critical_direction(y).ravel()
    theirs = doubling_direction(system.floquet(y), 1, SETTINGS.harmonics,
                                SETTINGS.samples).ravel()
    cos = abs(mine @ theirs) / (np.linalg.norm(mine) * np.linalg.norm(theirs))
    assert cos > 0.999, cos


def test_odd_null_direction_is_the_doubling_systems_critical_direction(fig12_doublings):
    """frf's direction where Hill's set cannot be trusted: the smallest singular vector of the
    odd block of the doubled residual's Jacobian at the embedded doubling, against the
    bordered doubling system's own null vector at its solved point."""
    from clearance_hbm.frf import odd_null_direction
    model, pds = fig12_doublings
    system = PeriodDoublingSystem(model, SETTINGS, parameter="alpha")
    y = system.solve(system.start(pds[0].coefficients.ravel(), pds[0].omega)).y
    mine = system.critical_direction(y).ravel()
    doubled = HBSettings(24, 512, 2)
    hb = build_residual(model, doubled)
    a = embed(y[:-2].reshape(1, -1)).ravel()
    p = hb.parameter_vector(model)
    p[hb.parameter_names.index("alpha")] = y[-1]  # the doubling system's solved alpha
    J = hb.RJ(a, y[-2], p)[1].full()
    theirs = odd_null_direction(J, 1, 24).ravel()
    cos = abs(mine @ theirs) / (np.linalg.norm(mine) * np.linalg.norm(theirs))
    assert cos > 0.9999, cos


def test_doubling_direction_does_not_depend_on_which_conjugate_hill_selected(fig12_doublings):
    """The selection takes the doubling's exponent at +nu/2 or its conjugate at -nu/2 (equally
    centred, ordered by LAPACK's last digits); either gives the doubled Jacobian's odd null
    vector (PeriodDoublingSystem.critical_direction, its own equations)."""
    from dataclasses import replace

    from clearance_hbm.frf import doubling_direction
    model, pds = fig12_doublings
    system = PeriodDoublingSystem(model, SETTINGS, parameter="alpha")
    y = system.solve(system.start(pds[0].coefficients.ravel(), pds[0].omega)).y
    mine = system.critical_direction(y).ravel()
    fl = system.floquet(y)
    conjugate = replace(fl, exponents=fl.exponents.conj(), multipliers=fl.multipliers.conj(),
                        vectors=fl.vectors.conj(), eigenvalues=fl.eigenvalues.conj())
    for f in (fl, conjugate):
        theirs = doubling_direction(f, 1, SETTINGS.harmonics, SETTINGS.samples).ravel()
        cos = abs(mine @ theirs) / (np.linalg.norm(mine) * np.linalg.norm(theirs))
        assert cos > 0.999, cos


# -- Neimark-Sacker (multi-DOF) --------------------------------------------------------------------
NS_RANGE = (0.80, 0.84)  # Omega: two Neimark-Sacker points on the clutch-and-gear chain


@pytest.fixture(scope="module")
def chain_ns():
    model = _chain()
    wr = model.reference_frequency()
    response = frequency_response(model, NS_RANGE[0] * wr, NS_RANGE[1] * wr, SETTINGS,
                                  FRFOptions(branch_switching=False))
    points = [sp for sp in response.special_points if sp.kind == "neimark_sacker"]
    assert len(points) == 2
    return model, points


def test_hill_pencil_matrices_match_residual_hill():
    """Delta1, Delta2 written out for the pencil against HarmonicBalance.hill's symbolic
    linearisation (and Delta0 = dR/da)."""
    model = _chain()
    hb = build_residual(model, SETTINGS)
    a = synthetic_coefficients(model.ndof, SETTINGS.harmonics, np.random.default_rng(13), 0.3)
    p = hb.parameter_vector(model)
    pencil = hill_pencil_functions(model, SETTINGS, np.zeros(p.size))["hill"]
    mine = [x.full() for x in pencil(a, 0.83, p)]
    ref = [x.full() for x in hb.hill(a, 0.83, p)]
    for m_, r_ in zip(mine, ref):
        assert np.abs(m_ - r_).max() <= 1e-13 * np.abs(r_).max()


def test_neimark_sacker_rejects_one_dof():
    from formulation.errors import InputError
    with pytest.raises(InputError):
        NeimarkSackerSystem(cases.get_case("fig14"), SETTINGS, parameter="alpha")


def test_neimark_sacker_jacobian_matches_finite_differences(chain_ns):
    model, points = chain_ns
    system = NeimarkSackerSystem(model, SETTINGS, parameter="clutch_damping.c")
    sp = points[0]
    y0 = system.start(sp.coefficients.ravel(), sp.omega)
    rng = np.random.default_rng(14)
    y = y0 + 1e-3 * system.scale(y0) * rng.standard_normal(y0.size)
    J = _fd_check(system, y)
    assert np.abs(J[-2:, -1]).max() > 0 and np.abs(J[-2:, -2]).max() > 0  # theta, mu columns


def test_neimark_sacker_solve_from_perturbed_start(chain_ns):
    """From a start a little off each located Neimark-Sacker point (w, theta and the
    coefficients perturbed), Newton at fixed mu returns to it; there Hill's pair is on the unit
    circle at the angle theta T, and shooting's monodromy matrix has a complex pair within 1e-3
    of the unit circle."""
    model, points = chain_ns
    system = NeimarkSackerSystem(model, SETTINGS, parameter="clutch_damping.c")
    rng = np.random.default_rng(15)
    for sp in points:
        y0 = system.start(sp.coefficients.ravel(), sp.omega)
        start = y0 + 1e-3 * system.scale(y0) * rng.standard_normal(y0.size)
        start[-2] = y0[-2]  # mu fixed at the model's value
        res = system.solve(start)
        assert res.converged, res
        y = res.y
        w, theta = y[-3], y[-1]
        assert abs(w - sp.omega) < 1e-6, (w, sp.omega)
        assert abs(theta - y0[-1]) < 1e-6 * model.reference_frequency()
        crit = system.critical(y)
        period = 2.0 * np.pi / w
        assert abs(abs(crit.multiplier) - 1.0) < 1e-8, crit.multiplier
        # the pair is exp(+-i theta T)
        on_circle = np.exp(1j * theta * period)
        assert min(abs(crit.multiplier - on_circle),
                   abs(crit.multiplier - on_circle.conjugate())) < 1e-8, crit.multiplier
        sol = HBMSolution(model, SETTINGS, w, y[:-3].reshape(model.ndof, -1), True, 0, 0.0)
        orbit = shoot(model, w, sol.state(0.0), 1, 0.0)
        assert orbit.converged, orbit.message
        pair = orbit.multipliers[np.abs(orbit.multipliers.imag) > 1e-6]
        assert pair.size >= 2
        assert np.abs(np.abs(pair) - 1.0).min() < 1e-3, orbit.multipliers


def test_neimark_sacker_at_another_damping_matches_independent_run(chain_ns):
    """mu = the clutch damper's c, 0.06 -> 0.063: Newton on the Neimark-Sacker system at the
    new mu from each located point lands on the points an independent frequency response at
    c = 0.063 locates."""
    model, points = chain_ns
    wr = model.reference_frequency()
    other = frequency_response(model.with_parameters(**{"clutch_damping.c": 0.063}),
                               NS_RANGE[0] * wr, NS_RANGE[1] * wr, SETTINGS,
                               FRFOptions(branch_switching=False))
    located = np.array([sp.omega for sp in other.special_points
                        if sp.kind == "neimark_sacker"])
    assert located.size == 2
    system = NeimarkSackerSystem(model, SETTINGS, parameter="clutch_damping.c")
    found = []
    for sp in points:
        y0 = system.start(sp.coefficients.ravel(), sp.omega)
        y0[-2] = 0.063
        res = system.solve(y0)
        assert res.converged, res
        found.append(res.y[-3])
        assert np.abs(located - res.y[-3]).min() < 1e-6, (res.y[-3], located)
    assert abs(found[0] - found[1]) > 1e-3
