"""Response measures (formulation/measures.py) against independent computations.

Independent references: direct dense evaluation of the series (cos/sin sums written out here),
adaptive quadrature (scipy.integrate.quad) for rms, mean and harmonic amplitudes, central finite
differences for every gradient, K f_s(delta(t)) sampled with the numpy law for the torque, the
chain's numeric relative_basis() and its torques written out for absolute accelerations, and
HBMSolution.summary() (whose max/min are sampled at max(64(2H+1), 4096) points and then refined
by Newton on d', so they agree with the exact extremes to rounding when that refinement
converges).
"""

import dataclasses
import math

import casadi as ca
import numpy as np
import pytest
from hypothesis import assume, example, given, settings, strategies as st
from scipy.integrate import quad

from clearance_hbm.point import PointOptions, solve_point
from formulation import Clearance, HBSettings, InputError, SdofModel, cases, fourier
from formulation.chain import ClearanceSpring, Damper, Spring, Torque, TorsionalChain
from formulation.excitation import Excitation, Harmonic
from formulation.measures import MEASURES, parse_measure, series_max, series_maxima
from formulation.model_io import load_model
from formulation.solution import HBMSolution

EXAMPLES = "clearance_hbm/examples/"
DISPLACEMENT = ["rms", "p2p", "max", "min", "max_abs", "mean", "harmonic:1", "harmonic:2",
                "torque_p2p"]


def coefficients(H_min=1, H_max=6, bound=1.0):
    return st.integers(H_min, H_max).flatmap(
        lambda H: st.lists(st.floats(-bound, bound), min_size=2 * H + 1, max_size=2 * H + 1)
    ).map(np.array)


def direct(c, tau, order=0):
    """The series (or its tau-derivative) written out term by term: independent of fourier.py."""
    H = (len(c) - 1) // 2
    out = np.full_like(tau, c[0] if order == 0 else 0.0)
    for k in range(1, H + 1):
        ph = order * np.pi / 2
        out += k**order * (c[2 * k - 1] * np.cos(k * tau + ph) + c[2 * k] * np.sin(k * tau + ph))
    return out


def dense(c, tol=1e-9, minimum=200_000):
    """Samples fine enough that the largest sample is within tol of the true max: a maximum lies
    within h/2 of a sample and |x''| <= sum k^2 |X_k| = M, so the gap is <= M h^2 / 8."""
    H = (len(c) - 1) // 2
    M = float(np.sum(np.arange(1, H + 1) ** 2 * fourier.amplitudes(c)))
    n = max(minimum, math.ceil(2 * np.pi * math.sqrt(M / (8 * tol))) + 1)
    return direct(c, 2 * np.pi * np.arange(n) / n)


def sdof(H, q=1, model=None):
    return (model or cases.fig14()), HBSettings(H, max(2 * H + 1, 16), q)


def fd_gradient(measure, a, w, h=1e-6):
    a = np.asarray(a, float).ravel()
    g = np.empty(a.size + 1)
    for i in range(a.size):
        e = np.zeros(a.size)
        e[i] = h
        g[i] = (measure.value(a + e, w) - measure.value(a - e, w)) / (2 * h)
    g[-1] = (measure.value(a, w + h) - measure.value(a, w - h)) / (2 * h)
    return g


def assert_relative(x, ref, rtol):
    x, ref = np.asarray(x, float).ravel(), np.asarray(ref, float).ravel()
    scale = max(np.max(np.abs(ref)), 1e-300)
    assert np.max(np.abs(x - ref)) <= rtol * scale, (x, ref)


def well_posed_extremes(c, gap=1e-3, curvature=1e-2):
    """The global max and min are unique and nondegenerate (checked on an independent sampling):
    the measures are differentiable there."""
    n = 4096
    h = 2 * np.pi / n
    for x in (direct(c, h * np.arange(n)), -direct(c, h * np.arange(n))):
        peaks = np.flatnonzero((x >= np.roll(x, 1)) & (x >= np.roll(x, -1)))
        values = np.sort(x[peaks])[::-1]
        if len(values) > 1 and values[0] - values[1] < gap:
            return False
        i = int(np.argmax(x))
        if (x[(i + 1) % n] - 2 * x[i] + x[i - 1]) / h**2 > -curvature:
            return False
    return True


# -- values ------------------------------------------------------------------------------------
@settings(max_examples=40, deadline=None)
@given(c=coefficients())
@example(c=np.array([0.0, 0, 0, 0, 0, 0, 0, 0, 0, 1.0, 0, 0, 0]))        # cos 6 tau: 6 equal peaks
@example(c=np.array([0.0, 1e-9, 0, 1.0, 0]))                            # near-equal peaks
@example(c=np.array([0.0, 1, 0, 1, 0, 1, 0, 1, 0, 1, 0, 1, 0]))        # sharp Dirichlet peak
@example(c=np.array([0.3, 0, 0, 0, 0, 0, 0]))                           # constant
# two near-equal peaks: the largest of 8(2H+1) samples sits by the lower one
@example(c=np.array([-0.8702947334705955, -0.08255981414533453, -0.0277334151267572,
                     0.5193653875230368, 0.04892084418588616, 0.3458578105907877,
                     -0.7123787031997695]))
def test_extremes_are_exact_against_dense_sampling(c):
    H = (len(c) - 1) // 2
    model, hb = sdof(H)
    x = dense(c)
    scale = abs(c[0]) + np.sum(fourier.amplitudes(c))
    rnd = 1e-14 * max(scale, 1.0)  # rounding of two evaluations of the same series
    hi, lo = (parse_measure(m, model, hb).value(c, 0.8) for m in ("max", "min"))
    # at least as extreme as every sample, and within the 1e-9 the sampling resolves
    assert x.max() - rnd <= hi <= x.max() + 1e-9
    assert x.min() - 1e-9 <= lo <= x.min() + rnd
    assert abs(parse_measure("p2p", model, hb).value(c, 0.8) - (hi - lo)) <= rnd
    assert parse_measure("max_abs", model, hb).value(c, 0.8) == pytest.approx(
        max(hi, -lo), abs=rnd)
    # the value is the series at the located maximiser, a stationary point
    value, tau = series_max(c)
    assert value == pytest.approx(direct(c, np.array([tau]))[0], abs=rnd)
    assert abs(direct(c, np.array([tau]), 1)[0]) <= 1e-12 * max(scale, 1.0) * H


@settings(max_examples=30, deadline=None)
@given(rows=st.integers(1, 4).flatmap(lambda H: st.lists(
    st.lists(st.floats(-1.0, 1.0), min_size=2 * H + 1, max_size=2 * H + 1),
    min_size=1, max_size=6)).map(np.array))
def test_many_rows_at_once_against_dense_sampling_and_one_at_a_time(rows):
    """series_max_rows (a whole branch's extremes in one pass) against the dense independent
    sampling, and equal to series_max row by row; a row of NaN stays NaN."""
    from formulation.measures import series_max_rows
    rows = np.vstack([rows, np.full(rows.shape[1], np.nan), np.eye(1, rows.shape[1])])
    out = series_max_rows(rows)
    for c, v in zip(rows[:-2], out[:-2]):
        scale = abs(c[0]) + np.sum(fourier.amplitudes(c))
        rnd = 1e-14 * max(scale, 1.0)
        x = dense(c)
        assert x.max() - rnd <= v <= x.max() + 1e-9
        assert abs(v - series_max(c)[0]) <= 4 * rnd
    assert math.isnan(out[-2]) and out[-1] == 1.0


def test_values_along_a_branch_equal_value_at_each_point():
    model, hb = sdof(6)
    rng = np.random.default_rng(3)
    a = rng.normal(scale=0.3, size=(7, fourier.size(6)))
    w = rng.uniform(0.3, 1.5, 7)
    for name in DISPLACEMENT:
        m = parse_measure(name, model, hb)
        np.testing.assert_allclose(m.values(a, w), [m.value(x, v) for x, v in zip(a, w)],
                                   rtol=0, atol=1e-13)


@settings(max_examples=25, deadline=None)
@given(c=coefficients(2, 6), q=st.integers(1, 2))
def test_rms_mean_and_harmonics_against_quadrature(c, q):
    H = (len(c) - 1) // 2
    model, hb = sdof(H, q)
    def x(t):
        return direct(c, np.array([t]))[0]
    mean = quad(x, 0, 2 * np.pi, epsabs=1e-13, limit=200)[0] / (2 * np.pi)
    var = quad(lambda t: (x(t) - mean) ** 2, 0, 2 * np.pi, epsabs=1e-13, limit=200)[0] / (
        2 * np.pi)
    assert parse_measure("mean", model, hb).value(c, 1.0) == pytest.approx(mean, abs=1e-12)
    assert parse_measure("rms", model, hb).value(c, 1.0) == pytest.approx(math.sqrt(var),
                                                                          abs=1e-10)
    def fourier_integral(m, f):
        return quad(lambda t: x(t) * f(m * t), 0, 2 * np.pi, epsabs=1e-13, limit=200)[0] / np.pi
    for K in range(1, H // q + 1):
        m = K * q  # K times the excitation frequency w is harmonic K q of w/q
        ck, sk = fourier_integral(m, np.cos), fourier_integral(m, np.sin)
        assert parse_measure(f"harmonic:{K}", model, hb).value(c, 1.0) == pytest.approx(
            math.hypot(ck, sk), abs=1e-11)


@pytest.fixture(scope="module")
def fig14_solution():
    sol = solve_point(cases.fig14(), 0.686, HBSettings(10, 256),
                      PointOptions(simulation_guess=False))
    assert sol.converged
    return sol


@pytest.fixture(scope="module")
def chain_solution():
    model = load_model(EXAMPLES + "clutch_and_gear.toml")
    sol = solve_point(model, 0.6, HBSettings(6, 192), PointOptions(simulation_guess=False))
    assert sol.converged
    return sol


def summary_check(measures, s, a, w):
    scale = max(abs(s.max), abs(s.min), 1.0)
    for name, ref in (("mean", s.mean), ("rms", s.rms), ("max", s.max), ("min", s.min),
                      ("p2p", s.p2p)):
        assert measures[name].value(a, w) == pytest.approx(ref, abs=1e-12 * scale), name


def test_solution_summary_agrees(fig14_solution):
    sol = fig14_solution
    ms = {m: parse_measure(m, sol.model, sol.settings) for m in ("mean", "rms", "max", "min",
                                                                  "p2p")}
    summary_check(ms, sol.summary(), sol.coefficients, sol.omega)
    # the solution touches the upper transition: a genuinely nonlinear case
    assert sol.summary().max > sol.model.clearance.b_plus


def test_chain_summaries_agree(chain_solution):
    sol = chain_solution
    model, hb, a = sol.model, sol.settings, sol.coefficients
    default = {m: parse_measure(m, model, hb) for m in ("mean", "rms", "max", "min", "p2p")}
    summary_check(default, sol.summary(), a, sol.omega)  # the primary response: 'clutch'
    for name, s in zip(model.dof_names, sol.coordinate_summaries()):
        ms = {m: parse_measure(f"{m}@{name}", model, hb) for m in default}
        summary_check(ms, s, a, sol.omega)
    # across 'backlash' (hub - gear) is the second relative coordinate of this serial chain
    assert parse_measure("p2p@backlash", model, hb).value(a, sol.omega) == pytest.approx(
        sol.coordinate_summaries()[1].p2p, abs=1e-12)


# -- torque ------------------------------------------------------------------------------------
def torque_case(model, name, c, w=0.7):
    hb = HBSettings((len(c) - 1) // 2, 64)
    return parse_measure(f"torque_p2p@{name}", model, hb).value(c, w)


@settings(max_examples=30, deadline=None)
@given(c=coefficients(1, 5, bound=0.4))
def test_torque_p2p_against_sampled_torque(c):
    model = cases.fig14()  # alpha 0.25, b 0.1745, K 1
    law = model.clearance
    x = dense(c, tol=1e-10)
    T = model.K * law.force(x)
    value = torque_case(model, "clearance", c)
    # K f_s has slope <= 1 K, so the samples' torque is within K * 1e-10 of its extremes
    assert T.max() - T.min() - 1e-13 <= value <= T.max() - T.min() + 2e-10 * model.K


@settings(max_examples=20, deadline=None)
@given(c=coefficients(1, 4, bound=0.3), which=st.sampled_from(["clutch", "backlash"]))
def test_chain_torque_p2p_against_sampled_torque(c, which):
    model = load_model(EXAMPLES + "clutch_and_gear.toml")  # asymmetric clutch, backlash alpha 0
    H = (len(c) - 1) // 2
    # put the series on the second relative coordinate too so both clearances move
    a = np.concatenate([c, 0.5 * c[::-1]])
    e = next(e for e in model.clearances if e.name == which)
    u = model.selector(e) @ a.reshape(2, -1)
    x = dense(u, tol=1e-10)
    T = e.K * e.clearance.force(x)
    value = parse_measure(f"torque_p2p@{which}", model, HBSettings(H, 64)).value(a, 0.7)
    assert T.max() - T.min() - 1e-12 <= value <= T.max() - T.min() + 2e-10 * e.K


def test_torque_of_smoothed_law():
    c = np.array([0.05, 0.2, 0.1, 0.03, -0.02])
    mono = SdofModel.normalised(0.025, 0.25, 0.1745, 0.05, 0.01, sharpness=200.0)
    x = dense(c, tol=1e-11)
    T = mono.K * mono.clearance.force(x)
    assert torque_case(mono, "clearance", c) == pytest.approx(T.max() - T.min(), abs=1e-10)
    # alpha = 0 with tanh smoothing dips below zero slope next to each transition
    dip = SdofModel.normalised(0.025, 0.0, 0.1745, 0.05, 0.01, sharpness=200.0)
    assert np.min(dip.clearance.slope(np.linspace(-0.3, 0.3, 200001))) < 0
    with pytest.raises(InputError, match="not monotone"):
        parse_measure("torque_p2p", dip, HBSettings(2, 16))


# -- gradients ---------------------------------------------------------------------------------
@settings(max_examples=15, deadline=None)
@given(c=coefficients(1, 5, bound=0.4), name=st.sampled_from(DISPLACEMENT))
def test_gradients_against_finite_differences(c, name):
    assume(well_posed_extremes(c))
    H = (len(c) - 1) // 2
    model, hb = sdof(H)
    if name.startswith("harmonic:"):
        K = int(name.split(":")[1])
        assume(K <= H and fourier.amplitudes(c)[K - 1] > 1e-3)
    if name == "rms":
        assume(np.sum(fourier.amplitudes(c)) > 1e-3)
    if name == "max_abs":
        hi, lo = series_max(c)[0], -series_max(-c)[0]
        assume(abs(hi + lo) > 1e-3)
    if name == "torque_p2p":
        b = model.clearance.b_plus
        hi, lo = series_max(c)[0], -series_max(-c)[0]
        assume(min(abs(abs(hi) - b), abs(abs(lo) - b)) > 1e-4)  # away from the law's kinks
    m = parse_measure(name, model, hb)
    da, dw = m.gradient(c, 0.8)
    assert_relative(np.append(da, dw), fd_gradient(m, c, 0.8), 1e-6)


def casadi_derivatives(measure, nvar):
    a, w = ca.MX.sym("a", nvar), ca.MX.sym("w")
    J = measure.function(a, w)
    v = ca.MX.sym("v", nvar)
    return ca.Function("d", [a, w, v], [ca.jacobian(J, a), ca.jacobian(J, w),
                                        ca.jtimes(J, a, v), ca.jtimes(J, a, ca.MX(1), True),
                                        ca.hessian(J, a)[0]])


@pytest.mark.parametrize("name", ["max", "min", "p2p", "torque_p2p", "rms", "harmonic:3"])
def test_casadi_jacobian_hessian_and_directional_derivatives(name):
    c = np.array([0.1, 0.3, -0.2, 0.12, 0.05, -0.04, 0.08, 0.01, 0.02])
    assert well_posed_extremes(c)
    model, hb = sdof(4)
    m = parse_measure(name, model, hb)
    jac_a, jac_w, fwd, adj, hess = casadi_derivatives(m, c.size)(c, 0.8, np.arange(c.size) / 9)
    da, dw = m.gradient(c, 0.8)
    fd = fd_gradient(m, c, 0.8)
    assert_relative(np.append(np.array(jac_a).ravel(), float(jac_w)), fd, 1e-6)
    assert np.allclose(np.array(jac_a).ravel(), da, rtol=0, atol=1e-14)
    assert float(fwd) == pytest.approx(float(da @ (np.arange(c.size) / 9)), rel=1e-13)
    assert np.allclose(np.array(adj).ravel(), da, atol=1e-14)
    # exact Hessian (from the maximiser's implicit-function derivative) against differences of
    # the exact gradient
    h = 1e-6
    H_fd = np.array([(m.gradient(c + h * e, 0.8)[0] - m.gradient(c - h * e, 0.8)[0]) / (2 * h)
                     for e in np.eye(c.size)])
    assert_relative(np.array(hess), H_fd, 1e-6)


def test_nlpsol_minimises_the_exact_maximum():
    # max_tau (cos tau + c2 cos 2 tau) = g(u) = u + c2 (2 u^2 - 1), u = cos tau: for
    # c2 <= -1/4 its maximum is -1/(8 c2) - c2, least at c2 = -1/sqrt(8), where it is 1/sqrt(2)
    m = parse_measure("max", *sdof(2))
    x = ca.MX.sym("x")
    a = ca.vertcat(0, 1, 0, x, 0)
    solver = ca.nlpsol("S", "ipopt", {"x": x, "f": m.function(a, 0.8)},
                       {"ipopt.print_level": 0, "print_time": False, "ipopt.tol": 1e-12})
    res = solver(x0=0.0)
    assert solver.stats()["success"]
    assert float(res["x"]) == pytest.approx(-1 / math.sqrt(8), abs=1e-8)
    assert float(res["f"]) == pytest.approx(1 / math.sqrt(2), abs=1e-12)


# -- chains: relative and absolute signals -----------------------------------------------------
def total_torque(chain, t, w):
    out = np.zeros_like(t)
    for tq in chain.torques:
        out += tq.excitation.mean
        for h in tq.excitation.harmonics:
            out += h.amplitude * np.sin(h.order * w * t + h.phase)
    return out


def grounded_chain():
    return TorsionalChain(
        inertias=(1.0, 0.5), inertia_names=("disk", "hub"),
        connections=(Spring(0, None, 2.0, "shaft"), ClearanceSpring(0, 1, 1.0,
                                                                    Clearance(0.3, 0.1, 0.1),
                                                                    "clutch"),
                     Damper(0, 1, 0.05, "c")),
        torques=(Torque(0, Excitation.single(0.0, 0.1), "engine"),))


@settings(max_examples=20, deadline=None)
@given(data=st.data(), q=st.integers(1, 2), w=st.floats(0.3, 3.0))
def test_absolute_accelerations_of_a_chain(data, q, w):
    chain = load_model(EXAMPLES + "clutch_and_gear.toml")  # semi-definite: rigid mode removed
    H = 4
    hb = HBSettings(H, 64, q)
    a = np.array(data.draw(st.lists(st.floats(-1, 1), min_size=2 * fourier.size(H),
                                    max_size=2 * fourier.size(H))))
    sol = HBMSolution(chain, hb, w, a.reshape(2, -1), True, 0, 0.0)
    t = np.linspace(0, sol.period, 37)
    acc = np.array([parse_measure(f"mean@accel:{n}", chain, hb).signal(a, w)
                    for n in chain.inertia_names])
    th2 = np.array([direct(c, t * w / q) for c in acc])
    # the two relations that fix absolute accelerations: differences are the relative
    # coordinates' second derivatives, and sum J_i th_i'' is the total external torque
    r2 = sol.evaluate(t, derivative=2, coordinates=True)
    scale = 1.0 + np.max(np.abs(r2))
    assert np.allclose(th2[:-1] - th2[1:], r2, rtol=0, atol=1e-12 * scale)
    assert np.allclose(np.asarray(chain.inertias) @ th2, total_torque(chain, t, w), rtol=0,
                       atol=1e-12 * scale)
    # and it is th = 1 th_c + S r of the chain's numeric relative basis
    S = chain.relative_basis()
    rigid = total_torque(chain, t, w) / sum(chain.inertias)
    assert np.allclose(th2, S @ r2 + rigid, rtol=0, atol=1e-12 * scale)


def test_grounded_chain_acceleration_is_the_coordinate():
    chain = grounded_chain()
    hb = HBSettings(3, 32)
    rng = np.random.default_rng(3)
    a = rng.uniform(-1, 1, 2 * fourier.size(3))
    w = 1.3
    sol = HBMSolution(chain, hb, w, a.reshape(2, -1), True, 0, 0.0)
    t = np.linspace(0, sol.period, 29)
    for i, name in enumerate(chain.inertia_names):
        acc = parse_measure(f"max@accel:{name}", chain, hb).signal(a, w)
        assert np.allclose(direct(acc, t * w), sol.evaluate(t, 2, True)[i], atol=1e-12)


def test_rattle_measure_of_a_solved_chain(chain_solution):
    sol = chain_solution
    chain, hb, w = sol.model, sol.settings, sol.omega
    m = parse_measure("p2p@accel:gear", chain, hb)
    # reference coefficients from the numeric relative basis and the torques, written out
    S = chain.relative_basis()
    D2 = fourier.derivative(hb.harmonics) @ fourier.derivative(hb.harmonics)
    ref = (w**2) * D2 @ (sol.coefficients.T @ S[2])
    ref[0] += sum(tq.excitation.mean for tq in chain.torques) / sum(chain.inertias)
    for tq in chain.torques:
        for h in tq.excitation.harmonics:
            ref[2 * h.order - 1] += h.amplitude * math.sin(h.phase) / sum(chain.inertias)
            ref[2 * h.order] += h.amplitude * math.cos(h.phase) / sum(chain.inertias)
    assert np.allclose(m.signal(sol.coefficients, w), ref, atol=1e-13)
    x = dense(ref)
    value = m.value(sol.coefficients, w)
    assert x.max() - x.min() - 1e-13 <= value <= x.max() - x.min() + 2e-9
    assert m.unit == "rad/s^2" and "gear" in m.label
    # rms about the mean is that of the time history
    rms = parse_measure("rms@accel:gear", chain, hb).value(sol.coefficients, w)
    assert rms == pytest.approx(np.sqrt(np.mean((x - x.mean()) ** 2)), rel=1e-10)


@settings(max_examples=10, deadline=None)
@given(data=st.data(), name=st.sampled_from(["p2p@accel:gear", "rms@accel:flywheel",
                                             "max@accel:hub", "harmonic:1@accel:gear",
                                             "torque_p2p@backlash", "min@clutch"]))
def test_chain_gradients_against_finite_differences(data, name):
    chain = load_model(EXAMPLES + "clutch_and_gear.toml")
    H = 3
    hb = HBSettings(H, 64)
    a = np.array(data.draw(st.lists(st.floats(-0.3, 0.3), min_size=2 * fourier.size(H),
                                    max_size=2 * fourier.size(H))))
    w = data.draw(st.floats(0.4, 2.0))
    m = parse_measure(name, chain, hb)
    x = m.signal(a, w)
    assume(well_posed_extremes(x / max(np.max(np.abs(x)), 1e-12)))
    if name.startswith("rms") or name.startswith("harmonic"):
        assume(fourier.amplitudes(x)[0] > 1e-3)
    if name.startswith("torque"):
        hi, lo = series_max(x)[0], -series_max(-x)[0]
        assume(min(abs(hi - 0.05), abs(hi + 0.05), abs(lo - 0.05), abs(lo + 0.05)) > 1e-4)
    da, dw = m.gradient(a, w)
    # dJ/dw is compared too: accelerations carry nu^2 (the rigid-body torque part does not)
    assert_relative(np.append(da, dw), fd_gradient(m, a, w), 1e-6)


def test_parameter_gradients_and_caching_by_structure():
    chain = load_model(EXAMPLES + "clutch_and_gear.toml")
    hb = HBSettings(3, 64)
    a = np.random.default_rng(7).uniform(-0.3, 0.3, 2 * fourier.size(3))
    w = 0.9
    for name, params in (("torque_p2p@clutch", ("clutch.K", "clutch.alpha", "clutch.b_plus",
                                                "clutch.b_minus")),
                         ("p2p@accel:gear", ("flywheel", "gear", "engine.Tp", "drag.Tm"))):
        m = parse_measure(name, chain, hb)
        dp = dict(zip(m.parameter_names, m.parameter_gradient(a, w)))
        for p in params:
            h = 1e-6 * max(1.0, abs(chain.parameters()[p]))
            up, dn = (parse_measure(name, chain.with_parameters(**{p: chain.parameters()[p] + s}),
                                    hb) for s in (h, -h))
            # a changed parameter value reuses the same CasADi graph
            assert up.parametric is m.parametric and dn.parametric is m.parametric
            fd = (up.value(a, w) - dn.value(a, w)) / (2 * h)
            assert dp[p] == pytest.approx(fd, rel=1e-6, abs=1e-9), (name, p)
    # another structure or discretisation is another graph
    assert parse_measure("p2p", chain, HBSettings(4, 64)).parametric is not \
        parse_measure("p2p", chain, hb).parametric
    assert parse_measure("p2p", cases.fig14(), hb).parametric is \
        parse_measure("p2p", cases.case2(), hb).parametric


def test_names_labels_and_defaults():
    chain = load_model(EXAMPLES + "clutch_rig.toml")
    hb = HBSettings(3, 64)
    m = parse_measure("p2p", chain, hb)
    assert m.name == "p2p@clutch" and m.label.endswith("[rad]")
    assert np.allclose(parse_measure("mean", chain, hb).signal(np.arange(14.0), 1.0),
                       np.arange(14.0).reshape(2, -1).T @ chain.output_selector())
    assert parse_measure(" Harmonic:1@accel:I3 ", chain, hb).name == "harmonic:1@accel:I3"
    two = load_model(EXAMPLES + "two_dof.toml")
    assert parse_measure("rms@accel:I2", two, hb).unit == "rad/s^2"
    assert parse_measure("torque_p2p", two, hb).name == "torque_p2p@clutch"
    assert set(MEASURES) >= {"rms", "p2p", "max", "min", "max_abs", "mean", "torque_p2p"}


@pytest.mark.parametrize("text, words", [
    ("foo", ["'foo'", "rms", "harmonic:K", "torque_p2p"]),
    ("p2p@nowhere", ["'nowhere'", "clutch", "accel:gear"]),
    ("harmonic:0", ["'harmonic:0'", "K >= 1"]),
    ("harmonic:x", ["'harmonic:x'", "K >= 1"]),
    ("harmonic:", ["K >= 1"]),
    ("harmonic:5", ["harmonic:5", "harmonics=3"]),
    ("harmonic", ["'harmonic'", "harmonic:K"]),
    ("max:2", ["'max:2'"]),
    ("torque_p2p@accel:gear", ["torque_p2p", "clutch, backlash"]),
    ("torque_p2p@clutch_damping", ["clearance selector"]),
])
def test_bad_input_is_one_line_naming_it(text, words):
    chain = load_model(EXAMPLES + "clutch_and_gear.toml")
    with pytest.raises(InputError) as err:
        parse_measure(text, chain, HBSettings(3, 64))
    msg = str(err.value)
    assert "\n" not in msg
    for word in words:
        assert word in msg, (word, msg)


def test_bad_input_other_cases():
    with pytest.raises(InputError, match="no clearance"):
        parse_measure("torque_p2p", TorsionalChain((1.0,), (Spring(0, None, 1.0, "s"),)),
                      HBSettings(2, 16))
    with pytest.raises(InputError, match="unknown selector 'accel:delta'; choose one of "
                       "clearance, delta"):
        parse_measure("p2p@accel:delta", cases.fig14(), HBSettings(2, 16))  # sdof: no inertias
    chain = load_model(EXAMPLES + "clutch_and_gear.toml")
    engine = chain.torques[0]
    fourth = Excitation(0.05, (engine.excitation.harmonics[0], Harmonic(0.01, 4)))
    chain = dataclasses.replace(chain, torques=(dataclasses.replace(engine, excitation=fourth),
                                                chain.torques[1]))
    with pytest.raises(InputError, match="'p2p@accel:gear': harmonics must be >= 4"):
        parse_measure("p2p@accel:gear", chain, HBSettings(3, 64))  # the torque's 4th harmonic
    m = parse_measure("max", cases.fig14(), HBSettings(2, 16))
    with pytest.raises(InputError, match="5 entries"):
        m.value(np.zeros(4), 1.0)


def test_series_maxima_reports_ties():
    # cos 3 tau has three equal maxima: the maximiser is not unique, and series_maxima shows it
    rows = series_maxima(np.array([0.0, 0, 0, 0, 0, 1.0, 0]))
    assert rows.shape == (3, 2)
    assert np.allclose(rows[:, 0], 1.0, atol=1e-15)
    assert np.allclose(np.sort(rows[:, 1]), [0, 2 * np.pi / 3, 4 * np.pi / 3], atol=1e-14)
    # one peak is one row: cos tau + 0.1 sin 2 tau has a unique maximiser
    rows = series_maxima(np.array([0.0, 1.0, 0, 0, 0.1]))
    assert rows.shape[0] == 1 or rows[1, 0] < rows[0, 0] - 0.1
