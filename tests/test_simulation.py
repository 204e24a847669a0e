"""The time-domain simulation against truths obtained otherwise: closed-form linear and
free piecewise-linear responses, an event-free reference integration, the exact 2-dof -> sdof
reduction, and the paper's period-2 sub-harmonic at Omega = 1.4 (Fig. 10(b), Fig. 12)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.integrate import solve_ivp

from formulation.chain import ClearanceSpring, Damper, Spring, Torque, TorsionalChain
from formulation.clearance import Clearance
from formulation.equations import numeric_equations
from formulation.errors import InputError
from formulation.excitation import Excitation
from formulation.models import SdofModel, TwoDofModel
from simulation import SimulationOptions, integrate, simulate

FIG14 = dict(zeta=0.025, alpha=0.25, b=0.1745, Fm=0.05, Fp=0.01)
SUBHARMONIC = dict(zeta=0.015, alpha=0.25, b=1.0, Fm=0.25, Fp=0.25)  # Fig. 12, Omega = 1.4


# -- linear system (alpha = 1): f_s(d) = d ------------------------------------------------------

def test_linear_response_matches_closed_form():
    I, K, zeta, Fm, Fp, w = 0.5, 2.0, 0.05, 0.1, 0.3, 1.7
    model = SdofModel.normalised(zeta=zeta, alpha=1.0, b=0.05, Fm=Fm, Fp=Fp, K=K, I=I)
    r = simulate(model, w)
    Tm, Tp, C = Fm * I, Fp * I, model.C
    amp = Tp / math.hypot(K - I * w * w, C * w)
    phase = math.atan2(C * w, K - I * w * w)
    assert r.converged and r.period == 1
    assert r.n_events > 0  # crosses +-b, where alpha = 1 must make no difference
    s = r.summary
    assert s.mean == pytest.approx(Tm / K, abs=1e-9)
    assert s.max == pytest.approx(Tm / K + amp, abs=1e-9)
    assert s.min == pytest.approx(Tm / K - amp, abs=1e-9)
    assert s.rms == pytest.approx(amp / math.sqrt(2.0), abs=1e-9)
    # phase: state0 sits a whole number of periods after t0 = 0
    x = Tm / K + amp * np.sin(w * r.t - phase)
    np.testing.assert_allclose(r.output, x, atol=1e-9)
    assert r.t0 == pytest.approx(r.periods_run * 2 * math.pi / w)
    # Floquet multipliers exp(lambda T) of the linear system
    lam = np.roots([I, C, K])
    expected = np.sort_complex(np.exp(lam * 2 * math.pi / w))
    np.testing.assert_allclose(np.sort_complex(r.multipliers), expected, atol=1e-6)


# -- free vibration of the piecewise-linear oscillator (C = 0) ----------------------------------

def free_vibration(alpha: float, bp: float, bm: float, v0: float) -> dict[str, float]:
    """Closed-form period and extremes for I = K = 1, starting at d = 0 with velocity v0."""
    wa = math.sqrt(alpha)
    if alpha == 0:  # free flight across the clearance
        inner = (bp + bm) / v0
    else:  # d = (v0 / wa) sin(wa t) inside
        inner = (math.asin(bp * wa / v0) + math.asin(bm * wa / v0)) / wa
    out = {}
    for side, b in (("max", bp), ("min", bm)):
        vb2 = v0 * v0 - alpha * b * b  # velocity at the transition
        A = math.hypot(alpha * b, math.sqrt(vb2))  # second-stage amplitude about (1 - alpha) b
        out[side] = ((1 - alpha) * b + A, 2 * math.acos(alpha * b / A))
    period = 2 * inner + out["max"][1] + out["min"][1]
    return {"period": period, "max": out["max"][0], "min": -out["min"][0]}


def potential(d: np.ndarray, alpha: float, bp: float, bm: float) -> np.ndarray:
    """V(d) = integral of f_s, piecewise quadratic."""
    d = np.asarray(d, dtype=float)
    cp, cm = (1 - alpha) * bp, -(1 - alpha) * bm
    return np.where(d > bp, alpha * bp**2 / 2 + ((d - cp) ** 2 - (bp - cp) ** 2) / 2,
                    np.where(d < -bm, alpha * bm**2 / 2 + ((d - cm) ** 2 - (-bm - cm) ** 2) / 2,
                             alpha * d**2 / 2))


@settings(max_examples=12, deadline=None)
@given(alpha=st.sampled_from([0.0, 0.1, 0.25, 0.6]),
       bp=st.floats(0.05, 1.0), ratio=st.floats(0.4, 2.5), reach=st.floats(1.1, 4.0))
def test_free_vibration_events_energy_period_and_extremes(alpha, bp, ratio, reach):
    bm = bp * ratio
    v0 = reach * max(bp, bm) * max(math.sqrt(alpha), 0.3)  # reaches both transitions
    model = SdofModel(1.0, 0.0, 1.0, Clearance(alpha, bp, bm), Excitation(0.0))
    exact = free_vibration(alpha, bp, bm, v0)
    cycles = 10
    run = integrate(model, 1.0, np.array([0.0, v0]), 0.0, cycles * exact["period"],
                    SimulationOptions(rtol=1e-12), dense=True, watch=np.ones((1, 1)))
    # every transition is located on the boundary it crosses
    for _, _, _stage, y in run.transitions:
        edge = bp if y[0] > 0 else -bm
        assert abs(y[0] - edge) <= 1e-12 * max(bp, bm)
    assert 4 * cycles - 1 <= run.n_events <= 4 * cycles
    # the two-stage energy is conserved through all the impacts
    energy = lambda y: 0.5 * y[1] ** 2 + potential(y[0], alpha, bp, bm)
    E0 = 0.5 * v0 * v0
    ts = np.linspace(0.0, cycles * exact["period"], 4001)
    assert np.abs(energy(run.trajectory(ts)) - E0).max() <= 3e-10 * E0
    # the period, from successive entries into the upper second stage
    entries = np.array([t for t, _, stage, _ in run.transitions if stage == 1])
    np.testing.assert_allclose(np.diff(entries), exact["period"], rtol=3e-10)
    _, peaks = run.stationary[0]
    np.testing.assert_allclose(peaks[peaks > 0], exact["max"], rtol=3e-10)
    np.testing.assert_allclose(peaks[peaks < 0], exact["min"], rtol=3e-10)


def test_grazing_excursions_within_one_step_are_located():
    # An excursion 1e-6 b deep lasts a few ms, far less than one DOP853 step of the first-stage
    # harmonic motion, so the step-end sign test alone would miss most of them.
    alpha, b = 0.25, 1.0
    v0 = math.sqrt(alpha) * b * (1 + 1e-6)
    model = SdofModel(1.0, 0.0, 1.0, Clearance.symmetric(alpha, b), Excitation(0.0))
    exact = free_vibration(alpha, b, b, v0)
    run = integrate(model, 1.0, np.array([0.0, v0]), 0.0, 10 * exact["period"],
                    watch=np.ones((1, 1)))
    assert run.n_events == 40
    _, peaks = run.stationary[0]
    np.testing.assert_allclose(peaks[peaks > 0], exact["max"], atol=1e-9)
    np.testing.assert_allclose(peaks[peaks < 0], exact["min"], atol=1e-9)


def test_start_exactly_on_a_transition_at_rest():
    # d = b, v = 0 and zero acceleration at t = 0 (F_m = alpha b, sin 0 = 0): a double grazing
    # point where only the event's own crossing can decide the stage.
    model = SdofModel.normalised(**SUBHARMONIC)
    run = integrate(model, 1.4, np.array([1.0, 0.0]), 0.0, 5.0)
    assert np.all(np.isfinite(run.state)) and run.n_events >= 1


# -- multi-dof chains ---------------------------------------------------------------------------

def three_inertia_chain() -> TorsionalChain:
    return TorsionalChain(
        inertias=(1.0, 0.5, 2.0),
        connections=(ClearanceSpring(0, 1, 1.0, Clearance(0.2, 0.1, 0.15)),
                     ClearanceSpring(1, 2, 3.0, Clearance.symmetric(0.1, 0.05)),
                     Spring(2, None, 0.5), Damper(0, 1, 0.03), Damper(1, 2, 0.05),
                     Damper(2, None, 0.02)),
        torques=(Torque(0, Excitation.single(0.05, 0.1)),))


def test_event_located_chain_matches_event_free_reference():
    chain, w = three_inertia_chain(), 0.7
    eq = numeric_equations(chain)
    n = eq.ndof
    Minv = np.linalg.inv(eq.M)

    def plain(t, y):  # the exact law evaluated as it stands, kinks left to step-size control
        x, v = y[:n], y[n:]
        return np.concatenate([v, Minv @ (eq.load(t, w) - eq.C @ v - eq.K @ x
                                          - eq.nonlinear_force(x))])

    y0 = np.zeros(2 * n)
    ref = solve_ivp(plain, (0.0, 40.0), y0, method="DOP853", rtol=1e-13, atol=1e-15)
    run = integrate(chain, w, y0, 0.0, 40.0)
    assert run.n_events > 20 and {c for _, c, _, _ in run.transitions} == {0, 1}
    np.testing.assert_allclose(run.state, ref.y[:, -1], atol=1e-8)
    for _, c, _, y in run.transitions:
        cp = eq.couplings[c]
        u = cp.selector @ y[:n]
        assert min(abs(u - cp.b_plus), abs(u + cp.b_minus)) <= 1e-12


def test_two_dof_model_matches_its_reduced_sdof_model():
    two = TwoDofModel(I1=1.5, I2=0.6, C=0.04, K=1.2, clearance=Clearance.symmetric(0.25, 0.1745),
                      excitation=Excitation.single(0.05, 0.02))
    sdof = two.reduce()
    w = 0.6 * sdof.reference_frequency()
    a, b = simulate(two.to_chain(), w), simulate(sdof, w)
    assert a.period == b.period == 1
    for key in ("mean", "max", "min", "rms"):
        assert a.as_dict()[key] == pytest.approx(b.as_dict()[key], abs=1e-9)
    assert a.regime == b.regime


# -- steady state and period detection ----------------------------------------------------------

def test_subharmonic_period_two_orbit():
    model = SdofModel.normalised(**SUBHARMONIC)
    w, T = 1.4, 2 * math.pi / 1.4
    r = simulate(model, w)
    assert r.converged and r.period == 2
    assert r.t.size == 2 * 2048 and r.t[-1] - r.t[0] == pytest.approx(2 * T * (1 - 1 / 4096))
    # a genuine period 2: back after 2 T, far from it after T
    one = integrate(model, w, r.state0, r.t0, r.t0 + T).state
    two = integrate(model, w, r.state0, r.t0, r.t0 + 2 * T).state
    np.testing.assert_allclose(two, r.state0, atol=1e-9)
    assert np.abs(one - r.state0).max() > 0.1
    assert np.abs(r.multipliers).max() < 1.0
    assert (r.summary.mean, r.summary.max, r.summary.min) == pytest.approx(
        (0.786655168, 1.402692841, 0.444691473), abs=1e-8)
    assert r.regime.regime == "single_sided" and r.regime.mean_stage == "first"
    # the other phase of the same orbit, reached from another start, has the same summary
    other = simulate(model, w, np.array([-1.0, -1.5]))
    assert other.period == 2 and abs(other.state0[0] - r.state0[0]) > 0.1
    assert other.summary.max == pytest.approx(r.summary.max, abs=1e-9)
    assert other.summary.min == pytest.approx(r.summary.min, abs=1e-9)


def test_transient_that_nearly_repeats_after_two_periods_is_not_a_period_two_orbit():
    # Fig. 15 parameters at Omega = 0.9 stay in one stage: a linear response of period 1, whose
    # free transient (frequency ~ w/2) makes |y_k - y_(k-2)| fall below tolerance before
    # |y_k - y_(k-1)| does.
    model = SdofModel.normalised(zeta=0.025, alpha=0.25, b=0.1745, Fm=0.0035, Fp=0.04)
    r = simulate(model, 0.9)
    assert r.period == 1 and r.regime.regime == "no_impact"
    wa = math.sqrt(0.25)  # first-stage linear system: mean F_m / alpha
    amp = 0.04 / math.hypot(wa**2 - 0.81, 0.05 * 0.9)
    assert (r.summary.mean, r.summary.max) == pytest.approx((0.014, 0.014 + amp), abs=1e-9)


def test_unstable_period_one_orbit_is_flagged():
    # At Omega = 1.4 the period-1 orbit exists but has lost stability by a flip (multiplier
    # below -1), which is why the sub-harmonic appears. Find it by Newton on the period map.
    model = SdofModel.normalised(**SUBHARMONIC)
    w = 1.4
    T = 2 * math.pi / w
    P = lambda z: integrate(model, w, z, 0.0, T).state
    z = np.array([1.0, 0.0])
    for _ in range(12):
        fz = P(z)
        J = np.column_stack([(P(z + 1e-7 * e) - fz) / 1e-7 for e in np.eye(2)])
        z = z - np.linalg.solve(J - np.eye(2), fz - z)
    r = simulate(model, w, z)
    assert r.period == 1 and "unstable" in r.message
    assert min(r.multipliers.real) < -1.5


def test_extremes_are_located_not_sampled():
    model = SdofModel.normalised(**FIG14)
    fine = simulate(model, 0.6)
    coarse = simulate(model, 0.6, options=SimulationOptions(record_samples=8))
    assert coarse.summary.max == pytest.approx(fine.summary.max, abs=1e-10)
    assert coarse.summary.min == pytest.approx(fine.summary.min, abs=1e-10)
    assert fine.regime.regime == "single_sided"


def test_smoothed_law_approaches_the_exact_one():
    exact = simulate(SdofModel.normalised(**FIG14), 0.6)
    smooth = simulate(SdofModel.normalised(**FIG14, sharpness=1000.0), 0.6)
    assert smooth.n_events == 0
    d = abs(smooth.summary.max - exact.summary.max)
    assert 1e-9 < d < 1e-4


def test_rk45_agrees_with_dop853():
    model = SdofModel.normalised(**FIG14)
    a = simulate(model, 0.6)
    b = simulate(model, 0.6, options=SimulationOptions(method="RK45"))
    for key in ("mean", "max", "min", "rms"):
        assert a.as_dict()[key] == pytest.approx(b.as_dict()[key], abs=1e-9)


def test_no_steady_state_reports_and_progress():
    calls = []
    options = SimulationOptions(max_periods=12, progress=lambda k, c: calls.append((k, c)))
    r = simulate(SdofModel.normalised(**FIG14), 0.6, options=options)
    assert not r.converged and r.period is None and r.periods_run == 12
    assert "no periodic steady state" in r.message
    assert [k for k, _ in calls] == [10, 12] and all(c > 1e-9 for _, c in calls)
    assert r.t.size == 8 * 2048  # max_period_multiple periods recorded
    d = json.loads(json.dumps(r.as_dict()))
    assert set(d) == {"omega", "period", "converged", "periods_run", "message", "mean", "max",
                      "min", "rms", "p2p", "regime", "mean_stage"}
    assert d["period"] is None and d["regime"] == "single_sided" and d["mean_stage"] == "first"


# -- input checking -----------------------------------------------------------------------------

@pytest.mark.parametrize("kwargs", [
    dict(method="RK23"), dict(rtol=0.0), dict(rtol=1e-16), dict(rtol=2.0), dict(atol=-1e-12),
    dict(atol=float("nan")), dict(max_periods=0), dict(max_periods=2.5),
    dict(max_period_multiple=0), dict(steady_tol=0.0), dict(steady_tol=1.0),
    dict(record_samples=4), dict(record_samples=True), dict(progress=3),
])
def test_bad_options_raise(kwargs):
    with pytest.raises(InputError):
        SimulationOptions(**kwargs)


def test_bad_arguments_raise():
    model = SdofModel.normalised(**FIG14)
    with pytest.raises(InputError, match="omega"):
        simulate(model, 0.0)
    with pytest.raises(InputError, match="initial state"):
        simulate(model, 0.6, np.zeros(3))
    with pytest.raises(InputError, match="t1"):
        integrate(model, 0.6, np.zeros(2), 1.0, 1.0)
    with pytest.raises(InputError, match="watch"):
        integrate(model, 0.6, np.zeros(2), 0.0, 1.0, watch=np.ones((1, 2)))


@pytest.mark.parametrize("Omega, period", [(1.24, 1), (1.25, 2)])
def test_period_next_to_a_period_doubling(Omega, period):
    """Case 2 (alpha 0.25) doubles at Omega ~ 1.2428 (multiplier -1): just below it the orbit
    is period 1 although the integration error, amplified by 1/|1 + mu|, makes the 1-period
    check of the polished state miss steady_tol at rtol 1e-9; just above it is period 2."""
    from formulation.cases import case2

    opts = SimulationOptions(rtol=1e-9, atol=1e-11, steady_tol=1e-8, record_samples=256)
    r = simulate(case2(0.25), Omega, options=opts)
    assert r.period == period
