"""Post-processing of a harmonic-balance solution and the Fourier helpers."""

import numpy as np
from hypothesis import example, given, settings, strategies as st

from formulation import HBSettings, fourier
from formulation.cases import fig14
from formulation.solution import HBMSolution
from formulation.summary import ResponseSummary, classify
from formulation.clearance import Clearance

coef = st.lists(st.floats(-1, 1), min_size=9, max_size=9)


def make(c, omega=0.7, q=1):
    model = fig14()
    return HBMSolution(model, HBSettings(4, 128, q), omega, np.array([c]), True, 0, 0.0)


@settings(max_examples=40, deadline=None)
@given(c=coef)
# three nearly equal minima: the densest sample's own minimum was not the global one
@example(c=[0.0, 0.0, 0.0, 0.0, 6.103515625e-05, 1.0, 0.09375, 0.0, 6.103515625e-05])
def test_extremes_rms_and_mean_against_dense_sampling(c):
    sol = make(c)
    t, x = sol.time_series(points=200_000)
    hi, lo = sol.extremes()
    # refined extrema are at least as extreme as any dense sample and within sampling error
    assert hi >= x.max() - 1e-12 and lo <= x.min() + 1e-12
    assert hi - x.max() < 1e-6 and x.min() - lo < 1e-6
    s = sol.summary()
    assert abs(s.mean - x.mean()) < 1e-12
    assert abs(s.rms - np.sqrt(np.mean((x - x.mean()) ** 2))) < 1e-10
    assert abs(s.p2p - (hi - lo)) < 1e-15


def test_state_and_derivatives_in_physical_time():
    sol = make([0.1, 0.2, -0.3, 0.05, 0.01, 0, 0, 0, 0], omega=2.0, q=2)
    # nu = omega / q = 1: d(t) = 0.1 + 0.2 cos t - 0.3 sin t + 0.05 cos 2t + 0.01 sin 2t
    t = np.array([0.0, 0.4])
    assert np.allclose(sol.evaluate(t), 0.1 + 0.2 * np.cos(t) - 0.3 * np.sin(t)
                       + 0.05 * np.cos(2 * t) + 0.01 * np.sin(2 * t))
    assert np.allclose(sol.evaluate(t, 1), -0.2 * np.sin(t) - 0.3 * np.cos(t)
                       - 0.1 * np.sin(2 * t) + 0.02 * np.cos(2 * t))
    assert np.allclose(sol.state(0.0), [0.35, -0.28])
    assert np.isclose(sol.period, 2 * np.pi)


def test_harmonic_db_is_relative_to_excitation_harmonic():
    sol = make([0, 0.1, 0, 0.01, 0, 0, 0.001, 0, 0])
    assert np.allclose(sol.harmonic_db()[:3], [0.0, -20.0, -40.0])
    sub = make([0, 0.5, 0, 0.1, 0, 0, 0.01, 0, 0], q=2)
    assert np.allclose(sub.harmonic_db()[1:3], [0.0, -20.0])
    assert sub.subharmonic_content() > 0.9


def test_regimes_of_fig2():
    c = Clearance.symmetric(0.25, 0.2)
    assert classify(ResponseSummary(0.3, 0.35, 0.25, 0, 0), c).regime == "no_impact"
    r = classify(ResponseSummary(0.3, 0.4, 0.1, 0, 0), c)
    assert (r.regime, r.mean_stage) == ("single_sided", "second_positive")
    assert classify(ResponseSummary(0.05, 0.4, -0.3, 0, 0), c).regime == "double_sided"
    assert classify(ResponseSummary(0.0, 0.1, -0.1, 0, 0), c).mean_stage == "first"


@settings(max_examples=30, deadline=None)
@given(c=st.lists(st.floats(-1, 1), min_size=11, max_size=11), n=st.integers(11, 64))
def test_projection_inverts_evaluation(c, n):
    c = np.array(c)
    x = fourier.evaluate(c, fourier.sample_times(n))
    assert np.allclose(fourier.project(x, 5), c, atol=1e-12)


def test_derivative_matrix_matches_analytic_derivative():
    c = np.array([0.3, 0.1, -0.2, 0.4, 0.05])
    tau = np.linspace(0, 6, 7)
    d = fourier.evaluate(c, tau, 1)
    assert np.allclose(d, -0.1 * np.sin(tau) - 0.2 * np.cos(tau) - 0.8 * np.sin(2 * tau)
                       + 0.1 * np.cos(2 * tau))


def test_half_period_shift_is_a_time_shift():
    from clearance_hbm.point import _half_period_shift
    from formulation import build_residual

    for q in (1, 2, 3):
        sol = make([0.1, 0.2, -0.3, 0.05, 0.01, -0.02, 0.03, 0.004, -0.001], omega=1.3, q=q)
        hb = build_residual(sol.model, sol.settings)
        shifted = make(_half_period_shift(sol.coefficients.ravel(), hb), omega=1.3, q=q)
        t = np.linspace(0, 5, 11)
        assert np.allclose(shifted.evaluate(t), sol.evaluate(t + np.pi / 1.3), atol=1e-14)
