"""Resonance peaks located on the extended system (clearance_hbm.peaks), checked against a
dense independent sampling of the branch, shooting at the peak frequency, and central
differences of re-solved peaks for the sensitivities."""

import numpy as np
import pytest

from clearance_hbm.frf import FRFOptions, frequency_response
from clearance_hbm.peaks import PeakSystem, find_peaks
from clearance_hbm.problem import ParameterLens
from continuation.problem import ContinuationOptions
from formulation import cases
from formulation.measures import parse_measure
from formulation.residual import HBSettings
from simulation.shooting import shoot

SETTINGS = HBSettings(12, 256)


@pytest.fixture(scope="module")
def case2_peaks():
    r = frequency_response(cases.case2(), 0.2, 1.6, SETTINGS)
    return r, find_peaks(r, "p2p", ["b", "alpha"])


def test_orders_and_stability(case2_peaks):
    _, peaks = case2_peaks
    primary = [p for p in peaks if p.order == "primary"]
    assert len(primary) == 1 and 0.8 < primary[0].Omega < 0.9
    assert any(p.order == "super-harmonic" and p.k == 2 for p in peaks)
    assert any(p.order == "sub-harmonic" and p.q == 2 for p in peaks)
    assert all(p.located for p in peaks)


def test_peaks_against_dense_sampling_and_shooting(case2_peaks):
    """Each period-1 peak: a dense re-run of its branch around it (steps 50 times shorter,
    started from the branch point before the peak so that it follows the same branch through
    an overhang) never exceeds the located value, and comes within 1e-5 of it; shooting at the
    peak's frequency from its orbit gives the same p2p to 1e-4."""
    response, peaks = case2_peaks
    model = cases.case2()
    m = parse_measure("p2p", model, SETTINGS)
    dense = FRFOptions(continuation=ContinuationOptions(max_step=0.002, step=0.001),
                       stability=False, branch_switching=False)
    for p in [p for p in peaks if p.q == 1]:
        b = response.branch(p.branch)
        i = int(np.argmin([np.linalg.norm(pt.coefficients - p.coefficients) for pt in b.points]))
        before = b.points[i - 1]  # the way the branch runs there, through the peak
        end = p.omega + 0.01 if before.omega < p.omega else p.omega - 0.01
        r = frequency_response(model, before.omega, end, SETTINGS, dense,
                               initial=before.coefficients.ravel())
        sampled = [m.value(pt.coefficients.ravel(), pt.omega) for b in r.branches
                   for pt in b.points if abs(pt.omega - p.omega) < 0.01]
        best = max(sampled)
        assert best <= p.value + 1e-12, (p.Omega, best, p.value)
        assert (p.value - best) / p.value < 1e-5, (p.Omega, best, p.value)
        from clearance_hbm.point import solve_point

        sol = solve_point(model, p.omega, SETTINGS, initial=p.coefficients.ravel())
        sh = shoot(model, p.omega, sol.state(0.0))
        assert sh.converged and abs(sh.summary.p2p - p.value) < 1e-4, (p.Omega, sh.summary.p2p)


def _resolve(model, peak, mu_name, mu):
    lens = ParameterLens.of(model, mu_name)
    m2 = lens.model_at(model, mu)
    system = PeakSystem(m2, SETTINGS, parse_measure("p2p", m2, SETTINGS))
    x0 = system.start(peak.coefficients.ravel(), peak.omega)
    it = system.solve(x0)
    assert it.converged
    n = system.nvar
    return system.measure.value(it.x[:n], it.x[n]), it.x[n]


@pytest.mark.parametrize("name, h", [("b", 1e-5), ("alpha", 1e-5)])
def test_sensitivities_against_central_differences(case2_peaks, name, h):
    """Including the primary peak on the overhang next to its fold (Omega 0.872, fold at
    0.874) and the super-harmonic peak at 0.347."""
    _, peaks = case2_peaks
    model = cases.case2()
    base = ParameterLens.of(model, name).value
    for p in [p for p in peaks if p.q == 1 and p.stable]:
        jp, wp = _resolve(model, p, name, base + h)
        jm, wm = _resolve(model, p, name, base - h)
        dj, dw = (jp - jm) / (2 * h), (wp - wm) / (2 * h)
        s = p.sensitivities[name]
        assert abs(s["value"] - dj) <= 1e-5 * max(abs(dj), 1e-3), (p.Omega, s, dj)
        assert abs(s["omega"] - dw) <= 1e-5 * max(abs(dw), 1e-3), (p.Omega, s, dw)


def test_a_diverging_peak_newton_is_a_result_not_an_exception():
    """Newton on the bordered peak system that lands on a non-finite iterate ends as "not
    converged" (a grid of frequency responses in the optimisation's brute-force check met one),
    instead of LAPACK refusing the non-finite matrix."""
    model = cases.get_case("fig14")
    system = PeakSystem(model, SETTINGS, parse_measure("p2p", model, SETTINGS))
    n = system.nvar
    direction = np.zeros(n + 1)
    direction[n] = 1.0
    start = np.full(n, np.inf)
    it, x, at = system.locate(start, 0.5 * model.reference_frequency(), direction)
    assert not it.converged and it.message == "residual not finite" and at is None
