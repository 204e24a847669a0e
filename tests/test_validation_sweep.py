"""Slow: harmonic balance against time integration across the paper's frequency range.

At each frequency the HBM solution (H = 12, N = 256, default guess) is integrated from its own
state; where the simulation settles on the same period-1 orbit (the HBM solution was stable),
max, min and mean must agree. Where it does not (an unstable HBM orbit: the motion leaves it, e.g.
for a period-2 orbit), the point is skipped here; stability is the subject of Hill's method.
Tolerances are absolute, in rad: 1e-4 for the b = 10 deg cases, and the measured H = 12 truncation
level for the large-motion cases (Fig. 12: b = 1 rad; Fig. 15: strong double-sided impacts).
"""

import numpy as np
import pytest

from clearance_hbm.point import solve_point
from formulation.cases import case1, case2, fig12, fig14, fig15
from simulation import simulate

CASES = {
    "fig14": (fig14(), 1e-4),
    "case2-alpha0.25": (case2(0.25), 1e-4),
    "case1-alpha0": (case1(0.0), 1e-4),
    "case2-alpha0": (case2(0.0), 1e-4),
    "fig12-alpha0.25": (fig12(0.25), 5e-4),
    "fig15": (fig15(), 5e-4),
}


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(CASES))
def test_sweep_against_simulation(name):
    model, tol = CASES[name]
    compared = 0
    for Omega in np.linspace(0.2, 1.6, 15):
        sol = solve_point(model, float(Omega))
        if not sol.converged:
            continue
        sim = simulate(model, float(Omega), initial_state=sol.state(0.0))
        if sim.period != 1:
            continue
        h, s = sol.summary(), sim.summary
        err = max(abs(h.max - s.max), abs(h.min - s.min), abs(h.mean - s.mean))
        assert err < tol, f"Omega = {Omega:.2f}: HBM vs simulation differ by {err:.2e}"
        compared += 1
    assert compared >= 10
