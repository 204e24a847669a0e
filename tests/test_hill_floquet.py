"""Hill matrices (formulation/residual.py) and the Floquet selection (continuation/floquet.py)
against independent references: the analytic Kronecker forms of Delta1 and Delta2, finite
differences of the residual for Delta0, the closed-form exponents of the linear oscillator, and
the monodromy matrix of shooting (simulation/shooting.py) at nonlinear orbits."""

import math
import warnings

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from clearance_hbm.point import solve_point
from continuation.floquet import floquet
from formulation import fourier
from formulation.cases import case2, clutch_rig, fig12, fig14
from formulation.equations import numeric_equations
from formulation.models import SdofModel
from formulation.residual import HBSettings, build_residual
from simulation.shooting import shoot


def hb_for(model, H: int = 8, q: int = 1):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # N below 10 (2H+1) is fine for these structural checks
        return build_residual(model, HBSettings(H, 10 * (2 * H + 1), q))


def damping_trace(model) -> float:
    eq = numeric_equations(model)
    return float(np.trace(np.linalg.solve(eq.M, eq.C)))


# -- the Hill matrices --------------------------------------------------------------------------
@pytest.mark.parametrize("name, model, omega", [
    ("sdof", fig14(), 0.7),
    ("clutch-rig", clutch_rig(), 2 * math.pi * 15),
])
@pytest.mark.parametrize("q", [1, 2])
def test_hill_matrices_have_the_analytic_form(name, model, omega, q):
    H = 6
    hb = hb_for(model, H, q)
    p = hb.parameter_vector(model)
    eq = numeric_equations(model)
    assert model.ndof == eq.M.shape[0] and (name == "sdof") == (model.ndof == 1)
    rng = np.random.default_rng(7)
    scale = 0.3 if name == "sdof" else 0.02
    a = rng.normal(size=hb.nvar) * scale / (1 + np.arange(hb.nvar) % hb.settings.size)
    D0, D1, D2 = (np.array(m) for m in hb.hill(a, omega, p))
    L1, L2 = (np.array(m) for m in hb.hill_linear(omega, p))
    nu = omega / q
    Xi = fourier.derivative(H)
    eye = np.eye(fourier.size(H))
    D2_exact = np.kron(eq.M, eye)
    D1_exact = 2.0 * nu * np.kron(eq.M, Xi) + np.kron(eq.C, eye)
    for got in (D2, L2):
        np.testing.assert_allclose(got, D2_exact, rtol=0, atol=1e-12 * np.abs(D2_exact).max())
    for got in (D1, L1):
        np.testing.assert_allclose(got, D1_exact, rtol=0, atol=1e-12 * np.abs(D1_exact).max())
    # Delta0 is the residual's dR/da (the Newton Jacobian) ...
    _, Ja, _ = hb.RJ(a, omega, p)
    np.testing.assert_array_equal(D0, np.array(Ja))
    # ... which is the derivative of R: central differences, independently of CasADi's AD
    h = 1e-7 * scale
    fd = np.column_stack([
        (np.array(hb.R(a + h * e, omega, p)) - np.array(hb.R(a - h * e, omega, p))).ravel()
        / (2 * h) for e in np.eye(hb.nvar)])
    np.testing.assert_allclose(D0, fd, rtol=0, atol=1e-6 * np.abs(D0).max())


def spectrum_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Largest distance from a member of either set to the nearest member of the other,
    relative to the size of the members of ``b`` (multipliers can be as small as 1e-8 here)."""
    d = np.abs(np.subtract.outer(a, b)) / np.abs(b)[None, :]
    return float(max(d.min(axis=0).max(), d.min(axis=1).max()))


# -- linear oscillator: exact exponents ----------------------------------------------------------
def check_linear_multipliers(zeta, omega, H, b):
    """alpha = 1: I s^2 + C s + K = 0 gives the exponents; the Hill problem holds them exactly
    (each harmonic block is the same quadratic shifted by i k w), so the selection must return
    exp(lambda 2 pi / w) to rounding."""
    model = SdofModel.normalised(zeta, 1.0, b, 0.05, 0.02)
    hb = hb_for(model, H)
    p = hb.parameter_vector(model)
    a = np.zeros(hb.nvar)
    a[0], a[2] = 0.05, 0.3  # any state: the map is linear
    D0, D1, D2 = (np.array(m) for m in hb.hill(a, omega, p))
    fl = floquet(D0, D1, D2, 1, H, omega, damping_trace(model))
    lam = np.roots([model.I, model.C, model.K])
    expected = np.exp(lam * 2 * math.pi / omega)
    assert spectrum_distance(fl.multipliers, expected) < 1e-8
    assert fl.liouville_error < 1e-8
    assert fl.stable and fl.max_abs == pytest.approx(math.exp(-zeta * 2 * math.pi / omega),
                                                     rel=1e-8)


@settings(max_examples=20, deadline=None, derandomize=True)
@given(zeta=st.floats(0.005, 0.3), omega=st.floats(0.1, 3.0), H=st.sampled_from([4, 8, 12]),
       b=st.floats(0.05, 1.0))
def test_linear_multipliers_are_exact(zeta, omega, H, b):
    check_linear_multipliers(zeta, omega, H, b)


# found by hypothesis: a complex pair with arg(mu) near pi (Im lambda 0.99804, nu/2 = 1) was
# once snapped onto the real axis by the selection
@pytest.mark.parametrize("H", [4, 12])
def test_linear_multipliers_near_minus_one_stay_complex(H):
    check_linear_multipliers(0.0625, 2.0, H, 1.0)


# -- nonlinear orbits: Hill against the monodromy of shooting ------------------------------------
POINTS = {
    # name: (model, Omega, q, stable, character of the dominant multiplier)
    "fig14-0.6": (fig14(), 0.6, 1, True, "complex"),
    "fig14-0.3": (fig14(), 0.3, 1, False, "below -1"),
    "fig12-1.4-q1": (fig12(), 1.4, 1, False, "below -1"),
    "fig12-1.4-q2": (fig12(), 1.4, 2, True, "complex"),
    "case2-0.45": (case2(), 0.45, 1, False, "below -1"),
}


def hill_and_monodromy(name):
    model, omega, q, _, _ = POINTS[name]
    settings_ = HBSettings(12, 256, q)
    sol = solve_point(model, omega, settings_)
    assert sol.converged and not sol.note, sol.message
    hb = build_residual(model, settings_)
    p = hb.parameter_vector(model)
    D0, D1, D2 = (m.full() for m in hb.hill(sol.coefficients.ravel(), omega, p))
    fl = floquet(D0, D1, D2, model.ndof, 12, omega / q, damping_trace(model))
    sh = shoot(model, omega, sol.state(0.0), q)
    assert sh.converged, sh.message
    # the same orbit (not one shooting found elsewhere)
    s, r = sol.summary(), sh.summary
    assert max(abs(s.max - r.max), abs(s.min - r.min)) < 1e-3
    return fl, sh


_CACHE: dict = {}


def cached(name):
    if name not in _CACHE:
        _CACHE[name] = hill_and_monodromy(name)
    return _CACHE[name]


@pytest.mark.parametrize("name", sorted(POINTS))
def test_hill_multipliers_match_shooting(name):
    fl, sh = cached(name)
    _, _, _, stable, character = POINTS[name]
    hill = np.sort(np.abs(fl.multipliers))
    mono = np.sort(np.abs(sh.multipliers))
    np.testing.assert_allclose(hill, mono, rtol=1e-2)  # measured agreement 1e-5 .. 6e-4
    assert fl.stable == sh.stable == stable
    lead = fl.multipliers[0]
    if character == "complex":
        assert abs(lead.imag) > 0.1 and np.allclose(fl.multipliers[1], np.conj(lead))
        assert np.abs(sh.multipliers[0].imag) > 0.1
    else:
        assert abs(lead.imag) < 1e-9 and lead.real < -1.0
        assert abs(sh.multipliers[0].imag) < 1e-9 and sh.multipliers[0].real < -1.0


def test_liouville_error_is_truncation():
    """Liouville's product of the multipliers holds for the exact orbit; for the truncated Hill
    problem its error is truncation and falls with H (measured at fig12 1.4, q = 1, N = 16 (2H+1):
    6.3e-6 at H = 12, 1.2e-6 at H = 24, 7.4e-7 at H = 48)."""
    model = fig12()
    errors = []
    for H in (12, 24, 48):
        settings = HBSettings(H, 16 * (2 * H + 1))
        sol = solve_point(model, 1.4, settings)
        hb = build_residual(model, settings)
        p = hb.parameter_vector(model)
        D0, D1, D2 = (m.full() for m in hb.hill(sol.coefficients.ravel(), 1.4, p))
        errors.append(floquet(D0, D1, D2, 1, H, 1.4, model.C / model.I).liouville_error)
    assert errors[0] > errors[1] > errors[2] and errors[2] < errors[0] / 5, errors


def test_selection_never_takes_a_lone_complex_exponent():
    """The monodromy matrix is real, so its multipliers are real or come in conjugate pairs.
    With one slot left, a complex candidate (which needs two) is passed over for the next real
    one; the selection once filled the slot with half a pair on the 10-inertia chain."""
    from continuation.floquet import _select

    nu = 1.0
    lam = np.array([-0.1 + 0.0j, -0.2 + 0.3j, -0.2 - 0.3j, -0.05 + 0.0j, -0.3 + 0.7j])
    order = np.arange(lam.size)  # centring order as listed
    idx, exps = _select(lam, order, 2, nu, 1e-3)
    assert sorted(exps.real) == [-0.1, -0.05] and np.all(exps.imag == 0.0), exps
    idx, exps = _select(lam, order, 3, nu, 1e-3)
    assert sorted(np.round(exps, 12), key=lambda z: (z.real, z.imag)) == \
        [-0.2 - 0.3j, -0.2 + 0.3j, -0.1 + 0.0j]


def test_near_degenerate_real_multipliers_are_two_families():
    """Two distinct real exponents at nearly the same place (two negative real multipliers
    close together) are two families, not copies of one."""
    from continuation.floquet import _select

    nu = 1.0
    lam = np.array([0.0136 + 0.5j, 0.0136 - 0.5j, 0.0136005 + 0.5j, 0.0136005 - 0.5j])
    idx, exps = _select(lam, np.arange(4), 2, nu, 1e-3)
    assert len(set(np.round(exps.real, 8))) == 2, exps


def test_selected_multipliers_are_closed_under_conjugation():
    """The monodromy matrix is real: its multipliers come in conjugate pairs or are real. The
    selection takes a complex exponent with its conjugate, so a lone complex multiplier (which
    the selection once produced on multi-DOF chains) cannot appear."""
    from formulation.model_io import load_model

    model = load_model("clearance_hbm/examples/clutch_and_gear.toml")
    w_r = model.reference_frequency()
    settings = HBSettings(12, 256)
    hb = build_residual(model, settings)
    p = hb.parameter_vector(model)
    eq = numeric_equations(model)
    trace = float(np.trace(np.linalg.solve(eq.M, eq.C)))
    for Omega in (0.45, 0.62, 0.8):
        sol = solve_point(model, Omega * w_r, settings)
        assert sol.converged
        D0, D1, D2 = (m.full() for m in hb.hill(sol.coefficients.ravel(), Omega * w_r, p))
        fl = floquet(D0, D1, D2, model.ndof, 12, Omega * w_r, trace)
        mu = fl.multipliers
        assert mu.size == 2 * model.ndof
        for m in mu[np.abs(mu.imag) > 1e-12]:
            assert np.min(np.abs(mu - np.conj(m))) < 1e-12 * max(1.0, abs(m)), mu
