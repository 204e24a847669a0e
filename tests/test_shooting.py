"""Shooting with the exact monodromy matrix, against truths obtained otherwise: the closed-form
linear response and its Floquet multipliers, central differences of the period map, Liouville's
formula for det(Phi), the matrix exponential of a chain that stays in one stage, the
finite-difference multipliers of :func:`simulate`, and the harmonic-balance orbits of Fig. 12
at Omega = 1.4, the unstable period-1 one included."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.linalg import expm

from clearance_hbm.point import solve_point
from formulation import cases
from formulation.clearance import Clearance
from formulation.equations import numeric_equations
from formulation.errors import InputError
from formulation.model_io import load_model
from formulation.models import SdofModel
from formulation.residual import HBSettings
from simulation import (ShootingOptions, ShootingResult, SimulationOptions, integrate, monodromy,
                        shoot, simulate)
from simulation.timedomain import _System

EXAMPLES = "clearance_hbm/examples/"


def central_jacobian(model, omega: float, y: np.ndarray, q: int = 1, rel: float = 1e-5
                     ) -> np.ndarray:
    """d y(q T) / d y(0) by central differences of the event-located integration, with steps
    of ``rel`` times the state's natural scale (transition size, times w for velocities)."""
    T = q * 2 * math.pi / omega
    h = rel * _System(model, omega, SimulationOptions()).scale
    P = lambda z: integrate(model, omega, z, 0.0, T).state
    return np.column_stack([(P(y + h[i] * e) - P(y - h[i] * e)) / (2 * h[i])
                            for i, e in enumerate(np.eye(y.size))])


def liouville(model, omega: float, q: int = 1) -> float:
    """det Phi = exp(trace(A) q T), trace A = -trace(M^-1 C): the stiffness, hence the
    clearance and its stage, does not enter."""
    eq = numeric_equations(model)
    return math.exp(-np.trace(np.linalg.solve(eq.M, eq.C)) * q * 2 * math.pi / omega)


def same_spectrum(a: np.ndarray, b: np.ndarray, atol: float) -> None:
    np.testing.assert_allclose(np.sort_complex(a), np.sort_complex(b), rtol=0, atol=atol)


# -- linear system (alpha = 1): closed form ------------------------------------------------------

def test_linear_orbit_and_multipliers_match_closed_form():
    I, K, zeta, Fm, Fp, w = 0.5, 2.0, 0.05, 0.1, 0.3, 1.7
    model = SdofModel.normalised(zeta=zeta, alpha=1.0, b=0.05, Fm=Fm, Fp=Fp, K=K, I=I)
    C, Tm, Tp = model.C, Fm * I, Fp * I
    # I d'' + C d' + K d = Tm + Tp sin(w t): d = Tm/K + amp sin(w t - phase)
    amp = Tp / math.hypot(K - I * w * w, C * w)
    phase = math.atan2(C * w, K - I * w * w)
    exact = np.array([Tm / K - amp * math.sin(phase), amp * w * math.cos(phase)])
    r = shoot(model, w, np.array([0.3, -0.2]))  # far off the orbit
    assert r.converged and r.iterations <= 2  # the map is affine: one step, bar rounding
    np.testing.assert_allclose(r.state0, exact, atol=1e-9)
    assert r.summary.max == pytest.approx(Tm / K + amp, abs=1e-9)
    assert r.summary.min == pytest.approx(Tm / K - amp, abs=1e-9)
    np.testing.assert_allclose(r.output, Tm / K + amp * np.sin(w * r.t - phase), atol=1e-9)
    # Floquet multipliers exp(lambda T), lambda the roots of I s^2 + C s + K
    lam = np.roots([I, C, K])
    same_spectrum(r.multipliers, np.exp(lam * 2 * math.pi / w), atol=1e-9)
    assert r.stable and np.all(np.diff(np.abs(r.multipliers)) <= 0)


# -- the monodromy matrix ------------------------------------------------------------------------

def test_variational_monodromy_matches_central_differences_across_transitions():
    model, w = cases.fig14(), 0.6
    y = solve_point(model, w).state(0.0)
    run = integrate(model, w, y, 0.0, 2 * math.pi / w)
    assert run.n_events >= 2  # the orbit enters the second stage and leaves it
    end, Phi = monodromy(model, w, y)
    np.testing.assert_allclose(end, run.state, rtol=0, atol=1e-13)
    J = central_jacobian(model, w, y)
    assert np.abs(Phi - J).max() <= 1e-6 * np.abs(Phi).max()
    assert np.linalg.det(Phi) == pytest.approx(liouville(model, w), rel=1e-9)


def test_smoothed_law_slope_and_monodromy():
    law = Clearance.symmetric(0.25, 0.1745, sharpness=200.0)
    d = np.linspace(-0.4, 0.4, 41)
    h = 1e-6
    np.testing.assert_allclose(law.slope(d), (law.force(d + h) - law.force(d - h)) / (2 * h),
                               rtol=0, atol=1e-7)
    model = SdofModel.normalised(zeta=0.025, alpha=0.25, b=0.1745, Fm=0.05, Fp=0.01,
                                 sharpness=200.0)
    w = 0.6
    r = shoot(model, w, solve_point(model, w).state(0.0))
    assert r.converged and r.regime.regime == "single_sided"
    J = central_jacobian(model, w, r.state0)
    assert np.abs(r.monodromy - J).max() <= 1e-6 * np.abs(r.monodromy).max()
    assert np.linalg.det(r.monodromy) == pytest.approx(liouville(model, w), rel=1e-9)
    # and the orbit is close to that of the exact law (cf. test_simulation)
    exact = shoot(cases.fig14(), w, r.state0)
    assert 1e-9 < abs(r.summary.max - exact.summary.max) < 1e-4


# -- Fig. 12 at Omega = 1.4: the unstable period-1 orbit and the stable period-2 one -------------

def test_unstable_period_one_orbit_from_harmonic_balance():
    model, w = cases.fig12(), 1.4
    hbm = solve_point(model, w)
    assert hbm.converged and hbm.q == 1
    r = shoot(model, w, hbm.state(0.0))
    assert r.converged and r.iterations <= 4
    assert not r.stable and r.max_multiplier > 1.5
    assert r.multipliers[0].real < -1.0  # a flip: the period-2 orbit is born there
    assert np.linalg.det(r.monodromy) == pytest.approx(liouville(model, w), rel=1e-9)
    s = hbm.summary()
    assert (r.summary.max, r.summary.min) == pytest.approx((s.max, s.min), abs=1e-4)
    assert r.summary.mean == pytest.approx(s.mean, abs=1e-4)
    assert r.regime == hbm.regime()
    assert "unstable" in r.message
    # simulation from rest does not stay there: it goes to period 2 (test_simulation)


def test_stable_period_two_orbit_from_harmonic_balance():
    model, w = cases.fig12(), 1.4
    hbm = solve_point(model, w, HBSettings(subharmonic=2))
    assert hbm.converged and hbm.subharmonic_content() > 0.1
    r = shoot(model, w, hbm.state(0.0), q=2)
    assert r.converged and r.stable and r.t.size == 2 * 2048
    assert "repeats after" not in r.message
    s = hbm.summary()
    assert (r.summary.max, r.summary.min) == pytest.approx((s.max, s.min), abs=1e-4)
    # the orbit simulate reaches from rest (test_simulation, to 1e-8)
    assert (r.summary.mean, r.summary.max, r.summary.min) == pytest.approx(
        (0.786655168, 1.402692841, 0.444691473), abs=1e-8)
    assert np.linalg.det(r.monodromy) == pytest.approx(liouville(model, w, 2), rel=1e-9)
    # its phase matches harmonic balance (same time origin): the coefficients agree
    np.testing.assert_allclose(r.coefficients(12), hbm.output_coefficients, atol=2e-4)


def test_period_one_orbit_shot_as_period_two_says_so():
    model, w = cases.fig12(), 1.4
    one = shoot(model, w, np.array([1.0, 0.0]))  # also converges from a rough start
    two = shoot(model, w, one.state0, q=2)
    assert one.converged and two.converged and two.iterations == 0
    assert "repeats after 1 T" in two.message
    same_spectrum(two.multipliers, one.multipliers ** 2, atol=1e-9)


# -- multi-dof chains ----------------------------------------------------------------------------

def test_chain_multipliers_match_simulation():
    model = load_model(EXAMPLES + "clutch_and_gear.toml")
    w = 0.6 * model.reference_frequency()
    r = shoot(model, w, solve_point(model, w).state(0.0))
    assert r.converged and r.monodromy.shape == (4, 4)
    regimes = {c.name: c for c in numeric_equations(model).couplings}
    assert set(regimes) == {"clutch", "backlash"}
    # both clearances cross a transition on this orbit
    for cp in regimes.values():
        u = r.x.T @ cp.selector
        assert u.max() > cp.b_plus or u.min() < -cp.b_minus
    sim = simulate(model, w)
    assert sim.period == 1
    same_spectrum(r.multipliers, sim.multipliers, atol=1e-5)
    assert (r.summary.max, r.summary.min) == pytest.approx(
        (sim.summary.max, sim.summary.min), abs=1e-9)
    assert np.linalg.det(r.monodromy) == pytest.approx(liouville(model, w), rel=1e-9)


def test_clutch_rig_monodromy_is_the_first_stage_exponential():
    # At the rig's 15 Hz the clutch stays in its first stage (|d| < b): the system is linear
    # there, and Phi must be exp(A T) of that stage, stiff spline mode (multipliers ~3e-5) and all.
    model, w = cases.clutch_rig(), cases.CLUTCH_RIG_OMEGA
    r = shoot(model, w, solve_point(model, w).state(0.0))
    assert r.converged and r.stable and r.regime.regime == "no_impact"
    A, _ = _System(model, w, SimulationOptions()).linear_part((0,))
    np.testing.assert_allclose(r.monodromy, expm(A * 2 * math.pi / w), rtol=0,
                               atol=1e-9 * np.abs(r.monodromy).max())


# -- results, reporting and input checking -------------------------------------------------------

def test_non_convergence_is_reported_not_raised():
    model, w = cases.fig12(), 1.4
    r = shoot(model, w, np.array([0.9, -0.2]), options=ShootingOptions(max_iter=0))
    assert not r.converged and r.iterations == 0 and r.mismatch > 1e-3
    assert "did not converge" in r.message
    assert r.monodromy.shape == (2, 2) and r.t.size == 2048


def test_result_as_dict_is_json_ready():
    model = load_model(EXAMPLES + "clutch_and_gear.toml")
    w = 1.2 * model.reference_frequency()
    r = shoot(model, w, solve_point(model, w).state(0.0),
              options=ShootingOptions(record_samples=64))
    assert isinstance(r, ShootingResult) and r.t.size == 64
    d = json.loads(json.dumps(r.as_dict()))
    assert {"omega", "q", "t0", "state0", "converged", "iterations", "mismatch", "message",
            "multipliers", "max_multiplier", "stable", "mean", "max", "min", "rms", "p2p",
            "regime", "mean_stage", "dof_summaries"} == set(d)
    assert len(d["multipliers"]) == 4 and len(d["state0"]) == 4 and d["converged"]


@pytest.mark.parametrize("kwargs", [
    dict(tol=0.0), dict(tol=1.0), dict(tol=float("nan")), dict(max_iter=-1),
    dict(max_iter=2.5), dict(record_samples=4), dict(simulation="DOP853"),
])
def test_bad_options_raise(kwargs):
    with pytest.raises(InputError):
        ShootingOptions(**kwargs)


@pytest.mark.parametrize("args, match", [
    ((0.0, np.zeros(2)), "omega"), ((-1.0, np.zeros(2)), "omega"),
    ((0.6, np.zeros(3)), "state"), ((0.6, np.array([0.0, np.nan])), "state"),
    ((0.6, None), "state0"), ((0.6, np.zeros(2), 0), "q"), ((0.6, np.zeros(2), 1.5), "q"),
    ((0.6, np.zeros(2), 1, float("inf")), "t0"),
])
def test_bad_arguments_raise(args, match):
    model = cases.fig14()
    with pytest.raises(InputError, match=match):
        shoot(model, *args)
    with pytest.raises(InputError, match=match):
        monodromy(model, *args)


def test_bad_options_argument_raises():
    with pytest.raises(InputError, match="ShootingOptions"):
        shoot(cases.fig14(), 0.6, np.zeros(2), options=SimulationOptions())
