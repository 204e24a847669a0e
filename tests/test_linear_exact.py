"""alpha = 1 makes f_s(d) = d: the harmonic balance must give the closed-form linear response."""

import numpy as np
from hypothesis import given, settings, strategies as st

from clearance_hbm.point import solve_point
from formulation import Clearance, Excitation, Harmonic, HBSettings, SdofModel, TwoDofModel

pos = st.floats(0.2, 5.0)


def linear_sdof(I, C, K, Tm, harmonics, omega):
    """Exact steady state of I d'' + C d' + K d = Tm + sum T sin(j w t + phi), as coefficients."""
    H = 12
    c = np.zeros(2 * H + 1)
    c[0] = Tm / K
    for h in harmonics:
        w = h.order * omega
        # T sin(wt + phi) = Im[T e^{i phi} e^{i w t}]  ->  X = T e^{i phi} / (K - I w^2 + i C w)
        X = h.amplitude * np.exp(1j * h.phase) / (K - I * w**2 + 1j * C * w)
        c[2 * h.order - 1] = X.imag  # Im[X e^{iwt}] = Im X cos + Re X sin
        c[2 * h.order] = X.real
    return c


@settings(max_examples=25, deadline=None)
@given(I=pos, K=pos, zeta=st.floats(0.005, 0.3), b=st.floats(0.01, 2.0), Tm=st.floats(-2, 2),
       Tp=st.floats(0.01, 2.0), phase=st.floats(-3.0, 3.0), T3=st.floats(0.0, 0.5),
       Omega=st.floats(0.1, 3.0))
def test_alpha_one_is_exactly_linear(I, K, zeta, b, Tm, Tp, phase, T3, Omega):
    C = 2 * zeta * np.sqrt(K * I)
    harmonics = (Harmonic(Tp, 1, phase), Harmonic(T3, 3, 0.3))
    model = SdofModel(I, C, K, Clearance.symmetric(1.0, b), Excitation(Tm, harmonics))
    omega = Omega * np.sqrt(K / I)
    sol = solve_point(model, omega, HBSettings(12, 256))
    assert sol.converged
    exact = linear_sdof(I, C, K, Tm, harmonics, omega)
    scale = max(1.0, np.max(np.abs(exact)))
    assert np.max(np.abs(sol.output_coefficients - exact)) < 1e-10 * scale


def test_alpha_one_subharmonic_setting_returns_period_one_motion():
    model = SdofModel(1.0, 0.05, 1.0, Clearance.symmetric(1.0, 0.3), Excitation.single(0.1, 0.2))
    sol = solve_point(model, 1.4, HBSettings(12, 256, subharmonic=2))
    assert sol.converged
    exact = linear_sdof(1.0, 0.05, 1.0, 0.1, model.excitation.harmonics, 1.4)
    # with q = 2 harmonic k of the base w/2 is harmonic k/2 of w
    assert np.max(np.abs(sol.output_coefficients[1::4])) < 1e-12
    assert np.max(np.abs(sol.output_coefficients[2::4])) < 1e-12
    assert abs(sol.output_coefficients[0] - exact[0]) < 1e-12
    assert abs(sol.output_coefficients[3] - exact[1]) < 1e-12
    assert abs(sol.output_coefficients[4] - exact[2]) < 1e-12
    assert "period-1" in sol.message


@settings(max_examples=10, deadline=None)
@given(I1=pos, I2=pos, Omega=st.floats(0.2, 3.0))
def test_alpha_one_semidefinite_chain_matches_closed_form(I1, I2, Omega):
    C, K, Tm, Tp = 0.1, 2.0, 0.3, 0.5
    two = TwoDofModel(I1, I2, C, K, Clearance.symmetric(1.0, 0.1), Excitation.single(Tm, Tp))
    I = I1 * I2 / (I1 + I2)
    omega = Omega * np.sqrt(K / I)
    sol = solve_point(two.to_chain(), omega)
    assert sol.converged
    # Eq. (5): relative motion driven by F_m = T_m / I (with T_D = T_m) and F_p = T_p / I1
    exact = linear_sdof(I, C, K, Tm, (Harmonic(I * Tp / I1, 1),), omega)
    assert np.max(np.abs(sol.output_coefficients - exact)) < 1e-10 * max(1, np.abs(exact).max())
