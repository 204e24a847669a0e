"""Harmonic balance (H = 12, N = 256) against the time-domain steady state (independent method)."""

import numpy as np
import pytest

from clearance_hbm.point import solve_point
from formulation import HBSettings
from formulation.cases import fig12, fig14
from simulation import simulate


@pytest.mark.parametrize("Omega", [0.6, 0.686, 0.9])
def test_fig14_hbm_matches_simulation_from_its_own_state(Omega):
    """Several steady states coexist at some of these frequencies, so the simulation starts on
    the HBM orbit (its state at t = 0) and is run to its own steady state."""
    model = fig14()
    sol = solve_point(model, Omega, HBSettings(12, 256))
    assert sol.converged
    sim = simulate(model, Omega, initial_state=sol.state(0.0))
    assert sim.converged and sim.period == 1
    h, s = sol.summary(), sim.summary
    assert abs(h.max - s.max) < 1e-4
    assert abs(h.min - s.min) < 1e-4
    assert abs(h.mean - s.mean) < 1e-4
    # and the orbit itself, sample by sample at the recorded times
    assert np.max(np.abs(sol.evaluate(sim.t - sim.t0) - sim.output)) < 2e-4


def test_subharmonic_q2_matches_period2_simulation():
    """Fig. 12 parameters at Omega = 1.4: a period-2 steady state exists (region D)."""
    model = fig12(0.25)
    omega = 1.4
    sol = solve_point(model, omega, HBSettings(12, 256, subharmonic=2))
    assert sol.converged and sol.subharmonic_content() > 0.5
    # the simulation from rest, independent of the HBM, finds the period-2 orbit on its own
    sim = simulate(model, omega)
    assert sim.converged and sim.period == 2
    h, s = sol.summary(), sim.summary
    assert abs(h.max - s.max) < 1e-4 and abs(h.min - s.min) < 1e-4
    assert abs(h.mean - s.mean) < 1e-4 and abs(h.rms - s.rms) < 1e-4
    # the orbits coincide up to the choice of which excitation period starts the response
    t = sim.t - sim.t0
    err = min(np.max(np.abs(sol.evaluate(t + shift) - sim.output))
              for shift in (0.0, 2 * np.pi / omega))
    assert err < 2e-4


def _three_inertia_chain():
    from formulation import Clearance, ClearanceSpring, Damper, Excitation, Torque, TorsionalChain

    return TorsionalChain(
        inertias=(1.0, 0.5, 2.0),
        connections=(ClearanceSpring(0, 1, 1.0, Clearance(0.2, 0.15, 0.1), name="clutch"),
                     Damper(0, 1, 0.06, name="d1"),
                     ClearanceSpring(1, 2, 3.0, Clearance.symmetric(0.0, 0.05), name="gear"),
                     Damper(1, 2, 0.1, name="d2")),
        torques=(Torque(0, Excitation.single(0.05, 0.04), name="engine"),
                 Torque(2, Excitation(-0.05), name="drag")))


@pytest.mark.parametrize("Omega", [0.5, 0.9])
def test_semidefinite_chain_with_two_clearances_matches_simulation(Omega):
    """An asymmetric clutch and a gear backlash (alpha = 0) in one semi-definite chain."""
    model = _three_inertia_chain()
    omega = Omega * model.reference_frequency()
    sol = solve_point(model, omega, HBSettings(16, 512))
    assert sol.converged
    sim = simulate(model, omega, initial_state=sol.state(0.0))
    assert sim.converged and sim.period == 1
    for h, s in zip(sol.coordinate_summaries(), sim.coordinate_summaries):
        assert abs(h.max - s.max) < 1e-4 and abs(h.min - s.min) < 1e-4
        assert abs(h.mean - s.mean) < 1e-4


def test_asymmetric_sdof_matches_simulation():
    from formulation import Clearance, Excitation, SdofModel

    model = SdofModel(1.0, 0.05, 1.0, Clearance(0.25, 0.2, 0.1), Excitation.single(0.02, 0.06))
    sol = solve_point(model, 0.8)
    assert sol.converged and sol.regime().regime == "double_sided"
    sim = simulate(model, 0.8, initial_state=sol.state(0.0))
    assert sim.period == 1
    h, s = sol.summary(), sim.summary
    assert max(abs(h.max - s.max), abs(h.min - s.min), abs(h.mean - s.mean)) < 1e-4


def test_homotopy_solution_matches_simulation():
    """Fig. 14 at Omega 0.8: Newton from the linear guess fails; the amplitude homotopy turns
    back at a fold and ends at lam = -1 (the half-period-shifted problem)."""
    model = fig14()
    sol = solve_point(model, 0.8)
    assert sol.converged and sol.method == "amplitude-homotopy"
    sim = simulate(model, 0.8, initial_state=sol.state(0.0))
    assert sim.period == 1
    assert np.max(np.abs(sol.evaluate(sim.t - sim.t0) - sim.output)) < 2e-4


def test_simulated_guess_rescues_a_hard_point():
    """Fig. 12 at Omega 0.38: neither the linear guess nor the homotopy converge; Newton from
    the simulated steady state does, and the HBM orbit then agrees with that steady state."""
    model = fig12(0.25)
    sol = solve_point(model, 0.38)
    assert sol.converged and "simulated steady state" in sol.message
    sim = simulate(model, 0.38)
    h, s = sol.summary(), sim.summary
    assert max(abs(h.max - s.max), abs(h.min - s.min), abs(h.mean - s.mean)) < 5e-4
