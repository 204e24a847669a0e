"""One-sided contact (a stop: one gap inf, no transition on that side) against truths obtained
otherwise: the law's closed form; adaptive quadrature with breakpoints of the exact law for the
AFT map and its kink correction (the same error order as the two-sided law, tests/test_aft.py);
central differences of the map and of the whole residual; shooting with the variational
equations; the closed-form free vibration of a stop for the event location; the two-sided law
with a far gap the motion never reaches; and NLvib's example 03 (a unilateral spring), whose
reference curve is in ../shared/reference/nlvib/."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.integrate import quad
from scipy.optimize import brentq

from clearance_hbm.cli import main
from clearance_hbm.point import PointOptions, solve_point
from formulation import fourier
from formulation.aft import harmonic_map
from formulation.chain import ClearanceSpring, Damper, Spring, Torque, TorsionalChain
from formulation.clearance import Clearance
from formulation.errors import InputError
from formulation.excitation import Excitation, Harmonic
from formulation.model_io import load_model, model_from_dict, model_to_dict
from formulation.models import SdofModel
from formulation.residual import HBSettings, build_residual, residual_key
from simulation import SimulationOptions, integrate, shoot

INF = math.inf
ROOT = Path(__file__).resolve().parents[1]
EX03 = ROOT / "clearance_hbm" / "examples" / "nlvib_ex03.toml"
NLVIB = ROOT.parent / "shared" / "reference" / "nlvib" / "ex03_H21_N8192_tol1e-10.csv"
H = 12
SIZE = fourier.size(H)


def coefficients(*values: float) -> np.ndarray:
    u = np.zeros(SIZE)
    u[: len(values)] = values
    return u


def ex03(contact: Clearance = Clearance(0.0, 1.0, INF), phase: float = 0.5 * math.pi
         ) -> TorsionalChain:
    """NLvib's example 03 built in Python, named as in examples/nlvib_ex03.toml."""
    return TorsionalChain(
        (1.0, 1.0), inertia_names=("q1", "q2"),
        connections=(Spring(0, 1, 1.0, "k12"), Spring(1, None, 1.0, "k2"),
                     Damper(0, 1, 0.03, "d12"), Damper(1, None, 0.03, "d2"),
                     ClearanceSpring(0, None, 100.0, contact, "contact")),
        torques=(Torque(1, Excitation(0.0, (Harmonic(0.1, 1, phase),)), "force"),))


# -- the law ------------------------------------------------------------------------------------
@settings(max_examples=40, deadline=None, derandomize=True)
@given(alpha=st.floats(0.0, 1.0), gap=st.one_of(st.just(0.0), st.floats(0.0, 2.0)),
       side=st.sampled_from(["plus", "minus"]))
def test_law_is_its_closed_form(alpha, gap, side):
    import casadi as ca

    law = Clearance.stop(alpha, gap, side)
    d = np.concatenate([np.linspace(-3.0, 3.0, 601), [gap, -gap, 1e6, -1e6]])
    if side == "plus":
        assert (law.b_plus, law.b_minus, law.transitions) == (gap, INF, ((1, gap),))
        closed = alpha * d + (1.0 - alpha) * np.maximum(d - gap, 0.0)
        stage = np.where(d > gap, 1, 0)
    else:
        assert (law.b_plus, law.b_minus, law.transitions) == (INF, gap, ((-1, -gap),))
        closed = alpha * d + (1.0 - alpha) * np.minimum(d + gap, 0.0)
        stage = np.where(d < -gap, -1, 0)
    assert law.one_sided == side and not law.is_symmetric and law.gap_scale == gap
    np.testing.assert_allclose(law.force(d), closed, rtol=1e-15, atol=1e-15 * 3.0)
    # the CasADi expression (residual) is the numpy one (simulation), also with symbols for the
    # parameters; the infinite side's argument is not used
    x, a, b = ca.SX.sym("x"), ca.SX.sym("a"), ca.SX.sym("b")
    args = (a, b, INF) if side == "plus" else (a, INF, b)
    f = ca.Function("f", [x, a, b], [law.force(x, *args)])
    np.testing.assert_allclose(np.array(f(d[None, :], alpha, gap)).ravel(), law.force(d),
                               rtol=1e-15, atol=1e-15 * 3.0)
    # stages: the linear law of each reproduces f, with the exact slope
    assert [law.stage(v) for v in d] == list(stage)
    for v, s in zip(d, stage):
        slope, offset = law.stage_law(int(s))
        assert math.isclose(slope * v + offset, law.force(v), rel_tol=1e-14, abs_tol=1e-14)
    np.testing.assert_array_equal(law.slope(d), np.where(stage != 0, 1.0, alpha))
    # the potential integrates the law (piecewise quadratic: central differences are exact
    # away from the transition)
    dd = np.linspace(-2.0, 2.0, 801)
    h = dd[1] - dd[0]
    phi = np.array([law.potential(v) for v in dd])
    inside = (np.abs(np.abs(dd) - gap) > 1.5 * h)[1:-1]
    np.testing.assert_allclose(((phi[2:] - phi[:-2]) / (2 * h))[inside],
                               law.force(dd[1:-1])[inside], atol=1e-12)


def test_law_equals_two_sided_law_with_a_far_gap_where_that_is_not_reached():
    d = np.linspace(-9.99, 5.0, 3001)
    for alpha, gap in ((0.0, 1.0), (0.25, 0.1), (0.6, 0.3)):
        one, far = Clearance.stop(alpha, gap), Clearance(alpha, gap, 10.0)
        np.testing.assert_array_equal(one.force(d), far.force(d))
        np.testing.assert_array_equal(one.slope(d), far.slope(d))
        np.testing.assert_array_equal([one.potential(x) for x in d],
                                      [far.potential(x) for x in d])
    for alpha, gap in ((0.0, 1.0), (0.25, 0.0)):  # the mirror image
        plus, minus = Clearance.stop(alpha, gap), Clearance.stop(alpha, gap, "minus")
        np.testing.assert_array_equal(minus.force(-d), -plus.force(d))


def test_smoothed_one_sided_law_tends_to_the_exact_one():
    d = np.linspace(-1.0, 1.0, 2001)
    exact = Clearance.stop(0.2, 0.3).force(d)
    errs = [np.abs(Clearance.stop(0.2, 0.3, sharpness=s).force(d) - exact).max()
            for s in (10.0, 100.0, 1000.0)]
    assert errs[0] > errs[1] > errs[2] and errs[2] < 1e-3
    smooth = Clearance.stop(0.2, 0.3, "minus", sharpness=300.0)
    h = 1e-6
    fd = (smooth.force(d + h) - smooth.force(d - h)) / (2 * h)
    np.testing.assert_allclose(smooth.slope(d), fd, atol=1e-6)


# -- the AFT map against adaptive quadrature ----------------------------------------------------
MOTIONS = {  # those of tests/test_aft.py
    "smooth": coefficients(0.05, 0.3, 0.1, 0.05, -0.03, 0.02, 0.01),
    "rough": coefficients(-0.02, 0.2, -0.15, 0.04, 0.06, -0.01, 0.02, 0.005),
}
LAWS = {
    "plus-0.25": Clearance.stop(0.25, 0.1),
    "plus-0-at-rest": Clearance.stop(0.0, 0.0),
    "minus-0.25": Clearance.stop(0.25, 0.15, "minus"),
    "minus-0": Clearance.stop(0.0, 0.05, "minus"),
}


def evaluate(law: Clearance, u: np.ndarray, N: int, correct: bool) -> np.ndarray:
    f = harmonic_map(law, H, N, False, correct)
    return np.array(f(u, law.alpha, law.b_plus, law.b_minus)).ravel()


def quadrature_reference(law: Clearance, u: np.ndarray) -> np.ndarray:
    """Fourier coefficients of f(x(tau)) by scipy's adaptive quadrature with the crossings of
    the transition (located by brentq) as breakpoints: the integrand is smooth between them."""
    (_, level), = law.transitions
    x = lambda t: float(fourier.evaluate(u, np.array([t]))[0])
    grid = np.linspace(0.0, 2.0 * np.pi, 4097)
    s = fourier.evaluate(u, grid) - level
    roots = [brentq(lambda t: x(t) - level, grid[i], grid[i + 1], xtol=1e-15, rtol=1e-15)
             for i in np.flatnonzero(s[:-1] * s[1:] < 0)]
    assert len(roots) >= 2  # the motion does cross the transition
    def basis(j: int, t: float) -> float:  # 1, cos t, sin t, cos 2t, ...
        k = (j + 1) // 2
        return 1.0 if j == 0 else math.cos(k * t) if j % 2 else math.sin(k * t)

    out = np.empty(SIZE)
    for j in range(SIZE):
        value, error = quad(lambda t, j=j: float(law.force(x(t))) * basis(j, t), 0.0,
                            2.0 * np.pi, points=roots, limit=200, epsabs=1e-14, epsrel=1e-14)
        assert error < 1e-12
        out[j] = value / (2.0 * np.pi if j == 0 else np.pi)
    return out


@pytest.mark.parametrize("motion", sorted(MOTIONS))
@pytest.mark.parametrize("law", sorted(LAWS))
def test_kink_correction_is_more_accurate_and_of_higher_order(law, motion):
    """As tests/test_aft.py for the two-sided law, with one transition level: the same factor 5
    and the same observed orders. With one transition the plain rule's error, h^2 [g'] B2(theta)
    summed over two crossings, nearly cancels at some N (at N = 256 for minus-0.25/smooth: 1.7
    times the corrected error), so the factor is asked of the geometric mean of the ratio over
    the 25 N rather than of N = 256 alone. Measured: 11 .. 27; orders 2.8 .. 3.3 corrected,
    1.8 .. 2.2 plain."""
    law, u = LAWS[law], MOTIONS[motion]
    ref = quadrature_reference(law, u)
    Ns = np.arange(128, 513, 16)
    err = {c: np.array([np.abs(evaluate(law, u, int(N), c) - ref).max() for N in Ns])
           for c in (True, False)}
    ratio = float(np.exp(np.mean(np.log(err[False] / err[True]))))
    assert ratio >= 5.0, ratio
    order_corrected = -np.polyfit(np.log(Ns), np.log(err[True]), 1)[0]
    order_plain = -np.polyfit(np.log(Ns), np.log(err[False]), 1)[0]
    assert order_corrected > 2.7, order_corrected
    assert order_plain < 2.4, order_plain


@pytest.mark.parametrize("correct", [True, False])
@pytest.mark.parametrize("jac", [False, True])
def test_map_equals_two_sided_map_with_a_far_gap(correct, jac):
    """The far level, never crossed, adds exact zeros: the maps agree to the last bit."""
    u = MOTIONS["rough"]
    for one, far in ((Clearance.stop(0.25, 0.1), Clearance(0.25, 0.1, 10.0)),
                     (Clearance.stop(0.0, 0.05, "minus"), Clearance(0.0, 1e3, 0.05))):
        a = harmonic_map(one, H, 256, jac, correct)(u, one.alpha, one.b_plus, one.b_minus)
        b = harmonic_map(far, H, 256, jac, correct)(u, far.alpha, far.b_plus, far.b_minus)
        for x, y in zip(a if jac else [a], b if jac else [b]):
            np.testing.assert_array_equal(np.array(x), np.array(y))


# -- Jacobians against central differences ------------------------------------------------------
def map_central_differences(law: Clearance, u: np.ndarray, step: float = 1e-6) -> np.ndarray:
    fd = np.empty((SIZE, SIZE))
    for j in range(SIZE):
        e = np.zeros(SIZE)
        e[j] = step
        fd[:, j] = (evaluate(law, u + e, 256, True) - evaluate(law, u - e, 256, True)) / (2 * step)
    return fd


@settings(max_examples=15, deadline=None, derandomize=True)
@given(c0=st.floats(-0.1, 0.1), c1=st.floats(0.2, 0.5), s2=st.floats(-0.1, 0.1),
       gap=st.one_of(st.just(0.0), st.floats(0.0, 0.15)), alpha=st.sampled_from([0.0, 0.25, 0.6]),
       side=st.sampled_from(["plus", "minus"]))
def test_map_jacobian_equals_central_differences(c0, c1, s2, gap, alpha, side):
    law = Clearance.stop(alpha, gap, side)
    u = coefficients(c0, c1, 0.05, 0.0, s2, 0.01, -0.01)
    g, J = harmonic_map(law, H, 256, True, True)(u, law.alpha, law.b_plus, law.b_minus)
    J = np.array(J)
    np.testing.assert_allclose(np.array(g).ravel(), evaluate(law, u, 256, True), rtol=0,
                               atol=1e-15)
    fd = map_central_differences(law, u)
    assert np.linalg.norm(J - fd) / np.linalg.norm(J) < 1e-6


def nlvib_rows() -> np.ndarray:
    return np.genfromtxt(NLVIB, delimiter=",", names=True)


def nlvib_coefficients(row, harmonics: int = 21) -> np.ndarray:
    """(2, 2 harmonics + 1) coefficients [c0, c1, s1, ...] of q1, q2 from a reference row,
    padded with zeros or truncated (NLvib's time origin: forcing 0.1 cos(W t))."""
    names = ["c0"] + [f"{t}{k}" for k in range(1, 22) for t in "cs"]
    A = np.array([[row[f"dof{d}_{n}"] for n in names] for d in (0, 1)])
    out = np.zeros((2, fourier.size(harmonics)))
    m = min(A.shape[1], out.shape[1])
    out[:, :m] = A[:, :m]
    return out


@pytest.mark.parametrize("model", ["ex03", "stop-at-rest-preloaded", "smoothed-minus"])
def test_residual_jacobians_equal_central_differences(model):
    """dR/da and dR/dp of a whole model; p holds the finite gap, and no entry for the other."""
    S = HBSettings(8, 256)
    if model == "ex03":
        m = ex03()
        a = nlvib_coefficients(nlvib_rows()[112], 8).ravel()  # W 0.716, q1 in contact
    else:
        law = Clearance.stop(0.25, 0.0) if model == "stop-at-rest-preloaded" else \
            Clearance.stop(0.25, 0.1, "minus", sharpness=60.0)
        m = SdofModel(1.0, 0.05, 1.0, law, Excitation.single(0.02, 0.05))
        a = coefficients(0.03, 0.3, 0.1, 0.02, -0.05)[:fourier.size(8)]
    hb = build_residual(m, S)
    names = hb.parameter_names
    gaps = [n for n in names if n.split(".")[-1] in ("b", "b_plus", "b_minus")]
    assert gaps == [{"ex03": "contact.b_plus", "stop-at-rest-preloaded": "b_plus",
                     "smoothed-minus": "b_minus"}[model]]
    p = hb.parameter_vector(m)
    w = 0.716
    R, Ja, _, Jp = (np.array(v) for v in hb.RJp(a, w, p))
    fd_a = np.column_stack([(np.array(hb.R(a + e, w, p)) - np.array(hb.R(a - e, w, p))).ravel()
                            / 2e-6 for e in 1e-6 * np.eye(a.size)])
    assert np.linalg.norm(Ja - fd_a) / np.linalg.norm(Ja) < 1e-6
    for j, name in enumerate(names):
        e = np.zeros(p.size)
        e[j] = 1e-6 * max(abs(p[j]), 1.0)
        fd = (np.array(hb.R(a, w, p + e)) - np.array(hb.R(a, w, p - e))).ravel() / (2 * e[j])
        np.testing.assert_allclose(Jp[:, j], fd, rtol=0,
                                   atol=1e-6 * max(np.abs(Jp).max(), 1.0), err_msg=name)


# -- harmonic balance against shooting ----------------------------------------------------------
SDOF_STOPS = {  # I = K = 1, zeta 0.025, F_p 0.05: the contact is reached at every frequency
    "plus-gap": (Clearance.stop(0.25, 0.1), 0.05),
    "stop-at-rest-preloaded": (Clearance.stop(0.25, 0.0), 0.02),  # the mean presses into it
    "stop-at-rest-held-off": (Clearance.stop(0.25, 0.0), -0.02),
    "minus-gap-alpha-0": (Clearance.stop(0.0, 0.1, "minus"), -0.02),
}


@pytest.mark.parametrize("case", sorted(SDOF_STOPS))
def test_sdof_stop_against_shooting(case):
    law, Tm = SDOF_STOPS[case]
    model = SdofModel(1.0, 0.05, 1.0, law, Excitation.single(Tm, 0.05))
    (side, level), = law.transitions
    for w in (0.5, 0.8):
        s = solve_point(model, w, HBSettings(12, 256), PointOptions(simulation_guess=False))
        assert s.converged, s.message
        r = shoot(model, w, s.state(0.0))
        assert r.converged, r.message
        hb = s.summary()
        assert (hb.max - level if side > 0 else -level - hb.min) > 0.05  # in contact
        assert (r.summary.max, r.summary.min) == pytest.approx((hb.max, hb.min), abs=1e-4)
        np.testing.assert_allclose(r.coefficients(12), s.output_coefficients, rtol=0, atol=1e-5)
        # the orbit crosses the one transition, and only it
        run = integrate(model, w, r.state0, 0.0, 2 * math.pi / w)
        assert run.n_events == 2
        assert all(abs(y[0] - level) <= 1e-12 for _, _, _, y in run.transitions)


@pytest.mark.parametrize("row", [103, 122])
def test_ex03_against_shooting(row):
    """The stiff stop (k_c = 100) needs more harmonics than NLvib's 21 for the orbit itself:
    at H = 21 the fundamental is 1.4e-3 off the shot orbit (both NLvib's and ours), at H = 42
    1.8e-5, so H = 42 is compared."""
    r = nlvib_rows()[row]
    w, Hs = float(r["Om"]), 42
    model = ex03()
    s = solve_point(model, w, HBSettings(Hs, 2048), PointOptions(simulation_guess=False),
                    initial=nlvib_coefficients(r, Hs).ravel())
    assert s.converged, s.message
    sh = shoot(model, w, s.state(0.0))
    assert sh.converged and sh.summary.max > 1.02  # in contact
    np.testing.assert_allclose(fourier.project(sh.x, Hs), s.coefficients, rtol=0, atol=1e-4)


@pytest.mark.parametrize("far", [10.0, 1e3])
def test_one_sided_equals_two_sided_with_a_far_gap(far):
    """Residual (to the bit), solution and shot orbit of ex03 with b_minus = inf and with a
    b_minus the motion never reaches."""
    one, two = ex03(), ex03(Clearance(0.0, 1.0, far))
    S = HBSettings(21, 1024)
    hb1, hb2 = build_residual(one, S), build_residual(two, S)
    assert hb1 is not hb2 and residual_key(one, S) != residual_key(two, S)
    assert "contact.b_minus" in hb2.parameter_names and "contact.b_minus" not in \
        hb1.parameter_names
    rows = nlvib_rows()
    for i in (30, 112):
        r = rows[i]
        w, a = float(r["Om"]), nlvib_coefficients(r).ravel()
        for x, y in zip(hb1.RJ(a, w, hb1.parameter_vector(one)),
                        hb2.RJ(a, w, hb2.parameter_vector(two))):
            np.testing.assert_array_equal(np.array(x), np.array(y))
        s1, s2 = (solve_point(m, w, S, PointOptions(simulation_guess=False), initial=a)
                  for m in (one, two))
        assert s1.converged and s2.converged
        assert s2.summary().min > -far  # the far side is never reached
        np.testing.assert_allclose(s1.coefficients, s2.coefficients, rtol=0, atol=1e-12)
        # the simulation's tolerances are relative to the largest gap, so the far-gap orbit is
        # known only to about 1e-9 far (measured: 1e-9 at far 10, 3.6e-8 at far 1e3)
        o1, o2 = shoot(one, w, s1.state(0.0)), shoot(two, w, s1.state(0.0))
        assert o1.converged and o2.converged
        np.testing.assert_allclose(o1.state0, o2.state0, rtol=0, atol=1e-9 * far)
        np.testing.assert_allclose(o1.multipliers, o2.multipliers, rtol=0, atol=1e-9 * far)


# -- event location: free vibration of a stop ---------------------------------------------------
def free_stop(alpha: float, b: float, v0: float) -> dict[str, float]:
    """Closed form for I = K = 1, C = 0, a stop at +b (alpha > 0), from d = 0 with v0 > 0:
    free d = (v0 / wa) sin(wa t) up to b, a unit-frequency arc about (1 - alpha) b in contact,
    back, and a free half period pi / wa on the open side."""
    wa = math.sqrt(alpha)
    to_b = math.asin(b * wa / v0) / wa
    A = math.hypot(alpha * b, math.sqrt(v0 * v0 - alpha * b * b))
    contact = 2.0 * math.acos(alpha * b / A)
    return {"period": 2 * to_b + contact + math.pi / wa, "max": (1 - alpha) * b + A,
            "min": -v0 / wa}


@settings(max_examples=12, deadline=None, derandomize=True)
@given(alpha=st.sampled_from([0.1, 0.25, 0.6]), b=st.one_of(st.just(0.0), st.floats(0.0, 1.0)),
       reach=st.floats(1.1, 4.0), side=st.sampled_from(["plus", "minus"]))
def test_free_vibration_of_a_stop_events_energy_period_and_extremes(alpha, b, reach, side):
    v0 = math.sqrt(alpha) * (reach * b + 0.05)  # reaches the stop
    sign = 1.0 if side == "plus" else -1.0
    law = Clearance.stop(alpha, b, side)
    model = SdofModel(1.0, 0.0, 1.0, law, Excitation(0.0))
    exact = free_stop(alpha, b, v0)
    cycles = 8
    run = integrate(model, 1.0, np.array([0.0, sign * v0]), 0.0, cycles * exact["period"],
                    SimulationOptions(rtol=1e-12), dense=True, watch=np.ones((1, 1)))
    # every transition is located on the stop, and there are two per cycle (in and out): none
    # on the open side, however far the motion goes there
    for _, _, _, y in run.transitions:
        assert abs(y[0] - sign * b) <= 1e-12 * max(b, 1.0)
    assert 2 * cycles - 1 <= run.n_events <= 2 * cycles
    energy = lambda y: 0.5 * y[1] ** 2 + np.array([law.potential(d) for d in y[0]])
    ts = np.linspace(0.0, cycles * exact["period"], 2001)
    E0 = 0.5 * v0 * v0
    assert np.abs(energy(run.trajectory(ts)) - E0).max() <= 3e-10 * E0
    entries = np.array([t for t, _, stage, _ in run.transitions if stage != 0])
    np.testing.assert_allclose(np.diff(entries), exact["period"], rtol=3e-10)
    _, peaks = run.stationary[0]
    np.testing.assert_allclose(sign * peaks[sign * peaks > 0], exact["max"], rtol=3e-10)
    np.testing.assert_allclose(sign * peaks[sign * peaks < 0], exact["min"], rtol=3e-10)


# -- NLvib's example 03 -------------------------------------------------------------------------
#: rows of the reference curve in contact and away from its folds (W 0.7556 and the grazing one
#: at 0.6547): W 0.6979 and 0.7340 between them, 0.7355 and 0.6390 on the branch beyond
NLVIB_POINTS = {24: 0.697925, 30: 0.733976, 103: 0.735472, 122: 0.639029}


@pytest.mark.parametrize("row", sorted(NLVIB_POINTS))
def test_ex03_toml_against_nlvib(row):
    model = load_model(EX03)
    r = nlvib_rows()[row]
    w = float(r["Om"])
    assert w == pytest.approx(NLVIB_POINTS[row], abs=1e-6) and r["dof0_max"] > 1.01
    start = nlvib_coefficients(r)
    s = solve_point(model, w, HBSettings(21, 1024), PointOptions(simulation_guess=False),
                    initial=start.ravel())
    assert s.converged, s.message
    a1 = np.hypot(s.coefficients[:, 1], s.coefficients[:, 2])
    np.testing.assert_allclose(a1, [r["dof0_a1"], r["dof1_a1"]], rtol=0, atol=3e-4)
    assert np.abs(s.coefficients - start).max() < 1e-4  # the same solution, not a neighbour


def test_ex03_with_sine_forcing_is_nlvib_shifted_by_a_quarter_period():
    """Our t = 0 is where the excitation is T_p sin(w t). Written as 0.1 sin(W t) (phase 0),
    NLvib's cos(W t_n) has t_n = t - pi / (2 W): harmonic k turns by k pi / 2."""
    r = nlvib_rows()[30]
    w = float(r["Om"])
    A = nlvib_coefficients(r)
    shifted = A.copy()
    for k in range(1, 22):
        c, s = A[:, 2 * k - 1], A[:, 2 * k]
        phi = k * math.pi / 2
        shifted[:, 2 * k - 1] = c * math.cos(phi) - s * math.sin(phi)
        shifted[:, 2 * k] = c * math.sin(phi) + s * math.cos(phi)
    sol = solve_point(ex03(phase=0.0), w, HBSettings(21, 1024),
                      PointOptions(simulation_guess=False), initial=shifted.ravel())
    assert sol.converged
    assert np.abs(sol.coefficients - shifted).max() < 1e-4
    a1 = np.hypot(sol.coefficients[:, 1], sol.coefficients[:, 2])
    np.testing.assert_allclose(a1, [r["dof0_a1"], r["dof1_a1"]], rtol=0, atol=3e-4)


# -- parameters, TOML and bad input -------------------------------------------------------------
def test_parameters_hold_the_finite_gap_only():
    m = load_model(EX03)
    params = m.parameters()
    assert params["contact.b_plus"] == 1.0 and "contact.b_minus" not in params
    assert m == ex03()
    moved = m.with_parameters(**{"contact.b_plus": 0.0, "contact.K": 50.0})
    assert moved.clearances[0].clearance == Clearance(0.0, 0.0, INF)
    assert tuple(moved.parameters()) == tuple(params)
    assert Clearance.stop(0.3, 0.2, "minus").parameter_values() == {"alpha": 0.3,
                                                                      "b_minus": 0.2}
    assert m.structure_key() != ex03(Clearance(0.0, 1.0, 10.0)).structure_key()
    sdof = SdofModel(1.0, 0.1, 1.0, Clearance.stop(0.2, 0.1), Excitation.single(0.0, 0.1))
    assert list(sdof.parameters()) == ["I", "C", "K", "alpha", "b_plus", "Tm", "Tp", "phi"]


def test_toml_round_trip(tmp_path):
    m = load_model(EX03)
    d = model_to_dict(m)
    assert d["clearance"][0]["b_minus"] == INF and d["clearance"][0]["b_plus"] == 1.0
    assert model_from_dict(d) == m
    assert model_from_dict(json.loads(json.dumps(d))) == m  # as saved beside results
    f = tmp_path / "stop.toml"
    f.write_text('model = "sdof"\nzeta = 0.025\nalpha = 0.25\nb_plus = inf\nb_minus = 0.0\n'
                 'Fm = -0.02\nFp = 0.05\n')
    sdof = load_model(f)
    assert sdof.clearance == Clearance.stop(0.25, 0.0, "minus")
    assert model_from_dict(json.loads(json.dumps(model_to_dict(sdof)))) == sdof


def test_every_form_of_the_ex03_example_solves_alike():
    """The TOML file, the dict it writes and the Python model give one residual."""
    S = HBSettings(21, 1024)
    a = nlvib_coefficients(nlvib_rows()[30]).ravel()
    values = []
    for m in (load_model(EX03), model_from_dict(model_to_dict(load_model(EX03))), ex03()):
        hb = build_residual(m, S)
        values.append(np.array(hb.R(a, 0.734, hb.parameter_vector(m))))
    np.testing.assert_array_equal(values[0], values[1])
    np.testing.assert_array_equal(values[0], values[2])


@pytest.mark.parametrize("build, message", [
    (lambda: Clearance(0.2, -0.1, INF), "b_plus must be >= 0"),
    (lambda: Clearance(0.2, INF, -1.0), "b_minus must be >= 0"),
    (lambda: Clearance(0.2, INF, INF), "both inf"),
    (lambda: Clearance(0.2, 0.0, 0.1), "b_plus must be > 0 .*one-sided"),
    (lambda: Clearance(0.2, float("nan"), INF), "b_plus must be a finite number"),
    (lambda: Clearance(0.2, 0.1, -INF), "b_minus must be a finite number"),
    (lambda: Clearance.symmetric(0.2, INF), "b must be a finite number"),
    (lambda: Clearance.stop(0.2, -0.5), "gap must be >= 0"),
    (lambda: Clearance.stop(0.2, 0.1, "left"), "side must be 'plus' or 'minus'"),
    (lambda: Clearance.stop(0.2, 0.1).with_values({"b_minus": 1.0}), "unknown clearance"),
    (lambda: Clearance(0.2, 0.1, 0.2).with_values({"b_minus": INF}), "one-sided"),
    (lambda: Clearance.stop(0.2, 0.1).stage_law(-1), "stage -1 does not exist"),
    (lambda: ex03().with_parameters(**{"contact.b_minus": 2.0}), "unknown parameter"),
])
def test_bad_input_is_one_named_line(build, message):
    with pytest.raises(InputError, match=message) as info:
        build()
    assert "\n" not in str(info.value)


CHAIN = ('model = "chain"\ninertias = [1.0]\n[[torque]]\nat = 0\namplitude = 0.1\n'
         '[[clearance]]\nbetween = [0, "ground"]\nK = 1.0\nalpha = 0.1\n')


@pytest.mark.parametrize("lines, message", [
    ('b_plus = 1.0\nb_minus = "inf"\n', "'b_minus' must be a number, or inf without quotes"),
    ("b_plus = 1.0\nb_minus = -inf\n", "'b_minus' must be a number >= 0 or inf"),
    ("b_plus = nan\nb_minus = inf\n", "'b_plus' must be a number >= 0 or inf"),
    ("b_plus = -0.5\nb_minus = inf\n", "clearance0: b_plus must be >= 0"),
    ("b_plus = inf\nb_minus = inf\n", "both inf"),
    ("b = inf\n", "no contact on either side"),
    ("b_plus = 1.0\n", "needs 'b_minus' \\(inf for a one-sided contact"),
    ("b_plus = 0.0\nb_minus = 1.0\n", "b_plus must be > 0"),
])
def test_bad_toml_is_one_named_line(tmp_path, capsys, lines, message):
    f = tmp_path / "bad.toml"
    f.write_text(CHAIN + lines)
    with pytest.raises(InputError, match=message) as info:
        load_model(f)
    assert "\n" not in str(info.value) and str(f) in str(info.value)
    code = main(["point", str(f), "--omega", "0.7"])
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1 and "Traceback" not in err
